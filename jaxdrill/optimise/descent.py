"""One descent driver under every optimiser of jaxdrill (`optimise_schedule`,
`tune_top_drive`, and any later one), and the option objects they share.

A problem is an objective (`AbstractObjective`: `__call__(u) -> (J, aux)` on one start's
parameters `u`, a pytree; `project(u)`, the projection onto the feasible set; `free`, the
mask of the entries the gradient may move) and a re-scoring of the final parameters on the
exact model. `minimise` runs it: every start in one compiled step (`jax.vmap` over the
starts of the value and the gradient, non-finite gradient entries zeroed, frozen entries
masked, optional clipping by global norm, the optax update, the projection), the history
of every step, then the exact re-scoring of each start's final parameters through the
problem's callable, and the best start (the lowest finite score).

The option objects group what the optimisers take besides the problem: `Descent` (the
optimiser, steps, starts, learning rate, clipping, the starts' seed, progress lines),
`Robust` (training under uncertain parameters: the uncertainty, the sample count and
seed) and `Validation` (the exact-model runs that score and validate: solve settings,
horizon, held-out points and held-out samples). They are immutable and check themselves at
construction (`ValueError` naming the field and its value), as `SolveSettings` does.
"""

from __future__ import annotations

import abc
import math
import time
from typing import Any, Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..model.params import DrillString
from ..model.uncertainty import Uncertainty, check_uncertainty
from ..solve.settings import EXACT, SolveSettings

__all__ = ["Descent", "Robust", "Validation", "AbstractObjective", "Minimised", "minimise", "OPTIMISERS", "TRACES",
           "check_types"]

# optax optimisers by name: each takes the learning rate (traced, so a new rate is new data)
OPTIMISERS = {"adam": optax.adam, "sgd": optax.sgd}
# The shapes of `u` at every trace of the compiled step: tests check that a second call of
# the same shapes does not retrace, and that the starts arrive batched (one leading axis).
TRACES: list = []


def _is_count(v, minimum: int) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, np.integer)) and v >= minimum


def _is_time(v, *, positive: bool) -> bool:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return False
    return math.isfinite(x) and (x > 0 if positive else x >= 0)


def check_types(pairs, robust=None) -> None:
    """An optimiser's argument checks: a `TypeError` naming the first `(name, value, class)`
    of `pairs` whose value is not of its class, and `robust` unless it is None or a `Robust`."""
    for name, v, cls in pairs:
        if not isinstance(v, cls):
            raise TypeError(f"`{name}` must be a jaxdrill {cls.__name__}, got {type(v).__name__}.")
    if robust is not None and not isinstance(robust, Robust):
        raise TypeError(f"`robust` must be a jaxdrill Robust or None, got {type(robust).__name__}.")


