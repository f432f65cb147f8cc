"""`tune_top_drive`: the top drive's PI gains (docs/model.md section 9) tuned by gradients.

The variables are u = (log k_p, log k_i) (positive gains, and steps that act on ratios).
The objective, averaged over a batch of operating points (vmapped), is a smooth stick-slip
measure plus a motor-torque cost:

    J = mean_points [ mean_window (φ̇/Ω − 1)²  +  torque_weight · mean_window ((T_m − T̄_m)/t_max)² ]

The first term is the variance of φ̇/Ω about the set-point (it also punishes a drive that
does not hold the set-point's mean); the second, the motor torque's swing relative to the
drive's rating, keeps "infinite gains" (a stiff drive fighting every torsional wave) from
being the answer; `t_max` itself is respected by the saturation. Each point's run starts
from the named start and is warmed up without gradient for `warmup` s under the current
gains (truncated backpropagation: only the last `horizon` s are differentiated), on the
smooth model (smooth contact and saturation). Several starts are descended by the one
driver (`descent.minimise`: optax Adam, the starts batched with `vmap`); every start's final
gains are scored on the exact model at the training points, and the best is returned with
its validation on held-out points against `stiff`, `soft_speed` and the prescribed speed
(`validate_top_drives`).

`tune_top_drive` reads as steps: check the arguments (`_check`), draw the starts, build the
objective the driver descends (`_TopDriveLoss`), descend and re-score every start
(`descent.minimise` with `_rescore`), validate the best on the held-out points, and wrap
the result once (`TuneResult`).
"""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..analysis.regime import default_t_transient, point_record
from ..model.params import DrillString
from ..model.top_drive import TopDrive
from ..model.fields import cartesian
from ..model.uncertainty import Uncertainty, check_uncertainty
from ..solve.integrate import solve_arrays
from ..solve.settings import EXACT, SMOOTH, SolveSettings
from .descent import AbstractObjective, Descent, Robust, Validation, check_types, minimise

__all__ = ["tune_top_drive", "TuneResult", "TopDriveObjective", "validate_top_drives", "points_of", "top_drive_loss",
           "VALIDATION_KEYS"]

# The tuner's descent where a `Descent` leaves a field unset (None): no gradient clipping.
DEFAULT_DESCENT = dict(steps=20, lr=0.2, n_starts=3, clip_norm=math.inf)

# what the validation reports per controller and point (Regime metrics, and the motor's)
VALIDATION_KEYS = ("stick_slip_severity", "stuck_fraction", "off_rock_fraction", "wall_contact_fraction",
                   "mean_rop", "rms_motor_torque")


def points_of(p: DrillString, grid: dict, uncertainty: Uncertainty | None = None, n: int = 8,
              seed: int = 0) -> DrillString:
    """The Cartesian product of `grid` (field -> 1-D values; rpm, wob or any numeric
    field) as one batched `DrillString` (leaves of shape (n_points,)); with `uncertainty`,
    every point times its `n` samples (default 8) drawn with `seed` (default 0;
    `Uncertainty.drill_strings`, point-major: lane i n + k is point i, sample k). Raises
    `ValueError` for an empty `grid`, and as `DrillString` and `Uncertainty.samples` do."""
    if not isinstance(grid, dict) or not grid:
        raise ValueError(f"`grid` must be a non-empty dict field -> 1-D values, got {grid!r}.")
    if uncertainty is not None:  # `samples` checks n (a positive integer)
        return check_uncertainty(uncertainty).drill_strings(p, n, seed, grid)
    return p.stacked(cartesian(grid))


def _with_gains(q: DrillString, u) -> DrillString:
    return q.replace(top_drive=q.top_drive.replace(k_p=jnp.exp(u[0]), k_i=jnp.exp(u[1])))


def top_drive_loss(u, q: DrillString, y_w, ts, horizon: float, settings: SolveSettings, torque_weight: float):
    """J of the module docstring at one operating point `q` (a `DrillString` with a top
    drive) from the warm state `y_w`, over the save times `ts` (0 to `horizon`, a float)."""
    q = _with_gains(q, u)
    sol = solve_arrays(q, y_w, ts, horizon, settings=settings, differentiated=True)
    T_m = jax.vmap(sol.field.forces)(ts, sol.ys).T_m
    sev = jnp.mean((sol.ys[:, sol.field.layout.phi_dot] / q.omega - 1.0) ** 2)
    swing = jnp.mean(((T_m - jnp.mean(T_m)) / q.top_drive.t_max) ** 2)
    return sev + torque_weight * swing


