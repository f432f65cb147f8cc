"""The native kernel's model is generated from the JAX vector field
(`jaxdrill/sweeps/native/codegen.py`): the generated right-hand side against the JAX field
pointwise (both contact laws, both lateral-stiffness forms, a `Schedule`'s time-varying
inputs) through the kernel's `jaxdrill_rhs` FFI entry point; the generator's other
primitives on a toy field; unsupported primitives refused by name; and an edit of the JAX
field in a running process followed by the native engine (a new model, a new library) as by
the refill engine.

Tolerance: 1e-13 relative per element (measured worst 6e-15 on these states): the
generated code does XLA's operations in XLA's order; only the transcendentals are vmath.h's,
within 1-2 ulp of XLA's.
"""

import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd
import jaxdrill.model.vector_field as vector_field
from jaxdrill.solve import RESULTS, SolveSettings
from jaxdrill.solve.integrate import build_field
from jaxdrill.sweeps.native import available, codegen, engine, models

OK, WHY = available()
pytestmark = pytest.mark.filterwarnings("ignore::jaxdrill.PlausibilityWarning")
native = pytest.mark.skipif(not OK, reason=f"native kernel not available: {WHY}")
RTOL = 1e-13


def _broadcast(tree, n):
    return jax.tree_util.tree_map(lambda a: jnp.broadcast_to(jnp.asarray(a), (n,) + jnp.shape(a)), tree)


def _states(p: jd.DrillString, n: int, rng) -> np.ndarray:
    """States spread over what a run visits: on and off the rock (z about s_o), inside the
    clearance and on the wall (r up to 1.3 c_w), the centre r = 0 and V = 0 exactly, bit
    speeds from backward to fast, wound-up angles."""
    c_w = float(jd.derive(p).c_w)
    r = rng.uniform(0.0, 1.3 * c_w, n)
    th = rng.uniform(0, 2 * np.pi, n)
    y = np.column_stack([r * np.cos(th), r * np.sin(th), rng.normal(0, 0.3, n), rng.normal(0, 0.3, n),
                         rng.normal(0, 2e-3, n), rng.normal(0, 0.05, n), rng.uniform(-300, 300, n),
                         rng.normal(3, 4, n), rng.uniform(-300, 300, n)])
    y[0, :2] = 0.0  # the centre
    y[1, 2:4] = 0.0  # no lateral speed
    return y


