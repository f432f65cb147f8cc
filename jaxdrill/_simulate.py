"""`simulate`: one run of the drill-string model with diffrax, and its `Trajectory`.

The user-facing `simulate` checks its arguments, builds the vector field, calls one
compiled solve (`_solve`, compiled once per static configuration) and wraps the result.
Sweeps and optimisers call `solve_arrays` directly under `vmap`/`grad`.
"""

from __future__ import annotations

import warnings
from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._inputs import AbstractInput, ConstantInput
from ._params import DrillString, derive
from ._vector_field import DrillStringField, forces, initial_state

__all__ = ["simulate", "Trajectory", "RESULT_MESSAGES", "SimulationError", "solve_arrays"]

# Result codes: integers (so they vmap) with messages. 0 is success.
SUCCESS, MAX_STEPS, NONFINITE, SOLVER_FAILED, INVALID_PARAMS = 0, 1, 2, 3, 4
RESULT_MESSAGES = {
    SUCCESS: "success",
    MAX_STEPS: "the solver hit `max_steps` before t1 (raise max_steps, loosen rtol/atol, or shorten t1)",
    NONFINITE: "the state became non-finite (NaN or inf)",
    SOLVER_FAILED: "the solver failed (step size collapsed or another diffrax error)",
    INVALID_PARAMS: "invalid parameter values (see DrillString's checks); the point was not solved",
}

_SOLVERS = {
    "tsit5": diffrax.Tsit5,
    "dopri5": diffrax.Dopri5,
    "dopri8": diffrax.Dopri8,
    "bosh3": diffrax.Bosh3,
    "heun": diffrax.Heun,
}

DEFAULT_DELTA = 1e-4  # m; width of the smooth contact surrogate (0.1 s_o)
DEFAULT_SAVE_DT = 0.01  # s; default spacing of the save grid
DEFAULT_MAX_STEPS = 1_000_000

# Counts how often `_solve` is traced (tests check that repeated calls do not retrace).
TRACE_COUNT = {"solve": 0}


class SimulationError(RuntimeError):
    """Raised by `simulate(..., throw=True)` when the solve does not succeed."""


def _get_solver(solver):
    if isinstance(solver, diffrax.AbstractSolver):
        return solver
    if isinstance(solver, str) and solver.lower() in _SOLVERS:
        return _SOLVERS[solver.lower()]()
    raise ValueError(
        f"`solver` must be a diffrax solver or one of {sorted(_SOLVERS)}, got {solver!r}."
    )


def _safe_params(p: DrillString):
    """Replace the fields of invalid lanes by defaults so a bad lane cannot poison the
    solve with NaN; the lane is then reported as INVALID_PARAMS."""
    valid = p.is_valid()
    default = DrillString(lateral_stiffness=p.lateral_stiffness)
    safe = jax.tree_util.tree_map(lambda a, d: jnp.where(valid, a, d), p, default)
    return safe, valid


def _safe_inputs(inputs: AbstractInput, p: DrillString, valid):
    """Constant inputs of an invalid lane are replaced by the (sanitised) parameters'
    values; a lane whose inputs are non-finite at t = 0 is marked invalid."""
    om0, w0 = inputs(jnp.asarray(0.0))
    valid = valid & jnp.isfinite(om0) & jnp.isfinite(w0) & (om0 > 0) & (w0 >= 0)
    if isinstance(inputs, ConstantInput):
        inputs = ConstantInput(
            omega=jnp.where(valid, inputs.omega, p.omega), wob=jnp.where(valid, inputs.wob, p.wob)
        )
    return inputs, valid


