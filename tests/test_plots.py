"""`jaxdrill.plots`: figures have the expected panels, labelled axes with units, and the
critical levels; nothing goes through pyplot's global state."""

import re

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.figure import Figure

import jaxdrill as jd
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


def test_phase_portraits(run):
    tr, p = run
    fig = plots.phase_portraits(tr, p, t_transient=5.0)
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
    legend_text = " ".join(t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts())
    for level in ("z = −s_o", "φ̇ = 0", "θ̇ = Ω", "θ̇ = 0"):
        assert level in legend_text
    # The wall is far from this orbit: noted as off scale rather than squashing the panel.
    assert any("c_w" in t.get_text() for t in fig.axes[2].texts)
    # The regime box names what classify found over the drawn window.
    reg = jd.classify(tr, p, t_transient=5.0)
    box = " ".join(t.get_text() for t in fig.texts)
    assert ("bit-bounce" in box) == bool(reg.bit_bounce)
    fig.canvas.draw()  # renders without error


def test_time_histories(run):
    tr, p = run
    reg = jd.classify(tr, p, t_transient=5.0)
    fig = plots.time_histories(tr, p, t_transient=5.0, regime=reg)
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
    fig.canvas.draw()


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


def test_no_pyplot_state(run):
    tr, p = run
    before = plt.get_fignums()
    plots.phase_portraits(tr, p, t_transient=5.0)
    plots.time_histories(tr, p, t_transient=5.0)
    assert plt.get_fignums() == before


def test_bad_inputs(run):
    tr, p = run
    with pytest.raises(TypeError, match="Trajectory"):
        plots.phase_portraits(np.zeros(3), p)
    with pytest.raises(TypeError, match="DrillString"):
        plots.time_histories(tr, {"rpm": 30})
