"""The safe region under uncertainty (`jd.safe_region`) and its figure
(`plots.uncertainty_maps`): against an independent numpy reading of the raw flags of a tiny
real case (2 x 2 grid at 5000 m, n = 3 samples of 6 s), against hand-derived values on
designed flags (failed runs, backward whirl), and the errors."""

import io

import equinox as eqx
import numpy as np
import pytest
from scipy import stats

import jaxdrill as jd
from _figures import assert_readable
from jaxdrill import plots
from jaxdrill.solve.results import RESULTS
from jaxdrill.sweeps import SafeRegion

T1, TT, N = 6.0, 3.0, 3
GRID = {"rpm": np.array([20.0, 60.0]), "wob": np.array([30e3, 80e3])}
Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile


@pytest.fixture(scope="module")
def case():
    """(nominal SweepResult, BasinResult) of the 5000 m string on GRID, steady start,
    with mu_e and s_o uncertain (no kicks)."""
    p = jd.DrillString(l_dp=5000.0, start="steady")
    u = jd.Uncertainty(mu_e=stats.uniform(0.30, 0.10), s_o=stats.lognorm(0.3, scale=1e-3))
    nominal = jd.sweep(p, GRID, t1=T1, t_transient=TT, progress=False)
    basin = jd.basin_stability(p, GRID, n=N, perturbation=None, uncertainty=u, seed=1, t1=T1, t_transient=TT,
                               progress=False)
    return nominal, basin


def _wilson_lower(k, n):
    """The lower end of the two-sided 95 % Wilson score interval, written out afresh."""
    k, n = np.asarray(k, float), np.asarray(n, float)
    ph = k / n
    centre = ph + Z95**2 / (2 * n)
    spread = Z95 * np.sqrt(ph * (1 - ph) / n + Z95**2 / (4 * n**2))
    return (centre - spread) / (1 + Z95**2 / n)


