"""`optimise_schedule`: optax Adam on the schedule objective (`objective.py`), several
starts batched with `vmap`, projection onto the schedule's bounds after every step
(`projection.py`), and the result validated on the exact model (`_evaluate`: the objective
and `replay_strategy` of every start's final schedule).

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
`_objective_arguments`), draw the starts (`_starts`), descend (`_descend`), evaluate the
final schedules on the exact model and choose the best (`_result`).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..analysis.measures import ObjectiveWeights
from ..analysis.regime import default_t_transient
from ..model.params import DrillString
from ..model.schedule import Schedule
from ..solve.results import RESULTS, Trajectory
from ..solve.settings import EXACT, SMOOTH, SolveSettings
from ..model.uncertainty import Uncertainty, check_uncertainty
from .objective import expected_objective, reference_rop, schedule_objective, schedule_params
from .projection import PARAM_NAMES, SCALE, from_u, frozen_masks, project, to_u
from .replay import replay_strategy
from .robust import final_stage_records

__all__ = ["optimise_schedule", "OptimiseResult", "TRACE_COUNT"]

TRACE_COUNT = {"step": 0}  # traces of the optimiser's step (tests check no retracing)


def _exact_score(stage: dict, weights: ObjectiveWeights, rop_ref: float) -> float:
    """The objective's weights applied to the exact model's final-stage statistics: used to
    choose the best start."""
    return (weights.bounce * stage["off_rock_fraction"] + weights.stick_slip * stage["stuck_fraction"]
            + weights.whirl * stage["wall_contact_fraction"] - weights.rop * stage["mean_rop"] / rop_ref)


@eqx.filter_jit
def _objective_jit(params, p, template, kw):
    return schedule_objective(params, p, template, **kw)


def _evaluate(p: DrillString, schedule: Schedule, objective: dict, train: SolveSettings,
              validate: SolveSettings) -> dict:
    """The final evaluation of a schedule: the smooth objective as the optimiser computes it
    (`schedule_objective` with the keyword arguments `objective` and the `train` settings)
    and its replay on the exact model over the whole run (`replay_strategy` with the
    `validate` settings).

    Returns a dict: `objective` (J), `terms` (its terms, floats), `code`, `stages` (the
    list of `replay_strategy`), `final_stage` (its last entry), `score` (the weights
    applied to the exact final stage: bounce·off-rock fraction + stick_slip·stuck
    fraction + whirl·wall-contact fraction − rop·mean ROP/ROP_ref) and `trajectory` (the
    exact replay's `Trajectory`)."""
    J, aux = _objective_jit(schedule_params(schedule), p, schedule, dict(objective, settings=train))
    stages, traj = replay_strategy(p, schedule, t1=objective["t1"], settings=validate, return_trajectory=True)
    return {
        "objective": float(J),
        "terms": {k: (np.asarray(v).tolist() if np.ndim(v) else float(v)) for k, v in aux.items() if k != "code"},
        "code": int(aux["code"]),
        "stages": stages,
        "final_stage": stages[-1],
        "score": _exact_score(stages[-1], objective["weights"], float(objective["rop_ref"])),
        "trajectory": traj,
    }


@dataclasses.dataclass
class OptimiseResult:
    """What `optimise_schedule` returns.

    - `best`: the best `Schedule` (lowest exact-model `score` among the starts' final
      schedules); `best_index`: its start; `trajectory`: its replay on the exact model
      (the `Trajectory` behind `final["stages"]`, e.g. for `plots.plot_schedule`).
    - `schedules`: every start's final schedule; `initial`: every start's first schedule.
    - `history`: objective per step and start, shape (steps + 1, n_starts) (row i is the
      objective of the parameters after i updates; the last row is the final schedules');
      `grad_norm`: the unclipped gradient norm per step and start, (steps, n_starts);
      `terms`: each objective term's history, (steps + 1, n_starts).
    - `evaluations`: the final evaluation of every start's final schedule, a dict:
      `objective` (J of the smooth objective with the `train` settings), `terms` (its
      terms), `code`, `stages` (`replay_strategy` on the exact model, `validate`
      settings), `final_stage` (the last stage's record), `score` (the objective's weights
      applied to the exact final stage, which chooses the best); `final`: the best's. For a
      saved `best`, `replay_strategy(p, best, t1=t1, settings=validate)` reproduces
      `final["stages"]`, and `schedule_objective` with the arguments in `settings`
      reproduces `final["objective"]`.
    - `settings`: the arguments used, as plain values; `wall_time`: seconds
      (optimisation, evaluations).
    - `robust` (with `uncertainty=`, else None): `scores` (n_starts,), each start's final
      schedule's mean exact score over the training samples (which then chooses the
      best), and `final_stage`, the best's `final_stage_records` on those samples.
    - `start_score`: `schedule0`'s own exact score (its mean over the training samples with
      `uncertainty=`): the best is chosen among the optimised schedules only, so compare
      (`summary()` warns where the best does not beat it).
    """

    best: Schedule
    best_index: int
    trajectory: Trajectory
    schedules: list
    initial: list
    history: np.ndarray
    grad_norm: np.ndarray
    terms: dict
    evaluations: list
    final: dict
    settings: dict
    wall_time: dict
    robust: dict | None = None
    start_score: float = float("nan")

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
        key = "mean exact score over the training samples" if self.robust else "exact score"
        best = self.robust["scores"][self.best_index] if self.robust else self.final["score"]
        lines.append(f"   schedule0 itself: {key} {self.start_score:+.4f} (best {best:+.4f})")
        if best > self.start_score:
            lines.append("   warning: no optimised schedule beats schedule0 on the exact model: keep schedule0, or "
                         "change the objective's weights or horizon (the smooth training segments may not see it)")
        return "\n".join(lines)


_tree_norm = getattr(getattr(optax, "tree", None), "norm", None) or optax.global_norm


def _optimiser(lr, clip_norm):
    return optax.chain(optax.clip_by_global_norm(clip_norm), optax.adam(lr))


@eqx.filter_jit
def _step(u, state, lr, clip_norm, p, template, objective, frozen, bounds):
    """One batched Adam step (value, gradient, update, projection) of every start.

    At module level and with the learning rate and clipping threshold as traced
    arguments, so a second `optimise_schedule` call of the same shapes reuses it."""
    TRACE_COUNT["step"] += 1
    opt = _optimiser(lr, clip_norm)
    mask = {k: (~frozen[k]).astype(float) for k in PARAM_NAMES}

    def loss(u_i):
        if jnp.ndim(p.rpm) == 1:  # a batch of parameter samples: their mean (robust design)
            return expected_objective(from_u(u_i), p, template, **objective)
        return schedule_objective(from_u(u_i), p, template, **objective)

    (J, aux), g = jax.vmap(jax.value_and_grad(loss, has_aux=True))(u)
    g = jax.tree_util.tree_map(lambda gi, m: jnp.where(jnp.isfinite(gi), gi, 0.0) * m, g, mask)
    gnorm = jax.vmap(_tree_norm)(g)
    upd, state = jax.vmap(opt.update)(g, state, u)
    u_new = jax.vmap(lambda v: project(v, template, frozen, *bounds))(optax.apply_updates(u, upd))
    return u_new, state, J, aux, gnorm


def _check_count(name, v, minimum):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < minimum:
        raise ValueError(f"`{name}` must be a {'non-negative' if minimum == 0 else 'positive'} integer, got {v!r}.")


def optimise_schedule(
    p: DrillString, schedule0: Schedule, *, t1: float, steps: int = 30, lr: float = 0.3, horizon: float = 5.0,
    t_transient: float | None = None, segments: int = 8, stage_weights: Sequence[float] | None = None,
    n_starts: int = 4, key=None, weights: ObjectiveWeights = ObjectiveWeights(),
    freeze: Sequence[str] = ("rpm[0]", "wob[0]"), perturb: dict | None = None, clip_norm: float = 1.0,
    min_stage: float = 20.0, final_stage: float | None = None, rop_ref: float | None = None,
    bounce_measure: str = "indicator", save_dt: float = 0.02, train: SolveSettings | None = None,
    validate: SolveSettings | None = None, uncertainty: Uncertainty | None = None, n: int = 8, sample_seed: int = 0,
    progress: bool = False,
) -> OptimiseResult:
    """Optimise the levels and switch times of `schedule0` by gradient descent through the
    smooth-contact solver, from `n_starts` starts at once, and validate on the exact model.

    **Arguments**
    - `p`: the `DrillString`; `schedule0`: the first guess (its shape, ramps and limits are
      kept); `t1`: end of the run in s (after the last ramp).
    - `steps`, `lr`: Adam steps and learning rate, in the optimiser's units (10 rev/min,
      10 kN, 10 s per unit: the default `lr=0.3` moves a level by up to ~3 rev/min or 3 kN
      a step).
    - `horizon`, `t_transient`, `segments`, `stage_weights`: the objective's segments
      (`schedule_objective`): `segments` segments of `horizon` s (default 8 of 5 s), each
      measured after its first `t_transient` s (default min(100 s, horizon/2) = 2.5 s),
      tiling the end of each weighted stage; default `stage_weights` 0 for the first stage
      (frozen), 0.5 for the intermediate ones, 1 for the final stage.
    - `n_starts`: starts batched with `jax.vmap`: start 0 is `schedule0`, the others random
      perturbations of it (`perturb`: Gaussian standard deviations, default
      `{"rpm": 10 rev/min, "wob": 10 kN, "t_switch": 5 s}`), projected onto the bounds;
      `key`: a `jax.random` key (default `PRNGKey(0)`).
    - `weights`, `rop_ref` (m/s, default eq. 9 at `schedule0`'s first level),
      `bounce_measure`, `save_dt` (s): the objective's (`schedule_objective`).
    - `freeze`: entries kept at `schedule0`'s values, e.g. "rpm[0]", "wob[0]" (default: the
      starting operating point, where the driller is), or a whole "t_switch".
    - `clip_norm`: `optax.clip_by_global_norm` threshold on the gradient (optimiser units).
    - `min_stage`, `final_stage` (s): switch times stay ordered with at least `min_stage` s
      between ramps, and the last ramp ends at least `final_stage` s before `t1` (default
      the final stage of `schedule0`).
    - `train`: the `SolveSettings` of the differentiated objective (default `SMOOTH`;
      `train.adjoint` chooses its adjoint); `validate`: those of the exact replays that
      choose the best start (default `EXACT`). `progress`: print one line per step.
    - `uncertainty` (a `jd.Uncertainty`), `n`, `sample_seed`: a robust design: the objective is
      the mean of the schedule objective over `n` samples of the uncertain fields
      (`uncertainty.drill_strings(p, n, sample_seed)`, vmapped beside the starts; ROP normalised
      by the nominal `rop_ref`), and the best start is the one with the lowest mean exact
      score over those samples (`OptimiseResult.robust`). Validate it on held-out samples
      (another seed) with `validate_schedules`.

    After every Adam step the parameters are projected (`projection.project`): levels
    clipped to `rpm_bounds`/`wob_bounds`, level differences to the ramp-rate limits,
    switch times kept ordered, frozen entries reset.

    Returns an `OptimiseResult` (best schedule and its exact replay, objective history per
    start, final evaluations on the exact model).
    """
    train, validate, bounds = _check_arguments(schedule0, t1, steps, n_starts, lr, clip_norm, min_stage,
                                               final_stage, train, validate)
    objective = _objective_arguments(p, schedule0, bounds[0], horizon, t_transient, segments, stage_weights,
                                     weights, rop_ref, bounce_measure, save_dt, train)
    perturb = {"rpm": 10.0, "wob": 10e3, "t_switch": 5.0, **(perturb or {})}
    frozen = frozen_masks(schedule0, freeze)
    u_init = _starts(schedule0, n_starts, jax.random.PRNGKey(0) if key is None else key, perturb, frozen, bounds)
    # rop_ref as an array: traced, so another drill string does not recompile the step.
    train_p = p if uncertainty is None else _training_batch(p, uncertainty, n, sample_seed)
    step_args = (train_p, schedule0, dict(objective, rop_ref=jnp.asarray(objective["rop_ref"]), settings=train),
                 frozen, bounds)
    t_start = time.perf_counter()
    u, history = _descend(u_init, lr, clip_norm, steps, step_args, progress)
    t_opt = time.perf_counter() - t_start
    record = dict(objective, weights=dataclasses.asdict(weights) if dataclasses.is_dataclass(weights) else weights,
                  train=train.to_dict(), validate=validate.to_dict(), steps=steps, lr=lr, n_starts=n_starts,
                  freeze=list(freeze), perturb=perturb, clip_norm=clip_norm, min_stage=min_stage,
                  final_stage=bounds[2],
                  uncertainty=None if uncertainty is None else dict(uncertainty.to_dict(), n=int(n), sample_seed=int(sample_seed)))
    res = _result(p, schedule0, u_init, u, history, objective, train, validate, record, t_opt)
    if uncertainty is not None:
        return _robust_choice(res, p, train_p, objective, train, validate)
    return _with_start_score(res, p, objective, validate)


def _with_start_score(res: OptimiseResult, p, objective, validate) -> OptimiseResult:
    """`res` with `start_score`: the exact score of `schedule0` itself (the first start,
    unperturbed), from its replay on the exact model."""
    t0 = time.perf_counter()
    stage = replay_strategy(p, res.initial[0], t1=objective["t1"], settings=validate)[-1]
    ok = stage["result"] == RESULTS.SUCCESS
    res.start_score = _exact_score(stage, objective["weights"], float(objective["rop_ref"])) if ok else np.inf
    res.wall_time["evaluate"] += time.perf_counter() - t0
    return res


def _training_batch(p, uncertainty, n, sample_seed):
    check_uncertainty(uncertainty)
    _check_count("n", n, 1)
    return uncertainty.drill_strings(p, n, sample_seed)


def _robust_choice(res: OptimiseResult, p, batch, objective, train, validate) -> OptimiseResult:
    """The best start of a robust design: the lowest mean exact score over the training
    samples (a lane that fails counts as infinitely bad)."""
    t0 = time.perf_counter()
    recs = [final_stage_records(batch, s, t1=objective["t1"], settings=validate) for s in
            [res.initial[0]] + res.schedules]
    scores = []
    for r in recs:
        per = _exact_score(r, objective["weights"], float(objective["rop_ref"]))
        scores.append(float(np.mean(per)) if np.all(r["result"] == RESULTS.SUCCESS) else np.inf)
    res.start_score, scores, recs = scores[0], scores[1:], recs[1:]
    best = int(np.argmin(scores))
    if best != res.best_index:  # the nominal replay kept is the robust best's
        ev = _evaluate(p, res.schedules[best], objective, train, validate)
        res.trajectory = ev.pop("trajectory")
        res.evaluations[best] = ev
    res.best, res.best_index, res.final = res.schedules[best], best, res.evaluations[best]
    res.robust = {"scores": np.asarray(scores), "final_stage": recs[best]}
    res.wall_time["evaluate"] += time.perf_counter() - t0
    return res


def _check_arguments(schedule0, t1, steps, n_starts, lr, clip_norm, min_stage, final_stage, train, validate):
    """`optimise_schedule`'s checks on concrete values: `(train, validate, bounds)` with the
    default settings filled in and `bounds` = (t1, min_stage, final_stage), in s, the
    arguments of `projection.project`."""
    if not isinstance(schedule0, Schedule):
        raise TypeError(f"`schedule0` must be a jaxdrill.Schedule, got {type(schedule0).__name__}.")
    _check_count("steps", steps, 0)
    _check_count("n_starts", n_starts, 1)
    if not (lr > 0 and clip_norm > 0):
        raise ValueError(f"`lr` and `clip_norm` must be > 0, got lr={lr!r}, clip_norm={clip_norm!r}.")
    train = SMOOTH if train is None else train
    validate = EXACT if validate is None else validate
    for name, s in (("train", train), ("validate", validate)):
        if not isinstance(s, SolveSettings):
            raise TypeError(f"`{name}` must be a jaxdrill.SolveSettings, got {type(s).__name__}.")
    t1 = float(t1)
    ends = schedule0.ramp_ends()
    last_end = float(ends[-1]) if ends.size else 0.0
    if t1 <= last_end:
        raise ValueError(f"`t1` must be after the last ramp of `schedule0` (ends at {last_end:g} s), got {t1!r}.")
    final_stage = t1 - last_end if final_stage is None else float(final_stage)
    if ends.size:
        need = min_stage * ends.size + float(np.sum(np.asarray(schedule0.ramp))) + final_stage
        if need > t1 + 1e-9:
            raise ValueError(f"`min_stage`={min_stage:g} s per stage and `final_stage`={final_stage:g} s do not fit in "
                             f"t1={t1:g} s with {ends.size} ramps.")
    return train, validate, (t1, float(min_stage), float(final_stage))


def _objective_arguments(p, schedule0, t1, horizon, t_transient, segments, stage_weights, weights, rop_ref,
                         bounce_measure, save_dt, train) -> dict:
    """The keyword arguments of `schedule_objective` (all but `settings`), written once:
    the training objective, the evaluations and the record all use them. Checked once,
    with concrete values (clear errors)."""
    k_changes = schedule0.t_switch.shape[0]
    if stage_weights is None:
        # The first stage's levels are frozen by default (where the driller is); the
        # intermediate stages count half, the final stage fully.
        stage_weights = (0.0,) + (0.5,) * (k_changes - 1) + (1.0,) if k_changes else (1.0,)
    horizon = float(horizon)
    objective = dict(t1=t1, horizon=horizon, t_transient=float(default_t_transient(horizon, t_transient)),
                     segments=int(segments), stage_weights=tuple(float(v) for v in stage_weights), weights=weights,
                     rop_ref=float(reference_rop(p, schedule0)) if rop_ref is None else float(rop_ref),
                     bounce_measure=bounce_measure, save_dt=float(save_dt))
    jax.eval_shape(lambda q: schedule_objective(q, p, schedule0, settings=train, **objective),
                   schedule_params(schedule0))
    return objective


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


def _descend(u_init, lr, clip_norm, steps, step_args, progress):
    """`steps` batched Adam steps from `u_init`: `(u, history)`, the final parameters and
    `history` = (objective per step, (steps + 1, n_starts); gradient norms, (steps,
    n_starts); the terms' histories, each (steps + 1, n_starts))."""
    u = u_init
    state = jax.vmap(_optimiser(lr, clip_norm).init)(u)
    lr_a, clip_a = jnp.asarray(float(lr)), jnp.asarray(float(clip_norm))
    hist, gn, terms_hist = [], [], []
    for i in range(steps):
        u, state, J, aux, gnorm = _step(u, state, lr_a, clip_a, *step_args)
        hist.append(np.asarray(J))
        gn.append(np.asarray(gnorm))
        terms_hist.append({k: np.asarray(v) for k, v in aux.items()})
        if progress:
            print(f"  step {i + 1:3d}/{steps}: J = {np.array2string(hist[-1], precision=4)}, "
                  f"|g| = {np.array2string(gn[-1], precision=3)}", flush=True)
    # The final objective from one more step (its update discarded): the same compiled
    # function, so no second compilation of the objective (~15 s of CPU here).
    _, _, J, aux, _ = _step(u, state, lr_a, clip_a, *step_args)
    hist.append(np.asarray(J))
    terms_hist.append({k: np.asarray(v) for k, v in aux.items()})
    n_starts = hist[-1].shape[0]
    terms = {k: np.stack([th[k] for th in terms_hist]) for k in terms_hist[0]}
    return u, (np.stack(hist), np.stack(gn) if gn else np.zeros((0, n_starts)), terms)


def _result(p, schedule0, u_init, u, history, objective, train, validate, record, t_opt) -> OptimiseResult:
    """The final schedules (concrete: constructed through `Schedule`, so they are checked),
    their evaluations on the exact model, and the best of them, as an `OptimiseResult`."""
    n_starts = history[0].shape[1]
    finals = [_concrete_schedule(schedule0, {k: np.asarray(from_u(u)[k][i]) for k in PARAM_NAMES})
              for i in range(n_starts)]
    inits = [_concrete_schedule(schedule0, {k: np.asarray(from_u(u_init)[k][i]) for k in PARAM_NAMES})
             for i in range(n_starts)]
    t_start = time.perf_counter()
    evals = [_evaluate(p, s, objective, train, validate) for s in finals]
    t_eval = time.perf_counter() - t_start
    scores = [e["score"] if e["final_stage"]["result"] == RESULTS.SUCCESS else np.inf for e in evals]
    best = int(np.argmin(scores))
    trajectory = evals[best]["trajectory"]
    for e in evals:  # keep one trajectory (the best's), not n_starts of them
        e.pop("trajectory")
    return OptimiseResult(
        best=finals[best], best_index=best, trajectory=trajectory, schedules=finals, initial=inits,
        history=history[0], grad_norm=history[1], terms=history[2], evaluations=evals, final=evals[best],
        settings=record, wall_time={"optimise": t_opt, "evaluate": t_eval},
    )


def _concrete_schedule(template: Schedule, prm: dict) -> Schedule:
    # Rounding in the projection can leave a violation of ~1e-12; the checks allow 1e-9.
    kw = dict(rpm_bounds=template.rpm_bounds, wob_bounds=template.wob_bounds, max_rpm_rate=template.max_rpm_rate,
              max_wob_rate=template.max_wob_rate, max_changes=template.max_changes)
    return Schedule(rpm=prm["rpm"], wob=prm["wob"], t_switch=prm["t_switch"], ramp=np.asarray(template.ramp), **kw)
