"""Sweeps from per-point starts, basin stability and the whirl threshold (docs/model.md
section 5b), against explicit loops of `simulate` + `classify` and hand-derived values."""

import types

import numpy as np
import pytest

import jaxdrill as jd
from _figures import assert_readable
from jaxdrill import plots
from jaxdrill.model.coefficients import derive
from jaxdrill.model.perturbation import perturb_states
from jaxdrill.model import StateLayout
from jaxdrill.sweeps import BasinResult, WhirlThreshold
from jaxdrill.sweeps.basin import wilson_interval

LUMPED = StateLayout()  # the paper's nine states

T1, TT = 12.0, 6.0


def test_sweep_start_and_point_starts():
    p = jd.presets["normal"]
    grid = {"rpm": [30.0, 60.0], "wob": [40e3]}
    steady = jd.sweep(p, grid, t1=T1, t_transient=TT, progress=False)
    wall = jd.sweep(p, grid, t1=T1, t_transient=TT, progress=False, start="wall")
    assert steady.meta["config"]["start"] == "steady" and wall.meta["config"]["start"] == "wall"
    assert not steady.flags["whirl"].any() and wall.flags["whirl"].all()
    # the same starts given as arrays, point by point, and against simulate + classify
    y0 = np.stack([np.asarray(jd.initial_state(p.replace(rpm=r, wob=40e3), start="wall"))
                   for r in grid["rpm"]])[:, None, :]
    given = jd.sweep(p, grid, t1=T1, t_transient=TT, progress=False, y0=y0)
    assert given.meta["config"]["start"] == "y0"
    for i, r in enumerate(grid["rpm"]):
        q = p.replace(rpm=r, wob=40e3)
        reg = jd.classify(jd.simulate(q, t1=T1, ts=np.linspace(TT, T1, int(round((T1 - TT) / 0.01)) + 1),
                                      y0=y0[i, 0]), q, TT)
        assert bool(reg.whirl) == bool(given.flags["whirl"][i, 0])
        assert float(reg.metrics["max_r"]) == pytest.approx(float(given.metrics["max_r"][i, 0]), rel=1e-5)
        assert float(reg.metrics["max_r"]) == pytest.approx(float(wall.metrics["max_r"][i, 0]), rel=1e-5)


def test_point_start_errors():
    p = jd.presets["normal"]
    grid = {"rpm": [30.0, 60.0]}
    with pytest.raises(ValueError, match=r"grid's shape \+ \(9,\) = \(2, 9\)"):
        jd.sweep(p, grid, t1=T1, t_transient=TT, y0=np.zeros((3, 9)))
    bad = np.zeros((2, 9))
    bad[1, 4] = np.nan
    with pytest.raises(ValueError, match=r"grid point \(1,\)"):
        jd.sweep(p, grid, t1=T1, t_transient=TT, y0=bad)
    with pytest.raises(ValueError, match="Give `y0` or `start`"):
        jd.sweep(p, grid, t1=T1, t_transient=TT, y0=np.zeros((2, 9)), start="wall")
    with pytest.raises(ValueError, match="mode='reset'"):
        jd.sweep(p, grid, t1=T1, t_transient=TT, y0=np.zeros((2, 9)), mode="continue")
    with pytest.raises(ValueError, match="index axis"):
        jd.sweep(p, {"rpm": [30.0], "sample": [0.5]}, t1=T1, t_transient=TT)


def test_perturbation_ranges_and_determinism():
    y0 = np.asarray(jd.initial_state(jd.presets["normal"]))
    pert = jd.Perturbation(lateral_displacement=(0.001, 0.002), lateral_velocity=0.03, axial_velocity=0.01,
                           torsional_velocity=(0.1, 0.2))
    a = perturb_states(y0, pert, 200, seed=3, index=7, layout=LUMPED)
    b = perturb_states(y0, pert, 200, seed=3, index=7, layout=LUMPED)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, perturb_states(y0, pert, 200, seed=3, index=8, layout=LUMPED))
    d = np.hypot(a[:, 0] - y0[0], a[:, 1] - y0[1])
    v = np.hypot(a[:, 2] - y0[2], a[:, 3] - y0[3])
    assert d.min() >= 0.001 - 1e-15 and d.max() <= 0.002 + 1e-15
    assert v.max() <= 0.03 + 1e-15
    assert np.abs(a[:, 5] - y0[5]).max() <= 0.01 + 1e-15
    t = np.abs(a[:, 7] - y0[7])
    assert t.min() >= 0.1 - 1e-12 and t.max() <= 0.2 + 1e-12
    assert (a[:, 7] > y0[7]).any() and (a[:, 7] < y0[7]).any()  # both signs
    np.testing.assert_array_equal(a[:, [4, 6, 8]], np.broadcast_to(y0[[4, 6, 8]], (200, 3)))
    with pytest.raises(ValueError, match="lateral_velocity"):
        jd.Perturbation(lateral_velocity=(0.2, 0.1))


