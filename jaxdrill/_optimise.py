"""Gradient-based mitigation: replay operating schedules on the exact model, and optimise
them by gradient descent through the (smooth-contact) solver.

The data flow reads top to bottom:

- `replay_strategy`: simulate a `Schedule` (exact contact by default) and classify each
  stage (the interval between two ramps) over its last half: off-rock fraction, whirl,
  stick-slip, mean ROP. `paper_strategy_rpm` and `paper_strategy_rpm_wob` build the
  paper's two hand-made strategies (Figs. 12 and 16).
- `schedule_objective`: a differentiable scalar of the schedule's levels and switch times
  (smooth contact): bit-bounce, stick-slip and whirl penalties minus a drilling-efficiency
  term, plus a penalty of the schedule's constraint violations.
- `optimise_schedule`: optax Adam on that objective, several starts batched with `vmap`,
  projection onto the schedule's bounds after every step, the result validated on the
  exact model (`evaluate_schedule`).
- `plot_schedule`: the paper's figure style, schedule on top and responses below.

**Gradients on long chaotic horizons** (measured with `benchmarks/gradient_cost.py
--norms`: preset mitigation held at 40 rpm and 44.76 kN, which bounces; objective averaged
over the last 20 s of a 220 s run with the default weights, Dopri5 at rtol 1e-7,
delta = 1e-4 m; 2-core CPU). The bouncing regimes are chaotic, so a perturbation grows
roughly like exp(λ t), and so does the gradient of a time average with the length `T` of
the differentiated horizon:

    T (s)                 20       50       100      200
    |dJ/d rpm| (1/rpm)    0.072    1.6e4    1.2e9    2.3e10
    |dJ/d W_ob| (1/kN)    0.019    5.1e4    1.8e9    5.7e10

(λ ≈ 0.2-0.3 /s, saturating by 200 s). Such gradients describe individual unpredictable
orbits, not the statistics: even at T = 2-20 s the per-segment gradient of the bounce
fraction has a standard deviation 3-30 times its mean across 24 segments of one run, with
no consistent sign. In a regime that stays on the rock the gradient does not grow with T
(a stable orbit; the same measurement at 55 rpm and 80 kN gives |dJ/d rpm| = 0.00495 and
|dJ/d W_ob| = 0.0068 /kN for every T from 20 to 200 s).

How `optimise_schedule` handles it: (1) it never differentiates the whole run: each
segment starts from the state of an undifferentiated warm-up solve (`stop_gradient`,
truncated backpropagation) and only `horizon` seconds (default 5 s) are differentiated;
(2) many short segments (default 8 per stage) average the noisy per-segment gradients;
(3) the gradient is clipped by global norm; (4) the smoothing widths (`delta`, and the
indicator widths of `ObjectiveWeights`) can be widened; (5) every stage after the first
gets its own segments (`stage_weights`), so the intermediate levels, which decide which
attractor the final stage lands on, get a gradient too; (6) several starts are batched and
the best is chosen on the exact model. What drives the levels out of a chaotic bouncing
band is then mostly the deterministic drilling-efficiency term (ROP of eq. 9 depends only
on the schedule), while the bounce term acts as a margin where the run stays on the
rock; the exact-model evaluation is the arbiter.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ._classify import classify
from ._contact import rate_of_penetration, safe_norm
from ._inputs import AbstractInput
from ._params import DrillString, rpm_to_rad_s
from ._schedule import Schedule
from ._simulate import DEFAULT_DELTA, SUCCESS, Trajectory, simulate, solve_arrays
from ._vector_field import initial_state

__all__ = [
    "replay_strategy",
    "paper_strategy_rpm",
    "paper_strategy_rpm_wob",
    "ObjectiveWeights",
    "schedule_params",
    "schedule_objective",
    "evaluate_schedule",
    "optimise_schedule",
    "OptimiseResult",
    "plot_schedule",
]

# The paper's values (section 4.3), SI units.
PAPER_RPM_START = 45.0  # rev/min
PAPER_RPM_LOW = 20.0
PAPER_RPM_FINAL = 40.0
PAPER_WOB = 66.72e3  # N
PAPER_WOB_HIGH = 88.96e3  # N (also the mechanical WOB limit used unless stated)
DEFAULT_STAGE = 150.0  # s per stage
DEFAULT_RAMP = 10.0  # s per ramp

# Parameters are optimised in these units (so one Adam learning rate suits all of them).
_SCALE = {"rpm": 10.0, "wob": 10e3, "t_switch": 10.0}  # rev/min, N, s
_PARAM_NAMES = ("rpm", "wob", "t_switch")


# ====================================================================== schedules


def schedule_params(schedule: Schedule) -> dict:
    """The differentiable parameters of `schedule`: `{"rpm": (K+1,) rev/min, "wob": (K+1,)
    N, "t_switch": (K,) s}` (ramp durations and limits stay with the schedule)."""
    if not isinstance(schedule, Schedule):
        raise TypeError(f"`schedule` must be a jaxdrill.Schedule, got {type(schedule).__name__}.")
    return {"rpm": schedule.rpm, "wob": schedule.wob, "t_switch": schedule.t_switch}


def _with_params(template: Schedule, params: dict) -> Schedule:
    """`template` with its levels and switch times replaced by `params`, without the
    construction checks (so a finite-difference probe at a bound does not raise; the
    violations are penalised instead)."""
    return eqx.tree_at(
        lambda s: (s.rpm, s.wob, s.t_switch), template,
        (jnp.asarray(params["rpm"], float), jnp.asarray(params["wob"], float),
         jnp.asarray(params["t_switch"], float)),
    )


def _schedule_end_of_ramps(s: Schedule):
    return np.asarray(s.t_switch) + np.asarray(s.ramp)


def _stage_intervals(s: Schedule, t1: float) -> list[tuple[float, float]]:
    """(start, end) in s of each stage: level k holds from the end of ramp k−1 to the
    start of ramp k (the last stage ends at `t1`)."""
    starts = [0.0] + [float(v) for v in _schedule_end_of_ramps(s)]
    ends = [float(v) for v in np.asarray(s.t_switch)] + [float(t1)]
    return list(zip(starts, ends))


def _strategy(rpm, wob, stage, ramp, kwargs) -> Schedule:
    stage = np.broadcast_to(np.asarray(stage, float), (3,))
    if np.any(stage <= 0):
        raise ValueError(f"`stage` lengths must be > 0 s, got {stage.tolist()}.")
    ramp = float(ramp)
    t_switch = [stage[0], stage[0] + ramp + stage[1]]
    return Schedule(rpm=rpm, wob=wob, t_switch=t_switch, ramp=ramp, **kwargs)


def paper_strategy_rpm(*, rpm0: float = PAPER_RPM_START, wob0: float = PAPER_WOB, rpm_low: float = PAPER_RPM_LOW,
                       rpm_final: float = PAPER_RPM_FINAL, stage=DEFAULT_STAGE, ramp: float = DEFAULT_RAMP,
                       **schedule_kwargs) -> Schedule:
    """The paper's first strategy (Fig. 12): `rpm0` → `rpm_low` → `rpm_final` rev/min at a
    constant W_ob = `wob0` N (default 45 → 20 → 40 rpm at 66.72 kN).

    `stage`: the length of each of the three stages in s (a number or three numbers;
    default 150 s); `ramp`: the duration of each ramp in s (default 10 s: 2.5 rev/min per s,
    within the default `max_rpm_rate`). The run ends at `t1 = sum(stage) + 2 ramp`.
    `schedule_kwargs` go to `Schedule` (bounds and limits)."""
    return _strategy([rpm0, rpm_low, rpm_final], [wob0] * 3, stage, ramp, schedule_kwargs)


def paper_strategy_rpm_wob(*, rpm0: float = PAPER_RPM_START, wob0: float = PAPER_WOB, rpm_low: float = PAPER_RPM_LOW,
                           rpm_final: float = PAPER_RPM_FINAL, wob_high: float = PAPER_WOB_HIGH, stage=DEFAULT_STAGE,
                           ramp: float = DEFAULT_RAMP, **schedule_kwargs) -> Schedule:
    """The paper's second strategy (Fig. 16): `rpm0` → `rpm_low` rev/min with W_ob raised
    from `wob0` to `wob_high` N in the same ramp, then → `rpm_final` at `wob_high`
    (default 45 → 20 → 40 rpm, 66.72 → 88.96 kN). `stage`, `ramp`, `schedule_kwargs` as
    in `paper_strategy_rpm` (22.24 kN in 10 s is 2.2 kN/s, within `max_wob_rate`)."""
    return _strategy([rpm0, rpm_low, rpm_final], [wob0, wob_high, wob_high], stage, ramp, schedule_kwargs)


# ====================================================================== replay


def _end_index(t: np.ndarray, t_end: float) -> int:
    return int(np.searchsorted(t, t_end + 1e-9, side="right"))


def _stage_record(k, start, end, w0, tr: Trajectory, p: DrillString, stick_tol: float) -> dict:
    t = np.asarray(tr.t)
    i1 = _end_index(t, end)
    # Classify the run up to the stage's end over t >= w0: exactly what classify gives for
    # a run that stops at `end` (the samples before w0 only matter for peak detection).
    sub = Trajectory(**{f.name: getattr(tr, f.name) for f in dataclasses.fields(tr)})
    per_time = ("t", "ys", "F_ob", "T_ob", "F_cr", "F_ct", "p_b", "omega", "wob", "rop")
    sub = dataclasses.replace(sub, **{n: getattr(tr, n)[:i1] for n in per_time})
    reg = classify(sub, p, t_transient=float(w0), stick_tol=stick_tol)
    m = {k_: float(np.asarray(v)) for k_, v in reg.metrics.items()}
    in_stage = (t >= start - 1e-9) & (t <= end + 1e-9)
    omega = np.asarray(tr.omega)[in_stage]
    wob = np.asarray(tr.wob)[in_stage]
    return {
        "stage": k,
        "t_start": float(start),
        "t_end": float(end),
        "window": (float(w0), float(end)),
        "rpm": float(np.mean(omega)) * 60.0 / (2 * np.pi),
        "wob": float(np.mean(wob)),
        "max_wob": float(np.max(np.asarray(tr.wob)[:i1])),  # N, up to the stage's end
        "bit_bounce": bool(reg.bit_bounce),
        "off_rock_fraction": m["off_rock_fraction"],
        "z_below_so": bool(m["z_below_so"]),
        "whirl": bool(reg.whirl),
        "backward_whirl": bool(reg.backward_whirl),
        "wall_contact_fraction": m["wall_contact_fraction"],
        "whirl_ratio": m["whirl_ratio"],
        "max_r": m["max_r"],
        "stick_slip": bool(reg.stick_slip),
        "stick_slip_severity": m["stick_slip_severity"],
        "stuck_fraction": m["stuck_fraction"],
        "mean_rop": m["mean_rop"],
        "mean_rop_on_rock": m["mean_rop_on_rock"],
        "mse": m["mse"],
        "result": int(np.asarray(tr.result)),
    }


def replay_strategy(
    p: DrillString,
    schedule: Schedule,
    *,
    t1: float,
    stages: Sequence[tuple[float, float]] | None = None,
    contact: str = "exact",
    settle: float | None = None,
    save_dt: float = 0.01,
    stick_tol: float = 0.05,
    return_trajectory: bool = False,
    **simulate_kwargs,
):
    """Simulate `schedule` from the default initial state up to `t1` (s) and classify each
    stage.

    **Arguments**
    - `p`: the `DrillString` (its `rpm`, `wob` are replaced by the schedule's).
    - `schedule`: a `Schedule`; `t1` (s) must lie after its last ramp.
    - `stages`: the stages as `(t_start, t_end)` pairs in s; default the intervals between
      ramps (stage k holds level k).
    - `contact`: "exact" (default; the validation model) or "smooth".
    - `settle`: each stage is classified over `[t_start + settle, t_end]`; default `None`
      classifies over the stage's last half (the axial mode decays in ~80 s, so a level
      change needs time to show its regime).
    - `save_dt`: save spacing in s (time fractions are sample fractions).
    - `stick_tol`: φ̇ ≤ stick_tol·Ω counts as stuck.
    - `simulate_kwargs`: passed to `jd.simulate` (`rtol`, `atol`, `solver`, `y0`, `delta`).

    Returns a list of dicts, one per stage: `stage`, `t_start`, `t_end`, `window`, the
    stage's mean `rpm` (rev/min) and `wob` (N), `max_wob` (N, up to the stage's end),
    bit-bounce (`bit_bounce`, `off_rock_fraction`, `z_below_so`), whirl (`whirl`,
    `backward_whirl`, `wall_contact_fraction`, `whirl_ratio`, `max_r` in m), stick-slip
    (`stick_slip`, `stick_slip_severity` = (max φ̇ − min φ̇)/(2 mean φ̇), `stuck_fraction`),
    drilling (`mean_rop`, eq. 9 in m/s; `mean_rop_on_rock`; `mse` in Pa) and the solver's
    `result` code. With `return_trajectory=True`, returns `(stages, trajectory)`.
    """
    if not isinstance(schedule, Schedule):
        raise TypeError(f"`schedule` must be a jaxdrill.Schedule, got {type(schedule).__name__}.")
    t1 = float(t1)
    last = float(np.max(_schedule_end_of_ramps(schedule))) if schedule.t_switch.shape[0] else 0.0
    if not np.isfinite(t1) or t1 <= last:
        raise ValueError(f"`t1` must be after the schedule's last ramp (ends at {last:g} s), got {t1!r}.")
    if stages is None:
        stages = _stage_intervals(schedule, t1)
    else:
        stages = [(float(a), float(b)) for a, b in stages]
        for a, b in stages:
            if not (0 <= a < b <= t1):
                raise ValueError(f"`stages` must be (t_start, t_end) pairs with 0 <= t_start < t_end <= t1, got ({a}, {b}).")
    if settle is not None and settle < 0:
        raise ValueError(f"`settle` must be >= 0 s or None, got {settle!r}.")
    n = int(round(t1 / save_dt)) + 1
    ts = np.linspace(0.0, t1, n)
    tr = simulate(p, t1=t1, ts=ts, schedule=schedule, contact=contact, **simulate_kwargs)
    out = _stage_records(tr, p, stages, settle=settle, stick_tol=stick_tol)
    return (out, tr) if return_trajectory else out


def _stage_records(tr: Trajectory, p: DrillString, stages, *, settle=None, stick_tol=0.05) -> list[dict]:
    """`replay_strategy`'s per-stage records of an already simulated run."""
    out = []
    for k, (a, b) in enumerate(stages):
        w0 = 0.5 * (a + b) if settle is None else min(a + settle, b)
        out.append(_stage_record(k, a, b, w0, tr, p, stick_tol))
    return out


