"""`optimise_schedule`: the schedule objective (`objective.py`) descended by the one
driver (`descent.minimise`: optax Adam, several starts batched with `vmap`, projection onto
the schedule's bounds after every step, `projection.py`), and every start's final schedule
scored on the exact model (`_evaluate`: the objective and `replay_strategy`).

How the optimiser copes with the gradients of chaotic bouncing runs, which grow like
exp(0.2-0.3 t) with the differentiated horizon (measurements in `objective.py`): (1) it
never differentiates the whole run: each segment starts from the state of an
undifferentiated warm-up solve (`stop_gradient`, truncated backpropagation) and only
`horizon` seconds (default 5 s) are differentiated; (2) many short segments (default 8
per stage) average the noisy per-segment gradients; (3) the gradient is clipped by global
norm; (4) the smoothing widths (`train.delta`, and the indicator widths of
`ObjectiveWeights`) can be widened; (5) every stage after the first gets its own segments
(`stage_weights`), so the intermediate levels, which decide which attractor the final
stage lands on, get a gradient too; (6) several starts are batched and the best is chosen
on the exact model. What drives the levels out of a chaotic bouncing band is then mostly
the deterministic drilling-efficiency term (ROP of eq. 9 depends only on the schedule),
while the bounce term acts as a margin where the run stays on the rock; the exact-model
evaluation is the arbiter.

`optimise_schedule` reads as steps: check the arguments (`_check_arguments`,
`_objective_arguments`), draw the starts (`_starts`), build the objective the driver
descends (`_ScheduleLoss`), descend and re-score every start on the exact model
(`descent.minimise` with `_rescore`), score `schedule0` itself (`_start_score`), and wrap
the result once (`OptimiseResult`).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..analysis.measures import BOUNCE_MEASURES, ObjectiveWeights
from ..analysis.regime import default_t_transient
from ..model.params import DrillString
from ..model.schedule import Schedule
from ..solve.results import RESULTS, Trajectory
from ..solve.settings import SMOOTH, SolveSettings
from .descent import AbstractObjective, Descent, Robust, Validation, check_types, minimise
from .objective import expected_objective, reference_rop, schedule_objective, schedule_params
from .projection import PARAM_NAMES, SCALE, from_u, frozen_masks, project, to_u
from .replay import Stage, replay_strategy
from .robust import final_stage_records

__all__ = ["optimise_schedule", "OptimiseResult", "Evaluation", "ScheduleObjective", "SearchSpace", "DEFAULT_DESCENT"]

# The schedule optimiser's descent where a `Descent` leaves a field unset (None).
DEFAULT_DESCENT = dict(steps=30, lr=0.3, n_starts=4, clip_norm=1.0)

DEFAULT_PERTURB = {"rpm": 10.0, "wob": 10e3, "t_switch": 5.0}  # rev/min, N, s


class ScheduleObjective(eqx.Module):
    """The smooth objective `optimise_schedule` descends: `schedule_objective`'s arguments
    but `t1`, the template and the solve settings (its docstring has the details).

    - `horizon` (s, default 5), `t_transient` (s, default min(100 s, horizon/2) = 2.5 s),
      `segments` (default 8): `segments` differentiated segments of `horizon` s per
      weighted stage, each measured after its first `t_transient` s.
    - `stage_weights`: one weight >= 0 per stage; default 0 for the first stage (frozen by
      default), 0.5 for the intermediate ones, 1 for the final stage.
    - `weights`: an `ObjectiveWeights`; `rop_ref` (m/s, default eq. 9 at `schedule0`'s
      first level); `bounce_measure` ("indicator", the default, or "depth"); `save_dt` (s,
      default 0.02): the spacing of the measured samples.

    Checked at construction: `ValueError` naming the field for a time or rate that is not
    finite and positive, `segments` < 1 or an unknown `bounce_measure`; `TypeError` for
    `weights` that are not an `ObjectiveWeights`.
    """

    horizon: float = 5.0
    t_transient: float | None = None
    segments: int = 8
    stage_weights: tuple | None = None
    weights: ObjectiveWeights = ObjectiveWeights()
    rop_ref: float | None = None
    bounce_measure: str = "indicator"
    save_dt: float = 0.02

    def __check_init__(self):
        if not (np.isfinite(self.horizon) and self.horizon > 0):
            raise ValueError(f"`horizon` must be a time > 0 s, got {self.horizon!r}.")
        if isinstance(self.segments, bool) or not isinstance(self.segments, (int, np.integer)) or self.segments < 1:
            raise ValueError(f"`segments` must be an integer >= 1, got {self.segments!r}.")
        if not isinstance(self.weights, ObjectiveWeights):
            raise TypeError(f"`weights` must be an ObjectiveWeights, got {type(self.weights).__name__}.")
        if self.rop_ref is not None and not (np.isfinite(self.rop_ref) and self.rop_ref > 0):
            raise ValueError(f"`rop_ref` must be a rate > 0 m/s or None, got {self.rop_ref!r}.")
        if self.bounce_measure not in BOUNCE_MEASURES:
            raise ValueError(f"`bounce_measure` must be one of {BOUNCE_MEASURES}, got {self.bounce_measure!r}.")
        if not (np.isfinite(self.save_dt) and self.save_dt > 0):
            raise ValueError(f"`save_dt` must be a time > 0 s, got {self.save_dt!r}.")


class SearchSpace(eqx.Module):
    """Where `optimise_schedule` searches.

    - `freeze`: entries kept at `schedule0`'s values, e.g. "rpm[0]", "wob[0]" (default: the
      starting operating point, where the driller is), or a whole "t_switch".
    - `perturb`: the Gaussian standard deviations of the random starts, name -> value
      (rev/min, N, s; default 10 rev/min, 10 kN, 5 s; given entries replace those).
    - `min_stage`, `final_stage` (s): switch times stay ordered with at least `min_stage` s
      between ramps (default 20 s), and the last ramp ends at least `final_stage` s before
      `t1` (default: the final stage of `schedule0`).

    Checked at construction (`ValueError` naming the field): `freeze` a sequence of entry
    names, `perturb` keys among "rpm", "wob", "t_switch" with values >= 0, times >= 0.
    """

    freeze: tuple = ("rpm[0]", "wob[0]")
    perturb: dict | None = None
    min_stage: float = 20.0
    final_stage: float | None = None

    def __check_init__(self):
        if isinstance(self.freeze, str) or not all(isinstance(f, str) for f in self.freeze):
            raise ValueError(f"`freeze` must be a sequence of entries like 'rpm[0]', got {self.freeze!r}.")
        bad = {k: v for k, v in (self.perturb or {}).items() if k not in DEFAULT_PERTURB or not (v >= 0)}
        if bad:
            raise ValueError(f"`perturb` must map {sorted(DEFAULT_PERTURB)} to standard deviations >= 0, got {bad!r}.")
        if not (np.isfinite(self.min_stage) and self.min_stage >= 0):
            raise ValueError(f"`min_stage` must be a time >= 0 s, got {self.min_stage!r}.")
        if self.final_stage is not None and not (np.isfinite(self.final_stage) and self.final_stage >= 0):
            raise ValueError(f"`final_stage` must be a time >= 0 s or None, got {self.final_stage!r}.")

    @property
    def perturbation(self) -> dict:
        """The starts' standard deviations, every entry filled in."""
        return {**DEFAULT_PERTURB, **(self.perturb or {})}


