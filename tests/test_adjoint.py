"""The hand-written discrete adjoint (`jaxdrill.solve.adjoint`) against independent
references: diffrax's own step (the stage-by-stage step must reproduce it) and diffrax's
`RecursiveCheckpointAdjoint` (reverse mode through diffrax's loop), which differentiates the
same discrete map; central differences are in tests/test_optimise.py."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill.solve import SMOOTH
from jaxdrill.solve import adjoint as adj
from jaxdrill.solve.integrate import build_field, solve_field, start_state

P = jd.presets["mitigation"]
# both ramps inside a 1 s run, from a bouncing start
S = jd.Schedule(rpm=[40.0, 30.0, 50.0], wob=[44.76e3, 60e3, 70e3], t_switch=[0.3, 0.6], ramp=0.2,
                rpm_bounds=(10.0, 80.0), max_rpm_rate=1e3, max_wob_rate=1e6)
T1 = 1.0
TS = jnp.linspace(0.5, T1, 26)
TIGHT = SMOOTH.replace(rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("solver", ["dopri5", "tsit5", "dopri8"])
def test_stage_by_stage_step_reproduces_diffrax_step(solver):
    """`_stages` (the step as a function of its stage inputs) gives diffrax's end state and
    dense information (the stage increments h f) to rounding, on a state in contact."""
    settings = SMOOTH.replace(solver=solver)
    field = build_field(P, S, settings)
    y0 = start_state(field, jd.initial_state(P, S)) + jnp.array([1e-3, -2e-3, 0.05, 0.02, 0, 0, 0.3, 0.1, 0.0])
    t0, t1 = jnp.asarray(0.55), jnp.asarray(0.57)  # inside the first ramp
    tab = settings.solver.tableau
    y1_ref, dense = adj._step(settings.solver, field, t0, t1, y0)
    _, k, y1 = adj._stages(tab, field, y0, adj._inputs_at(field, adj._stage_times(tab, t0, t1)), t0, t1)
    k_ref = dense["k"]
    assert k.shape == k_ref.shape
    np.testing.assert_allclose(np.asarray(y1), np.asarray(y1_ref), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(np.asarray(k), np.asarray(k_ref), rtol=1e-12, atol=1e-14 * float(jnp.max(jnp.abs(k_ref))))


def _saved_states(p, s, settings, adjoint):
    """The states at `TS` of one solve, differentiated by the discrete adjoint or, as the
    reference, by diffrax's checkpoint adjoint."""
    field = build_field(p, s, settings)
    y0 = start_state(field, jd.initial_state(P, S))
    steps = settings.steps_for(T1, differentiated=True)
    if adjoint == "discrete":
        return adj.solve_saved_discrete(field, y0, TS, T1, settings, max_steps=steps)[0]
    return solve_field(field, y0, TS, T1, settings, max_steps=steps, adjoint=diffrax.RecursiveCheckpointAdjoint())[0]


def _objective(q, adjoint, settings):
    """A function of the saved states of one smooth-contact solve of the schedule `q`."""
    s = eqx.tree_at(lambda v: (v.rpm, v.wob, v.t_switch), S, (q["rpm"], q["wob"], q["t_switch"]))
    ys = _saved_states(P, s, settings, adjoint)
    # penetration below the rock, angular speed and radius: every state component counts
    return jnp.mean(jax.nn.softplus(-(ys[:, 4] - 1e-3) / 1e-4)) + 1e-2 * jnp.mean(ys[:, 7] ** 2) \
        + 1e3 * jnp.mean(ys[:, 0] ** 2 + ys[:, 1] ** 2)


def _params():
    return {"rpm": S.rpm, "wob": S.wob, "t_switch": S.t_switch}


def _compare(settings, monkeypatch, block):
    monkeypatch.setattr(adj, "BLOCK", block)
    q = _params()
    g = jax.jit(jax.grad(lambda v: _objective(v, "discrete", settings)))(q)
    g_ref = jax.jit(jax.grad(lambda v: _objective(v, "checkpoint", settings)))(q)
    for name in q:
        assert np.all(np.asarray(g_ref[name]) != 0.0), name
        np.testing.assert_allclose(np.asarray(g[name]), np.asarray(g_ref[name]), rtol=1e-9, atol=0.0, err_msg=name)


def test_blocked_adjoint_equals_the_checkpoint_adjoint_over_many_blocks(monkeypatch):
    """The blocked reverse pass (the schedule-only path; the general one is made to fail
    here) with blocks of 8 steps, so that the run spans many blocks and ends inside one."""
    monkeypatch.setattr(adj, "_looped", lambda *a: pytest.fail("the general path was taken"))
    _compare(TIGHT, monkeypatch, block=8)


@pytest.mark.slow
def test_blocked_adjoint_with_tsit5(monkeypatch):
    monkeypatch.setattr(adj, "_looped", lambda *a: pytest.fail("the general path was taken"))
    _compare(TIGHT.replace(solver="tsit5"), monkeypatch, block=16)


def test_general_path_differentiates_drill_string_parameters(monkeypatch):
    """A derivative with respect to the drill string's parameters (here the axial damping
    c_a and the rock stiffness k_c, through the derived coefficients) takes the general
    path, and agrees with the checkpoint adjoint."""
    monkeypatch.setattr(adj, "_blocked", lambda *a: pytest.fail("the blocked path was taken"))

    def obj(c, adjoint):
        ys = _saved_states(eqx.tree_at(lambda v: (v.c_a, v.k_c), P, (c[0], c[1])), S, TIGHT, adjoint)
        return jnp.mean(ys[:, 4]) + 1e-2 * jnp.mean(ys[:, 7])

    c = jnp.array([float(P.c_a), float(P.k_c)])
    g = jax.jit(jax.grad(lambda v: obj(v, "discrete")))(c)
    g_ref = jax.jit(jax.grad(lambda v: obj(v, "checkpoint")))(c)
    assert np.all(np.asarray(g_ref) != 0.0)
    np.testing.assert_allclose(np.asarray(g), np.asarray(g_ref), rtol=1e-9)


