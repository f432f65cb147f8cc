"""DrillString, presets, derived coefficients (docs/model.md section 4; issue 2 items 2-3)."""

import functools
import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill.model import ConstantInput, DrillStringField, friction, rpm_to_rad_s
from jaxdrill.model import PARAMETER_INFO
from jaxdrill.solve.results import RESULTS
from jaxdrill.solve.integrate import solve_arrays

INVALID_PARAMS, SUCCESS = RESULTS.INVALID_PARAMS, RESULTS.SUCCESS

from conftest import PIN

# --------------------------------------------------------------------------------------
# Derived coefficients: docs/model.md section 4's numbers, copied by hand (relative 1e-6).
# --------------------------------------------------------------------------------------

DERIVED = {
    "m_a": 159990.2465,  # kg
    "m_l": 119367.6144,  # kg
    "J": 861.06465,  # kg m^2
    "k_a": 815040.07,  # N/m
    "k_t": 1769.6991,  # N m/rad
    "I": 1.3239750e-4,  # m^4
    "c_h": 21829.692,  # kg/m
    "c_t": 7.3877950,  # N m s
    "rop": 8.810947e-4,  # m/s
    "delta_c": 1.7621895e-3,  # m
    "cut": 1.8322039e-3,  # m, zeta sqrt(D_w delta_c / 2)
}


@pytest.mark.parametrize("name", sorted(DERIVED))
def test_derived_matches_model_md(name):
    c = jd.derive(jd.DrillString(**PIN))
    assert float(getattr(c, name)) == pytest.approx(DERIVED[name], rel=1e-6)


def test_derived_geometry_and_speed():
    c = jd.derive(jd.DrillString())
    assert float(c.omega) == pytest.approx(math.pi, rel=1e-15)  # 30 rpm = pi rad/s
    assert float(c.r_w) == pytest.approx(0.3810 / 2, rel=1e-15)
    assert float(c.r_co) == pytest.approx(0.2286 / 2, rel=1e-15)
    assert float(c.c_w) == pytest.approx((0.3810 - 0.2286) / 2, rel=1e-14)
    assert float(c.m_l) == pytest.approx(float(c.m_bha + c.m_ad), rel=1e-15)
    assert float(rpm_to_rad_s(30.0)) == pytest.approx(math.pi, rel=1e-15)


def test_friction_law():
    # f(v) = (2/pi) atan(eps v) ((mu_e - mu_d)/(1 + tau |v|) + mu_d), odd in v.
    v = np.array([-3.0, -0.01, 0.0, 1e-3, 0.5, 3.14])
    want = (2 / np.pi) * np.arctan(100 * v) * (0.05 / (1 + 10 * np.abs(v)) + 0.30)
    got = np.asarray(friction(jnp.asarray(v), 100.0, 10.0, 0.35, 0.30))
    np.testing.assert_allclose(got, want, rtol=1e-14, atol=0)


# --------------------------------------------------------------------------------------
# Presets and fields
# --------------------------------------------------------------------------------------

DEFAULTS = {
    "E": 210e9, "G": 78e9, "rho": 7850.0, "rho_fl": 1500.0, "e_o": 0.0127,
    "c1": 1.35e-8, "c2": -1.9e-4, "mu_fl": 0.2, "mu_e": 0.35, "mu_d": 0.30,
    "c_a": 4000.0, "c_am": 1.7, "c_d": 1.0, "zeta": 0.1, "k_c": 2.5e7, "s_o": 0.001,
    "n_b": 3.0, "l_bha": 300.0, "l_dp": 2000.0, "d_dp_in": 0.1358, "d_dp_out": 0.1683,
    "d_co_in": 0.0762, "d_co_out": 0.2286, "d_well": 0.3810, "wob": 44.763e3,
    "rpm": 30.0, "eps": 100.0, "tau": 10.0,
    "c_a_pipe": 0.0,  # docs/model.md section 10: the distributed pipe's axial damping (unused by the lumped pipe)
}

PRESETS = {
    "normal": {},
    "bounce_stickslip": {"l_dp": 5000.0, "rpm": 20.0},
    "bounce_whirl": {"l_dp": 5000.0, "rpm": 40.0},
    "mitigation": {"l_dp": 5000.0, "rpm": 45.0, "wob": 66.72e3},
}


