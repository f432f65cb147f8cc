"""`jaxdrill.plots` sweep figures: bifurcation diagrams, regime maps and severity maps,
on a small real sweep and on hand-made `SweepResult`s whose regimes are known.

The real sweeps are tiny (3×3 and 3 points, t1 = 6 s): compilation dominates, about
5 s each on 2 cores.
"""

import re

import matplotlib

matplotlib.use("Agg")

import jax
import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.collections import PatchCollection

import jaxdrill as jd
from _figures import assert_readable
from jaxdrill.analysis import REGIME_NAMES
from jaxdrill import plots

T1, T_TR = 6.0, 3.0
UNIT = re.compile(r"\((mm|mm/s|rad/s|rev/min|kN|N|m|in|%|m/h|MPa|–|kN m)\)$")
PCT = re.compile(r"^(?P<name>.+) \((?P<pct>[\d.]+) %\)$")


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def real_map():
    p = jd.presets["bounce_whirl"]
    grid = {"rpm": np.linspace(10, 80, 3), "wob": np.linspace(10e3, 100e3, 3)}
    return jd.sweep(p, grid, t1=T1, t_transient=T_TR, progress=False)


@pytest.fixture(scope="module")
def real_up():
    p = jd.presets["bounce_whirl"]
    return jd.sweep(p, {"rpm": [10.0, 45.0, 80.0]}, t1=T1, t_transient=T_TR, mode="continue", progress=False)


@pytest.fixture(scope="module")
def real_stick():
    # Stick-slip within 12 s at 20 and 40 rpm (preset bounce_stickslip); at 5 rpm the bit
    # creeps without sticking in the window.
    p = jd.presets["bounce_stickslip"]
    return jd.sweep(p, {"rpm": [5.0, 20.0, 40.0]}, t1=12.0, t_transient=6.0, progress=False)


def known(codes, *, backward=None, coords=None, mode="reset", reverse=False, n_peaks=4, seed=0):
    """A SweepResult with the given regime codes (REGIME_NAMES; -1 = failed point)."""
    codes = np.asarray(codes)
    shape = codes.shape
    if coords is None:
        names = ("rpm", "wob")[: codes.ndim]
        base = {"rpm": np.linspace(10, 80, shape[0]), "wob": np.linspace(10e3, 100e3, shape[-1])}
        coords = {n: base[n] if n == "rpm" else np.linspace(10e3, 100e3, shape[i]) for i, n in enumerate(names)}
    ok = codes >= 0
    flags = {
        "bit_bounce": ok & (codes & 1 > 0),
        "stick_slip": ok & (codes & 2 > 0),
        "whirl": ok & (codes & 4 > 0),
    }
    flags["backward_whirl"] = flags["whirl"] & (np.zeros(shape, bool) if backward is None else np.asarray(backward))
    rng = np.random.default_rng(seed)
    metric_names = ("off_rock_fraction", "min_z", "z_below_so", "stuck_fraction", "stick_slip_severity",
                    "min_phi_dot", "max_phi_dot", "mean_phi_dot", "wall_contact_fraction", "max_r",
                    "whirl_ratio", "mean_rop", "mean_rop_on_rock", "mean_torque", "mse", "max_wall_penetration",
                    "wall_penetration_fraction", "max_rock_penetration", "implausible")
    metrics = {k: np.where(ok, rng.uniform(0.1, 0.9, shape), np.nan) for k in metric_names}
    metrics["mean_rop"] = np.where(ok, rng.uniform(1e-4, 5e-3, shape), np.nan)
    metrics["mse"] = np.where(ok, rng.uniform(50e6, 300e6, shape), np.nan)
    metrics["wall_contact_fraction"] = np.where(flags["whirl"], 0.3, np.where(ok, 0.0, np.nan))
    metrics["wall_penetration_fraction"] = np.where(flags["whirl"], 0.15, np.where(ok, 0.0, np.nan))
    metrics["implausible"] = np.where(ok, 0.0, np.nan)
    metrics["whirl_ratio"] = np.where(flags["whirl"], np.where(flags["backward_whirl"], -0.8, 0.9),
                                      np.where(ok, 0.0, np.nan))
    peaks, troughs = {}, {}
    for v in ("z", "z_dot", "phi_dot", "r", "r_dot"):
        pk = rng.normal(size=shape + (n_peaks,)) * 1e-3
        pk[..., -1] = np.nan  # NaN padding, as in a real sweep
        peaks[v] = np.where(ok[..., None], pk, np.nan)
        tr = -np.abs(rng.normal(size=shape + (n_peaks,))) * 1e-3 - 5e-3  # below every peak
        tr[..., -2:] = np.nan
        troughs[v] = np.where(ok[..., None], tr, np.nan)
    record = jd.Regime(
        **flags, metrics=metrics, peaks=peaks, peak_counts={v: np.where(ok, n_peaks - 1, 0) for v in peaks},
        result=np.where(ok, 0, 3), num_steps=np.full(shape, 100), y_final=np.zeros(shape + (9,)),
        troughs=troughs, trough_counts={v: np.where(ok, n_peaks - 2, 0) for v in troughs},
    )
    return jd.SweepResult(
        dims=tuple(coords), axes=tuple(coords.values()), record=record,
        meta=dict(params=jd.presets["bounce_whirl"].to_dict(), config=dict(t1=200.0, t_transient=100.0),
                  mode=mode, axis="rpm" if mode == "continue" else None, reverse=reverse),
    )


