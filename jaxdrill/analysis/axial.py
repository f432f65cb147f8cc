"""The axial mode's linear forced response to the rock profile, and the bit-bounce boundary
it predicts (docs/model.md section 6b).

On the rock, eq. 3 with eq. 5 is linear: m_a z̈ + c_a ż + (k_a + k_c) z = W_ob + k_c s_o
sin(n_b φ). With the bit turning steadily (φ = Ω t) the lobes force it at ω = n_b Ω, and
the steady response is z = z_s + Im(A e^{iωt}) with the static compression
z_s = W_ob/(k_a + k_c) and the complex amplitude

    A = k_c s_o / (k_a + k_c − m_a ω² + i c_a ω).

The bit's penetration p_b = z − s_o sin(n_b φ) then swings by |A − s_o| =
s_o |k_a − m_a ω² + i c_a ω| / |k_a + k_c − m_a ω² + i c_a ω| about z_s, and the bit leaves
the rock (bit-bounce, the off-rock criterion of section 6) where |A − s_o| > z_s, i.e. below
the weight on bit

    W_c = (k_a + k_c) s_o |k_a − m_a ω² + i c_a ω| / |k_a + k_c − m_a ω² + i c_a ω|.

A linear prediction: it ignores the torsional coupling (φ̇ is not Ω in stick-slip) and what
happens once the bit is off (the contact law switches), so it marks where the quiet state
stops existing, not the whole region where bouncing is stable (the model is bistable:
section 5b).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

from ..model.coefficients import derive
from ..model.params import DrillString

__all__ = ["AxialResponse", "axial_response"]


class AxialResponse(NamedTuple):
    """The linear forced response of the axial mode on the rock (SI units): `omega_f`
    (rad/s) the lobes' forcing frequency n_b Ω; `z_s` (m) the static compression
    W_ob/(k_a + k_c); `amplitude` (m) |A| of the bit's displacement; `swing` (m) |A − s_o|,
    the amplitude of the penetration p_b; `w_critical` (N) the weight on bit below which the
    bit leaves the rock; `bounces` (bool) W_ob < `w_critical`; `margin` (-) swing / z_s − 1
    (> 0: predicted to bounce)."""

    omega_f: Any
    z_s: Any
    amplitude: Any
    swing: Any
    w_critical: Any
    bounces: Any
    margin: Any


def axial_response(p: DrillString) -> AxialResponse:
    """The axial mode's linear forced response and its bit-bounce boundary for `p` (at its
    `rpm` and `wob`; docs/model.md section 6b), an `AxialResponse` in SI units; works on
    batched fields (a grid's values) and under jit/vmap. Raises `TypeError` if `p` is not a
    `DrillString`."""
    if not isinstance(p, DrillString):
        raise TypeError(f"`p` must be a jaxdrill.DrillString, got {type(p).__name__}.")
    c = derive(p)
    om = p.n_b * c.omega
    k = c.k_a + p.k_c
    # |k_a − m ω² + i c ω| and |k_a + k_c − m ω² + i c ω| without complex arithmetic
    num = jnp.hypot(c.k_a - c.m_a * om**2, p.c_a * om)
    den = jnp.hypot(k - c.m_a * om**2, p.c_a * om)
    z_s = p.wob / k
    swing = p.s_o * num / den
    w_crit = k * swing
    return AxialResponse(omega_f=om, z_s=z_s, amplitude=p.k_c * p.s_o / den, swing=swing, w_critical=w_crit,
                         bounces=p.wob < w_crit, margin=swing / jnp.where(z_s > 0, z_s, 1.0) - 1.0)
