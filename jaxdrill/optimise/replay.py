"""Replaying operating schedules on the exact model, stage by stage, and the paper's two
hand-made mitigation strategies (section 5, Figs. 12 and 16).

`replay_strategy` simulates a `Schedule` (`jd.simulate`, exact contact by default) and
classifies each stage (the interval between two ramps) after its transient (by default
its last half, up to 100 s): off-rock fraction, whirl, stick-slip, mean ROP.
"""

from __future__ import annotations

from typing import Sequence

import equinox as eqx
import jax
import numpy as np

from ..analysis.regime import STICK_TOL, Regime, classify, default_t_transient
from ..model.params import DrillString
from ..model.schedule import Schedule
from ..solve.results import Trajectory
from ..solve.settings import SolveSettings
from ..solve.integrate import simulate
from ..solve.memory import check_save_memory

__all__ = ["replay_strategy", "Stage", "paper_strategy_rpm", "paper_strategy_rpm_wob", "PAPER_RPM_START",
           "PAPER_RPM_LOW", "PAPER_RPM_FINAL", "PAPER_WOB", "PAPER_WOB_HIGH", "DEFAULT_STAGE", "DEFAULT_RAMP"]

# The paper's values (section 4.3), SI units.
PAPER_RPM_START = 45.0  # rev/min
PAPER_RPM_LOW = 20.0
PAPER_RPM_FINAL = 40.0
PAPER_WOB = 66.72e3  # N
PAPER_WOB_HIGH = 88.96e3  # N (also the mechanical WOB limit used unless stated)
DEFAULT_STAGE = 150.0  # s per stage
DEFAULT_RAMP = 10.0  # s per ramp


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


def _end_index(t: np.ndarray, t_end: float) -> int:
    return int(np.searchsorted(t, t_end + 1e-9, side="right"))


class Stage(eqx.Module):
    """One stage of a replayed schedule (`replay_strategy`): where it lies, its levels, and
    what the exact model did there.

    - `index`: the stage's number (stage k holds level k of the schedule).
    - `t_start`, `t_end` (s): the stage's interval; `window` (s, s): its classified part.
    - `rpm` (rev/min), `wob` (N): the mean table speed and W_ob over the stage; `max_wob`
      (N): the highest W_ob up to the stage's end.
    - `regime`: the `Regime` record (`jd.classify`) of the run up to `t_end` over `window`:
      the flags, `metrics` (SI units: fractions 0-1, `mean_rop` in m/s, `mse` in Pa, ...)
      and `result`, the run's result code (0 = success); numpy scalars.
    """

    index: int
    t_start: float
    t_end: float
    window: tuple[float, float]
    rpm: float
    wob: float
    max_wob: float
    regime: Regime

    def to_dict(self) -> dict:
        """Plain Python values (JSON records): the fields, `regime` as `Regime.to_dict()`."""
        return dict(index=self.index, t_start=self.t_start, t_end=self.t_end, window=list(self.window), rpm=self.rpm,
                    wob=self.wob, max_wob=self.max_wob, regime=self.regime.to_dict())


def _stage_record(k, start, end, w0, tr: Trajectory, p: DrillString, stick_tol: float) -> Stage:
    t = np.asarray(tr.t)
    i1 = _end_index(t, end)
    # Classify the run up to the stage's end over t >= w0: exactly what classify gives for
    # a run that stops at `end` (the samples before w0 only matter for peak detection).
    reg = classify(tr.take(slice(0, i1)), p, t_transient=float(w0), stick_tol=stick_tol)
    in_stage = (t >= start - 1e-9) & (t <= end + 1e-9)
    omega = np.asarray(tr.omega)[in_stage]
    wob = np.asarray(tr.wob)[in_stage]
    return Stage(index=k, t_start=float(start), t_end=float(end), window=(float(w0), float(end)),
                 rpm=float(np.mean(omega)) * 60.0 / (2 * np.pi), wob=float(np.mean(wob)),
                 max_wob=float(np.max(np.asarray(tr.wob)[:i1])),  # N, up to the stage's end
                 regime=jax.tree_util.tree_map(lambda a: np.asarray(a)[()], reg))


