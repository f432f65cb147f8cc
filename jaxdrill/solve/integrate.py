"""`simulate`: one run of the drill-string model with diffrax.

Data flow of one run, each step done once: sanitise the parameters and inputs
(`build_field`: an invalid lane becomes a frozen, finite one with result code
INVALID_PARAMS) → derive the coefficients → the vector field → `diffeqsolve`
(`solve_field`) → the forces at the save times (`trajectory`). Sweeps and optimisers call
`solve_arrays` (traceable, no checks on concrete values) under `vmap`/`grad`; the
user-facing `simulate` checks its arguments, calls one compiled solve and wraps it.
"""

from __future__ import annotations

import warnings
from typing import Any, NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..model.coefficients import derive
from ..model.inputs import AbstractInput, ConstantInput
from ..model.params import START_STATES, DrillString
from ..model.layout import StateLayout, state_layout
from ..model.vector_field import DrillStringField, check_start, initial_state
from .adjoint import solve_saved_discrete
from .memory import check_save_memory
from .results import RESULTS, SimulationError, Trajectory
from .settings import EXACT, SolveSettings, resolve_settings

__all__ = ["simulate", "solve_arrays", "Solution", "build_field", "start_state", "start_as_data", "named_start",
           "solve_field", "run_field", "result_code", "trajectory", "check_t1", "check_y0", "TRACE_COUNT",
           "DEFAULT_SAVE_DT"]

DEFAULT_SAVE_DT = 0.01  # s; default spacing of the save grid

# Counts how often `_solve` is traced (tests check that repeated calls do not retrace).
TRACE_COUNT = {"solve": 0}


def _safe_params(p: DrillString):
    """Replace the fields of invalid lanes by defaults so a bad lane cannot poison the
    solve with NaN; the lane is then reported as INVALID_PARAMS."""
    valid = p.is_valid()
    default = p.default_like()
    safe = jax.tree_util.tree_map(lambda a, d: jnp.where(valid, a, d), p, default)
    return safe, valid


def _safe_inputs(inputs: AbstractInput, p: DrillString, valid):
    """Constant inputs of an invalid lane are replaced by the (sanitised) parameters'
    values; a lane whose inputs are non-finite or out of range at t = 0 is marked invalid."""
    om0, w0 = inputs(jnp.asarray(0.0))
    valid = valid & jnp.isfinite(om0) & jnp.isfinite(w0) & (om0 > 0) & (w0 >= 0)
    if isinstance(inputs, ConstantInput):
        inputs = ConstantInput(omega=jnp.where(valid, inputs.omega, p.omega), wob=jnp.where(valid, inputs.wob, p.wob))
    return inputs, valid


def build_field(p: DrillString, inputs: AbstractInput | None, settings: SolveSettings) -> DrillStringField:
    """The vector field of one run (or of a batch, with batched leaves): parameters and
    inputs sanitised once, coefficients derived once. `field.active` is False for a lane
    with invalid values (its state stays frozen; its result code is INVALID_PARAMS)."""
    p, valid = _safe_params(p)
    inputs = ConstantInput.from_params(p) if inputs is None else inputs
    inputs, valid = _safe_inputs(inputs, p, valid)
    return DrillStringField(p=p, coeffs=derive(p), inputs=inputs, delta=settings.delta,
                            contact=settings.contact, active=valid)


def start_state(field: DrillStringField, y0):
    """`y0` (or the default initial state where `y0` is None), replaced by a finite default
    state where the lane is invalid: under `vmap` an invalid lane then costs a few steps
    instead of running the whole batch to `max_steps`."""
    own = initial_state(field.p, field.inputs, field.coeffs) if y0 is None else jnp.asarray(y0, dtype=jnp.float64)
    parked = initial_state(field.p.default_like(), start="steady")
    return jnp.where(field.active & jnp.all(jnp.isfinite(own)), own, parked)


def result_code(result, ys, active):
    """The `RESULTS` code of a solve from diffrax's `result`, its saved states `ys` and the
    field's `active` flag (None or a boolean array)."""
    ok = result == diffrax.RESULTS.successful
    code = jnp.where(ok, RESULTS.SUCCESS,
                     jnp.where(result == diffrax.RESULTS.max_steps_reached, RESULTS.MAX_STEPS, RESULTS.SOLVER_FAILED))
    code = jnp.where(ok & ~jnp.all(jnp.isfinite(ys)), RESULTS.NONFINITE, code)
    return code if active is None else jnp.where(active, code, RESULTS.INVALID_PARAMS)


def solve_field(field: DrillStringField, y0, ts, t1, settings: SolveSettings, *, max_steps: int, adjoint=None):
    """`diffeqsolve` of `field` from `y0` at t = 0 to `t1`, saving at `ts`. Returns
    `(ys, code, stats)`: states (len(ts), n_state), the `RESULTS` code, the step counts."""
    kwargs = {} if adjoint is None else {"adjoint": adjoint}
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field), settings.solver, t0=0.0, t1=t1, dt0=None, y0=y0,
        saveat=diffrax.SaveAt(ts=ts), stepsize_controller=settings.controller(field.inputs.jump_ts),
        max_steps=max_steps, throw=False, **kwargs,
    )
    code = result_code(sol.result, sol.ys, field.active)
    stats = {k: sol.stats[k] for k in ("num_steps", "num_accepted_steps", "num_rejected_steps")}
    return sol.ys, code, stats