def test_wilson_interval_by_hand():
    # k = 8 of n = 10 at 95 %: z = 1.959964; centre (0.8 + z²/20)/(1 + z²/10), half-width
    # z sqrt(0.8·0.2/10 + z²/400)/(1 + z²/10): 0.4902 .. 0.9433 (textbook value).
    lo, hi = wilson_interval(8, 10)
    assert float(lo) == pytest.approx(0.4902, abs=1e-4) and float(hi) == pytest.approx(0.9433, abs=1e-4)
    lo, hi = wilson_interval(0, 5)
    assert float(lo) == pytest.approx(0.0, abs=1e-15) and 0 < float(hi) < 0.5


def test_basin_probabilities_equal_explicit_loop(tmp_path):
    p = jd.presets["normal"]
    grid = {"rpm": [30.0, 50.0]}
    pert = jd.Perturbation(lateral_velocity=(0.0, 0.08))
    n = 6
    b = jd.basin_stability(p, grid, n=n, perturbation=pert, seed=1, t1=T1, t_transient=TT, progress=False)
    assert b.sweep.dims == ("rpm", "sample")
    ts = np.linspace(TT, T1, int(round((T1 - TT) / 0.01)) + 1)
    for i, r in enumerate(grid["rpm"]):
        q = p.replace(rpm=r)
        starts = perturb_states(np.asarray(jd.initial_state(q)), pert, n, 1, i, LUMPED)
        whirl = [bool(jd.classify(jd.simulate(q, t1=T1, ts=ts, y0=y), q, TT).whirl) for y in starts]
        assert b.probability("whirl")[i] == pytest.approx(np.mean(whirl))
        np.testing.assert_array_equal(b.sweep.flags["whirl"][i], whirl)
    assert 0 < np.mean(b.probability("whirl")) < 1  # the range straddles the threshold
    lo, hi = b.interval("whirl")
    assert np.all(lo <= b.probability("whirl")) and np.all(b.probability("whirl") <= hi)
    b.save(tmp_path / "basin.npz")
    again = jd.sweeps.BasinResult.load(tmp_path / "basin.npz")
    np.testing.assert_array_equal(again.probability("whirl"), b.probability("whirl"))
    assert again.config["perturbation"]["lateral_velocity"] == [0.0, 0.08]
    with pytest.raises(ValueError, match="not a basin-stability result"):
        jd.sweeps.BasinResult.load(b.sweep.select(sample=0).save(tmp_path / "plain.npz"))
    fig = plots.basin_map(b, "whirl")  # 1-D grid: probabilities with their intervals against rpm
    line = fig.axes[0].lines[0]
    np.testing.assert_array_equal(line.get_xdata(), grid["rpm"])
    np.testing.assert_array_equal(line.get_ydata(), b.probability("whirl"))
    assert not hasattr(b, "plot")  # one convention: the figure is a function of jaxdrill.plots


def _hand_basin(whirl):
    """A BasinResult over rpm (2) x wob (3, decreasing) x sample (n) with the given whirl
    flags and no failed sample (the fields `BasinResult` reads, nothing else)."""
    shape = whirl.shape
    coords = {"rpm": np.array([30.0, 50.0]), "wob": np.array([60e3, 40e3, 20e3]), "sample": np.arange(shape[-1])}
    no = np.zeros(shape, bool)
    sweep = types.SimpleNamespace(
        dims=tuple(coords), coords=coords, flags=dict(bit_bounce=no, stick_slip=no, whirl=whirl, backward_whirl=no),
        failed=no, computed=~no, meta={"basin": dict(n=shape[-1], seed=0, start="steady", perturbation={})})
    return BasinResult(sweep)