class Descent(eqx.Module):
    """How the parameters descend (every optimiser's loop, `minimise`).

    - `steps`: optimiser steps (>= 0; the history has `steps + 1` rows, the last one the
      objective of the final parameters).
    - `lr`: the learning rate, in the problem's parameter units (`optimise_schedule`: 10
      rev/min, 10 kN, 10 s per unit; `tune_top_drive`: log k_p, log k_i).
    - `n_starts`: starts descended side by side, batched with `jax.vmap`; start 0 is the
      problem's first guess, the others draws about it by `seed`.
    - `clip_norm`: `optax.clip_by_global_norm` threshold on each start's gradient (> 0);
      `math.inf`: no clipping.
    - `optimiser`: "adam" (default) or "sgd" (`OPTIMISERS`).
    - `seed`: the seed of the random starts (an integer >= 0, default 0).
    - `progress`: print one line per step.

    `steps`, `lr`, `n_starts` and `clip_norm` left at None take the optimiser's own defaults
    (`optimise_schedule`: 30 steps of 0.3 from 4 starts, clipped at 1; `tune_top_drive`: 20
    steps of 0.2 from 3 starts, unclipped), so `Descent(steps=3)` changes the steps only,
    whichever optimiser it is given to (`with_defaults`). Values outside these ranges, or an
    unknown `optimiser`, raise `ValueError` naming the field, at construction.
    """

    steps: int | None = None
    lr: float | None = None
    n_starts: int | None = None
    clip_norm: float | None = None
    optimiser: str = "adam"
    seed: int = 0
    progress: bool = False

    def __check_init__(self):
        if self.steps is not None and not _is_count(self.steps, 0):
            raise ValueError(f"`steps` must be an integer >= 0, got {self.steps!r}.")
        if self.n_starts is not None and not _is_count(self.n_starts, 1):
            raise ValueError(f"`n_starts` must be an integer >= 1, got {self.n_starts!r}.")
        if self.lr is not None and not _is_time(self.lr, positive=True):
            raise ValueError(f"`lr` must be a finite number > 0, got {self.lr!r}.")
        if self.clip_norm is not None and not (_is_time(self.clip_norm, positive=True) or self.clip_norm == math.inf):
            raise ValueError(f"`clip_norm` must be a number > 0 (math.inf: no clipping) or None (the optimiser's "
                             f"default), got {self.clip_norm!r}.")
        if self.optimiser not in OPTIMISERS:
            raise ValueError(f"`optimiser` must be one of {sorted(OPTIMISERS)}, got {self.optimiser!r}.")
        if not _is_count(self.seed, 0):
            raise ValueError(f"`seed` must be an integer >= 0, got {self.seed!r}.")

    def with_defaults(self, *, steps: int, lr: float, n_starts: int, clip_norm: float) -> "Descent":
        """This descent with its unset (None) fields taken from an optimiser's defaults."""
        given = dict(steps=self.steps, lr=self.lr, n_starts=self.n_starts, clip_norm=self.clip_norm)
        filled = {k: (v if v is not None else d) for (k, v), d in zip(given.items(), (steps, lr, n_starts, clip_norm))}
        return Descent(**filled, optimiser=self.optimiser, seed=self.seed, progress=self.progress)

    @property
    def complete(self) -> bool:
        return None not in (self.steps, self.lr, self.n_starts, self.clip_norm)

    def to_dict(self) -> dict:
        return dict(steps=self.steps, lr=None if self.lr is None else float(self.lr), n_starts=self.n_starts,
                    clip_norm=None if self.clip_norm is None else float(self.clip_norm), optimiser=self.optimiser,
                    seed=int(self.seed))


class Robust(eqx.Module):
    """A robust design: the objective is its mean over `n` samples of `uncertainty` (a
    `jd.Uncertainty`), drawn with `seed` (`Uncertainty.drill_strings(p, n, seed)`), and the
    starts are scored over the same samples; validate on held-out ones (`Validation.seed`,
    by default `seed + 1`). Defaults: `n` 8 samples, `seed` 0; `n` < 1 or a negative or
    non-integer `seed` raises `ValueError` at construction."""

    uncertainty: Uncertainty
    n: int = 8
    seed: int = 0

    def __check_init__(self):
        check_uncertainty(self.uncertainty)
        if not _is_count(self.n, 1):
            raise ValueError(f"`n` must be a positive integer (samples), got {self.n!r}.")
        if not _is_count(self.seed, 0):
            raise ValueError(f"`seed` must be an integer >= 0, got {self.seed!r}.")

    def drill_strings(self, p: DrillString, grid: dict | None = None) -> DrillString:
        """The training samples as one stacked `DrillString` (with `grid`: every point of it
        times the `n` samples, point-major)."""
        return self.uncertainty.drill_strings(p, self.n, self.seed, grid)

    def to_dict(self) -> dict:
        return dict(self.uncertainty.to_dict(), n=int(self.n), seed=int(self.seed))


