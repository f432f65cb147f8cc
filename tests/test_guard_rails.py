"""Inputs the model cannot represent (issue 20 item 1) and the penalty contacts' depths
(item 2): plausible ranges and their one warning, the relations that raise, the static
buckling check against a numpy version of eq. 17, 19, 20 written here, the record's
`implausible` bitmask, and the wall-penetration warning."""

import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill.model import PLAUSIBLE, implausible_fields, static_lateral_stiffness
from jaxdrill.analysis import WALL_PENETRATION_LIMIT
from jaxdrill.analysis.regime import warn_wall_penetration


def _plausibility_warnings(**fields):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        p = jd.DrillString(**fields)
    return p, [w for w in caught if issubclass(w.category, jd.PlausibilityWarning)]


def test_every_field_has_a_range_holding_the_paper_values_and_a_source():
    assert set(PLAUSIBLE) == set(jd.PARAMETER_INFO)
    cases = [jd.DrillString(), *jd.presets.values()]
    for name, info in jd.PARAMETER_INFO.items():
        lo, hi = info.plausible
        assert lo < hi and info.source, name
        for p in cases:
            assert lo <= float(getattr(p, name)) <= hi, (name, float(getattr(p, name)))
    # the ranges the paper's figures sweep (rpm 10-80, wob 22-89 kN, l_dp 100-10 000 m, 15-26 in wells)
    _, caught = _plausibility_warnings(rpm=10.0, wob=88.96e3, l_dp=10_000.0, d_well=26 * 0.0254)
    assert not caught, caught[0].message


@pytest.mark.parametrize("fields, words", [
    ({"rpm": 1e5}, ["rpm = 100000 rev/min", "[1, 300]"]),
    ({"k_c": 1e3}, ["k_c = 1000 N/m", "[1e+06, 1e+10]"]),
    ({"rpm": 400.0, "s_o": 0.02}, ["rpm = 400", "s_o = 0.02 m", "[0, 0.01]"]),
])
def test_one_warning_names_each_field_value_and_range(fields, words):
    p, caught = _plausibility_warnings(**fields)
    assert len(caught) == 1
    text = str(caught[0].message)
    for w in words:
        assert w in text, (w, text)
    assert caught[0].filename == __file__  # attributed to the caller's line, not the package's
    assert implausible_fields(p.implausible()) == [n for n in jd.PARAMETER_INFO if n in fields]
    assert not _plausibility_warnings()[1]


def test_eccentricity_must_fit_inside_the_clearance():
    c_w = (0.3810 - 0.2286) / 2  # 76.2 mm
    with pytest.raises(ValueError, match=r"`e_o`.*76\.2 mm.*e_o = 100\.0 mm"):
        jd.DrillString(e_o=0.1)
    with pytest.raises(ValueError, match="e_o"):
        jd.DrillString(e_o=c_w)
    jd.DrillString(e_o=0.99 * c_w)  # allowed (and implausible: > 50 mm)
    with pytest.raises(ValueError, match="d_dp_out"):
        jd.DrillString(d_well=0.15, d_co_out=0.12, d_co_in=0.05, e_o=0.005)


def _np_static_k_r(form, wob):
    """eq. 19 at the static bit load with the defaults, from eq. 6-9, 17, 20 in numpy."""
    E, L, De, Di = 210e9, 300.0, 0.2286, 0.0762
    k_a = E * math.pi * (0.1683**2 - 0.1358**2) / (4 * 2000.0)
    k_c, r_w, om = 2.5e7, 0.381 / 2, 30 * 2 * math.pi / 60
    F = k_c * wob / (k_a + k_c)
    f = 2 / math.pi * math.atan(100.0 * om) * ((0.35 - 0.30) / (1 + 10.0 * om) + 0.30)
    rop = max(1.35e-8 * wob * math.sqrt(om) - 1.9e-4, 0.0)
    cut = 0.1 * math.sqrt(0.381 * (2 * math.pi * rop / om) / 2)
    T = F * (2 / 3 * r_w * f + cut)
    EI = E * math.pi * (De**4 - Di**4) / 64
    if form == "paper":
        return EI * math.pi**4 / (2 * L**2) - T * math.pi**3 / (2 * L**3) - F * math.pi**2 / (2 * L)
    return EI * math.pi**4 / (2 * L**3) - T * math.pi**3 / (2 * L**2) - F * math.pi**2 / (2 * L)


