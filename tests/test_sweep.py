"""The sweep engine (`jd.sweep`, `jd.SweepResult`, issue 3 "Tests").

Every check uses short horizons (t1 = 8 s, window from 4 s) on the `bounce_whirl` preset
and tiny grids, so that compilation (5-10 s per static configuration and chunk shape on a
2-core machine) dominates; tests reuse a handful of configurations:

- reset, one chunk of 6 points (3 x 2 RPM x WOB grids), with each engine;
- reset, refill engine, chunks of 2 points on 1 lane (refill + resumption);
- continue, one chunk of (3 axis steps, 1 lane) and chunks of (1, 2) and (1, 1);
- `jd.simulate` with and without `y0` on the sweep's save grid (the single-run oracle).

Engines. `engine="vmap"` runs `simulate`'s own diffrax solve under `vmap`, so it is
compared with a loop of `simulate` + `classify` at 1e-10. `engine="refill"` (the default
in reset mode) is a separate batched integrator of the same method (read from the solver's
tableau, with diffrax's controller rules; `tests/test_engines.py` checks it for every
explicit RK solver); it is compared with the loop at solver tolerance (1e-6 on smooth
points), and with itself across lane counts and chunkings at 1e-12.

Why two grids. A vmapped solve rounds differently from an unbatched one (last-ulp
differences in XLA's batched code). Where the bit leaves and hits the rock (exact,
switching contact) the adaptive step-size controller turns such an ulp into a different
accept/reject decision at a kink, and the two solutions then differ at the solver's
tolerance level (~1e-6 relative after the first impacts at t ~ 0.2 s; step counts differ
by a few %). Checked while writing these tests: the sweep's own per-point function,
jitted unbatched, equals `jd.simulate` to 1e-16 on such a point, and vmapped over two
identical lanes it equals the sweep bit for bit: batching round-off, not a sweep bug.
Hence:

- `GRID` (rpm 60-80, wob 50-60 kN, 5000 m string): no contact switching within 8 s, so
  batched and unbatched runs agree to ~1e-12 and the 1e-10 comparisons are meaningful;
- `GRID_BOUNCE` (rpm 30-60, wob 40-60 kN): bit-bounce; compared at a documented looser
  tolerance (codes and flags exact, metrics 1e-4) to show that the sweep is right there.

Comparisons of two sweeps computed by the same compiled function (resume, reuse, a
`max_steps` split) are exact.

Only the public arguments of `jd.sweep` are used (plus `jaxdrill.sweeps.chunk.TRACE_COUNT`, and
monkeypatching `run_chunk`/`chunk_fn` to prove that nothing is computed).
"""

import json
import os
import pathlib
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill.sweeps import SweepInterrupted
import jaxdrill.sweeps.chunk as chunk_mod
from jaxdrill.analysis import FLAG_NAMES, METRIC_INFO

P = jd.presets["bounce_whirl"].replace(start="steady")  # bouncing, on-centre: non-chaotic over short runs
T1, TT, SAVE_DT = 8.0, 4.0, 0.01
# The sweep's save grid: linspace(t_transient, t1, round((t1 - t_transient)/save_dt) + 1).
TS = np.linspace(TT, T1, int(round((T1 - TT) / SAVE_DT)) + 1)
N_PEAKS = 32  # sweep default
KW = dict(t1=T1, t_transient=TT, progress=False)
GRID = {"rpm": np.array([60.0, 70.0, 80.0]), "wob": np.array([50e3, 60e3])}
GRID_BOUNCE = {"rpm": np.array([30.0, 45.0, 60.0]), "wob": np.array([40e3, 60e3])}
# Resumable sweeps: default (refill) engine, 3 chunks of 2 points, 1 lane (so the lane is
# refilled with the chunk's second point).
KW2 = dict(KW, chunk_size=2, lanes=1, engine="refill")

RTOL = 1e-10  # vmap engine vs single run
STATE_ATOL = 1e-13  # states cross zero (x, y); absolute floor for the final-state check


# --------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------


def single(p, y0=None):
    """One `jd.simulate` + `jd.classify` on the sweep's save grid."""
    tr = jd.simulate(p, t1=T1, ts=TS, y0=None if y0 is None else np.asarray(y0))
    reg = jd.classify(tr, p, t_transient=TT, n_peaks=N_PEAKS)
    return tr, reg


def _scale_atol(y, rtol=RTOL):
    """Absolute floor `rtol` x the largest magnitude of a series (peaks of r_dot etc.
    are values of derivatives of small quantities; relative error alone is too strict
    near their zero crossings)."""
    y = np.abs(np.asarray(y, dtype=float))
    y = y[np.isfinite(y)]
    return rtol * float(y.max()) if y.size else 0.0


