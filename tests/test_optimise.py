"""Mitigation: the schedule objective's gradient against finite differences, a small
optimisation, replay of a saved schedule, and per-stage replay against simulate + classify.

Horizons are short (10-16 s) so that the file runs in about a minute and a half; the
objective's runs are then not yet chaotic, so finite differences are meaningful.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill.solve import SMOOTH
from jaxdrill.analysis import ObjectiveWeights
import diffrax

from jaxdrill.optimise import (ScheduleObjective, SearchSpace, paper_strategy_rpm, paper_strategy_rpm_wob,
                               schedule_objective, schedule_params)
from jaxdrill.optimise.descent import AbstractObjective
from jaxdrill.optimise.projection import from_u as _from_u
from jaxdrill.optimise.projection import frozen_masks as _frozen_masks
from jaxdrill.optimise.projection import project as _project
from jaxdrill.optimise.projection import to_u as _to_u

P = jd.presets["mitigation"]  # l_dp = 5000 m


# --------------------------------------------------------------------------------------
# Gradient of the objective against central finite differences
# --------------------------------------------------------------------------------------

# A start that bounces (40 rpm, 44.76 kN under the current defaults), two changes inside
# the horizon, so every level and switch time moves the objective.
_S = jd.Schedule(rpm=[40.0, 30.0, 50.0], wob=[44.76e3, 60e3, 70e3], t_switch=[3.0, 8.0], ramp=2.0,
                 rpm_bounds=(10.0, 80.0))
# Dopri8 at rtol 1e-11: the solver's error (~1e-11 |J|) divided by the FD step stays far
# below the 1e-3 checked.
_TIGHT = dict(solver="dopri8", rtol=1e-11, atol=1e-13)
# FD steps: the objective is sharply nonlinear in places (the bit leaves the rock), so the
# central-difference truncation error only falls below 1e-3 for small steps (measured:
# d/d t_switch[0] is off by 1% at h = 1e-3 s, by 2e-6 at h = 1e-5 s).
_H = {"rpm": 2e-5, "wob": 2e-2, "t_switch": 2e-5}  # rev/min, N, s


def _fd_check(objective, params, names_idx, rel=1e-3, steps=None, value=None):
    """The gradient of `objective(q)[0]` against central differences at `params`, for the
    entries `names_idx`; returns `(objective(params), gradient)`. One compiled function gives
    the values (J and aux) for the differences and the caller (`value`, if the caller has
    it compiled already), another the gradient."""
    value = jax.jit(objective) if value is None else value
    grad = jax.jit(jax.grad(lambda q: objective(q)[0]))(params)
    for name, i in names_idx:
        h = (steps or _H)[name]
        qp = dict(params, **{name: params[name].at[i].add(h)})
        qm = dict(params, **{name: params[name].at[i].add(-h)})
        fd = (float(value(qp)[0]) - float(value(qm)[0])) / (2 * h)
        g = float(grad[name][i])
        assert np.isfinite(g) and g != 0.0, (name, i, g)
        assert g == pytest.approx(fd, rel=rel), (name, i, g, fd)
    return value(params), grad


def test_objective_gradient_matches_finite_differences_every_parameter():
    params = schedule_params(_S)
    kw = dict(t1=12.0, horizon=12.0, t_transient=6.0, **_TIGHT)
    every = [(n, i) for n in ("rpm", "wob", "t_switch") for i in range(params[n].shape[0])]
    (J, aux), _ = _fd_check(lambda q: schedule_objective(q, P, _S, **kw), params, every)
    assert int(aux["code"]) == 0
    assert 0.05 < float(aux["bounce"]) < 1.0  # the bit is off the rock part of the window
    assert float(aux["violation"]) == 0.0


def test_truncated_segments_gradient_matches_finite_differences(monkeypatch):
    """With warm-up (segments starting after t = 0) the gradient ignores the dependence of
    the warm-up state on the parameters (truncation). The final level acts only after the
    last switch (t = 8 s); with every segment starting before it the warm-up state does not
    depend on that level, so there the truncated gradient is the full one. The first level
    acts before the segments start: its gradient is the derivative of the same objective
    with the segments' start states held fixed, not the full derivative."""
    from jaxdrill.optimise import objective as objective_module

    s = jd.Schedule(rpm=[40.0, 50.0], wob=[44.76e3, 60e3], t_switch=[8.0], ramp=2.0, rpm_bounds=(10.0, 80.0))
    params = schedule_params(s)
    # segments [8, 16] and [6, 14]; both start from warm-up states (t > 0)
    kw = dict(t1=16.0, horizon=8.0, t_transient=6.0, segments=2, **_TIGHT)
    full = jax.jit(lambda q: schedule_objective(q, P, s, **kw))  # traced before the patch below
    _, g = _fd_check(lambda q: schedule_objective(q, P, s, **kw), params, [("rpm", 1), ("wob", 1)], value=full)
    h = _H["rpm"]
    up, down = (dict(params, rpm=params["rpm"].at[0].add(d)) for d in (h, -h))
    fd_full = (float(full(up)[0]) - float(full(down)[0])) / (2 * h)
    # The truncated objective: the warm-up solved at `params` from `params`' start state,
    # whatever the parameters the segments see.
    real, y_fixed = objective_module._start_states, jd.initial_state(P, s)
    monkeypatch.setattr(objective_module, "_start_states",
                        lambda p, s_, y, plan, settings: real(p, s, y_fixed, plan, settings))
    truncated = jax.jit(lambda q: schedule_objective(q, P, s, **kw)[0])
    fd_truncated = (float(truncated(up)) - float(truncated(down))) / (2 * h)
    g0 = float(g["rpm"][0])
    assert g0 == pytest.approx(fd_truncated, rel=1e-3), (g0, fd_truncated)
    # measured: -1.7213 against +6.63 for the full derivative, so the check above can fail
    assert abs(g0 - fd_full) > 0.5 * abs(fd_full), (g0, fd_full)


