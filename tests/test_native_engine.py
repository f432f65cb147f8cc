"""The native CPU sweep engine (`engine="native"`, `jaxdrill/sweeps/native/`): the compiled
Tsit5 kernel against `jd.simulate` + `jd.classify` (diffrax) and against the pure-JAX refill
engine, on bouncing points, wall-contact starts and smooth contact; its failure codes
(max_steps, non-finite lanes), its lane counts (`lanes=`: one library each), no retrace
on a new tolerance, and its own transcendentals against numpy with stated ulp bounds.
Its constants against the Python side, the build cache and the engine choice without a
kernel are in tests/test_engine_choice.py (they need no compiler).

Tolerances. The kernel follows diffrax's Tsit5 step sequence, but its sin/cos/atan are its
own (<= 1-2 ulp) and XLA's differ from them by an ulp: at the switching contact of a
bouncing point such an ulp can flip one accept/reject decision, after which the two runs
agree to the solver's tolerance only (docs of tests/test_sweep.py). So: result codes and
flags exact; metrics to `REL` relative; time fractions to two save samples; step counts
within a few % (bounds and measured values at `REL`); where no contact switches (the
`SMOOTH_GRID` run), to 1e-8 (the solver's rtol; 3e-9 measured).

Skipped, with the reason, where the kernel cannot be built (no g++, not Linux).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill.analysis import FLAG_NAMES
from jaxdrill.solve import EXACT, RESULTS
from jaxdrill.solve.integrate import build_field, start_state
from jaxdrill.sweeps import chunk as chunk_mod
from jaxdrill.sweeps.config import ChunkConfig
from jaxdrill.sweeps.engines import choose_engine
from jaxdrill.sweeps.native import available, build, engine, models
from jaxdrill.sweeps.plan import batched_params
from jaxdrill.sweeps.refill import refill_solve

OK, WHY = available()
pytestmark = pytest.mark.skipif(not OK, reason=f"native kernel not available: {WHY}")

P = jd.presets["bounce_whirl"].replace(start="steady")  # bouncing, on-centre (tolerances measured there)
T1, TT, SAVE_DT = 8.0, 4.0, 0.01
N_SAVE = round((T1 - TT) / SAVE_DT) + 1
KW = {"t1": T1, "t_transient": TT, "progress": False}
GRID_BOUNCE = {"rpm": np.array([30.0, 45.0, 60.0]), "wob": np.array([40e3, 60e3])}
N_PEAKS = 32
# Bouncing points, t1 = 8 s (see the module docstring): metrics to REL relative (worst
# measured 3.8e-6, stick-slip severity; the refill engine's own worst is 2.5e-6), min z to
# MIN_Z_ABS (after two impacts), step counts to STEPS_FRAC (4%
# measured with AVX2's 4 lanes, 6.6% with AVX-512's 8 on 2026-12-21: the step sequence of a
# bouncing run turns on error estimates near 1, which last-bit differences of the
# transcendentals move, while the records above agree to REL).
REL = 1e-5
# m; 1.06e-7 measured since the kernel is compiled with -ffp-contract=off (no fused a*b+c:
# g++ and clang++ then give the same bits; before, g++ fused, and measured 5e-8)
MIN_Z_ABS = 2e-7
# Peaks and troughs (samples of the window at its local extrema): the same counts, values
# to EXTREMA_REL of the largest of them (worst measured 3.5e-5, troughs of z after the
# impacts, and 3.0e-5 for its peaks; with smooth contact 3e-8 for both).
EXTREMA_REL = 1e-4
STEPS_FRAC = 0.10


def _points(base, grid):
    idx = np.arange(int(np.prod([len(v) for v in grid.values()])))
    return batched_params(base, grid, idx)


def _n_save(t1, tt):
    return round((t1 - tt) / SAVE_DT) + 1


def _engine_run(which, pb, y0=None, settings=EXACT, max_steps=100_000, t1=T1, tt=TT):
    """Records of the points `pb` (batched DrillString) through one engine, from `y0`
    ((N, 9); None: the default start), to `t1` with the window from `tt` (s), within
    `max_steps` steps per point."""
    import equinox as eqx

    cfg = ChunkConfig(t1=t1, t_transient=tt, save_dt=SAVE_DT, stick_tol=0.05, n_peaks=N_PEAKS,
                      lanes=None if which == "native" else 4)
    dyn, static = eqx.partition(settings.replace(max_steps=max_steps), eqx.is_array)

    @jax.jit
    def run(pb, y0, dyn):
        s = eqx.combine(dyn, static)
        fields = jax.vmap(lambda q: build_field(q, None, s))(pb)
        y = jax.vmap(lambda f: start_state(f, None))(fields) if y0 is None else y0
        return (engine.native_solve if which == "native" else refill_solve)(fields, y, s, cfg)

    rec, executed = run(pb, None if y0 is None else jnp.asarray(y0), dyn)
    return jax.tree_util.tree_map(np.asarray, rec), int(executed)


def _singles(base, grid, y0=None, settings=EXACT, t1=T1, tt=TT):
    """`jd.simulate` + `jd.classify` of every point (the diffrax oracle)."""
    ts = np.linspace(tt, t1, _n_save(t1, tt))
    out = []
    names = list(grid)
    for vals in np.stack(np.meshgrid(*grid.values(), indexing="ij"), -1).reshape(-1, len(grid)):
        q = base.replace(**{k: float(v) for k, v in zip(names, vals)})
        i = len(out)
        tr = jd.simulate(q, t1=t1, ts=ts, y0=None if y0 is None else y0[i], settings=settings)
        out.append((tr, jd.classify(tr, q, t_transient=tt, n_peaks=N_PEAKS)))
    return out


def _assert_close(rec, i, tr, reg, rel=REL, steps_frac=STEPS_FRAC, what="", min_z_abs=MIN_Z_ABS, extrema_rel=EXTREMA_REL):
    """Point i of the records `rec` against one single run, at solver accuracy."""
    where = f"{what} point {i}"
    n_save = len(np.asarray(tr.t))
    assert int(rec.result[i]) == int(np.asarray(tr.result)) == RESULTS.SUCCESS, where
    for k in FLAG_NAMES:
        assert bool(getattr(rec, k)[i]) == bool(getattr(reg, k)), f"{where}: flag {k}"
    for k, v in reg.metrics.items():
        a, b = float(rec.metrics[k][i]), float(np.asarray(v))
        if k.endswith("fraction"):
            assert abs(a - b) <= 2.0 / n_save + 1e-15, (where, k, a, b)
        elif k == "min_z":
            assert abs(a - b) <= min_z_abs, (where, k, a, b)
        else:
            assert abs(a - b) <= rel * abs(b) + 1e-15, (where, k, a, b)
    n_ref = int(np.asarray(tr.stats["num_steps"]))
    assert abs(int(rec.num_steps[i]) - n_ref) <= steps_frac * n_ref, (where, int(rec.num_steps[i]), n_ref)
    _assert_extrema_close(rec, i, reg, extrema_rel, where)


def _assert_extrema_close(rec, i, reg, rel, where):
    """Peaks and troughs of point i: the same counts, values to `rel` of the largest
    magnitude among them."""
    for group in ("peaks", "troughs"):
        for k, v in getattr(reg, group).items():
            want, got = np.asarray(v), np.asarray(getattr(rec, group)[k][i])
            n = int(np.asarray(getattr(reg, group[:-1] + "_counts")[k]))
            assert int(getattr(rec, group[:-1] + "_counts")[k][i]) == n, (where, group, k)
            fin = np.isfinite(want)
            np.testing.assert_array_equal(np.isfinite(got), fin, err_msg=f"{where}: {group} {k}")
            scale = float(np.max(np.abs(want[fin]), initial=0.0))
            np.testing.assert_allclose(got[fin], want[fin], rtol=0, atol=rel * scale + 1e-300,
                                       err_msg=f"{where}: {group} {k}")


# --------------------------------------------------------------------------------------
# Agreement with diffrax and with the refill engine
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def bounce_native():
    res = jd.sweep(P, GRID_BOUNCE, engine="native", **KW)
    assert res.meta["config"]["engine"] == "native"
    assert not np.any(res.failed), res.summary()
    return res


def test_bouncing_grid_matches_simulate(bounce_native):
    rec, _ = _engine_run("native", _points(P, GRID_BOUNCE))
    assert np.any(rec.bit_bounce) and np.all(rec.result == 0)
    # the sweep (driver, shard_map, chunking) gives the engine's records
    np.testing.assert_array_equal(np.asarray(bounce_native.num_steps).ravel(), rec.num_steps)
    np.testing.assert_array_equal(np.asarray(bounce_native.metrics["mean_phi_dot"]).ravel(),
                                  rec.metrics["mean_phi_dot"])
    for i, (tr, reg) in enumerate(_singles(P, GRID_BOUNCE)):
        _assert_close(rec, i, tr, reg, what="bounce")


def test_bouncing_grid_matches_refill(bounce_native):
    ref = jd.sweep(P, GRID_BOUNCE, engine="refill", **KW)
    for k in FLAG_NAMES:
        np.testing.assert_array_equal(bounce_native.flags[k], ref.flags[k], err_msg=k)
    for k, v in ref.metrics.items():
        a, b = np.asarray(bounce_native.metrics[k]), np.asarray(v)
        tol = 2.0 / N_SAVE if k.endswith("fraction") else (2 * MIN_Z_ABS if k == "min_z" else 2 * REL * np.abs(b))
        assert np.all(np.abs(a - b) <= tol + 1e-15), (k, a, b)
    rec = ref.record
    for i in range(int(np.prod(ref.shape))):
        one = jax.tree_util.tree_map(lambda a, i=i: np.asarray(a).reshape((-1,) + np.shape(a)[2:])[i], rec)
        nat = jax.tree_util.tree_map(lambda a: np.asarray(a).reshape((-1,) + np.shape(a)[2:]), bounce_native.record)
        _assert_extrema_close(nat, i, one, 2 * EXTREMA_REL, f"native vs refill point {i}")


def _wall_starts():
    """Starts with the collars pressed on the wall (docs/model.md section 5a's wall case:
    x0 = 0.078 m > c_w = 0.0762 m, ẏ0 = 0.2 m/s) at two operating points."""
    grid = {"rpm": np.array([30.0, 60.0]), "wob": np.array([44.763e3])}
    base = jd.presets["normal"].replace(lateral_stiffness="consistent")
    y0 = []
    for rpm in grid["rpm"]:
        y = np.array(jd.initial_state(base.replace(rpm=float(rpm))))
        y[:4] = (0.078, 0.0, 0.0, 0.2)
        y0.append(y)
    return base, grid, np.stack(y0)


def test_wall_contact_matches_simulate_and_refill():
    base, grid, y0 = _wall_starts()
    pb = _points(base, grid)
    kw = {"t1": 3.0, "tt": 0.0}  # the window holds the time at the wall
    rec, _ = _engine_run("native", pb, y0=y0, **kw)
    ref, _ = _engine_run("refill", pb, y0=y0, **kw)
    assert np.all(rec.whirl) and np.all(rec.metrics["wall_contact_fraction"] > 0.1)
    for i, (tr, reg) in enumerate(_singles(base, grid, y0=y0, **kw)):
        assert float(np.max(np.asarray(tr.F_cr))) > 1e3  # the wall pushes in this run
        _assert_close(rec, i, tr, reg, what="wall")
    for k in FLAG_NAMES:
        np.testing.assert_array_equal(getattr(rec, k), getattr(ref, k), err_msg=k)


SMOOTH_GRID = {"rpm": np.array([60.0, 80.0]), "wob": np.array([50e3])}  # the bit stays on the rock


def test_smooth_contact_matches_simulate():
    s = EXACT.replace(contact="smooth", delta=2e-4)
    rec, _ = _engine_run("native", _points(P, SMOOTH_GRID), settings=s)
    for i, (tr, reg) in enumerate(_singles(P, SMOOTH_GRID, settings=s)):
        _assert_close(rec, i, tr, reg, rel=1e-8, steps_frac=0.01, what="smooth", min_z_abs=1e-10, extrema_rel=1e-7)
    # the smooth law is in use: its force differs from the exact one's run
    ex, _ = _engine_run("native", _points(P, SMOOTH_GRID))
    assert np.all(np.abs(ex.metrics["mean_torque"] - rec.metrics["mean_torque"]) > 1e-6 * ex.metrics["mean_torque"])


# --------------------------------------------------------------------------------------
# Failures, lane independence, efficiency
# --------------------------------------------------------------------------------------


def test_max_steps_code_per_point():
    pb = _points(P, GRID_BOUNCE)
    full, _ = _engine_run("native", pb)
    limit = int(np.sort(full.num_steps)[2]) + 1  # some points finish within it, others do not
    rec, _ = _engine_run("native", pb, max_steps=limit)
    over = full.num_steps > limit
    assert over.any() and (~over).any()
    np.testing.assert_array_equal(rec.result[over], RESULTS.MAX_STEPS)
    np.testing.assert_array_equal(rec.num_steps[over], limit)
    assert np.all(np.isnan(rec.metrics["mean_phi_dot"][over])) and not np.any(rec.bit_bounce[over])
    # the others are untouched, bit for bit
    np.testing.assert_array_equal(rec.result[~over], RESULTS.SUCCESS)
    np.testing.assert_array_equal(rec.metrics["mean_phi_dot"][~over], full.metrics["mean_phi_dot"][~over])


def test_nonfinite_lane_reported_others_unchanged():
    pb = _points(P, GRID_BOUNCE)
    y0 = np.asarray(jax.vmap(lambda q: jd.initial_state(q))(pb))
    bad = y0.copy()
    bad[2, 7] = np.nan  # φ̇ of point 2 is NaN: its first step is not finite
    good, _ = _engine_run("native", pb, y0=y0)
    rec, _ = _engine_run("native", pb, y0=bad)
    assert int(rec.result[2]) == RESULTS.NONFINITE
    assert np.isnan(rec.metrics["mean_phi_dot"][2])
    others = np.arange(6) != 2
    np.testing.assert_array_equal(rec.result[others], RESULTS.SUCCESS)
    # lanes are independent: the other points give the same bits in whatever lane they ran
    for k in ("mean_phi_dot", "max_r", "off_rock_fraction"):
        np.testing.assert_array_equal(rec.metrics[k][others], good.metrics[k][others], err_msg=k)
    np.testing.assert_array_equal(rec.y_final[others], good.y_final[others])


@pytest.mark.slow  # builds a second kernel (g++ -O3 of kernel.cc, 30-60 s on 2 cores)
def test_lanes_choose_the_kernel_that_runs():
    # The kernel's lane count changes nothing in a point's record (lanes are independent:
    # the same bits in any lane), only the idle lanes: 3 points fill 3 of 8 lanes (AVX-512;
    # 3 of 4 with AVX2), 3 of 16.
    grid = {"rpm": np.array([40.0, 55.0, 70.0])}
    kw = dict(t1=1.0, t_transient=0.5, progress=False, engine="native", devices=jax.devices()[:1])
    default = jd.sweep(P, grid, **kw)
    wide = jd.sweep(P, grid, lanes=16, **kw)
    assert default.meta["config"]["lanes"] == build.kernel_lanes() and wide.meta["config"]["lanes"] == 16
    m = models.default_model()
    assert build.target_name("jaxdrill_tsit5", 16, m) != build.target_name("jaxdrill_tsit5", 8, m)
    for k in ("mean_phi_dot", "max_r", "min_z"):
        np.testing.assert_array_equal(wide.metrics[k], default.metrics[k], err_msg=k)
    np.testing.assert_array_equal(wide.num_steps, default.num_steps)
    # 3 points in one group: lane-steps executed = the longest point's steps x the lanes
    steps = int(np.max(default.num_steps))
    assert wide.meta["lane_efficiency"] == pytest.approx(int(np.sum(default.num_steps)) / (16 * steps), rel=0.02)
    assert wide.meta["lane_efficiency"] < default.meta["lane_efficiency"]


def test_native_lanes_outside_the_kernels_are_refused():
    kw = dict(t1=1.0, t_transient=0.5, progress=False, engine="native")
    with pytest.raises(ValueError, match=r"`lanes` of the native engine must be 4, 8, 16 or 32"):
        jd.sweep(P, {"rpm": np.array([40.0, 55.0])}, lanes=12, **kw)


def test_lane_efficiency_is_reported_and_high():
    grid = {"rpm": np.linspace(40.0, 70.0, 8), "wob": np.array([40e3, 60e3])}
    res = jd.sweep(P, grid, engine="native", t1=2.0, t_transient=1.0, progress=False)
    eff = res.meta["lane_efficiency"]
    assert 0.8 < eff <= 1.0, eff


# --------------------------------------------------------------------------------------
# Driver: engine choice, no retrace
# --------------------------------------------------------------------------------------


def test_engine_choice_and_errors():
    assert choose_engine(None, "reset", EXACT).name == "native"
    assert choose_engine(None, "reset", EXACT.replace(solver="dopri5")).name == "refill"
    assert choose_engine(None, "reset", EXACT, platform="gpu").name == "refill"
    with pytest.raises(ValueError, match="engine='native' implements Tsit5"):
        choose_engine("native", "reset", EXACT.replace(solver="dopri5"))
    with pytest.raises(ValueError, match="engine='native' runs on the CPU"):
        choose_engine("native", "reset", EXACT, platform="gpu")
    with pytest.raises(ValueError, match="engine='native' runs reset-mode"):
        jd.sweep(P, {"rpm": GRID_BOUNCE["rpm"]}, mode="continue", engine="native", **KW)


def test_new_tolerance_does_not_retrace():
    grid = {"rpm": np.array([60.0, 80.0]), "wob": np.array([50e3])}
    kw = {"t1": 1.0, "t_transient": 0.5, "progress": False, "engine": "native"}
    jd.sweep(P, grid, rtol=1e-6, atol=1e-8, **kw)
    n = chunk_mod.TRACE_COUNT["chunk"]
    a = jd.sweep(P, grid, rtol=1e-7, atol=1e-9, **kw)
    b = jd.sweep(P, grid, rtol=1e-9, atol=1e-11, delta=3e-4, **kw)
    assert chunk_mod.TRACE_COUNT["chunk"] == n
    assert np.all(b.num_steps > a.num_steps)  # ... and the new tolerance was used
    assert a.meta["config"]["engine"] == "native" and b.meta["config"]["rtol"] == 1e-9


# --------------------------------------------------------------------------------------
# Kernel internals: transcendentals
# --------------------------------------------------------------------------------------

def _ulp(got, ref):
    return float(np.max(np.abs(got - ref) / np.spacing(np.abs(ref))))


def test_transcendentals_against_numpy():
    """The kernel's own sin, cos (<= 1 ulp) and atan (<= 2 ulp), measured against numpy on
    the model's ranges and beyond: φ and n_b φ up to 1e6 rad (a 200 s run reaches ~3e3 rad),
    the doubles nearest k π/2 (the hardest reductions), atan over 1e-8 .. 1e8."""
    rng = np.random.default_rng(0)
    k = np.arange(1.0, 200_000.0)
    x = np.concatenate([rng.uniform(-1e6, 1e6, 200_000), rng.uniform(-10.0, 10.0, 100_000), k * (np.pi / 2),
                        np.nextafter(k * (np.pi / 2), 0.0), [0.0, -0.0, 1e-300]])
    out = engine.vmath(x)
    assert _ulp(out["sin"][x != 0], np.sin(x[x != 0])) <= 1.0
    assert _ulp(out["cos"], np.cos(x)) <= 1.0
    v = rng.standard_normal(300_000) * 10.0 ** rng.integers(-8, 9, 300_000)
    out = engine.vmath(np.concatenate([v, [0.0, 1.0, -1.0, 8.0, 1.6]]))
    assert _ulp(out["atan"][:-5], np.arctan(v)) <= 2.0
    np.testing.assert_allclose(out["atan"][-5:], np.arctan([0.0, 1.0, -1.0, 8.0, 1.6]), rtol=5e-16)
    special = engine.vmath(np.array([np.inf, -np.inf, np.nan]))
    assert np.all(np.isnan(special["sin"])) and np.all(np.isnan(special["cos"]))
    np.testing.assert_array_equal(special["atan"][:2], [np.pi / 2, -np.pi / 2])
    # libmvec's exp and log1p (smooth contact only), measured here: <= 3 and 2 ulp
    x = rng.uniform(-700.0, 700.0, 100_000)
    assert _ulp(engine.vmath(x)["exp"], np.exp(x)) <= 4.0
    x = np.exp(rng.uniform(-40.0, 40.0, 100_000)) - 0.5
    assert _ulp(engine.vmath(x)["log1p"], np.log1p(x)) <= 4.0


def test_own_exp_and_log1p_against_numpy():
    """vmath.h's own vector exp (<= 1 ulp measured, bound 1) and log1p (<= 3 ulp measured,
    bound 3), what the kernel uses where there is no libmvec (`JAXDRILL_NATIVE_MATH=own`,
    other C libraries, other CPUs): over exp's normal range, the smooth contact's arguments
    (exp(-|x|) of x up to 1e3, log1p of (0, 1]) and log1p's whole domain; special values."""
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.uniform(-708.0, 709.0, 100_000), rng.uniform(-1.0, 1.0, 50_000),
                        -np.abs(rng.standard_normal(50_000)) * 10.0 ** rng.integers(-8, 3, 50_000)])
    assert _ulp(engine.vmath(x)["exp_own"], np.exp(x)) <= 1.0
    v = np.concatenate([np.exp(rng.uniform(-40.0, 40.0, 50_000)) - 0.5, rng.uniform(-0.999, 1.0, 50_000),
                        rng.standard_normal(50_000) * 10.0 ** rng.integers(-20, 0, 50_000)])
    assert _ulp(engine.vmath(v)["log1p_own"], np.log1p(v)) <= 3.0
    special = np.array([np.inf, -np.inf, np.nan, 0.0, 800.0, -800.0])
    np.testing.assert_array_equal(engine.vmath(special)["exp_own"], np.exp(special))
    special = np.array([np.inf, -1.0, -2.0, np.nan, 0.0, 1e-300])
    with np.errstate(invalid="ignore", divide="ignore"):
        np.testing.assert_array_equal(engine.vmath(special)["log1p_own"], np.log1p(special))