def test_adjoint_of_a_failed_solve_is_finite():
    """A solve that stops at its step budget: the gradient is finite (saves after the last
    accepted step carry no cotangent, and nothing divides by a zero step)."""
    field = build_field(P, S, TIGHT)
    y0 = start_state(field, jd.initial_state(P, S))

    def obj(q):
        s = eqx.tree_at(lambda v: v.rpm, S, q)
        f = eqx.tree_at(lambda v: v.inputs, field, build_field(P, s, TIGHT).inputs)
        ys, result, _ = adj.solve_saved_discrete(f, y0, TS, T1, TIGHT, max_steps=20)
        return jnp.sum(jnp.where(jnp.isfinite(ys), ys, 0.0)), result

    (_, result), g = jax.jit(jax.value_and_grad(obj, has_aux=True))(S.rpm)
    assert result == diffrax.RESULTS.max_steps_reached
    assert np.all(np.isfinite(np.asarray(g)))


def test_settings_adjoint_is_checked():
    """`SolveSettings.adjoint`: None, "discrete" or a diffrax adjoint; anything else is a
    `ValueError` naming the field."""
    for bad in ("diffrax", "checkpoint", 3, diffrax.Tsit5()):
        with pytest.raises(ValueError, match="adjoint"):
            SMOOTH.replace(adjoint=bad)
    assert SMOOTH.replace(adjoint="discrete").to_dict()["adjoint"] == "discrete"
    assert SMOOTH.replace(adjoint=diffrax.BacksolveAdjoint()).to_dict()["adjoint"] == "BacksolveAdjoint"


def test_run_field_with_the_discrete_adjoint(monkeypatch):
    """`adjoint="discrete"` in a solve sized as differentiated (`solve_arrays(...,
    differentiated=True)`): the same forward values, step counts and result as diffrax's
    checkpoint adjoint, and the same gradient; a forward solve with
    the same settings keeps diffrax's own loop (the discrete adjoint is not called). The checkpoint
    adjoint is named explicitly: `adjoint=None` means the discrete one too."""
    from jaxdrill.solve import integrate

    discrete = TIGHT.replace(adjoint="discrete")
    # the reference: diffrax's checkpoint adjoint, one checkpoint per step of the budget
    checkpoint = TIGHT.replace(adjoint=diffrax.RecursiveCheckpointAdjoint(checkpoints=TIGHT.steps_for(T1, differentiated=True)))

    def obj(q, settings):
        s = eqx.tree_at(lambda v: v.rpm, S, q)
        sol = integrate.solve_arrays(P, jd.initial_state(P, S), TS, T1, s, settings, differentiated=True)
        return jnp.mean(sol.ys[:, 7] ** 2) + jnp.mean(sol.ys[:, 4]), sol

    (J, sol), g = jax.jit(jax.value_and_grad(lambda q: obj(q, discrete), has_aux=True))(S.rpm)
    (J_ref, sol_ref), g_ref = jax.jit(jax.value_and_grad(lambda q: obj(q, checkpoint), has_aux=True))(S.rpm)
    assert int(sol.code) == 0 and float(J) == float(J_ref)
    np.testing.assert_array_equal(np.asarray(sol.ys), np.asarray(sol_ref.ys))
    for k in ("num_steps", "num_accepted_steps", "num_rejected_steps"):
        assert int(sol.stats[k]) == int(sol_ref.stats[k]) > 0, k
    assert np.all(np.asarray(g_ref) != 0.0)
    np.testing.assert_allclose(np.asarray(g), np.asarray(g_ref), rtol=1e-9)

    def refuse(*args, **kwargs):
        raise RuntimeError("discrete adjoint called")

    monkeypatch.setattr(integrate, "solve_saved_discrete", refuse)
    fwd = integrate.solve_arrays(P, None, TS, T1, S, discrete)  # not differentiated
    np.testing.assert_allclose(np.asarray(fwd.ys), np.asarray(sol_ref.ys), rtol=1e-6, atol=1e-9)


def test_schedule_objective_takes_its_adjoint_from_the_settings(monkeypatch):
    """`settings.adjoint` None (default) or "discrete": the segments use the discrete
    adjoint; a diffrax adjoint: that one (and the same J, from the same forward solve)."""
    from jaxdrill.optimise import schedule_objective
    from jaxdrill.solve import integrate

    q = _params()
    kw = dict(t1=0.2, save_dt=0.05)
    J_default, _ = schedule_objective(q, P, S, **kw)  # eager, like the calls below (same rounding)
    calls = []
    real = integrate.solve_saved_discrete

    def spy(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(integrate, "solve_saved_discrete", spy)
    for adjoint in (None, "discrete"):
        n = len(calls)
        schedule_objective(q, P, S, adjoint=adjoint, **kw)
        assert len(calls) > n, adjoint
    n = len(calls)
    for adjoint in (diffrax.RecursiveCheckpointAdjoint(), diffrax.RecursiveCheckpointAdjoint(checkpoints=50)):
        J, _ = schedule_objective(q, P, S, settings=SMOOTH.replace(adjoint=adjoint), **kw)
        assert float(J) == float(J_default)
    assert len(calls) == n  # a diffrax adjoint: the discrete adjoint was not called
