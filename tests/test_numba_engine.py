"""The hand-written numba competitor of `benchmarks/engines.py` (benchmarks/numba_engine.py)
solves the same model as jaxdrill: against SciPy's DOP853 at tight tolerances (the
standard of docs/model.md section 5a: |Δ| ≤ 1e-6 |ref| + 1e-10, SI units) and against
`jd.sweep` on a tiny grid. Skipped without numba (`pip install -e '.[bench]'`)."""

import pathlib
import sys

import numpy as np
import pytest

numba = pytest.importorskip("numba")

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))
import numba_engine as ne  # noqa: E402
import reference_model as rm  # noqa: E402

import jaxdrill as jd  # noqa: E402

RTOL, ATOL = 1e-10, 1e-12  # numba's tolerances in the checks
T1, TT = 5.0, 2.5  # short, non-chaotic runs; window t >= 2.5 s every 0.01 s
REL, ABS = 1e-6, 1e-10  # docs/model.md section 5a's pass rule for states
STATE_KEYS = ("x", "y", "xd", "yd", "z", "zd", "phi", "phid", "phi_rt")

# name -> (preset, overrides); "bounce" leaves the rock within the first second.
POINTS = {
    "normal": ("normal", {}),
    "on_rock_60rpm_50kN": ("bounce_whirl", {"rpm": 60.0, "wob": 50e3}),
    "bounce": ("bounce_whirl", {}),
}


def reference_summaries(q, ts, sol):
    """classify_window's metrics and flags (jaxdrill/analysis/regime.py) from the DOP853
    samples, in numpy: an independent path to the numba engine's on-the-fly sums."""
    d = rm.derived(q)
    Y = np.stack([sol[k] for k in STATE_KEYS])
    f = rm.forces(Y, q)
    phid, r, thd = sol["phid"], sol["r"], sol["theta_dot"]
    on = f["p_b"] > 0
    contact = r > d["c_w"]
    pmean = phid.mean()
    torque = f["T_ob"].mean()
    area = np.pi * q["d_well"] ** 2 / 4
    thd_c = thd[contact].mean() if contact.any() else 0.0
    m = {
        "off_rock_fraction": np.mean(~on), "min_z": sol["z"].min(), "z_below_so": float(sol["z"].min() < -q["s_o"]),
        "stuck_fraction": np.mean(phid <= ne.STICK_TOL * d["omega"]),
        "stick_slip_severity": (phid.max() - phid.min()) / (2 * pmean),
        "min_phi_dot": phid.min(), "max_phi_dot": phid.max(), "mean_phi_dot": pmean,
        "wall_contact_fraction": contact.mean(), "max_r": r.max(),
        "whirl_ratio": thd_c / d["omega"] if contact.any() else 0.0,
        "mean_rop": d["rop"], "mean_rop_on_rock": d["rop"] * on.mean(), "mean_torque": torque,
        "mse": q["wob"] / area + pmean * torque / (area * d["rop"]),
    }
    flags = {"bit_bounce": m["off_rock_fraction"] > 0, "stick_slip": m["stuck_fraction"] > 0,
             "whirl": bool(contact.any()), "backward_whirl": bool(contact.any()) and thd_c < 0}
    return m, flags


def test_dense_output_and_tableau_are_diffrax_tsit5():
    import diffrax
    import jax.numpy as jnp
    from diffrax._solver.tsit5 import _Tsit5Interpolation  # the formulas the engine re-implements

    rng = np.random.default_rng(0)
    k = rng.normal(size=(7, 3))
    y0 = rng.normal(size=3)
    interp = _Tsit5Interpolation(t0=0.3, t1=0.8, y0=jnp.asarray(y0), y1=None, k=jnp.asarray(k))
    for s in (0.0, 0.1, 0.37, 0.5, 0.99, 1.0):
        ours = y0 + ne.tsit5_dense_weights(s) @ k
        np.testing.assert_allclose(ours, np.asarray(interp.evaluate(0.3 + 0.5 * s)), rtol=1e-13, atol=1e-14)
    tab = diffrax.Tsit5.tableau
    np.testing.assert_array_equal(ne.TABLEAU["b_error"], np.asarray(tab.b_error))
    np.testing.assert_array_equal(ne.TABLEAU["a"][5, :6], np.asarray(tab.a_lower[5]))


_REF = {}


def _reference(name, ts):
    if name not in _REF:
        preset, over = POINTS[name]
        q = rm.preset(preset, **over)
        _REF[name] = q, rm.solve(q, ts, method="DOP853", rtol=1e-12, atol=1e-14)
    return _REF[name]


# (point, numba's rtol, rule). "pointwise": docs/model.md's |Δ| ≤ 1e-6 |ref| + 1e-10 at every
# save time and on the final state. "scale": |Δ| ≤ 1e-6 max|ref| per state over the window
# (the second rule of tests/test_simulate.py): at rtol 1e-10, Tsit5's error after the
# impacts of the bouncing run is ~3e-7 of the signal, which breaks the pointwise rule where
# z crosses zero (by ~6x); at rtol 1e-12 the pointwise rule holds there too.
CHECKS = [("normal", 1e-10, "pointwise"), ("on_rock_60rpm_50kN", 1e-10, "pointwise"),
          ("bounce", 1e-10, "scale"), ("bounce", 1e-12, "pointwise")]