def test_static_lateral_stiffness_matches_numpy_and_the_buckling_limit():
    for form in ("paper", "consistent"):
        for wob in (0.0, 44.763e3, 3e5):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                p = jd.DrillString(lateral_stiffness=form, wob=wob)
            assert float(static_lateral_stiffness(p)) == pytest.approx(_np_static_k_r(form, wob), rel=1e-12)
    # the printed form buckles between 0.94 and 0.95 MN: a ValueError above, a warning below
    assert _np_static_k_r("paper", 0.94e6) > 0 > _np_static_k_r("paper", 0.95e6)
    with pytest.raises(ValueError, match=r"k_r of eq\. 19 \('paper' form\).*buckles"):
        jd.DrillString(wob=0.95e6)
    _, caught = _plausibility_warnings(wob=0.94e6)
    assert len(caught) == 1 and "wob" in str(caught[0].message)
    # the consistent form is buckled at the defaults (k_r = -663 N/m): warned, not refused
    _, caught = _plausibility_warnings(lateral_stiffness="consistent")
    assert len(caught) == 1 and "buckles" in str(caught[0].message)


def test_relations_make_a_traced_lane_invalid():
    base = jd.DrillString()
    e_o = jnp.array([0.0127, 0.1, 0.0127])
    wob = jnp.array([44.763e3, 44.763e3, 2e6])
    ok = jax.vmap(lambda e, w: jd.DrillString(e_o=e, wob=w).is_valid())(e_o, wob)
    assert ok.tolist() == [True, False, False]
    bits = jax.vmap(lambda r: base.replace(rpm=r).implausible())(jnp.array([30.0, 1e5]))
    assert implausible_fields(bits[0]) == [] and implausible_fields(bits[1]) == ["rpm"]


def test_wall_penetration_warning_limit():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warn_wall_penetration(np.array([0.02, WALL_PENETRATION_LIMIT, np.nan]))  # at the limit: quiet
        warn_wall_penetration(np.array([0.05, 0.239, np.nan]), "this sweep")
    assert len(caught) == 1 and issubclass(caught[0].category, jd.PenetrationWarning)
    text = str(caught[0].message)
    assert "23.9% of the clearance" in text and "1 of 3 points" in text and "limit 10%" in text


def test_penetrations_and_warning_of_a_whirl(runs):
    """The 5 s wall-contact reference run (consistent form, started into the wall): the
    record's depths equal those of its states, and classify warns where they pass 10 %."""
    from conftest import case_params

    tr = runs.jaxdrill("wall_contact")
    p, _, _ = case_params("wall_contact")
    c_w = (0.3810 - 0.2286) / 2
    w = np.asarray(tr.t) >= 1.0
    r = np.hypot(np.asarray(tr.ys)[:, 0], np.asarray(tr.ys)[:, 1])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        reg = jd.classify(tr, p, t_transient=1.0)
    pen = float(reg.metrics["max_wall_penetration"])
    assert pen == pytest.approx(max(r[w].max() - c_w, 0.0), rel=1e-12) and pen > 0
    assert float(reg.metrics["wall_penetration_fraction"]) == pytest.approx(pen / c_w, rel=1e-12)
    warned = [c for c in caught if issubclass(c.category, jd.PenetrationWarning)]
    assert len(warned) == (pen / c_w > WALL_PENETRATION_LIMIT)
    assert "into the wall" in reg.summary() and "into the rock" in reg.summary()