def test_basin_map_draws_the_probabilities():
    whirl = np.random.default_rng(0).random((2, 3, 5)) < 0.5
    fig = plots.basin_map(_hand_basin(whirl))
    assert_readable(fig)  # no text box over another (tests/_figures.py)
    ax = fig.axes[0]
    # cells (wob rows, increasing; rpm columns): the fraction of whirling samples by hand
    expected = whirl.mean(axis=-1).T[::-1]
    np.testing.assert_allclose(np.asarray(ax.collections[0].get_array()), expected, rtol=0, atol=1e-15)
    assert ax.get_xlabel() == "rotary speed Ω (rev/min)" and "(kN)" in ax.get_ylabel()
    assert "n = 5 kicked steady starts" in ax.get_title()
    # each of the 6 cells annotated with P and its Wilson half-width, at the cell centre
    k = whirl.sum(axis=-1)
    lo, hi = wilson_interval(k, 5)
    want = {(r, w / 1e3): f"{k[i, j] / 5:.2f}\n±{0.5 * (hi - lo)[i, j]:.2f}"
            for i, r in enumerate([30.0, 50.0]) for j, w in enumerate([60e3, 40e3, 20e3])}
    got = {tuple(np.round(t.get_position(), 9)): t.get_text() for t in ax.texts}
    assert got == want
    with pytest.raises(TypeError, match="BasinResult"):
        plots.basin_map(_hand_basin(whirl).sweep)


def test_threshold_map_draws_the_threshold_and_its_ratio():
    lo = np.array([[0.01, 0.02, 0.0], [0.03, 0.05, 0.04]])
    hi = np.array([[0.02, 0.03, 0.0], [0.04, np.nan, 0.06]])  # NaN: no whirl up to v_max
    linear = np.array([[0.03, 0.05, 0.01], [0.07, 0.05, 0.02]])
    th = WhirlThreshold(coords={"rpm": np.array([30.0, 50.0]), "wob": np.array([20e3, 40e3, 60e3])}, lo=lo, hi=hi,
                        linear=linear, start="steady", v_max=0.1)
    fig = plots.threshold_map(th)
    assert_readable(fig)  # no text box over another (tests/_figures.py)
    main = [a for a in fig.axes if a.collections and a.get_xlabel() == "rotary speed Ω (rev/min)"]
    assert len(main) == 2
    est = 0.5 * (lo + hi)
    for ax, want in zip(main, (est, est / linear)):
        got = np.ma.filled(np.asarray(ax.collections[0].get_array(), float), np.nan)
        np.testing.assert_allclose(got, want.T, rtol=1e-15, atol=0)  # rows: wob, columns: rpm
    assert "steady start" in main[0].get_title() and "linear estimate" in main[1].get_title()
    with pytest.raises(TypeError, match="WhirlThreshold"):
        plots.threshold_map(lo)


def test_whirl_threshold_brackets_the_transition():
    # Table 2 at 2000 m: the lateral mode (ω_n ≈ 0.35 rad/s at 5000 m, higher here) is far
    # below the spin speed, so the threshold is near ω_n (c_w − e_o).
    p = jd.presets["normal"]
    grid = {"rpm": [30.0]}
    th = jd.whirl_threshold(p, grid, v_max=0.2, iterations=5, t1=30.0, t_transient=15.0)
    lo, hi = float(th.lo[0]), float(th.hi[0])
    assert 0 < lo < hi <= 0.2 and hi - lo <= 0.2 / 2**5 + 1e-12
    assert th.points_run == th.points_grid == 7  # bracketed: both ends and 5 halvings
    c = derive(p)
    omega_n = float(th.linear[0]) / (float(c.c_w) - float(p.e_o))
    assert 0.1 < omega_n < 3.0
    assert 0.5 < th.estimate[0] / float(th.linear[0]) < 2.0
    # one kick below stays centred, one above whirls (radial, from the steady start)
    y0 = np.asarray(jd.initial_state(p))
    u = y0[:2] / np.hypot(*y0[:2])
    ts = np.linspace(15.0, 30.0, 1501)
    for v, whirls in ((0.9 * lo, False), (1.1 * hi, True)):
        y = y0.copy()
        y[2:4] += v * u
        assert bool(jd.classify(jd.simulate(p, t1=30.0, ts=ts, y0=y), p, 15.0).whirl) is whirls
