"""simulate() against the independent numpy/scipy oracle (tests/reference_model.py) and
docs/model.md section 5's check tables; outputs, compilation, failure reporting, arguments.

Solver settings of the comparisons (issue 2: "say which in the test"): jaxdrill runs
diffrax's Dopri8 (8th-order explicit Runge-Kutta) with a PID controller at rtol 1e-12,
atol 1e-14; the reference runs scipy's `solve_ivp(method="DOP853")` at rtol 1e-12,
atol 1e-14. Both evaluate the piecewise contact forces as written (no event location), so
both integrate through the kinks with step-size control; at these tolerances both are
accurate to ~1e-10 over 5 s, far inside the 1e-6 being checked.
"""

import dataclasses
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill.model import ConstantInput, DrillStringField
from jaxdrill.solve import RESULT_MESSAGES, SimulationError
import reference_model as rm
from jaxdrill.solve.integrate import TRACE_COUNT

from conftest import CASES, CHECK_TIMES, PIN, TIGHT, case_params, save_grid

# Trajectory attribute -> reference-model key
COMPARED = {"r": "r", "z": "z", "phi_dot": "phid", "theta_dot": "theta_dot"}

# --------------------------------------------------------------------------------------
# Default initial state and vector field, point by point (cheap, pinpoints a mismatch)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(jd.presets))
@pytest.mark.parametrize("stiffness", ["paper", "consistent"])
def test_default_initial_state_matches_reference(name, stiffness):
    p = jd.presets[name].replace(lateral_stiffness=stiffness)
    q = rm.preset(name, lateral_stiffness=stiffness)
    # the preset's own start (bounce_whirl: "wall", bounce_stickslip: "rest")
    np.testing.assert_allclose(np.asarray(jd.initial_state(p)), rm.initial_state(q, p.start), rtol=1e-13, atol=1e-16)


def _probe_states(q):
    """States that visit every branch: on/off the rock, in/out of wall contact, centre."""
    y0 = rm.initial_state(q)
    rng = np.random.default_rng(0)
    out = [y0]
    for z in (-3e-3, 0.0, 2.5e-3):
        for r in (0.0, 0.005, 0.0762 + 1e-3, 0.079):
            y = y0.copy()
            th = rng.uniform(-np.pi, np.pi)
            y[0], y[1] = r * np.cos(th), r * np.sin(th)
            y[2], y[3] = rng.normal(scale=0.3, size=2)
            y[4], y[5] = z, rng.normal(scale=0.02)
            y[6] = rng.uniform(-5, 5)
            y[7] = rng.choice([-0.5, 0.0, 1e-4, 3.0])
            y[8] = rng.uniform(-5, 5)
            out.append(y)
    y = y0.copy()
    y[:4] = 0.0  # r = 0, V = 0
    out.append(y)
    return out


@pytest.mark.parametrize("case", sorted(CASES) + ["mitigation"])
def test_vector_field_matches_reference(case):
    if case == "mitigation":
        p, q = jd.presets["mitigation"].replace(**PIN), rm.preset("mitigation", **PIN)
    else:
        p, q, _ = case_params(case)
    field = DrillStringField(
        p=p, coeffs=jd.derive(p), inputs=ConstantInput.from_params(p),
        delta=jnp.asarray(1e-4), contact="exact",
    )
    f = jax.jit(lambda t, y: field(t, y, None))
    for y in _probe_states(q):
        got = np.asarray(f(0.3, jnp.asarray(y)))
        want = rm.rhs(0.3, y, q)
        scale = np.maximum(np.abs(want), 1e-12)
        assert np.all(np.abs(got - want) <= 1e-11 * scale + 1e-14), (y, got, want)


