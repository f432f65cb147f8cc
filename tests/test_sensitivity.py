"""`jd.sensitivities`: reverse-mode gradients against central finite differences of the
same measures, the measures against the means of `smooth_terms` over a plain `simulate`
after the transient, argument errors, and its figure (`plots.sensitivity_bars`)."""

import io

import numpy as np
import pytest

import jaxdrill as jd
from _figures import assert_readable
from jaxdrill import plots
from jaxdrill.analysis import ObjectiveWeights, smooth_terms
from jaxdrill.solve import SMOOTH

_FIELDS = ("wob", "rpm", "tau", "l_dp")
_TIGHT = dict(solver="dopri8", rtol=1e-11, atol=1e-13)
# t_transient = 1 s of a 3 s run: the measured part (2 s) differs from the discarded one,
# so a window length taken for the transient (or back) shows in the reference test. The
# step budget is the one a 3 s run gets by default (400 per second + 2000), given here so
# that the 4 s run below (the same 201 saves) shares the compiled function.
_KW = dict(t1=3.0, t_transient=1.0, save_dt=0.01, max_steps=3200, **_TIGHT)


@pytest.fixture(scope="module")
def point():
    # bounce_whirl leaves the rock within the first second: bounce > 0 with a gradient; from
    # its wall start the collars press on the wall, so the whirl measure is > 0 too.
    return jd.presets["bounce_whirl"].replace(eps=100.0, tau=10.0, start="wall")


@pytest.fixture(scope="module")
def sens(point):
    return jd.sensitivities(point, fields=_FIELDS, **_KW)


def _fd(point, field, h):
    v = float(getattr(point, field))
    # the same fields as `sens`, so one compiled function serves every call
    hi = jd.sensitivities(point.replace(**{field: v + h}), fields=_FIELDS, **_KW).values
    lo = jd.sensitivities(point.replace(**{field: v - h}), fields=_FIELDS, **_KW).values
    return {m: (hi[m] - lo[m]) / (2 * h) for m in hi}


@pytest.mark.parametrize("field,h", [("wob", 5.0), ("rpm", 1e-3), ("tau", 1e-3), ("l_dp", 0.05)])
def test_gradient_matches_central_differences(point, sens, field, h):
    assert 0.0 < sens.values["bounce"] < 1.0
    assert sens.values["whirl"] > 0.0
    fd = _fd(point, field, h)
    for m in ("bounce", "whirl"):
        g = sens.gradient[m][field]
        assert g != 0.0
        assert g == pytest.approx(fd[m], rel=1e-4, abs=1e-12), (m, field, g, fd[m])


def test_scaled_and_ranking(sens, point):
    for f in sens.fields:
        assert sens.scaled["bounce"][f] == pytest.approx(float(getattr(point, f)) * sens.gradient["bounce"][f])
    ranked = sens.ranked("bounce")
    mags = [abs(v) for _, v in ranked]
    assert mags == sorted(mags, reverse=True) and len(ranked) == len(_FIELDS)
    assert "bounce" in sens.table("bounce")


def test_measures_are_means_after_the_transient(point, sens):
    # The same run through the public forward path (smooth contact, the same tolerances),
    # saved over t_transient <= t <= t1: the measures are the means of its smooth terms.
    t1, t_tr, dt = _KW["t1"], _KW["t_transient"], _KW["save_dt"]
    ts = np.linspace(t_tr, t1, int(round((t1 - t_tr) / dt)) + 1)
    tr = jd.simulate(point, t1=t1, ts=ts, settings=SMOOTH, **_TIGHT)
    terms = smooth_terms(tr.ys, tr.omega, point, ObjectiveWeights())
    for m, v in zip(("bounce", "stick_slip", "whirl"), terms):
        assert sens.values[m] == pytest.approx(float(np.mean(v)), rel=1e-7, abs=1e-15), m
    assert sens.settings["t1"] == t1 and sens.settings["t_transient"] == t_tr
    assert "window" not in sens.settings


def test_default_transient_is_the_package_rule(point):
    # min(100 s, t1/2): 2 s of a 4 s run; given explicitly, the same numbers.
    kw = {k: v for k, v in _KW.items() if k not in ("t1", "t_transient")}
    s = jd.sensitivities(point, fields=_FIELDS, t1=4.0, **kw)
    assert s.settings["t_transient"] == jd.analysis.default_t_transient(4.0) == 2.0
    given = jd.sensitivities(point, fields=_FIELDS, t1=4.0, t_transient=2.0, **kw)
    assert given.values == s.values and given.gradient == s.gradient