def _warm_states(u, pts, warmup, settings):
    """Every point's state after `warmup` s from its named start under the gains `u` (no
    gradient flows through it: truncated backpropagation)."""
    u = jax.lax.stop_gradient(u)

    def one(q):
        sol = solve_arrays(_with_gains(q, u), None, jnp.asarray([warmup]), warmup, settings=settings)
        return sol.ys[-1]
    return jax.lax.stop_gradient(jax.vmap(one)(pts))


class TopDriveObjective(eqx.Module):
    """The smooth objective `tune_top_drive` descends, at the gains (log k_p, log k_i),
    averaged over the training points: J = mean (φ̇/Ω − 1)² + `torque_weight` · mean
    ((T_m − mean T_m)/t_max)² over a window, on the smooth model (docs/control.md, "The
    tuning"). Each run is warmed up `warmup` s (>= 0, default 40) from the named start
    without gradient (truncated backpropagation), then differentiated over `horizon` s
    (> 0, default 20) saved every `save_dt` s (default 0.05); `torque_weight` (>= 0, default
    1) keeps infinitely stiff gains from being the answer. Each must be a finite number
    (`save_dt` > 0 too): else `ValueError` naming it, at construction."""

    horizon: float = 20.0
    warmup: float = 40.0
    save_dt: float = 0.05
    torque_weight: float = 1.0

    def __check_init__(self):
        for name, v, positive in (("horizon", self.horizon, True), ("warmup", self.warmup, False),
                                  ("save_dt", self.save_dt, True), ("torque_weight", self.torque_weight, False)):
            ok = isinstance(v, (int, float, np.number)) and np.isfinite(v) and (v > 0 if positive else v >= 0)
            if not ok:
                raise ValueError(f"`{name}` must be a finite number {'>' if positive else '>='} 0, got {v!r}.")


class _TopDriveLoss(AbstractObjective):
    """J of the module docstring at the gains u = (log k_p, log k_i), the mean over the
    lanes of `points` (operating points, times samples in a robust design)."""

    points: DrillString
    ts: jnp.ndarray
    warmup: float
    horizon: float
    settings: SolveSettings
    torque_weight: float
    free: None  # every gain is free

    def __call__(self, u):
        y_w = _warm_states(u, self.points, self.warmup, self.settings)
        per = jax.vmap(lambda q, y: top_drive_loss(u, q, y, self.ts, self.horizon, self.settings,
                                                   self.torque_weight))(self.points, y_w)
        return jnp.mean(jnp.where(jnp.isfinite(per), per, 1e3)), {}  # a failed point must not poison the step

    def project(self, u):
        return u  # the log-gains are unconstrained


@eqx.filter_jit
def _exact_records(pts, ts, t1, t_transient, settings):
    """Per point: the exact model's `Regime` record over the window and the RMS motor torque."""
    def one(q):
        sol = solve_arrays(q, None, ts, t1, settings=settings)
        rec = point_record(sol.field, ts, sol.ys, sol.code, sol.stats["num_steps"], t_transient)
        T_m = jax.vmap(sol.field.forces)(ts, sol.ys).T_m
        return rec, jnp.sqrt(jnp.mean(T_m**2))
    return jax.vmap(one)(pts)


def validate_top_drives(p: DrillString, grid: dict, drives: dict, *, t1: float = 300.0, t_transient: float = 100.0,
                        save_dt: float = 0.05, settings: SolveSettings = EXACT, uncertainty: Uncertainty | None = None,
                        n: int = 32, seed: int = 1) -> dict:
    """Each controller of `drives` (name -> `TopDrive` or None, the prescribed speed) at the
    points of `grid` (`points_of`), exact model, from `p.start`, window t >= `t_transient`
    (s) of a run to `t1` (s) saved every `save_dt` s. With `uncertainty`: at every point,
    `n` samples of it drawn with `seed` (held-out when training used another), the same
    samples for every controller.
    Returns name -> {key: (n_points,) or (n_points n,) array} for `VALIDATION_KEYS`, plus
    `result`."""
    ts = jnp.asarray(np.linspace(t_transient, t1, int(round((t1 - t_transient) / save_dt)) + 1))
    out = {}
    for name, td in drives.items():
        pts = points_of(p.replace(top_drive=td), grid, uncertainty, n, seed)
        rec, rms = _exact_records(pts, ts, t1, t_transient, settings)
        row = {k: np.asarray(rec.metrics[k]) for k in VALIDATION_KEYS[:-1]}
        row["rms_motor_torque"] = np.asarray(rms)
        row["result"] = np.asarray(rec.result)
        out[name] = row
    return out