KNOWN_CODES = [[0, 1, 2], [4, 5, -1], [0, 7, 1], [3, 0, 0]]  # (rpm[4], wob[3])


def _legend_names(legend):
    out = []
    for t in legend.get_texts():
        m = PCT.match(t.get_text())
        assert m, t.get_text()
        out.append(m["name"])
    return out


def _main_axes(fig):
    """Axes that are not colour bars."""
    return [ax for ax in fig.axes if not hasattr(ax, "_colorbar")]


# ---------------------------------------------------------------------------- regime map


def test_regime_map_known():
    res = known(KNOWN_CODES, backward=np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 0, 0]], bool))
    fig = plots.regime_map(res)
    assert len(fig.axes) == 1
    ax = fig.axes[0]
    assert ax.get_xlabel() == "rotary speed Ω (rev/min)"
    assert ax.get_ylabel() == "weight on bit W_ob (kN)"
    # Coarse grid: a tick on every grid value, in user units.
    np.testing.assert_allclose(ax.get_xticks(), res.coords["rpm"])
    np.testing.assert_allclose(ax.get_yticks(), res.coords["wob"] / 1e3)

    leg = ax.get_legend()
    names = [t.get_text() for t in leg.get_texts()]
    assert names[-1].startswith("backward whirl")
    regimes = _legend_names(leg)[:-1]
    present = sorted(set(np.asarray(KNOWN_CODES).ravel()) - {-1}) + [-1]  # failed listed last
    assert regimes == [REGIME_NAMES[c] for c in present]
    shares = [float(PCT.match(n)["pct"]) for n in names]
    assert shares[0] == pytest.approx(100 * 4 / 12, abs=0.5)  # normal: 4 of 12

    # The image is (wob, rpm): rows along y. Failed cells hatched on top.
    mesh = ax.collections[0]
    np.testing.assert_array_equal(np.asarray(mesh.get_array()).reshape(3, 4), np.asarray(KNOWN_CODES).T)
    hatched = [c for c in ax.collections if isinstance(c, PatchCollection)]
    assert len(hatched) == 1 and hatched[0].get_hatch() and len(hatched[0].get_paths()) == 1


def test_regime_map_axes_and_units():
    res = known(KNOWN_CODES)
    fig = plots.regime_map(res, x="wob")
    ax = fig.axes[0]
    assert ax.get_xlabel() == "weight on bit W_ob (kN)" and ax.get_ylabel() == "rotary speed Ω (rev/min)"
    np.testing.assert_array_equal(np.asarray(ax.collections[0].get_array()).reshape(4, 3), np.asarray(KNOWN_CODES))
    fig = plots.regime_map(res, units={"wob": "N"})
    assert fig.axes[0].get_ylabel() == "weight on bit W_ob (N)"
    # A well-diameter axis in inches on request.
    d = known([[0, 1], [1, 0]], coords={"d_well": np.array([0.3302, 0.6604]), "wob": np.array([20e3, 60e3])})
    ax = plots.regime_map(d, units={"d_well": "in"}).axes[0]
    assert ax.get_xlabel() == "well diameter D_w (in)"
    np.testing.assert_allclose(ax.get_xticks(), [13.0, 26.0])
    assert plots.regime_map(d).axes[0].get_xlabel() == "well diameter D_w (m)"