@pytest.mark.parametrize("level", [0.3, 0.5, 0.9])
def test_safe_region_equals_a_numpy_reading_of_the_raw_flags(case, level):
    nominal, basin = case
    r = jd.safe_region(nominal, basin, level=level)
    assert isinstance(r, SafeRegion) and r.dims == ("rpm", "wob") and r.n == N and r.level == level
    rec, raw = nominal.record, basin.sweep.record
    bad = lambda q: np.asarray(q.bit_bounce) | np.asarray(q.stick_slip) | np.asarray(q.whirl)  # noqa: E731
    nominal_safe = (np.asarray(rec.result) == 0) & ~bad(rec)
    ok = np.asarray(raw.result) == 0  # (2, 2, N)
    k = np.sum(ok & ~bad(raw), axis=-1)
    n_ok = np.sum(ok, axis=-1)
    p = k / n_ok
    np.testing.assert_array_equal(r.nominal_safe, nominal_safe)
    np.testing.assert_allclose(r.p_normal, p, rtol=0, atol=1e-15)
    np.testing.assert_allclose(r.p_normal_lower, np.clip(_wilson_lower(k, n_ok), 0, 1), rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(r.robust_safe, p >= level)
    np.testing.assert_array_equal(r.robust_safe_lower, _wilson_lower(k, n_ok) >= level)
    np.testing.assert_array_equal(r.stays_safe, nominal_safe & (p >= level))
    assert r.n_nominal_safe == int(nominal_safe.sum()) and r.n_stays_safe == int(np.sum(nominal_safe & (p >= level)))
    assert r.fraction == pytest.approx(np.sum(nominal_safe & (p >= level)) / nominal_safe.sum())
    d = r.to_dict()
    assert d["n_cells"] == 4 and d["n_stays_safe_lower"] == int(np.sum(nominal_safe & (_wilson_lower(k, n_ok) >= level)))
    assert f"level {level:g}" in r.summary() and "nominally safe" in r.summary()


def test_the_case_is_mixed(case):
    # the tiny case is only a check if it has safe and unsafe cells both ways
    r = jd.safe_region(*case, level=0.5)
    assert 0 < r.n_nominal_safe < 4 and np.nanmin(r.p_normal) < 0.5 <= np.nanmax(r.p_normal)


def test_safe_region_on_designed_flags(case):
    # cells (rpm index, wob index): the nominal map is safe with backward whirl at (0, 0),
    # stick-slip at (0, 1), failed at (1, 0) and plain safe at (1, 1); the samples are all
    # normal at (0, 0), one bit-bounce at (0, 1), one failure + two normal at (1, 0), all
    # failed at (1, 1) (P NaN: not robustly safe)
    nominal, basin = case
    f = np.zeros((2, 2), bool)
    nom = eqx.tree_at(lambda s: (s.record.bit_bounce, s.record.stick_slip, s.record.whirl, s.record.backward_whirl,
                                 s.record.result),
                      nominal, (f, np.array([[False, True], [False, False]]), f,
                                np.array([[True, False], [False, False]]),
                                np.array([[0, 0], [RESULTS.NONFINITE, 0]], np.int32)))
    fs = np.zeros((2, 2, N), bool)
    bounce = fs.copy()
    bounce[0, 1, 0] = True
    result = np.zeros((2, 2, N), np.int32)
    result[1, 0, 2] = RESULTS.MAX_STEPS
    result[1, 1, :] = RESULTS.SOLVER_FAILED
    sw = eqx.tree_at(lambda s: (s.record.bit_bounce, s.record.stick_slip, s.record.whirl, s.record.result),
                     basin.sweep, (bounce, fs, fs, result))
    r = jd.safe_region(nom, type(basin)(sw), level=0.9)
    np.testing.assert_array_equal(r.nominal_safe, [[True, False], [False, True]])
    np.testing.assert_allclose(r.p_normal, [[1.0, 2 / 3], [1.0, np.nan]])
    np.testing.assert_array_equal(r.robust_safe, [[True, False], [True, False]])
    np.testing.assert_array_equal(r.stays_safe, [[True, False], [False, False]])
    assert (r.n_nominal_safe, r.n_robust_safe, r.n_stays_safe, r.fraction) == (2, 2, 1, 0.5)
    # with 3 of 3 the Wilson lower bound is 3 / (3 + z²) = 0.4385: robust at 0.4, not at 0.5
    assert 3 / (3 + Z95**2) == pytest.approx(float(r.p_normal_lower[0, 0]), rel=1e-12)
    assert jd.safe_region(nom, type(basin)(sw), level=0.4).n_stays_safe_lower == 1
    assert r.n_stays_safe_lower == 0 and r.fraction_lower == 0.0 and "too few" in r.summary()


def test_safe_region_errors(case):
    nominal, basin = case
    for level in (0.0, 1.0, -0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="level"):
            jd.safe_region(nominal, basin, level=level)
    other = eqx.tree_at(lambda s: s.axes, nominal, (GRID["rpm"], GRID["wob"] + 1e3))
    with pytest.raises(ValueError, match="axis 'wob'"):
        jd.safe_region(other, basin)
    with pytest.raises(ValueError, match=r"axes \['wob'\] vs \['rpm', 'wob'\]"):
        jd.safe_region(nominal.select(rpm=20.0), basin)
    with pytest.raises(TypeError, match="BasinResult"):
        jd.safe_region(nominal, basin.sweep)
    with pytest.raises(TypeError, match="SweepResult"):
        jd.safe_region(basin, basin)


def test_uncertainty_maps_draw(case):
    nominal, basin = case
    fig = plots.uncertainty_maps(nominal, basin, level=0.5)
    assert_readable(fig)  # no text box over another (tests/_figures.py)
    assert len(fig.axes) == 5  # three panels and the colour bars of (b) and (c)
    titles = [ax.get_title(loc="left") or ax.get_title() for ax in fig.axes[:3]]
    assert "nominal" in titles[0] and "bit-bounce" in titles[1] and "stick-slip" in titles[2]
    head = fig._suptitle.get_text()
    assert "mu_e ~ U(0.3, 0.4)" in head and "s_o ~ lognormal" in head and f"n = {N}" in head
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    r = jd.safe_region(nominal, basin, level=0.5)
    assert labels == [f"nominally safe ({r.n_nominal_safe} cells)", f"P(normal) ≥ 0.5 ({r.n_robust_safe} cells)"]
    assert len(fig.axes[1].collections) >= 3  # the mesh and the two outlines
    fig.savefig(io.BytesIO(), format="png", dpi=50)
    with pytest.raises(ValueError, match="level"):
        plots.uncertainty_maps(nominal, basin, level=1.0)