def solve_arrays(
    p: DrillString,
    y0,
    ts,
    t1,
    inputs: AbstractInput,
    *,
    contact: str = "exact",
    delta=DEFAULT_DELTA,
    solver=None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int = DEFAULT_MAX_STEPS,
    adjoint=None,
):
    """Pure, traceable core of `simulate` (no checks on concrete values, no warnings).

    Returns `(ys, code, stats)`: states at `ts` (shape (len(ts), 9)), an int result code
    (see `RESULT_MESSAGES`) and a dict of step counts. Safe under `vmap` and `grad`.
    `y0=None` uses the default initial state.
    """
    solver = diffrax.Tsit5() if solver is None else _get_solver(solver)
    p, valid = _safe_params(p)
    inputs, valid = _safe_inputs(inputs, p, valid)
    c = derive(p)
    if y0 is None:
        y0 = initial_state(p, inputs)
    y0 = jnp.asarray(y0, dtype=jnp.float64)
    # An invalid lane is frozen at a finite state (zero vector field): under vmap it
    # then costs a few steps instead of running the whole batch to max_steps.
    y0 = jnp.where(valid & jnp.all(jnp.isfinite(y0)), y0, initial_state(DrillString(lateral_stiffness=p.lateral_stiffness)))
    field = DrillStringField(
        p=p, coeffs=c, inputs=inputs, delta=jnp.asarray(delta, float), contact=contact, active=valid
    )
    controller = diffrax.PIDController(rtol=rtol, atol=atol)
    if inputs.jump_ts is not None:
        controller = diffrax.ClipStepSizeController(controller, jump_ts=inputs.jump_ts)
    kwargs = {} if adjoint is None else {"adjoint": adjoint}
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        solver,
        t0=0.0,
        t1=t1,
        dt0=None,
        y0=y0,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=controller,
        max_steps=max_steps,
        throw=False,
        **kwargs,
    )
    ys = sol.ys
    ok = sol.result == diffrax.RESULTS.successful
    code = jnp.where(
        ok, SUCCESS, jnp.where(sol.result == diffrax.RESULTS.max_steps_reached, MAX_STEPS, SOLVER_FAILED)
    )
    finite = jnp.all(jnp.isfinite(ys))
    code = jnp.where(ok & ~finite, NONFINITE, code)
    code = jnp.where(valid, code, INVALID_PARAMS)
    stats = {
        "num_steps": sol.stats["num_steps"],
        "num_accepted_steps": sol.stats["num_accepted_steps"],
        "num_rejected_steps": sol.stats["num_rejected_steps"],
    }
    return ys, code, stats


class Trajectory(eqx.Module):
    """A simulated run at its save times `t` (s).

    States: `x, y` (m), `x_dot, y_dot` (m/s), `z` (m), `z_dot` (m/s), `phi` (rad),
    `phi_dot` (rad/s), `phi_rt` (rad). Derived: `r` (m), `theta` (rad), `r_dot` (m/s),
    `theta_dot` (rad/s). Forces: `F_ob` (N), `T_ob` (N m), `F_cr`, `F_ct` (N). Operating
    inputs at `t`: `omega` (rad/s), `wob` (N). `result` is the integer result code
    (`RESULT_MESSAGES`); `stats` holds the solver's step counts.
    """

    t: Any
    ys: Any
    F_ob: Any
    T_ob: Any
    F_cr: Any
    F_ct: Any
    p_b: Any
    omega: Any
    wob: Any
    rop: Any
    result: Any
    stats: dict
    contact: str = eqx.field(static=True, default="exact")

    def _col(self, i):
        return self.ys[..., i]

    x = property(lambda s: s._col(0))
    y = property(lambda s: s._col(1))
    x_dot = property(lambda s: s._col(2))
    y_dot = property(lambda s: s._col(3))
    z = property(lambda s: s._col(4))
    z_dot = property(lambda s: s._col(5))
    phi = property(lambda s: s._col(6))
    phi_dot = property(lambda s: s._col(7))
    phi_rt = property(lambda s: s._col(8))

    @property
    def r(self):
        return jnp.hypot(self.x, self.y)

    @property
    def theta(self):
        """Whirl angle θ = atan2(y, x) (rad), unwrapped along time."""
        return jnp.unwrap(jnp.arctan2(self.y, self.x), axis=-1)

    @property
    def r_dot(self):
        r = self.r
        return jnp.where(r > 0, (self.x * self.x_dot + self.y * self.y_dot) / jnp.where(r > 0, r, 1.0), 0.0)

    @property
    def theta_dot(self):
        r2 = self.x**2 + self.y**2
        return jnp.where(r2 > 0, (self.x * self.y_dot - self.y * self.x_dot) / jnp.where(r2 > 0, r2, 1.0), 0.0)

    @property
    def y_final(self):
        """The last saved state (9,), e.g. to continue a run."""
        return self.ys[..., -1, :]

    @property
    def success(self) -> bool:
        return bool(np.all(np.asarray(self.result) == SUCCESS))

    @property
    def message(self) -> str:
        codes = np.unique(np.asarray(self.result))
        return "; ".join(RESULT_MESSAGES.get(int(k), f"unknown code {int(k)}") for k in codes)

    def to_dict(self) -> dict[str, np.ndarray]:
        """Every named array as numpy (for saving with `np.savez`)."""
        names = ["t", "x", "y", "x_dot", "y_dot", "z", "z_dot", "phi", "phi_dot", "phi_rt",
                 "r", "theta", "r_dot", "theta_dot", "F_ob", "T_ob", "F_cr", "F_ct", "p_b",
                 "omega", "wob", "rop", "result"]
        return {n: np.asarray(getattr(self, n)) for n in names}


