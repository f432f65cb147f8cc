"""Robust designs under uncertain parameters (issue 24 item 4) and the sampling's
independence of chunks and parts: the robust objective against an explicit loop and its
gradient against central differences, the vmapped final-stage records against
`replay_strategy` sample by sample, tiny robust optimisations of a schedule and of the
top drive's gains with their held-out validation."""

import jax
import numpy as np
import pytest
from scipy import stats

import jaxdrill as jd
from jaxdrill.optimise import expected_objective, quantile_table, schedule_objective, schedule_params
from jaxdrill.optimise.robust import final_stage_records

P = jd.presets["mitigation"]  # l_dp = 5000 m
U = jd.Uncertainty(s_o=stats.uniform(0.8e-3, 0.4e-3), k_c=stats.uniform(2.0e7, 1.0e7))
_S = jd.Schedule(rpm=[40.0, 50.0], wob=[44.76e3, 60e3], t_switch=[3.0], ramp=2.0, rpm_bounds=(10.0, 80.0))
_TIGHT = dict(solver="dopri8", rtol=1e-11, atol=1e-13)


def test_drill_strings_stack_the_samples_point_major():
    drawn = U.samples(3, seed=4)
    b = U.drill_strings(P, 3, seed=4)
    assert b.rpm.shape == (3,) and np.all(np.asarray(b.l_dp) == float(P.l_dp))
    np.testing.assert_array_equal(np.asarray(b.s_o), drawn["s_o"])
    g = U.drill_strings(P, 3, seed=4, grid={"rpm": [20.0, 30.0]})
    np.testing.assert_array_equal(np.asarray(g.rpm), [20.0] * 3 + [30.0] * 3)
    np.testing.assert_array_equal(np.asarray(g.k_c), np.tile(drawn["k_c"], 2))  # common samples
    with pytest.raises(ValueError, match="one or the other"):
        U.drill_strings(P, 3, grid={"s_o": [1e-3]})
    with pytest.raises(ValueError, match="one length"):
        P.stacked({"rpm": [1.0, 2.0], "wob": [1.0]})
    with pytest.raises(ValueError, match="rpm"):
        P.stacked({"rpm": [-5.0]})  # checked like a new DrillString


def test_expected_objective_is_the_mean_and_its_gradient_matches_central_differences():
    batch = U.drill_strings(P, 3, seed=2)
    params = schedule_params(_S)
    kw = dict(t1=8.0, horizon=8.0, t_transient=4.0, rop_ref=0.002, **_TIGHT)
    J, aux = jax.jit(lambda q: expected_objective(q, batch, _S, **kw))(params)
    per = [schedule_objective(params, jax.tree_util.tree_map(lambda a, k=k: a[k], batch), _S, **kw)[0]
           for k in range(3)]
    assert float(J) == pytest.approx(float(np.mean(per)), rel=1e-12)
    assert int(aux["code"]) == 0 and np.ptp(np.asarray(per)) > 0  # the samples differ
    value = jax.jit(lambda q: expected_objective(q, batch, _S, **kw)[0])
    grad = jax.jit(jax.grad(lambda q: expected_objective(q, batch, _S, **kw)[0]))(params)
    for name, i, h in (("rpm", 1, 2e-5), ("wob", 1, 2e-2), ("t_switch", 0, 2e-5)):
        qp = dict(params, **{name: params[name].at[i].add(h)})
        qm = dict(params, **{name: params[name].at[i].add(-h)})
        fd = (float(value(qp)) - float(value(qm))) / (2 * h)
        assert float(grad[name][i]) != 0.0 and float(grad[name][i]) == pytest.approx(fd, rel=1e-3), (name, fd)
    with pytest.raises(ValueError, match="stacked"):
        expected_objective(params, P, _S, **kw)


def test_final_stage_records_equal_replay_strategy_sample_by_sample():
    batch = U.drill_strings(P, 2, seed=3)
    rec = final_stage_records(batch, _S, t1=10.0)
    drawn = U.samples(2, seed=3)
    for k in range(2):
        q = P.replace(s_o=drawn["s_o"][k], k_c=drawn["k_c"][k])
        fs = jd.replay_strategy(q, _S, t1=10.0)[-1]
        # a vmapped solve and a single one round differently (other fused kernels); over the
        # contact events of 10 s that grows to ~2e-5 in the extremes of φ̇ (the severity)
        for key, rtol in (("off_rock_fraction", 1e-8), ("stick_slip_severity", 1e-4), ("stuck_fraction", 1e-8),
                          ("mean_rop", 1e-6)):
            np.testing.assert_allclose(rec[key][k], fs.regime.metrics[key], rtol=rtol, atol=1e-12, err_msg=key)
        assert bool(rec["bit_bounce"][k]) == fs.regime.bit_bounce and rec["result"][k] == 0


