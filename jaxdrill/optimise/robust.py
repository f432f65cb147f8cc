"""Designs under uncertain parameters (docs/uncertainty.md): a schedule's final stage on
the exact model over a batch of parameter samples, and the held-out validation that puts a
nominally and a robustly optimised design side by side.

A design tuned at nominal values may fail next door; `optimise_schedule(...,
robust=Robust(u, n=...))` and `tune_top_drive(..., robust=Robust(u, n=...))` minimise the
mean of their objectives over `n` samples of `u` (vmapped; the samples are
`u.drill_strings(p, n, seed)`). What counts is how the designs do on samples they were not
trained on:
`validate_schedules` replays each design on `n` held-out samples (another seed: an
independent scrambled Sobol' sequence) with exact contact and reports the distribution
(`quantile_table`: mean, median, 90th percentile, worst) of each final-stage measure.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..analysis.regime import default_t_transient, point_record
from ..model.params import DrillString
from ..model.schedule import Schedule
from ..model.uncertainty import Uncertainty, check_uncertainty
from ..solve.integrate import solve_arrays
from ..solve.settings import EXACT, SolveSettings

__all__ = ["final_stage_records", "validate_schedules", "quantile_table", "ROBUST_KEYS"]

# the final-stage measures reported per sample (`Regime.metrics` names)
ROBUST_KEYS = ("off_rock_fraction", "stick_slip_severity", "stuck_fraction", "wall_contact_fraction", "mean_rop")


@eqx.filter_jit
def _final_stage(batch, schedule, ts, t1, w0, settings):
    def one(q):
        sol = solve_arrays(q, None, ts, t1, schedule, settings)
        return point_record(sol.field, ts, sol.ys, sol.code, sol.stats["num_steps"], w0)
    return jax.vmap(one)(batch)


def _window(schedule: Schedule, t1: float, t_transient, save_dt: float):
    """The final stage's classified window as `replay_strategy` takes it: the save times
    (s) of a run saved every `save_dt` s from 0 that lie in [w0, t1], and w0."""
    a, b = schedule.stage_intervals(t1)[-1]
    w0 = min(a + default_t_transient(b - a, t_transient), b)
    ts = np.linspace(0.0, t1, int(round(t1 / save_dt)) + 1)
    return ts[ts >= w0 - 1e-9], w0


def final_stage_records(batch: DrillString, schedule: Schedule, *, t1: float, t_transient: float | None = None,
                        save_dt: float = 0.01, settings: SolveSettings = EXACT) -> dict:
    """The final stage of `schedule` (to `t1` s) at every lane of `batch` (a stacked
    `DrillString`, e.g. `Uncertainty.drill_strings`), from each lane's named start: one
    vmapped solve. The stage is classified over its window as in `replay_strategy`
    (default: its last half, up to 100 s). Returns key -> (n,) arrays for `ROBUST_KEYS`
    (fractions 0-1, severity, mean ROP in m/s), `bit_bounce`, `stick_slip`, `whirl`
    (flags) and `result` (the solver's codes: 0 = success). Raises `TypeError` if
    `schedule` is not a `Schedule` and `ValueError` if `batch` is not stacked."""
    if not isinstance(schedule, Schedule):
        raise TypeError(f"`schedule` must be a jaxdrill.Schedule, got {type(schedule).__name__}.")
    if jnp.ndim(batch.rpm) != 1:
        raise ValueError("`batch` must be a stacked DrillString (every field of shape (n,)): use "
                         "DrillString.stacked or Uncertainty.drill_strings.")
    ts, w0 = _window(schedule, float(t1), t_transient, save_dt)
    rec = _final_stage(batch, schedule, jnp.asarray(ts), float(t1), float(w0), settings)
    out = {k: np.asarray(rec.metrics[k]) for k in ROBUST_KEYS}
    out.update(bit_bounce=np.asarray(rec.bit_bounce), stick_slip=np.asarray(rec.stick_slip),
               whirl=np.asarray(rec.whirl), result=np.asarray(rec.result))
    return out


def validate_schedules(p: DrillString, designs: dict, uncertainty: Uncertainty, *, t1: float, n: int = 64,
                       seed: int = 1, t_transient: float | None = None, save_dt: float = 0.01,
                       settings: SolveSettings = EXACT) -> dict:
    """Each schedule of `designs` (name -> `Schedule`) on the same `n` held-out samples of
    `uncertainty` (drawn with `seed`; train on another) and at the nominal `p`, exact model
    by default. Returns name -> {"samples": `final_stage_records` (n,), "nominal": the same
    at `p` (floats)}; `quantile_table` summarises it."""
    check_uncertainty(uncertainty)
    drawn = uncertainty.samples(n, seed)
    # the nominal string as one more lane of the same batch: one compiled solve for both
    batch = p.stacked({k: np.append(v, float(p.get(k))) for k, v in drawn.items()})
    out = {}
    for name, s in designs.items():
        rec = final_stage_records(batch, s, t1=t1, t_transient=t_transient, save_dt=save_dt, settings=settings)
        out[name] = {"samples": {k: v[:-1] for k, v in rec.items()},
                     "nominal": {k: float(v[-1]) for k, v in rec.items()}}
    return out


def quantile_table(validation: dict, keys=("off_rock_fraction", "stick_slip_severity")) -> dict:
    """name -> key -> {"nominal", "mean", "median", "p90", "max"} of a validation
    (`validate_schedules`, or `validate_top_drives` with an uncertainty: name -> key ->
    array), over its successful samples; `failed`: how many lanes failed."""
    table = {}
    for name, row in validation.items():
        samples = row.get("samples", row)
        ok = np.asarray(samples["result"]) == 0
        entry = {"failed": int(np.sum(~ok))}
        for k in keys:
            v = np.asarray(samples[k], dtype=float)[ok]
            entry[k] = {"mean": float(np.mean(v)), "median": float(np.median(v)),
                        "p90": float(np.quantile(v, 0.9)), "max": float(np.max(v))} if v.size else {}
            if "nominal" in row:
                entry[k]["nominal"] = row["nominal"][k]
        table[name] = entry
    return table
