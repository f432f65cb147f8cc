"""`SolveSettings`: every solver choice of a run, in one object that checks itself once.

Every entry point that solves the model (`simulate`, `sweep`, `replay_strategy`,
`schedule_objective`, `optimise_schedule`, `sensitivities`, and the command line) takes a
`settings=` argument, and accepts any field of it as a keyword
shortcut (`simulate(p, t1=5.0, rtol=1e-10)` is `settings=EXACT.replace(rtol=1e-10)`).

`SolveSettings.adjoint` is the one place where the reverse-mode adjoint of a
differentiated solve is chosen (the field's docstring says what None, "discrete" and a
diffrax adjoint do).

The numbers (`rtol`, `atol`, `delta`) are float64 array leaves, so under `eqx.filter_jit`
a new tolerance or contact width is new data, not a new compilation (like diffrax's own
`PIDController.rtol`). The solver, the contact law and the step budget change the graph
and are static.

The two documented defaults:

| name | used by | solver | rtol | atol | contact |
|---|---|---|---|---|---|
| `EXACT` | `simulate`, `sweep`, `replay_strategy`, the optimisers' `Validation(settings=)` | Tsit5 | 1e-8 | 1e-10 | exact |
| `SMOOTH` | `schedule_objective`, the optimisers' `train=`, `sensitivities` (gradients) | Dopri5 | 1e-7 | 1e-9 | smooth |

Both use `delta = 1e-4 m` (0.1 s_o) and the automatic step budget (`max_steps=None`, see
`SolveSettings.steps_for`). Dopri5 for gradients: its backward pass measured ~10% cheaper
than Tsit5's here (`benchmarks/gradient_cost.py`).
"""

from __future__ import annotations

import math
from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..model.fields import checked_keywords

__all__ = ["SolveSettings", "EXACT", "SMOOTH", "SOLVERS", "ADJOINT_NAMES", "DEFAULT_MAX_STEPS", "resolve_settings"]

# Solvers known by name (any other diffrax adaptive solver may be passed as an object).
SOLVERS = {
    "tsit5": diffrax.Tsit5,
    "dopri5": diffrax.Dopri5,
    "dopri8": diffrax.Dopri8,
    "bosh3": diffrax.Bosh3,
    "heun": diffrax.Heun,
}
CONTACTS = ("exact", "smooth")
# Adjoints known by name: "discrete" is jaxdrill's own (`jaxdrill.solve.adjoint`).
ADJOINT_NAMES = ("discrete",)
DEFAULT_MAX_STEPS = 1_000_000  # forward solves: a loop bound only, no memory is sized by it
# Differentiated solves store every step (their checkpoint buffer is sized by the budget):
# ~75 accepted steps per simulated second at rtol 1e-8 on the presets, a few times more in
# bouncing runs with tight tolerances, so 400/s + 2000 is a generous bound.
_STEPS_PER_SECOND, _STEPS_FLOOR = 400, 2000


def _as_solver(solver):
    if isinstance(solver, diffrax.AbstractSolver):
        return solver
    if isinstance(solver, str) and solver.lower() in SOLVERS:
        return SOLVERS[solver.lower()]()
    raise ValueError(
        f"`solver` must be a diffrax adaptive solver or one of {sorted(SOLVERS)}, got {solver!r}."
    )


def _as_number(x):
    # Tracers pass through (settings built inside a transformation); everything else
    # becomes a float64 array leaf (not a Python float, which filter_jit would make static).
    if isinstance(x, jax.core.Tracer):
        return x
    try:
        return jnp.asarray(x, dtype=jnp.float64)
    except (TypeError, ValueError):
        return x  # not a number: `__check_init__` names it