def trajectory_from_arrays(p, ts, ys, code, stats, inputs, contact, delta) -> Trajectory:
    """Evaluate forces at the saved states and wrap everything in a `Trajectory`."""
    p, valid = _safe_params(p)
    inputs, _ = _safe_inputs(inputs, p, valid)
    c = derive(p)
    f = jax.vmap(lambda t, y: forces(t, y, p, c, inputs, contact, delta))(ts, ys)
    return Trajectory(
        t=ts, ys=ys, F_ob=f.F_ob, T_ob=f.T_ob, F_cr=f.F_cr, F_ct=f.F_ct, p_b=f.p_b,
        omega=jnp.broadcast_to(f.omega, ts.shape), wob=jnp.broadcast_to(f.wob, ts.shape),
        rop=jnp.broadcast_to(f.rop, ts.shape), result=code, stats=stats, contact=contact,
    )


@eqx.filter_jit
def _solve(p, y0, use_default_y0, ts, t1, inputs, delta, contact, solver, rtol, atol, max_steps):
    TRACE_COUNT["solve"] += 1  # Python side effect: runs once per trace only
    # One compilation serves both a given y0 and the default one (a traced switch, not
    # `y0=None`, which would be a second static configuration).
    y0 = jnp.where(use_default_y0, initial_state(p, inputs), y0)
    ys, code, stats = solve_arrays(
        p, y0, ts, t1, inputs, contact=contact, delta=delta, solver=solver,
        rtol=rtol, atol=atol, max_steps=max_steps,
    )
    return trajectory_from_arrays(p, ts, ys, code, stats, inputs, contact, delta)


