"""The differentiable objective of a schedule: smooth bit-bounce, stick-slip and whirl
penalties minus a drilling-efficiency term, plus a penalty of the schedule's constraint
violations, through short smooth-contact solves (see `schedule_objective`).

`schedule_objective` reads as steps: check the arguments and place the segments
(`_plan`), solve the warm-up that gives the segments their start states
(`_start_states`), solve the differentiated segments (`_solve_segments`), and take the
terms over their measured windows (`_terms`).

Why the segments are short (gradients of a chaotic run grow with the differentiated
horizon), why both adjoints are discrete ones, and what a gradient costs against a forward
evaluation: docs/performance.md, "Gradient cost" (`benchmarks/gradient_cost.py`).
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..analysis.measures import BOUNCE_MEASURES, ObjectiveWeights, smooth_terms
from ..analysis.regime import default_t_transient
from ..model.contact import cutting
from ..model.inputs import AbstractInput
from ..model.params import DrillString
from ..model.schedule import Schedule
from ..model.vector_field import initial_state
from ..solve.results import RESULTS
from ..solve.settings import SMOOTH, SolveSettings, resolve_settings
from ..solve.integrate import solve_arrays

__all__ = ["schedule_objective", "expected_objective", "schedule_params", "with_params", "reference_rop", "violation_penalty"]


def schedule_params(schedule: Schedule) -> dict:
    """The differentiable parameters of `schedule`: `{"rpm": (K+1,) rev/min, "wob": (K+1,)
    N, "t_switch": (K,) s}` (ramp durations and limits stay with the schedule). Raises
    `TypeError` if `schedule` is not a `Schedule`."""
    if not isinstance(schedule, Schedule):
        raise TypeError(f"`schedule` must be a jaxdrill.Schedule, got {type(schedule).__name__}.")
    return {"rpm": schedule.rpm, "wob": schedule.wob, "t_switch": schedule.t_switch}


def with_params(template: Schedule, params: dict) -> Schedule:
    """`template` with its levels and switch times replaced by `params`, without the
    construction checks (so a finite-difference probe at a bound does not raise; the
    violations are penalised instead)."""
    return eqx.tree_at(
        lambda s: (s.rpm, s.wob, s.t_switch), template,
        (jnp.asarray(params["rpm"], float), jnp.asarray(params["wob"], float),
         jnp.asarray(params["t_switch"], float)),
    )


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


def reference_rop(p: DrillString, schedule: Schedule):
    """The ROP normalisation of the objective (m/s): eq. 9 at the schedule's first level."""
    om0, w0 = schedule(jnp.asarray(0.0))
    return cutting(p, om0, w0)[0]


def violation_penalty(s: Schedule):
    """Σ (v_k / scale_k)² over `Schedule.violation_dict()`: squared, so that its gradient is
    zero on the boundary (the projection puts levels exactly on their bounds, where the
    subgradient of max(x, 0) that JAX takes, 1/2, would otherwise push them inwards)."""
    v = s.violation_dict()
    scale = {"finite": 1.0, "rpm_bounds": 1.0, "wob_bounds": 1e3, "ramp": 1.0, "t_switch": 1.0,
             "max_rpm_rate": s.max_rpm_rate, "max_wob_rate": s.max_wob_rate}
    return sum((v[k] / scale[k]) ** 2 for k in v)