# ====================================================================== objective


class ObjectiveWeights(eqx.Module):
    """Weights and widths of `schedule_objective` (all dimensionless unless stated).

    - `bounce` (1.0): weight of the bit-bounce measure (mean of a smooth lost-contact
      indicator sigmoid(−p_b/`bounce_width`), a time fraction in [0, 1]; or, with
      `bounce_measure="depth"`, the mean lost-contact depth softplus in units of s_o).
    - `stick_slip` (1.0): weight of mean softplus_w(stick_tol − φ̇/Ω), the smooth mean
      shortfall of the bit speed below `stick_tol`·Ω (relative to Ω), width `stick_width`.
    - `whirl` (1.0): weight of mean softplus_w(r − c_w)/e_o, the smooth mean wall
      penetration of the collars in units of the eccentricity, width `whirl_width` (m).
    - `rop` (0.5): weight of the drilling-efficiency term, mean ROP (eq. 9) over the window
      divided by the reference ROP (eq. 9 at the schedule's first level unless
      `rop_ref` is given to the objective). It enters with a minus sign, so that
      "stop drilling" (ROP = 0, the bit off the rock) is never optimal.
    - `violation` (100.0): weight of the sum of squared constraint violations
      (`Schedule.violation_dict()`), each in natural units: rev/min, kN, s and rates
      relative to their limits.
    - `bounce_width` (m, 2.5e-4 = s_o/4), `stick_tol` (0.05), `stick_width` (0.02),
      `whirl_width` (m, 1e-3): the smoothing widths and the stuck threshold. A wider
      `bounce_width` also rewards a margin of penetration on the rock (a run that stays
      on the rock but comes close to leaving it scores above 0).
    """

    bounce: float = 1.0
    stick_slip: float = 1.0
    whirl: float = 1.0
    rop: float = 0.5
    violation: float = 100.0
    bounce_width: float = 2.5e-4
    stick_tol: float = 0.05
    stick_width: float = 0.02
    whirl_width: float = 1e-3