_BUILD_CHECK = """
import json, sys, warnings
import numpy as np
import jaxdrill as jd
from jaxdrill.sweeps.native import build
warnings.simplefilter("ignore")
ok, info = build.available()
p = jd.presets["bounce_whirl"].replace(start="steady")
s = jd.SolveSettings(contact="smooth", delta=1e-4)
res = jd.sweep(p, {"rpm": np.array([60.0, 80.0]), "wob": np.array([50e3])}, t1=4.0, t_transient=2.0,
               progress=False, engine="native", settings=s)
print(json.dumps({"info": info, "mean_phi_dot": np.asarray(res.metrics["mean_phi_dot"]).ravel().tolist(),
                  "max_r": np.asarray(res.metrics["max_r"]).ravel().tolist()}))
"""


def _build_elsewhere(tmp_path, **env):
    import json
    import os
    import subprocess
    import sys

    full = dict(os.environ, JAXDRILL_CACHE=str(tmp_path / "cache"), **env)
    r = subprocess.run([sys.executable, "-c", _BUILD_CHECK], env=full, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.slow
@pytest.mark.parametrize("compiler,math,march", [("g++", "own", "native"), ("clang++", "libmvec", "native"),
                                                 ("clang++", "own", "native"), ("g++", "own", "x86-64")])
def test_kernel_builds_with_other_compilers_and_its_own_math(tmp_path, compiler, math, march):
    """The kernel (with its generated model) built by clang++ and g++, with glibc's libmvec or
    vmath.h's own exp/log1p (smooth contact uses them), and for plain x86-64 (no AVX: the
    generic lane type and scalar loops other CPUs get), gives the same records as this
    process's kernel to the solver's tolerance (no contact switch: 1e-8)."""
    import shutil

    if shutil.which(compiler) is None:
        pytest.skip(f"{compiler} is not installed")
    got = _build_elsewhere(tmp_path, CXX=compiler, JAXDRILL_NATIVE_MATH=math, JAXDRILL_NATIVE_MARCH=march)
    assert f"math={math}" in got["info"]
    assert ("isa=scalar" in got["info"]) == (march == "x86-64")
    ref = _build_elsewhere(tmp_path / "here")
    for k in ("mean_phi_dot", "max_r"):
        np.testing.assert_allclose(got[k], ref[k], rtol=1e-8, err_msg=k)


def test_scheduled_inputs_follow_simulate():
    """Time-varying inputs through the generated kernel: a `Schedule` (rpm 60 -> 80 ramped over
    2 s from t = 1 s, W_ob 50 -> 60 kN) traced into the model; records against `jd.simulate`
    with the schedule, for points that stay on the rock (no contact switch). The kernel does
    not clip its steps at the ramps' kinks as diffrax does (the inputs are C¹ there), so the
    step sequences differ and the records agree to the solver's tolerance (1e-6 measured
    bound, the steps to 10 %)."""
    import equinox as eqx

    sched = jd.Schedule(rpm=[60.0, 80.0], wob=[50e3, 60e3], t_switch=[1.0], ramp=[2.0])
    grid = {"c_a": np.array([1e4, 3e4])}  # the schedule sets rpm and W_ob; the points differ in damping
    pb = batched_params(P, grid, np.arange(2))
    n_save = _n_save(T1, TT)
    dyn, static = eqx.partition(EXACT, eqx.is_array)

    @jax.jit
    def run(pb, dyn):
        s = eqx.combine(dyn, static)
        sb = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (2,) + jnp.shape(a)), sched)
        fields = jax.vmap(lambda q, sc: build_field(q, sc, s))(pb, sb)
        y = jax.vmap(lambda f: start_state(f, None))(fields)
        return engine.native_solve(fields, y, s, ChunkConfig(t1=T1, t_transient=TT, save_dt=SAVE_DT, stick_tol=0.05,
                                                             n_peaks=N_PEAKS))

    rec, _ = run(pb, dyn)
    assert models.lane_model(jax.vmap(lambda q: build_field(q, sched, EXACT))(pb), 9).primitives.get("reduce_sum")
    ts = np.linspace(TT, T1, n_save)
    for i, c_a in enumerate(grid["c_a"]):
        q = P.replace(c_a=float(c_a))
        tr = jd.simulate(q, schedule=sched, t1=T1, ts=ts)
        reg = jd.classify(tr, q, t_transient=TT, n_peaks=N_PEAKS)
        assert float(reg.metrics["off_rock_fraction"]) == 0.0  # no contact switch
        _assert_close(rec, i, tr, reg, rel=1e-6, what="scheduled", extrema_rel=1e-5)
