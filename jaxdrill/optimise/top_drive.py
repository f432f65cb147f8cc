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
smooth model (smooth contact and saturation). Several starts are descended with optax Adam
side by side (vmapped); every start's final gains are scored on the exact model at the
training points, and the best is returned with its validation on held-out points against
`stiff`, `soft_speed` and the prescribed speed (`validate_top_drives`).
"""

from __future__ import annotations

import dataclasses
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..analysis.regime import point_record
from ..model.params import DrillString
from ..model.top_drive import TopDrive
from ..model.fields import cartesian
from ..model.uncertainty import Uncertainty, check_uncertainty
from ..solve.integrate import solve_arrays
from ..solve.settings import EXACT, SMOOTH, SolveSettings

__all__ = ["tune_top_drive", "TuneResult", "validate_top_drives", "points_of", "top_drive_loss", "VALIDATION_KEYS"]

# what the validation reports per controller and point (Regime metrics, and the motor's)
VALIDATION_KEYS = ("stick_slip_severity", "stuck_fraction", "off_rock_fraction", "wall_contact_fraction",
                   "mean_rop", "rms_motor_torque")


def points_of(p: DrillString, grid: dict, uncertainty: Uncertainty | None = None, n: int = 8,
              sample_seed: int = 0) -> DrillString:
    """The Cartesian product of `grid` (field -> 1-D values; rpm, wob or any numeric
    field) as one batched `DrillString` (leaves of shape (n_points,)); with `uncertainty`,
    every point times its `n` samples (`Uncertainty.drill_strings`, point-major: lane
    i n + k is point i, sample k)."""
    if not isinstance(grid, dict) or not grid:
        raise ValueError(f"`grid` must be a non-empty dict field -> 1-D values, got {grid!r}.")
    if uncertainty is not None:  # `samples` checks n (a positive integer)
        return check_uncertainty(uncertainty).drill_strings(p, n, sample_seed, grid)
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
    gradient flows through it)."""
    def one(q):
        sol = solve_arrays(_with_gains(q, u), None, jnp.asarray([warmup]), warmup, settings=settings)
        return sol.ys[-1]
    return jax.lax.stop_gradient(jax.vmap(one)(pts))


@eqx.filter_jit
def _value_and_grad(u, pts, warmup, ts, horizon, settings, torque_weight):
    y_w = _warm_states(u, pts, warmup, settings)

    def loss(uu):
        per = jax.vmap(lambda q, y: top_drive_loss(uu, q, y, ts, horizon, settings, torque_weight))(pts, y_w)
        return jnp.mean(jnp.where(jnp.isfinite(per), per, 1e3))  # a failed point must not poison the step
    return jax.value_and_grad(loss)(u)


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
                        n: int = 32, sample_seed: int = 1) -> dict:
    """Each controller of `drives` (name -> `TopDrive` or None, the prescribed speed) at the
    points of `grid` (`points_of`), exact model, from `p.start`, window t ≥ `t_transient`.
    With `uncertainty`: at every point, `n` samples of it (`sample_seed`; held-out when
    training used another), the same samples for every controller.
    Returns name -> {key: (n_points,) or (n_points n,) array} for `VALIDATION_KEYS`, plus
    `result`."""
    ts = jnp.asarray(np.linspace(t_transient, t1, int(round((t1 - t_transient) / save_dt)) + 1))
    out = {}
    for name, td in drives.items():
        pts = points_of(p.replace(top_drive=td), grid, uncertainty, n, sample_seed)
        rec, rms = _exact_records(pts, ts, t1, t_transient, settings)
        row = {k: np.asarray(rec.metrics[k]) for k in VALIDATION_KEYS[:-1]}
        row["rms_motor_torque"] = np.asarray(rms)
        row["result"] = np.asarray(rec.result)
        out[name] = row
    return out


@dataclasses.dataclass
class TuneResult:
    """What `tune_top_drive` returns: `top_drive` (the tuned `TopDrive`, the start whose final
    gains scored best on the exact model), `history` (steps + 1, n_starts) of the smooth
    objective, `gains` (steps + 1, n_starts, 2) of (k_p, k_i) in SI units, `scores`
    (n_starts,) the exact model's mean stick-slip severity at the training points,
    `validation` (`validate_top_drives` on the held-out points: tuned, soft_speed, stiff,
    prescribed) or None, `start` (the named start of every run) and `time_s` (the descent,
    compilation included)."""

    top_drive: TopDrive
    history: np.ndarray
    gains: np.ndarray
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
            lines.append(f"{'controller':>12s} " + " ".join(f"{k:>22s}" for k in VALIDATION_KEYS))
            for name, row in self.validation.items():
                lines.append(f"{name:>12s} " + " ".join(f"{np.mean(row[k]):22.4g}" for k in VALIDATION_KEYS))
        return "\n".join(lines)