@checked_keywords
class SolveSettings(eqx.Module):
    """Solver choices of a run.

    **Arguments** (all keyword, all optional)

    - `solver`: a diffrax adaptive solver, or its name: "tsit5" (default), "dopri5",
      "dopri8", "bosh3", "heun". The lane-refilling sweep engine runs any explicit
      Runge-Kutta method with an embedded error estimate (every named one).
    - `rtol`, `atol`: tolerances of the PID step-size controller (default 1e-8, 1e-10).
    - `contact`: "exact" (switching contact, eq. 5 and 10) or "smooth" (softplus surrogate
      of width `delta`, differentiable; docs/model.md section 7).
    - `delta`: width of the smooth contact surrogate in m (default 1e-4 m = 0.1 s_o).
    - `max_steps`: the step budget of one solve; None (default) is automatic
      (`steps_for`). Hitting it is reported by the result code, never silent.
    - `adjoint`: how a solve is differentiated in reverse mode, the one place this is
      chosen. None (default) and "discrete" mean the same: jaxdrill's discrete adjoint
      (`jaxdrill.solve.adjoint.solve_saved_discrete`) for every solve sized as
      differentiated (`run_field(..., differentiated=True)`: the segments of
      `schedule_objective`, the windows of `tune_top_drive`). It serves only those: it
      stores every step of the differentiated budget, so a solve sized as a forward one
      (`simulate`, sweeps, `sensitivities`) keeps diffrax's default adjoint
      (`RecursiveCheckpointAdjoint`) under either name. A diffrax `AbstractAdjoint` (e.g.
      `RecursiveCheckpointAdjoint(checkpoints=200)`, `BacksolveAdjoint()`): that one, for
      every solve.

    Concrete values are checked at construction (`ValueError` naming the field).
    """

    solver: Any
    rtol: Any
    atol: Any
    delta: Any
    contact: str = eqx.field(static=True)
    max_steps: int | None = eqx.field(static=True)
    adjoint: Any

    def __init__(self, *, solver="tsit5", rtol=1e-8, atol=1e-10, contact="exact", delta=1e-4,
                 max_steps=None, adjoint=None):
        self.solver = _as_solver(solver)
        self.rtol = _as_number(rtol)
        self.atol = _as_number(atol)
        self.delta = _as_number(delta)
        self.contact = contact
        self.max_steps = max_steps
        self.adjoint = adjoint

    def __check_init__(self):
        if self.contact not in CONTACTS:
            raise ValueError(f"`contact` must be 'exact' or 'smooth', got {self.contact!r}.")
        m = self.max_steps
        if m is not None and (isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m <= 0):
            raise ValueError(f"`max_steps` must be a positive integer or None, got {m!r}.")
        a = self.adjoint
        if not (a is None or isinstance(a, diffrax.AbstractAdjoint) or (isinstance(a, str) and a in ADJOINT_NAMES)):
            raise ValueError(f"`adjoint` must be None (automatic), one of {ADJOINT_NAMES} or a diffrax adjoint "
                             f"(diffrax.AbstractAdjoint), got {a!r}.")
        if not isinstance(self.solver, diffrax.AbstractAdaptiveSolver):
            raise ValueError(f"`solver` must be an adaptive diffrax solver (with an error estimate), "
                             f"got {type(self.solver).__name__}.")
        for name, what in (("rtol", "relative tolerance"), ("atol", "absolute tolerance"),
                           ("delta", "smooth-contact width, m")):
            v = getattr(self, name)
            if isinstance(v, jax.core.Tracer):
                continue
            a = np.asarray(v) if not isinstance(v, (str, bytes)) else None
            if a is None or a.dtype.kind not in "fiu" or a.ndim != 0 or not (math.isfinite(float(a)) and a > 0):
                raise ValueError(f"`{name}` ({what}) must be a finite number > 0, got {v!r}.")

    # -- use -------------------------------------------------------------------------

    def replace(self, **changes) -> "SolveSettings":
        """A copy with some fields changed (checked like a new `SolveSettings`)."""
        fields = ("solver", "rtol", "atol", "contact", "delta", "max_steps", "adjoint")
        unknown = sorted(set(changes) - set(fields))
        if unknown:
            raise ValueError(f"Unknown solver setting(s) {unknown}; known: {list(fields)}.")
        kw = {f: getattr(self, f) for f in fields}
        kw.update(changes)
        return SolveSettings(**kw)

    def steps_for(self, duration: float, *, differentiated: bool = False) -> int:
        """The step budget of a solve over `duration` s: `max_steps` if set; else
        1,000,000 for a forward solve, 400 per simulated second + 2000 for a differentiated
        one (its memory is sized by the budget)."""
        if self.max_steps is not None:
            return int(self.max_steps)
        if not differentiated:
            return DEFAULT_MAX_STEPS
        return int(_STEPS_PER_SECOND * float(duration)) + _STEPS_FLOOR

    def controller(self, jump_ts=None):
        """The PID step-size controller (diffrax's defaults but for rtol/atol), clipped to
        the input's kinks `jump_ts` where there are any."""
        c = diffrax.PIDController(rtol=self.rtol, atol=self.atol)
        return c if jump_ts is None else diffrax.ClipStepSizeController(c, jump_ts=jump_ts)

    @property
    def solver_name(self) -> str:
        return type(self.solver).__name__

    def to_dict(self) -> dict:
        """Plain-Python description (for metadata and JSON records)."""
        def num(v):
            return float(np.asarray(v)) if not isinstance(v, jax.core.Tracer) else None

        return dict(solver=self.solver_name, rtol=num(self.rtol), atol=num(self.atol), contact=self.contact,
                    delta=num(self.delta), max_steps=self.max_steps,
                    adjoint=self.adjoint if self.adjoint is None or isinstance(self.adjoint, str)
                    else type(self.adjoint).__name__)


EXACT = SolveSettings()
"""The default of `simulate`, `sweep` and the exact replays: Tsit5, rtol 1e-8, atol 1e-10,
exact (switching) contact, δ = 1e-4 m, automatic `max_steps`."""
SMOOTH = SolveSettings(solver="dopri5", rtol=1e-7, atol=1e-9, contact="smooth")
"""The default of the differentiated solves (`schedule_objective`, `sensitivities`, the
training of `tune_top_drive`): Dopri5, rtol 1e-7, atol 1e-9, smooth contact of width
δ = 1e-4 m, jaxdrill's discrete adjoint."""


def resolve_settings(settings: SolveSettings | None, default: SolveSettings, shortcuts: dict) -> SolveSettings:
    """`settings` (or `default` when None) with the keyword `shortcuts` applied: the one
    place where every entry point turns its arguments into a `SolveSettings`."""
    if settings is None:
        settings = default
    elif not isinstance(settings, SolveSettings):
        raise TypeError(f"`settings` must be a jaxdrill.SolveSettings, got {type(settings).__name__}.")
    shortcuts = {k: v for k, v in shortcuts.items() if v is not None}
    return settings.replace(**shortcuts) if shortcuts else settings
