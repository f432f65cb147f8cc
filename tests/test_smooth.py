"""Smooth contact: convergence to the exact model as delta -> 0, gradients against finite
differences, and gradient safety of the vector field at the well centre."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill.model import ConstantInput, DrillStringField
from jaxdrill.solve.results import RESULTS
from jaxdrill.solve.integrate import TRACE_COUNT, solve_arrays

SUCCESS = RESULTS.SUCCESS

from conftest import PIN, TIGHT, case_params, save_grid

# --------------------------------------------------------------------------------------
# Smooth -> exact
# --------------------------------------------------------------------------------------

DELTAS = [1e-4, 3e-5, 1e-5, 3e-6]  # m (s_o = 1e-3 m, so 0.1 s_o down to 0.003 s_o)


def test_smooth_converges_to_exact(runs):
    """Trajectory error over 5 s (preset normal), max over r, z, φ̇ of
    max_t |smooth − exact| / max_t |exact|, falls with every decrease of the width.

    Both runs use Dopri8 at rtol 1e-12, atol 1e-14 so that the solver's own error (~1e-10)
    is far below the surrogate's (measured 2e-2 at delta = 1e-4 down to 1e-5 at 3e-6)."""
    exact = runs.jaxdrill("normal")
    p, _, y0 = case_params("normal")
    errors = []
    n0 = None
    for d in DELTAS:
        sm = jd.simulate(p, t1=5.0, ts=save_grid(), y0=y0, contact="smooth", delta=d, **TIGHT)
        assert sm.success, sm.message
        if n0 is None:
            n0 = TRACE_COUNT["solve"]
        e = max(
            float(np.max(np.abs(np.asarray(getattr(sm, n)) - np.asarray(getattr(exact, n)))))
            / float(np.max(np.abs(np.asarray(getattr(exact, n)))))
            for n in ("r", "z", "phi_dot")
        )
        errors.append(e)
    assert TRACE_COUNT["solve"] == n0  # delta is data, not a static switch: no retrace
    errors = np.array(errors)
    assert np.all(np.diff(errors) < 0), errors  # strictly decreasing
    # Each step down in delta (factor ~3) cuts the error by a real factor, not noise.
    assert np.all(errors[1:] / errors[:-1] < 0.5), errors
    assert errors[-1] < errors[0] / 100, errors  # overall (33x smaller width)
    assert errors[-1] < 1e-4, errors


def test_smooth_force_law():
    # delta softplus(pen/delta) >= max(pen, 0), within delta ln 2, and -> max as delta -> 0.
    from jaxdrill.model.contact import penetration_force

    pen = jnp.linspace(-5e-3, 5e-3, 1001)
    exact = np.asarray(penetration_force(2.5e7, pen, "exact", 1e-4))
    for d in (1e-4, 1e-5, 1e-6):
        sm = np.asarray(penetration_force(2.5e7, pen, "smooth", d))
        assert np.all(sm >= exact * (1 - 1e-15))  # (up to rounding, where sm ≈ exact)
        assert np.max(sm - exact) <= 2.5e7 * d * np.log(2) * (1 + 1e-12)
    with pytest.raises(ValueError, match="contact"):
        penetration_force(2.5e7, pen, "soft", 1e-4)


# --------------------------------------------------------------------------------------
# Gradients of a smooth-contact scalar against central finite differences
# --------------------------------------------------------------------------------------

_BASE = jd.presets["normal"].replace(**PIN)
_TS = jnp.linspace(0.0, 2.0, 201)
_THETA0 = np.array([44.763e3, 30.0, 2000.0])  # wob (N), rpm (rev/min), l_dp (m)


def _mean_penetration(theta):
    """Mean bit penetration p_b = z − s_o sin(n_b φ) (m) over 2 s, smooth contact
    (delta = 1e-4 m), from the default initial state (which depends on theta too)."""
    wob, rpm, l_dp = theta[0], theta[1], theta[2]
    p = _BASE.replace(wob=wob, rpm=rpm, l_dp=l_dp)
    inputs = ConstantInput.from_params(p)
    # Dopri8 at rtol 1e-11: the finite differences below need the solve accurate to far
    # better than (FD step)^2-sized changes of the objective.
    ys, code = solve_arrays(
        p, None, _TS, 2.0, inputs,
        jd.SolveSettings(contact="smooth", delta=1e-4, solver="dopri8", rtol=1e-11, atol=1e-13, max_steps=8192),
    )[1:3]
    p_b = ys[:, 4] - p.s_o * jnp.sin(p.n_b * ys[:, 6])
    return jnp.mean(p_b), code