def assert_point_matches(res, index, tr, reg, rtol=RTOL, what=""):
    """Point `index` of a SweepResult equals one single run (tr, reg)."""
    where = f"{what} point {dict(zip(res.dims, index))}"
    assert int(res.result[index]) == int(np.asarray(tr.result)), where
    for k in FLAG_NAMES:
        assert bool(res.flags[k][index]) == bool(getattr(reg, k)), f"{where}: flag {k}"
    assert set(res.metrics) == set(reg.metrics)
    for k, v in reg.metrics.items():
        np.testing.assert_allclose(res.metrics[k][index], np.asarray(v), rtol=rtol, atol=0,
                                   err_msg=f"{where}: metric {k}")
    for k, v in reg.peaks.items():
        np.testing.assert_allclose(res.peaks[k][index], np.asarray(v), rtol=rtol, atol=_scale_atol(v, rtol),
                                   err_msg=f"{where}: peaks {k}")
        assert int(res.peak_counts[k][index]) == int(np.asarray(reg.peak_counts[k])), f"{where}: peak count {k}"
    for k, v in reg.troughs.items():
        np.testing.assert_allclose(res.troughs[k][index], np.asarray(v), rtol=rtol, atol=_scale_atol(v, rtol),
                                   err_msg=f"{where}: troughs {k}")
        assert int(res.trough_counts[k][index]) == int(np.asarray(reg.trough_counts[k])), f"{where}: trough count {k}"
    assert int(res.num_steps[index]) == int(np.asarray(tr.stats["num_steps"])), f"{where}: num_steps"
    np.testing.assert_allclose(res.y_final[index], np.asarray(tr.y_final), rtol=rtol, atol=STATE_ATOL,
                               err_msg=f"{where}: y_final")


def assert_point_close(res, index, tr, reg, rtol=1e-4, steps_frac=0.1, what=""):
    """Comparison at solver accuracy (other integrator, or contact switching; see the
    module docstring): result code and flags exact, metrics to `rtol` (fractions to two
    save samples, min z to 1e-3 * rtol m), step counts within `steps_frac`."""
    where = f"{what} point {dict(zip(res.dims, index))}"
    assert int(res.result[index]) == int(np.asarray(tr.result)), where
    for k in FLAG_NAMES:
        assert bool(res.flags[k][index]) == bool(getattr(reg, k)), f"{where}: flag {k}"
    for k, v in reg.metrics.items():
        atol = 2.5 / len(TS) if k.endswith("fraction") else (1e-3 * rtol if k == "min_z" else 0)
        np.testing.assert_allclose(res.metrics[k][index], np.asarray(v), rtol=rtol, atol=atol,
                                   err_msg=f"{where}: metric {k}")
    n_single = int(np.asarray(tr.stats["num_steps"]))
    assert abs(int(res.num_steps[index]) - n_single) <= steps_frac * n_single, (where, res.num_steps[index], n_single)


def result_arrays(res):
    """Every array of a SweepResult, by a flat name."""
    out = {"result": res.result, "num_steps": res.num_steps, "y_final": res.y_final}
    for group in ("coords", "flags", "metrics", "peaks", "peak_counts", "troughs", "trough_counts"):
        for k, v in getattr(res, group).items():
            out[f"{group}.{k}"] = v
    return out


def assert_results_equal(a, b, exact=True, rtol=RTOL):
    aa, bb = result_arrays(a), result_arrays(b)
    assert sorted(aa) == sorted(bb)
    assert a.dims == b.dims and a.shape == b.shape
    for k in aa:
        x, y = np.asarray(aa[k]), np.asarray(bb[k])
        assert x.shape == y.shape, k
        assert x.dtype == y.dtype, (k, x.dtype, y.dtype)
        if exact or x.dtype.kind in "biu":
            np.testing.assert_array_equal(x, y, err_msg=k)
        else:
            atol = STATE_ATOL if k == "y_final" else (_scale_atol(y, rtol) if k.startswith(("peaks.", "troughs.")) else 0)
            np.testing.assert_allclose(x, y, rtol=rtol, atol=atol, err_msg=k)


def parts_dir(out):
    """The documented `<out>.parts/` folder of a resumable sweep."""
    out = pathlib.Path(out)
    return out.with_name(out.name + ".parts")


def snapshot(path):
    """Bytes of a file, or of every file in a folder (to check nothing was touched)."""
    path = pathlib.Path(path)
    if path.is_dir():
        return {f.name: f.read_bytes() for f in sorted(path.iterdir())}
    return path.read_bytes()


@pytest.fixture(scope="module")
def reset_vmap():
    """GRID in reset mode, vmap engine, one chunk of 6 points."""
    res = jd.sweep(P, GRID, chunk_size=6, engine="vmap", **KW)
    assert res.shape == (3, 2)
    assert not np.any(res.failed), res.summary()
    assert res.meta["config"]["engine"] == "vmap"
    return res


@pytest.fixture(scope="module")
def reset_refill():
    """GRID in reset mode, refill engine, one chunk of 6 points."""
    res = jd.sweep(P, GRID, chunk_size=6, engine="refill", **KW)
    assert res.shape == (3, 2)
    assert not np.any(res.failed), res.summary()
    assert res.meta["config"]["engine"] == "refill"
    return res


@pytest.fixture(scope="module")
def reset_ref(reset_refill):
    """The default engine's result."""
    return reset_refill


@pytest.fixture(scope="module")
def reset_singles():
    """Single runs of every point of GRID from the default initial state."""
    out = {}
    for i, rpm in enumerate(GRID["rpm"]):
        for j, wob in enumerate(GRID["wob"]):
            out[(i, j)] = single(P.replace(rpm=float(rpm), wob=float(wob)))
    return out


@pytest.fixture(scope="module")
def chunked2_ref():
    """GRID in reset mode, chunks of 2 points on 1 lane (KW2), no output file."""
    return jd.sweep(P, GRID, **KW2)


# --------------------------------------------------------------------------------------
# Batched grid == loop of single runs
# --------------------------------------------------------------------------------------


def test_save_grid_matches_sweep_config():
    # The oracle must use the sweep's own save grid, or the comparisons are meaningless.
    assert TS[0] == TT and TS[-1] == T1 and len(TS) == 401