def _check_positive_int(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
        raise ValueError(f"`{name}` must be a positive integer, got {v!r}.")


def simulate(
    p: DrillString,
    *,
    t1: float,
    ts=None,
    y0=None,
    contact: str = "exact",
    delta: float = DEFAULT_DELTA,
    solver="tsit5",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int = DEFAULT_MAX_STEPS,
    schedule: AbstractInput | None = None,
    throw: bool = False,
) -> Trajectory:
    """Simulate the drill string from t = 0 to `t1` (s).

    **Arguments**
    - `p`: the `DrillString`.
    - `t1`: final time in s (> 0).
    - `ts`: save times in s, increasing, within [0, t1]; default every 0.01 s.
    - `y0`: initial state, the 9 numbers [x, y, ẋ, ẏ, z, ż, φ, φ̇, φ_rt] (SI); default
      MODEL.md section 5 (`jd.initial_state(p)`).
    - `contact`: "exact" (switching contact, eq. 5 and 10) or "smooth" (softplus surrogate
      of width `delta` in m; differentiable).
    - `solver`: "tsit5" (default), "dopri5", "dopri8", "bosh3", "heun" or a diffrax solver.
    - `rtol`, `atol`: tolerances of the PID step-size controller.
    - `max_steps`: step budget; hitting it is reported, not silent.
    - `schedule`: operating inputs Ω(t), W_ob(t) in place of the constant `p.rpm`, `p.wob`.
    - `throw`: raise `SimulationError` if the solve fails (else a `RuntimeWarning`).

    Returns a `Trajectory`. Compiles once per static configuration (contact, solver,
    tolerances, max_steps, shape of `ts`, kind of schedule).
    """
    if not isinstance(p, DrillString):
        raise TypeError(f"`p` must be a jaxdrill.DrillString, got {type(p).__name__}.")
    try:
        t1f = float(t1)
    except (TypeError, ValueError):
        raise ValueError(f"`t1` must be a number of seconds, got {t1!r}.") from None
    if not np.isfinite(t1f) or t1f <= 0:
        raise ValueError(f"`t1` must be a finite time > 0 s, got {t1!r}.")
    if contact not in ("exact", "smooth"):
        raise ValueError(f"`contact` must be 'exact' or 'smooth', got {contact!r}.")
    if contact == "smooth" and not (np.isfinite(delta) and delta > 0):
        raise ValueError(f"`delta` (smooth-contact width, m) must be > 0, got {delta!r}.")
    for name, v in (("rtol", rtol), ("atol", atol)):
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
            raise ValueError(f"`{name}` must be a float > 0, got {v!r}.")
    _check_positive_int("max_steps", max_steps)
    solver_obj = _get_solver(solver)
    if ts is None:
        n = int(round(t1f / DEFAULT_SAVE_DT)) + 1
        ts = np.linspace(0.0, t1f, n)
    ts = np.asarray(ts, dtype=np.float64)
    if ts.ndim != 1 or ts.size == 0:
        raise ValueError(f"`ts` must be a non-empty 1-D array of times, got shape {ts.shape}.")
    if not np.all(np.isfinite(ts)) or ts[0] < 0 or ts[-1] > t1f or np.any(np.diff(ts) < 0):
        raise ValueError(
            f"`ts` must be finite, non-decreasing and within [0, t1={t1f}], got "
            f"[{ts[0]}, ..., {ts[-1]}]."
        )
    if y0 is not None:
        y0 = np.asarray(y0, dtype=np.float64)
        if y0.shape != (9,):
            raise ValueError(f"`y0` must have shape (9,) (x, y, ẋ, ẏ, z, ż, φ, φ̇, φ_rt), got shape {y0.shape}.")
        if not np.all(np.isfinite(y0)):
            raise ValueError(f"`y0` must be finite, got {y0}.")
    inputs = ConstantInput.from_params(p) if schedule is None else schedule
    if not isinstance(inputs, AbstractInput):
        raise TypeError(f"`schedule` must be a jaxdrill schedule, got {type(schedule).__name__}.")

    traj = _solve(
        p, jnp.zeros(9) if y0 is None else jnp.asarray(y0), jnp.asarray(y0 is None), jnp.asarray(ts),
        jnp.asarray(t1f), inputs,
        jnp.asarray(float(delta)), contact, solver_obj, float(rtol), float(atol), int(max_steps),
    )
    if not traj.success:
        msg = f"simulate: {traj.message} (result code {np.asarray(traj.result).tolist()})."
        if throw:
            raise SimulationError(msg)
        warnings.warn(msg, RuntimeWarning, stacklevel=2)
    return traj
