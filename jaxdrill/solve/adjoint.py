"""`solve_saved_discrete`: a solve whose reverse-mode derivative is a hand-written discrete
adjoint of the accepted Runge-Kutta steps (a `jax.custom_vjp`): what `run_field(...,
differentiated=True)` runs for `SolveSettings(adjoint="discrete")`, and what the segments of
`schedule_objective` run by default (`adjoint=None`).

Why: one gradient through diffrax's `RecursiveCheckpointAdjoint` costs 7-14 forward
evaluations of the schedule objective on a 2-core CPU (`benchmarks/gradient_cost.py`): its
reverse loop replays, per step, diffrax's whole loop body as a few hundred small XLA:CPU
kernels (~45 us a step against ~7 us forward), and a reverse pass that is one VJP of the
Runge-Kutta step per accepted step, in a loop, still costs 6.6-8.7 (the general path below).
What is cheap on a CPU is work done for many steps at once; the only truly sequential part
of the adjoint is a product of 9 x 9 matrices. Hence the blocked reverse pass:

- forward: the same `diffeqsolve` as `solve_field` (same solver, controller and step
  sequence, so the same values at the save times), also saving every accepted step
  (`SaveAt(steps=True)`: one (9,) row per step, `max_steps` rows);
- reverse, for an explicit Runge-Kutta solver and a derivative with respect to the schedule
  (the field sees it only through Ω(t), W_ob(t)): per block of `BLOCK` accepted steps, all at
  once (`vmap`), every step is recomputed stage by stage from its stored start state with the
  inputs at its stage times, and at each stage the field's Jacobians with respect to the
  state (9 x 9) and the inputs (9 x 2) come out of forward mode (11 tangents); a backward
  `lax.scan` over the block's steps then runs each step's Runge-Kutta adjoint from those
  matrices (per step one 9 x 9 transpose-product per stage); the inputs' cotangents are
  pulled back through the schedule, a block at a time. The saves' cotangents enter as
  cotangents of the start state and the stage increments of the step holding each save
  (diffrax's dense interpolation is linear in them), all saves at once.
- reverse, otherwise (another solver, or a derivative with respect to the drill string's
  parameters too): the saves pulled back through the interpolation all at once, then one
  `lax.while_loop` iteration per accepted step, the VJP of diffrax's own step.

Measured (`benchmarks/gradient_cost.py`, side by side in one run, 2-core CPU): one
gradient with the blocked pass costs 2.9-4.4 forward evaluations on a 5 s horizon and
2.8-4.6 on 50 s, against 6.6-8.7 with the general path and 7.1-9.9 with the checkpoint
adjoint; docs/performance.md ("Gradient cost") has the table.

The accepted step times are constants of the derivative (not differentiated): this is the
exact derivative of the discrete map along the forward solve's own step sequence. diffrax's
`RecursiveCheckpointAdjoint` does the same (it does not differentiate the controller's
choice of step): the gradients agree to ~1e-13 relative (tests/test_adjoint.py,
tests/test_optimise.py, `benchmarks/gradient_cost.py`); all match central differences of
the objective. The steps clipped to the schedule's kinks (`jump_ts`) start 1 ulp after the
kink in diffrax; the reverse steps start at the stored step end instead, a difference far
below the tolerances. Only the perturbed leaves of the field are differentiated. Memory:
`max_steps` rows of the state, plus one block's stage Jacobians (BLOCK x 7 x 9 x 11).
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..model.inputs import ConstantInput
from ..model.vector_field import DrillStringField
from .settings import SolveSettings

__all__ = ["solve_saved_discrete"]


def _step(solver, field: DrillStringField, t0, t1, y0):
    """One step of `solver` from `(t0, y0)` to `t1` through its public `step`: `(y1,
    dense_info)`. The first stage is evaluated afresh (`solver.init`), which for an FSAL
    solver is the value the forward solve carried."""
    term = diffrax.ODETerm(field)
    state = solver.init(term, t0, t1, y0, None)
    y1, _, dense, _, _ = solver.step(term, t0, t1, y0, None, state, False)
    return y1, dense


def _diffeqsolve(field, y0, saveat, t1, settings: SolveSettings, max_steps: int):
    return diffrax.diffeqsolve(
        diffrax.ODETerm(field), settings.solver, t0=0.0, t1=t1, dt0=None, y0=y0, saveat=saveat,
        stepsize_controller=settings.controller(field.inputs.jump_ts), max_steps=max_steps, throw=False,
    )


# --- the explicit Runge-Kutta step as a function of its stage inputs --------------------
# The field sees the schedule only through Ω(t), W_ob(t); given those at the stage times
# (u, shape (stages, 2)), a step is a plain function of (y0, u) that forward mode can
# differentiate (diffrax's own step cannot: its stage loop is a custom_vjp).


def _inputs_at(field: DrillStringField, times):
    """(Ω, W_ob) of `field.inputs` at `times` (any shape): an array of shape times.shape + (2,)."""
    f = field.inputs
    for _ in range(times.ndim):
        f = jax.vmap(f)
    return jnp.stack(f(times), axis=-1)


def _with_inputs(field: DrillStringField, u):
    """`field` with its inputs replaced by the constants `u` = (Ω, W_ob)."""
    return eqx.tree_at(lambda q: q.inputs, field, ConstantInput(u[0], u[1]))


def _tableau_arrays(tableau):
    """`(a, b, c)` of an explicit tableau as full numpy arrays: a (stages, stages) strictly
    lower triangular, b and c (stages,), c[0] = 0."""
    n = len(tableau.b_sol)
    a = np.zeros((n, n))
    for i in range(1, n):
        a[i, :i] = np.asarray(tableau.a_lower[i - 1], float)
    return a, np.asarray(tableau.b_sol, float), np.concatenate([[0.0], np.asarray(tableau.c, float)])


def _stage_times(tableau, t0, t1):
    """The times (stages,) at which an explicit Runge-Kutta step of `tableau` evaluates."""
    return t0 + jnp.asarray(_tableau_arrays(tableau)[2]) * (t1 - t0)


def _stages(tableau, field: DrillStringField, y0, u, t0, t1):
    """One explicit Runge-Kutta step of `tableau` from `(t0, y0)` to `t1`, stage i evaluated
    with the constant inputs `u[i]` = (Ω, W_ob): `(Y, k, y1)`, the stage states Y_i (stages,
    9), the stage increments k_i = h f(t_i, Y_i) (stages, 9; diffrax's dense information
    holds these) and the end state y0 + sum_i b_i k_i. The stages run in a `lax.scan`, so
    the field is traced (and compiled) once, not once per stage."""
    a, b, c = _tableau_arrays(tableau)
    h = t1 - t0

    def stage(k, x):  # k: the increments so far (zero rows for the stages still to come)
        i, a_i, c_i = x
        y_i = y0 + a_i @ k
        return k.at[i].set(h * _with_inputs(field, u[i])(t0 + c_i * h, y_i, None)), y_i

    k, ys = jax.lax.scan(stage, jnp.zeros((a.shape[0],) + y0.shape), (jnp.arange(a.shape[0]), a, c))
    return ys, k, y0 + jnp.tensordot(b, k, axes=1)


def _field_jacobians(field: DrillStringField, y, u, t):
    """The field's Jacobians at `(t, y)` with the constant inputs `u` = (Ω, W_ob), with
    respect to the state (9, 9) and to the inputs (9, 2), by forward mode (11 tangents)."""
    return jax.jacfwd(lambda y, u: _with_inputs(field, u)(t, y, None), argnums=(0, 1))(y, u)


def _fast_path(solver, field, perturbed) -> bool:
    """Whether the blocked adjoint applies: an explicit Runge-Kutta solver and a field whose
    perturbed leaves all lie in its inputs (the schedule)."""
    if not isinstance(solver, diffrax.AbstractERK):
        return False
    n_all = sum(bool(v) for v in jax.tree_util.tree_leaves(perturbed))
    n_inputs = sum(bool(v) for v in jax.tree_util.tree_leaves(perturbed.inputs))
    return n_all == n_inputs


def _stats(sol) -> dict:
    """The step counts of a diffrax solution (the keys `solve_field` reports)."""
    return {k: sol.stats[k] for k in ("num_steps", "num_accepted_steps", "num_rejected_steps")}


@eqx.filter_custom_vjp
def _solve(vjp_arg, ts, t1, settings: SolveSettings, max_steps: int):
    field, y0 = vjp_arg
    sol = _diffeqsolve(field, y0, diffrax.SaveAt(ts=ts), t1, settings, max_steps)
    return sol.ys, sol.result, _stats(sol)


@_solve.def_fwd
def _solve_fwd(perturbed, vjp_arg, ts, t1, settings, max_steps):
    del perturbed
    field, y0 = vjp_arg
    saveat = diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts), diffrax.SubSaveAt(steps=True)])
    sol = _diffeqsolve(field, y0, saveat, t1, settings, max_steps)
    ys, steps_t, steps_y = sol.ys[0], sol.ts[1], sol.ys[1]
    n = sol.stats["num_accepted_steps"]
    return (ys, sol.result, _stats(sol)), (steps_t, steps_y, n)


@_solve.def_bwd
def _solve_bwd(residuals, grad_obj, perturbed, vjp_arg, ts, t1, settings, max_steps):
    del t1
    steps_t, steps_y, n = residuals
    field, y0 = vjp_arg
    solver = settings.solver
    ybar = grad_obj[0]  # the result code and the step counts have no cotangent
    # Only the perturbed leaves (e.g. the schedule's, not the drill string's) are
    # differentiated: every other leaf would add its own reductions to each step's VJP.
    fdiff, fstatic = eqx.partition(field, perturbed[0])
    if ybar is None:  # only the result code was used
        return jax.tree_util.tree_map(jnp.zeros_like, fdiff), jnp.zeros_like(y0)
    rows = steps_t.shape[0]
    # Step k runs from (t_a[k], y_a[k]) to t_b[k]; rows >= n are padding, made steps of
    # length zero (a zero step is the identity and cannot overflow).
    valid = jnp.arange(rows) < n
    t_a = jnp.where(valid, jnp.concatenate([jnp.zeros(1), steps_t[:-1]]), 0.0)
    t_b = jnp.where(valid, steps_t, 0.0)
    y_a = jnp.where(valid[:, None], jnp.concatenate([y0[None], steps_y[:-1]]), y0[None])
    # The step holding each save time (t_a < t <= t_b). A save in no accepted step, as after
    # a failed solve, has a zero cotangent and is given a unit step (a finite interpolation).
    k_save = jnp.clip(jnp.searchsorted(steps_t, ts, side="left"), 0, jnp.maximum(n - 1, 0))
    ok = (k_save < n)[:, None] & jnp.all(jnp.isfinite(ybar), axis=-1, keepdims=True)
    ybar = jnp.where(ok, ybar, 0.0)
    saved = (t_a[k_save], jnp.where(valid[k_save], t_b[k_save], t_a[k_save] + 1.0), y_a[k_save])
    if _fast_path(solver, field, perturbed[0]):
        return _blocked(solver, fdiff, fstatic, y0, ybar, ts, k_save, saved, t_a, t_b, y_a, valid, n)
    return _looped(solver, fdiff, fstatic, y0, ybar, ts, k_save, saved, t_a, t_b, y_a, n)


def _looped(solver, fdiff, fstatic, y0, ybar, ts, k_save, saved, t_a, t_b, y_a, n):
    """The general reverse pass: the saves pulled back through the dense interpolation all
    at once, then one `while_loop` iteration per accepted step (the VJP of diffrax's step)."""

    def saves(ya, fd):
        fld = eqx.combine(fd, fstatic)

        def one(y, a, b, t):
            _, dense = _step(solver, fld, a, b, y)
            return solver.interpolation_cls(t0=a, t1=b, **dense).evaluate(t)

        return jax.vmap(one)(ya, saved[0], saved[1], ts)

    _, vjp_saves = jax.vjp(saves, saved[2], fdiff)
    ya_bar, f_bar = vjp_saves(ybar)
    c = jax.ops.segment_sum(ya_bar, k_save, num_segments=t_a.shape[0])  # per step start state

    def body(carry):
        k, lam, gf = carry
        step = lambda y, fd: _step(solver, eqx.combine(fd, fstatic), t_a[k], t_b[k], y)[0]  # noqa: E731
        _, vjp_step = jax.vjp(step, y_a[k], fdiff)
        ly, lf = vjp_step(lam)
        return k - 1, ly + c[k], jax.tree_util.tree_map(jnp.add, gf, lf)

    # Backwards over the accepted steps: lam is the cotangent of step k's end state.
    _, lam, f_bar = jax.lax.while_loop(lambda cr: cr[0] >= 0, body, (n - 1, jnp.zeros_like(y0), f_bar))
    return f_bar, lam


BLOCK = 128  # accepted steps per block of the blocked reverse pass (128-256 measured alike)


def _blocked(solver, fdiff, fstatic, y0, ybar, ts, k_save, saved, t_a, t_b, y_a, valid, n):
    """The reverse pass for a schedule-only derivative (module docstring). Per block of
    `BLOCK` accepted steps: every stage of every step of the block at once (`vmap`), its
    state, and the field's Jacobians there with respect to the state (9 x 9) and to the
    inputs (Ω, W_ob) (9 x 2), by forward mode; then a backward scan over the block's steps,
    each iteration the Runge-Kutta step's adjoint from those matrices (the only sequential
    part; the saves' cotangents enter it as cotangents of the stage increments); then the
    inputs' cotangents pulled back through the schedule."""
    tab = solver.tableau
    field = eqx.combine(fdiff, fstatic)
    a_full, b_np, _ = _tableau_arrays(tab)
    b_sol = jnp.asarray(b_np)
    n_st = b_np.shape[0]
    rows = t_a.shape[0]

    def times_of(a, b):
        return jax.vmap(lambda a, b: _stage_times(tab, a, b))(a, b)

    # The saves: cotangents of the start state and the stage increments of their step (the
    # interpolation is linear in y0, y1 and k; y1 = y0 + sum_i b_i k_i is folded in).
    ta_s, tb_s, ya_s = saved
    u_s = _inputs_at(field, times_of(ta_s, tb_s))
    _, k_s, _ = jax.vmap(lambda y, u, a, b: _stages(tab, field, y, u, a, b))(ya_s, u_s, ta_s, tb_s)

    def interpolate(y, k, a, b, t):
        y1 = y + jnp.tensordot(b_sol, k, axes=1)
        return solver.interpolation_cls(t0=a, t1=b, y0=y, y1=y1, k=k).evaluate(t)

    _, vjp_i = jax.vjp(jax.vmap(interpolate), ya_s, k_s, ta_s, tb_s, ts)
    cy_s, ck_s = vjp_i(ybar)[:2]
    pad = (-rows) % BLOCK
    cy = jnp.pad(jax.ops.segment_sum(cy_s, k_save, num_segments=rows), ((0, pad), (0, 0)))
    ck = jnp.pad(jax.ops.segment_sum(ck_s, k_save, num_segments=rows), ((0, pad), (0, 0), (0, 0)))
    t_a, t_b, valid = (jnp.pad(v, (0, pad)) for v in (t_a, t_b, valid))
    # The padding steps start from a real state (not zeros), so their Jacobians, multiplied
    # by h = 0, are finite wherever the field is (0 * inf would be NaN in the inputs' sum).
    y_a = jnp.pad(y_a, ((0, pad), (0, 0)), mode="edge")

    # the field's Jacobians at every stage of a block's steps: one batched call
    jacobians = jax.vmap(jax.vmap(lambda y, u, t: _field_jacobians(field, y, u, t)))

    def block(carry):
        j, lam, gf = carry
        sl = lambda v: jax.lax.dynamic_slice_in_dim(v, j * BLOCK, BLOCK)  # noqa: E731
        ta, tb, vb, ya, cyb, ckb = sl(t_a), sl(t_b), sl(valid), sl(y_a), sl(cy), sl(ck)
        times = times_of(ta, tb)
        u, vjp_u = jax.vjp(lambda fd: _inputs_at(eqx.combine(fd, fstatic), times), fdiff)
        # The stage states first, then the Jacobians at all of them in one call (the field
        # runs twice per stage; Jacobians inside the stage loop measured no faster).
        y_st = jax.vmap(lambda y, u, a, b: _stages(tab, field, y, u, a, b)[0])(ya, u, ta, tb)
        fy, fu = jacobians(y_st, u, times)  # (BLOCK, stages, 9, 9), (BLOCK, stages, 9, 2)
        h = tb - ta

        def back(lam, x):  # lam: cotangent of this step's end state
            fy_k, h_k, cy_k, ck_k, v_k = x
            kbar = [b_sol[i] * lam + ck_k[i] for i in range(n_st)]
            y0bar = lam + cy_k
            for i in reversed(range(n_st)):  # stage i's state Y_i = y0 + sum_j a_ij k_j
                ybar_i = h_k * (fy_k[i].T @ kbar[i])
                y0bar = y0bar + ybar_i
                for jj in range(i):
                    if a_full[i, jj] != 0:
                        kbar[jj] = kbar[jj] + a_full[i, jj] * ybar_i
            return jnp.where(v_k, y0bar, lam), jnp.where(v_k, jnp.stack(kbar), 0.0)

        lam, kbar = jax.lax.scan(back, lam, (fy, h, cyb, ckb, vb), reverse=True)
        # k_i = h f(t_i, Y_i, u_i): the inputs' cotangents h fu_i^T kbar_i
        (g,) = vjp_u(h[:, None, None] * jnp.einsum("bsi,bsil->bsl", kbar, fu))
        return j - 1, lam, jax.tree_util.tree_map(jnp.add, gf, g)

    n_blocks = (n + BLOCK - 1) // BLOCK
    start = (n_blocks - 1, jnp.zeros_like(y0), jax.tree_util.tree_map(jnp.zeros_like, fdiff))
    _, lam, f_bar = jax.lax.while_loop(lambda cr: cr[0] >= 0, block, start)
    return f_bar, lam


def solve_saved_discrete(field: DrillStringField, y0, ts, t1, settings: SolveSettings, *, max_steps: int):
    """`diffeqsolve` of `field` from `y0` at t = 0 to `t1` (s), saving at `ts`, like
    `solve_field`, but differentiated in reverse mode by the discrete adjoint of the accepted
    steps (module docstring). Returns `(ys, result, stats)`: the states (len(ts), 9),
    diffrax's result and the step counts (`num_steps`, `num_accepted_steps`,
    `num_rejected_steps`). Differentiable with respect to `field` (parameters, schedule) and `y0`; `ts`,
    `t1` and `settings` are constants. `max_steps` rows of 9 numbers are stored."""
    return _solve((field, y0), ts, t1, settings, max_steps)