def replay_strategy(
    p: DrillString,
    schedule: Schedule,
    *,
    t1: float,
    stages: Sequence[tuple[float, float]] | None = None,
    t_transient: float | None = None,
    save_dt: float = 0.01,
    stick_tol: float = STICK_TOL,
    y0=None,
    start: str | None = None,
    settings: SolveSettings | None = None,
    return_trajectory: bool = False,
    **shortcuts,
):
    """Simulate `schedule` up to `t1` (s) with `jd.simulate` and classify each stage: the
    one way to get per-stage records of a schedule.

    **Arguments**

    - `p`: the `DrillString` (its `rpm`, `wob` are replaced by the schedule's).
    - `schedule`: a `Schedule`; `t1` (s) must lie after its last ramp.
    - `stages`: the stages as `(t_start, t_end)` pairs in s; default the intervals between
      ramps (stage k holds level k, `Schedule.stage_intervals(t1)`).
    - `t_transient`: the discarded start (s) of each stage, relative to the stage's start:
      stage k is classified over `[t_start + t_transient, t_end]` (at most its last sample);
      default `jaxdrill.analysis.default_t_transient(t_end − t_start)` = min(100 s, half the
      stage) (the axial mode decays in ~80 s, so a level change needs time to show its
      regime).
    - `save_dt`: save spacing in s (time fractions are sample fractions).
    - `stick_tol`: φ̇ ≤ stick_tol·Ω counts as stuck.
    - `y0` or `start`: the state at t = 0, as in `jd.simulate` (default `p.start`,
      docs/model.md section 5).
    - `settings`: the solve (default `EXACT`, the validation model), or its fields as
      keyword shortcuts (`contact="smooth"`, `rtol=`, ...), as in `jd.simulate`.

    Returns a tuple of `Stage` records, one per stage: its interval, classified `window`,
    mean levels, `max_wob` and its `Regime` (`stage.regime.metrics["off_rock_fraction"]`,
    `stage.regime.bit_bounce`, `stage.regime.result`, ...). With `return_trajectory=True`,
    returns `(stages, trajectory)`. Raises `TypeError` if `schedule` is not a `Schedule`,
    `ValueError` for a `t1` before the last ramp's end, stages outside [0, t1], a negative
    `t_transient` or a `save_dt` that is not a time > 0 (and as `simulate` does).
    """
    if not isinstance(schedule, Schedule):
        raise TypeError(f"`schedule` must be a jaxdrill.Schedule, got {type(schedule).__name__}.")
    t1 = float(t1)
    last = float(np.max(schedule.ramp_ends())) if schedule.t_switch.shape[0] else 0.0
    if not np.isfinite(t1) or t1 <= last:
        raise ValueError(f"`t1` must be after the schedule's last ramp (ends at {last:g} s), got {t1!r}.")
    if stages is None:
        stages = schedule.stage_intervals(t1)
    else:
        stages = [(float(a), float(b)) for a, b in stages]
        for a, b in stages:
            if not (0 <= a < b <= t1):
                raise ValueError(f"`stages` must be (t_start, t_end) pairs with 0 <= t_start < t_end <= t1, got ({a}, {b}).")
    if t_transient is not None and not (t_transient >= 0):
        raise ValueError(f"`t_transient` must be >= 0 s or None, got {t_transient!r}.")
    if not (np.isfinite(save_dt) and save_dt > 0):
        raise ValueError(f"`save_dt` must be a time > 0 s, got {save_dt!r}.")
    n = int(round(t1 / save_dt)) + 1
    check_save_memory(n, 1, "replay_strategy", f"shorten `t1` ({t1:g} s) or pass a coarser `save_dt` ({save_dt:g} s)")
    ts = np.linspace(0.0, t1, n)
    tr = simulate(p, t1=t1, ts=ts, y0=y0, start=start, schedule=schedule, settings=settings, **shortcuts)
    out = _stage_records(tr, p, stages, t_transient, stick_tol)
    return (out, tr) if return_trajectory else out


def _stage_records(tr: Trajectory, p: DrillString, stages, t_transient, stick_tol) -> tuple[Stage, ...]:
    """`replay_strategy`'s per-stage records of the simulated run `tr`; `stages`:
    (t_start, t_end) pairs in s; `t_transient`: s from each stage's start, or None."""
    out = []
    for k, (a, b) in enumerate(stages):
        w0 = min(a + default_t_transient(b - a, t_transient), b)
        out.append(_stage_record(k, a, b, w0, tr, p, stick_tol))
    return tuple(out)