def test_every_public_field_exists_with_its_default():
    assert set(DEFAULTS) == set(PARAMETER_INFO)
    p = jd.DrillString()
    for name, v in DEFAULTS.items():
        a = getattr(p, name)
        assert isinstance(a, jax.Array) and a.dtype == jnp.float64, name
        assert float(a) == v, name
    assert p.lateral_stiffness == "paper"


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets(name):
    p = jd.presets[name]
    assert isinstance(p, jd.DrillString)
    assert p.lateral_stiffness == "paper"
    want = dict(DEFAULTS, **PRESETS[name])
    for field, v in want.items():
        assert float(getattr(p, field)) == v, (name, field)


def test_presets_complete_and_unknown_preset():
    assert set(jd.presets) == set(PRESETS)
    with pytest.raises(KeyError, match="no_such_preset"):
        jd.presets["no_such_preset"]


def test_replace_and_unknown_field():
    p = jd.DrillString().replace(wob=60e3, lateral_stiffness="consistent")
    assert float(p.wob) == 60e3 and p.lateral_stiffness == "consistent"
    assert float(p.rpm) == 30.0
    with pytest.raises(ValueError, match="not_a_field"):
        jd.DrillString().replace(not_a_field=1.0)


def test_static_and_dynamic_leaves():
    # The numbers are pytree leaves (vmap/grad see them); lateral_stiffness is static.
    leaves = jax.tree_util.tree_leaves(jd.DrillString())
    assert len(leaves) == len(PARAMETER_INFO)
    a = jax.tree_util.tree_structure(jd.DrillString())
    b = jax.tree_util.tree_structure(jd.DrillString(lateral_stiffness="consistent"))
    assert a != b


# --------------------------------------------------------------------------------------
# DrillString is a pytree that vmap and grad go through
# --------------------------------------------------------------------------------------


def _k_a(l_dp):
    return 210e9 * np.pi * (0.1683**2 - 0.1358**2) / (4 * l_dp)


def test_vmap_of_derive_over_l_dp():
    ls = jnp.array([1000.0, 2000.0, 5000.0])
    p = jd.DrillString()
    c = jax.vmap(lambda l: jd.derive(p.replace(l_dp=l)))(ls)
    np.testing.assert_allclose(np.asarray(c.k_a), _k_a(np.asarray(ls)), rtol=1e-14)
    assert c.m_a.shape == (3,)
    assert float(c.k_a[1]) == pytest.approx(DERIVED["k_a"], rel=1e-6)
    # l_dp does not enter the collar quantities.
    np.testing.assert_array_equal(np.asarray(c.m_l), float(jd.derive(p).m_l))


def test_vmap_over_a_batched_drillstring():
    # A DrillString with a batched field, vmapped with in_axes given as a DrillString.
    ls = jnp.array([1000.0, 2000.0, 5000.0])
    pb = jd.DrillString(l_dp=ls)
    spec = jax.tree_util.tree_unflatten(
        jax.tree_util.tree_structure(pb),
        [0 if n == "l_dp" else None for n in PARAMETER_INFO],
    )
    c = jax.vmap(jd.derive, in_axes=(spec,))(pb)
    np.testing.assert_allclose(np.asarray(c.k_a), _k_a(np.asarray(ls)), rtol=1e-14)
    # Broadcasting works too, without vmap.
    np.testing.assert_allclose(np.asarray(jd.derive(pb).k_a), _k_a(np.asarray(ls)), rtol=1e-14)


def test_grad_of_derive_wrt_E_is_analytic():
    p = jd.DrillString()
    g = jax.grad(lambda q: jd.derive(q).k_a)(p)
    assert isinstance(g, jd.DrillString)
    # k_a = E pi (de^2 - di^2) / (4 l_dp): d/dE = pi (de^2 - di^2)/(4 l_dp),
    # d/dl_dp = -k_a / l_dp.
    assert float(g.E) == pytest.approx(np.pi * (0.1683**2 - 0.1358**2) / (4 * 2000.0), rel=1e-13)
    assert float(g.l_dp) == pytest.approx(-_k_a(2000.0) / 2000.0, rel=1e-13)
    assert float(g.G) == 0.0 and float(g.rpm) == 0.0


def test_grad_of_derive_rop_wrt_wob_and_rpm():
    p = jd.DrillString()
    g = jax.grad(lambda q: jd.derive(q).rop)(p)
    om = np.pi
    assert float(g.wob) == pytest.approx(1.35e-8 * np.sqrt(om), rel=1e-13)
    # d/drpm of c1 W sqrt(2 pi rpm / 60)
    assert float(g.rpm) == pytest.approx(1.35e-8 * 44.763e3 * 0.5 / np.sqrt(om) * 2 * np.pi / 60, rel=1e-12)