def test_regime_map_real(real_map, tmp_path):
    fig = plots.regime_map(real_map)
    assert_readable(fig)  # no text box over another (tests/_figures.py)
    codes = real_map.regime_code
    want = [REGIME_NAMES[c] for c in sorted(np.unique(codes))]
    if real_map.flags["backward_whirl"].any():  # the preset starts on the wall: marked cells
        want.append("backward whirl")
    assert _legend_names(fig.axes[0].get_legend()) == want
    fig.savefig(tmp_path / "map.png", dpi=80)
    assert (tmp_path / "map.png").stat().st_size > 5_000


def test_maps_reject_other_shapes():
    with pytest.raises(ValueError, match="2-D.*bifurcation"):
        plots.regime_map(known([0, 1, 2]))
    with pytest.raises(ValueError, match="`x` must be one of"):
        plots.regime_map(known(KNOWN_CODES), x="l_dp")
    with pytest.raises(ValueError, match="unknown metric"):
        plots.severity_maps(known(KNOWN_CODES), metrics=("nosuch",))
    with pytest.raises(TypeError, match="SweepResult"):
        plots.regime_map({"rpm": [1, 2]})


# -------------------------------------------------------------------------- severity maps


def test_severity_maps_known():
    res = known(KNOWN_CODES, backward=np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 0, 0]], bool))
    res.metrics["mse"][0, 0] = np.inf  # ROP = 0 at a successful point
    fig = plots.severity_maps(res)
    main = _main_axes(fig)
    assert len(main) == 6 and len(fig.axes) == 12  # six maps, six colour bars
    bars = [ax.get_ylabel() for ax in fig.axes if hasattr(ax, "_colorbar")]
    assert bars == ["off rock (%)", "severity (–)", "θ̇/Ω (–)", "into wall (% of c_w)", "ROP (m/h)", "MSE (MPa)"]
    for ax in main:
        assert UNIT.search(ax.get_xlabel()) and UNIT.search(ax.get_ylabel())
    titles = [ax.get_title(loc="left") for ax in main]
    assert titles[0] == "(a) time off the rock" and titles[4] == "(e) mean ROP"
    # Display units: ROP in m/h, fractions in %.
    pen = np.ma.filled(main[3].collections[0].get_array(), np.nan)
    np.testing.assert_allclose(np.nanmax(pen), 15.0)  # 0.15 of the clearance at the whirling points
    rop = np.ma.filled(main[4].collections[0].get_array(), np.nan)
    np.testing.assert_allclose(np.nanmax(rop), 3600 * np.nanmax(res.metrics["mean_rop"]))
    off = np.ma.filled(main[0].collections[0].get_array(), np.nan)
    np.testing.assert_allclose(np.nanmax(off), 100 * np.nanmax(res.metrics["off_rock_fraction"]))
    # Whirl ratio: diverging around 0, blank without wall contact.
    norm = main[2].collections[0].norm
    assert norm.vmin == -norm.vmax
    whirl = np.ma.filled(main[2].collections[0].get_array(), np.nan).reshape(3, 4)
    assert np.isnan(whirl[0, 0]) and whirl[0, 1] == pytest.approx(-0.8)  # rpm[1], wob[0]: backward whirl
    # Failed point hatched in every panel; the infinite MSE noted.
    for ax in main:
        assert sum(isinstance(c, PatchCollection) for c in ax.collections) == 1
    notes = [t.get_text() for t in main[5].texts]
    assert any("ROP = 0" in n for n in notes)


def test_severity_maps_real(real_map, tmp_path):
    fig = plots.severity_maps(real_map, metrics=("off_rock_fraction", "stuck_fraction", "max_r", "mse"))
    assert_readable(fig)  # no text box over another (tests/_figures.py)
    assert len(_main_axes(fig)) == 4
    fig.savefig(tmp_path / "sev.png", dpi=60)
    assert (tmp_path / "sev.png").stat().st_size > 5_000


