"""Coefficients derived from a `DrillString` (paper eq. 14-22; docs/model.md section 4),
and those of the distributed pipe's chain (section 10)."""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax.numpy as jnp

from .contact import cutting
from .params import DrillString
from .stiffness import axial_stiffness, collar_inertia, second_moment, torsional_inertia, torsional_stiffness

__all__ = ["Coefficients", "PipeChain", "derive", "pipe_chain"]


class PipeChain(eqx.Module):
    """The drill pipe as N equal segments (docs/model.md section 10), SI units: segment
    length `h` = l_dp/N (m), segment springs `k_a_seg` = E A_p/h = N k_a (N/m) and
    `k_t_seg` = G J_p/h = N k_t (N m/rad), an interior node's mass `m_node` = ρ A_p h (kg)
    and inertia `J_node` = ρ J_p h (kg m²), its dampers `c_t_node` = c_pt h (N m s/rad,
    eq. 22's Couette formula per metre of pipe) and `c_a_node` = c_a_pipe h (N s/m). The
    BHA node carries half a segment of each (in `Coefficients.J`, `m_a` and the
    vector field's BHA dampers)."""

    h: Any
    k_a_seg: Any
    k_t_seg: Any
    m_node: Any
    J_node: Any
    c_t_node: Any
    c_a_node: Any


def pipe_chain(p: DrillString) -> PipeChain | None:
    """The chain of `p`'s distributed pipe, None for the lumped pipe (`pipe_segments` = 0)."""
    n = p.pipe_segments
    if n == 0:
        return None
    pi = jnp.pi
    h = p.l_dp / n
    area = pi * (p.d_dp_out**2 - p.d_dp_in**2) / 4  # A_p, m²
    polar = pi * (p.d_dp_out**4 - p.d_dp_in**4) / 32  # J_p, m⁴
    c_pt = pi * p.mu_fl * p.d_dp_out**3 / (2 * (p.d_well - p.d_dp_out))  # N m s/rad per m (eq. 22)
    return PipeChain(h=h, k_a_seg=p.E * area / h, k_t_seg=p.G * polar / h, m_node=p.rho * area * h,
                     J_node=p.rho * polar * h, c_t_node=c_pt * h, c_a_node=p.c_a_pipe * h)


class Coefficients(eqx.Module):
    """Lumped coefficients derived from a `DrillString` (paper eq. 14-22), SI units.

    The operating-point values (`omega`, `rop`, `delta_c`, `cut`) are those of the
    `DrillString`'s constant `rpm` and `wob`, for reports; the vector field evaluates the
    same formula (`contact.cutting`) at the inputs Ω(t), W_ob(t) it is given.

    `m_a` and `J` are the BHA's axial mass and inertia in the model: eq. 14 and 16 (a
    third of the pipe at the BHA) for the lumped pipe; with `pipe_segments` N >= 1 the
    collars' terms plus half a segment's (docs/model.md section 10), the rest of the pipe
    in `pipe` (a `PipeChain`; None for the lumped pipe). `k_a`, `k_t` stay the whole
    pipe's static stiffnesses (eq. 17-18) either way.
    """

    m_bha: Any  # kg, collar mass (first term of eq. 14-15)
    m_ad: Any  # kg, fluid added mass (second term of eq. 14-15)
    m_a: Any  # kg, axial mass (eq. 14)
    m_l: Any  # kg, lateral mass (eq. 15)
    J: Any  # kg m^2, torsional inertia (eq. 16)
    k_a: Any  # N/m, axial stiffness of the drill pipe (eq. 17)
    k_t: Any  # N m/rad, torsional stiffness of the drill pipe (eq. 18)
    I: Any  # m^4, collar second moment of area (eq. 20)
    c_h: Any  # kg/m, hydrodynamic drag coefficient (eq. 21)
    c_t: Any  # N m s, torsional viscous damping (eq. 22)
    omega: Any  # rad/s, rotary-table speed
    rop: Any  # m/s, rate of penetration (eq. 9), clipped at 0
    delta_c: Any  # m, depth of cut per revolution 2π ROP/Ω
    cut: Any  # m, cutting moment arm ζ sqrt(D_w δ_c / 2) (eq. 6)
    r_w: Any  # m, well radius D_w/2
    r_co: Any  # m, collar radius De_co/2
    c_w: Any  # m, radial clearance (D_w - De_co)/2
    pipe: PipeChain | None = None  # the distributed pipe's chain (section 10), None: lumped


def derive(p: DrillString) -> Coefficients:
    """Coefficients of eq. 14-22 for the parameters `p`: a `Coefficients` in SI units (with
    the chain's `PipeChain` for a distributed pipe). Works under jit/vmap/grad."""
    pi = jnp.pi
    area_co = p.d_co_out**2 - p.d_co_in**2
    area_dp = p.d_dp_out**2 - p.d_dp_in**2
    m_bha = p.rho * pi * area_co * p.l_bha / 4
    m_ad = p.rho_fl * pi * (p.d_co_in**2 + p.c_am * p.d_co_out**2) * p.l_bha / 4
    m_l = m_bha + m_ad
    chain = pipe_chain(p)
    if chain is None:
        m_a = m_bha + m_ad + p.rho * pi * area_dp * p.l_dp / 12
        J = torsional_inertia(p)
    else:  # section 10: the collars and half a segment; the rest of the pipe is the chain's
        m_a = m_bha + m_ad + chain.m_node / 2
        J = collar_inertia(p) + chain.J_node / 2
    k_a = axial_stiffness(p.E, p.d_dp_out, p.d_dp_in, p.l_dp)
    k_t = torsional_stiffness(p.G, p.d_dp_out, p.d_dp_in, p.l_dp)
    I = second_moment(p.d_co_out, p.d_co_in)
    c_h = 2 * p.rho_fl * p.c_d * p.d_co_out * p.l_bha / (3 * pi)
    c_t = pi * p.mu_fl * p.l_bha * p.d_co_out**3 / (2 * (p.d_well - p.d_co_out))
    omega = p.omega
    rop, delta_c, cut = cutting(p, omega, p.wob)
    return Coefficients(
        m_bha=m_bha, m_ad=m_ad, m_a=m_a, m_l=m_l, J=J, k_a=k_a, k_t=k_t, I=I, c_h=c_h, c_t=c_t,
        omega=omega, rop=rop, delta_c=delta_c, cut=cut,
        r_w=p.d_well / 2, r_co=p.d_co_out / 2, c_w=(p.d_well - p.d_co_out) / 2, pipe=chain,
    )
