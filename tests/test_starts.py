"""Named start states (docs/model.md section 5): their definitions against the reference
model's own (polar) construction, the contact at zero penetration of the wall start, the
`simulate(start=...)` argument, and the multistability they expose (section 5b)."""

import numpy as np
import pytest
import reference_model as rm
from conftest import PIN

import jaxdrill as jd
from jaxdrill.model.coefficients import derive
from jaxdrill.solve.integrate import build_field

PRESETS = ("normal", "bounce_whirl", "mitigation")


@pytest.mark.parametrize("start", ["steady", "wall", "rest"])
@pytest.mark.parametrize("name", PRESETS)
def test_start_matches_reference(name, start):
    p = jd.presets[name].replace(**PIN)
    q = rm.preset(name, **PIN)
    got = np.asarray(jd.initial_state(p, start=start))
    want = rm.initial_state(q, start)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)


def test_start_definitions_by_hand():
    p = jd.presets["bounce_whirl"]
    c = derive(p)
    omega = float(p.rpm) * 2 * np.pi / 60
    steady = np.asarray(jd.initial_state(p))
    wall = np.asarray(jd.initial_state(p, start="wall"))
    rest = np.asarray(jd.initial_state(p, start="rest"))
    # rest: lateral and torsional states zero, the static axial load on the rock.
    np.testing.assert_array_equal(rest[[0, 1, 2, 3, 5, 6, 7, 8]], 0.0)
    assert rest[4] == pytest.approx(float(p.wob) / (float(c.k_a) + float(p.k_c)), rel=1e-14)
    # wall: axial and torsional states as the steady start; collars on the wall.
    np.testing.assert_array_equal(wall[4:], steady[4:])
    r = np.hypot(wall[0], wall[1])
    assert r == pytest.approx(float(c.c_w), rel=1e-14)
    theta = np.arctan2(wall[1], wall[0])
    # opposite the mass centre: θ0 = φ0 + π (mod 2π)
    assert np.cos(theta - steady[6] - np.pi) == pytest.approx(1.0, abs=1e-14)
    # whirling backward at the table speed: r θ̇ = (x ẏ − y ẋ)/r = −Ω r; no radial speed.
    assert (wall[0] * wall[3] - wall[1] * wall[2]) / r**2 == pytest.approx(-omega, rel=1e-12)
    assert (wall[0] * wall[2] + wall[1] * wall[3]) / r == pytest.approx(0.0, abs=1e-12)
    # zero penetration: no wall force at t = 0 (exact contact), but the state is at the wall.
    field = build_field(p, None, jd.SolveSettings())
    f = field.forces(0.0, jd.initial_state(p, start="wall"))
    assert float(f.F_cr) == 0.0
    assert float(f.r) == pytest.approx(float(c.c_w), rel=1e-14)


def test_start_errors():
    p = jd.presets["normal"]
    with pytest.raises(ValueError, match="`start` must be one of 'steady', 'wall', 'rest', got 'whirl'"):
        jd.initial_state(p, start="whirl")
    with pytest.raises(ValueError, match="`start`"):
        jd.simulate(p, t1=1.0, start="sideways")
    with pytest.raises(ValueError, match="Give `y0` or `start`, not both"):
        jd.simulate(p, t1=1.0, start="wall", y0=np.asarray(jd.initial_state(p)))


def test_simulate_start_equals_y0():
    p = jd.presets["normal"]
    for start in ("wall", "rest"):
        a = jd.simulate(p, t1=2.0, start=start)
        b = jd.simulate(p, t1=2.0, y0=np.asarray(jd.initial_state(p, start=start)))
        # the same start, built inside the compiled solve or outside it (round-off only)
        np.testing.assert_allclose(np.asarray(a.ys), np.asarray(b.ys), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(np.asarray(a.ys[0]), np.asarray(jd.initial_state(p, start=start)), rtol=1e-13, atol=1e-16)


def test_wall_start_whirls_backward_where_steady_does_not():
    # docs/model.md section 5b: at 5000 m, 40 rpm, 44.76 kN the wall start stays on the
    # wall rolling backward with slip (θ̇/Ω ≈ −1.3), the steady start never touches it.
    p = jd.presets["bounce_whirl"]
    wall = jd.classify(jd.simulate(p, t1=60.0, start="wall"), p, 30.0)
    steady = jd.classify(jd.simulate(p, t1=60.0, start="steady"), p, 30.0)
    assert bool(wall.whirl) and bool(wall.backward_whirl)
    assert float(wall.metrics["wall_contact_fraction"]) > 0.9
    assert -1.5 < float(wall.metrics["whirl_ratio"]) < -1.1
    assert not bool(steady.whirl)
    assert float(steady.metrics["wall_contact_fraction"]) == 0.0


def test_cli_simulate_start():
    import json

    from _cli_util import run_main

    proc = run_main("simulate", "--preset", "normal", "--t1", "2", "--start", "rest", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["start"] == "rest"
    bad = run_main("simulate", "--preset", "normal", "--t1", "2", "--start", "spin")
    assert bad.returncode == 2 and "--start" in bad.stderr and "spin" in bad.stderr


def test_drillstring_start_field():
    p = jd.presets["normal"].replace(start="wall")
    assert p.start == "wall" and p.to_dict()["start"] == "wall"
    np.testing.assert_array_equal(np.asarray(jd.initial_state(p)), np.asarray(jd.initial_state(p, start="wall")))
    a = jd.simulate(p, t1=1.0)
    np.testing.assert_allclose(np.asarray(a.ys[0]), np.asarray(jd.initial_state(p, start="wall")), rtol=1e-13)
    # an explicit start overrides the DrillString's own
    b = jd.simulate(p, t1=1.0, start="steady")
    np.testing.assert_allclose(np.asarray(b.ys[0]), np.asarray(jd.initial_state(p, start="steady")), rtol=1e-13)
    with pytest.raises(ValueError, match="`start` must be one of"):
        jd.DrillString(start="spinning")