def _check(p, n_starts, steps, horizon, warmup, lr):
    if not isinstance(p, DrillString):
        raise TypeError(f"`p` must be a jaxdrill.DrillString, got {type(p).__name__}.")
    for name, v, lo in (("n_starts", n_starts, 1), ("steps", steps, 0)):
        if int(v) != v or v < lo:
            raise ValueError(f"`{name}` must be an integer >= {lo}, got {v!r}.")
    for name, v in (("horizon", horizon), ("lr", lr)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"`{name}` must be a finite number > 0, got {v!r}.")
    if not (np.isfinite(warmup) and warmup >= 0):
        raise ValueError(f"`warmup` must be a finite time >= 0 s, got {warmup!r}.")


def _descend(u0, steps, lr, args, progress):
    opt = optax.adam(lr)
    state = jax.vmap(opt.init)(u0)
    u, hist, gains = u0, [], []
    for k in range(int(steps) + 1):
        vals, grads = zip(*(_value_and_grad(u[i], *args) for i in range(u.shape[0])))
        hist.append(np.asarray(vals))
        gains.append(np.exp(np.asarray(u)))
        if progress:
            print(f"tune_top_drive: step {k}/{steps}, objective {np.min(hist[-1]):.4g} (best start)", flush=True)
        if k == steps:
            break
        g = jnp.stack(grads)
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        upd, state = jax.vmap(opt.update)(g, state)
        u = u + upd
    return np.stack(hist), np.stack(gains)


def tune_top_drive(p: DrillString, grid: dict, *, start: str = "rest", n_starts: int = 3, steps: int = 20,
                   lr: float = 0.2, horizon: float = 20.0, warmup: float = 40.0, save_dt: float = 0.05,
                   torque_weight: float = 1.0, settings: SolveSettings = SMOOTH, validate: dict | None = None,
                   validate_t1: float = 300.0, validate_t_transient: float = 100.0, seed: int = 0,
                   uncertainty: Uncertainty | None = None, n: int = 8, sample_seed: int = 0, validate_n: int = 32,
                   progress: bool = False) -> TuneResult:
    """Tune the top drive's gains (k_p, k_i) by gradients (module docstring).

    - `p`: the string (its `top_drive`, default `TopDrive.soft_speed(p)`, gives `j_td`,
      `t_max` and the first start); `grid`: the training operating points, field -> 1-D
      values, their Cartesian product (e.g. {"rpm": [20, 40], "wob": [40e3, 60e3]}).
    - `start`: the named start of every run ("rest": the string at rest, the set-point
      stepping up at t = 0; the model is multistable, so the result is for that start).
    - `n_starts`, `steps`, `lr`: starts (soft_speed's gains, then log-uniform draws within
      ×/÷ 10 of them, by `seed`), Adam steps and step size on (log k_p, log k_i).
    - `warmup`, `horizon`, `save_dt` (s): the undifferentiated warm-up, the differentiated
      window and its save spacing; `settings`: the training solve (default `SMOOTH`).
    - `torque_weight`: the weight of the motor-torque swing.
    - `validate`: held-out points (a grid like `grid`) for `validate_top_drives` over
      `validate_t1` s (window from `validate_t_transient`), or None.
    - `uncertainty`, `n`, `sample_seed`: a robust design: every training point runs under
      `n` samples of the uncertain fields (`points_of`), the objective is the mean over
      points and samples, and the starts are scored over the same samples; the validation
      then uses `validate_n` held-out samples (seed `sample_seed + 1`) at every point.

    Returns a `TuneResult`.
    """
    _check(p, n_starts, steps, horizon, warmup, lr)
    p = p.replace(start=start)
    base = p.top_drive if p.top_drive is not None else TopDrive.soft_speed(p)
    p = p.replace(top_drive=base)
    u_first = np.log([float(base.k_p), float(base.k_i)])
    rng = np.random.default_rng(seed)
    u0 = np.vstack([u_first] + [u_first + rng.uniform(-np.log(10), np.log(10), 2) for _ in range(n_starts - 1)])
    ts = jnp.asarray(np.linspace(0.0, horizon, int(round(horizon / save_dt)) + 1))
    t0 = time.perf_counter()
    train = points_of(p, grid, uncertainty, n, sample_seed)
    hist, gains = _descend(jnp.asarray(u0), steps, lr, (train, float(warmup), ts, float(horizon), settings,
                                                       float(torque_weight)), progress)
    t_opt = time.perf_counter() - t0
    finals = [base.replace(k_p=float(g[0]), k_i=float(g[1])) for g in gains[-1]]
    scored = validate_top_drives(p, grid, {str(i): td for i, td in enumerate(finals)}, t1=validate_t1,
                                 t_transient=validate_t_transient, uncertainty=uncertainty, n=n,
                                 sample_seed=sample_seed)
    scores = np.array([np.mean(scored[str(i)]["stick_slip_severity"]) for i in range(len(finals))])
    best = finals[int(np.nanargmin(scores))]
    table = None
    if validate is not None:
        table = validate_top_drives(p, validate, {"tuned": best, "soft_speed": TopDrive.soft_speed(p),
                                                  "stiff": TopDrive.stiff(p), "prescribed": None},
                                    t1=validate_t1, t_transient=validate_t_transient, uncertainty=uncertainty,
                                    n=validate_n, sample_seed=sample_seed + 1)
    return TuneResult(top_drive=best, history=hist, gains=gains, scores=scores, validation=table, start=start,
                      time_s=t_opt)