# --------------------------------------------------------------------- bifurcation diagrams


def _dots(ax):
    """The peak dots of an axes (filled data-coordinate markers, not the rows)."""
    return [ln for ln in ax.lines if ln.get_marker() == "o" and ln.get_markersize() < 3
            and ln.get_linestyle() == "None" and ln.get_markerfacecolor() != "none"]


def _rings(ax):
    """The trough rings of an axes (hollow data-coordinate markers)."""
    return [ln for ln in ax.lines if ln.get_marker() == "o" and ln.get_markersize() < 3
            and ln.get_linestyle() == "None" and ln.get_markerfacecolor() == "none"]


def _expected_points(res, group, scale):
    """(x, y) a diagram must draw for `res.<group>` ("peaks" or "troughs"): every finite
    stored extremum at its point's coordinate, point by point, in plot units."""
    xs, ys = [], []
    c = np.asarray(res.coords[res.dims[0]], float)
    for i, row in enumerate(np.asarray(getattr(res, group)["z" if scale is None else scale[0]], float)):
        for v in row:
            if np.isfinite(v):
                xs.append(c[i])
                ys.append(v * (1e3 if scale is None else scale[1]))
    return np.array(xs), np.array(ys)


def _assert_drawn(line, res, group, variable="z", factor=1e3):
    x, y = _expected_points(res, group, (variable, factor))
    np.testing.assert_array_equal(np.asarray(line.get_xdata(), float), x)
    np.testing.assert_allclose(np.asarray(line.get_ydata(), float), y, rtol=1e-15)


def _row(ax, marker):
    """x values of the critical-vibration row drawn with `marker`, and its y (axes fraction)."""
    for ln in ax.lines:
        if ln.get_marker() == marker and ln.get_markersize() >= 3 and ln.get_transform() != ax.transData:
            return np.asarray(ln.get_xdata(), float), float(np.asarray(ln.get_ydata())[0])
    return np.array([]), None


def test_bifurcation_known():
    codes = [0, 1, 2, 5, -1]
    res = known(codes, backward=np.array([0, 0, 0, 1, 0], bool))
    fig = plots.bifurcation(res, "z")
    assert len(fig.axes) == 1
    ax = fig.axes[0]
    assert ax.get_xlabel() == "rotary speed Ω (rev/min)"
    assert ax.get_ylabel() == "extrema of bit displacement z (mm)"
    (dots,) = _dots(ax)
    (rings,) = _rings(ax)
    # The plotted arrays are the result's peaks and troughs, point by point, in mm.
    _assert_drawn(dots, res, "peaks")
    _assert_drawn(rings, res, "troughs")
    assert dots.get_color() == rings.get_markeredgecolor()  # one result: one colour, two symbols
    rpm = res.coords["rpm"]
    np.testing.assert_allclose(_row(ax, "v")[0], rpm[[1, 3]])  # bit-bounce
    np.testing.assert_allclose(_row(ax, "s")[0], rpm[[2]])  # stick-slip
    np.testing.assert_allclose(_row(ax, "o")[0], rpm[[3]])  # backward whirl
    np.testing.assert_allclose(_row(ax, "x")[0], rpm[[4]])  # failed
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:2] == ["peaks", "troughs"]
    assert "troughs (rings)" in fig.legends[0].get_title().get_text()
    assert {"z = −s_o (paper's bit-bounce flag)", "bit-bounce (bit off rock)", "stick-slip", "backward whirl",
            "failed point"} <= set(labels)
    assert "forward whirl" not in labels
    # The legend's proxies tell the two apart: filled dot, ring.
    h_pk, h_tr = fig.legends[0].legend_handles[:2]
    assert h_pk.get_markerfacecolor() != "none" and h_tr.get_markerfacecolor() == "none"


