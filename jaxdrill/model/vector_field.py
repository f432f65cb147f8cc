"""The equations of motion (paper eq. 1-4, corrected as in docs/model.md section 3) as a
diffrax vector field, in Cartesian lateral coordinates, and the named initial states.

State `y` (docs/model.md section 1): x, y, ẋ, ẏ (m, m/s; geometric centre of the collars),
z, ż (m, m/s; bit, positive downward), φ, φ̇ (rad, rad/s; bit), φ_rt (rad; table); with a
top drive (section 9) ω_td (rad/s) and e_I (rad), with Z-Torque its two filtered torques,
and with a distributed pipe (section 10) its interior nodes' angles, rates, axial
displacements and velocities. `StateLayout` (`state_layout(p)`) says which entry is
which; nothing here writes an index. The first axis of `y` is the state; further axes
(lanes) broadcast, so the same field serves one run and a structure-of-arrays batch of
shape (n_state, lanes).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import equinox as eqx
import jax.numpy as jnp

from .coefficients import Coefficients, PipeChain, derive
from .contact import cutting, friction, penetration_force, safe_norm
from .inputs import AbstractInput, ConstantInput
from .layout import BHA_STATES, StateLayout, state_layout
from .params import START_STATES, DrillString
from .stiffness import lateral_stiffness, static_bit_load
from .top_drive import motor_torque, set_point

__all__ = ["Forces", "DrillStringField", "initial_state", "check_start", "STATE_NAMES", "state_names"]

STATE_NAMES = BHA_STATES  # the paper's nine states, the first entries of every model's state
"""The names of the paper's nine states, `("x", "y", "x_dot", "y_dot", "z", "z_dot", "phi",
"phi_dot", "phi_rt")` (SI: m, m/s, rad, rad/s; docs/model.md section 1): the first entries of
every model's state (`state_names(p)` and `state_layout(p)` give the whole state)."""


def state_names(p: DrillString) -> tuple[str, ...]:
    """The names of the state of `p`'s model, in order (`state_layout(p).names`):
    `STATE_NAMES`, then ω_td and e_I (`omega_td`, `e_i`) if `p` has a top drive,
    Z-Torque's filtered torques (`torque_lp`, `torque_slow`) for `law="ztorque"`, and the
    distributed pipe's interior nodes (`pipe_phi_1`, ...). Its length is the state size."""
    return state_layout(p).names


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


class _PipeEnds(NamedTuple):
    """What the pipe does to the BHA and the table, and its own rates (section 10)."""

    bit_torque: Any  # N m, the pipe spring's torque on the bit: k (φ − φ above it)
    bit_force: Any  # N, the pipe spring's axial force on the BHA: k (z − u above it)
    top_torque: Any  # N m, the pipe's torque at the surface: k (φ_rt − φ below it)
    c_t: Any  # N m s/rad, the BHA's torsional damping
    c_a: Any  # N s/m, the BHA's axial damping
    rates: dict  # the pipe blocks' time derivatives (none for the lumped pipe)


def _lumped_pipe(p: DrillString, c: Coefficients, y, lay: StateLayout) -> _PipeEnds:
    """The paper's pipe: one torsional spring k_t and one axial spring k_a (eq. 3-4)."""
    phi, phi_rt = y[lay.phi], y[lay.phi_rt]
    return _PipeEnds(c.k_t * (phi - phi_rt), c.k_a * y[lay.z], c.k_t * (phi_rt - phi), c.c_t, p.c_a, {})


def _chain_pipe(p: DrillString, c: Coefficients, y, lay: StateLayout) -> _PipeEnds:
    """The distributed pipe (docs/model.md section 10): N segments between the table (node
    0: φ_0 = φ_rt, u_0 = 0) and the BHA (node N: φ, z), interior nodes 1..N−1."""
    k: PipeChain = c.pipe
    phi, z = y[lay.phi], y[lay.z]
    angle = jnp.concatenate([y[lay.phi_rt][None], y[lay.pipe_phi], phi[None]])  # nodes 0..N
    disp = jnp.concatenate([jnp.zeros_like(z)[None], y[lay.pipe_u], z[None]])
    twist = angle[1:] - angle[:-1]  # rad, segment k+1's twist φ_{k+1} − φ_k, k = 0..N−1
    stretch = disp[1:] - disp[:-1]  # m
    rates = {}
    if lay.pipe_nodes:
        phid_i, ud_i = y[lay.pipe_phi_dot], y[lay.pipe_u_dot]
        rates = {"pipe_phi": phid_i, "pipe_u": ud_i,
                 # J_e φ̈_i = k_t,e (φ_{i−1} − 2φ_i + φ_{i+1}) − c_pt h φ̇_i, and axially alike
                 "pipe_phi_dot": (k.k_t_seg * (twist[1:] - twist[:-1]) - k.c_t_node * phid_i) / k.J_node,
                 "pipe_u_dot": (k.k_a_seg * (stretch[1:] - stretch[:-1]) - k.c_a_node * ud_i) / k.m_node}
    # The BHA keeps the paper's dampers plus half a segment's.
    return _PipeEnds(k.k_t_seg * twist[-1], k.k_a_seg * stretch[-1], -k.k_t_seg * twist[0],
                     c.c_t + k.c_t_node / 2, p.c_a + k.c_a_node / 2, rates)


def pipe_ends(p: DrillString, c: Coefficients, y, lay: StateLayout) -> _PipeEnds:
    """The pipe's forces on the BHA and the table at state `y`: the lumped springs of the
    paper, or the chain of section 10 with its nodes' rates."""
    return _lumped_pipe(p, c, y, lay) if c.pipe is None else _chain_pipe(p, c, y, lay)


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

    `layout` is the state's `StateLayout` (from `p`'s drive and pipe).
    """

    p: DrillString
    coeffs: Coefficients
    inputs: AbstractInput
    delta: Any
    contact: str = eqx.field(static=True, default="exact")
    active: Any = None

    @property
    def layout(self) -> StateLayout:
        return state_layout(self.p)

    def _motor_torque(self, y, omega, top_torque):
        """T_m: the pipe's torque at the table at a prescribed speed, else the PI law's."""
        td, lay = self.p.top_drive, self.layout
        if td is None:
            return top_torque
        fluct = None if td.law != "ztorque" else y[lay.torque_lp] - y[lay.torque_slow]
        return motor_torque(td, set_point(td, omega, fluct), y[lay.omega_td], y[lay.e_i],
                            smooth=self.contact == "smooth")

    def forces(self, t, y) -> Forces:
        """The contact laws and kinematics of docs/model.md section 2 at time `t`, state `y`."""
        p, c, lay = self.p, self.coeffs, self.layout
        x, yy, xd, yd, z, phi, phid = (y[lay.x], y[lay.y], y[lay.x_dot], y[lay.y_dot], y[lay.z], y[lay.phi],
                                       y[lay.phi_dot])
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

        # Wall contact (eq. 10-13), with the wall's own stiffness where it has one (else k_c).
        F_cr = penetration_force(p.wall_stiffness, r - c.c_w, self.contact, self.delta)
        v_rel = r_theta_dot + c.r_co * phid
        F_ct = friction(v_rel, p.eps, p.tau, p.mu_e, p.mu_d) * F_cr

        # Lateral stiffness of the compressed, twisted BHA (eq. 19; section 3 item 6).
        k_r = lateral_stiffness(p.lateral_stiffness, p.E * c.I, p.l_bha, T_ob, F_ob)
        T_m = self._motor_torque(y, omega, pipe_ends(p, c, y, lay).top_torque)
        return Forces(F_ob, T_ob, F_cr, F_ct, k_r, p_b, r, V, r_theta_dot, sin_d, cos_d, omega, wob, rop, T_m)

    def __call__(self, t, y, args=None):
        p, c, lay = self.p, self.coeffs, self.layout
        f = self.forces(t, y)
        pipe = pipe_ends(p, c, y, lay)
        x, yy, xd, yd, zd, phi, phid = (y[lay.x], y[lay.y], y[lay.x_dot], y[lay.y_dot], y[lay.z_dot], y[lay.phi],
                                        y[lay.phi_dot])
        sphi, cphi = jnp.sin(phi), jnp.cos(phi)
        r_s = jnp.where(f.r > 0, f.r, 1.0)
        ux = jnp.where(f.r > 0, x / r_s, 0.0)
        uy = jnp.where(f.r > 0, yy / r_s, 0.0)

        # Torsion first (eq. 4, section 3 items 3-4): the lateral equations need φ̈.
        phidd = (
            -pipe.c_t * phid
            - pipe.bit_torque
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
        zdd = (f.wob - f.F_ob - pipe.c_a * zd - pipe.bit_force) / c.m_a
        rates = {"x": xd, "y": yd, "x_dot": xdd, "y_dot": ydd, "z": zd, "z_dot": zdd, "phi": phid,
                 "phi_dot": phidd, **pipe.rates, **self._table_rates(y, f, pipe.top_torque)}
        dy = lay.pack(rates, like=phid)
        if self.active is None:  # a structural switch (no leaf), so no select in the graph
            return dy
        return jnp.where(self.active, dy, 0.0)

    def _table_rates(self, y, f: Forces, top_torque) -> dict:
        """φ̇_rt, and the top drive's states' rates (section 9): J_td ω̇_td = T_m − T_p with
        T_p the pipe's torque at the top, ė_I = ω_set − ω_td, Z-Torque's filters."""
        td, lay = self.p.top_drive, self.layout
        if td is None:  # the paper's prescribed table speed: φ̇_rt = Ω(t)
            return {"phi_rt": f.omega}
        om_td = y[lay.omega_td]
        fluct = None if td.law != "ztorque" else y[lay.torque_lp] - y[lay.torque_slow]
        out = {"phi_rt": om_td, "omega_td": (f.T_m - top_torque) / td.j_td,
               "e_i": set_point(td, f.omega, fluct) - om_td}
        if td.law == "ztorque":  # the torque measurement's low-pass and its slow part
            out |= {"torque_lp": (top_torque - y[lay.torque_lp]) / td.tau_lp,
                    "torque_slow": (y[lay.torque_lp] - y[lay.torque_slow]) / td.tau_hp}
        return out


def check_start(start) -> str:
    """`start` if it names a start state of docs/model.md section 5, else a `ValueError`."""
    if start not in START_STATES:
        raise ValueError(f"`start` must be one of {', '.join(map(repr, START_STATES))}, got {start!r}.")
    return start


def initial_state(p: DrillString, inputs: AbstractInput | None = None, coeffs: Coefficients | None = None,
                  start: str | None = None):
    """A named initial state of docs/model.md section 5 (SI units), in `state_layout(p)`'s
    order: the 9 states [x, y, ẋ, ẏ, z, ż, φ, φ̇, φ_rt]; with a top drive ω_td, e_I
    (section 9: ω_td = Ω, e_I = T₀/k_i so that the motor gives the steady pipe torque T₀
    at t = 0; at "rest" both 0) and Z-Torque's filters (settled on T₀); with a distributed
    pipe (section 10) its nodes, twisted by the steady torque (φ_i = −i T₀/k_t,e) and
    turning at Ω ("rest": still), stretched statically (u_i = i z_s/N). With a schedule
    the operating point at t = 0 is used. `coeffs`: `derive(p)` where the caller has it
    already (a built vector field), else derived here. `start` (default `p.start`, itself
    "steady" unless the `DrillString` says otherwise):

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
    lay = state_layout(p)
    if start == "rest":
        parts = dict.fromkeys(BHA_STATES + lay.drive_names, zero) | {"z": z_s}
        return lay.pack(parts | _pipe_start(lay, c, z_s, zero, zero, zero))
    phi0 = -T0 / c.k_t
    # Undamped linear forced response of the axial mode in contact, clipped (resonance).
    A = p.k_c * p.s_o / (c.k_a + p.k_c - c.m_a * (p.n_b * omega) ** 2)
    A = jnp.clip(A, -10 * p.s_o, 10 * p.s_o)
    parts = {"z": z_s + A * jnp.sin(p.n_b * phi0), "z_dot": A * p.n_b * omega * jnp.cos(p.n_b * phi0),
             "phi": phi0, "phi_dot": omega, "phi_rt": zero}
    if start == "wall":
        # Opposite the mass centre (θ₀ = φ₀ + π), on the wall, rolling backward (θ̇₀ = −Ω).
        x0, y0 = -c.c_w * jnp.cos(phi0), -c.c_w * jnp.sin(phi0)
        parts |= {"x": x0, "y": y0, "x_dot": omega * y0, "y_dot": -omega * x0}
    else:
        x0, y0 = -p.e_o * jnp.cos(phi0), -p.e_o * jnp.sin(phi0)
        parts |= {"x": x0, "y": y0, "x_dot": -omega * y0, "y_dot": omega * x0}
    if p.top_drive is not None:
        parts |= {"omega_td": omega + zero, "e_i": T0 / p.top_drive.k_i}
        if p.top_drive.law == "ztorque":  # the filters settled on T₀
            parts |= {"torque_lp": T0 + zero, "torque_slow": T0 + zero}
    return lay.pack(parts | _pipe_start(lay, c, z_s, T0, omega, zero), like=zero)


def _pipe_start(lay: StateLayout, c: Coefficients, z_s, T0, omega, zero) -> dict:
    """The pipe nodes' start (section 10): twisted by the steady torque `T0` (φ_i = −i T₀/k_t,e)
    and turning at `omega`, stretched statically (u_i = i z_s/N); `T0` = `omega` = 0 at rest."""
    if not lay.pipe_nodes:
        return {}
    i = jnp.arange(1, lay.pipe_nodes + 1, dtype=jnp.float64).reshape((-1,) + (1,) * jnp.ndim(zero))
    return {"pipe_phi": -i * T0 / c.pipe.k_t_seg, "pipe_phi_dot": omega + 0 * i, "pipe_u": i * z_s / lay.pipe_segments,
            "pipe_u_dot": zero + 0 * i}
