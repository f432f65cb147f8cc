"""classify() (docs/model.md section 6): against an independent numpy computation on real runs,
on a hand-built trajectory with known answers, under vmap, and its argument checks."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd
import jaxdrill.analysis.regime
import reference_model as rm

from conftest import case_params

C_W = (0.3810 - 0.2286) / 2  # m, radial clearance
AREA = math.pi * 0.3810**2 / 4  # m^2, hole area


def _np_peaks(v, w):
    """Local maxima v[i-1] < v[i] >= v[i+1] at window samples i (interior), in order."""
    out = []
    for i in range(1, len(v) - 1):
        if w[i] and v[i - 1] < v[i] and v[i] >= v[i + 1]:
            out.append(v[i])
    return np.array(out)


def _np_troughs(v, w):
    """Local minima v[i-1] > v[i] <= v[i+1] at window samples i (interior), in order."""
    out = []
    for i in range(1, len(v) - 1):
        if w[i] and v[i - 1] > v[i] and v[i] <= v[i + 1]:
            out.append(v[i])
    return np.array(out)


def _np_classify(tr, q, t_tr, tol=0.05):
    """The section-6 quantities, computed with numpy from the states alone (forces from
    the reference model), for a Trajectory `tr` run with reference parameters `q`."""
    d = rm.derived(q)
    t = np.asarray(tr.t)
    ys = np.asarray(tr.ys)
    x, y, xd, yd, z, zd, phi, phid, _ = ys.T
    w = t >= t_tr
    f = rm.forces(ys.T, q)
    p_b = z - q["s_o"] * np.sin(q["n_b"] * phi)
    r = np.hypot(x, y)
    thd = (x * yd - y * xd) / r**2
    rd = (x * xd + y * yd) / r
    om = d["omega"]
    contact = (r > d["c_w"]) & w
    mean_phid = phid[w].mean()
    T = f["T_ob"][w].mean()
    out = {
        "off_rock_fraction": np.mean(p_b[w] <= 0),
        "min_z": z[w].min(),
        "z_below_so": float(z[w].min() < -q["s_o"]),
        "stuck_fraction": np.mean(phid[w] <= tol * om),
        "stick_slip_severity": (phid[w].max() - phid[w].min()) / (2 * mean_phid),
        "min_phi_dot": phid[w].min(),
        "max_phi_dot": phid[w].max(),
        "mean_phi_dot": mean_phid,
        "wall_contact_fraction": contact.sum() / w.sum(),
        "max_r": r[w].max(),
        "whirl_ratio": thd[contact].mean() / om if contact.any() else 0.0,
        "mean_rop": d["rop"],
        "mean_rop_on_rock": d["rop"] * np.mean(p_b[w] > 0),
        "mean_torque": T,
        # Teale: W/A + 2 pi N T / (A ROP), N = mean bit speed in rev/s.
        "mse": q["wob"] / AREA + 2 * np.pi * (mean_phid / (2 * np.pi)) * T / (AREA * d["rop"]),
        # The penalty contacts' depths: how far the collars enter the wall and the bit the rock.
        "max_wall_penetration": max(r[w].max() - d["c_w"], 0.0),
        "wall_penetration_fraction": max(r[w].max() - d["c_w"], 0.0) / d["c_w"],
        "max_rock_penetration": p_b[w].max(),
        "implausible": 0.0,  # every case lies inside the plausible ranges
    }
    flags = {
        "bit_bounce": bool(np.any(p_b[w] <= 0)),
        "stick_slip": bool(np.any(phid[w] <= tol * om)),
        "whirl": bool(contact.any()),
        "backward_whirl": bool(contact.any() and thd[contact].mean() < 0),
    }
    series = {"z": z, "z_dot": zd, "phi_dot": phid, "r": r, "r_dot": rd}
    peaks = {k: _np_peaks(v, w) for k, v in series.items()}
    troughs = {k: _np_troughs(v, w) for k, v in series.items()}
    return out, flags, (peaks, troughs)


def _check_against_numpy(reg, tr, q, t_tr):
    want, flags, (peaks, troughs) = _np_classify(tr, q, t_tr)
    assert set(reg.metrics) == set(want)
    for k, v in want.items():
        assert float(reg.metrics[k]) == pytest.approx(v, rel=1e-10, abs=1e-300), k
    for k, v in flags.items():
        assert bool(getattr(reg, k)) == v, k
    for k, v in peaks.items():
        n = int(reg.peak_counts[k])
        assert n == len(v), k
        got = np.asarray(reg.peaks[k])
        m = min(n, got.size)
        np.testing.assert_allclose(got[:m], v[:m], rtol=1e-14, err_msg=k)
        assert np.all(np.isnan(got[m:])), k
    for k, v in troughs.items():
        n = int(reg.trough_counts[k])
        assert n == len(v), k
        got = np.asarray(reg.troughs[k])
        m = min(n, got.size)
        np.testing.assert_allclose(got[:m], v[:m], rtol=1e-14, err_msg=k)
        assert np.all(np.isnan(got[m:])), k
    assert int(reg.result) == 0


@pytest.mark.parametrize("case", ["bounce_whirl", "wall_contact", "normal"])
def test_classify_matches_numpy_on_real_runs(case, runs):
    tr = runs.jaxdrill(case)
    p, q, _ = case_params(case)
    reg = jd.classify(tr, p, t_transient=1.0)
    _check_against_numpy(reg, tr, q, 1.0)


def test_real_runs_show_what_they_should(runs):
    # The comparisons above exercise each branch: bounce in bounce_whirl, wall contact in
    # the wall case (and no contact in normal).
    reg_bw = jd.classify(runs.jaxdrill("bounce_whirl"), case_params("bounce_whirl")[0], 0.5)
    assert bool(reg_bw.bit_bounce) and float(reg_bw.metrics["off_rock_fraction"]) > 0
    reg_w = jd.classify(runs.jaxdrill("wall_contact"), case_params("wall_contact")[0], 1.0)
    assert bool(reg_w.whirl) and float(reg_w.metrics["wall_contact_fraction"]) > 0
    reg_n = jd.classify(runs.jaxdrill("normal"), case_params("normal")[0], 1.0)
    assert not bool(reg_n.whirl) and float(reg_n.metrics["whirl_ratio"]) == 0.0


# --------------------------------------------------------------------------------------
# A hand-built trajectory with known answers
# --------------------------------------------------------------------------------------

OMEGA = math.pi
ROP = 8.810947e-4
WOB = 44.763e3
N, N0 = 2000, 1000  # samples, first window sample (t_transient = 10 s)


def _synthetic(theta_dot_contact=-2.0, r_contact=0.08, result=0):
    """Save times t = 0, 0.01, ..., 19.99 s; window t >= 10 s (samples 1000..1999).

    In the window: bit off the rock (p_b < 0) for samples 1000-1249 (25 %); bit nearly
    stuck (φ̇ = 0.01 rad/s <= 0.05 Ω) for 1500-1599 (10 %); collars at r = `r_contact`
    (> c_w = 0.0762 m) whirling at `theta_dot_contact` for 1700-1999 (30 %), else at
    r = 0.01 m whirling forward at 3 rad/s; z = 2 mm sin(2π t), so z has peaks of 2 mm at
    t = 10.25, ..., 19.25 (10 in the window) and min z = −2 mm < −s_o.
    Before the window everything is extreme (off the rock, reversed bit, r = 0.1 m
    whirling forward, huge torque) so that a window bug shows.
    """
    i = np.arange(N)
    t = i * 0.01
    win = i >= N0
    p_b = np.where(win, 1e-3, -1.0)
    p_b[N0:N0 + 250] = -1e-4
    phid = np.where(win, OMEGA, -5.0)
    phid[1500:1600] = 0.01
    r = np.where(win, 0.01, 0.1)
    thd = np.where(win, 3.0, 5.0)
    r[1700:] = r_contact
    thd[1700:] = theta_dot_contact
    th = np.concatenate([[0.0], np.cumsum(thd[:-1] * 0.01)])
    x, y = r * np.cos(th), r * np.sin(th)
    xd, yd = -r * thd * np.sin(th), r * thd * np.cos(th)  # ṙ = 0 piecewise
    z = np.where(win, 2e-3 * np.sin(2 * np.pi * t), -0.05)
    zd = np.zeros(N)
    phi = np.cumsum(phid) * 0.01
    ys = np.stack([x, y, xd, yd, z, zd, phi, phid, OMEGA * t], axis=1)
    T_ob = np.where(win, 2000.0, 1e6)
    F_ob = np.where(p_b > 0, 2.5e7 * p_b, 0.0)
    F_cr = np.where(r > C_W, 2.5e7 * (r - C_W), 0.0)
    arr = lambda a: jnp.asarray(a, dtype=jnp.float64)  # noqa: E731
    return jd.Trajectory(
        t=arr(t), ys=arr(ys), F_ob=arr(F_ob), T_ob=arr(T_ob), F_cr=arr(F_cr), F_ct=arr(0.3 * F_cr),
        p_b=arr(p_b), omega=arr(np.full(N, OMEGA)), wob=arr(np.full(N, WOB)),
        rop=arr(np.full(N, ROP)), result=jnp.asarray(result), stats={}, contact="exact",
    )


def _expected(theta_dot_contact=-2.0, contact=True):
    mean_phid = (900 * OMEGA + 100 * 0.01) / 1000
    return {
        "off_rock_fraction": 0.25,
        "min_z": -2e-3,
        "z_below_so": 1.0,
        "stuck_fraction": 0.10,
        "stick_slip_severity": (OMEGA - 0.01) / (2 * mean_phid),
        "min_phi_dot": 0.01,
        "max_phi_dot": OMEGA,
        "mean_phi_dot": mean_phid,
        "wall_contact_fraction": 0.30 if contact else 0.0,
        "max_r": 0.08 if contact else 0.01,
        "whirl_ratio": theta_dot_contact / OMEGA if contact else 0.0,
        "mean_rop": ROP,
        "mean_rop_on_rock": 0.75 * ROP,
        "mean_torque": 2000.0,
        "mse": WOB / AREA + mean_phid * 2000.0 / (AREA * ROP),
    }


P = jd.DrillString()


def test_synthetic_backward_whirl():
    reg = jd.classify(_synthetic(), P, t_transient=10.0)
    assert bool(reg.bit_bounce) and bool(reg.stick_slip) and bool(reg.whirl) and bool(reg.backward_whirl)
    for k, v in _expected().items():
        assert float(reg.metrics[k]) == pytest.approx(v, rel=1e-9, abs=1e-12), k
    # Peaks: z has exactly 10 maxima of 2 mm in the window; z_dot (constant) has none.
    assert int(reg.peak_counts["z"]) == 10
    zp = np.asarray(reg.peaks["z"])
    np.testing.assert_allclose(zp[:10], 2e-3, rtol=1e-12)
    assert np.all(np.isnan(zp[10:]))
    assert int(reg.peak_counts["z_dot"]) == 0 and np.all(np.isnan(np.asarray(reg.peaks["z_dot"])))
    # φ̇ rises twice in the window (into it at t = 10 s, out of the stuck phase at 16 s).
    assert int(reg.peak_counts["phi_dot"]) == 2
    np.testing.assert_allclose(np.asarray(reg.peaks["phi_dot"])[:2], OMEGA, rtol=1e-15)
    # Same as the independent numpy computation, on all five peak series.
    tr = _synthetic()
    w = np.asarray(tr.t) >= 10.0
    for k in jaxdrill.analysis.regime.PEAK_VARIABLES:
        series = np.asarray(getattr(tr, k))
        if np.ptp(series[w]) <= 1e-12:  # (SI units)
            continue  # constant up to rounding (r, r_dot here): its "maxima" are rounding noise
        v = _np_peaks(series, w)
        assert int(reg.peak_counts[k]) == len(v), k
        m = min(len(v), reg.peaks[k].shape[0])
        np.testing.assert_allclose(np.asarray(reg.peaks[k])[:m], v[:m], rtol=1e-14, err_msg=k)
    # Troughs: z has 10 minima of −2 mm (t = 10.75, ..., 19.75), below −s_o, where the
    # bounce is; φ̇ has one, the drop into the stuck phase at sample 1500 (0.01 rad/s).
    assert int(reg.trough_counts["z"]) == 10
    zt = np.asarray(reg.troughs["z"])
    np.testing.assert_allclose(zt[:10], -2e-3, rtol=1e-12)
    assert np.all(np.isnan(zt[10:])) and np.all(zt[:10] < -P.s_o)
    assert int(reg.trough_counts["phi_dot"]) == 1
    assert float(reg.troughs["phi_dot"][0]) == 0.01 and float(reg.troughs["phi_dot"][0]) <= 0.05 * OMEGA
    for k in jaxdrill.analysis.regime.PEAK_VARIABLES:
        series = np.asarray(getattr(tr, k))
        if np.ptp(series[w]) <= 1e-12:
            continue
        v = _np_troughs(series, w)
        assert int(reg.trough_counts[k]) == len(v), k
        m = min(len(v), reg.troughs[k].shape[0])
        np.testing.assert_allclose(np.asarray(reg.troughs[k])[:m], v[:m], rtol=1e-14, err_msg=k)
    s = reg.summary()
    assert "backward whirl" in s and "bit-bounce" in s and "stick-slip" in s
    assert reg.to_dict()["metrics"]["stuck_fraction"] == pytest.approx(0.1)


def test_synthetic_forward_whirl_and_no_contact():
    reg = jd.classify(_synthetic(theta_dot_contact=+2.0), P, 10.0)
    assert bool(reg.whirl) and not bool(reg.backward_whirl)
    assert float(reg.metrics["whirl_ratio"]) == pytest.approx(2.0 / OMEGA, rel=1e-9)
    reg = jd.classify(_synthetic(r_contact=0.07), P, 10.0)  # below c_w: no contact
    assert not bool(reg.whirl) and not bool(reg.backward_whirl)
    for k, v in _expected(contact=False).items():
        if k != "max_r":
            assert float(reg.metrics[k]) == pytest.approx(v, rel=1e-9, abs=1e-12), k
    assert float(reg.metrics["max_r"]) == pytest.approx(0.07, rel=1e-12)


def test_stick_tol_and_n_peaks():
    tr = _synthetic()
    # With tol = 0.001 (0.00314 rad/s) the 0.01 rad/s phase no longer counts as stuck.
    reg = jd.classify(tr, P, 10.0, stick_tol=0.001, n_peaks=4)
    assert float(reg.metrics["stuck_fraction"]) == 0.0 and not bool(reg.stick_slip)
    assert reg.peaks["z"].shape == (4,) and int(reg.peak_counts["z"]) == 10
    np.testing.assert_allclose(np.asarray(reg.peaks["z"]), 2e-3, rtol=1e-12)


def test_peaks_and_troughs_of_a_hand_made_signal():
    """The extrema rules on a signal with plateaus, edges and a window, against values
    read off by hand: maxima v[i-1] < v[i] >= v[i+1], minima v[i-1] > v[i] <= v[i+1]
    (a plateau counts once, at its first sample; the first and last samples never count)."""
    from jaxdrill.analysis.regime import _extrema

    v = np.array([5.0, 3, 1, 1, 2, 0, 5, -1, -1, -1, 4, 4, 2, 6, 7])
    #             0    1  2  3  4  5  6   7   8   9  10 11 12 13 14
    # maxima: i=4 (2), i=6 (5), i=10 (4: plateau 10-11 counted at 10); 14 is the edge.
    # minima: i=2 (1: plateau 2-3), i=5 (0), i=7 (-1: plateau 7-9), i=12 (2); 0 is the edge.
    w = np.ones(v.size, bool)
    pk, npk, tr, ntr = _extrema(jnp.asarray(v), jnp.asarray(w), 6)
    np.testing.assert_array_equal(np.asarray(pk), [2, 5, 4, np.nan, np.nan, np.nan])
    np.testing.assert_array_equal(np.asarray(tr), [1, 0, -1, 2, np.nan, np.nan])
    assert int(npk) == 3 and int(ntr) == 4
    # The independent loops agree, and so does a window from sample 6 on.
    np.testing.assert_array_equal(_np_peaks(v, w), [2, 5, 4])
    np.testing.assert_array_equal(_np_troughs(v, w), [1, 0, -1, 2])
    w6 = np.arange(v.size) >= 6
    tr, ntr = _extrema(jnp.asarray(v), jnp.asarray(w6), 2)[2:]  # only the first 2 kept
    np.testing.assert_array_equal(np.asarray(tr), [-1, 2])
    assert int(ntr) == 2
    # A sampled sine: minima of −1 at 3/4 of each period.
    t = np.arange(0, 4.0, 0.01)
    tr, ntr = _extrema(jnp.asarray(np.sin(2 * np.pi * t)), jnp.ones(t.size, bool), 8)[2:]
    assert int(ntr) == 4
    np.testing.assert_allclose(np.asarray(tr)[:4], -1.0, atol=1e-12)


def test_record_codec_round_trips_and_refuses_a_record_without_troughs():
    reg = jd.classify(_synthetic(), P, 10.0, n_peaks=4)
    back = jd.Regime.from_flat(reg.to_flat())
    for k, v in reg.to_flat().items():
        np.testing.assert_array_equal(back.to_flat()[k], v)
    flat = {k: v for k, v in reg.to_flat().items() if not k.startswith("trough")}
    with pytest.raises(KeyError, match="troughs"):
        jd.Regime.from_flat(flat)


def test_failed_run_gives_nan_metrics_and_no_flags():
    reg = jd.classify(_synthetic(result=1), P, 10.0)
    assert not any(bool(getattr(reg, k)) for k in ("bit_bounce", "stick_slip", "whirl", "backward_whirl"))
    assert all(np.isnan(float(v)) for v in reg.metrics.values())
    assert all(np.all(np.isnan(np.asarray(v))) for v in reg.troughs.values())
    assert int(reg.result) == 1
    assert "failed" in reg.summary()


# --------------------------------------------------------------------------------------
# Under vmap
# --------------------------------------------------------------------------------------


def _stack(*trees):
    return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *trees)


def test_classify_under_vmap_synthetic():
    batch = _stack(_synthetic(), _synthetic(theta_dot_contact=+2.0), _synthetic(result=1))
    reg = jax.vmap(lambda tr: jd.classify(tr, P, 10.0))(batch)
    np.testing.assert_array_equal(np.asarray(reg.backward_whirl), [True, False, False])
    np.testing.assert_array_equal(np.asarray(reg.whirl), [True, True, False])
    np.testing.assert_allclose(np.asarray(reg.metrics["whirl_ratio"][:2]), [-2 / OMEGA, 2 / OMEGA], rtol=1e-9)
    assert np.isnan(float(reg.metrics["whirl_ratio"][2]))
    assert reg.peaks["z"].shape == (3, jaxdrill.analysis.regime.DEFAULT_N_PEAKS)


def test_classify_under_vmap_real_runs(runs):
    names = ["normal", "bounce_whirl"]
    trs = [runs.jaxdrill(n) for n in names]
    ps = [case_params(n)[0] for n in names]
    reg = jax.jit(jax.vmap(lambda tr, p: jd.classify(tr, p, 1.0)))(_stack(*trs), _stack(*ps))
    for i, (tr, p) in enumerate(zip(trs, ps)):
        one = jd.classify(tr, p, 1.0)
        for k in ("bit_bounce", "stick_slip", "whirl", "backward_whirl"):
            assert bool(getattr(reg, k)[i]) == bool(getattr(one, k)), (names[i], k)
        for k, v in one.metrics.items():
            assert float(reg.metrics[k][i]) == pytest.approx(float(v), rel=1e-12), (names[i], k)
        for k, v in one.peaks.items():
            np.testing.assert_allclose(np.asarray(reg.peaks[k][i]), np.asarray(v), rtol=1e-12, equal_nan=True)
        for k, v in one.troughs.items():
            np.testing.assert_allclose(np.asarray(reg.troughs[k][i]), np.asarray(v), rtol=1e-12, equal_nan=True)
            assert int(reg.trough_counts[k][i]) == int(one.trough_counts[k])


# --------------------------------------------------------------------------------------
# Arguments
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("t_tr", [20.0, 1e3, -1.0, np.nan])
def test_bad_t_transient_raises(t_tr):
    with pytest.raises(ValueError, match="t_transient"):
        jd.classify(_synthetic(), P, t_transient=t_tr)


def test_last_sample_is_enough():
    tr = _synthetic()
    reg = jd.classify(tr, P, t_transient=float(tr.t[-1]))
    assert float(reg.metrics["mean_torque"]) == 2000.0


@pytest.mark.parametrize("tol", [-0.1, 1.0, 2.0])
def test_bad_stick_tol_raises(tol):
    with pytest.raises(ValueError, match="stick_tol"):
        jd.classify(_synthetic(), P, 10.0, stick_tol=tol)
