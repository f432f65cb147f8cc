"""`solve_saved_discrete`: a solve whose reverse-mode derivative is a hand-written discrete
adjoint of the accepted Runge-Kutta steps (a `jax.custom_vjp`), for the optimiser's segments.

Why: one gradient through diffrax's `RecursiveCheckpointAdjoint` cost 10-14 forward
evaluations of the schedule objective on a 2-core CPU (`benchmarks/gradient_cost.py`); the
time goes to XLA:CPU's reverse loop, which per step replays diffrax's whole loop body
(controller, save logic, dynamic slices of the stored carry) as many small kernels. Saving
fewer outputs does not help (measured: with only the final state saved the ratio was 12-14,
and with the window measures as quadrature states 16). This adjoint's reverse step is the
VJP of the Runge-Kutta step alone: 6.9-8.7 forward evaluations instead of 10-14 (the table
in `schedule_objective`), the rest being the step's VJP itself (~45 us against ~7 us for a
forward step of diffrax's solve).

What it does:

- forward: the same `diffeqsolve` as `solve_field` (same solver, controller and step
  sequence, so the same values at the save times), also saving every accepted step
  (`SaveAt(steps=True)`: one (9,) row per step, `max_steps` rows);
- reverse: the cotangents of the saved states are pulled back through the dense
  interpolation of the step that holds each save time, all saves at once (`vmap`); then one
  `lax.while_loop` runs backwards over the accepted steps, each iteration the VJP of one whole
  Runge-Kutta step (`solver.step` of the same solver, recomputed from the stored start state),
  adding the saves' cotangents of that step's start state.

The accepted step times are constants of the derivative (not differentiated): this is the
exact derivative of the discrete map along the forward solve's own step sequence. diffrax's
`RecursiveCheckpointAdjoint` does the same (it does not differentiate the controller's
choice of step): the two gradients agree to ~1e-13 relative (tests/test_optimise.py,
`benchmarks/gradient_cost.py`); both match central differences of the objective. The steps
clipped to the schedule's kinks (`jump_ts`) start 1 ulp after the kink in diffrax; the
reverse steps start at the stored step end instead, a difference far below the tolerances.
Only the perturbed leaves of the field (under `grad` of the schedule objective: the
schedule's) are differentiated. Memory: `max_steps` rows of the state, as the checkpoint
adjoint with one checkpoint per step.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from ..model.vector_field import DrillStringField
from .settings import SolveSettings

__all__ = ["solve_saved_discrete"]


def _step(solver, field: DrillStringField, t0, t1, y0):
    """One step of `solver` from `(t0, y0)` to `t1` through its public `step`: `(y1,
    dense_info)`. The first stage is evaluated afresh (`solver.init`), which for an FSAL
    solver is the value the forward solve carried. (diffrax runs the stages in an inner
    loop; on XLA:CPU that loop's VJP measured faster than the VJP of the same step written
    out stage by stage: ~45 against ~55-110 us per step, since the unrolled graph splits
    into ~270 small kernels.)"""
    term = diffrax.ODETerm(field)
    state = solver.init(term, t0, t1, y0, None)
    y1, _, dense, _, _ = solver.step(term, t0, t1, y0, None, state, False)
    return y1, dense


def _interpolate(solver, field, t0, t1, y0, t):
    """The solver's dense output of the step [t0, t1] from `y0`, at `t`."""
    _, dense = _step(solver, field, t0, t1, y0)
    return solver.interpolation_cls(t0=t0, t1=t1, **dense).evaluate(t)


def _diffeqsolve(field, y0, saveat, t1, settings: SolveSettings, max_steps: int):
    return diffrax.diffeqsolve(
        diffrax.ODETerm(field), settings.solver, t0=0.0, t1=t1, dt0=None, y0=y0, saveat=saveat,
        stepsize_controller=settings.controller(field.inputs.jump_ts), max_steps=max_steps, throw=False,
    )


@eqx.filter_custom_vjp
def _solve(vjp_arg, ts, t1, settings: SolveSettings, max_steps: int):
    field, y0 = vjp_arg
    sol = _diffeqsolve(field, y0, diffrax.SaveAt(ts=ts), t1, settings, max_steps)
    return sol.ys, sol.result