def schedule_objective(
    params: dict,
    p: DrillString,
    template: Schedule,
    *,
    t1: float,
    horizon: float | None = None,
    t_transient: float | None = None,
    segments: int = 1,
    stage_weights: Sequence[float] | None = None,
    stage_ends: Sequence[float] | None = None,
    weights: ObjectiveWeights = ObjectiveWeights(),
    bounce_measure: str = "indicator",
    rop_ref=None,
    y0=None,
    save_dt: float = 0.02,
    settings: SolveSettings | None = None,
    **shortcuts,
):
    """Differentiable objective of a schedule's levels and switch times (smooth contact).

    `J = Σ_k stage_weights[k] (bounce·B_k + stick_slip·S_k + whirl·R_k − rop·ROP_k/ROP_ref)
    + violation·V`, each stage's terms the means over the save times of its segments'
    measured windows (`ObjectiveWeights` holds the weights and widths):
    B: mean sigmoid(−p_b/w_b), the smooth fraction of time off the rock (p_b = z − s_o
    sin(n_b φ)), or with `bounce_measure="depth"` mean w_b·softplus(−p_b/w_b)/s_o;
    S: mean w_s·softplus((tol − φ̇/Ω)/w_s), the smooth stick-slip shortfall;
    R: mean w_r·softplus((r − c_w)/w_r)/e_o, the smooth wall penetration (whirl);
    ROP: mean of eq. 9 at the scheduled Ω(t), W_ob(t), over ROP_ref (m/s: `rop_ref`, or
    eq. 9 at the template's first level); V: the sum of squared, normalised
    `Schedule.violation_dict()` entries (`violation_penalty`).

    **Arguments**

    - `params`: `{"rpm": (K+1,) rev/min, "wob": (K+1,) N, "t_switch": (K,) s}`, e.g.
      `schedule_params(schedule)`; every entry is differentiable. `p`: the `DrillString`;
      `template`: a `Schedule` of the same shape (ramp durations and limits). `t1`: end of
      the run (s).
    - `horizon` (s, default `t1`): the length of each differentiated segment.
      `t_transient` (s, default `jaxdrill.analysis.default_t_transient(horizon)` =
      min(100 s, horizon/2)): the discarded start of each segment, which is measured over
      its last `window = horizon − t_transient` s. `segments` (default 1): segments per
      weighted stage, `window` s apart, so their windows tile the stage's last
      `segments · window` s. A segment that starts after t = 0 starts from the state of an
      undifferentiated warm-up solve (`stop_gradient`, truncated backpropagation; module
      docstring), so its gradient only sees its own `horizon` seconds.
    - `stage_weights` (default: the final stage only): one weight ≥ 0 per stage (K+1). The
      final stage's segments end at `t1`; an earlier stage k with a weight > 0 gets its
      own, ending where its ramp starts (the schedule's `t_switch[k]`, not
      differentiated, or `stage_ends[k]` s if given; a segment that would start before
      t = 0 starts there, shorter). So the intermediate levels, which act long before the
      final stage, get a gradient too.
    - `weights`: an `ObjectiveWeights`; `y0`: the state at t = 0 (default docs/model.md
      section 5); `save_dt`: sample spacing of the windows (s).
    - `settings`: the solves (default `SMOOTH`: Dopri5, rtol 1e-7, atol 1e-9, smooth
      contact of width `delta` = 1e-4 m), or its fields as keyword shortcuts. The
      segments' step budget is `settings.steps_for(horizon, differentiated=True)`;
      `settings.adjoint` says how they are differentiated: None (default) or "discrete"
      by jaxdrill's discrete adjoint, a diffrax adjoint by that one (same J either way;
      docs/performance.md, "Gradient cost", compares their costs).

    Returns `(J, aux)`: `aux` holds the final (last weighted) stage's terms (`bounce`,
    `stick_slip`, `whirl`, `rop` in m/s, `rop_ratio`), `violation`, `stage_bounce` (the
    bounce term of each weighted stage) and the solver's result `code` (0 = success; a
    failed solve gives a finite but meaningless J, so check it).
    """
    plan = _plan(template, t1, horizon, t_transient, segments, stage_weights, stage_ends, bounce_measure)
    settings = resolve_settings(settings, SMOOTH, shortcuts)
    s = with_params(template, params)
    y_init = initial_state(p, s) if y0 is None else jnp.asarray(y0, float)
    y_starts, starts, code = _start_states(p, s, y_init, plan, settings)
    ys, ts, seg_codes = _solve_segments(p, s, y_starts, starts, plan, save_dt, settings)
    code = jnp.where(code == RESULTS.SUCCESS, jnp.max(seg_codes), code)
    return _terms(p, template, s, ys, ts, plan, weights, bounce_measure, rop_ref, code)