def _exact_score(m, weights: ObjectiveWeights, rop_ref: float):
    """The objective's weights applied to the exact model's final-stage measures `m`
    (a `Regime`'s metrics, or `final_stage_records`' arrays): what chooses the best start."""
    return (weights.bounce * m["off_rock_fraction"] + weights.stick_slip * m["stuck_fraction"]
            + weights.whirl * m["wall_contact_fraction"] - weights.rop * m["mean_rop"] / rop_ref)


class Evaluation(eqx.Module):
    """One start's final schedule, evaluated.

    - `objective`: J of the smooth objective (`schedule_objective` with the run's arguments,
      `OptimiseResult.settings`, and the `train` settings, at the nominal string); `terms`:
      its terms (floats); `code`: its solver result (0 = success).
    - `stages`: `replay_strategy` on the exact model over the whole run (the
      `validation` settings), `Stage` records; `final_stage`: the last.
    - `score`: the objective's weights on the exact final stage: bounce·off-rock fraction +
      stick_slip·stuck fraction + whirl·wall-contact fraction − rop·mean ROP/ROP_ref.
    - robust designs only (else None): `samples`, the final stage over the training samples
      (`final_stage_records`), and `sample_score`, the mean of the score over them (inf if
      a lane failed), which then chooses the best.
    """

    objective: float
    terms: dict
    code: int
    stages: tuple
    score: float
    samples: dict | None = None
    sample_score: float | None = None

    @property
    def final_stage(self) -> Stage:
        return self.stages[-1]