# --------------------------------------------------------------------------------------
# (a) Trajectories against the reference over 5 s
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("case", sorted(CASES))
def test_trajectory_matches_reference(case, runs):
    tr = runs.jaxdrill(case)
    ref = runs.reference(case)
    np.testing.assert_allclose(np.asarray(tr.t), ref["t"], rtol=0, atol=0)
    for name, key in COMPARED.items():
        got, want = np.asarray(getattr(tr, name)), ref[key]
        # Relative error <= 1e-6, relative to the value where it is not near a zero
        # crossing (docs/model.md's criterion |d| <= 1e-6 |ref| + 1e-10) ...
        err = np.abs(got - want)
        assert np.all(err <= 1e-6 * np.abs(want) + 1e-10), (case, name, np.max(err / (np.abs(want) + 1e-10)))
        # ... and relative to the size of the signal, with no absolute floor.
        assert np.max(err) <= 1e-6 * np.max(np.abs(want)), (case, name)


def test_wall_case_touches_the_wall_and_n_b_case_differs(runs):
    # The comparisons above must exercise what they claim to.
    c_w = (0.3810 - 0.2286) / 2
    wall = runs.jaxdrill("wall_contact")
    assert float(jnp.max(wall.F_cr)) > 0 and float(jnp.mean(wall.r > c_w)) > 0.2
    bw = runs.jaxdrill("bounce_whirl")
    assert float(jnp.min(bw.F_ob)) == 0.0  # bit leaves the rock
    assert not np.allclose(np.asarray(runs.jaxdrill("n_b_1").z), np.asarray(runs.jaxdrill("normal").z))


# --------------------------------------------------------------------------------------
# (b) docs/model.md section 5's check tables, hard-coded (jaxdrill Dopri8, rtol 1e-12, atol 1e-14)
# --------------------------------------------------------------------------------------

# columns: r (m), z (m), phi_dot (rad/s), theta_dot (rad/s) at t = 0.5, 1, 2, 5 s
TABLES = {
    "normal": (1e-6, [
        [1.259024118e-02, 4.042289921e-03, 3.194205407, 3.254623730],
        [1.294456177e-02, 2.983002234e-03, 3.289483342, 3.297030150],
        [1.298540253e-02, 1.625947165e-03, 2.902581067, 2.847032965],
        [1.274355673e-02, 3.173813720e-03, 3.378586520, 3.380867499],
    ]),
    "bounce_whirl": (1e-6, [
        [1.262131681e-02, 2.468725041e-03, 4.401814707, 4.464887537],
        [1.310683096e-02, 4.433413025e-04, 4.175769759, 4.092087993],
        [1.215654002e-02, 3.053396381e-03, 4.397316699, 4.629856178],
        [1.180496354e-02, 4.588355390e-03, 4.088557595, 4.427957095],
    ]),
    "wall_contact": (1e-5, [
        [7.742964093e-02, 3.674023848e-03, 2.734002004, 1.463980649],
        [7.724351821e-02, 9.466698825e-04, 2.645516334, 1.060016357],
        [7.394652205e-02, 3.306937454e-03, 3.079147234, 1.507121352],
        [2.682649625e-02, -5.794457983e-03, 2.245872950, 3.694418853],
    ]),
}


@pytest.mark.parametrize("case", sorted(TABLES))
def test_model_md_check_table(case, runs):
    rtol, table = TABLES[case]
    tr = runs.jaxdrill(case)
    t = np.asarray(tr.t)
    idx = [int(np.flatnonzero(t == tc)[0]) for tc in CHECK_TIMES]
    got = np.stack([np.asarray(getattr(tr, n))[idx] for n in COMPARED], axis=1)
    ref = np.asarray(table)
    # docs/model.md: a solve passes where |d| <= rtol |ref| + 1e-10 (SI units).
    assert np.all(np.abs(got - ref) <= rtol * np.abs(ref) + 1e-10), (case, got, ref)


def test_check_table_with_default_initial_state():
    # The normal table again, but through simulate's own default y0 (docs/model.md section 5),
    # with only the table times saved.
    p = jd.presets["normal"].replace(**PIN)
    tr = jd.simulate(p, t1=5.0, ts=np.array(CHECK_TIMES), **TIGHT)
    got = np.stack([np.asarray(getattr(tr, n)) for n in COMPARED], axis=1)
    ref = np.asarray(TABLES["normal"][1])
    assert np.all(np.abs(got - ref) <= 1e-6 * np.abs(ref) + 1e-10), got


