"""The wall's own contact stiffness `k_w` (docs/model.md section 2): unset, the paper's one
stiffness k_c for rock and wall (the model unchanged); set, a field like any other (checked,
swept, saved, on the command line), against the independent reference's wall force, and a
stiffer wall holding the collars closer to the clearance."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd
import reference_model as rm
from jaxdrill.model import ConstantInput, DrillStringField
from _cli_util import run_main
from conftest import PIN


def _field(p):
    return DrillStringField(p=p, coeffs=jd.derive(p), inputs=ConstantInput.from_params(p), delta=jnp.asarray(1e-4))


def _wall_states(p, n=12):
    rng = np.random.default_rng(5)
    y0 = np.asarray(jd.initial_state(p, start="wall"))
    ys = np.repeat(y0[None], n, axis=0)
    ang = rng.uniform(0, 2 * np.pi, n)
    r = float(jd.derive(p).c_w) + rng.uniform(-2e-3, 1e-2, n)  # off, on and in the wall
    ys[:, 0], ys[:, 1] = r * np.cos(ang), r * np.sin(ang)
    ys[:, 2:4] += rng.normal(scale=0.1, size=(n, 2))
    return ys


def test_unset_wall_is_the_rock_stiffness():
    p = jd.presets["bounce_whirl"].replace(**PIN)
    assert p.k_w is None and float(p.wall_stiffness) == float(p.k_c) and "k_w" not in p.field_names()
    ys = jnp.asarray(_wall_states(p))
    a = jax.vmap(lambda y: _field(p)(0.1, y))(ys)
    b = jax.vmap(lambda y: _field(p.replace(k_w=float(p.k_c)))(0.1, y))(ys)
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize("k_w", [1e8, 1e10])
def test_wall_force_matches_reference(k_w):
    p = jd.presets["bounce_whirl"].replace(**PIN, k_w=k_w)
    q = rm.params(**dict(rm.PRESETS["bounce_whirl"], **PIN, k_w=k_w))
    ys = _wall_states(p)
    got = np.asarray(jax.jit(jax.vmap(lambda y: _field(p)(0.1, y)))(jnp.asarray(ys)))
    want = np.stack([rm.make_rhs(q)(0.1, y) for y in ys])
    scale = np.maximum(np.abs(want), np.max(np.abs(want), axis=0) * 1e-9)
    assert np.all(np.abs(got - want) <= 1e-11 * scale + 1e-14)
    # the rock keeps k_c: the bit force is unchanged by the wall's stiffness
    f = jax.vmap(_field(p).forces, in_axes=(None, 0))(0.1, jnp.asarray(ys))
    np.testing.assert_allclose(np.asarray(f.F_ob), float(p.k_c) * np.maximum(np.asarray(f.p_b), 0.0), rtol=1e-14)


def test_k_w_is_a_field_like_any_other(tmp_path):
    p = jd.DrillString(k_w=1e9)
    assert p.field_names()[-1] == "k_w" and jd.DrillString.from_dict(p.to_dict()) == p
    assert p.replace(k_w=None).k_w is None and p.to_dict()["k_w"] == 1e9 and jd.DrillString().to_dict()["k_w"] is None
    for bad in (-1.0, 0.0, np.nan, "stiff"):
        with pytest.raises(ValueError, match="`k_w`"):
            jd.DrillString(k_w=bad)
    # a sweep axis on a string whose wall is unset: the wall gets its own leaf
    b = jd.DrillString().stacked({"k_w": [1e8, 1e9]})
    np.testing.assert_array_equal(np.asarray(b.k_w), [1e8, 1e9])
    assert np.asarray(b.k_c).tolist() == [2.5e7, 2.5e7]
    out = run_main("simulate", "--preset", "normal", "--set", "k_w=1e9", "--t1", "0.5", "--json")
    assert out.returncode == 0 and '"k_w": 1000000000.0' in out.stdout


def test_a_stiffer_wall_holds_the_collars_closer():
    # backward whirl on the wall (bounce_whirl's own wall start): the collars' penetration
    # falls about as the stiffness rises (the same contact force needs less depth)
    p = jd.presets["bounce_whirl"].replace(**PIN)
    grid = {"k_w": np.array([2.5e7, 2.5e8, 2.5e9])}
    res = jd.sweep(p, grid, t1=20.0, t_transient=10.0, progress=False, engine="vmap")
    pen = np.asarray(res.metrics["max_wall_penetration"])
    assert np.all(res.result == 0) and np.all(np.diff(pen) < 0)
    assert pen[0] / pen[-1] > 10.0
    assert np.all(np.asarray(res.metrics["wall_contact_fraction"]) > 0.5)