class TuneResult(eqx.Module):
    """What `tune_top_drive` returns (built once; immutable).

    - `top_drive`: the tuned `TopDrive`, the start whose final gains scored best on the
      exact model; `best_index`: that start.
    - `history`: the smooth objective, (steps + 1, n_starts); `gains`: (k_p, k_i) in SI
      units (N m s/rad, N m/rad), (steps + 1, n_starts, 2); `grad_norm`: the gradient's
      norm on (log k_p, log k_i), (steps, n_starts).
    - `scores`: (n_starts,) each start's final gains' mean stick-slip severity on the exact
      model at the training points (and samples, in a robust design).
    - `validation`: `validate_top_drives` at the held-out points (tuned, soft_speed, stiff,
      prescribed), or None; `start`: the named start of every run; `time_s`: the descent's
      seconds (compilation included).
    """

    top_drive: TopDrive
    best_index: int
    history: np.ndarray
    gains: np.ndarray
    grad_norm: np.ndarray
    scores: np.ndarray
    validation: dict | None
    start: str
    time_s: float

    def summary(self) -> str:
        td = self.top_drive
        lines = [f"tuned top drive: k_p = {float(td.k_p):.4g} N m s/rad, k_i = {float(td.k_i):.4g} N m/rad "
                 f"(start {self.start!r}; {self.history.shape[0] - 1} steps x {self.history.shape[1]} starts, "
                 f"{self.time_s:.0f} s)"]
        if self.validation:
            lines.append(f"held-out points, means: {'controller':>12s} "
                         + " ".join(f"{_HEADS[k][0]:>22s}" for k in VALIDATION_KEYS))
            for name, row in self.validation.items():
                lines.append(f"{'':23s} {name:>12s} "
                             + " ".join(f"{_HEADS[k][1] * np.mean(row[k]):22.4g}" for k in VALIDATION_KEYS))
        return "\n".join(lines)


# VALIDATION_KEYS in the summary's table: (header with the unit, factor to it)
_HEADS = {"stick_slip_severity": ("severity (-)", 1.0), "stuck_fraction": ("stuck (-)", 1.0),
          "off_rock_fraction": ("off rock (-)", 1.0), "wall_contact_fraction": ("wall contact (-)", 1.0),
          "mean_rop": ("mean ROP (m/h)", 3600.0), "rms_motor_torque": ("RMS motor torque (kN m)", 1e-3)}


def _check(p, objective, descent, train, validation, robust):
    check_types((("p", p, DrillString), ("objective", objective, TopDriveObjective), ("descent", descent, Descent),
                 ("train", train, SolveSettings), ("validation", validation, Validation)), robust)


def _exact_window(validation: Validation) -> dict:
    """The exact runs' horizon and window of `validation` for the top drive (s): `t1`
    default 300 s, `t_transient` default min(100 s, t1/2)."""
    t1 = 300.0 if validation.t1 is None else float(validation.t1)
    return dict(t1=t1, t_transient=float(default_t_transient(t1, validation.t_transient)),
                settings=validation.settings)


def _finals(base: TopDrive, u) -> list:
    """The `TopDrive` of every start's log-gains `u` (n_starts, 2)."""
    return [base.replace(k_p=float(g[0]), k_i=float(g[1])) for g in np.exp(np.asarray(u))]


def _training_samples(robust: Robust | None) -> dict:
    """`points_of`'s sample arguments of the training lanes: none, or `robust`'s."""
    return {} if robust is None else dict(uncertainty=robust.uncertainty, n=robust.n, seed=robust.seed)


