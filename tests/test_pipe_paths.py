"""The distributed pipe (docs/model.md section 10) on every path, like any field: every sweep
engine's records equal at solver tolerance (the native kernel generated from the model with
no C++ edit, refill, vmap, continue mode), basin stability against an explicit loop, a
gradient with respect to pipe fields against central differences, the optimisers, sampled
uncertainty, files and exports with the pipe's nodes, the command line and the figure.
"""

import importlib.util
import json

import numpy as np
import pytest

import jaxdrill as jd
from _figures import assert_readable
from jaxdrill import plots
from _cli_util import run_cli

N = 4  # segments: small, so that every path compiles quickly; the physics is test_pipe.py's
P = jd.DrillString(rpm=60.0, wob=50e3, pipe_segments=N, c_a_pipe=10.0)
# On the rock through a short run (t1 = 4 s: no switching that a solver's rounding could tip),
# so the engines' records must agree to their tolerance.
GRID = {"rpm": np.array([60.0, 80.0]), "wob": np.array([50e3, 60e3])}
KW = dict(t1=4.0, t_transient=2.0, progress=False)


@pytest.fixture(scope="module")
def engines():
    out = {e: jd.sweep(P, GRID, engine=e, **KW) for e in ("native", "refill", "vmap")}
    out["continue"] = jd.sweep(P, GRID, mode="continue", axis="rpm", **KW)
    return out


def test_every_engine_gives_the_same_records(engines):
    ref = engines["vmap"]
    assert ref.meta["config"]["engine"] == "vmap" and engines["native"].meta["config"]["engine"] == "native"
    assert np.all(ref.result == 0) and ref.layout == jd.state_layout(P)
    for name in ("native", "refill"):
        res = engines[name]
        assert np.all(res.result == 0)
        for k in ("off_rock_fraction", "mean_phi_dot", "max_phi_dot", "min_z", "mean_torque"):
            # min_z: the lowest dense-output sample, to the solvers' tolerance (1e-8 m)
            np.testing.assert_allclose(res.metrics[k], ref.metrics[k], rtol=1e-6, atol=1e-8, err_msg=f"{name} {k}")
        np.testing.assert_allclose(res.y_final, ref.y_final, rtol=1e-5, atol=1e-7, err_msg=name)
    # each point as simulate + classify: the sweep is the one-run path, batched
    q = P.replace(rpm=80.0, wob=60e3)
    tr = jd.simulate(q, t1=4.0)
    reg = jd.classify(tr, q, t_transient=2.0)
    np.testing.assert_allclose(ref.metrics["mean_phi_dot"][1, 1], reg.metrics["mean_phi_dot"], rtol=1e-6)
    np.testing.assert_allclose(ref.y_final[1, 1], np.asarray(tr.y_final), rtol=1e-5, atol=1e-7)
    # continue mode: the first point of each walk from the named start, the next from its final state
    walk = engines["continue"]
    np.testing.assert_allclose(walk.y_final[0], ref.y_final[0], rtol=1e-5, atol=1e-7)
    y1 = np.asarray(jd.simulate(P.replace(rpm=80.0, wob=50e3), t1=4.0, y0=walk.y_final[0, 0]).y_final)
    np.testing.assert_allclose(walk.y_final[1, 0], y1, rtol=1e-5, atol=1e-7)


def test_sweep_files_and_exports_name_the_states(engines, tmp_path):
    res = engines["refill"]
    path = res.save(tmp_path / "pipe_map.npz")
    back = jd.SweepResult.load(path)
    assert back.layout == jd.state_layout(P) and back.meta["states"] == list(jd.state_names(P))
    np.testing.assert_array_equal(back.y_final, res.y_final)
    if importlib.util.find_spec("xarray"):
        ds = back.to_xarray()
        assert list(ds["state"].values) == list(jd.state_names(P)) and "pipe_u_dot_3" in ds["state"].values
    with pytest.raises(ValueError, match="structural field"):
        jd.sweep(P, {"pipe_segments": [2, 4]}, **KW)


def test_trajectory_files_and_xarray_have_the_nodes(tmp_path):
    q = P.replace(top_drive=jd.TopDrive.soft_speed(P))
    tr = jd.simulate(q, t1=1.0, ts=np.linspace(0.0, 1.0, 11))
    assert tr.pipe_phi_dot.shape == (N - 1, 11) and tr.layout == jd.state_layout(q)
    back = jd.Trajectory.load(tr.save(tmp_path / "run.npz"))
    assert back.layout == tr.layout
    np.testing.assert_array_equal(np.asarray(back.ys), np.asarray(tr.ys))
    np.testing.assert_array_equal(np.asarray(back.pipe_u), np.asarray(tr.pipe_u))
    meta = json.loads(str(np.load(tmp_path / "run.npz")["metadata"]))
    assert meta["states"] == list(jd.state_names(q)) and meta["layout"] == {"drive": "pi", "pipe_segments": N}
    if importlib.util.find_spec("xarray"):
        ds = tr.to_xarray(q)
        np.testing.assert_allclose(ds["depth"].values, [500.0, 1000.0, 1500.0])
        assert ds["pipe_phi_dot"].dims == ("depth", "time") and ds["depth"].attrs["units"] == "m"
        np.testing.assert_array_equal(ds["pipe_phi_dot"].values, np.asarray(tr.pipe_phi_dot))
    # the surface quantities are the top segment's
    k = jd.derive(q).pipe
    np.testing.assert_allclose(np.asarray(tr.top_force(q)), float(k.k_a_seg) * np.asarray(tr.pipe_u[0]), rtol=1e-14)