def test_every_field_by_default():
    s = jd.sensitivities(jd.presets["normal"], **_KW)  # same settings: no new compilation
    assert set(s.fields) == set(jd.DrillString().to_dict()) - {"lateral_stiffness", "start", "pipe_segments", "n_b", "top_drive", "k_w"}
    assert all(np.isfinite(v) for m in s.gradient for v in s.gradient[m].values())


@pytest.mark.parametrize("kw,match", [
    (dict(t1=-1.0), "t1"), (dict(t1=2.0, t_transient=2.0), "t_transient"),
    (dict(t_transient=-0.5), "t_transient"), (dict(t_transient="late"), "t_transient"),
    (dict(t1=2.0, t_transient=1.0, save_dt=1.5), "save_dt"), (dict(fields=("nope",)), "fields"),
    (dict(y0=[0.0] * 3), "y0"), (dict(save_dt=0.0), "save_dt"),
    (dict(window=1.0), "window"),  # the old name of t_transient's complement: no alias
])
def test_bad_arguments(kw, match):
    with pytest.raises(ValueError, match=match):
        jd.sensitivities(jd.presets["normal"], **kw)


def test_batched_point_refused():
    with pytest.raises(ValueError, match="single operating point"):
        jd.sensitivities(jd.DrillString(rpm=np.array([20.0, 30.0])))


def test_noise_floor_not_ranked_and_bars_are_the_data():
    # Hand-made result: bounce is real, stick-slip is round-off (the 4e-22), whirl zero.
    import matplotlib.pyplot as plt

    from jaxdrill.analysis.sensitivity import SENSITIVITY_FLOOR, Sensitivities

    scaled = {"bounce": {"wob": 0.3, "rpm": -0.1, "tau": 1e-12},
              "stick_slip": {"wob": 4e-22, "rpm": -1e-23, "tau": 0.0},
              "whirl": {"wob": 0.0, "rpm": 0.0, "tau": 0.0}}
    s = Sensitivities(values={"bounce": 0.25, "stick_slip": 4e-22, "whirl": 3e-29}, gradient=scaled,
                      scaled=scaled, fields=("wob", "rpm", "tau"), params={}, settings={})
    assert s.floor == SENSITIVITY_FLOOR
    assert not s.negligible("bounce") and s.negligible("stick_slip") and s.negligible("whirl")
    assert "negligible" in s.table("stick_slip") and "wob" not in s.table("stick_slip")
    assert f"{SENSITIVITY_FLOOR:g}" in s.table("bounce") and "wob" in s.table("bounce")
    before = plt.get_fignums()
    fig = plots.sensitivity_bars(s)
    assert_readable(fig)  # no text box over another (tests/_figures.py)
    assert plt.get_fignums() == before  # built as a Figure, not through pyplot
    from matplotlib.figure import Figure

    assert isinstance(fig, Figure)
    bars = fig.axes[0].patches  # bounce: one bar per field, smallest at the bottom
    widths = [b.get_width() for b in bars]
    assert widths == [1e-12, -0.1, 0.3]
    assert [t.get_text() for t in fig.axes[0].get_yticklabels()] == ["tau", "rpm", "wob"]
    for a in fig.axes[1:3]:
        assert not a.patches and "negligible" in a.texts[0].get_text()
    assert f"{SENSITIVITY_FLOOR:g}" in fig.axes[0].get_xlabel()
    fig.savefig(io.BytesIO(), format="png")  # renders without pyplot
    with pytest.raises(ValueError, match="measures"):
        plots.sensitivity_bars(s, measures=("nope",))
    with pytest.raises(TypeError, match="Sensitivities"):
        plots.sensitivity_bars(s.scaled)
    assert not hasattr(s, "plot")  # one convention: the figure is a function of jaxdrill.plots
    # Into given axes, two measures in the order asked, the top 1 bar only.
    fig = Figure()
    axs = fig.subplots(1, 2)
    assert plots.sensitivity_bars(s, measures=("whirl", "bounce"), top=1, ax=axs) is fig
    assert "negligible" in axs[0].texts[0].get_text() and not axs[0].patches
    assert [b.get_width() for b in axs[1].patches] == [0.3]
    assert axs[1].get_title() == "bounce = 0.25"