@pytest.mark.parametrize("name, rtol, rule", CHECKS)
def test_numba_matches_dop853(name, rtol, rule):
    preset, over = POINTS[name]
    got = ne.solve_point(rm.preset(preset, **over), T1, TT, rtol=rtol, atol=1e-2 * rtol)
    assert got["result"] == 0
    ts = got["ts"]
    q, sol = _reference(name, ts)
    Y = np.stack([sol[k] for k in STATE_KEYS], axis=1)
    # every saved state (the dense output) and the final state of the integrator
    err, err_final = np.abs(got["ys"] - Y), np.abs(got["y_final"] - Y[-1])
    if rule == "pointwise":
        np.testing.assert_array_less(err, REL * np.abs(Y) + ABS)
        np.testing.assert_array_less(err_final, REL * np.abs(Y[-1]) + ABS)
    else:
        scale = np.max(np.abs(Y), axis=0)
        np.testing.assert_array_less(err, np.broadcast_to(REL * scale, err.shape))
        np.testing.assert_array_less(err_final, REL * scale)

    m_ref, f_ref = reference_summaries(q, ts, sol)
    assert got["flags"] == f_ref
    n = ts.size
    for k, v in m_ref.items():
        if k.endswith("fraction"):  # sample counts: equal unless a sample sits on a switch
            assert abs(got["metrics"][k] - v) <= 1.0 / n + 1e-15, (k, got["metrics"][k], v)
        else:
            assert abs(got["metrics"][k] - v) <= REL * abs(v) + 1e-12, (k, got["metrics"][k], v)


def test_serial_and_prange_loops_agree():
    pts = ne.points_from_grid(rm.preset("bounce_whirl"), {"rpm": [40.0, 60.0], "wob": [40e3, 60e3]})
    a = ne.sweep_numba(pts, 2.0, 1.0, parallel=False)
    b = ne.sweep_numba(pts, 2.0, 1.0, parallel=True, threads=2)
    # the same per-point code on every thread: bitwise identical
    for k in ne.METRIC_NAMES:
        np.testing.assert_array_equal(a["metrics"][k], b["metrics"][k])
    np.testing.assert_array_equal(a["y_final"], b["y_final"])
    np.testing.assert_array_equal(a["num_steps"], b["num_steps"])
    assert np.all(a["result"] == 0)


def test_window_from_t0_and_failed_points():
    q = rm.preset("normal")
    got = ne.solve_point(q, 0.5, 0.0)  # the window starts at t = 0: the first sample is y0
    np.testing.assert_array_equal(got["ys"][0], rm.initial_state(q))
    bad = ne.solve_point(q, 0.5, 0.25, max_steps=10)  # a run that stops early fails whole
    assert bad["result"] == 1 and bad["num_steps"] == 10
    assert all(np.isnan(v) for v in bad["metrics"].values()) and not any(bad["flags"].values())


def test_numba_matches_jd_sweep():
    """A 3×2 grid, two of whose points bounce. At rtol 1e-10: non-bouncing points have the
    same flags, metrics and final states to docs/model.md's rule (in fact ~1e-13: both run
    diffrax's Tsit5 step sequence); bouncing points have metrics to 1e-6, but their final
    states carry ~1e-7 relative errors after the impacts (up to ~2.5x the pointwise rule for
    ż), so those are compared at rtol 1e-12, where the rule holds."""
    base = jd.presets["bounce_whirl"].replace(start="steady")  # numba starts from the steady state
    grid = {"rpm": np.array([40.0, 60.0, 80.0]), "wob": np.array([44.763e3, 50e3])}
    res = jd.sweep(base, grid, t1=T1, t_transient=TT, rtol=RTOL, atol=ATOL, progress=False)
    got = ne.sweep_numba(ne.points_from_grid(rm.preset("bounce_whirl"), grid), T1, TT, rtol=RTOL, atol=ATOL)
    assert np.all(np.asarray(res.result) == 0) and np.all(got["result"] == 0)
    bouncing = np.asarray(res.flags["bit_bounce"]).ravel()
    assert bouncing.any() and not bouncing.all()  # the grid has both kinds
    on = ~bouncing
    for k in ne.FLAG_NAMES:
        np.testing.assert_array_equal(got["flags"][k][on], np.asarray(res.flags[k]).ravel()[on], k)
    n = got["ts"].size
    for k in ne.METRIC_NAMES:
        a, b = got["metrics"][k], np.asarray(res.metrics[k]).ravel()
        if k.endswith("fraction"):
            assert np.all(np.abs(a - b) <= 1.0 / n + 1e-15), (k, a, b)
        else:
            assert np.all(np.abs(a - b) <= REL * np.abs(b) + 1e-12), (k, a, b)
    yf = np.asarray(res.y_final).reshape(-1, 9)
    err = np.abs(got["y_final"] - yf)
    np.testing.assert_array_less(err[on], REL * np.abs(yf[on]) + ABS)
    for k in ne.PEAK_VARIABLES:  # local maxima in the window: same count, same values
        np.testing.assert_array_equal(got["peak_counts"][k][on], np.asarray(res.peak_counts[k]).ravel()[on], k)
        pj = np.asarray(res.peaks[k]).reshape(-1, got["peaks"][k].shape[1])[on]
        np.testing.assert_allclose(got["peaks"][k][on], pj, rtol=REL, atol=ABS, err_msg=k)
    # The tolerances are traced values in jd.sweep: the same grid again does not recompile.
    tight = jd.sweep(base, grid, t1=T1, t_transient=TT, rtol=1e-12, atol=1e-14, progress=False)
    got12 = ne.sweep_numba(ne.points_from_grid(rm.preset("bounce_whirl"), grid), T1, TT, rtol=1e-12, atol=1e-14)
    yf12 = np.asarray(tight.y_final).reshape(-1, 9)
    np.testing.assert_array_less(np.abs(got12["y_final"] - yf12), REL * np.abs(yf12) + ABS)
    # Non-bouncing points: diffrax's step sequence (jaxdrill's refill engine would add
    # steps only where a step spans more than two save times, not at these tolerances).
    steps = np.asarray(res.num_steps).ravel()
    np.testing.assert_array_equal(got["num_steps"][on], steps[on])