def smooth_terms(ys, omega, p: DrillString, w: ObjectiveWeights, bounce_measure: str = "indicator"):
    """Pointwise smooth bit-bounce, stick-slip and whirl measures of saved states.

    `ys` (..., 9) states, `omega` (...) table speed in rad/s at the same times. Returns
    `(bounce, stick, whirl)`, each of shape `ys.shape[:-1]` (see `schedule_objective`
    for their definitions and `ObjectiveWeights` for the widths); their means over a
    window are the differentiable counterparts of `classify`'s time fractions.
    """
    z, phi, phid = ys[..., 4], ys[..., 6], ys[..., 7]
    p_b = z - p.s_o * jnp.sin(p.n_b * phi)
    if bounce_measure == "indicator":
        bounce = jax.nn.sigmoid(-p_b / w.bounce_width)
    else:
        bounce = w.bounce_width * jax.nn.softplus(-p_b / w.bounce_width) / p.s_o
    # Where Ω = 0 the ratio is undefined; the `where` keeps both branches finite.
    rel = phid / jnp.where(omega > 0, omega, 1.0)
    stick = w.stick_width * jax.nn.softplus((w.stick_tol - rel) / w.stick_width)
    c_w = (p.d_well - p.d_co_out) / 2
    r = safe_norm(ys[..., 0], ys[..., 1])
    whirl = w.whirl_width * jax.nn.softplus((r - c_w) / w.whirl_width) / p.e_o
    return bounce, stick, whirl


class _Shifted(AbstractInput):
    """`inner(t + offset)`: a schedule seen from a solve that starts at t = offset."""

    inner: AbstractInput
    offset: Any

    def __call__(self, t):
        return self.inner(t + self.offset)

    @property
    def jump_ts(self):
        j = self.inner.jump_ts
        return None if j is None else j - jax.lax.stop_gradient(self.offset)


def _violation_penalty(s: Schedule):
    """Σ (v_k / scale_k)² over `Schedule.violation_dict()`: squared, so that its gradient is
    zero on the boundary (the projection puts levels exactly on their bounds, where the
    subgradient of max(x, 0) that JAX takes, 1/2, would otherwise push them inwards)."""
    v = s.violation_dict()
    scale = {"finite": 1.0, "rpm_bounds": 1.0, "wob_bounds": 1e3, "ramp": 1.0, "t_switch": 1.0,
             "max_rpm_rate": s.max_rpm_rate, "max_wob_rate": s.max_wob_rate}
    return sum((v[k] / scale[k]) ** 2 for k in v)


def _default_max_steps(horizon: float) -> int:
    # ~75 accepted steps per simulated second at rtol 1e-8 on the presets, a few times
    # more in bouncing runs with tight tolerances: 400/s is a generous bound.
    return int(400 * horizon) + 2000


def _solve_settings(horizon, solver, rtol, atol, max_steps, checkpoints):
    max_steps = _default_max_steps(horizon) if max_steps is None else int(max_steps)
    checkpoints = max_steps if checkpoints is None else int(checkpoints)
    return max_steps, diffrax.RecursiveCheckpointAdjoint(checkpoints=checkpoints)