def test_vmapped_grid_equals_loop_of_single_runs(reset_vmap, reset_singles):
    res = reset_vmap
    assert res.dims == ("rpm", "wob")
    np.testing.assert_array_equal(res.coords["rpm"], GRID["rpm"])
    np.testing.assert_array_equal(res.coords["wob"], GRID["wob"])
    for index, (tr, reg) in reset_singles.items():
        assert tr.success
        assert_point_matches(res, index, tr, reg, what="vmap engine")
    # The grid is not trivial: the points do differ.
    assert len(np.unique(res.metrics["mean_torque"])) == 6


def test_refill_grid_matches_loop_of_single_runs_to_solver_tolerance(reset_refill, reset_singles):
    # Another Tsit5 implementation (own first step and controller): agreement at the
    # solver's tolerance (rtol 1e-8 per step), not at round-off.
    for index, (tr, reg) in reset_singles.items():
        assert_point_close(reset_refill, index, tr, reg, rtol=1e-6, steps_frac=0.15, what="refill engine")


def test_refill_equals_vmap_engine_to_solver_tolerance(reset_refill, reset_vmap):
    for k, v in reset_vmap.metrics.items():
        atol = 2.5 / len(TS) if k.endswith("fraction") else (1e-9 if k == "min_z" else 0)
        np.testing.assert_allclose(reset_refill.metrics[k], v, rtol=1e-6, atol=atol, err_msg=k)
    for k, v in reset_vmap.flags.items():
        np.testing.assert_array_equal(reset_refill.flags[k], v, err_msg=k)
    np.testing.assert_allclose(reset_refill.y_final, reset_vmap.y_final, rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("engine", ["vmap", "refill"])
def test_bouncing_grid_matches_single_runs_to_solver_accuracy(engine):
    res = jd.sweep(P, GRID_BOUNCE, chunk_size=6, engine=engine, **KW)
    assert not np.any(res.failed)
    assert np.any(res.flags["bit_bounce"]) and not np.all(res.flags["bit_bounce"])
    for i, rpm in enumerate(GRID_BOUNCE["rpm"]):
        for j, wob in enumerate(GRID_BOUNCE["wob"]):
            tr, reg = single(P.replace(rpm=float(rpm), wob=float(wob)))
            assert_point_close(res, (i, j), tr, reg, rtol=1e-4, steps_frac=0.1 if engine == "vmap" else 0.25,
                               what=f"bouncing, {engine}")


def test_refill_chunking_and_lane_count_do_not_change_results(reset_refill, chunked2_ref):
    # 1 lane refilled with each chunk's second point, vs 6 lanes in one chunk. Each lane
    # steps on its own (same step sequence, so num_steps are equal); only the rounding of
    # the vectorised arithmetic differs (observed: metrics ~1e-16, peaks of r_dot ~3e-11).
    assert chunked2_ref.meta["config"]["lanes"] == 1
    np.testing.assert_array_equal(chunked2_ref.num_steps, reset_refill.num_steps)
    assert_results_equal(chunked2_ref, reset_refill, exact=False, rtol=RTOL)


def test_refill_engine_honours_solver_or_refuses_it(reset_refill):
    # `solver` is documented ("solver options as in `simulate`") and recorded in the
    # metadata; with the default engine it must either be used or be refused.
    try:
        res = jd.sweep(P, GRID, chunk_size=6, solver="dopri8", **KW)
    except ValueError as e:
        assert "solver" in str(e)
        return
    assert res.meta["config"]["solver"] == "Dopri8"
    # Dopri8 (8th order) takes far fewer steps than Tsit5 at rtol 1e-8.
    assert not np.array_equal(res.num_steps, reset_refill.num_steps), (
        "solver='dopri8' gave Tsit5's step counts: the refill engine ignored `solver`")


def test_result_shapes_and_regime_code(reset_ref):
    res = reset_ref
    assert res.result.shape == (3, 2) and res.num_steps.shape == (3, 2)
    assert res.y_final.shape == (3, 2, 9)
    for k in METRIC_INFO:
        assert res.metrics[k].shape == (3, 2)
    for k, v in res.peaks.items():
        assert v.shape == (3, 2, N_PEAKS)
        assert res.troughs[k].shape == (3, 2, N_PEAKS) and res.trough_counts[k].shape == (3, 2)
    for k in FLAG_NAMES:
        assert res.flags[k].dtype == bool
    code = (res.flags["bit_bounce"].astype(int) + 2 * res.flags["stick_slip"].astype(int)
            + 4 * res.flags["whirl"].astype(int))
    np.testing.assert_array_equal(res.regime_code, code)
    pt = res.point((1, 0))
    assert pt["rpm"] == 70.0 and pt["wob"] == 50e3 and pt["result"] == 0
    assert pt["mean_torque"] == res.metrics["mean_torque"][1, 0]
    assert "6 points" in res.summary()
    assert 0 < res.meta["lane_efficiency"] <= 1


# --------------------------------------------------------------------------------------
# Sharded == unsharded (4 forced CPU devices, in a subprocess)
# --------------------------------------------------------------------------------------

# The cases: a grid, its sweep options. The 4-device sweeps run in a subprocess (the device
# count is fixed when JAX starts), their 1-device twins here (two of them are this module's
# fixtures, the others compile once more): the records must agree to vmap rounding.
_G8 = {"rpm": [60.0, 65.0, 70.0, 80.0], "wob": [50e3, 60e3]}
_G6 = {k: v.tolist() for k, v in GRID.items()}
SHARD_CASES = {
    "refill8": (_G8, dict(chunk_size=8, engine="refill")),  # a multiple of 4 devices (2 points each)
    "refill6": (_G6, dict(chunk_size=6, engine="refill")),  # padded to 8 on 4 devices
    "native6": (_G6, dict(chunk_size=6)),  # the default (native on the CPU) engine, padded to 8
    "vmap6": (_G6, dict(chunk_size=6, engine="vmap")),  # padded to 8
    "cont6": (_G6, dict(mode="continue", axis="rpm")),  # 2 walks padded to 4 devices
}

_SHARD_SCRIPT = textwrap.dedent(
    """
    import json, sys, pathlib
    import numpy as np
    import jax
    import jaxdrill as jd

    assert jax.local_device_count() == 4, jax.devices()
    out = pathlib.Path(sys.argv[1])
    P = jd.presets["bounce_whirl"].replace(start="steady")
    for name, (grid, c) in json.loads(sys.argv[2]).items():
        grid = {{k: np.asarray(v) for k, v in grid.items()}}
        many = jd.sweep(P, grid, t1={T1}, t_transient={TT}, progress=False, **c)
        assert many.meta["timing"]["devices"] == 4, many.meta["timing"]
        many.save(out / f"{{name}}_4dev.npz")
    print("ok")
    """
).format(T1=T1, TT=TT)


def test_sharded_equals_unsharded(tmp_path, reset_refill, reset_vmap):
    # Grids without contact switching (see the module's docstring): 2 lanes per device on 4
    # devices and 8 lanes on one device then agree to ~1e-12.
    script = tmp_path / "shard.py"
    script.write_text(_SHARD_SCRIPT)
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    env["JAX_PLATFORMS"] = "cpu"
    proc = subprocess.run([sys.executable, str(script), str(tmp_path), json.dumps(SHARD_CASES)], env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    here = {"refill6": reset_refill, "vmap6": reset_vmap}
    for name, (grid, c) in SHARD_CASES.items():
        many = jd.SweepResult.load(tmp_path / f"{name}_4dev.npz")
        one = here.get(name) or jd.sweep(P, {k: np.asarray(v) for k, v in grid.items()}, **KW, **c)
        assert one.meta["timing"]["devices"] == 1 and many.meta["timing"]["devices"] == 4
        assert not np.any(one.failed), (name, one.summary())
        # Same lanes, split across devices: allow vmap rounding only.
        assert_results_equal(many, one, exact=False)
        assert many.meta["fingerprint"] == one.meta["fingerprint"]


# --------------------------------------------------------------------------------------
# Continuation
# --------------------------------------------------------------------------------------

# A 1-D rotary-speed path at 50 kN (no contact switching up or down within 8 s).
P_PATH = P.replace(wob=50e3)
RPM_PATH = {"rpm": np.array([60.0, 70.0, 80.0])}


@pytest.fixture(scope="module")
def up_sweep():
    return jd.sweep(P_PATH, RPM_PATH, mode="continue", axis="rpm", **KW)


@pytest.fixture(scope="module")
def down_sweep():
    return jd.sweep(P_PATH, RPM_PATH, mode="continue", axis="rpm", reverse=True, **KW)


def test_continue_first_point_equals_reset_run(up_sweep):
    res = up_sweep
    assert res.shape == (3,) and res.meta["mode"] == "continue" and res.meta["axis"] == "rpm"
    tr, reg = single(P_PATH.replace(rpm=60.0))
    assert_point_matches(res, (0,), tr, reg, what="up-sweep first")


def test_continue_each_point_starts_from_previous_final_state(up_sweep):
    res = up_sweep
    assert not np.any(res.failed)
    for k in range(1, 3):
        p = P_PATH.replace(rpm=float(RPM_PATH["rpm"][k]))
        tr, reg = single(p, y0=res.y_final[k - 1])
        assert_point_matches(res, (k,), tr, reg, what=f"up-sweep step {k}")


def test_continue_differs_from_reset(up_sweep):
    # The chaining is real: point 1 started elsewhere than the default state.
    _, reg = single(P_PATH.replace(rpm=70.0))
    assert not np.isclose(up_sweep.metrics["mean_torque"][1], float(reg.metrics["mean_torque"]), rtol=1e-6)


def test_continue_default_axis_for_1d_grid(up_sweep):
    res = jd.sweep(P_PATH, RPM_PATH, mode="continue", **KW)
    assert res.meta["axis"] == "rpm"
    assert_results_equal(res, up_sweep, exact=True)


def test_reverse_gives_down_sweep(down_sweep):
    res = down_sweep
    assert res.meta["reverse"] is True
    # Results stay in coordinate order.
    np.testing.assert_array_equal(res.coords["rpm"], RPM_PATH["rpm"])
    # The walk starts at the last coordinate, from the default state.
    tr, reg = single(P_PATH.replace(rpm=80.0))
    assert_point_matches(res, (2,), tr, reg, what="down-sweep first")
    # ... and chains backwards.
    for k in (1, 0):
        tr, reg = single(P_PATH.replace(rpm=float(RPM_PATH["rpm"][k])), y0=res.y_final[k + 1])
        assert_point_matches(res, (k,), tr, reg, what=f"down-sweep step {k}")


def test_up_and_down_sweeps_differ(up_sweep, down_sweep):
    # Point 0 of the down-sweep comes from rpm 45 (not reset); point 0 of the up-sweep is reset.
    assert not np.allclose(up_sweep.y_final[0], down_sweep.y_final[0], rtol=1e-6)


@pytest.fixture(scope="module")
def cont2d():
    """3 x 2 grid continuing along rpm, wob vmapped, chunk_size=2: (1 step, 2 lanes) per
    chunk, so the rpm axis is split into 3 segments chained across chunk boundaries."""
    return jd.sweep(P, GRID, mode="continue", axis="rpm", chunk_size=2, **KW)


def test_continue_2d_chained_across_chunks(cont2d, reset_singles):
    res = cont2d
    assert res.shape == (3, 2) and not np.any(res.failed)
    for j, wob in enumerate(GRID["wob"]):
        tr, reg = reset_singles[(0, j)]
        assert_point_matches(res, (0, j), tr, reg, what="2-D continue first")
        for i in (1, 2):
            p = P.replace(rpm=float(GRID["rpm"][i]), wob=float(wob))
            tr, reg = single(p, y0=res.y_final[i - 1, j])
            assert_point_matches(res, (i, j), tr, reg, what="2-D continue")


@pytest.mark.slow  # one more compile (a (3, 2) chunk)
def test_continue_2d_chunked_equals_one_chunk(cont2d):
    whole = jd.sweep(P, GRID, mode="continue", axis="rpm", **KW)  # one (3, 2) chunk
    assert_results_equal(cont2d, whole, exact=False)


def test_continue_2d_along_second_axis_with_lane_blocks(reset_singles):
    # Continue along wob (2 steps), rpm vmapped (3 lanes); chunk_size=2 splits the lanes
    # into blocks of 2 and 1, and the axis into 2 segments: every block restarts from the
    # default state, and each segment chains from the previous one of the same lanes.
    res = jd.sweep(P, GRID, mode="continue", axis="wob", chunk_size=2, **KW)
    assert res.meta["axis"] == "wob" and not np.any(res.failed)
    for i, rpm in enumerate(GRID["rpm"]):
        tr, reg = reset_singles[(i, 0)]
        assert_point_matches(res, (i, 0), tr, reg, what="continue along wob, first")
        tr, reg = single(P.replace(rpm=float(rpm), wob=float(GRID["wob"][1])), y0=res.y_final[i, 0])
        assert_point_matches(res, (i, 1), tr, reg, what="continue along wob, second")


# --------------------------------------------------------------------------------------
# Resumption and output files
# --------------------------------------------------------------------------------------

def _meta_core(meta):
    """The metadata that defines the sweep and its outcome (not timing or store keys)."""
    keys = ("params", "grid", "config", "mode", "axis", "reverse", "order", "version", "fingerprint",
            "lane_efficiency", "lane_efficiency_per_chunk")
    return {k: meta.get(k) for k in keys}


def test_resume_after_interruption(tmp_path, chunked2_ref):
    out = tmp_path / "resume.npz"
    kw = dict(out=out, **KW2)
    with pytest.raises(SweepInterrupted):
        jd.sweep(P, GRID, max_chunks=1, **kw)
    assert not out.exists()
    assert len(list(parts_dir(out).glob("*.npz"))) == 1
    # A second interruption computes one more chunk only.
    with pytest.raises(SweepInterrupted):
        jd.sweep(P, GRID, max_chunks=1, **kw)
    assert len(list(parts_dir(out).glob("*.npz"))) == 2
    res = jd.sweep(P, GRID, **kw)
    assert res.meta["resumed_chunks"] == 2
    assert res.meta["timing"]["computed_points"] == 2  # 6 points, 2 chunks of 2 reused
    assert_results_equal(res, chunked2_ref, exact=True)
    assert _meta_core(res.meta) == _meta_core(chunked2_ref.meta)
    assert out.exists()
    assert not parts_dir(out).exists()  # parts are cleaned up once the result is written
    assert_results_equal(jd.SweepResult.load(out), chunked2_ref, exact=True)


def test_resume_continue_mode(tmp_path, cont2d):
    # Chaining across a resumed boundary uses the final states stored with the chunks.
    out = tmp_path / "cont.npz"
    kw = dict(mode="continue", axis="rpm", chunk_size=2, out=out, **KW)
    with pytest.raises(SweepInterrupted):
        jd.sweep(P, GRID, max_chunks=2, **kw)
    res = jd.sweep(P, GRID, **kw)
    assert res.meta["resumed_chunks"] == 2
    assert res.meta["timing"]["computed_points"] == 2
    assert_results_equal(res, cont2d, exact=True)


@pytest.fixture()
def finished(tmp_path, chunked2_ref):
    out = tmp_path / "done.npz"
    res = jd.sweep(P, GRID, out=out, **KW2)
    assert res.meta["resumed_chunks"] == 0 and res.meta["timing"]["computed_points"] == 6
    return out, res


def _forbid_compute(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("the sweep computed a chunk")

    monkeypatch.setattr(chunk_mod, "run_chunk", boom)
    monkeypatch.setattr(chunk_mod, "chunk_fn", boom)


def test_finished_result_is_reused(finished, monkeypatch, chunked2_ref):
    out, first = finished
    before = snapshot(out)
    _forbid_compute(monkeypatch)
    again = jd.sweep(P, GRID, out=out, **KW2)
    assert_results_equal(again, chunked2_ref, exact=True)
    assert again.meta["fingerprint"] == first.meta["fingerprint"]
    assert snapshot(out) == before


def test_reusing_finished_result_leaves_no_parts_folder(finished):
    out, _ = finished
    assert not parts_dir(out).exists()
    jd.sweep(P, GRID, out=out, **KW2)
    # Reusing a finished result should not leave an empty `<out>.parts/` behind.
    assert not parts_dir(out).exists(), sorted(p.name for p in parts_dir(out).iterdir())


@pytest.mark.parametrize(
    "change",
    [
        dict(grid={"rpm": np.array([30.0, 45.0, 61.0]), "wob": GRID["wob"]}),
        dict(grid={"rpm": GRID["rpm"]}),
        dict(t1=9.0),
        dict(t_transient=3.0),
        dict(rtol=1e-7),
        dict(mode="continue", axis="rpm", engine=None),
        dict(base=P.replace(c_a=4100.0)),
        dict(engine="vmap"),
    ],
    ids=["grid_value", "grid_fields", "t1", "t_transient", "rtol", "mode", "params", "engine"],
)
def test_mismatched_sweep_refused_and_file_untouched(finished, monkeypatch, change):
    out, _ = finished
    before = snapshot(out)
    change = dict(change)
    grid = change.pop("grid", GRID)
    base = change.pop("base", P)
    kw = dict(KW2, out=out)
    kw.update(change)
    _forbid_compute(monkeypatch)
    with pytest.raises(ValueError, match="different sweep"):
        jd.sweep(base, grid, **kw)
    assert snapshot(out) == before


def test_mismatched_sweep_refused_while_parts_pending(tmp_path, monkeypatch):
    out = tmp_path / "pending.npz"
    with pytest.raises(SweepInterrupted):
        jd.sweep(P, GRID, out=out, max_chunks=1, **KW2)
    before = snapshot(parts_dir(out))
    _forbid_compute(monkeypatch)
    with pytest.raises(ValueError, match="parts"):
        jd.sweep(P, GRID, out=out, **dict(KW2, t1=9.0))
    assert snapshot(parts_dir(out)) == before
    assert not out.exists()


def _write_garbage(out):
    out.write_bytes(b"this is not an npz file\x00\x01\x02")


def _write_truncated(out, good):
    data = good.read_bytes()
    out.write_bytes(data[: len(data) // 2])


def _write_npz_without_meta(out):
    with open(out, "wb") as fh:
        np.savez(fh, result=np.zeros((3, 2), int))


@pytest.mark.parametrize("kind", ["garbage", "truncated", "no_metadata"])
def test_corrupt_output_file_refused_then_overwritten(tmp_path, finished, monkeypatch, chunked2_ref, kind):
    good, _ = finished
    out = tmp_path / "corrupt.npz"
    if kind == "garbage":
        _write_garbage(out)
    elif kind == "truncated":
        _write_truncated(out, good)
    else:
        _write_npz_without_meta(out)
    before = snapshot(out)
    with monkeypatch.context() as m:
        _forbid_compute(m)
        with pytest.raises(ValueError, match=r"corrupt.npz is not a (readable )?jaxdrill sweep file.*overwrite=True"):
            jd.sweep(P, GRID, out=out, **KW2)
    assert snapshot(out) == before
    with pytest.raises(ValueError, match="not a (readable )?jaxdrill sweep file"):
        jd.SweepResult.load(out)
    res = jd.sweep(P, GRID, out=out, overwrite=True, **KW2)
    assert_results_equal(res, chunked2_ref, exact=True)
    assert_results_equal(jd.SweepResult.load(out), chunked2_ref, exact=True)


def test_overwrite_replaces_a_different_sweep(finished, monkeypatch):
    out, _ = finished
    grid = {"rpm": np.array([30.0, 45.0, 61.0]), "wob": GRID["wob"]}
    res = jd.sweep(P, grid, out=out, overwrite=True, **KW2)
    loaded = jd.SweepResult.load(out)
    np.testing.assert_array_equal(loaded.coords["rpm"], grid["rpm"])
    assert loaded.meta["fingerprint"] == res.meta["fingerprint"]
    assert_results_equal(loaded, res, exact=True)


def test_corrupt_chunk_file_refused_then_overwrite_recomputes(tmp_path, chunked2_ref):
    out = tmp_path / "chunkcorrupt.npz"
    with pytest.raises(SweepInterrupted):
        jd.sweep(P, GRID, out=out, max_chunks=2, **KW2)
    (chunk,) = sorted(parts_dir(out).glob("*.npz"))[:1]
    _write_truncated(chunk, chunk)
    before = snapshot(parts_dir(out))
    with pytest.raises(ValueError, match="not a readable jaxdrill sweep file"):
        jd.sweep(P, GRID, out=out, **KW2)
    assert snapshot(parts_dir(out)) == before
    # The docstring: "a mismatched or corrupt file is refused with ValueError unless
    # overwrite=True".
    res = jd.sweep(P, GRID, out=out, overwrite=True, **KW2)
    assert_results_equal(res, chunked2_ref, exact=True)


# --------------------------------------------------------------------------------------
# Failed points
# --------------------------------------------------------------------------------------


def _check_failed_points(res, failed):
    assert np.all(res.result[failed] == 1), res.result  # MAX_STEPS
    assert np.all(res.regime_code[failed] == -1)
    for k, v in res.metrics.items():
        assert np.all(np.isnan(v[failed])), k
    for k, v in res.flags.items():
        assert not np.any(v[failed]), k
    for k, v in res.peaks.items():
        assert np.all(np.isnan(v[failed])), k
        assert np.all(np.isnan(res.troughs[k][failed])), k
    assert "failed" in res.summary()


def _partly_failed(ref, engine):
    """GRID with `max_steps` between the step counts of its points: some fail."""
    s = np.sort(ref.num_steps.ravel())
    limit = int((s[3] + s[4]) // 2)
    res = jd.sweep(P, GRID, chunk_size=6, max_steps=limit, engine=engine, **KW)
    return res, limit, ref.num_steps > limit


@pytest.fixture(scope="module")
def partly_failed(reset_refill):
    return _partly_failed(reset_refill, "refill")


@pytest.fixture(scope="module")
def partly_failed_vmap(reset_vmap):
    return _partly_failed(reset_vmap, "vmap")


@pytest.mark.parametrize("engine", ["refill", "vmap"])
def test_failed_points_reported_others_unaffected(request, engine):
    res, limit, failed = request.getfixturevalue("partly_failed" if engine == "refill" else "partly_failed_vmap")
    reset_ref = request.getfixturevalue("reset_refill" if engine == "refill" else "reset_vmap")
    assert res.meta["config"]["engine"] == engine
    assert 0 < failed.sum() < failed.size
    np.testing.assert_array_equal(res.failed, failed)
    _check_failed_points(res, failed)
    ok = ~failed
    assert np.all(res.result[ok] == 0)
    for k, v in result_arrays(res).items():
        if k.startswith("coords."):
            continue
        # The same compiled lanes: identical, bit for bit.
        np.testing.assert_array_equal(v[ok], result_arrays(reset_ref)[k][ok], err_msg=k)
    assert np.all(res.num_steps[failed] == limit)


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["refill", "vmap"])
def test_tiny_max_steps_fails_every_point(engine):
    res = jd.sweep(P, GRID, chunk_size=6, max_steps=10, engine=engine, **KW)
    _check_failed_points(res, np.ones((3, 2), bool))
    np.testing.assert_array_equal(res.regime_code, -np.ones((3, 2), int))


def test_invalid_combination_is_reported_not_raised():
    # Each grid value is valid on its own (against the base point), but two combinations
    # are not: the collars wider than the well (d_co_out >= d_well) and the eccentricity
    # e_o = 12.7 mm outside the clearance (d_well - d_co_out)/2 = 12.5 mm. Those points are
    # reported INVALID_PARAMS (code 4), not raised, and the others stand.
    grid = {"d_well": np.array([0.3810, 0.30, 0.27]), "d_co_out": np.array([0.2286, 0.275])}
    res = jd.sweep(P, grid, chunk_size=6, **KW)
    bad = np.zeros((3, 2), bool)
    bad[1, 1] = bad[2, 1] = True
    assert np.all(res.result[bad] == 4), res.result
    assert np.all(res.result[~bad] == 0), res.result
    assert np.all(res.regime_code[bad] == -1)
    assert all(np.all(np.isnan(v[bad])) for v in res.metrics.values())
    # The invalid points are frozen, not integrated with substitute values: few steps.
    assert res.num_steps[bad].max() < 0.5 * res.num_steps[~bad].min(), res.num_steps
    tr, reg = single(P.replace(d_well=0.30, d_co_out=0.2286))
    # It bounces, and the default engine is the refill one: solver-accuracy comparison.
    assert_point_close(res, (1, 0), tr, reg, rtol=1e-4, steps_frac=0.25, what="valid neighbour of an invalid point")


# --------------------------------------------------------------------------------------
# Arguments
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "grid, kwargs, match",
    [
        ({"not_a_field": [1.0, 2.0]}, {}, "not_a_field"),
        ({"lateral_stiffness": [1.0]}, {}, "lateral_stiffness"),
        ({"rpm": [[30.0, 40.0], [50.0, 60.0]]}, {}, r"grid\['rpm'\].*1-D"),
        ({"rpm": []}, {}, r"grid\['rpm'\].*1-D"),
        ({"rpm": 30.0}, {}, r"grid\['rpm'\].*1-D"),
        ({"rpm": [30.0, -1.0]}, {}, r"grid\['rpm'\].*invalid value"),
        ({"rpm": [30.0, np.nan]}, {}, r"grid\['rpm'\].*invalid value"),
        ({"n_b": [0.5]}, {}, r"grid\['n_b'\].*invalid value"),
        ({}, {}, "grid"),
        ({"rpm": [30.0]}, {"mode": "bogus"}, "mode"),
        ({"rpm": [30.0], "wob": [40e3]}, {"mode": "continue"}, "axis"),
        ({"rpm": [30.0], "wob": [40e3]}, {"mode": "continue", "axis": "l_dp"}, "axis"),
        ({"rpm": [30.0]}, {"t_transient": 8.0}, "t_transient"),
        ({"rpm": [30.0]}, {"t_transient": 9.0}, "t_transient"),
        ({"rpm": [30.0]}, {"t_transient": -1.0}, "t_transient"),
        ({"rpm": [30.0]}, {"t1": 0.0, "t_transient": 0.0}, "t1"),
        ({"rpm": [30.0]}, {"chunk_size": 0}, "chunk_size"),
        ({"rpm": [30.0]}, {"order": "random"}, "order"),
        ({"rpm": [30.0]}, {"save_dt": 0.0}, "save_dt"),
        ({"rpm": [30.0]}, {"solver": "euler_magic"}, "solver"),
        ({"rpm": [30.0]}, {"engine": "bogus"}, "engine"),
        ({"rpm": [30.0]}, {"lanes": 0}, "lanes"),
    ],
)
def test_invalid_arguments(monkeypatch, grid, kwargs, match):
    _forbid_compute(monkeypatch)
    kw = dict(KW)
    kw.update(kwargs)
    with pytest.raises(ValueError, match=match):
        jd.sweep(P, grid, **kw)


def test_p_must_be_drillstring():
    with pytest.raises(TypeError):
        jd.sweep({"rpm": 30.0}, {"rpm": [30.0]}, **KW)


# --------------------------------------------------------------------------------------
# save / load
# --------------------------------------------------------------------------------------


def _round_trip(res, path, base=P):
    res.save(path)
    loaded = jd.SweepResult.load(path)
    assert_results_equal(loaded, res, exact=True)
    # Key order of every group too (plots and summaries iterate these dicts).
    for group in ("coords", "flags", "metrics", "peaks", "peak_counts", "troughs", "trough_counts"):
        assert list(getattr(loaded, group)) == list(getattr(res, group)), group
    expected_meta = json.loads(json.dumps(res.meta))
    assert {k: v for k, v in loaded.meta.items() if k not in ("dims", "format_version")} == expected_meta
    assert loaded.meta["dims"] == list(res.dims)
    assert loaded.meta["version"] == jd.__version__
    assert loaded.meta["params"] == base.to_dict()
    return loaded


def test_save_load_round_trip(tmp_path, reset_ref):
    loaded = _round_trip(reset_ref, tmp_path / "rt.npz")
    assert loaded.summary() == reset_ref.summary()
    np.testing.assert_array_equal(loaded.regime_code, reset_ref.regime_code)


def test_save_load_round_trip_with_failures(tmp_path, partly_failed):
    res, _, failed = partly_failed
    loaded = _round_trip(res, tmp_path / "failed.npz")
    np.testing.assert_array_equal(loaded.failed, failed)
    np.testing.assert_array_equal(loaded.regime_code, res.regime_code)


def test_save_load_round_trip_continue(tmp_path, down_sweep):
    loaded = _round_trip(down_sweep, tmp_path / "down.npz", base=P_PATH)
    assert loaded.meta["mode"] == "continue" and loaded.meta["reverse"] is True


# --------------------------------------------------------------------------------------
# Compilation
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("engine", ["refill", "vmap"])
def test_second_sweep_with_other_values_does_not_retrace(request, engine):
    ref = request.getfixturevalue("reset_refill" if engine == "refill" else "reset_vmap")
    jd.sweep(P, GRID, chunk_size=6, engine=engine, **KW)  # compiled (by the fixture already)
    n = chunk_mod.TRACE_COUNT["chunk"]
    assert n > 0
    other = {"rpm": np.array([35.0, 50.0, 55.0]), "wob": np.array([45e3, 55e3])}
    res = jd.sweep(P, other, chunk_size=6, engine=engine, **KW)
    assert chunk_mod.TRACE_COUNT["chunk"] == n
    # Other fields and another base point: same chunk shape and configuration.
    jd.sweep(P.replace(c_a=4500.0), {"l_dp": np.array([4000.0, 4500.0, 5000.0]), "rpm": np.array([40.0, 50.0])},
             chunk_size=6, engine=engine, **KW)
    assert chunk_mod.TRACE_COUNT["chunk"] == n
    assert not np.array_equal(res.metrics["mean_torque"], ref.metrics["mean_torque"])


def test_second_continue_sweep_does_not_retrace(up_sweep):
    jd.sweep(P_PATH, RPM_PATH, mode="continue", axis="rpm", **KW)
    n = chunk_mod.TRACE_COUNT["chunk"]
    jd.sweep(P, {"rpm": np.array([25.0, 35.0, 55.0])}, mode="continue", axis="rpm", **KW)
    jd.sweep(P, {"rpm": np.array([25.0, 35.0, 55.0])}, mode="continue", axis="rpm", reverse=True, **KW)
    assert chunk_mod.TRACE_COUNT["chunk"] == n


def test_default_lanes_half_a_device_share_within_8_to_64():
    from jaxdrill.sweeps import default_lanes

    assert default_lanes(64, 2) == 16  # 32 points per device: 16 lanes refill
    assert default_lanes(1024, 2) == 64
    assert default_lanes(6, 1) == 8 and default_lanes(1, 4) == 8
    assert default_lanes(100, 1) == 32


def test_implausible_points_are_warned_once_and_flagged_in_the_record(chunked2_ref):
    """A grid value outside its plausible range (issue 20): one `PlausibilityWarning` for
    the sweep, and the record's `implausible` bitmask names the field at that point only
    (the chunk configuration of `chunked2_ref`: nothing new to compile)."""
    import warnings

    from jaxdrill.model import implausible_fields

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = jd.sweep(P, {"rpm": np.array([60.0, 350.0]), "wob": np.array([50e3])}, **KW2)
    plaus = [w for w in caught if issubclass(w.category, jd.PlausibilityWarning)]
    assert len(plaus) == 1 and "rpm = 350 rev/min" in str(plaus[0].message), [str(w.message) for w in caught]
    bits = res.metrics["implausible"][:, 0]
    assert implausible_fields(bits[0]) == [] and implausible_fields(bits[1]) == ["rpm"]
    assert "outside the plausible range (rpm): 1 points" in res.summary()
    assert np.all(np.asarray(chunked2_ref.metrics["implausible"]) == 0)