def expected_objective(params: dict, batch: DrillString, template: Schedule, **kwargs):
    """The mean of `schedule_objective` over the lanes of `batch` (a stacked `DrillString`,
    e.g. `Uncertainty.drill_strings(p, n, seed)`: n parameter samples), vmapped: the robust
    objective of `optimise_schedule(..., robust=Robust(...))`. `kwargs` are
    `schedule_objective`'s; pass `rop_ref` (the nominal string's), or each lane normalises
    its ROP by its own. Returns `(J, aux)` with `aux` the terms' means over the lanes and
    the worst `code`. Raises `ValueError` if `batch` is not stacked (fields of shape (n,))."""
    if jnp.ndim(batch.rpm) != 1:
        raise ValueError("`batch` must be a stacked DrillString (every field of shape (n,)): use "
                         "DrillString.stacked or Uncertainty.drill_strings.")
    J, aux = jax.vmap(lambda q: schedule_objective(params, q, template, **kwargs))(batch)
    return jnp.mean(J), {k: (jnp.max(v) if k == "code" else jnp.mean(v, axis=0)) for k, v in aux.items()}


class _Plan(NamedTuple):
    """Where `schedule_objective` measures (checked, concrete): segment length, discarded
    start and measured window (s), segments per weighted stage, the stages' weights, the
    weighted stages (`groups`, increasing), the number of changes K, `stage_ends` (s or
    None), the segments' offsets from their stage's end (s) and the final stage's segment
    starts (s; empty if the final stage has no weight)."""

    horizon: float
    t_transient: float
    window: float
    segments: int
    stage_weights: tuple
    groups: list
    k_changes: int
    stage_ends: tuple | None
    offsets: np.ndarray
    final_starts: np.ndarray


def _plan(template, t1, horizon, t_transient, segments, stage_weights, stage_ends, bounce_measure) -> _Plan:
    """Check `schedule_objective`'s arguments (`ValueError` naming the argument) and place
    the segments."""
    t1 = float(t1)
    horizon = t1 if horizon is None else float(horizon)
    if not (0 < horizon <= t1):
        raise ValueError(f"`horizon` must be in (0, t1={t1:g}] s, got {horizon!r}.")
    t_tr = float(default_t_transient(horizon, t_transient))
    if not (0 <= t_tr < horizon):
        raise ValueError(f"`t_transient` must be in [0, horizon={horizon:g}) s, got {t_transient!r}.")
    window = horizon - t_tr
    segments = int(segments)
    if segments < 1:
        raise ValueError(f"`segments` must be >= 1, got {segments}.")
    if bounce_measure not in BOUNCE_MEASURES:
        raise ValueError(f"`bounce_measure` must be 'indicator' or 'depth', got {bounce_measure!r}.")
    k_changes = template.t_switch.shape[0]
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
    final_starts = np.zeros(0)
    if groups[-1] == k_changes:  # the final stage's segments end at t1, t1 − window, ...
        st = t1 - offsets - horizon
        if st[-1] < -1e-9:
            raise ValueError(f"`segments` must fit: {segments} segments of {horizon:g} s, {window:g} s apart, "
                             f"ending at t1 = {t1:g} s, would start at {float(st[-1]):g} s (before t = 0).")
        final_starts = np.maximum(st, 0.0)
    return _Plan(horizon, t_tr, window, segments, stage_weights, groups, k_changes, stage_ends, offsets, final_starts)


def _start_states(p, s: Schedule, y_init, plan: _Plan, settings: SolveSettings):
    """The segments' start states and times (s), and the warm-up's result code.

    The segments come in the order of `plan.groups`: the earlier stages' first, whose ends
    lie where their ramps start (the schedule's own switch times, or `stage_ends`; the
    placement is not differentiated: it says where to measure, not what), then the final
    stage's. A segment starting at t = 0 keeps the gradient of `y_init`; every other one
    starts from one warm-up solve that is not differentiated (truncation, module docstring)."""
    final_starts = plan.final_starts
    traced_ends = []
    for k in plan.groups:
        if k != plan.k_changes:
            base = plan.stage_ends[k] if plan.stage_ends is not None else jax.lax.stop_gradient(s.t_switch[k])
            traced_ends.append(base - plan.offsets)
    n_traced = sum(e.shape[0] for e in traced_ends)
    code = jnp.asarray(RESULTS.SUCCESS)
    warm = []  # start times solved by the warm-up
    if n_traced:
        warm.append(jnp.maximum(jnp.concatenate(traced_ends) - plan.horizon, 0.0))
    later = final_starts[final_starts > 0]
    if later.size:
        warm.append(jnp.asarray(later))
    y_traced, y_later = None, None
    if warm:
        tw = jnp.concatenate(warm)
        order = jnp.argsort(tw)
        warm_up = solve_arrays(p, jax.lax.stop_gradient(y_init), tw[order], jnp.max(tw), jax.lax.stop_gradient(s),
                               settings)
        ys_w = jax.lax.stop_gradient(warm_up.ys)[jnp.argsort(order)]
        code = warm_up.code
        y_traced, y_later = ys_w[:n_traced], ys_w[n_traced:]
    y_starts, t_starts = [], []
    if n_traced:
        y_starts.append(y_traced)
        t_starts.append(tw[:n_traced])
    if final_starts.size:
        later_i = iter(range(later.size))
        rows = [y_later[next(later_i)] if st > 0 else y_init for st in final_starts]
        y_starts.append(jnp.stack(rows))
        t_starts.append(jnp.asarray(final_starts))
    return jnp.concatenate(y_starts), jnp.concatenate(t_starts), code