def schedule_objective(
    params: dict,
    p: DrillString,
    template: Schedule,
    *,
    t1: float,
    horizon: float | None = None,
    window: float | None = None,
    segments: int = 1,
    stage_weights: Sequence[float] | None = None,
    stage_ends: Sequence[float] | None = None,
    weights: ObjectiveWeights = ObjectiveWeights(),
    bounce_measure: str = "indicator",
    rop_ref=None,
    delta=DEFAULT_DELTA,
    y0=None,
    save_dt: float = 0.02,
    solver="dopri5",
    rtol: float = 1e-7,
    atol: float = 1e-9,
    max_steps: int | None = None,
    checkpoints: int | None = None,
):
    """Differentiable objective of a schedule's levels and switch times (smooth contact).

    `J = bounce·B + stick_slip·S + whirl·R − rop·ROP/ROP_ref + violation·V`, the means
    taken over the save times of the measured windows (see `horizon`, `window`,
    `segments`), where

    - B: mean sigmoid(−p_b/w_b) (smooth fraction of time off the rock, p_b = z − s_o
      sin(n_b φ)); or with `bounce_measure="depth"` mean w_b·softplus(−p_b/w_b)/s_o;
    - S: mean w_s·softplus((tol − φ̇/Ω)/w_s) (smooth stick-slip shortfall);
    - R: mean w_r·softplus((r − c_w)/w_r)/e_o (smooth wall penetration, whirl);
    - ROP: mean of eq. 9 at the scheduled Ω(t), W_ob(t); ROP_ref = `rop_ref` (m/s) or
      eq. 9 at the template's first level;
    - V: the sum of squared, normalised `Schedule.violation_dict()` entries (see
      `ObjectiveWeights`).

    **Arguments**
    - `params`: `{"rpm": (K+1,), "wob": (K+1,), "t_switch": (K,)}` (rev/min, N, s), e.g.
      `schedule_params(schedule)`; every entry is differentiable.
    - `p`: the `DrillString`; `template`: a `Schedule` of the same shape giving the ramp
      durations and the limits.
    - `t1`: end of the run in s.
    - `horizon` (s, default `t1`): the length of each differentiated segment;
      `window` (s, default `horizon / 2`): its measured last part; `segments` (default 1):
      the number of segments, ending at `t1`, `t1 − window`, `t1 − 2 window`, ... so that
      their windows tile the last `segments · window` seconds. A segment that starts after
      t = 0 starts from the state of an undifferentiated warm-up solve from the initial
      state (`stop_gradient`: truncated backpropagation, see the module docstring), so
      its gradient only sees the last `horizon` seconds.
    - `stage_weights` (default: the final stage only): one weight per stage (K+1); a
      stage k < K with weight > 0 gets its own `segments` segments ending where its ramp
      starts (at the schedule's `t_switch[k]`, not differentiated, or at `stage_ends[k]`
      s if given), and J sums the stages' terms times their weights. This lets the
      intermediate levels, which act long before the final stage, get a gradient. (A
      segment that would start before t = 0 starts there, shorter.)
    - `weights`: an `ObjectiveWeights`. `delta`: smooth-contact width in m (1e-4 m by
      default; larger is smoother). `y0`: the state at t = 0 (default MODEL.md section 5).
    - `save_dt`: sample spacing of the windows in s. `solver` (default Dopri5: its
      backward pass measured ~10% cheaper than Tsit5's here), `rtol`, `atol`: the solves.
    - `max_steps` (default 400 per simulated second + 2000) and `checkpoints` (default
      `max_steps`, i.e. no recomputation) of `diffrax.RecursiveCheckpointAdjoint`.

    Returns `(J, aux)`: `aux` holds the final stage's terms (`bounce`, `stick_slip`,
    `whirl`, `rop` in m/s, `rop_ratio`), `violation`, `stage_bounce` (the bounce term of
    each weighted stage) and the solver's result `code` (0 = success; a failed solve gives
    a finite but meaningless J, so check it).

    Why `RecursiveCheckpointAdjoint`: it differentiates the discretised solve exactly
    (discretise-then-optimise), so the gradient is the true gradient of the computed J,
    which finite differences can check; with `checkpoints` = the step budget it stores
    every step (memory ~ steps × solver state) and recomputes nothing; with fewer
    checkpoints (down to O(log steps), diffrax's default) memory falls and recomputation
    rises (measured: 200 checkpoints cost ~1.4x the time of a full set). One gradient
    costs about 9-10 forward evaluations of the same objective on a 2-core CPU
    (`benchmarks/gradient_cost.py`: 0.095 s against 0.010 s for 50 s); per solver step
    the reverse pass of XLA:CPU is that much dearer than the forward one. Forward mode
    (`diffrax.ForwardMode` with `jax.jacfwd` over the 8 parameters of a 2-change schedule)
    measured 19.9x, so reverse mode stays the default. `BacksolveAdjoint` (solving the adjoint ODE backwards in time) is unstable
    here: the forward dynamics are chaotic and nonsmooth, so the backward reconstruction
    of the state diverges from the forward orbit and the gradient is wrong.
    """
    t1 = float(t1)
    horizon = t1 if horizon is None else float(horizon)
    window = 0.5 * horizon if window is None else float(window)
    segments = int(segments)
    if not (0 < horizon <= t1):
        raise ValueError(f"`horizon` must be in (0, t1={t1:g}] s, got {horizon!r}.")
    if not (0 < window <= horizon):
        raise ValueError(f"`window` must be in (0, horizon={horizon:g}] s, got {window!r}.")
    if segments < 1:
        raise ValueError(f"`segments` must be >= 1, got {segments}.")
    if bounce_measure not in ("indicator", "depth"):
        raise ValueError(f"`bounce_measure` must be 'indicator' or 'depth', got {bounce_measure!r}.")
    k_changes = template.t_switch.shape[0]
    # Groups of segments: the final stage (ending at t1) and, with `stage_weights`, the
    # stages before it (ending where their ramp starts, at `stage_ends`).
    if stage_weights is None:
        stage_weights = (0.0,) * k_changes + (1.0,)
    stage_weights = tuple(float(v) for v in stage_weights)
    if len(stage_weights) != k_changes + 1 or any(v < 0 or not np.isfinite(v) for v in stage_weights):
        raise ValueError(f"`stage_weights` must be {k_changes + 1} numbers >= 0 (one per stage), got {stage_weights}.")
    if stage_ends is not None:
        stage_ends = tuple(float(v) for v in np.ravel(stage_ends))
        if len(stage_ends) != k_changes:
            raise ValueError(f"`stage_ends` must hold {k_changes} times (s), got {stage_ends}.")
    groups = [k for k in range(k_changes + 1) if stage_weights[k] > 0]
    if not groups:
        raise ValueError("`stage_weights` must give some stage a weight > 0.")
    offsets = window * np.arange(segments)
    w = weights
    s = _with_params(template, params)
    max_steps_h, adjoint = _solve_settings(horizon, solver, rtol, atol, max_steps, checkpoints)
    y_init = initial_state(p, s) if y0 is None else jnp.asarray(y0, float)

    # Segment ends: the final stage's are fixed (t1, t1 − window, ...); an earlier stage's
    # end where its ramp starts, at the schedule's own switch time (or `stage_ends`),
    # with the placement not differentiated (it says where to measure, not what).
    static_starts, traced_ends = [], []
    for k in groups:
        if k == k_changes:
            st = t1 - offsets - horizon
            if st[-1] < -1e-9:
                raise ValueError(f"`segments` must fit: {segments} segments of {horizon:g} s, {window:g} s apart, "
                                 f"ending at t1 = {t1:g} s, would start at {float(st[-1]):g} s (before t = 0).")
            static_starts.append(np.maximum(st, 0.0))
        else:
            base = stage_ends[k] if stage_ends is not None else jax.lax.stop_gradient(s.t_switch[k])
            traced_ends.append(base - offsets)
    n_traced = sum(e.shape[0] for e in traced_ends)
    final_starts = static_starts[0] if static_starts else np.zeros(0)

    # Segment start states: a fixed start at t = 0 keeps the gradient; every other one comes
    # from one warm-up solve that is not differentiated (truncation; module docstring).
    code = jnp.asarray(SUCCESS)
    warm = []  # start times solved by the warm-up
    if n_traced:
        warm.append(jnp.maximum(jnp.concatenate(traced_ends) - horizon, 0.0))
    later = final_starts[final_starts > 0]
    if later.size:
        warm.append(jnp.asarray(later))
    y_traced, y_later = None, None
    if warm:
        tw = jnp.concatenate(warm)
        order = jnp.argsort(tw)
        ys_w, code_w, _ = solve_arrays(
            p, jax.lax.stop_gradient(y_init), tw[order], jnp.max(tw), jax.lax.stop_gradient(s),
            contact="smooth", delta=delta, solver=solver, rtol=rtol, atol=atol, max_steps=_default_max_steps(t1),
        )
        ys_w = jax.lax.stop_gradient(ys_w)[jnp.argsort(order)]
        code = code_w
        y_traced, y_later = ys_w[:n_traced], ys_w[n_traced:]
    # the order of the segments below: the earlier stages' (in `groups` order), then the final stage's
    y_starts, t_starts = [], []
    if n_traced:
        y_starts.append(y_traced)
        t_starts.append(tw[:n_traced])
    if final_starts.size:
        later_i = iter(range(later.size))
        rows = [y_later[next(later_i)] if st > 0 else y_init for st in final_starts]
        y_starts.append(jnp.stack(rows))
        t_starts.append(jnp.asarray(final_starts))
    y_starts = jnp.concatenate(y_starts)
    starts = jnp.concatenate(t_starts)
    group_sizes = [segments] * len(groups)

    n = int(round(window / save_dt)) + 1
    ts_local = jnp.linspace(horizon - window, horizon, n)

    def segment(y_a, t_a):
        ys, c, _ = solve_arrays(
            p, y_a, ts_local, horizon, _Shifted(s, t_a), contact="smooth", delta=delta,
            solver=solver, rtol=rtol, atol=atol, max_steps=max_steps_h, adjoint=adjoint,
        )
        return ys, c

    if y_starts.shape[0] == 1:
        # One segment: no vmap (a batched while loop costs more than a plain one).
        ys, codes = jax.tree_util.tree_map(lambda a: a[None], segment(y_starts[0], starts[0]))
    else:
        ys, codes = jax.vmap(segment)(y_starts, starts)  # (n_seg, n, 9)
    code = jnp.where(code == SUCCESS, jnp.max(codes), code)
    ts = starts[:, None] + ts_local[None, :]  # (n_seg, n)

    omega, wob = jax.vmap(jax.vmap(s))(ts)
    bounce, stick, whirl = smooth_terms(ys, omega, p, w, bounce_measure)
    rop = rate_of_penetration(p.c1, p.c2, wob, omega)
    if rop_ref is None:
        om0, w0 = template(jnp.asarray(0.0))
        rop_ref = rate_of_penetration(p.c1, p.c2, w0, om0)
    rop_ref = jax.lax.stop_gradient(jnp.maximum(jnp.asarray(rop_ref, float), 1e-6))

    J = 0.0
    per_stage = []
    i0 = 0
    for k, size in zip(groups, group_sizes):
        sl = slice(i0, i0 + size)
        i0 += size
        terms = {"bounce": jnp.mean(bounce[sl]), "stick_slip": jnp.mean(stick[sl]), "whirl": jnp.mean(whirl[sl]),
                 "rop": jnp.mean(rop[sl])}
        J = J + stage_weights[k] * (w.bounce * terms["bounce"] + w.stick_slip * terms["stick_slip"]
                                    + w.whirl * terms["whirl"] - w.rop * terms["rop"] / rop_ref)
        per_stage.append(terms)
    viol = _violation_penalty(s)
    J = J + w.violation * viol
    final = per_stage[-1]
    aux = {**final, "rop_ratio": final["rop"] / rop_ref, "violation": viol, "code": code,
           "stage_bounce": jnp.stack([t["bounce"] for t in per_stage])}
    return J, aux