def test_basin_stability_on_the_pipe_matches_a_loop():
    pert = jd.Perturbation(lateral_velocity=(0.0, 0.05), torsional_velocity=0.5)
    grid = {"rpm": np.array([60.0, 70.0])}
    b = jd.basin_stability(P, grid, n=2, perturbation=pert, seed=4, t1=4.0, t_transient=2.0, progress=False)
    lay = jd.state_layout(P)
    ts = np.linspace(2.0, 4.0, 201)
    for i, rpm in enumerate(grid["rpm"]):
        q = P.replace(rpm=rpm)
        y0 = np.asarray(jd.initial_state(q))
        starts = jd.model.perturb_states(y0, pert, 2, 4, i, lay)
        assert np.all(starts[:, lay.pipe_phi] == y0[lay.pipe_phi])  # the pipe's nodes are not kicked
        for k, y in enumerate(starts):
            reg = jd.classify(jd.simulate(q, t1=4.0, ts=ts, y0=y), q, 2.0)
            np.testing.assert_allclose(b.sweep.metrics["off_rock_fraction"][i, k], reg.metrics["off_rock_fraction"],
                                       atol=1e-9)
            np.testing.assert_allclose(b.sweep.metrics["mean_phi_dot"][i, k], reg.metrics["mean_phi_dot"], rtol=1e-6)


_SENS = dict(t1=3.0, t_transient=1.0, save_dt=0.01, solver="dopri8", rtol=1e-11, atol=1e-13,
             fields=("c_a_pipe", "l_dp", "wob"))


@pytest.mark.parametrize("field,h", [("c_a_pipe", 1e-2), ("l_dp", 0.05)])
def test_gradient_with_respect_to_pipe_fields(field, h):
    p = jd.DrillString(l_dp=3000.0, rpm=50.0, wob=60e3, pipe_segments=N, c_a_pipe=10.0)
    s = jd.sensitivities(p, **_SENS)
    v = float(p.get(field))
    hi = jd.sensitivities(p.replace(**{field: v + h}), **_SENS).values
    lo = jd.sensitivities(p.replace(**{field: v - h}), **_SENS).values
    for m in ("bounce", "stick_slip"):
        fd = (hi[m] - lo[m]) / (2 * h)
        g = s.gradient[m][field]
        assert g == pytest.approx(fd, rel=1e-4, abs=1e-12), (m, g, fd)
    assert s.gradient["bounce"][field] != 0.0


def test_uncertain_pipe_damping_and_natural_frequencies():
    import scipy.stats

    u = jd.Uncertainty(c_a_pipe=scipy.stats.uniform(0.0, 20.0))
    strings = u.drill_strings(P, 3, seed=0)
    assert strings.pipe_segments == N and np.asarray(strings.c_a_pipe).shape == (3,)
    with pytest.raises(ValueError, match="pipe_segments"):
        jd.Uncertainty(pipe_segments=scipy.stats.uniform(1, 3))
    nf = jd.natural_frequencies(jd.DrillString(l_dp=5000.0, pipe_segments=40))
    assert np.asarray(nf.torsional).shape == (40,)
    np.testing.assert_allclose(np.asarray(nf.torsional)[:3], [0.1183, 0.3800, 0.6709], rtol=2e-3)


def test_optimisers_run_on_the_pipe():
    # the schedule optimiser and the top drive's tuning take the pipe as any field: a tiny
    # descent each, its exact-model replay on the same distributed pipe
    p = P.replace(l_dp=3000.0)
    s0 = jd.Schedule(rpm=[60.0, 60.0], wob=[50e3, 50e3], t_switch=[2.0], ramp=1.0, rpm_bounds=(10.0, 80.0))
    res = jd.optimise_schedule(p, s0, t1=6.0,
                               objective=jd.optimise.ScheduleObjective(horizon=4.0, t_transient=2.0, segments=1),
                               search=jd.optimise.SearchSpace(min_stage=1.0),
                               descent=jd.Descent(steps=2, lr=0.02, n_starts=1))
    assert np.all(np.isfinite(res.history)) and res.trajectory.layout == jd.state_layout(p)
    assert np.isfinite(res.final.score)
    q = p.replace(top_drive=jd.TopDrive.soft_speed(p))
    tuned = jd.tune_top_drive(q, {"rpm": [50.0]}, objective=jd.optimise.TopDriveObjective(horizon=2.0, warmup=1.0),
                              descent=jd.Descent(steps=2, lr=0.2, n_starts=1, clip_norm=None),
                              validation=jd.Validation(t1=4.0, t_transient=2.0))
    assert np.all(np.isfinite(tuned.history)) and np.all(tuned.gains > 0)


def test_cli_and_figure(tmp_path):
    out = run_cli("simulate", "--preset", "normal", "--set", "pipe_segments=4", "--set", "c_a_pipe=5", "--t1", "1",
                  "--json")
    rec = json.loads(out.stdout)
    assert rec["parameters"]["pipe_segments"] == 4 and rec["parameters"]["c_a_pipe"] == 5.0
    bad = run_cli("simulate", "--preset", "normal", "--set", "pipe_segments=2.5", "--t1", "1")
    assert bad.returncode != 0 and "pipe_segments must be an integer" in bad.stderr
    info = run_cli("params").stdout
    assert "c_a_pipe" in info and "pipe_segments" in info
    tr = jd.simulate(P.replace(start="rest"), t1=2.0)
    fig = plots.pipe_waves(tr, P)
    assert_readable(fig)  # no text box over another (tests/_figures.py)
    assert len(fig.axes) == 4 and fig.axes[0].get_ylim() == (P.l_dp, 0.0)
    with pytest.raises(ValueError, match="interior nodes"):
        plots.pipe_waves(jd.simulate(P.replace(pipe_segments=0), t1=1.0), P.replace(pipe_segments=0))
