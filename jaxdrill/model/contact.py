"""Contact laws: friction (eq. 7, 12), cutting (eq. 6, 8, 9) and the two penetration laws
(bit-rock eq. 5, wall eq. 10-11), exact or smoothed.

Everything here is gradient-safe: operands of `sqrt`, division and `atan2` are masked
before the nonsmooth function, so `jax.grad` sees no NaN from the branch not taken.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = [
    "friction",
    "rate_of_penetration",
    "cutting_arm",
    "cutting",
    "penetration_force",
    "safe_norm",
    "safe_sqrt",
]


def safe_sqrt(x):
    """sqrt(max(x, 0)) with a finite (zero) gradient at and below 0."""
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


def safe_norm(a, b):
    """hypot(a, b) with a zero (not NaN) gradient at the origin."""
    s = a * a + b * b
    return safe_sqrt(s)


def friction(v, eps, tau, mu_e, mu_d):
    """Friction coefficient f(v) of eq. 7 (bit) and eq. 12 (wall), dimensionless.

    f(v) = (2/π) atan(ε v) ((μ_e − μ_d)/(1 + τ|v|) + μ_d): a regularised Coulomb law that
    decays from the static μ_e to the dynamic μ_d. `v` in rad/s (bit) or m/s (wall).
    """
    return (2.0 / jnp.pi) * jnp.arctan(eps * v) * ((mu_e - mu_d) / (1.0 + tau * jnp.abs(v)) + mu_d)


def rate_of_penetration(c1, c2, wob, omega, *, clip: bool = True):
    """Average rate of penetration, eq. 9: ROP = c1 W_ob sqrt(Ω) + c2, in m/s, clipped at 0
    (a negative ROP means the bit does not cut; docs/model.md section 2). `clip=False`
    returns the unclipped value (for the construction-time warning)."""
    rop = c1 * wob * safe_sqrt(omega) + c2
    return jnp.maximum(rop, 0.0) if clip else rop


def cutting(p, omega, wob):
    """The cutting terms at the operating point (Ω in rad/s, W_ob in N) of the
    `DrillString` `p`: `(rop, delta_c, cut)` = ROP of eq. 9 (m/s, clipped at 0), the depth
    of cut per revolution δ_c = 2π ROP/Ω (eq. 8, m) and the moment arm ζ sqrt(D_w δ_c/2)
    of eq. 6 (m). Where Ω ≤ 0 (a stopped table) all three are 0.

    The one formula behind `derive`'s operating-point values, the vector field (which
    evaluates it at Ω(t), W_ob(t) of a schedule), the initial state and the optimiser's
    ROP normalisation."""
    # Mask Ω before sqrt and the division, so the branch not taken has finite gradients.
    moving = omega > 0
    om = jnp.where(moving, omega, 1.0)
    rop = jnp.where(moving, rate_of_penetration(p.c1, p.c2, wob, om), 0.0)
    delta_c = 2.0 * jnp.pi * rop / om
    return rop, delta_c, cutting_arm(p.zeta, p.d_well, delta_c)


def cutting_arm(zeta, d_well, delta_c):
    """Cutting moment arm ζ sqrt(D_w δ_c / 2) of eq. 6, in m (0 where δ_c ≤ 0)."""
    return zeta * safe_sqrt(d_well * delta_c / 2.0)


def penetration_force(k_c, pen, contact: str, delta):
    """Contact force k_c · max(0, pen) (eq. 5, 10), in N.

    `contact="exact"` is the switching law. `contact="smooth"` replaces max(0, pen) with
    the C^∞ surrogate δ·softplus(pen/δ), which lies above max(0, pen) by at most δ ln 2 and
    tends to it uniformly as δ → 0; `delta` is its width in m. `k_c` in N/m, `pen` in m.
    Any other `contact` raises `ValueError`.
    """
    if contact == "exact":
        return k_c * jnp.maximum(pen, 0.0)
    if contact == "smooth":
        return k_c * delta * jax.nn.softplus(pen / delta)
    raise ValueError(f"`contact` must be 'exact' or 'smooth', got {contact!r}.")