class Solution(NamedTuple):
    """What `solve_arrays` returns: the field that was solved (so forces and summaries are
    evaluated on it, not rebuilt), the states at the save times, the result code, the
    step counts."""

    field: DrillStringField
    ys: Any
    code: Any
    stats: dict


def run_field(field: DrillStringField, y0, ts, t1, settings: SolveSettings, *,
              differentiated: bool = False) -> Solution:
    """Solve an already built `field` from `y0` (None: the default initial state).

    `differentiated=True`: a solve that is differentiated in reverse mode. Its step budget
    is `settings.steps_for(t1, differentiated=True)` (`t1` must then be concrete) and its
    adjoint `settings.adjoint`: None (the default) or "discrete" is jaxdrill's discrete
    adjoint (`solve_saved_discrete`: the same forward solve and values), a diffrax adjoint
    that one. A forward solve (`differentiated=False`) takes the forward budget, and a
    diffrax adjoint where `settings.adjoint` is one (diffrax's default otherwise: the
    discrete adjoint stores every step of the budget, which a forward budget does not
    size)."""
    y0 = start_state(field, y0)
    adjoint = settings.adjoint
    if not differentiated:
        adjoint = None if isinstance(adjoint, str) else adjoint
        ys, code, stats = solve_field(field, y0, ts, t1, settings, max_steps=settings.steps_for(0.0), adjoint=adjoint)
        return Solution(field, ys, code, stats)
    max_steps = settings.steps_for(float(t1), differentiated=True)
    if adjoint is None or isinstance(adjoint, str):  # None or "discrete": one meaning
        ys, result, stats = solve_saved_discrete(field, y0, ts, t1, settings, max_steps=max_steps)
        return Solution(field, ys, result_code(result, ys, field.active), stats)
    ys, code, stats = solve_field(field, y0, ts, t1, settings, max_steps=max_steps, adjoint=adjoint)
    return Solution(field, ys, code, stats)


def solve_arrays(p: DrillString, y0, ts, t1, inputs: AbstractInput | None = None,
                 settings: SolveSettings = EXACT, *, differentiated: bool = False) -> Solution:
    """Pure, traceable core of `simulate` (no checks on concrete values, no warnings):
    `build_field` then `run_field`. `y0=None` uses the default initial state;
    `inputs=None` the constant rpm/wob of `p`. Safe under `vmap` and `grad`."""
    return run_field(build_field(p, inputs, settings), y0, ts, t1, settings, differentiated=differentiated)


def trajectory(field: DrillStringField, ts, ys, code, stats) -> Trajectory:
    """The forces of `field` at the saved states, and everything wrapped in a `Trajectory`."""
    f = jax.vmap(field.forces)(ts, ys)
    shape = jnp.shape(ts)
    return Trajectory(
        t=ts, ys=ys, F_ob=f.F_ob, T_ob=f.T_ob, F_cr=f.F_cr, F_ct=f.F_ct, p_b=f.p_b,
        omega=jnp.broadcast_to(f.omega, shape), wob=jnp.broadcast_to(f.wob, shape),
        rop=jnp.broadcast_to(f.rop, shape), motor_torque=f.T_m, result=code, stats=stats, contact=field.contact,
        layout=field.layout,
    )


@eqx.filter_jit
def _solve(p, y0, use_default_y0, ts, t1, inputs, settings, start_index):
    TRACE_COUNT["solve"] += 1  # Python side effect: runs once per trace only
    # One compilation serves a given y0 and every named start: traced switches, not
    # `y0=None` or a start name, which would be static configurations of their own.
    field = build_field(p, inputs, settings)
    y0 = jnp.where(use_default_y0, named_start(field, start_index), y0)
    sol = run_field(field, y0, ts, t1, settings)
    return trajectory(field, ts, sol.ys, sol.code, sol.stats)


def start_as_data(p: DrillString, start: str | None = None):
    """`(p', index)`: `p` with its static `start` field set to the default, and the index in
    `START_STATES` of `start` (default `p.start`) as a traced integer, for `named_start`.
    A compiled solve then serves every named start: the static field would make each one a
    compilation of its own."""
    index = jnp.asarray(START_STATES.index(check_start(p.start if start is None else start)))
    return (p if p.start == START_STATES[0] else p.replace(start=START_STATES[0])), index


def named_start(field: DrillStringField, index):
    """The named start `START_STATES[index]` (traced `index`) of a built `field`: every
    start is built and one is selected, so the choice is data, not graph."""
    return jnp.stack([initial_state(field.p, field.inputs, field.coeffs, s) for s in START_STATES])[index]


def check_t1(t1, name: str = "t1") -> float:
    """`t1` as a finite float > 0 s, or a `ValueError` naming it."""
    try:
        v = float(t1)
    except (TypeError, ValueError):
        raise ValueError(f"`{name}` must be a number of seconds, got {t1!r}.") from None
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"`{name}` must be a finite time > 0 s, got {t1!r}.")
    return v