@_solve.def_fwd
def _solve_fwd(perturbed, vjp_arg, ts, t1, settings, max_steps):
    del perturbed
    field, y0 = vjp_arg
    saveat = diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts), diffrax.SubSaveAt(steps=True)])
    sol = _diffeqsolve(field, y0, saveat, t1, settings, max_steps)
    ys, steps_t, steps_y = sol.ys[0], sol.ts[1], sol.ys[1]
    n = sol.stats["num_accepted_steps"]
    return (ys, sol.result), (steps_t, steps_y, n)


@_solve.def_bwd
def _solve_bwd(residuals, grad_obj, perturbed, vjp_arg, ts, t1, settings, max_steps):
    del t1
    steps_t, steps_y, n = residuals
    field, y0 = vjp_arg
    solver = settings.solver
    ybar = grad_obj[0]
    # Only the perturbed leaves (e.g. the schedule's, not the drill string's) are
    # differentiated: every other leaf would add its own reductions to each step's VJP.
    fdiff, fstatic = eqx.partition(field, perturbed[0])
    y0bar = jnp.zeros_like(y0)
    if ybar is None:  # only the result code was used
        return jax.tree_util.tree_map(jnp.zeros_like, fdiff), y0bar
    # Step k runs from (t_a[k], y_a[k]) to steps_t[k]; rows >= n are padding (inf).
    idx = jnp.arange(steps_t.shape[0])
    valid = idx < n
    t_a = jnp.where(valid, jnp.concatenate([jnp.zeros(1), steps_t[:-1]]), 0.0)
    t_b = jnp.where(valid, steps_t, 1.0)
    y_a = jnp.where(valid[:, None], jnp.concatenate([y0[None], steps_y[:-1]]), y0[None])

    # The save times: the step holding each one (t_a < t <= t_b), all pulled back at once.
    k_save = jnp.clip(jnp.searchsorted(steps_t, ts, side="left"), 0, jnp.maximum(n - 1, 0))
    ok = (k_save < n)[:, None] & jnp.all(jnp.isfinite(ybar), axis=-1, keepdims=True)
    ybar = jnp.where(ok, ybar, 0.0)

    def saves(ya, fd):
        fld = eqx.combine(fd, fstatic)
        return jax.vmap(lambda y, a, b, t: _interpolate(solver, fld, a, b, y, t))(ya, t_a[k_save], t_b[k_save], ts)

    _, vjp_saves = jax.vjp(saves, y_a[k_save], fdiff)
    ya_bar, f_bar = vjp_saves(ybar)
    rows = steps_t.shape[0]
    c = jax.ops.segment_sum(ya_bar, k_save, num_segments=rows)  # per step start state

    def step_y(y, fd, a, b):
        return _step(solver, eqx.combine(fd, fstatic), a, b, y)[0]

    def body(carry):
        k, lam, gf = carry
        _, vjp_step = jax.vjp(lambda y, fd: step_y(y, fd, t_a[k], t_b[k]), y_a[k], fdiff)
        ly, lf = vjp_step(lam)
        return k - 1, ly + c[k], jax.tree_util.tree_map(jnp.add, gf, lf)

    # Backwards over the accepted steps: lam is the cotangent of step k's end state.
    _, lam, f_bar = jax.lax.while_loop(lambda cr: cr[0] >= 0, body, (n - 1, jnp.zeros_like(y0), f_bar))
    return f_bar, lam


def solve_saved_discrete(field: DrillStringField, y0, ts, t1, settings: SolveSettings, *, max_steps: int):
    """`diffeqsolve` of `field` from `y0` at t = 0 to `t1` (s), saving at `ts`, like
    `solve_field`, but differentiated in reverse mode by the discrete adjoint of the accepted
    steps (module docstring). Returns `(ys, result)`: the states (len(ts), 9) and diffrax's
    result. Differentiable with respect to `field` (parameters, schedule) and `y0`; `ts`,
    `t1` and `settings` are constants. `max_steps` rows of 9 numbers are stored."""
    return _solve((field, y0), ts, t1, settings, max_steps)