@pytest.fixture(scope="module")
def objective():
    return jax.jit(_mean_penetration)


def test_grad_matches_finite_differences(objective):
    value, code = objective(jnp.asarray(_THETA0))
    assert int(code) == SUCCESS
    assert 0 < float(value) < 1e-2
    grad = np.asarray(jax.jit(jax.grad(lambda th: _mean_penetration(th)[0]))(jnp.asarray(_THETA0)))
    assert np.all(np.isfinite(grad)) and np.all(grad != 0), grad

    # Central differences with a relative step of 1e-4: the truncation error is
    # O(h^2 f''') ~ 1e-8 relative, and the rounding/solver error ~ 1e-11 |f| / h, both far
    # below the 1e-4 being checked (measured agreement: ~1e-6).
    for i, name in enumerate(("wob", "rpm", "l_dp")):
        h = 1e-4 * _THETA0[i]
        e = np.zeros(3)
        e[i] = h
        fp = float(objective(jnp.asarray(_THETA0 + e))[0])
        fm = float(objective(jnp.asarray(_THETA0 - e))[0])
        fd = (fp - fm) / (2 * h)
        assert grad[i] == pytest.approx(fd, rel=1e-4), (name, grad[i], fd)


# --------------------------------------------------------------------------------------
# Gradient safety at the well centre (r = 0, V = 0)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("contact", ["exact", "smooth"])
@pytest.mark.parametrize("stiffness", ["paper", "consistent"])
def test_vector_field_gradient_finite_at_centre(contact, stiffness):
    p = jd.presets["normal"].replace(lateral_stiffness=stiffness)
    y = jnp.asarray(jd.initial_state(p)).at[:4].set(0.0)  # x = y = ẋ = ẏ = 0

    def field_for(q):
        return DrillStringField(
            p=q, coeffs=jd.derive(q), inputs=ConstantInput.from_params(q),
            delta=jnp.asarray(1e-4), contact=contact,
        )

    f = field_for(p)
    out = f(0.0, y, None)
    assert np.all(np.isfinite(np.asarray(out)))

    # Reverse mode wrt the state, of every output component (the full Jacobian) ...
    jac_rev = jax.jacrev(lambda s: f(0.0, s, None))(y)
    # ... forward mode ...
    jac_fwd = jax.jacfwd(lambda s: f(0.0, s, None))(y)
    assert np.all(np.isfinite(np.asarray(jac_rev))) and np.all(np.isfinite(np.asarray(jac_fwd)))
    np.testing.assert_allclose(np.asarray(jac_rev), np.asarray(jac_fwd), rtol=1e-12, atol=1e-12)
    # ... and wrt the parameters.
    gp = jax.grad(lambda q: jnp.sum(field_for(q)(0.0, y, None)))(p)
    assert all(np.all(np.isfinite(np.asarray(v))) for v in jax.tree_util.tree_leaves(gp))


@pytest.mark.parametrize("contact", [pytest.param("exact", marks=pytest.mark.slow), "smooth"])
def test_grad_through_a_solve_started_at_the_centre(contact):
    # A whole (short) solve from the centre at rest: the gradient wrt wob is finite.
    p0 = jd.presets["normal"]
    y0 = jnp.asarray(jd.initial_state(p0)).at[:4].set(0.0)
    ts = jnp.linspace(0.0, 0.2, 5)

    def loss(wob):
        p = p0.replace(wob=wob)
        ys = solve_arrays(p, y0, ts, 0.2, ConstantInput.from_params(p),
                          jd.SolveSettings(contact=contact, max_steps=512)).ys
        return jnp.sum(ys[-1, :4] ** 2) + jnp.mean(ys[:, 4])

    g = jax.grad(loss)(jnp.asarray(44.763e3))
    assert np.isfinite(float(g)) and float(g) != 0.0