def test_bifurcation_extrema_option():
    res = known([0, 1, 2, 5, -1])
    # The paper's form: maxima only.
    fig = plots.bifurcation(res, "z", extrema="max")
    ax = fig.axes[0]
    assert ax.get_ylabel() == "peaks of bit displacement z (mm)"
    assert len(_dots(ax)) == 1 and _rings(ax) == []
    _assert_drawn(_dots(ax)[0], res, "peaks")
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[0] == "peaks" and "troughs" not in labels
    assert fig.legends[0].get_title().get_text().startswith("peaks: local maxima")
    # Minima only.
    fig = plots.bifurcation(res, "phi_dot", extrema="min")
    ax = fig.axes[0]
    assert ax.get_ylabel() == "troughs of bit speed φ̇ (rad/s)" and _dots(ax) == []
    _assert_drawn(_rings(ax)[0], res, "troughs", "phi_dot", 1.0)
    # Panels too; a bad value names the option.
    fig = plots.bifurcation_panels(res, ("z", "r"), extrema="max")
    assert all(_rings(a) == [] for a in fig.axes) and all(len(_dots(a)) == 1 for a in fig.axes)
    for bad in ("peaks", "", None):
        with pytest.raises(ValueError, match="`extrema` must be one of"):
            plots.bifurcation(res, "z", extrema=bad)
    with pytest.raises(ValueError, match="`extrema`"):
        plots.bifurcation_panels(res, extrema="maxima")


def test_bifurcation_overlay_up_down():
    up = known([0, 1, 1, 4], mode="continue")
    down = known([1, 1, 0, 0], mode="continue", reverse=True, seed=1)
    fig = plots.bifurcation([up, down], "phi_dot")
    assert len(fig.axes) == 1  # overlaid: up- and down-sweep detected
    ax = fig.axes[0]
    assert ax.get_ylabel() == "extrema of bit speed φ̇ (rad/s)"
    dots, rings = _dots(ax), _rings(ax)
    assert len(dots) == 2 and dots[0].get_color() != dots[1].get_color()
    assert [r.get_markeredgecolor() for r in rings] == [d.get_color() for d in dots]
    for line, res, group in ((dots[0], up, "peaks"), (rings[0], up, "troughs"),
                             (dots[1], down, "peaks"), (rings[1], down, "troughs")):
        _assert_drawn(line, res, group, "phi_dot", 1.0)
    rows = [ln for ln in ax.lines if ln.get_marker() == "v"]
    assert len(rows) == 2
    y_up, y_down = (float(np.asarray(r.get_ydata())[0]) for r in rows)
    assert y_up < 0.2 and y_down > 0.8  # up-sweep markers below the data, down-sweep above
    np.testing.assert_allclose(rows[0].get_xdata(), up.coords["rpm"][[1, 2]])
    np.testing.assert_allclose(rows[1].get_xdata(), down.coords["rpm"][[0, 1]])
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:4] == ["previous (up-sweep) peaks, markers below", "previous (up-sweep) troughs",
                          "previous (down-sweep) peaks, markers above", "previous (down-sweep) troughs"]
    fig = plots.bifurcation([up, down], "phi_dot", extrema="max")
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:2] == ["previous (up-sweep), markers below", "previous (down-sweep), markers above"]
    # Side by side on request: two axes sharing y.
    fig = plots.bifurcation([up, down], "phi_dot", layout="side", labels=["up", "down"])
    assert len(fig.axes) == 2 and [a.get_title(loc="left") for a in fig.axes] == ["up", "down"]
    assert fig.axes[0].get_ylim() == fig.axes[1].get_ylim()


def test_bifurcation_on_given_axes():
    res = known([0, 1, 2])
    fig = matplotlib.figure.Figure()
    ax = fig.subplots()
    assert plots.bifurcation(res, "r", ax=ax, title="mine") is fig
    assert ax.get_ylabel() == "extrema of radial displacement r (mm)" and ax.get_title(loc="left") == "mine"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("wall r = c_w = 76.2 mm" in s for s in labels)  # far above r ~ 1 mm: named, not drawn