# ====================================================================== projection


def _project(u: dict, template: Schedule, frozen: dict, t1: float, min_stage: float, final_stage: float) -> dict:
    """Project normalised parameters onto the schedule's bounds (traceable).

    Levels are clipped to their bounds; then, level by level, each difference to the
    previous level is clipped to the ramp-rate limit times the ramp duration (the clip
    interval is intersected with the bounds, and it always contains the previous level, so
    the result satisfies both). Switch times are kept ordered: each ramp starts at least
    `min_stage` s after the previous one ends (the first at >= `min_stage`), and the last
    ramp ends at least `final_stage` s before `t1`. Frozen entries keep the template's
    values."""
    ramp = template.ramp
    out = {}
    for name, lo, hi, rate in (("rpm", *template.rpm_bounds, template.max_rpm_rate),
                               ("wob", *template.wob_bounds, template.max_wob_rate)):
        x = u[name] * _SCALE[name]
        x = jnp.where(frozen[name], getattr(template, name), x)
        x = jnp.clip(x, lo, hi)
        vals = [x[0]]
        for k in range(1, x.shape[0]):
            d = rate * ramp[k - 1]
            vals.append(jnp.clip(x[k], jnp.maximum(lo, vals[-1] - d), jnp.minimum(hi, vals[-1] + d)))
        out[name] = jnp.stack(vals) / _SCALE[name]
    ts = u["t_switch"] * _SCALE["t_switch"]
    ts = jnp.where(frozen["t_switch"], template.t_switch, ts)
    k = ts.shape[0]
    if k:
        # Upper limits from the end backwards, then lower limits forwards (the lower ones win
        # if the two conflict, which `optimise_schedule` rules out for schedule0).
        ub = [None] * k
        ub[-1] = t1 - final_stage - ramp[-1]
        for i in range(k - 2, -1, -1):
            ub[i] = ub[i + 1] - min_stage - ramp[i]
        vals = []
        for i in range(k):
            lo_i = min_stage if i == 0 else vals[-1] + ramp[i - 1] + min_stage
            vals.append(jnp.maximum(jnp.minimum(ts[i], ub[i]), lo_i))
        ts = jnp.stack(vals)
    out["t_switch"] = ts / _SCALE["t_switch"]
    return out


def _to_u(params):
    return {k: jnp.asarray(params[k], float) / _SCALE[k] for k in _PARAM_NAMES}


def _from_u(u):
    return {k: u[k] * _SCALE[k] for k in _PARAM_NAMES}


# ====================================================================== evaluation


def _exact_score(stage: dict, weights: ObjectiveWeights, rop_ref: float) -> float:
    """The objective's weights applied to the exact model's final-stage statistics: used to
    choose the best start."""
    return (weights.bounce * stage["off_rock_fraction"] + weights.stick_slip * stage["stuck_fraction"]
            + weights.whirl * stage["wall_contact_fraction"] - weights.rop * stage["mean_rop"] / rop_ref)


@eqx.filter_jit
def _objective_jit(params, p, template, kw):
    return schedule_objective(params, p, template, **kw)