class OptimiseResult(eqx.Module):
    """What `optimise_schedule` returns (built once; immutable).

    - `best`: the best `Schedule` (lowest `scores` among the starts' final schedules);
      `best_index`: its start; `trajectory`: its replay on the exact model (the
      `Trajectory` behind `final.stages`, e.g. for `plots.plot_schedule`).
    - `schedules`: every start's final schedule; `initial`: every start's first schedule.
    - `history`: objective per step and start, shape (steps + 1, n_starts) (row i is the
      objective of the parameters after i updates; the last row is the final schedules');
      `grad_norm`: the unclipped gradient norm per step and start, (steps, n_starts);
      `terms`: each objective term's history, (steps + 1, n_starts).
    - `evaluations`: every start's final schedule evaluated (`Evaluation`); `final`: the
      best's. For a saved `best`, `replay_strategy(p, best, t1=t1, settings=...)`
      reproduces `final.stages`, and `schedule_objective` with the arguments in `settings`
      reproduces `final.objective`.
    - `scores`: what chose the best, per start: the exact score (`Evaluation.score`, inf
      where the replay failed), or with `robust=` the mean exact score over the training
      samples (`Evaluation.sample_score`).
    - `start_score`: `schedule0`'s own score, in the same sense: the best is chosen among the
      optimised schedules only, so compare (`summary()` warns where the best does not beat it).
    - `settings`: the arguments used, as plain values; `wall_time`: seconds
      ({"optimise", "evaluate"}).
    """

    schedules: tuple
    initial: tuple
    best_index: int
    trajectory: Trajectory
    history: np.ndarray
    grad_norm: np.ndarray
    terms: dict
    evaluations: tuple
    scores: np.ndarray
    start_score: float
    settings: dict
    wall_time: dict

    @property
    def best(self) -> Schedule:
        return self.schedules[self.best_index]

    @property
    def final(self) -> Evaluation:
        return self.evaluations[self.best_index]

    def summary(self) -> str:
        h = self.history
        lines = [f"optimise_schedule: {h.shape[1]} starts x {h.shape[0] - 1} steps "
                 f"({self.wall_time['optimise']:.1f} s optimising, {self.wall_time['evaluate']:.1f} s evaluating)"]
        for i, (s, e) in enumerate(zip(self.schedules, self.evaluations)):
            m = e.final_stage.regime.metrics
            mark = "*" if i == self.best_index else " "
            lines.append(
                f" {mark} start {i}: J {h[0, i]:+.4f} -> {h[-1, i]:+.4f}; rpm {np.round(np.asarray(s.rpm), 2).tolist()}, "
                f"wob kN {np.round(np.asarray(s.wob) / 1e3, 2).tolist()}, t_switch {np.round(np.asarray(s.t_switch), 1).tolist()}; "
                f"exact final stage: off rock {100 * m['off_rock_fraction']:.1f}%, stuck {100 * m['stuck_fraction']:.1f}%, "
                f"wall {100 * m['wall_contact_fraction']:.1f}%, ROP {3600 * m['mean_rop']:.2f} m/h (score {e.score:+.4f})")
        key = "exact score" if self.settings["robust"] is None else "mean exact score over the training samples"
        best = float(self.scores[self.best_index])
        lines.append(f"   schedule0 itself: {key} {self.start_score:+.4f} (best {best:+.4f})")
        if best > self.start_score:
            lines.append("   warning: no optimised schedule beats schedule0 on the exact model: keep schedule0, or "
                         "change the objective's weights or horizon (the smooth training segments may not see it)")
        return "\n".join(lines)