def test_bifurcation_panels_real(real_map, real_up, tmp_path):
    reset = real_map.select(wob=55e3)  # the middle row, by value
    assert reset.dims == ("rpm",) and reset.meta["params"]["wob"] == 55e3
    fig = plots.bifurcation_panels([reset, real_up])
    assert_readable(fig)  # no text box over another (tests/_figures.py)
    assert len(fig.axes) == 6  # 3 variables × (reset, previous)
    titles = [ax.get_title(loc="left") for ax in fig.axes]
    assert titles == ["(a) axial, reset", "(a) axial, previous (up-sweep)",
                      "(b) torsional, reset", "(b) torsional, previous (up-sweep)",
                      "(c) lateral, reset", "(c) lateral, previous (up-sweep)"]
    ylabels = [ax.get_ylabel() for ax in fig.axes[::2]]
    assert ylabels == ["extrema of bit displacement z (mm)", "extrema of bit speed φ̇ (rad/s)",
                       "extrema of radial displacement r (mm)"]
    assert all(UNIT.search(s) for s in ylabels)
    assert fig.axes[-1].get_xlabel() == "rotary speed Ω (rev/min)"
    for i in range(0, 6, 2):  # each row shares its y range across the two columns
        assert fig.axes[i].get_ylim() == fig.axes[i + 1].get_ylim()
    # The dots and rings are the stored peaks and troughs.
    _assert_drawn(_dots(fig.axes[1])[0], real_up, "peaks")
    _assert_drawn(_rings(fig.axes[1])[0], real_up, "troughs")
    _assert_drawn(_rings(fig.axes[2])[0], reset, "troughs", "phi_dot", 1.0)
    fig.savefig(tmp_path / "bif.png", dpi=80)
    assert (tmp_path / "bif.png").stat().st_size > 10_000
    assert plt.get_fignums() == []  # nothing went through pyplot


def _level(ax, label):
    """The y (data units) of the horizontal reference line labelled `label`."""
    (ln,) = [ln for ln in ax.lines if ln.get_label() == label]
    y = np.asarray(ln.get_ydata(), float)
    assert np.ptp(y) == 0
    return float(y[0])


def test_bouncing_points_reach_the_bit_bounce_line(real_up):
    """The marker's claim is visible in its panel: at every point marked bit-bounce whose
    minimum z is below −s_o (the paper's flag), a plotted trough of z lies below the line
    z = −s_o; at every bouncing point one lies below +s_o (the bit leaves the rock only
    with z < s_o sin(n_b φ) <= s_o). With the maxima alone (the paper's form) this sweep
    shows no z below 2 mm where it bounces (the issue's finding)."""
    res = real_up
    s_o_mm = 1e3 * res.meta["params"]["s_o"]
    bounce = np.asarray(res.flags["bit_bounce"])
    paper = np.asarray(res.metrics["z_below_so"]) == 1
    assert bounce.sum() >= 2 and paper.sum() >= 1  # the sweep bounces (else the test proves nothing)
    fig = plots.bifurcation(res, "z")
    ax = fig.axes[0]
    assert _level(ax, "z = −s_o (paper's bit-bounce flag)") == pytest.approx(-s_o_mm, rel=1e-12)
    (rings,) = _rings(ax)
    _assert_drawn(rings, res, "troughs")
    x, y = np.asarray(rings.get_xdata(), float), np.asarray(rings.get_ydata(), float)
    rpm = np.asarray(res.coords["rpm"], float)
    marked, _ = _row(ax, "v")
    np.testing.assert_array_equal(marked, rpm[bounce])
    for i in np.flatnonzero(bounce):
        at = x == rpm[i]
        assert at.any() and y[at].min() < s_o_mm, (rpm[i], y[at])
        if paper[i]:
            assert y[at].min() < -s_o_mm, (rpm[i], y[at])
            # the lowest trough is the window's minimum z (a sample inside the window)
            assert y[at].min() == pytest.approx(1e3 * float(res.metrics["min_z"][i]), rel=1e-12)
    (dots,) = _dots(plots.bifurcation(res, "z", extrema="max").axes[0])
    xd, yd = np.asarray(dots.get_xdata(), float), np.asarray(dots.get_ydata(), float)
    assert all(yd[xd == rpm[i]].min() > 2.0 for i in np.flatnonzero(bounce))