def evaluate_schedule(
    p: DrillString,
    schedule: Schedule,
    *,
    t1: float,
    horizon: float | None = None,
    window: float | None = None,
    segments: int = 1,
    weights: ObjectiveWeights = ObjectiveWeights(),
    rop_ref: float | None = None,
    objective_kwargs: dict | None = None,
    replay_kwargs: dict | None = None,
) -> dict:
    """The final evaluation of a schedule: the smooth objective (as `optimise_schedule`
    computes it) and its replay on the exact model over the whole run `[0, t1]`.

    Returns a dict: `objective` (J), `terms` (its terms, floats), `code`, `stages` (the
    list of `replay_strategy`), `final_stage` (its last entry) and `score` (the weights
    applied to the exact final stage: bounce·off-rock fraction + stick_slip·stuck
    fraction + whirl·wall-contact fraction − rop·mean ROP/ROP_ref).
    """
    kw = dict(t1=float(t1), horizon=horizon, window=window, segments=int(segments), weights=weights,
              rop_ref=rop_ref, **(objective_kwargs or {}))
    J, aux = _objective_jit(schedule_params(schedule), p, schedule, kw)
    stages = replay_strategy(p, schedule, t1=t1, **(replay_kwargs or {}))
    ref = rop_ref if rop_ref is not None else float(
        rate_of_penetration(p.c1, p.c2, schedule.wob[0], rpm_to_rad_s(schedule.rpm[0])))
    return {
        "objective": float(J),
        "terms": {k: (np.asarray(v).tolist() if np.ndim(v) else float(v)) for k, v in aux.items() if k != "code"},
        "code": int(aux["code"]),
        "stages": stages,
        "final_stage": stages[-1],
        "score": _exact_score(stages[-1], weights, ref),
    }


# ====================================================================== optimiser


@dataclasses.dataclass
class OptimiseResult:
    """What `optimise_schedule` returns.

    - `best`: the best `Schedule` (lowest exact-model `score` among the starts' final
      schedules); `best_index`: its start.
    - `schedules`: every start's final schedule; `initial`: every start's first schedule.
    - `history`: objective per step and start, shape (steps + 1, n_starts) (row i is the
      objective of the parameters after i updates; the last row is the final schedules');
      `grad_norm`: the unclipped gradient norm per step and start, (steps, n_starts);
      `terms`: each objective term's history, (steps + 1, n_starts).
    - `evaluations`: `evaluate_schedule` of every final schedule; `final`: the best's.
    - `evaluate_kwargs`: the keyword arguments of those `evaluate_schedule` calls (so
      `jd.evaluate_schedule(p, jd.Schedule.load(path), **result.evaluate_kwargs)`
      reproduces `final` for a saved `best`).
    - `settings`: the arguments used; `wall_time`: seconds (optimisation, evaluations).
    """

    best: Schedule
    best_index: int
    schedules: list
    initial: list
    history: np.ndarray
    grad_norm: np.ndarray
    terms: dict
    evaluations: list
    final: dict
    evaluate_kwargs: dict
    settings: dict
    wall_time: dict

    def summary(self) -> str:
        h = self.history
        lines = [f"optimise_schedule: {h.shape[1]} starts x {h.shape[0] - 1} steps "
                 f"({self.wall_time['optimise']:.1f} s optimising, {self.wall_time['evaluate']:.1f} s evaluating)"]
        for i, (s, e) in enumerate(zip(self.schedules, self.evaluations)):
            fs = e["final_stage"]
            mark = "*" if i == self.best_index else " "
            lines.append(
                f" {mark} start {i}: J {h[0, i]:+.4f} -> {h[-1, i]:+.4f}; rpm {np.round(np.asarray(s.rpm), 2).tolist()}, "
                f"wob kN {np.round(np.asarray(s.wob) / 1e3, 2).tolist()}, t_switch {np.round(np.asarray(s.t_switch), 1).tolist()}; "
                f"exact final stage: off rock {100 * fs['off_rock_fraction']:.1f}%, stuck {100 * fs['stuck_fraction']:.1f}%, "
                f"wall {100 * fs['wall_contact_fraction']:.1f}%, ROP {3600 * fs['mean_rop']:.2f} m/h (score {e['score']:+.4f})")
        return "\n".join(lines)


_tree_norm = getattr(getattr(optax, "tree", None), "norm", None) or optax.global_norm


def _frozen_masks(template: Schedule, freeze) -> dict:
    k = template.t_switch.shape[0]
    masks = {"rpm": np.zeros(k + 1, bool), "wob": np.zeros(k + 1, bool), "t_switch": np.zeros(k, bool)}
    for item in freeze:
        if item in masks:
            masks[item][:] = True
            continue
        name, _, idx = item.partition("[")
        if name not in masks or not idx.endswith("]"):
            raise ValueError(f"`freeze` entries are 'rpm', 'wob', 't_switch' or e.g. 'rpm[0]', got {item!r}.")
        try:
            masks[name][int(idx[:-1])] = True
        except (ValueError, IndexError):
            raise ValueError(f"`freeze` entry {item!r}: index out of range for {name} of length {masks[name].size}.") from None
    return {k_: jnp.asarray(v) for k_, v in masks.items()}