def test_robust_top_drive_tiny():
    p = jd.DrillString(l_dp=5000.0)
    u = jd.Uncertainty(mu_e=stats.uniform(0.30, 0.10), tau=stats.uniform(3.0, 27.0))
    # one training point x 2 samples, one held-out point x 2 held-out samples: the same
    # batch shape, so the exact scoring and the validation share one compiled solve
    res = jd.tune_top_drive(p, {"rpm": [20.0]}, objective=jd.optimise.TopDriveObjective(horizon=3.0, warmup=3.0),
                            descent=jd.Descent(steps=1, lr=0.2, n_starts=1, clip_norm=None), robust=jd.Robust(u, n=2),
                            validation=jd.Validation(t1=6.0, t_transient=3.0, points={"rpm": [30.0]}, n=2))
    assert res.history.shape == (2, 1) and res.scores.shape == (1,)
    q = p.replace(start="rest", top_drive=res.top_drive)
    ts = np.linspace(3.0, 6.0, 61)  # the exact runs' save grid (every 0.05 s of the window)

    def severities(rpm, drawn):
        out = []
        for k in range(2):
            qk = q.replace(rpm=rpm, mu_e=drawn["mu_e"][k], tau=drawn["tau"][k])
            reg = jd.classify(jd.simulate(qk, t1=6.0, ts=ts), qk, t_transient=3.0)
            out.append(float(reg.metrics["stick_slip_severity"]))
        return np.asarray(out)

    train, held = u.samples(2, seed=0), u.samples(2, seed=1)  # Robust's seed 0; held out: seed + 1
    # the score is the mean severity over the training samples, replayed one by one ...
    assert res.scores[0] == pytest.approx(float(np.mean(severities(20.0, train))), rel=1e-6)
    # ... and the validation ran the held-out samples (seed 1), not the training ones
    row = res.validation["tuned"]
    assert np.all(row["result"] == 0)
    np.testing.assert_allclose(row["stick_slip_severity"], severities(30.0, held), rtol=1e-6)
    assert not np.allclose(row["stick_slip_severity"], severities(30.0, train), rtol=1e-3)
    table = quantile_table(res.validation, keys=("stick_slip_severity",))
    assert set(table) == {"tuned", "soft_speed", "stiff", "prescribed"} and table["tuned"]["failed"] == 0
    assert table["tuned"]["stick_slip_severity"]["mean"] == pytest.approx(float(np.mean(row["stick_slip_severity"])))
    assert table["tuned"]["stick_slip_severity"]["max"] == float(np.max(row["stick_slip_severity"]))


def test_uncertain_samples_do_not_depend_on_chunks_or_parts(tmp_path):
    p = jd.presets["bounce_whirl"].replace(start="steady")
    u = jd.Uncertainty(s_o=stats.uniform(0.5e-3, 1e-3))
    # the shapes of tests/test_uncertainty.py's basin (2 points x 3 samples, 6 s): its
    # compiled chunk serves the whole sweep here; the 2-lane chunks compile once
    kw = dict(n=3, perturbation=None, uncertainty=u, seed=7, t1=6.0, t_transient=3.0, engine="vmap", progress=False)
    grid = {"rpm": [45.0, 70.0]}
    whole = jd.basin_stability(p, grid, **kw)
    small = jd.basin_stability(p, grid, chunk_size=2, out=tmp_path / "u.npz", **kw)
    again = jd.basin_stability(p, grid, chunk_size=2, out=tmp_path / "u.npz", **kw)  # resumed: nothing recomputed
    assert again.sweep.meta.get("reused")
    np.testing.assert_array_equal(again.probability("normal"), small.probability("normal"))
    small.save(tmp_path / "basin.npz")
    back = jd.sweeps.BasinResult.load(tmp_path / "basin.npz")
    np.testing.assert_array_equal(back.probability("bit_bounce"), small.probability("bit_bounce"))
    assert list(back.config["uncertainty"]["fields"]) == ["s_o"]
    parts = [jd.basin_stability(p, grid, chunk_size=2, part=(k, 2), **kw) for k in range(2)]
    merged = jd.SweepResult.merge([b.sweep for b in parts])
    for other in (small.sweep, merged):
        np.testing.assert_array_equal(other.metrics["off_rock_fraction"], whole.sweep.metrics["off_rock_fraction"])
        np.testing.assert_array_equal(other.record.y_final, whole.sweep.record.y_final)