class Validation(eqx.Module):
    """The exact-model runs of an optimiser: those that score every start's final design
    (the best start is the lowest score) and the held-out validation.

    - `settings`: their solves (default `EXACT`).
    - `t1` (s): their horizon; None is the problem's own (`optimise_schedule`: its `t1`,
      and it takes no other; `tune_top_drive`: 300 s).
    - `t_transient` (s): the discarded start of each classified window; None is the
      package's rule (`default_t_transient`: min(100 s, half the run, or half the stage for
      a schedule's replay)).
    - `points`: held-out operating points (field -> 1-D values, their Cartesian product) of
      `tune_top_drive`'s validation, or None (no held-out validation).
    - `n`, `seed`: with a `Robust` design, the held-out samples at every held-out point
      (default 32; `seed` None: the training seed + 1, an independent sample).

    Checked at construction: `TypeError` for `settings` that are not a `SolveSettings`,
    `ValueError` for a time that is not finite and positive (`t_transient` >= 0 and before
    `t1`), empty `points`, `n` < 1 or a negative `seed`.
    """

    settings: SolveSettings = EXACT
    t1: float | None = None
    t_transient: float | None = None
    points: dict | None = None
    n: int = 32
    seed: int | None = None

    def __check_init__(self):
        if not isinstance(self.settings, SolveSettings):
            raise TypeError(f"`settings` must be a jaxdrill.SolveSettings, got {type(self.settings).__name__}.")
        if self.t1 is not None and not _is_time(self.t1, positive=True):
            raise ValueError(f"`t1` must be a time > 0 s or None, got {self.t1!r}.")
        if self.t_transient is not None and not _is_time(self.t_transient, positive=False):
            raise ValueError(f"`t_transient` must be a time >= 0 s or None, got {self.t_transient!r}.")
        if self.t1 is not None and self.t_transient is not None and float(self.t_transient) >= float(self.t1):
            raise ValueError(f"`t_transient` ({self.t_transient!r} s) must be before `t1` ({self.t1!r} s).")
        if self.points is not None and (not isinstance(self.points, dict) or not self.points):
            raise ValueError(f"`points` must be a non-empty dict field -> 1-D values or None, got {self.points!r}.")
        if not _is_count(self.n, 1):
            raise ValueError(f"`n` must be a positive integer (held-out samples), got {self.n!r}.")
        if self.seed is not None and not _is_count(self.seed, 0):
            raise ValueError(f"`seed` must be an integer >= 0 or None, got {self.seed!r}.")

    def held_out_seed(self, robust: Robust) -> int:
        """The seed of the held-out samples: `seed`, else the training seed + 1."""
        return int(robust.seed) + 1 if self.seed is None else int(self.seed)

    def to_dict(self) -> dict:
        return dict(settings=self.settings.to_dict(), t1=self.t1, t_transient=self.t_transient,
                    points=None if self.points is None else {k: np.asarray(v).tolist() for k, v in self.points.items()},
                    n=int(self.n), seed=self.seed)


class AbstractObjective(eqx.Module):
    """What `minimise` descends: `__call__(u) -> (J, aux)` (a scalar J and a dict of scalar
    terms, for one start's parameters `u`, a pytree), `project(u)` (onto the feasible set,
    traceable) and `free` (a pytree like `u` of 0/1 floats: the gradient entries kept; None:
    all of them)."""

    free: eqx.AbstractVar[Any]

    @abc.abstractmethod
    def __call__(self, u) -> tuple[Any, dict]:
        raise NotImplementedError

    @abc.abstractmethod
    def project(self, u):
        raise NotImplementedError


_tree_norm = getattr(getattr(optax, "tree", None), "norm", None) or optax.global_norm


def _transform(name: str, lr, clip_norm):
    # clip_norm None here: no clipping (the descent's math.inf), so no clip in the graph at all
    opt = OPTIMISERS[name](lr)
    return opt if clip_norm is None else optax.chain(optax.clip_by_global_norm(clip_norm), opt)


@eqx.filter_jit
def _step(objective: AbstractObjective, u, state, lr, clip_norm, name: str):
    """One step of every start at once: value and gradient (vmapped), the update, the
    projection. At module level, with the learning rate and the clipping threshold traced,
    so another call of the same shapes reuses it."""
    TRACES.append(jax.tree_util.tree_map(jnp.shape, u))
    opt = _transform(name, lr, clip_norm)
    (J, aux), g = jax.vmap(jax.value_and_grad(objective, has_aux=True))(u)
    # A non-finite entry (a failed solve) must not poison the step; frozen entries stay.
    g = jax.tree_util.tree_map(lambda gi: jnp.where(jnp.isfinite(gi), gi, 0.0), g)
    if objective.free is not None:
        g = jax.tree_util.tree_map(lambda gi, m: gi * m, g, objective.free)
    gnorm = jax.vmap(_tree_norm)(g)
    upd, state = jax.vmap(opt.update)(g, state, u)
    u_new = jax.vmap(objective.project)(optax.apply_updates(u, upd))
    return u_new, state, J, aux, gnorm


