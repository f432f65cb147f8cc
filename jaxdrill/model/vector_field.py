"""The equations of motion (paper eq. 1-4, corrected as in docs/model.md section 3) as a
diffrax vector field, in Cartesian lateral coordinates, and the default initial state.

State `y` (9 numbers, docs/model.md section 1): x, y, ẋ, ẏ (m, m/s; geometric centre of
the collars), z, ż (m, m/s; bit, positive downward), φ, φ̇ (rad, rad/s; bit), φ_rt (rad;
table); with a top drive (section 9) two more, ω_td (rad/s) and e_I (rad): `state_names(p)`.
The first axis of `y` is the state; further axes (lanes) broadcast, so the same field
serves one run and a structure-of-arrays batch of shape (n_state, lanes).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import equinox as eqx
import jax.numpy as jnp

from .coefficients import Coefficients, derive
from .contact import cutting, friction, penetration_force, safe_norm
from .inputs import AbstractInput, ConstantInput
from .params import START_STATES, DrillString
from .stiffness import lateral_stiffness, static_bit_load
from .top_drive import TOP_DRIVE_STATES, ZTORQUE_STATES, drive_states, motor_torque, set_point

__all__ = ["Forces", "DrillStringField", "initial_state", "check_start", "STATE_NAMES", "state_names",
           "names_of_states"]

STATE_NAMES = ("x", "y", "x_dot", "y_dot", "z", "z_dot", "phi", "phi_dot", "phi_rt")
# Every state any model has, in order: a run's n states are the first n of these.
_ALL_STATES = STATE_NAMES + TOP_DRIVE_STATES + ZTORQUE_STATES


def names_of_states(n_state: int | None = None) -> tuple[str, ...]:
    """The names of a saved state of width `n_state` (9, 11 or 13), for records and files
    that keep the states but not the model; None: every state any model has."""
    return _ALL_STATES if n_state is None else _ALL_STATES[:n_state]


def state_names(p: DrillString) -> tuple[str, ...]:
    """The names of the state of `p`'s model, in order: `STATE_NAMES`, then ω_td and e_I
    (`omega_td`, `e_i`) if `p` has a top drive, and Z-Torque's filtered torques
    (`torque_lp`, `torque_slow`) for `law="ztorque"`. Its length is the state size."""
    return STATE_NAMES + drive_states(p.top_drive)


class Forces(NamedTuple):
    """Contact forces and kinematics at one state (SI units)."""

    F_ob: Any  # N, bit-rock normal force (eq. 5)
    T_ob: Any  # N m, bit torque (eq. 6)
    F_cr: Any  # N, wall normal force (eq. 10)
    F_ct: Any  # N, wall friction force (eq. 11)
    k_r: Any  # N/m, lateral stiffness (eq. 19)
    p_b: Any  # m, bit penetration z - s_o sin(n_b φ)
    r: Any  # m, radial displacement
    V: Any  # m/s, speed of the geometric centre
    r_theta_dot: Any  # m/s, tangential velocity r θ̇
    sin_d: Any  # sin(φ − θ)
    cos_d: Any  # cos(φ − θ)
    omega: Any  # rad/s, table speed (the set-point Ω_ref with a top drive) at this time
    wob: Any  # N, weight on bit at this time
    rop: Any  # m/s, eq. 9 at this time
    T_m: Any  # N m, torque the table delivers: the pipe spring's k_t (φ_rt − φ) at a
    #           prescribed speed, the saturated PI motor torque with a top drive (section 9)


class DrillStringField(eqx.Module):
    """Vector field dy/dt = f(t, y) of the drill string, a diffrax-style callable
    `field(t, y, args)` (args unused).

    - `p`, `coeffs`: the parameters and their derived coefficients (`derive(p)`), computed
      once per run;
    - `inputs`: Ω(t), W_ob(t) (a `ConstantInput` or a `Schedule`);
    - `delta` (m): width of the smooth contact surrogate (used when `contact="smooth"`);
    - `contact`: "exact" or "smooth" (static: it selects a different graph);
    - `active`: None (always active) or a boolean array; where False the state is frozen
      (zero vector field), which is how an invalid lane of a batch is parked.
    """

    p: DrillString
    coeffs: Coefficients
    inputs: AbstractInput
    delta: Any
    contact: str = eqx.field(static=True, default="exact")
    active: Any = None

    def forces(self, t, y) -> Forces:
        """The contact laws and kinematics of docs/model.md section 2 at time `t`, state `y`."""
        p, c = self.p, self.coeffs
        x, yy, xd, yd, z, zd, phi, phid, _ = (y[i] for i in range(9))
        omega, wob = self.inputs(t)

        r = safe_norm(x, yy)
        # θ is undefined at the centre: mask before dividing so gradients stay finite there.
        has_r = r > 0
        r_s = jnp.where(has_r, r, 1.0)
        sphi, cphi = jnp.sin(phi), jnp.cos(phi)
        sin_d = jnp.where(has_r, (x * sphi - yy * cphi) / r_s, 0.0)
        cos_d = jnp.where(has_r, (x * cphi + yy * sphi) / r_s, 1.0)
        r_theta_dot = jnp.where(has_r, (x * yd - yy * xd) / r_s, 0.0)
        V = safe_norm(xd, yd)

        # Cutting (eq. 8-9) follows the operating inputs.
        rop, _, cut = cutting(p, omega, wob)

        # Bit-rock contact (eq. 5-6, corrected sign of the contact condition: section 3 item 5).
        p_b = z - p.s_o * jnp.sin(p.n_b * phi)
        F_ob = penetration_force(p.k_c, p_b, self.contact, self.delta)
        T_ob = F_ob * ((2.0 / 3.0) * c.r_w * friction(phid, p.eps, p.tau, p.mu_e, p.mu_d) + cut)

        # Wall contact (eq. 10-13).
        F_cr = penetration_force(p.k_c, r - c.c_w, self.contact, self.delta)
        v_rel = r_theta_dot + c.r_co * phid
        F_ct = friction(v_rel, p.eps, p.tau, p.mu_e, p.mu_d) * F_cr

        # Lateral stiffness of the compressed, twisted BHA (eq. 19; section 3 item 6).
        k_r = lateral_stiffness(p.lateral_stiffness, p.E * c.I, p.l_bha, T_ob, F_ob)
        if p.top_drive is None:
            T_m = c.k_t * (y[8] - phi)
        else:
            T_m = motor_torque(p.top_drive, set_point(p.top_drive, omega, y), y[9], y[10],
                               smooth=self.contact == "smooth")
        return Forces(F_ob, T_ob, F_cr, F_ct, k_r, p_b, r, V, r_theta_dot, sin_d, cos_d, omega, wob, rop, T_m)

    def __call__(self, t, y, args=None):
        p, c = self.p, self.coeffs
        f = self.forces(t, y)
        x, yy, xd, yd, z, zd, phi, phid, phi_rt = (y[i] for i in range(9))
        sphi, cphi = jnp.sin(phi), jnp.cos(phi)
        r_s = jnp.where(f.r > 0, f.r, 1.0)
        ux = jnp.where(f.r > 0, x / r_s, 0.0)
        uy = jnp.where(f.r > 0, yy / r_s, 0.0)

        # Torsion first (eq. 4, section 3 items 3-4): the lateral equations need φ̈.
        phidd = (
            -c.c_t * phid
            - c.k_t * (phi - phi_rt)
            - f.T_ob
            + p.e_o * c.c_h * f.V * (yd * cphi - xd * sphi)
            - f.F_cr * p.e_o * f.sin_d
            - f.F_ct * (c.r_co - p.e_o * f.cos_d)
        ) / c.J
        # Lateral (eq. 1-2 in Cartesian form, section 3 items 1-2).
        m = c.m_l
        xdd = (
            -f.k_r * x - c.c_h * f.V * xd - f.F_cr * ux + f.F_ct * uy
            + m * p.e_o * (phid**2 * cphi + phidd * sphi)
        ) / m
        ydd = (
            -f.k_r * yy - c.c_h * f.V * yd - f.F_cr * uy - f.F_ct * ux
            + m * p.e_o * (phid**2 * sphi - phidd * cphi)
        ) / m
        # Axial (eq. 3).
        zdd = (f.wob - f.F_ob - p.c_a * zd - c.k_a * z) / c.m_a
        if p.top_drive is None:  # the paper's prescribed table speed: φ̇_rt = Ω(t)
            dy = jnp.stack([xd, yd, xdd, ydd, zd, zdd, phid, phidd, jnp.broadcast_to(f.omega, phid.shape)])
        else:  # the top drive of section 9: J_td ω̇_td = T_m − k_t (φ_rt − φ), ė_I = ω_set − ω_td
            td, om_td = p.top_drive, y[9]
            T_p = c.k_t * (phi_rt - phi)
            rows = [xd, yd, xdd, ydd, zd, zdd, phid, phidd, om_td, (f.T_m - T_p) / td.j_td,
                    set_point(td, f.omega, y) - om_td]
            if td.law == "ztorque":  # the torque measurement's low-pass and its slow part
                rows += [(T_p - y[11]) / td.tau_lp, (y[11] - y[12]) / td.tau_hp]
            dy = jnp.stack(rows)
        if self.active is None:  # a structural switch (no leaf), so no select in the graph
            return dy
        return jnp.where(self.active, dy, 0.0)


def check_start(start) -> str:
    """`start` if it names a start state of docs/model.md section 5, else a `ValueError`."""
    if start not in START_STATES:
        raise ValueError(f"`start` must be one of {', '.join(map(repr, START_STATES))}, got {start!r}.")
    return start


def initial_state(p: DrillString, inputs: AbstractInput | None = None, coeffs: Coefficients | None = None,
                  start: str | None = None):
    """A named initial state of docs/model.md section 5 (SI units).

    Returns the 9-vector [x, y, ẋ, ẏ, z, ż, φ, φ̇, φ_rt], with a top drive the 11-vector
    that adds [ω_td, e_I] (section 9: ω_td = Ω, e_I = T₀/k_i so that the motor gives the
    steady pipe torque T₀ at t = 0; at "rest" both 0). With a schedule the operating
    point at t = 0 is used. `coeffs`: `derive(p)` where the caller has it already (a built
    vector field), else derived here. `start` (default `p.start`, itself "steady" unless
    the `DrillString` says otherwise):

    - "steady": a first guess at steady drilling, the collars on the
      self-centred orbit (r = e_o) turning with the table;
    - "wall": as "steady", but the collars' centre on the wall (r = c_w, zero penetration)
      opposite the mass centre, θ₀ = φ₀ + π, whirling backward at θ̇₀ = −Ω;
    - "rest": the string at rest on the rock (x = y = ẋ = ẏ = 0, z = W_ob/(k_a + k_c),
      ż = φ = φ̇ = φ_rt = 0) while the table turns at Ω from t = 0.

    The model is multistable (docs/model.md section 5b): the start decides, at many
    operating points, whether a run whirls or bounces.
    """
    start = check_start(p.start if start is None else start)
    c = derive(p) if coeffs is None else coeffs
    if inputs is None:
        inputs = ConstantInput.from_params(p)
    omega, wob = inputs(jnp.asarray(0.0))
    z_s, T0 = static_bit_load(p, c.k_a, c.r_w, omega, wob)
    zero = jnp.zeros_like(z_s)
    if start == "rest":
        return jnp.stack([zero, zero, zero, zero, z_s, zero, zero, zero, zero]
                         + [zero] * len(drive_states(p.top_drive)))
    phi0 = -T0 / c.k_t
    # Undamped linear forced response of the axial mode in contact, clipped (resonance).
    A = p.k_c * p.s_o / (c.k_a + p.k_c - c.m_a * (p.n_b * omega) ** 2)
    A = jnp.clip(A, -10 * p.s_o, 10 * p.s_o)
    z0 = z_s + A * jnp.sin(p.n_b * phi0)
    zd0 = A * p.n_b * omega * jnp.cos(p.n_b * phi0)
    if start == "wall":
        # Opposite the mass centre (θ₀ = φ₀ + π), on the wall, rolling backward (θ̇₀ = −Ω).
        x0 = -c.c_w * jnp.cos(phi0)
        y0 = -c.c_w * jnp.sin(phi0)
        xd0 = omega * y0
        yd0 = -omega * x0
    else:
        x0 = -p.e_o * jnp.cos(phi0)
        y0 = -p.e_o * jnp.sin(phi0)
        xd0 = -omega * y0
        yd0 = omega * x0
    td = [] if p.top_drive is None else [omega + zero, T0 / p.top_drive.k_i]
    if p.top_drive is not None and p.top_drive.law == "ztorque":  # the filters settled on T₀
        td += [T0 + zero, T0 + zero]
    return jnp.stack([x0, y0, xd0, yd0, z0, zd0, phi0, omega, zero, *td])