def check_y0(y0, p: DrillString | None = None):
    """`y0` as a finite float64 numpy array of `p`'s state size (`state_layout(p).size`; `p`
    None: the paper's 9), None passes; else a `ValueError` naming the states."""
    if y0 is None:
        return None
    lay = state_layout(p) if p is not None else StateLayout()
    y0 = np.asarray(y0, dtype=np.float64)
    if y0.shape != (lay.size,):
        names = ", ".join(lay.names) if lay.size <= 16 else ", ".join(lay.names[:13]) + f", ... ({lay.size} states)"
        raise ValueError(f"`y0` must have shape ({lay.size},) ({names}), got shape {y0.shape}"
                         + (" (a top drive adds omega_td, e_i)." if lay.size == 9 and y0.shape == (11,) else "."))
    if not np.all(np.isfinite(y0)):
        raise ValueError(f"`y0` must be finite, got {y0}.")
    return y0


def simulate(
    p: DrillString,
    *,
    t1: float,
    ts=None,
    y0=None,
    start: str | None = None,
    settings: SolveSettings | None = None,
    schedule: AbstractInput | None = None,
    throw: bool = False,
    **shortcuts,
) -> Trajectory:
    """Simulate the drill string from t = 0 to `t1` (s).

    **Arguments**

    - `p`: the `DrillString`.
    - `t1`: final time in s (> 0).
    - `ts`: save times in s, non-decreasing, within [0, t1]; default every 0.01 s (a
      default grid larger than half the machine's memory raises `ValueError` with its size
      in GiB before anything is allocated).
    - `y0`: initial state, the 9 numbers [x, y, ẋ, ẏ, z, ż, φ, φ̇, φ_rt] (SI), with a top
      drive 11 (adding ω_td, e_I), with a distributed pipe 4(N−1) more (its nodes; the
      order is `jd.state_layout(p).names`); or
    - `start`: a named start of docs/model.md section 5, "steady", "wall" (collars on the
      wall, whirling backward) or "rest" (`jd.initial_state(p, start=...)`); default
      `p.start` ("steady" unless the `DrillString` says otherwise). Give `y0` or `start`,
      not both.
    - `settings`: a `SolveSettings` (default `EXACT`: Tsit5, rtol 1e-8, atol 1e-10, exact
      contact); any of its fields may be given as a keyword shortcut instead, e.g.
      `contact="smooth"`, `rtol=1e-10`, `solver="dopri8"`.
    - `schedule`: operating inputs Ω(t), W_ob(t) in place of the constant `p.rpm`, `p.wob`.
    - `throw`: raise `SimulationError` if the solve fails (else a `RuntimeWarning`).

    Returns a `Trajectory`. Compiles once per static configuration (solver, contact,
    max_steps, shape of `ts`, kind of schedule); new tolerances, `delta`, `t1` or
    parameter values reuse the compiled solve.
    """
    if not isinstance(p, DrillString):
        raise TypeError(f"`p` must be a jaxdrill.DrillString, got {type(p).__name__}.")
    settings = resolve_settings(settings, EXACT, shortcuts)
    t1f = check_t1(t1)
    if ts is None:
        n_save = int(round(t1f / DEFAULT_SAVE_DT)) + 1
        check_save_memory(n_save, 1, "simulate", f"shorten `t1` ({t1f:g} s) or pass coarser save times `ts` "
                          f"(default every {DEFAULT_SAVE_DT:g} s)")
        ts = np.linspace(0.0, t1f, n_save)
    ts = np.asarray(ts, dtype=np.float64)
    if ts.ndim != 1 or ts.size == 0:
        raise ValueError(f"`ts` must be a non-empty 1-D array of times, got shape {ts.shape}.")
    if not np.all(np.isfinite(ts)) or ts[0] < 0 or ts[-1] > t1f or np.any(np.diff(ts) < 0):
        raise ValueError(
            f"`ts` must be finite, non-decreasing and within [0, t1={t1f}], got [{ts[0]}, ..., {ts[-1]}]."
        )
    y0 = check_y0(y0, p)
    if y0 is not None and start is not None:
        raise ValueError(f"Give `y0` or `start`, not both (got start={start!r} and a y0).")
    start = check_start(p.start if start is None else start)
    inputs = ConstantInput.from_params(p) if schedule is None else schedule
    if not isinstance(inputs, AbstractInput):
        raise TypeError(f"`schedule` must be a jaxdrill schedule, got {type(schedule).__name__}.")

    p, start_index = start_as_data(p, start)
    traj = _solve(p, jnp.zeros(state_layout(p).size) if y0 is None else jnp.asarray(y0), jnp.asarray(y0 is None),
                  jnp.asarray(ts), jnp.asarray(t1f), inputs, settings, start_index)
    if not traj.success:
        msg = f"simulate: {traj.message} (result code {np.asarray(traj.result).tolist()})."
        if throw:
            raise SimulationError(msg)
        warnings.warn(msg, RuntimeWarning, stacklevel=2)
    return traj