# --------------------------------------------------------------------------------------
# (c) Output forces consistent with the reference's force laws at the saved states
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("case", ["bounce_whirl", "wall_contact"])
def test_output_forces_match_reference(case, runs):
    tr = runs.jaxdrill(case)
    _, q, _ = case_params(case)
    f = rm.forces(np.asarray(tr.ys).T, q)
    for name in ("F_ob", "T_ob", "F_cr", "F_ct", "p_b"):
        got, want = np.asarray(getattr(tr, name)), f[name]
        scale = np.max(np.abs(want))
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * scale, err_msg=name)
    om = 40 * 2 * np.pi / 60 if case == "bounce_whirl" else np.pi
    np.testing.assert_allclose(np.asarray(tr.omega), om, rtol=1e-15)
    np.testing.assert_allclose(np.asarray(tr.wob), 44.763e3, rtol=1e-15)
    np.testing.assert_allclose(np.asarray(tr.rop), rm.derived(q)["rop"], rtol=1e-13)
    # F_ob is really switching in bounce_whirl, F_cr in wall_contact.
    key = "F_ob" if case == "bounce_whirl" else "F_cr"
    assert np.any(f[key] == 0) and np.any(f[key] > 0)


def test_derived_outputs_are_consistent(runs):
    tr = runs.jaxdrill("wall_contact")
    x, y, xd, yd = (np.asarray(getattr(tr, n)) for n in ("x", "y", "x_dot", "y_dot"))
    r = np.hypot(x, y)
    np.testing.assert_allclose(np.asarray(tr.r), r, rtol=1e-15)
    np.testing.assert_allclose(np.asarray(tr.r_dot), (x * xd + y * yd) / r, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.asarray(tr.theta_dot), (x * yd - y * xd) / r**2, rtol=1e-12, atol=1e-15)
    th = np.asarray(tr.theta)
    np.testing.assert_allclose(np.cos(th), x / r, atol=1e-12)
    np.testing.assert_allclose(np.sin(th), y / r, atol=1e-12)
    assert np.all(np.abs(np.diff(th)) < np.pi)  # unwrapped
    # phi_rt = Omega t (constant speed), and the first saved state is y0.
    np.testing.assert_allclose(np.asarray(tr.phi_rt), np.pi * np.asarray(tr.t), rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(np.asarray(tr.ys[0]), case_params("wall_contact")[2])
    np.testing.assert_array_equal(np.asarray(tr.y_final), np.asarray(tr.ys[-1]))
    d = tr.to_dict()
    assert d["F_ct"].shape == d["t"].shape == (len(save_grid()),)
    assert tr.success and tr.message == "success" and int(tr.result) == 0


def test_default_save_grid_and_state():
    p = jd.presets["normal"]
    tr = jd.simulate(p, t1=0.05)
    np.testing.assert_allclose(np.asarray(tr.t), np.linspace(0, 0.05, 6), atol=1e-15)
    np.testing.assert_allclose(np.asarray(tr.ys[0]), np.asarray(jd.initial_state(p)), rtol=1e-14, atol=1e-17)


def test_take_indexes_every_per_time_field():
    tr = jd.simulate(jd.presets["normal"], t1=0.05)
    mask = np.asarray(tr.t) >= 0.02
    by_mask, by_index, by_slice = tr.take(mask), tr.take(np.flatnonzero(mask)), tr.take(slice(2, None))
    # Every field but these is per time: a field added later must be taken too.
    per_time = [f.name for f in dataclasses.fields(tr) if f.name not in ("result", "stats", "contact", "layout")]
    for sub in (by_mask, by_index, by_slice):
        for name in per_time:
            np.testing.assert_array_equal(np.asarray(getattr(sub, name)), np.asarray(getattr(tr, name))[2:],
                                          err_msg=name)
        assert sub.result is tr.result and sub.stats is tr.stats and sub.contact == tr.contact
        assert sub.layout == tr.layout


# --------------------------------------------------------------------------------------
# (d) Compiles once per static configuration
# --------------------------------------------------------------------------------------


def test_traces_once_for_new_parameter_values():
    # An rtol used nowhere else, so the first call must compile this configuration.
    kw = dict(t1=0.3, ts=np.linspace(0, 0.3, 7), rtol=1.2345e-7, atol=1e-9)
    n0 = TRACE_COUNT["solve"]
    a = jd.simulate(jd.presets["normal"], **kw)
    assert TRACE_COUNT["solve"] == n0 + 1
    b = jd.simulate(jd.presets["normal"].replace(wob=50e3, l_dp=2500.0, rpm=35.0), **kw)
    # Different values of t1 and ts (same shapes) do not retrace either.
    c = jd.simulate(jd.presets["bounce_whirl"].replace(start="steady"), **dict(kw, t1=0.4, ts=np.linspace(0, 0.4, 7)))
    assert TRACE_COUNT["solve"] == n0 + 1
    assert a.success and b.success and c.success
    assert not np.allclose(np.asarray(a.z), np.asarray(b.z))  # the new values were used
    # A given y0 uses the same compiled solve; the default y0, passed explicitly, gives the
    # same run as leaving it out.
    d = jd.simulate(jd.presets["normal"], y0=np.asarray(jd.initial_state(jd.presets["normal"])), **kw)
    assert TRACE_COUNT["solve"] == n0 + 1
    np.testing.assert_allclose(np.asarray(d.ys), np.asarray(a.ys), rtol=1e-12, atol=1e-15)


# --------------------------------------------------------------------------------------
# (e) Failure reporting and argument checks
# --------------------------------------------------------------------------------------

_SHORT = dict(t1=0.5, ts=np.linspace(0, 0.5, 3), max_steps=7)


def test_max_steps_reported_with_warning():
    with pytest.warns(RuntimeWarning, match="max_steps"):
        tr = jd.simulate(jd.presets["normal"], **_SHORT)
    assert int(tr.result) == 1
    assert not tr.success
    assert "max_steps" in tr.message
    assert RESULT_MESSAGES[1] in tr.message


def test_max_steps_raises_with_throw():
    with pytest.raises(SimulationError, match="max_steps"):
        jd.simulate(jd.presets["normal"], throw=True, **_SHORT)


def test_success_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tr = jd.simulate(jd.presets["normal"], t1=0.5, ts=np.linspace(0, 0.5, 3), throw=True)
    assert tr.success


@pytest.mark.parametrize(
    "kw, arg",
    [
        ({"t1": 0.0}, "t1"),
        ({"t1": -1.0}, "t1"),
        ({"t1": np.nan}, "t1"),
        ({"t1": np.inf}, "t1"),
        ({"t1": "soon"}, "t1"),
        ({"ts": np.zeros((2, 2))}, "ts"),
        ({"ts": np.array([])}, "ts"),
        ({"ts": np.array([0.0, 0.2, 0.1])}, "ts"),
        ({"ts": np.array([0.0, 1.5])}, "ts"),
        ({"ts": np.array([-0.1, 0.5])}, "ts"),
        ({"ts": np.array([0.0, np.nan])}, "ts"),
        ({"y0": np.zeros(8)}, "y0"),
        ({"y0": np.zeros((9, 1))}, "y0"),
        ({"y0": np.full(9, np.nan)}, "y0"),
        ({"contact": "soft"}, "contact"),
        ({"contact": "smooth", "delta": 0.0}, "delta"),
        ({"solver": "rk4"}, "solver"),
        ({"rtol": 0.0}, "rtol"),
        ({"atol": -1.0}, "atol"),
        ({"max_steps": 0}, "max_steps"),
        ({"max_steps": 10.5}, "max_steps"),
    ],
)
def test_invalid_arguments_raise(kw, arg):
    args = dict(t1=1.0)
    args.update(kw)
    with pytest.raises(ValueError, match=f"`{arg}`"):
        jd.simulate(jd.presets["normal"], **args)


def test_non_drillstring_raises():
    with pytest.raises(TypeError, match="DrillString"):
        jd.simulate({"rpm": 30.0}, t1=1.0)