def test_is_valid_traced():
    ok = jax.jit(lambda r: jd.DrillString().replace(rpm=r).is_valid())
    assert bool(ok(30.0)) and not bool(ok(-1.0)) and not bool(ok(jnp.nan))
    ok_mu = jax.jit(lambda m: jd.DrillString().replace(mu_d=m).is_valid())
    assert bool(ok_mu(0.35)) and not bool(ok_mu(0.36))


# --------------------------------------------------------------------------------------
# Validation (issue 2 item 3): ValueError naming the field
# --------------------------------------------------------------------------------------

ALL_FIELDS = sorted(PARAMETER_INFO)

POSITIVE = ["E", "G", "rho", "k_c", "n_b", "l_bha", "l_dp", "d_dp_out", "d_co_out", "d_well", "rpm", "eps"]
# Fields that may be 0 but not negative: damping, friction, wob, fluid properties, inner
# diameters (docs/model.md section 4: 0 <= in < out), and the other >= 0 fields.
NONNEGATIVE = ["rho_fl", "e_o", "c1", "mu_fl", "mu_e", "mu_d", "c_a", "c_am", "c_d", "zeta",
               "s_o", "d_dp_in", "d_co_in", "wob", "tau", "c_a_pipe"]


def _build(**kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # ROP <= 0 warnings are not the point
        return jd.DrillString(**kw)


def test_rule_lists_cover_every_field():
    assert set(POSITIVE) | set(NONNEGATIVE) | {"c2"} == set(PARAMETER_INFO)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("field", ALL_FIELDS)
def test_non_finite_raises(field, bad):
    with pytest.raises(ValueError, match=f"`{field}`"):
        _build(**{field: bad})


@pytest.mark.parametrize("bad", [0.0, -1.0])
@pytest.mark.parametrize("field", POSITIVE)
def test_non_positive_raises(field, bad):
    with pytest.raises(ValueError, match=f"`{field}`"):
        _build(**{field: bad})


@pytest.mark.parametrize("field", NONNEGATIVE)
def test_negative_raises(field):
    with pytest.raises(ValueError, match=f"`{field}`"):
        _build(**{field: -1e-3})


def test_n_b_below_one_raises():
    with pytest.raises(ValueError, match="`n_b`"):
        _build(n_b=0.5)


def test_message_shows_the_value():
    with pytest.raises(ValueError, match=r"`rpm`.*-7\.5"):
        jd.DrillString(rpm=-7.5)


@pytest.mark.parametrize(
    "kw, names",
    [
        ({"d_co_in": 0.2286}, ("d_co_in", "d_co_out")),  # equal
        ({"d_co_in": 0.25}, ("d_co_in", "d_co_out")),
        ({"d_dp_in": 0.1683}, ("d_dp_in", "d_dp_out")),
        ({"d_dp_in": 0.2}, ("d_dp_in", "d_dp_out")),
        ({"d_co_out": 0.3810}, ("d_co_out", "d_well")),
        ({"d_well": 0.2}, ("d_co_out", "d_well")),
        ({"mu_d": 0.36}, ("mu_d", "mu_e")),
        ({"mu_e": 0.2}, ("mu_d", "mu_e")),
    ],
)
def test_relations_raise(kw, names):
    with pytest.raises(ValueError) as info:
        _build(**kw)
    for n in names:
        assert f"`{n}`" in str(info.value)


@pytest.mark.parametrize("bad", ["Paper", "buckled", ""])
def test_unknown_lateral_stiffness_raises(bad):
    with pytest.raises(ValueError, match="lateral_stiffness"):
        jd.DrillString(lateral_stiffness=bad)


def test_replace_validates_too():
    with pytest.raises(ValueError, match="`l_dp`"):
        jd.presets["normal"].replace(l_dp=-1.0)


@pytest.mark.parametrize(
    "kw",
    [
        {"mu_d": 0.35},  # mu_d == mu_e
        {"n_b": 1.0},
        {"d_co_in": 0.0, "d_dp_in": 0.0},
        {"rho_fl": 0.0, "mu_fl": 0.0, "c_a": 0.0, "e_o": 0.0, "s_o": 0.0, "tau": 0.0},
        {"c2": 1e-4},  # c2 of either sign
        {"mu_e": 0.0, "mu_d": 0.0},
    ],
)
def test_boundary_values_accepted(kw):
    p = jd.DrillString(**kw)
    for k, v in kw.items():
        assert float(getattr(p, k)) == v


# --------------------------------------------------------------------------------------
# ROP <= 0: warning, rop = 0 and no cutting term
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("kw", [{"wob": 0.0}, {"wob": 1000.0}, {"c1": 0.0}])
def test_rop_nonpositive_warns_and_cut_is_zero(kw):
    with pytest.warns(RuntimeWarning, match="(?i)rate of penetration|ROP"):
        p = jd.DrillString(**kw)
    c = jd.derive(p)
    assert float(c.rop) == 0.0
    assert float(c.delta_c) == 0.0
    assert float(c.cut) == 0.0
    # ... and the cutting term is absent from the bit torque of a simulated state.
    y = jnp.asarray(jd.initial_state(p)).at[4].set(2e-3)  # pressed into the rock
    field = DrillStringField(p=p, coeffs=c, inputs=ConstantInput.from_params(p), delta=1e-4, contact="exact")
    f = field.forces(0.0, y)
    fric = float(friction(y[7], p.eps, p.tau, p.mu_e, p.mu_d))
    assert float(f.T_ob) == pytest.approx(float(f.F_ob) * (2 / 3) * 0.3810 / 2 * fric, rel=1e-14)


def test_rop_positive_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        jd.DrillString(wob=50e3)


# --------------------------------------------------------------------------------------
# Traced invalid values: reported through the result code, one lane only
# --------------------------------------------------------------------------------------

_TS = jnp.linspace(0.0, 0.2, 5)


@functools.partial(jax.jit, static_argnums=1)
def _solve_lanes(pb, max_steps):
    def one(p):
        sol = solve_arrays(p, None, _TS, 0.2, ConstantInput.from_params(p), jd.SolveSettings(max_steps=max_steps))
        return sol.ys, sol.code, sol.stats["num_steps"]

    return jax.vmap(one)(pb)


def _lanes(field, values, max_steps=4096):
    """Lanes of the preset `normal` with `field` set to each of `values`, solved under `vmap`
    with every field traced (so one compiled program serves every field and value)."""
    base = jd.presets["normal"]
    leaves = {n: np.full(len(values), float(getattr(base, n))) for n in PARAMETER_INFO}
    leaves[field] = np.asarray(values, dtype=float)
    pb = jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(base), [jnp.asarray(leaves[n]) for n in PARAMETER_INFO])
    return _solve_lanes(pb, max_steps)