class _ScheduleLoss(AbstractObjective):
    """The objective the driver descends: `schedule_objective` of the parameters in the
    optimiser's units (`projection.to_u`), or with `over_samples` its mean over the lanes of
    the stacked `p` (`expected_objective`: chosen by `robust=`, never by a shape)."""

    p: DrillString
    template: Schedule
    kwargs: dict
    frozen: dict
    free: dict
    bounds: tuple
    over_samples: bool = eqx.field(static=True)

    def __call__(self, u):
        f = expected_objective if self.over_samples else schedule_objective
        return f(from_u(u), self.p, self.template, **self.kwargs)

    def project(self, u):
        return project(u, self.template, self.frozen, *self.bounds)


def optimise_schedule(p: DrillString, schedule0: Schedule, *, t1: float,
                      objective: ScheduleObjective = ScheduleObjective(), search: SearchSpace = SearchSpace(),
                      descent: Descent = Descent(), train: SolveSettings = SMOOTH,
                      validation: Validation = Validation(), robust: Robust | None = None) -> OptimiseResult:
    """Optimise the levels and switch times of `schedule0` by gradient descent through the
    smooth-contact solver, from `descent.n_starts` starts at once, and score every start's
    final schedule on the exact model.

    **Arguments**

    - `p`: the `DrillString`; `schedule0`: the first guess (its shape, ramps and limits are
      kept); `t1`: end of the run in s (after the last ramp).
    - `objective`: the smooth objective's arguments (`ScheduleObjective`: segments of 5 s,
      8 per stage, the default `ObjectiveWeights`).
    - `search`: frozen entries, the starts' perturbations and the switch times' spacing
      (`SearchSpace`).
    - `descent`: the descent (`Descent`: 30 Adam steps at `lr` 0.3 in the optimiser's
      units, 10 rev/min, 10 kN, 10 s per unit, so a level moves by up to ~3 rev/min or 3 kN
      a step; gradients clipped to global norm 1; 4 starts: start 0 is `schedule0`, the
      others Gaussian perturbations of it drawn with `jax.random.PRNGKey(descent.seed)`,
      projected onto the bounds).
    - `train`: the `SolveSettings` of the differentiated objective (default `SMOOTH`;
      `train.adjoint` chooses its adjoint).
    - `validation`: the exact replays that score the starts (`Validation`: `settings`,
      default `EXACT`; `t_transient`, each stage's discarded start; `t1` must be None or
      `t1`; no `points`: validate on held-out samples with `validate_schedules`).
    - `robust`: a `Robust` design, or None: the objective is the mean of the schedule
      objective over `robust.n` samples (`robust.drill_strings(p)`, vmapped beside the
      starts; ROP normalised by the nominal `rop_ref`), and the best start is the one with
      the lowest mean exact score over those samples.

    After every step the parameters are projected (`projection.project`): levels clipped
    to `rpm_bounds`/`wob_bounds`, level differences to the ramp-rate limits, switch times
    kept ordered, frozen entries reset.

    Returns an `OptimiseResult` (best schedule and its exact replay, objective history per
    start, final evaluations on the exact model).
    """
    bounds = _check_arguments(p, schedule0, t1, objective, search, descent, train, validation, robust)
    descent = descent.with_defaults(**DEFAULT_DESCENT)
    kwargs = _objective_arguments(p, schedule0, bounds[0], objective, train)
    frozen = frozen_masks(schedule0, search.freeze)
    u0 = _starts(schedule0, descent.n_starts, jax.random.PRNGKey(descent.seed), search.perturbation, frozen, bounds)
    batch = None if robust is None else robust.drill_strings(p)
    # rop_ref as an array: traced, so another drill string does not recompile the step.
    loss = _ScheduleLoss(p=p if batch is None else batch, template=schedule0,
                         kwargs=dict(kwargs, rop_ref=jnp.asarray(kwargs["rop_ref"]), settings=train), frozen=frozen,
                         free={k: (~frozen[k]).astype(float) for k in PARAM_NAMES}, bounds=bounds,
                         over_samples=robust is not None)
    run = minimise(loss, u0, descent, functools.partial(_rescore, p, schedule0, kwargs, train, validation, batch))
    finals, evaluations, trajectories = run.evaluations
    initial = _schedules(schedule0, jax.tree_util.tree_map(np.asarray, u0))
    t0 = time.perf_counter()
    start_score = _start_score(p, initial[0], kwargs, validation, batch)
    record = dict(kwargs, weights=dataclasses.asdict(kwargs["weights"]), train=train.to_dict(),
                  descent=descent.to_dict(),
                  search=dict(freeze=list(search.freeze), perturb=search.perturbation, min_stage=bounds[1],
                              final_stage=bounds[2]),
                  validation=validation.to_dict(), robust=None if robust is None else robust.to_dict())
    return OptimiseResult(
        schedules=finals, initial=initial, best_index=run.best_index, trajectory=trajectories[run.best_index],
        history=run.history, grad_norm=run.grad_norm, terms=run.aux, evaluations=evaluations, scores=run.scores,
        start_score=start_score, settings=record,
        wall_time={"optimise": run.wall_time["descend"],
                   "evaluate": run.wall_time["rescore"] + time.perf_counter() - t0},
    )