def test_whirl_term_in_wall_contact_and_its_gradient():
    # docs/model.md's wall-contact case: the collars start pressed into the wall (x0 = 0.078 m,
    # consistent stiffness), so the whirl penalty is active; its gradient w.r.t. the levels
    # must match finite differences like the rest of the objective.
    p = jd.presets["normal"].replace(lateral_stiffness="consistent")
    y0 = np.asarray(jd.initial_state(p)).copy()
    y0[0:4] = [0.078, 0.0, 0.0, 0.2]
    s = jd.Schedule(rpm=[30.0, 33.0], wob=[44.76e3, 46e3], t_switch=[0.2], ramp=0.5, rpm_bounds=(10.0, 80.0))
    w = ObjectiveWeights(bounce=0.0, stick_slip=0.0, whirl=1.0, rop=0.0)
    kw = dict(t1=1.0, horizon=1.0, t_transient=0.5, weights=w, y0=y0, **_TIGHT)
    params = schedule_params(s)
    # This objective is smooth on the scale of 1e-3 rpm (no loss of bit contact), so larger
    # steps keep the solver's error out of the differences (measured: FD at h = 1e-3 rpm
    # agrees with the gradient to 2e-8).
    (J, aux), _ = _fd_check(lambda q: schedule_objective(q, p, s, **kw), params,
                            [("rpm", 0), ("rpm", 1), ("wob", 1)], steps={"rpm": 1e-3, "wob": 1.0})
    assert int(aux["code"]) == 0
    assert float(aux["whirl"]) > 0.01 and float(J) == pytest.approx(float(aux["whirl"]))


# The default adjoint of the segments (`SolveSettings.adjoint` None: jaxdrill.solve.adjoint,
# the hand-written VJP of the accepted steps), against diffrax's checkpoint adjoint:
# a short bouncing start with both ramps inside the horizon; Dopri5 at rtol 1e-11 (compiles
# faster than Dopri8): the solver's error over the FD step stays far below 1e-3.
_S_SHORT = jd.Schedule(rpm=[40.0, 30.0, 50.0], wob=[44.76e3, 60e3, 70e3], t_switch=[0.5, 1.2], ramp=0.3,
                       rpm_bounds=(10.0, 80.0), max_rpm_rate=1e3, max_wob_rate=1e6)
_TIGHT5 = dict(rtol=1e-11, atol=1e-13)


def test_discrete_adjoint_matches_central_differences():
    params = schedule_params(_S_SHORT)
    kw = dict(t1=2.0, horizon=2.0, t_transient=1.0, **_TIGHT5)
    (J, aux), g = jax.jit(jax.value_and_grad(
        lambda q: schedule_objective(q, P, _S_SHORT, **kw), has_aux=True))(params)
    assert int(aux["code"]) == 0 and float(aux["violation"]) == 0.0
    f = jax.jit(lambda q: schedule_objective(q, P, _S_SHORT, adjoint=diffrax.RecursiveCheckpointAdjoint(), **kw)[0])
    assert float(J) == float(f(params))  # the same forward solve as diffrax's path
    for name in params:
        for i in range(params[name].shape[0]):
            h = _H[name]
            fd = (float(f(dict(params, **{name: params[name].at[i].add(h)})))
                  - float(f(dict(params, **{name: params[name].at[i].add(-h)})))) / (2 * h)
            assert float(g[name][i]) != 0.0 and float(g[name][i]) == pytest.approx(fd, rel=1e-3), (name, i, fd)
    with pytest.raises(ValueError, match="adjoint"):  # a `SolveSettings` field, checked there
        schedule_objective(params, P, _S_SHORT, t1=2.0, adjoint="backsolve")