@pytest.fixture(scope="module")
def good_lane():
    ys, code, _ = _lanes("rpm", [30.0, 30.0])  # two lanes, as every case below: the same program
    assert int(code[0]) == SUCCESS
    return np.asarray(ys[0])


@pytest.mark.parametrize(
    "field, values",
    [("rpm", [-1.0, 30.0]), ("rpm", [30.0, 0.0]), ("l_dp", [-5.0, 2000.0]), ("d_co_out", [0.5, 0.2286]),
     ("mu_d", [0.4, 0.3])],
)
def test_invalid_lane_under_vmap_gives_code_4(field, values, good_lane):
    ys, code, _ = _lanes(field, values)
    code = np.asarray(code)
    bad = np.array([not _build_ok(field, v) for v in values])
    np.testing.assert_array_equal(code, np.where(bad, INVALID_PARAMS, SUCCESS))
    assert np.all(np.isfinite(np.asarray(ys)))
    if field == "rpm":  # the valid lane is the default; it is solved as if alone
        i = int(np.flatnonzero(~bad)[0])
        np.testing.assert_allclose(np.asarray(ys[i]), good_lane, rtol=1e-12, atol=1e-15)


def _build_ok(field, v):
    try:
        _build(**{field: v})
        return True
    except ValueError:
        return False


@pytest.mark.parametrize("field, value", [("rpm", np.nan), ("wob", np.inf)])
def test_non_finite_lane_under_vmap_is_not_solved(field, value):
    """A non-finite lane must be reported (code 4) *and* not poison the batch: the package
    replaces invalid fields by defaults so that "a bad lane cannot poison the solve with
    NaN" (`_safe_params`). Its states should therefore be finite, and the lane should not
    spin the solver up to `max_steps` (under vmap the whole batch waits for that lane)."""
    max_steps = 4096
    ys, code, nsteps = _lanes(field, [value, float(DEFAULTS[field])], max_steps)
    np.testing.assert_array_equal(np.asarray(code), [INVALID_PARAMS, SUCCESS])
    assert np.all(np.isfinite(np.asarray(ys[1])))
    assert int(nsteps[0]) < max_steps, "the invalid lane ran to max_steps"
    assert np.all(np.isfinite(np.asarray(ys[0]))), "the invalid lane returned NaN states"