def _check_arguments(p, schedule0, t1, objective, search, descent, train, validation, robust) -> tuple:
    """`optimise_schedule`'s checks on concrete values: `bounds` = (t1, min_stage,
    final_stage), in s, the arguments of `projection.project` (`final_stage` filled in)."""
    check_types((("p", p, DrillString), ("schedule0", schedule0, Schedule), ("objective", objective, ScheduleObjective),
                 ("search", search, SearchSpace), ("descent", descent, Descent), ("train", train, SolveSettings),
                 ("validation", validation, Validation)), robust)
    if validation.points is not None:
        raise ValueError("`validation.points` are tune_top_drive's held-out points; validate a schedule on held-out "
                         "samples with validate_schedules.")
    t1 = float(t1)
    if validation.t1 is not None and float(validation.t1) != t1:
        raise ValueError(f"`validation.t1` must be None or t1 ({t1:g} s): a schedule is replayed over its own run, "
                         f"got {validation.t1!r}.")
    ends = schedule0.ramp_ends()
    last_end = float(ends[-1]) if ends.size else 0.0
    if t1 <= last_end:
        raise ValueError(f"`t1` must be after the last ramp of `schedule0` (ends at {last_end:g} s), got {t1!r}.")
    min_stage = float(search.min_stage)
    final_stage = t1 - last_end if search.final_stage is None else float(search.final_stage)
    if ends.size:
        need = min_stage * ends.size + float(np.sum(np.asarray(schedule0.ramp))) + final_stage
        if need > t1 + 1e-9:
            raise ValueError(f"`min_stage`={min_stage:g} s per stage and `final_stage`={final_stage:g} s do not fit in "
                             f"t1={t1:g} s with {ends.size} ramps.")
    return t1, min_stage, final_stage


def _objective_arguments(p, schedule0, t1, objective: ScheduleObjective, train) -> dict:
    """The keyword arguments of `schedule_objective` (all but `settings`), written once:
    the training objective, the evaluations and the record all use them. Checked once,
    with concrete values (clear errors)."""
    k_changes = schedule0.t_switch.shape[0]
    stage_weights = objective.stage_weights
    if stage_weights is None:
        # The first stage's levels are frozen by default (where the driller is); the
        # intermediate stages count half, the final stage fully.
        stage_weights = (0.0,) + (0.5,) * (k_changes - 1) + (1.0,) if k_changes else (1.0,)
    horizon = float(objective.horizon)
    rop_ref = objective.rop_ref
    kwargs = dict(t1=t1, horizon=horizon, t_transient=float(default_t_transient(horizon, objective.t_transient)),
                  segments=int(objective.segments), stage_weights=tuple(float(v) for v in stage_weights),
                  weights=objective.weights,
                  rop_ref=float(reference_rop(p, schedule0)) if rop_ref is None else float(rop_ref),
                  bounce_measure=objective.bounce_measure, save_dt=float(objective.save_dt))
    jax.eval_shape(lambda q: schedule_objective(q, p, schedule0, settings=train, **kwargs), schedule_params(schedule0))
    return kwargs


def _starts(schedule0, n_starts, key, perturb, frozen, bounds):
    """The starts in the optimiser's units, stacked: `schedule0`, then random
    perturbations of it (standard deviations `perturb`), all projected."""
    u0 = to_u(schedule_params(schedule0))
    keys = jax.random.split(key, 3)
    starts = []
    for i in range(n_starts):
        if i == 0:
            noise = {k: jnp.zeros_like(v) for k, v in u0.items()}
        else:
            noise = {k: perturb[k] / SCALE[k] * jax.random.normal(jax.random.fold_in(keys[j], i), u0[k].shape)
                     for j, k in enumerate(PARAM_NAMES)}
        starts.append(project({k: u0[k] + noise[k] for k in u0}, schedule0, frozen, *bounds))
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *starts)