def _segment(y_a, t_a, *, p, s, ts_local, horizon, settings):
    """One differentiated segment: the solve of `horizon` s from `y_a` at t = `t_a` (s),
    saved at `ts_local` (s after `t_a`). Returns `(ys, code)`."""
    sol = solve_arrays(p, y_a, ts_local, horizon, _Shifted(s, t_a), settings, differentiated=True)
    return sol.ys, sol.code


def _solve_segments(p, s: Schedule, y_starts, starts, plan: _Plan, save_dt: float, settings: SolveSettings):
    """Every segment, from its start state, saved every ~`save_dt` s over its measured
    window: `(ys, ts, codes)`, shapes (n_seg, n, 9), (n_seg, n) (absolute times, s) and
    (n_seg,), differentiated by `settings.adjoint` (`run_field`)."""
    n = int(round(plan.window / save_dt)) + 1
    ts_local = jnp.linspace(plan.t_transient, plan.horizon, n)
    segment = functools.partial(_segment, p=p, s=s, ts_local=ts_local, horizon=plan.horizon, settings=settings)
    if y_starts.shape[0] == 1:
        # One segment: no vmap (a batched while loop costs more than a plain one).
        ys, codes = jax.tree_util.tree_map(lambda a: a[None], segment(y_starts[0], starts[0]))
    else:
        ys, codes = jax.vmap(segment)(y_starts, starts)
    return ys, starts[:, None] + ts_local[None, :], codes


def _terms(p, template: Schedule, s: Schedule, ys, ts, plan: _Plan, w: ObjectiveWeights, bounce_measure, rop_ref,
           code):
    """`(J, aux)` of `schedule_objective` from the segments' states `ys` at the times `ts`
    (s): each weighted stage's terms over its segments, weighted and summed, plus the
    violation penalty."""
    omega, wob = jax.vmap(jax.vmap(s))(ts)
    bounce, stick, whirl = smooth_terms(ys, omega, p, w, bounce_measure)
    rop = cutting(p, omega, wob)[0]
    if rop_ref is None:
        rop_ref = reference_rop(p, template)
    rop_ref = jax.lax.stop_gradient(jnp.maximum(jnp.asarray(rop_ref, float), 1e-6))
    J = 0.0
    per_stage = []
    for i, k in enumerate(plan.groups):
        sl = slice(i * plan.segments, (i + 1) * plan.segments)
        terms = {"bounce": jnp.mean(bounce[sl]), "stick_slip": jnp.mean(stick[sl]), "whirl": jnp.mean(whirl[sl]),
                 "rop": jnp.mean(rop[sl])}
        J = J + plan.stage_weights[k] * (w.bounce * terms["bounce"] + w.stick_slip * terms["stick_slip"]
                                         + w.whirl * terms["whirl"] - w.rop * terms["rop"] / rop_ref)
        per_stage.append(terms)
    viol = violation_penalty(s)
    J = J + w.violation * viol
    final = per_stage[-1]
    aux = {**final, "rop_ratio": final["rop"] / rop_ref, "violation": viol, "code": code,
           "stage_bounce": jnp.stack([t["bounce"] for t in per_stage])}
    return J, aux
