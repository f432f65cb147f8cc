"""Stiffnesses of the string and the static bit load (paper eq. 17, 19, 20; docs/model.md
sections 3 item 6 and 5), as the one formula each that the coefficients, the vector field,
the start states and the parameter checks share.

Pure `jax.numpy` on anything array-like (numbers, numpy arrays, tracers); `p` is a
`DrillString` or any object with its field names.
"""

from __future__ import annotations

import jax.numpy as jnp

from .contact import cutting, friction

__all__ = ["second_moment", "axial_stiffness", "torsional_stiffness", "collar_inertia", "torsional_inertia",
           "lateral_stiffness",
           "static_bit_load"]


def second_moment(d_out, d_in):
    """Second moment of area π (D⁴ − d⁴)/64 of a tube (eq. 20), m⁴."""
    return jnp.pi * (d_out**4 - d_in**4) / 64


def axial_stiffness(E, d_out, d_in, length):
    """Axial stiffness E π (D² − d²)/(4 l) of the drill pipe (eq. 17), N/m."""
    return E * jnp.pi * (d_out**2 - d_in**2) / (4 * length)


def torsional_stiffness(G, d_out, d_in, length):
    """Torsional stiffness G π (D⁴ − d⁴)/(32 l) of the drill pipe (eq. 18), N m/rad."""
    return G * jnp.pi * (d_out**4 - d_in**4) / (32 * length)


def collar_inertia(p):
    """The collars' polar inertia ρ π (De⁴ − Di⁴) l_BHA/32 (kg m²), eq. 16's first term."""
    return p.rho * jnp.pi * (p.d_co_out**4 - p.d_co_in**4) * p.l_bha / 32


def torsional_inertia(p):
    """Lumped torsional inertia J of eq. 16 (kg m²): the collars and a third of the drill
    pipe's polar inertia."""
    return collar_inertia(p) + p.rho * jnp.pi * (p.d_dp_out**4 - p.d_dp_in**4) * p.l_dp / 96


def lateral_stiffness(form: str, EI, length, T_ob, F_ob):
    """Lateral stiffness k_r of the compressed, twisted BHA (eq. 19), N/m: `form` "paper"
    (as printed, `l²` under EI and `l³` under T_ob) or "consistent" (docs/model.md section 3
    item 6). `EI` in N m², `length` the BHA length (m), `T_ob` (N m), `F_ob` (N)."""
    pi = jnp.pi
    if form == "paper":
        return EI * pi**4 / (2 * length**2) - T_ob * pi**3 / (2 * length**3) - F_ob * pi**2 / (2 * length)
    return EI * pi**4 / (2 * length**3) - T_ob * pi**3 / (2 * length**2) - F_ob * pi**2 / (2 * length)


def static_bit_load(p, k_a, r_w, omega, wob):
    """The bit's static load at the operating point Ω (rad/s), W_ob (N): `(z_s, T_s)`, the
    balance z_s = W_ob/(k_a + k_c) (m) of the pipe spring and the rock, and the bit torque
    T_s (N m) of eq. 6 there with the bit turning at Ω (docs/model.md section 5); the bit
    force is k_c z_s. `k_a` (N/m) of eq. 17, `r_w` (m) the well radius."""
    z_s = wob / (k_a + p.k_c)
    _, _, cut = cutting(p, omega, wob)
    T_s = p.k_c * z_s * ((2.0 / 3.0) * r_w * friction(omega, p.eps, p.tau, p.mu_e, p.mu_d) + cut)
    return z_s, T_s
