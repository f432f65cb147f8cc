"""`jaxdrill.plots`: figures have the expected panels, labelled axes with units, and the
critical levels; the plotted arrays are the run's own (in the units of the labels), so a
panel drawing the wrong array fails; nothing goes through pyplot's global state."""

import re

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import types

import numpy as np
import pytest
from matplotlib.figure import Figure

import jaxdrill as jd
from _figures import assert_readable
from jaxdrill import plots

UNIT = re.compile(r"\((mm|mm/s|rad/s|rad|rad, mod 2π|s|kN|kN m)\)")


@pytest.fixture(scope="module")
def run():
    # The run test_cli.py also makes directly: one compilation serves both files.
    p = jd.presets["bounce_whirl"].replace(wob=50e3, start="steady")
    tr = jd.simulate(p, t1=10.0)
    return tr, p


@pytest.fixture(scope="module")
def wall_run():
    # Buckled BHA started against the wall (docs/model.md section 5's wall-contact check).
    p = jd.DrillString(lateral_stiffness="consistent")
    y0 = np.array(jd.initial_state(p))
    y0[0:4] = [0.078, 0.0, 0.0, 0.2]
    return jd.simulate(p, t1=4.0, y0=y0), p


def _labels(fig):
    return [(ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes]


def _curves(ax):
    """The data lines of an axes (reference lines from axhline/axvline have two points)."""
    return [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]


def _curve(ax, label=None):
    lines = [ln for ln in _curves(ax) if label is None or ln.get_label() == label]
    assert len(lines) == 1, [ln.get_label() for ln in _curves(ax)]
    return np.asarray(lines[0].get_xdata(), float), np.asarray(lines[0].get_ydata(), float)


def _assert_drawn(ax, x, y, label=None):
    """The axes' data line (with `label`) is exactly (x, y)."""
    xd, yd = _curve(ax, label)
    np.testing.assert_allclose(xd, x, rtol=1e-12, atol=0)
    np.testing.assert_allclose(yd, y, rtol=1e-12, atol=0)


def _shaded_spans(ax, label):
    """The x-intervals of the `fill_between` shading with `label`."""
    coll = [c for c in ax.collections if c.get_label() == label]
    assert len(coll) == 1, [c.get_label() for c in ax.collections]
    return [(p.vertices[:, 0].min(), p.vertices[:, 0].max()) for p in coll[0].get_paths() if len(p.vertices)]


def _assert_shaded_where(ax, label, t, mask):
    """Every save time where `mask` holds is shaded; no other lies strictly inside a span."""
    spans = _shaded_spans(ax, label)
    tol = 1e-9
    inside = np.array([any(lo - tol <= ti <= hi + tol for lo, hi in spans) for ti in t])
    strictly = np.array([any(lo + tol < ti < hi - tol for lo, hi in spans) for ti in t])
    assert np.all(inside[mask]) and not np.any(strictly[~mask])


def test_phase_portraits(run):
    tr, p = run
    fig = plots.phase_portraits(tr, p, t_transient=5.0)
    assert_readable(fig)  # no text box over another (tests/_figures.py)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 4
    for ax in fig.axes:
        assert UNIT.search(ax.get_xlabel()), ax.get_xlabel()
        assert UNIT.search(ax.get_ylabel()), ax.get_ylabel()
    (xa, ya), (xb, yb), (xc, yc), (xd, yd) = _labels(fig)
    assert "z (mm)" in xa and "ż (mm/s)" in ya
    assert "φ_rt − φ (rad)" in xb and "φ̇ (rad/s)" in yb
    assert "r (mm)" in xc and "ṙ (mm/s)" in yc
    assert "θ" in xd and "θ̇ (rad/s)" in yd
    # The plotted arrays are the run's, over t ≥ t_transient, in the units of the labels.
    d = tr.to_dict()
    w = d["t"] >= 5.0
    ax_a, ax_b, ax_c, ax_d = fig.axes
    _assert_drawn(ax_a, 1e3 * d["z"][w], 1e3 * d["z_dot"][w])
    _assert_drawn(ax_b, d["phi_rt"][w] - d["phi"][w], d["phi_dot"][w])
    _assert_drawn(ax_c, 1e3 * d["r"][w], 1e3 * d["r_dot"][w])
    th, thd = _curve(ax_d)  # θ mod 2π with NaN where it wraps, so no line crosses the panel
    keep = ~np.isnan(th)
    np.testing.assert_allclose(th[keep], np.mod(np.unwrap(np.arctan2(d["y"], d["x"]))[w], 2 * np.pi), rtol=1e-12)
    np.testing.assert_allclose(thd[keep], d["theta_dot"][w], rtol=1e-12)
    wraps = np.count_nonzero(np.abs(np.diff(np.mod(d["theta"][w], 2 * np.pi))) > np.pi)
    assert np.count_nonzero(~keep) == wraps > 0 and np.array_equal(np.isnan(thd), ~keep)
    # Reference levels at their values: z = −s_o (mm), Ω (rad/s) on (b) and (d).
    assert any(np.allclose(ln.get_xdata(), -1e3 * float(p.s_o)) for ln in ax_a.get_lines())
    omega = 2 * np.pi * float(p.rpm) / 60
    for ax in (ax_b, ax_d):
        assert any(np.allclose(ln.get_ydata(), omega) for ln in ax.get_lines())
    legend_text = " ".join(t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts())
    for level in ("z = −s_o", "φ̇ = 0", "θ̇ = Ω", "θ̇ = 0"):
        assert level in legend_text
    # The wall is far from this orbit: noted as off scale rather than squashing the panel.
    assert any("c_w" in t.get_text() and "off scale" in t.get_text() for t in fig.axes[2].get_legend().get_texts())
    # The regime box names what classify found over the drawn window.
    reg = jd.classify(tr, p, t_transient=5.0)
    box = " ".join(t.get_text() for t in fig.texts)
    assert ("bit-bounce" in box) == bool(reg.bit_bounce)
    fig.canvas.draw()  # renders without error


def test_time_histories(run):
    tr, p = run
    reg = jd.classify(tr, p, t_transient=5.0)
    fig = plots.time_histories(tr, p, t_transient=5.0, regime=reg)
    assert_readable(fig)  # no text box over another (tests/_figures.py)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 6
    ylabels = [ax.get_ylabel() for ax in fig.axes]
    assert ylabels == ["z (mm)", "φ̇ (rad/s)", "r (mm)", "θ̇ (rad/s)", "F_ob (kN)", "T_ob (kN m)"]
    assert fig.axes[-1].get_xlabel() == "time t (s)"
    # One shared time axis.
    assert all(ax.get_xlim() == fig.axes[0].get_xlim() for ax in fig.axes)
    legend = " ".join(t.get_text() for t in fig.axes[0].get_legend().get_texts())
    assert "transient" in legend and "z = −s_o" in legend
    if bool(reg.bit_bounce):
        assert "off rock" in legend
    # Every panel draws the run's own arrays against t, in the units of its label.
    d = tr.to_dict()
    t = d["t"]
    ax_z, ax_p, ax_r, ax_th, ax_f, ax_t = fig.axes
    _assert_drawn(ax_z, t, 1e3 * d["z"])
    _assert_drawn(ax_p, t, d["phi_dot"], "bit φ̇")
    _assert_drawn(ax_p, t, d["omega"], "table Ω(t)")
    _assert_drawn(ax_r, t, 1e3 * d["r"])
    _assert_drawn(ax_th, t, d["theta_dot"], "whirl θ̇")
    _assert_drawn(ax_f, t, 1e-3 * d["F_ob"])
    _assert_drawn(ax_t, t, 1e-3 * d["T_ob"])
    # Shading where the bit is off the rock and where it is stuck.
    assert np.any(d["p_b"] <= 0)
    _assert_shaded_where(ax_z, "bit off rock (p_b ≤ 0)", t, d["p_b"] <= 0)
    if np.any(d["phi_dot"] <= 0.05 * d["omega"]):
        _assert_shaded_where(ax_p, "stuck (φ̇ ≤ 0.05 Ω)", t, d["phi_dot"] <= 0.05 * d["omega"])
    fig.canvas.draw()


def test_time_histories_surface(run):
    tr, p = run
    fig = plots.time_histories(tr, p, t_transient=5.0, surface=True, window=(2.0, 8.0))
    assert_readable(fig)  # no text box over another (tests/_figures.py)
    d = tr.to_dict()
    w = (d["t"] >= 2.0) & (d["t"] <= 8.0)
    # By hand: k_t (eq. 18) and k_a (eq. 17) from the pipe's geometry.
    area, polar = float(p.d_dp_out) ** 2 - float(p.d_dp_in) ** 2, float(p.d_dp_out) ** 4 - float(p.d_dp_in) ** 4
    k_a = float(p.E) * np.pi * area / (4 * float(p.l_dp))
    k_t = float(p.G) * np.pi * polar / (32 * float(p.l_dp))
    ax_f, ax_t = fig.axes[4:]
    assert ax_f.get_ylabel() == "force (kN)" and ax_t.get_ylabel() == "torque (kN m)"
    _assert_drawn(ax_f, d["t"][w], 1e-3 * d["F_ob"][w], "bit F_ob")
    _assert_drawn(ax_f, d["t"][w], 1e-3 * (d["wob"][w] - k_a * d["z"][w]), "surface W_ob − k_a z")
    _assert_drawn(ax_t, d["t"][w], 1e-3 * d["T_ob"][w], "bit T_ob")
    _assert_drawn(ax_t, d["t"][w], 1e-3 * k_t * (d["phi_rt"][w] - d["phi"][w]), "surface k_t (φ_rt − φ)")


def test_spectra(run):
    tr, p = run
    fig = plots.spectra(tr, p, t_transient=5.0)
    assert_readable(fig)  # no text box over another (tests/_figures.py)
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    ax_z, ax_p = fig.axes
    assert ax_z.get_ylabel() == "amplitude of z (mm)" and ax_p.get_ylabel() == "amplitude of φ̇ (rad/s)"
    assert ax_p.get_xlabel() == "frequency f (Hz)"
    # The drawn spectra are those of the run's z (in mm) and φ̇ over t ≥ 5 s, f > 0 up to fmax.
    fmax = ax_p.get_xlim()[1]
    for ax, name, scale in ((ax_z, "z", 1e3), (ax_p, "phi_dot", 1.0)):
        f, a = jd.spectrum(tr, name, t_transient=5.0)
        sel = (f > 0) & (f <= fmax)
        _assert_drawn(ax, f[sel], scale * a[sel])
    # A hand check of the data: the window's z has an amplitude near its largest bin.
    z = np.asarray(tr.z)[np.asarray(tr.t) >= 5.0]
    assert 1e3 * np.ptp(z) / 2 > np.max(_curve(ax_z)[1]) > 1e3 * np.std(z) * 0.3
    # Vertical lines at the natural frequencies, computed here by hand from the coefficients.
    c = jd.derive(p)
    two_pi = 2 * np.pi
    omega = two_pi * float(p.rpm) / 60
    expect = {
        "axial_free": np.sqrt(float(c.k_a) / float(c.m_a)) / two_pi,
        "axial_rock": np.sqrt((float(c.k_a) + float(p.k_c)) / float(c.m_a)) / two_pi,
        "torsional": np.sqrt(float(c.k_t) / float(c.J)) / two_pi,
        "table": omega / two_pi,
        "lobes": float(p.n_b) * omega / two_pi,
    }
    for ax in (ax_z, ax_p):
        marks = {ln.get_gid(): ln.get_xdata()[0] for ln in ax.get_lines() if ln.get_gid()}
        for key, v in expect.items():
            assert marks[key] == pytest.approx(v, rel=1e-9), key
        assert "lateral" in marks and marks["lateral"] < marks["torsional"]
    legend = " ".join(t.get_text() for t in fig.legends[0].get_texts())
    assert f"{expect['torsional']:.3g} Hz" in legend and "n_b Ω/2π" in legend
    assert "Δf = 0.2 Hz" in fig.texts[0].get_text()  # 5 s window
    fig.canvas.draw()
    with pytest.raises(ValueError, match="fmax"):
        plots.spectra(tr, p, t_transient=5.0, fmax=0.01)
    fig = plots.spectra(tr, p, window=(2.0, 8.0), fmax=2.0)
    assert fig.axes[1].get_xlim()[1] == pytest.approx(2.0)
    f, a = jd.spectrum(tr, "phi_dot", t_transient=2.0, t_end=8.0)
    sel = (f > 0) & (f <= 2.0)
    _assert_drawn(fig.axes[1], f[sel], a[sel])


def test_wall_contact_drawn(wall_run):
    tr, p = wall_run
    fig = plots.phase_portraits(tr, p, t_transient=0.0)
    legend = " ".join(t.get_text() for t in fig.axes[2].get_legend().get_texts())
    assert "r = c_w = 76.2 mm" in legend
    c_w_mm = 1e3 * (float(p.d_well) - float(p.d_co_out)) / 2
    lo, hi = fig.axes[2].get_xlim()
    assert lo < c_w_mm < hi
    fig = plots.time_histories(tr, p, t_transient=0.0)
    legend = " ".join(t.get_text() for t in fig.axes[2].get_legend().get_texts())
    assert "wall contact" in legend and "c_w" in legend


def test_window(run):
    tr, p = run
    fig = plots.time_histories(tr, p, window=(2.0, 5.0))
    lo, hi = fig.axes[0].get_xlim()
    assert lo == pytest.approx(2.0) and hi == pytest.approx(5.0)
    fig = plots.phase_portraits(tr, p, window=(2.0, 5.0), title="custom")
    title = fig.texts[0].get_text()  # the suptitle
    assert title.startswith("custom") and "t = 2..5 s" in title
    with pytest.raises(ValueError, match="window"):
        plots.phase_portraits(tr, p, window=(20.0, 30.0))
    with pytest.raises(ValueError, match="window"):
        plots.time_histories(tr, p, window=(5.0, 2.0))


def test_plot_schedule_draws_the_run(run):
    # The figure draws the trajectory it is given, whatever schedule produced it: so the
    # module's run serves, with a hand-made schedule (one ramp, 3 to 5 s) and stage records.
    tr, p = run
    schedule = jd.Schedule(rpm=[40.0, 20.0], wob=[50e3, 50e3], t_switch=[3.0], ramp=2.0)
    def stage(k, a, b, off, w):  # the fields the figure reads; the record's regime by its metrics
        return jd.optimise.Stage(index=k, t_start=a, t_end=b, window=w, rpm=40.0, wob=50e3, max_wob=50e3,
                                 regime=types.SimpleNamespace(metrics={"off_rock_fraction": off}))
    stages = [stage(0, 0.0, 3.0, 0.25, (1.5, 3.0)), stage(1, 5.0, 10.0, 0.0, (7.5, 10.0))]
    before = plt.get_fignums()
    fig = plots.plot_schedule(p, schedule, tr, stages=stages)
    assert_readable(fig)  # no text box over another (tests/_figures.py)
    assert plt.get_fignums() == before
    ax_s, ax_z, ax_p, ax_r, ax_f, ax_w = fig.axes  # the five panels, then W_ob's twin axis
    t, om = np.asarray(tr.t), np.asarray(tr.omega)
    _assert_drawn(ax_s, t, om * 60 / (2 * np.pi))  # rev/min
    _assert_drawn(ax_w, t, np.asarray(tr.wob) / 1e3)  # kN
    _assert_drawn(ax_z, t, 1e3 * np.asarray(tr.z))  # mm
    (phid, table) = _curves(ax_p)
    np.testing.assert_allclose(phid.get_ydata(), np.asarray(tr.phi_dot), rtol=1e-12, atol=0)
    np.testing.assert_allclose(table.get_ydata(), om, rtol=1e-12, atol=0)
    _assert_drawn(ax_r, t, 1e3 * np.asarray(tr.r))
    _assert_drawn(ax_f, t, np.asarray(tr.F_ob) / 1e3)
    for ax, unit in ((ax_s, "rev/min"), (ax_w, "kN"), (ax_z, "mm"), (ax_p, "rad/s"), (ax_r, "mm"), (ax_f, "kN")):
        assert f"({unit})" in ax.get_ylabel()
    # z = −s_o; the ramp's start and end dotted on every panel
    levels = [float(ln.get_ydata()[0]) for ln in ax_z.get_lines() if len(ln.get_xdata()) == 2 and ln.get_ls() == "--"]
    assert levels == [pytest.approx(-1e3 * float(p.s_o))]
    for ax in (ax_s, ax_z, ax_p, ax_r, ax_f):
        xs = sorted(float(ln.get_xdata()[0]) for ln in ax.get_lines() if ln.get_ls() == ":")
        assert xs == [3.0, 5.0]
    # each stage's off-rock share over the z panel, at its middle
    texts = {t_.get_text(): t_.get_position()[0] for t_ in ax_z.texts}
    assert texts == {"off rock 25%": 1.5, "off rock 0%": 7.5}
    # the off-rock spans cover every save time with p_b <= 0 and none strictly inside has p_b > 0
    off = np.asarray(tr.p_b) <= 0
    assert off.any() and not off.all()
    spans = [(r.get_x(), r.get_x() + r.get_width()) for r in ax_z.patches]
    inside = np.array([any(a <= ti <= b for a, b in spans) for ti in t])
    strictly = np.array([any(a < ti < b for a, b in spans) for ti in t])
    assert np.all(inside[off]) and not np.any(strictly[~off])
    # the classification windows shaded on the schedule panel
    assert sorted((r.get_x(), r.get_x() + r.get_width()) for r in ax_s.patches) == [(1.5, 3.0), (7.5, 10.0)]


def test_no_pyplot_state(run):
    tr, p = run
    before = plt.get_fignums()
    plots.phase_portraits(tr, p, t_transient=5.0)
    plots.time_histories(tr, p, t_transient=5.0, surface=True)
    plots.spectra(tr, p, t_transient=5.0)
    assert plt.get_fignums() == before


def test_bad_inputs(run):
    tr, p = run
    with pytest.raises(TypeError, match="Trajectory"):
        plots.phase_portraits(np.zeros(3), p)
    with pytest.raises(TypeError, match="DrillString"):
        plots.time_histories(tr, {"rpm": 30})
    with pytest.raises(TypeError, match="Trajectory"):
        plots.spectra(np.zeros(3), p)