@pytest.mark.slow
def test_discrete_adjoint_equals_the_checkpoint_adjoint_through_vmapped_segments():
    """diffrax's RecursiveCheckpointAdjoint differentiates the same discrete map (it, too,
    treats the accepted step sizes as constants), so the two gradients agree to rounding,
    here through two vmapped segments started from a warm-up."""
    params = schedule_params(_S_SHORT)
    kw = dict(t1=2.0, horizon=1.5, t_transient=1.0, segments=2, **_TIGHT5)
    g = jax.jit(jax.grad(lambda q: schedule_objective(q, P, _S_SHORT, adjoint="discrete", **kw)[0]))(params)
    checkpoint = diffrax.RecursiveCheckpointAdjoint()
    g_ref = jax.jit(jax.grad(lambda q: schedule_objective(q, P, _S_SHORT, adjoint=checkpoint, **kw)[0]))(params)
    for name in params:
        np.testing.assert_allclose(np.asarray(g[name]), np.asarray(g_ref[name]), rtol=1e-8, atol=1e-14)


def test_objective_arguments_are_checked():
    params = schedule_params(_S)
    with pytest.raises(ValueError, match="horizon"):
        schedule_objective(params, P, _S, t1=10.0, horizon=20.0)
    for bad in (5.0, 6.0, -1.0, float("nan")):  # the discarded start must leave a window
        with pytest.raises(ValueError, match="t_transient"):
            schedule_objective(params, P, _S, t1=10.0, horizon=5.0, t_transient=bad)
    with pytest.raises(ValueError, match="segments"):  # 3 segments of 5 s, 5 s apart, in 10 s
        schedule_objective(params, P, _S, t1=10.0, horizon=5.0, t_transient=0.0, segments=3)
    with pytest.raises(ValueError, match="window"):  # the old name is gone, not aliased
        schedule_objective(params, P, _S, t1=10.0, window=5.0)
    with pytest.raises(ValueError, match="bounce_measure"):
        schedule_objective(params, P, _S, t1=10.0, bounce_measure="area")


# --------------------------------------------------------------------------------------
# The descent driver under every optimiser, on a toy problem
# --------------------------------------------------------------------------------------


class _Toy(AbstractObjective):
    """J = |u - target|² (+ 0·sqrt|u1|, whose gradient is NaN at u1 = 0), projected onto
    [-1, 1]; the last entry frozen."""

    target: jax.Array
    free: jax.Array

    def __call__(self, u):
        d = u - self.target
        return jnp.sum(d**2) + 0.0 * jnp.sqrt(jnp.abs(u[1])), {"d0": d[0]}

    def project(self, u):
        return jnp.clip(u, -1.0, 1.0)