def optimise_schedule(
    p: DrillString,
    schedule0: Schedule,
    *,
    t1: float,
    steps: int = 30,
    lr: float = 0.3,
    horizon: float = 5.0,
    window: float = 2.5,
    segments: int = 8,
    stage_weights: Sequence[float] | None = None,
    n_starts: int = 4,
    key=None,
    weights: ObjectiveWeights = ObjectiveWeights(),
    freeze: Sequence[str] = ("rpm[0]", "wob[0]"),
    perturb: dict | None = None,
    clip_norm: float = 1.0,
    min_stage: float = 20.0,
    final_stage: float | None = None,
    delta: float = DEFAULT_DELTA,
    rop_ref: float | None = None,
    objective_kwargs: dict | None = None,
    replay_kwargs: dict | None = None,
    progress: bool = False,
) -> OptimiseResult:
    """Optimise the levels and switch times of `schedule0` by gradient descent through the
    smooth-contact solver, from `n_starts` starts at once, and validate on the exact model.

    **Arguments**
    - `p`: the `DrillString`; `schedule0`: the first guess (its shape, ramps and limits are
      kept); `t1`: end of the run in s (after the last ramp).
    - `steps`, `lr`: Adam steps and learning rate, in the optimiser's units (10 rev/min,
      10 kN, 10 s per unit, so the default `lr=0.3` moves a level by up to ~3 rev/min or
      3 kN a step).
    - `horizon`, `window`, `segments`, `stage_weights`: the objective's segments (see
      `schedule_objective`): `segments` segments of `horizon` s (default 8 of 5 s),
      measured over their last `window` s (default 2.5 s), tiling the end of each weighted
      stage; default `stage_weights` 0 for the first stage (frozen), 0.5 for the
      intermediate ones, 1 for the final stage. Each segment starts from an
      undifferentiated warm-up state.
    - `n_starts`: starts batched with `jax.vmap`: start 0 is `schedule0`, the others random
      perturbations of it (`perturb`: Gaussian standard deviations, default
      `{"rpm": 10 rev/min, "wob": 10 kN, "t_switch": 5 s}`), projected onto the bounds.
    - `key`: a `jax.random` key (default `PRNGKey(0)`).
    - `weights`: the objective's `ObjectiveWeights`.
    - `freeze`: entries kept at `schedule0`'s values, e.g. "rpm[0]", "wob[0]" (default: the
      starting operating point, which is where the driller is), or a whole "t_switch".
    - `clip_norm`: `optax.clip_by_global_norm` threshold on the gradient (optimiser units).
    - `min_stage`, `final_stage`: switch times stay ordered with at least `min_stage` s
      between ramps, and the last ramp ends at least `final_stage` s before `t1` (default
      the final stage of `schedule0`).
    - `delta`: smooth-contact width in m; `rop_ref`: the ROP normalisation (m/s, default
      eq. 9 at `schedule0`'s first level).
    - `objective_kwargs`: more arguments of `schedule_objective` (solver, tolerances,
      `save_dt`, `bounce_measure`, `checkpoints`); `replay_kwargs`: of `replay_strategy`.
    - `progress`: print one line per step.

    After every Adam step (with `clip_by_global_norm`) the parameters are projected: levels
    clipped to `rpm_bounds`/`wob_bounds`, level differences clipped to the ramp-rate
    limits, switch times kept ordered (see `_project`), frozen entries reset. Gradients go
    through diffrax with `RecursiveCheckpointAdjoint` (see `schedule_objective`).

    Gradient blow-up: the gradient of a bouncing (chaotic) run grows roughly like
    exp(0.2-0.3 t) with the differentiated horizon (|dJ/d rpm| 0.07, 1.6e4, 1.2e9, 2.3e10
    per rev/min at 20, 50, 100, 200 s; module docstring). It is handled by (1) truncating
    every differentiated segment to `horizon` (default 5 s) after an undifferentiated
    warm-up, (2) averaging `segments` short segments per stage, (3) `clip_by_global_norm`,
    (4) the smoothing widths (`delta`, `weights`), and (5) choosing among several starts
    by the exact model.

    Returns an `OptimiseResult` (best schedule, objective history per start, final
    evaluation on the exact model).
    """
    if not isinstance(schedule0, Schedule):
        raise TypeError(f"`schedule0` must be a jaxdrill.Schedule, got {type(schedule0).__name__}.")
    for name, v in (("steps", steps), ("n_starts", n_starts)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (0 if name == "steps" else 1):
            raise ValueError(f"`{name}` must be a {'non-negative' if name == 'steps' else 'positive'} integer, got {v!r}.")
    if not (lr > 0 and clip_norm > 0):
        raise ValueError(f"`lr` and `clip_norm` must be > 0, got lr={lr!r}, clip_norm={clip_norm!r}.")
    t1 = float(t1)
    ends = _schedule_end_of_ramps(schedule0)
    last_end = float(ends[-1]) if ends.size else 0.0
    if t1 <= last_end:
        raise ValueError(f"`t1` must be after the last ramp of `schedule0` (ends at {last_end:g} s), got {t1!r}.")
    final_stage = t1 - last_end if final_stage is None else float(final_stage)
    if ends.size:
        need = min_stage * ends.size + float(np.sum(np.asarray(schedule0.ramp))) + final_stage
        if need > t1 + 1e-9:
            raise ValueError(f"`min_stage`={min_stage:g} s per stage and `final_stage`={final_stage:g} s do not fit in "
                             f"t1={t1:g} s with {ends.size} ramps.")
    if key is None:
        key = jax.random.PRNGKey(0)
    perturb = {"rpm": 10.0, "wob": 10e3, "t_switch": 5.0, **(perturb or {})}
    frozen = _frozen_masks(schedule0, freeze)
    k_changes = schedule0.t_switch.shape[0]
    if stage_weights is None:
        # The first stage's levels are frozen by default (where the driller is); the
        # intermediate stages count half, the final stage fully.
        stage_weights = (0.0,) + (0.5,) * (k_changes - 1) + (1.0,) if k_changes else (1.0,)
    stage_weights = tuple(float(v) for v in stage_weights)
    okw = dict(t1=t1, horizon=float(horizon), window=float(window), segments=int(segments),
               stage_weights=stage_weights, weights=weights, delta=delta, rop_ref=rop_ref, **(objective_kwargs or {}))
    # Check the objective's arguments once, with concrete values (clear errors).
    jax.eval_shape(lambda q: schedule_objective(q, p, schedule0, **okw), schedule_params(schedule0))

    project = lambda u: _project(u, schedule0, frozen, t1, min_stage, final_stage)  # noqa: E731

    # Starts: schedule0, then random perturbations, all projected.
    u0 = _to_u(schedule_params(schedule0))
    keys = jax.random.split(key, 3)
    starts = []
    for i in range(n_starts):
        if i == 0:
            noise = {k: jnp.zeros_like(v) for k, v in u0.items()}
        else:
            noise = {k: perturb[k] / _SCALE[k] * jax.random.normal(jax.random.fold_in(keys[j], i), u0[k].shape)
                     for j, k in enumerate(_PARAM_NAMES)}
        starts.append(project({k: u0[k] + noise[k] for k in u0}))
    u = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *starts)

    opt = optax.chain(optax.clip_by_global_norm(clip_norm), optax.adam(lr))
    mask = {k: (~frozen[k]).astype(float) for k in _PARAM_NAMES}

    def loss(u_i):
        return schedule_objective(_from_u(u_i), p, schedule0, **okw)

    @eqx.filter_jit
    def step(u, state):
        (J, aux), g = jax.vmap(jax.value_and_grad(loss, has_aux=True))(u)
        g = jax.tree_util.tree_map(lambda gi, m: jnp.where(jnp.isfinite(gi), gi, 0.0) * m, g, mask)
        gnorm = jax.vmap(_tree_norm)(g)
        upd, state = jax.vmap(opt.update)(g, state, u)
        u_new = jax.vmap(project)(optax.apply_updates(u, upd))
        return u_new, state, J, aux, gnorm

    state = jax.vmap(opt.init)(u)
    hist, gn, terms_hist = [], [], []
    t_start = time.perf_counter()
    for i in range(steps):
        u, state, J, aux, gnorm = step(u, state)
        hist.append(np.asarray(J))
        gn.append(np.asarray(gnorm))
        terms_hist.append({k: np.asarray(v) for k, v in aux.items()})
        if progress:
            print(f"  step {i + 1:3d}/{steps}: J = {np.array2string(hist[-1], precision=4)}, "
                  f"|g| = {np.array2string(gn[-1], precision=3)}", flush=True)
    # The final objective from one more `step` (its update discarded): the same compiled
    # function, so no second compilation of the objective (~15 s of CPU here).
    _, _, J, aux, _ = step(u, state)
    hist.append(np.asarray(J))
    terms_hist.append({k: np.asarray(v) for k, v in aux.items()})
    t_opt = time.perf_counter() - t_start

    # Final schedules (concrete: constructed through Schedule, so they are checked).
    finals, inits = [], []
    for i in range(n_starts):
        for store, uu in ((finals, u), (inits, jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *starts))):
            prm = {k: np.asarray(_from_u(uu)[k][i]) for k in _PARAM_NAMES}
            store.append(_concrete_schedule(schedule0, prm))

    t_start = time.perf_counter()
    ref = rop_ref if rop_ref is not None else float(
        rate_of_penetration(p.c1, p.c2, schedule0.wob[0], rpm_to_rad_s(schedule0.rpm[0])))
    ekw = dict(t1=t1, horizon=okw["horizon"], window=okw["window"], segments=okw["segments"], weights=weights, rop_ref=ref,
               objective_kwargs={"delta": delta, "stage_weights": stage_weights, **(objective_kwargs or {})}, replay_kwargs=replay_kwargs)
    evals = [evaluate_schedule(p, s, **ekw) for s in finals]
    t_eval = time.perf_counter() - t_start
    scores = [e["score"] if e["final_stage"]["result"] == SUCCESS else np.inf for e in evals]
    best = int(np.argmin(scores))
    terms = {k: np.stack([th[k] for th in terms_hist]) for k in terms_hist[0]}
    settings = dict(t1=t1, steps=steps, lr=lr, horizon=okw["horizon"], window=okw["window"], segments=okw["segments"],
                    stage_weights=stage_weights, n_starts=n_starts,
                    weights=dataclasses.asdict(weights) if dataclasses.is_dataclass(weights) else weights,
                    freeze=list(freeze), perturb=perturb, clip_norm=clip_norm, min_stage=min_stage,
                    final_stage=final_stage, delta=delta, rop_ref=ref, objective_kwargs=objective_kwargs or {},
                    replay_kwargs=replay_kwargs or {})
    return OptimiseResult(
        best=finals[best], best_index=best, schedules=finals, initial=inits,
        history=np.stack(hist), grad_norm=np.stack(gn) if gn else np.zeros((0, n_starts)), terms=terms,
        evaluations=evals, final=evals[best], evaluate_kwargs=ekw, settings=settings,
        wall_time={"optimise": t_opt, "evaluate": t_eval},
    )