@eqx.filter_jit
def _objective_jit(params, p, template, kw):
    return schedule_objective(params, p, template, **kw)


def _evaluate(p, schedule: Schedule, kwargs: dict, train, validation: Validation, batch) -> tuple[Evaluation, Any]:
    """A schedule's `Evaluation` and its exact replay's `Trajectory`."""
    J, aux = _objective_jit(schedule_params(schedule), p, schedule, dict(kwargs, settings=train))
    stages, traj = replay_strategy(p, schedule, t1=kwargs["t1"], t_transient=validation.t_transient,
                                   settings=validation.settings, return_trajectory=True)
    score = float(_exact_score(stages[-1].regime.metrics, kwargs["weights"], kwargs["rop_ref"]))
    samples = sample_score = None
    if batch is not None:
        samples = final_stage_records(batch, schedule, t1=kwargs["t1"], t_transient=validation.t_transient,
                                      settings=validation.settings)
        sample_score = _mean_score(samples, kwargs)
    terms = {k: (np.asarray(v).tolist() if np.ndim(v) else float(v)) for k, v in aux.items() if k != "code"}
    return Evaluation(objective=float(J), terms=terms, code=int(aux["code"]), stages=stages, score=score,
                      samples=samples, sample_score=sample_score), traj


def _mean_score(records: dict, kwargs: dict) -> float:
    """The mean exact score over the lanes of `final_stage_records` (inf if one failed)."""
    if not np.all(records["result"] == RESULTS.SUCCESS):
        return np.inf
    return float(np.mean(_exact_score(records, kwargs["weights"], kwargs["rop_ref"])))


def _rescore(p, schedule0, kwargs, train, validation, batch, u) -> tuple[list, tuple]:
    """`minimise`'s re-scoring: every start's final schedule (concrete: constructed through
    `Schedule`, so they are checked) evaluated; the scores that choose the best, and
    `(schedules, evaluations, trajectories)`."""
    finals = _schedules(schedule0, u)
    evaluations, trajectories = zip(*(_evaluate(p, s, kwargs, train, validation, batch) for s in finals))
    if batch is not None:
        scores = [e.sample_score for e in evaluations]
    else:
        scores = [e.score if e.final_stage.regime.result == RESULTS.SUCCESS else np.inf for e in evaluations]
    return scores, (finals, tuple(evaluations), trajectories)


def _start_score(p, s: Schedule, kwargs: dict, validation: Validation, batch) -> float:
    """The score of `schedule0` itself (the first start, unperturbed), in the sense of
    `OptimiseResult.scores`."""
    if batch is not None:
        return _mean_score(final_stage_records(batch, s, t1=kwargs["t1"], t_transient=validation.t_transient,
                                               settings=validation.settings), kwargs)
    stage = replay_strategy(p, s, t1=kwargs["t1"], t_transient=validation.t_transient,
                            settings=validation.settings)[-1]
    if stage.regime.result != RESULTS.SUCCESS:
        return np.inf
    return float(_exact_score(stage.regime.metrics, kwargs["weights"], kwargs["rop_ref"]))


def _schedules(template: Schedule, u) -> tuple:
    """The stacked parameters `u` (optimiser's units, numpy) as concrete schedules."""
    prm = from_u(u)
    n = prm["rpm"].shape[0]
    return tuple(_concrete_schedule(template, {k: np.asarray(prm[k][i]) for k in PARAM_NAMES}) for i in range(n))


def _concrete_schedule(template: Schedule, prm: dict) -> Schedule:
    # Rounding in the projection can leave a violation of ~1e-12; the checks allow 1e-9.
    kw = dict(rpm_bounds=template.rpm_bounds, wob_bounds=template.wob_bounds, max_rpm_rate=template.max_rpm_rate,
              max_wob_rate=template.max_wob_rate, max_changes=template.max_changes)
    return Schedule(rpm=prm["rpm"], wob=prm["wob"], t_switch=prm["t_switch"], ramp=np.asarray(template.ramp), **kw)