def test_stuck_points_reach_the_stick_line(real_stick):
    """Points marked stick-slip have a plotted trough of φ̇ at or below stick_tol·Ω (the
    stick criterion; φ̇ = 0 is the panel's line), where their maxima stay above it."""
    res = real_stick
    stick = np.asarray(res.flags["stick_slip"])
    assert stick.any() and (~stick).any()
    ax = plots.bifurcation(res, "phi_dot").axes[0]
    assert _level(ax, "φ̇ = 0 (stick)") == 0.0
    (rings,) = _rings(ax)
    _assert_drawn(rings, res, "troughs", "phi_dot", 1.0)
    x, y = np.asarray(rings.get_xdata(), float), np.asarray(rings.get_ydata(), float)
    rpm = np.asarray(res.coords["rpm"], float)
    omega = rpm * 2 * np.pi / 60
    np.testing.assert_array_equal(_row(ax, "s")[0], rpm[stick])
    (dots,) = _dots(plots.bifurcation(res, "phi_dot", extrema="max").axes[0])
    xd, yd = np.asarray(dots.get_xdata(), float), np.asarray(dots.get_ydata(), float)
    for i in range(len(rpm)):
        at = x == rpm[i]
        if stick[i]:
            assert at.any() and y[at].min() <= 0.05 * omega[i], (rpm[i], y[at])
            assert yd[xd == rpm[i]].min() > 0.05 * omega[i]
        assert np.all(y[at] >= res.metrics["min_phi_dot"][i])  # troughs are samples of the window


def _curves(ax):
    """The metric curves of an axes (solid lines through every point)."""
    return [ln for ln in ax.lines if ln.get_linestyle() == "-" and ln.get_marker() == "o"]


def test_stick_slip_severity_against_rpm():
    up = known([0, 2, 2, -1, 1], mode="continue")
    down = known([2, 0, 0, 1, 3], mode="continue", reverse=True, seed=3)
    # Rows under the diagrams (Figs. 10-11): the severity of each result, as classify gives it, against rpm.
    fig = plots.bifurcation_panels([up, down], variables=("z", "r"), metrics=("stick_slip_severity",))
    assert len(fig.axes) == 3
    ax = fig.axes[-1]
    assert ax.get_title(loc="left").startswith("(c) stick-slip severity")
    assert ax.get_ylabel() == "severity (–)" and ax.get_xlabel() == "rotary speed Ω (rev/min)"
    assert fig.axes[1].get_xlabel() == ""  # only the bottom row names the axis
    lines = _curves(ax)
    assert len(lines) == 2
    for line, res in zip(lines, (up, down)):
        np.testing.assert_array_equal(line.get_xdata(), res.coords["rpm"])
        np.testing.assert_allclose(line.get_ydata(), res.metrics["stick_slip_severity"], rtol=1e-15)
    assert np.isnan(lines[0].get_ydata()[3])  # the failed point: a gap
    assert [ln.get_color() for ln in lines] == [d.get_color() for d in _dots(fig.axes[0])]
    # Side by side: one curve per column, shared y range.
    fig = plots.bifurcation_panels([up, down], variables=("z",), metrics=("stick_slip_severity", "mse"),
                                   layout="side")
    assert len(fig.axes) == 6
    np.testing.assert_allclose(_curves(fig.axes[3])[0].get_ydata(), down.metrics["stick_slip_severity"])
    np.testing.assert_allclose(_curves(fig.axes[5])[0].get_ydata(), 1e-6 * down.metrics["mse"])
    assert fig.axes[4].get_ylim() == fig.axes[5].get_ylim()
    # Alone, and with a reversed axis (a down-sweep stored from high to low rpm): sorted by rpm.
    rev = jd.SweepResult(dims=up.dims, axes=(up.axes[0][::-1],),
                         record=jax.tree_util.tree_map(lambda a: a[::-1], up.record), meta=up.meta)
    fig = plots.sweep_metric([rev])
    (line,) = _curves(fig.axes[0])
    np.testing.assert_array_equal(line.get_xdata(), up.coords["rpm"])
    np.testing.assert_allclose(line.get_ydata(), up.metrics["stick_slip_severity"], rtol=1e-15)
    fig = matplotlib.figure.Figure()
    ax = fig.subplots()
    assert plots.sweep_metric([up, down], "stuck_fraction", ax=ax, labels=["u", "d"]) is fig
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["u", "d"]
    np.testing.assert_allclose(_curves(ax)[1].get_ydata(), 100 * down.metrics["stuck_fraction"])
    with pytest.raises(ValueError, match="unknown metric 'nosuch'"):
        plots.bifurcation_panels(up, metrics=("nosuch",))
    with pytest.raises(ValueError, match="unknown metric"):
        plots.sweep_metric(up, "nosuch")
    with pytest.raises(ValueError, match="select"):
        plots.sweep_metric(known(KNOWN_CODES))