def _concrete_schedule(template: Schedule, prm: dict) -> Schedule:
    # Rounding in the projection can leave a violation of ~1e-12; the checks allow 1e-9.
    kw = dict(rpm_bounds=template.rpm_bounds, wob_bounds=template.wob_bounds, max_rpm_rate=template.max_rpm_rate,
              max_wob_rate=template.max_wob_rate, max_changes=template.max_changes)
    return Schedule(rpm=prm["rpm"], wob=prm["wob"], t_switch=prm["t_switch"], ramp=np.asarray(template.ramp), **kw)


# ====================================================================== figure


def plot_schedule(p: DrillString, schedule: Schedule, traj: Trajectory, *, stages: list | None = None,
                  title: str | None = None):
    """The paper's style (Figs. 12-17): the schedule on top (Ω in rev/min and W_ob in kN),
    the responses below (z with −s_o and the off-rock spans shaded, φ̇ with Ω(t) and the
    stuck spans, r with the wall when near, and the bit force F_ob), stage boundaries as
    dashed lines and each stage's off-rock percentage written in its span.

    `traj`: the replayed run (`replay_strategy(..., return_trajectory=True)`); `stages`:
    its stage records (labels). Returns a `matplotlib.figure.Figure`.
    """
    from matplotlib.figure import Figure

    t = np.asarray(traj.t)
    ok = np.all(np.isfinite(np.asarray(traj.ys)), axis=-1)
    t = t[ok]
    rpm = np.asarray(traj.omega)[ok] * 60 / (2 * np.pi)
    wob = np.asarray(traj.wob)[ok] / 1e3
    z = 1e3 * np.asarray(traj.z)[ok]
    phid = np.asarray(traj.phi_dot)[ok]
    om = np.asarray(traj.omega)[ok]
    r = 1e3 * np.asarray(traj.r)[ok]
    fob = np.asarray(traj.F_ob)[ok] / 1e3
    off = np.asarray(traj.p_b)[ok] <= 0
    stuck = phid <= 0.05 * om
    s_o = 1e3 * float(p.s_o)
    c_w = 1e3 * (float(p.d_well) - float(p.d_co_out)) / 2

    fig = Figure(figsize=(9.0, 10.0), layout="constrained")
    axs = fig.subplots(5, 1, sharex=True, gridspec_kw={"height_ratios": [1.2, 1, 1, 1, 1]})
    ax_s, ax_z, ax_p, ax_r, ax_f = axs
    ax_s.plot(t, rpm, color="#2471a3", lw=1.4)
    ax_s.set_ylabel("Ω (rev/min)", color="#2471a3", fontsize=9)
    ax_w = ax_s.twinx()
    ax_w.plot(t, wob, color="#c0392b", lw=1.4, ls="--")
    ax_w.set_ylabel("W_ob (kN)", color="#c0392b", fontsize=9)
    ax_w.set_ylim(0, max(1.1 * float(np.max(wob)), 1.0))
    ax_s.set_ylim(0, 1.15 * float(np.max(rpm)))

    def shade(ax, mask, color):
        if not np.any(mask):
            return
        edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            ax.axvspan(t[a], t[min(b, len(t) - 1)], color=color, alpha=0.25, lw=0)

    ax_z.plot(t, z, color="#1a1a2e", lw=0.5)
    ax_z.axhline(-s_o, color="#c0392b", ls="--", lw=0.8)
    shade(ax_z, off, "#e67e22")
    ax_z.set_ylabel("z (mm)", fontsize=9)
    ax_p.plot(t, phid, color="#1a1a2e", lw=0.5)
    ax_p.plot(t, om, color="#2471a3", lw=1.0)
    shade(ax_p, stuck, "#c0392b")
    ax_p.set_ylabel("φ̇ (rad/s)", fontsize=9)
    ax_r.plot(t, r, color="#1a1a2e", lw=0.5)
    if np.max(r) >= 0.5 * c_w:
        ax_r.axhline(c_w, color="#c0392b", ls="--", lw=0.8)
    ax_r.set_ylabel("r (mm)", fontsize=9)
    ax_f.plot(t, fob, color="#1a1a2e", lw=0.5)
    ax_f.set_ylabel("F_ob (kN)", fontsize=9)
    ax_f.set_xlabel("t (s)", fontsize=9)
    bounds = sorted({float(v) for v in np.asarray(schedule.t_switch)}
                    | {float(v) for v in _schedule_end_of_ramps(schedule)})
    for ax in axs:
        for b in bounds:
            ax.axvline(b, color="#7f8c8d", ls=":", lw=0.8)
        ax.tick_params(labelsize=8)
        ax.grid(True, alpha=0.3)
    if stages:
        for st in stages:
            x = 0.5 * (st["t_start"] + st["t_end"])
            ax_z.text(x, 1.0, f"off rock {100 * st['off_rock_fraction']:.0f}%", transform=ax_z.get_xaxis_transform(),
                      ha="center", va="bottom", fontsize=8)
            w0, w1 = st["window"]
            ax_s.axvspan(w0, w1, color="#bdbdbd", alpha=0.2, lw=0)
    head = title or "Schedule and responses"
    fig.suptitle(f"{head}\nl_dp = {float(p.l_dp):g} m; shaded: off rock (z panel), stuck (φ̇ panel); "
                 "grey band on top: classification windows", fontsize=9)
    return fig