def _compare(p, schedule=None, contact="exact", n=256, seed=0):
    rng = np.random.default_rng(seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # random operating points stray outside the plausible ranges
        ps = _broadcast(p, n).replace(rpm=jnp.asarray(rng.uniform(10, 120, n)), wob=jnp.asarray(rng.uniform(5e3, 150e3, n)))
    settings = SolveSettings(contact=contact)
    if schedule is None:
        fields = jax.vmap(lambda q: build_field(q, None, settings))(ps)
    else:
        fields = jax.vmap(lambda q, s: build_field(q, s, settings))(ps, _broadcast(schedule, n))
    y, t = _states(p, n, rng), rng.uniform(0.0, 60.0, n)
    ref = np.asarray(jax.vmap(lambda f, tt, yy: f(tt, yy, None))(fields, t, y))
    got = np.asarray(engine.native_rhs(fields, t, y))
    np.testing.assert_allclose(got, ref, rtol=RTOL, atol=0)
    on_rock = y[:, 4] > p.s_o * np.sin(p.n_b * y[:, 6])
    assert 0.2 < on_rock.mean() < 0.8  # both sides of the bit-rock switch were tested
    assert np.mean(np.hypot(y[:, 0], y[:, 1]) > float(jd.derive(p).c_w)) > 0.1  # and the wall
    return fields


@native
def test_generated_rhs_equals_the_jax_field_exact_paper():
    fields = _compare(jd.presets["normal"])
    assert models.lane_model(fields, 9).key == models.default_model().key  # the default model is this one


@native
def test_generated_rhs_equals_the_jax_field_smooth_consistent():
    _compare(jd.presets["normal"].replace(lateral_stiffness="consistent"), contact="smooth")


@native
def test_generated_rhs_follows_a_schedule():
    s = jd.Schedule(rpm=[40.0, 15.0, 70.0], wob=[40e3, 70e3, 25e3], t_switch=[10.0, 30.0], ramp=[5.0, 12.0])
    fields = _compare(jd.presets["normal"], schedule=s)
    model = models.lane_model(fields, 9)
    assert model.primitives.get("reduce_sum", 0) > 0  # Ω(t), W_ob(t): the schedule's ramps, traced
    assert model.n_in > models.default_model().n_in  # its levels and times are input columns


@native
@pytest.mark.slow
@pytest.mark.parametrize("contact,form", [("exact", "consistent"), ("smooth", "paper")])
def test_generated_rhs_equals_the_jax_field_other_forms(contact, form):
    _compare(jd.presets["normal"].replace(lateral_stiffness=form), contact=contact)


class Toy(eqx.Module):
    """A field that uses the generator's primitives the drill-string model does not
    (clamp, min, reductions, cumsum, concatenate, reshape, iota, booleans, integer powers
    < 0, integers), for their translation against JAX."""

    a: jax.Array  # (3,)
    k: jax.Array  # () integer
    flag: jax.Array  # () bool

    def __call__(self, t, y, args):
        s = jnp.cumsum(self.a * y[:3])
        m = jax.lax.clamp(-0.5, y[3:], 0.5)
        both = jnp.concatenate([s, m]).reshape(2, 3)
        red = jnp.sum(both, axis=0) + jnp.max(both, axis=1).sum() - jnp.min(both)
        idx = jnp.arange(3.0)
        big = (y[:3] > 0.1) & ~(y[3:] < -0.2) | self.flag
        out = jnp.where(big, red * idx, jnp.minimum(y[:3], t) * y[3:] ** -2)
        tail = jnp.exp(-y[3:] ** 2) + jnp.log1p(jnp.abs(y[:3])) * self.k
        # indexing with indices known when generating: gather, dynamic slices, scatter
        picked = y[jnp.array([0, 2, 5])] + jax.lax.dynamic_slice(y, (2,), (3,))
        tail = jax.lax.dynamic_update_slice(tail, picked[:2] * 0.5, (1,)).at[0].set(picked[2])
        return jnp.concatenate([out, tail]).at[jnp.array([1, 4])].add(y[:2] * self.a[0])


@native
def test_generator_primitives_on_a_toy_field():
    n, rng = 64, np.random.default_rng(3)
    toy = Toy(a=jnp.asarray(rng.normal(size=(n, 3))), k=jnp.asarray(rng.integers(-3, 4, n)),
              flag=jnp.asarray(rng.random(n) < 0.3))
    y, t = rng.normal(0, 1, (n, 6)), rng.uniform(-1, 1, n)
    model = models.lane_model(toy, n_state=6)
    assert {"cumsum", "clamp", "reduce_max", "reduce_min", "concatenate", "reshape", "iota", "and", "or", "not",
            "gather", "dynamic_slice", "dynamic_update_slice", "scatter", "scatter-add"} <= set(model.primitives)
    assert model.active == -1
    ref = np.asarray(jax.vmap(lambda f, tt, yy: f(tt, yy, None))(toy, t, y))
    np.testing.assert_allclose(np.asarray(engine.native_rhs(toy, t, y)), ref, rtol=RTOL, atol=1e-300)


@pytest.mark.parametrize("fn,name", [
    (lambda y: jnp.tanh(y), "'tanh'"),
    (lambda y: jnp.sort(y), "'sort'"),
    (lambda y: y[jnp.argmax(y)] * y, "'argmax'"),
    (lambda y: y.at[(y[0] > 0).astype(jnp.int32)].add(1.0), "indices computed from the state"),
])
def test_unsupported_primitive_is_named(fn, name):
    with pytest.raises(codegen.UnsupportedPrimitive, match=name) as e:
        codegen.generate(lambda leaves, t, y: fn(y), [], 3)
    assert "engine='refill'" in str(e.value)


def test_integer_arithmetic_that_doubles_cannot_carry_is_refused():
    leaves = [jax.ShapeDtypeStruct((), jnp.int64)]
    with pytest.raises(codegen.UnsupportedPrimitive, match="integer division"):
        codegen.generate(lambda lv, t, y: y * (lv[0] // 2), leaves, 2)
    with pytest.raises(codegen.UnsupportedPrimitive, match="float to an integer"):
        codegen.generate(lambda lv, t, y: y * y[0].astype(jnp.int32), [], 2)


def test_lane_constants_are_hoisted_out_of_the_rhs():
    # Everything that depends on the parameters only (masses, stiffnesses, the cutting arm at a
    # constant speed, eq. 19's coefficients) is computed once per point in jd_pre.
    m = models.default_model()
    pre, rhs = m.source.split("JD_INLINE void jd_rhs")
    assert m.n_pre >= 5 and "k[" in rhs
    assert "vsqrt" in pre  # the cutting arm's square root (eq. 8) is a lane constant ...
    assert rhs.count("vsqrt") == 2  # ... the field evaluates only r and V's


@native
def test_native_follows_an_edited_vector_field(monkeypatch, tmp_path):
    """Replace the friction law (eq. 7/12) in the running process, then add a term to the
    field's method: each time the next native sweep generates and builds a new model and
    agrees with the refill engine's sweep of the edited model, and both differ from the
    original."""
    p = jd.presets["bounce_whirl"].replace(start="steady")
    grid = {"rpm": np.array([30.0, 60.0]), "wob": np.array([50e3])}
    kw = dict(t1=3.0, t_transient=1.5, progress=False)
    before = jd.sweep(p, grid, engine="native", **kw)
    n_models = len(models._MODELS)
    original = vector_field.friction
    monkeypatch.setattr(vector_field, "friction", lambda v, *a, **k: 1.5 * original(v, *a, **k))
    edited = jd.sweep(p, grid, engine="native", **kw)
    refill = jd.sweep(p, grid, engine="refill", **kw)
    assert len(models._MODELS) == n_models + 1  # a new generated model (and library) for the edit
    assert np.all(edited.result == RESULTS.SUCCESS)
    for k in ("mean_phi_dot", "max_r", "mean_torque"):
        np.testing.assert_allclose(edited.metrics[k], refill.metrics[k], rtol=1e-5, err_msg=k)
    assert not np.allclose(edited.metrics["mean_torque"], before.metrics["mean_torque"], rtol=1e-3)
    monkeypatch.setattr(vector_field, "friction", original)
    again = jd.sweep(p, grid, engine="native", **kw)  # back to the original: its model, from the cache
    np.testing.assert_array_equal(again.metrics["mean_torque"], before.metrics["mean_torque"])
    assert len(models._MODELS) == n_models + 1
    # An extra term in the field's method (extra torsional damping, written as users write
    # it: `dy.at[7].add(...)`, a scatter-add)
    call = vector_field.DrillStringField.__call__
    monkeypatch.setattr(vector_field.DrillStringField, "__call__",
                        lambda self, t, y, args=None: call(self, t, y, args).at[7].add(-0.05 * y[7]))
    damped = jd.sweep(p, grid, engine="native", **kw)
    refill = jd.sweep(p, grid, engine="refill", **kw)
    assert len(models._MODELS) == n_models + 2
    np.testing.assert_allclose(damped.metrics["mean_phi_dot"], refill.metrics["mean_phi_dot"], rtol=1e-5)
    assert np.all(damped.metrics["mean_phi_dot"] < before.metrics["mean_phi_dot"] * 0.99)