def test_bifurcation_rejects():
    with pytest.raises(ValueError, match="select"):
        plots.bifurcation(known(KNOWN_CODES))
    with pytest.raises(ValueError, match="`variable` must be one of"):
        plots.bifurcation(known([0, 1]), "theta")
    with pytest.raises(ValueError, match="same field"):
        plots.bifurcation([known([0, 1]), known([0, 1], coords={"wob": np.array([1e4, 2e4])})])
    with pytest.raises(ValueError, match="`labels`"):
        plots.bifurcation([known([0, 1]), known([1, 0])], labels=["one"])
    with pytest.raises(ValueError, match="at most 2"):
        plots.bifurcation([known([0, 1])] * 3, layout="overlay")


def test_sweep_result_select():
    res = known(KNOWN_CODES)
    row = res.select(wob=1)
    assert row.dims == ("rpm",) and row.shape == (4,)
    np.testing.assert_array_equal(row.regime_code, np.asarray(KNOWN_CODES)[:, 1])
    assert row.peaks["z"].shape == (4, 4) and row.y_final.shape == (4, 9)
    assert row.meta["selected"] == {"wob": 55e3} and row.meta["params"]["wob"] == 55e3
    col = res.select(rpm=33.0)  # nearest value: 33.33 rpm
    np.testing.assert_array_equal(col.regime_code, np.asarray(KNOWN_CODES)[1])
    with pytest.raises(ValueError, match="not swept"):
        res.select(l_dp=0)
    with pytest.raises(ValueError, match="out of range"):
        res.select(wob=3)


# --------------------------------------------------------------------- start in titles


def _flat(text: str) -> str:
    return " ".join(text.split())


def test_titles_name_the_start_once(real_map, real_up):
    """Every default sweep title says where its points start, once (the model is
    multistable: from the wall start a map has no safe cell)."""
    head = _flat(plots.regime_map(real_map).axes[0].get_title())
    assert head.startswith("Regime map, reset from the wall start: l_dp = 5000 m"), head
    sev = _flat(plots.severity_maps(real_map).get_suptitle())
    assert sev.startswith("Severity maps, reset from the wall start:"), sev
    bif = _flat(plots.bifurcation_panels(real_up).get_suptitle())
    assert bif.startswith("Bifurcation diagrams, previous (up-sweep) from the wall start:"), bif
    for text in (head, sev, bif):
        assert text.count("start") == 1, text
    steady = jd.sweep(jd.presets["bounce_whirl"].replace(start="steady"), {"rpm": [10.0, 45.0, 80.0]}, t1=T1,
                      t_transient=T_TR, mode="continue", progress=False)
    assert "previous (up-sweep) from the steady start:" in _flat(plots.bifurcation_panels(steady).get_suptitle())
    given = known(KNOWN_CODES)
    given.meta["config"].update(start="y0", y0_sha="abc")
    assert "reset from given start states (y0):" in _flat(plots.regime_map(given).axes[0].get_title())


def test_bit_bounce_marks_say_which_criterion():
    """The ▼ marker is the classifier's flag (bit off the rock), the dashed level the
    paper's (z < −s_o): the legend names each."""
    fig = plots.bifurcation(known([0, 1, 5, 0]), "z")
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "bit-bounce (bit off rock)" in labels and "z = −s_o (paper's bit-bounce flag)" in labels
    assert "bit-bounce" not in labels
    leg = plots.regime_map(known(KNOWN_CODES)).axes[0].get_legend()
    assert _flat(leg.get_title().get_text()) == "critical vibrations (bit-bounce: bit off rock)"