class Minimised(eqx.Module):
    """What `minimise` returns (numpy arrays; n = starts).

    - `u`: the final parameters (leaves with a leading axis n); `params`: every step's,
      leading axes (steps + 1, n) (row k: after k updates).
    - `history`: the objective, (steps + 1, n); `grad_norm`: the masked gradient's norm
      before clipping, (steps, n); `aux`: each term's history, (steps + 1, n).
    - `scores`: the exact re-scoring of each start's final parameters, (n,);
      `best_index`: the lowest finite score's start; `evaluations`: what the re-scoring
      returned beside the scores.
    - `wall_time`: seconds, {"descend": the steps (compilation included), "rescore": the
      exact re-scoring}.
    """

    u: Any
    params: Any
    history: np.ndarray
    grad_norm: np.ndarray
    aux: dict
    scores: np.ndarray
    best_index: int
    evaluations: Any
    wall_time: dict


def _descend(objective: AbstractObjective, u0, descent: Descent):
    """`descent.steps` batched steps from `u0`; every row of the history. The final row
    comes from one more call of the same compiled step (its update discarded), so the
    objective is not compiled twice."""
    if not descent.complete:
        raise ValueError(f"`minimise` needs every field of the descent set (`Descent.with_defaults`), got {descent}.")
    clip = None if descent.clip_norm == math.inf else jnp.asarray(float(descent.clip_norm))
    state = jax.vmap(_transform(descent.optimiser, descent.lr, clip).init)(u0)
    lr = jnp.asarray(float(descent.lr))
    u, rows = u0, []
    for k in range(descent.steps + 1):
        u_new, state_new, J, aux, gnorm = _step(objective, u, state, lr, clip, descent.optimiser)
        rows.append((jax.tree_util.tree_map(np.asarray, u), np.asarray(J), {k_: np.asarray(v) for k_, v in aux.items()},
                     np.asarray(gnorm)))
        if descent.progress:
            print(f"  step {k}/{descent.steps}: J = {np.array2string(rows[-1][1], precision=4)}, "
                  f"|g| = {np.array2string(rows[-1][3], precision=3)}", flush=True)
        if k < descent.steps:
            u, state = u_new, state_new
    n = rows[0][1].shape[0]
    params = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *[r[0] for r in rows])
    grad_norm = np.stack([r[3] for r in rows[:-1]]) if descent.steps else np.zeros((0, n))
    aux = {k: np.stack([r[2][k] for r in rows]) for k in rows[0][2]}
    return u, params, np.stack([r[1] for r in rows]), grad_norm, aux


def minimise(objective: AbstractObjective, u0, descent: Descent,
             rescore: Callable[[Any], tuple[Any, Any]]) -> Minimised:
    """Descend `objective` from the stacked starts `u0` (leaves with a leading axis
    `descent.n_starts`), then re-score: `rescore(u)` takes the final parameters (numpy,
    leading axis n) and returns `(scores, evaluations)`, one score per start (lower is
    better; a non-finite score never wins) and whatever the problem keeps. Returns a
    `Minimised`."""
    t0 = time.perf_counter()
    u, params, history, grad_norm, aux = _descend(objective, u0, descent)
    t_descend = time.perf_counter() - t0
    u = jax.tree_util.tree_map(np.asarray, u)
    t0 = time.perf_counter()
    scores, evaluations = rescore(u)
    scores = np.asarray(scores, dtype=float)
    best = int(np.argmin(np.where(np.isfinite(scores), scores, np.inf)))
    return Minimised(u=u, params=params, history=history, grad_norm=grad_norm, aux=aux, scores=scores,
                     best_index=best, evaluations=evaluations,
                     wall_time={"descend": t_descend, "rescore": time.perf_counter() - t0})