def test_the_driver_is_a_batched_masked_projected_optax_loop():
    import optax

    from jaxdrill.optimise.descent import TRACES, minimise

    toy = _Toy(target=jnp.asarray([2.0, -0.5, 0.3]), free=jnp.asarray([1.0, 1.0, 0.0]))
    u0 = jnp.asarray([[0.0, 0.2, 0.1], [0.5, 0.0, -0.4], [-0.9, 0.7, 0.0]])
    descent = jd.Descent(steps=5, lr=0.1, n_starts=3, clip_norm=0.5)
    scores = np.asarray([np.nan, 0.3, 0.1])  # a non-finite score never wins
    run = minimise(toy, u0, descent, lambda u: (scores, {"seen": u}))
    # the same by hand, one start at a time
    opt = optax.chain(optax.clip_by_global_norm(0.5), optax.adam(0.1))
    for i in range(3):
        u, state, rows = u0[i], opt.init(u0[i]), []
        for _ in range(6):
            rows.append(np.asarray(u))
            g = jax.grad(lambda v: toy(v)[0])(u)
            g = jnp.where(jnp.isfinite(g), g, 0.0) * toy.free
            upd, state = opt.update(g, state, u)
            u = toy.project(optax.apply_updates(u, upd))
        np.testing.assert_allclose(run.params[:, i], np.stack(rows), rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(run.history[:, i], [float(toy(jnp.asarray(r))[0]) for r in rows], rtol=1e-13)
    np.testing.assert_array_equal(run.u, run.params[-1])
    assert np.all(run.params[:, :, 2] == np.asarray(u0)[:, 2])  # frozen
    assert np.all(run.params[:, 1, 1] == 0.0)  # a NaN gradient entry is zeroed: u1 stays at 0
    assert np.all(np.abs(run.params) <= 1.0)  # projected
    np.testing.assert_allclose(run.aux["d0"], run.params[:, :, 0] - 2.0, rtol=1e-14)
    assert run.grad_norm.shape == (5, 3) and run.best_index == 2 and run.evaluations["seen"] is run.u
    n = len(TRACES)
    minimise(toy, u0 + 0.01, jd.Descent(steps=2, lr=0.3, n_starts=3, clip_norm=2.0), lambda u: (scores, None))
    assert len(TRACES) == n  # new data (start values, lr, clipping), the same compiled step


# --------------------------------------------------------------------------------------
# Projection onto the bounds
# --------------------------------------------------------------------------------------


def test_projection_lands_inside_every_limit():
    s = jd.Schedule(rpm=[40.0, 20.0, 40.0, 60.0], wob=[44.76e3, 60e3, 88.96e3, 88.96e3], t_switch=[30.0, 70.0, 110.0],
                    ramp=4.0, rpm_bounds=(10.0, 80.0), max_rpm_rate=6.0, max_wob_rate=8e3)
    frozen = _frozen_masks(s, ("rpm[0]", "wob[0]"))
    rng = np.random.default_rng(1)
    u0 = _to_u(schedule_params(s))
    for _ in range(20):
        u = {k: v + rng.normal(0, 5.0, v.shape) for k, v in u0.items()}
        q = _from_u(_project(u, s, frozen, 200.0, 20.0, 50.0))
        s2 = jd.Schedule(rpm=np.asarray(q["rpm"]), wob=np.asarray(q["wob"]), t_switch=np.asarray(q["t_switch"]),
                         ramp=4.0, rpm_bounds=(10.0, 80.0), max_rpm_rate=6.0, max_wob_rate=8e3)  # checks
        assert all(float(v) <= 1e-9 for v in s2.violation_dict().values())
        assert float(q["rpm"][0]) == 40.0 and float(q["wob"][0]) == 44.76e3  # frozen
        ts = np.asarray(q["t_switch"])
        assert ts[0] >= 20.0 and np.all(np.diff(ts) >= 24.0 - 1e-9) and ts[-1] + 4.0 <= 150.0 + 1e-9


# --------------------------------------------------------------------------------------
# A small optimisation, and replaying its saved result
# --------------------------------------------------------------------------------------

_S0 = jd.Schedule(rpm=[40.0, 40.0], wob=[44.76e3, 44.76e3], t_switch=[2.0], ramp=2.0, rpm_bounds=(10.0, 80.0))
# Deterministic short objective (no warm-up: horizon = t1), widths wide enough that a
# small learning rate descends steadily.
_W = ObjectiveWeights(bounce_width=1e-3)
_SMALL = dict(t1=10.0, objective=ScheduleObjective(horizon=10.0, t_transient=5.0, segments=1, weights=_W),
              search=SearchSpace(min_stage=1.0, perturb={"rpm": 5.0, "wob": 5e3, "t_switch": 5.0}),
              train=SMOOTH.replace(delta=3e-4))


def _score(m, rop_ref, w=_W):
    """The objective's weights on exact final-stage measures, by hand."""
    return (w.bounce * m["off_rock_fraction"] + w.stick_slip * m["stuck_fraction"]
            + w.whirl * m["wall_contact_fraction"] - w.rop * m["mean_rop"] / rop_ref)


@pytest.fixture(scope="module")
def small_run():
    return jd.optimise_schedule(P, _S0, descent=jd.Descent(steps=6, lr=0.02, n_starts=3), **_SMALL)


def test_small_optimisation_lowers_objective_and_keeps_bounds(small_run):
    res = small_run
    h = res.history
    assert h.shape == (7, 3) and res.grad_norm.shape == (6, 3) and res.terms["bounce"].shape == (7, 3)
    mean = h.mean(axis=1)
    assert mean[-1] < mean[0] - 0.05, mean
    assert np.all(np.diff(mean) < 5e-3), mean  # monotone on average over the starts
    for s in res.schedules + res.initial:
        assert all(float(v) <= 1e-9 for v in s.violation_dict().values())
        assert float(s.rpm[0]) == 40.0 and float(s.wob[0]) == 44.76e3  # the start is frozen
        assert 10.0 <= float(np.min(s.rpm)) and float(np.max(s.rpm)) <= 80.0
        assert float(np.max(s.wob)) <= 88.96e3
    np.testing.assert_array_equal(np.asarray(res.initial[0].rpm), np.asarray(_S0.rpm))  # start 0 is schedule0
    # the history's last row is each start's final schedule, scored again by its evaluation
    # (one batched compiled step against one unbatched call: rounding only)
    np.testing.assert_allclose(h[-1], [e.objective for e in res.evaluations], rtol=1e-9, atol=1e-12)
    # the exact score is the weights on the exact final stage; the best is the lowest
    rop_ref = res.settings["rop_ref"]
    for e, sc in zip(res.evaluations, res.scores):
        assert e.score == sc == pytest.approx(_score(e.final_stage.regime.metrics, rop_ref), rel=1e-12)
    assert res.best_index == int(np.argmin(res.scores)) and res.best is res.schedules[res.best_index]
    assert res.final is res.evaluations[res.best_index] and res.final.code == 0
    assert res.final.final_stage.regime.result == 0 and res.final.samples is None
    # schedule0's own exact score, by hand from its replay
    fs = jd.replay_strategy(P, _S0, t1=10.0)[-1].regime.metrics
    assert res.start_score == pytest.approx(_score(fs, rop_ref), rel=1e-9, abs=1e-12)
    text = res.summary()
    for i in range(3):  # every start's line, with its objective before and after
        assert f"start {i}: J {h[0, i]:+.4f} -> {h[-1, i]:+.4f}" in text
    assert f"exact score {res.start_score:+.4f} (best {res.scores[res.best_index]:+.4f})" in text
    assert ("warning" in text) == (res.scores[res.best_index] > res.start_score)


def test_optimise_result_is_built_once(small_run):
    import dataclasses

    for record, field in ((small_run, "best_index"), (small_run.final, "score"), (small_run.final.final_stage, "rpm")):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(record, field, 0)
    rec = small_run.settings  # the arguments, as plain values
    assert rec["descent"] == dict(steps=6, lr=0.02, n_starts=3, clip_norm=1.0, optimiser="adam", seed=0)
    assert rec["search"]["perturb"] == {"rpm": 5.0, "wob": 5e3, "t_switch": 5.0} and rec["robust"] is None


def test_optimise_result_keeps_the_best_replay(small_run):
    res = small_run
    tr = res.trajectory  # the exact replay the final evaluation was classified on
    assert isinstance(tr, jd.Trajectory) and int(tr.result) == 0
    assert float(tr.t[-1]) == pytest.approx(10.0)
    stages, again = jd.replay_strategy(P, res.best, t1=10.0, return_trajectory=True)
    np.testing.assert_array_equal(np.asarray(again.ys), np.asarray(tr.ys))
    np.testing.assert_equal([st.to_dict() for st in stages], [st.to_dict() for st in res.final.stages])


def test_second_optimisation_does_not_retrace_the_step(small_run):
    # The jitted step lives at module level with lr and clip_norm traced: another call of
    # the same shapes (other learning rate, clipping, start values) reuses it; the starts
    # arrive batched (one leading axis of n_starts).
    from jaxdrill.optimise.descent import TRACES

    n = len(TRACES)
    assert n > 0
    jd.optimise_schedule(P, _S0, descent=jd.Descent(steps=1, lr=0.05, n_starts=3, clip_norm=0.5, seed=3),
                         **dict(_SMALL, search=SearchSpace(min_stage=1.0, perturb={"rpm": 2.0, "wob": 2e3,
                                                                                   "t_switch": 1.0})))
    assert len(TRACES) == n
    assert any(t == {"rpm": (3, 2), "wob": (3, 2), "t_switch": (3, 1)} for t in TRACES)


def test_robust_schedule_tiny_and_its_held_out_validation():
    # the arguments of `small_run` (one step): its compiled objective and replay are reused
    from scipy import stats

    U = jd.Uncertainty(s_o=stats.uniform(0.8e-3, 0.4e-3), k_c=stats.uniform(2.0e7, 1.0e7))
    descent = jd.Descent(steps=1, lr=0.02, n_starts=3)
    res = jd.optimise_schedule(P, _S0, descent=descent, robust=jd.Robust(U, n=2), **_SMALL)
    rop_ref = res.settings["rop_ref"]
    # the choice: each start's mean exact score over the 2 training samples, the lowest wins
    for e, sc in zip(res.evaluations, res.scores):
        assert np.all(e.samples["result"] == 0) and e.samples["off_rock_fraction"].shape == (2,)
        assert e.sample_score == sc == pytest.approx(float(np.mean(_score(e.samples, rop_ref))), rel=1e-12)
    assert res.best_index == int(np.argmin(res.scores)) and res.settings["robust"]["n"] == 2
    assert "mean exact score over the training samples" in res.summary()
    # the training samples are Robust's seed 0: the best's first lane replayed alone
    train = U.samples(2, seed=0)
    q = P.replace(s_o=train["s_o"][0], k_c=train["k_c"][0])
    one = jd.replay_strategy(q, res.best, t1=10.0)[-1].regime.metrics
    np.testing.assert_allclose(res.final.samples["off_rock_fraction"][0], one["off_rock_fraction"], rtol=1e-8)
    val = jd.validate_schedules(P, {"start": _S0, "robust": res.best}, U, t1=10.0, n=1)  # + nominal: 2 lanes
    # the held-out sample is seed 1's, not a training one: replayed alone it gives the same
    held = U.samples(1, seed=1)
    assert held["s_o"][0] not in train["s_o"] and held["k_c"][0] not in train["k_c"]
    q = P.replace(s_o=held["s_o"][0], k_c=held["k_c"][0])
    one = jd.replay_strategy(q, res.best, t1=10.0)[-1].regime.metrics
    for key, rtol in (("off_rock_fraction", 1e-8), ("mean_rop", 1e-6)):
        np.testing.assert_allclose(val["robust"]["samples"][key][0], one[key], rtol=rtol, atol=1e-12, err_msg=key)
    nominal = res.final.final_stage.regime.metrics
    assert val["robust"]["nominal"]["mean_rop"] == pytest.approx(float(nominal["mean_rop"]), rel=1e-6)
    table = jd.optimise.quantile_table(val)
    assert set(table) == {"start", "robust"} and table["robust"]["failed"] == 0
    v = val["robust"]["samples"]["off_rock_fraction"]
    assert table["robust"]["off_rock_fraction"]["p90"] == pytest.approx(np.quantile(v, 0.9))
    assert table["robust"]["off_rock_fraction"]["nominal"] == val["robust"]["nominal"]["off_rock_fraction"]
    with pytest.raises(TypeError, match="Uncertainty"):
        jd.Robust({"s_o": 1})
    with pytest.raises(ValueError, match="`n`"):
        jd.Robust(U, n=0)
    with pytest.raises(TypeError, match="robust"):
        jd.optimise_schedule(P, _S0, descent=descent, robust=U, **_SMALL)


def test_replaying_a_saved_schedule_reproduces_the_final_evaluation(small_run, tmp_path):
    res = small_run
    path = tmp_path / "schedule.json"
    res.best.save(path)
    loaded = jd.Schedule.load(path)
    np.testing.assert_array_equal(np.asarray(loaded.rpm), np.asarray(res.best.rpm))
    # the exact replay (validation settings: the EXACT default) gives the same records ...
    stages = jd.replay_strategy(P, loaded, t1=10.0)
    got, want = stages[-1].regime.metrics, res.final.final_stage.regime.metrics
    for k, v in want.items():
        np.testing.assert_allclose(got[k], v, rtol=1e-12, atol=1e-15, err_msg=k)
    # ... the objective with the recorded arguments the same J (train settings as given) ...
    rec = res.settings
    assert rec["t_transient"] == 5.0 and rec["horizon"] == 10.0 and rec["stage_weights"] == (0.0, 1.0)
    J, _ = jax.jit(lambda q: schedule_objective(
        q, P, loaded, t1=10.0, horizon=10.0, t_transient=5.0, segments=1, stage_weights=(0.0, 1.0), weights=_W,
        rop_ref=rec["rop_ref"], settings=SMOOTH.replace(delta=3e-4)))(schedule_params(loaded))
    assert float(J) == pytest.approx(res.final.objective, rel=1e-12, abs=1e-15)
    # ... and the score is the weights applied to the exact final stage
    assert _score(got, rec["rop_ref"]) == pytest.approx(res.final.score, rel=1e-12)


def test_optimise_arguments_are_checked():
    with pytest.raises(ValueError, match="t1"):
        jd.optimise_schedule(P, _S0, t1=3.0)
    ok = dict(t1=10.0, objective=ScheduleObjective(horizon=10.0, t_transient=5.0, segments=1))
    with pytest.raises(ValueError, match="freeze"):
        jd.optimise_schedule(P, _S0, search=SearchSpace(freeze=("speed",), min_stage=1.0), **ok)
    with pytest.raises(ValueError, match="min_stage"):
        jd.optimise_schedule(P, _S0, search=SearchSpace(min_stage=20.0), **ok)
    with pytest.raises(ValueError, match="points"):
        jd.optimise_schedule(P, _S0, validation=jd.Validation(points={"rpm": [30.0]}), **ok)
    with pytest.raises(TypeError, match="schedule0"):
        jd.optimise_schedule(P, {"rpm": [40.0]}, t1=10.0)
    with pytest.raises(TypeError, match="descent"):
        jd.optimise_schedule(P, _S0, descent={"steps": 3}, **ok)
    # the option objects check themselves, naming the field and its value
    for cls, kw, word in ((jd.Descent, dict(steps=-1), "steps"), (jd.Descent, dict(lr=0.0), "lr"),
                          (jd.Descent, dict(clip_norm=-1.0), "clip_norm"),
                          (jd.Descent, dict(optimiser="lbfgs"), "lbfgs"), (jd.Descent, dict(n_starts=0), "n_starts"),
                          (jd.Validation, dict(t1=-1.0), "t1"),
                          (jd.Validation, dict(t1=5.0, t_transient=6.0), "t_transient"),
                          (ScheduleObjective, dict(segments=0), "segments"),
                          (ScheduleObjective, dict(bounce_measure="area"), "area"),
                          (SearchSpace, dict(perturb={"speed": 1.0}), "speed")):
        with pytest.raises(ValueError, match=word):
            cls(**kw)


# --------------------------------------------------------------------------------------
# The paper's strategies and their per-stage replay
# --------------------------------------------------------------------------------------


def test_paper_strategies_have_the_papers_levels():
    a = paper_strategy_rpm()
    b = paper_strategy_rpm_wob()
    np.testing.assert_array_equal(np.asarray(a.rpm), [45.0, 20.0, 40.0])
    np.testing.assert_array_equal(np.asarray(a.wob), [66.72e3] * 3)
    np.testing.assert_array_equal(np.asarray(b.rpm), [45.0, 20.0, 40.0])
    np.testing.assert_array_equal(np.asarray(b.wob), [66.72e3, 88.96e3, 88.96e3])
    np.testing.assert_array_equal(np.asarray(a.t_switch), [150.0, 310.0])  # 150 s stages, 10 s ramps
    for s in (a, b):
        assert all(float(v) == 0.0 for v in s.violation_dict().values())  # rates within limits
    with pytest.raises(ValueError, match="max_rpm_rate"):
        paper_strategy_rpm(ramp=1.0)  # 25 rpm in 1 s
    with pytest.raises(ValueError, match="stage"):
        paper_strategy_rpm(stage=[10.0, -1.0, 10.0])


def test_replay_strategy_matches_simulate_and_classify():
    s = paper_strategy_rpm_wob(rpm0=40.0, wob0=44.76e3, stage=8.0, ramp=5.0)  # 8.84 kN/s
    t1 = 8.0 * 3 + 2 * 5.0
    stages, tr = jd.replay_strategy(P, s, t1=t1, return_trajectory=True)
    assert isinstance(stages, tuple) and all(isinstance(st, jd.optimise.Stage) for st in stages)
    assert [st.index for st in stages] == [0, 1, 2]
    assert [(st.t_start, st.t_end) for st in stages] == [(0.0, 8.0), (13.0, 21.0), (26.0, 34.0)]
    assert stages[2].window == (30.0, 34.0)  # the last half of the stage
    assert [round(st.rpm, 9) for st in stages] == [40.0, 20.0, 40.0]
    assert [round(st.wob, 6) for st in stages] == [44.76e3, 88.96e3, 88.96e3]
    assert stages[2].max_wob == pytest.approx(88.96e3)
    # the final stage: exactly jd.classify of jd.simulate over its window
    direct = jd.simulate(P, t1=t1, ts=np.asarray(tr.t), schedule=s)
    np.testing.assert_array_equal(np.asarray(direct.ys), np.asarray(tr.ys))
    reg = jd.classify(direct, P, t_transient=30.0)
    for k in ("off_rock_fraction", "stuck_fraction", "stick_slip_severity", "wall_contact_fraction", "whirl_ratio",
              "mean_rop", "mean_rop_on_rock", "max_r"):
        assert stages[2].regime.metrics[k] == float(reg.metrics[k]), k
    assert stages[2].regime.bit_bounce == bool(reg.bit_bounce) and stages[2].regime.whirl == bool(reg.whirl)
    assert stages[2].regime.result == 0 and stages[2].to_dict()["regime"] == jax.tree_util.tree_map(
        lambda a: np.asarray(a)[()], reg).to_dict()
    # the first stage: a run that stops at its end, classified over its last half
    ts0 = np.asarray(tr.t)[np.asarray(tr.t) <= 8.0 + 1e-9]
    first = jd.simulate(P, t1=8.0, ts=ts0, schedule=s)
    reg0 = jd.classify(first, P, t_transient=4.0)
    m0 = stages[0].regime.metrics
    assert m0["off_rock_fraction"] == pytest.approx(float(reg0.metrics["off_rock_fraction"]), abs=0.01)
    assert m0["mean_rop"] == pytest.approx(float(reg0.metrics["mean_rop"]), rel=1e-9)
    assert m0["stick_slip_severity"] == pytest.approx(float(reg0.metrics["stick_slip_severity"]), rel=1e-3)
    # t_transient: classify from t_start + t_transient (at most the stage's end)
    st2 = jd.replay_strategy(P, s, t1=t1, t_transient=1.0)
    assert [st.window for st in st2] == [(1.0, 8.0), (14.0, 21.0), (27.0, 34.0)]
    assert jd.replay_strategy(P, s, t1=t1, t_transient=50.0)[2].window == (34.0, 34.0)
    # custom stages: the default discards the first half of each
    st3 = jd.replay_strategy(P, s, t1=t1, stages=[(0.0, 34.0), (21.0, 34.0)])
    assert [st.window for st in st3] == [(17.0, 34.0), (27.5, 34.0)]
    with pytest.raises(ValueError, match="t_transient"):
        jd.replay_strategy(P, s, t1=t1, t_transient=-1.0)
    with pytest.raises(ValueError, match="settle"):  # the old name is gone, not aliased
        jd.replay_strategy(P, s, t1=t1, settle=1.0)
    with pytest.raises(ValueError, match="t1"):
        jd.replay_strategy(P, s, t1=20.0)


def test_replay_strategy_from_a_named_start():
    """`start=` (as in `jd.simulate`): the replay is simulate's run from that start."""
    s = jd.Schedule(rpm=[40.0, 45.0], wob=[44.76e3, 48e3], t_switch=[0.5], ramp=0.5, rpm_bounds=(10.0, 80.0))
    stages, tr = jd.replay_strategy(P, s, t1=2.0, start="rest", return_trajectory=True)
    direct = jd.simulate(P, t1=2.0, ts=np.asarray(tr.t), schedule=s, start="rest")
    np.testing.assert_array_equal(np.asarray(direct.ys), np.asarray(tr.ys))
    assert float(tr.ys[0, 7]) == 0.0  # the bit at rest (docs/model.md section 5)
    reg = jd.classify(direct, P, t_transient=stages[-1].window[0])
    assert stages[-1].regime.metrics["mean_rop"] == float(reg.metrics["mean_rop"])
    with pytest.raises(ValueError, match="y0"):
        jd.replay_strategy(P, s, t1=2.0, start="rest", y0=np.asarray(jd.initial_state(P)))


# --------------------------------------------------------------------------------------
# Command line: optimise, then replay with simulate --schedule
# --------------------------------------------------------------------------------------


def test_cli_optimise_then_simulate_schedule(tmp_path, capsys):
    from jaxdrill.cli import main

    out, fig = tmp_path / "schedule.json", tmp_path / "schedule.png"
    rc = main(["optimise", "--preset", "mitigation", "--max-changes", "1", "--stage", "12", "--ramp", "4",
               "--steps", "1", "--starts", "1", "--segments", "2", "--t-transient", "3", "--out", str(out),
               "--plot", str(fig), "--json"])
    rec = __import__("json").loads(capsys.readouterr().out)
    assert rc == 0 and out.exists() and fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert rec["settings"]["t_transient"] == 3.0 and rec["settings"]["horizon"] == 5.0
    s = jd.Schedule.load(out)  # the file is a Schedule (with the run's record under "objective")
    assert s.t_switch.shape == (1,) and rec["t1"] == 28.0 and len(rec["stages"]) == 2
    rc = main(["simulate", "--schedule", str(out), "--json"])  # preset and t1 from the file
    rep = __import__("json").loads(capsys.readouterr().out)
    assert rc == 0 and rep["preset"] == "mitigation" and rep["t1"] == 28.0
    for key in ("off_rock_fraction", "mean_rop"):  # the JSON of `Stage.to_dict`
        assert rep["stages"][-1]["regime"]["metrics"][key] == rec["stages"][-1]["regime"]["metrics"][key]
    assert rep["stages"][-1]["window"] == rec["stages"][-1]["window"] and rec["stages"][-1]["index"] == 1
    assert rec["settings"]["descent"]["steps"] == 1 and rec["settings"]["descent"]["n_starts"] == 1
    capsys.readouterr()
    assert main(["simulate", "--schedule", str(out), "--t1", "1e9"]) == 2  # refused before any solve
    err = capsys.readouterr().err
    assert "GiB" in err and "shorten --t1" in err and "save_dt" not in err  # no such option here
    assert main(["optimise", "--max-changes", "4"]) == 2
    assert main(["simulate", "--schedule", str(tmp_path / "missing.json")]) == 2