def _rescore(p, grid, base, window, robust, u):
    """`minimise`'s re-scoring: each start's final gains on the exact model at the training
    points (and samples): the mean stick-slip severity."""
    scored = validate_top_drives(p, grid, {str(i): td for i, td in enumerate(_finals(base, u))}, **window,
                                 **_training_samples(robust))
    return [np.mean(row["stick_slip_severity"]) for row in scored.values()], None


def tune_top_drive(p: DrillString, grid: dict, *, start: str = "rest",
                   objective: TopDriveObjective = TopDriveObjective(),
                   descent: Descent = Descent(),
                   train: SolveSettings = SMOOTH, validation: Validation = Validation(),
                   robust: Robust | None = None) -> TuneResult:
    """Tune the top drive's gains (k_p, k_i) by gradients of a smooth stick-slip objective
    (`TopDriveObjective`), score every start on the exact model and validate the best.

    - `p`: the string (its `top_drive`, default `TopDrive.soft_speed(p)`, gives `j_td`,
      `t_max` and the first start); `grid`: the training operating points, field -> 1-D
      values, their Cartesian product (e.g. {"rpm": [20, 40], "wob": [40e3, 60e3]}).
    - `start`: the named start of every run ("rest": the string at rest, the set-point
      stepping up at t = 0; the model is multistable, so the result is for that start).
    - `objective`: the warm-up, window and torque weight (`TopDriveObjective`: 40 s, 20 s
      saved every 0.05 s, weight 1).
    - `descent`: the descent on (log k_p, log k_i) (`Descent`: 20 Adam steps of 0.2, no
      clipping, 3 starts: soft_speed's gains, then log-uniform draws within x/÷ 10 of them
      by `numpy.random.default_rng(descent.seed)`), all starts batched with `jax.vmap`.
    - `train`: the training solves (default `SMOOTH`).
    - `validation`: the exact runs (`Validation`: `t1` default 300 s, `t_transient` default
      min(100 s, t1/2), `settings` default `EXACT`) that score every start at the training
      points, and, with `points`, validate the best against soft_speed, stiff and the
      prescribed speed there.
    - `robust`: a `Robust` design, or None: every training point runs under `robust.n`
      samples of the uncertain fields (`points_of`), the objective is the mean over points
      and samples, and the starts are scored over the same samples; the validation then
      uses `validation.n` held-out samples (`validation.held_out_seed(robust)`: default
      the training seed + 1) at every held-out point.

    Returns a `TuneResult`.
    """
    _check(p, objective, descent, train, validation, robust)
    descent = descent.with_defaults(**DEFAULT_DESCENT)
    p = p.replace(start=start)
    base = p.top_drive if p.top_drive is not None else TopDrive.soft_speed(p)
    p = p.replace(top_drive=base)
    u_first = np.log([float(base.k_p), float(base.k_i)])
    rng = np.random.default_rng(descent.seed)
    u0 = np.vstack([u_first] + [u_first + rng.uniform(-np.log(10), np.log(10), 2) for _ in range(descent.n_starts - 1)])
    horizon = float(objective.horizon)
    ts = jnp.asarray(np.linspace(0.0, horizon, int(round(horizon / objective.save_dt)) + 1))
    loss = _TopDriveLoss(points=points_of(p, grid, **_training_samples(robust)), ts=ts,
                         warmup=float(objective.warmup), horizon=horizon, settings=train,
                         torque_weight=float(objective.torque_weight), free=None)
    window = _exact_window(validation)
    run = minimise(loss, jnp.asarray(u0), descent, functools.partial(_rescore, p, grid, base, window, robust))
    best = _finals(base, run.u)[run.best_index]
    table = None
    if validation.points is not None:
        held = {} if robust is None else dict(uncertainty=robust.uncertainty, n=validation.n,
                                              seed=validation.held_out_seed(robust))
        table = validate_top_drives(p, validation.points, {"tuned": best, "soft_speed": TopDrive.soft_speed(p),
                                                           "stiff": TopDrive.stiff(p), "prescribed": None},
                                    **window, **held)
    return TuneResult(top_drive=best, best_index=run.best_index, history=run.history, gains=np.exp(run.params),
                      grad_norm=run.grad_norm, scores=run.scores, validation=table, start=start,
                      time_s=run.wall_time["descend"])
