"""The top drive: the rotary table as an inertia under a PI speed controller (docs/model.md
section 9).

The paper prescribes the table's speed, φ̇_rt = Ω(t). With a `TopDrive` the table angle is
the motor's, φ̇_rt = ω_td, and the state gains ω_td (rad/s) and the integral of the speed
error e_I (rad):

    J_td ω̇_td = T_m − k_t (φ_rt − φ),    ė_I = Ω_ref(t) − ω_td,
    u = k_p (Ω_ref − ω_td) + k_i e_I,    T_m = min(max(u, 0), T_max)

(smooth contact: T_m = δ_T softplus(u/δ_T) − δ_T softplus((u − T_max)/δ_T), δ_T = 10 N m).
`Ω_ref` is the set-point, the Ω(t) of the prescribed model. As k_p, k_i → ∞ the model
tends to the prescribed one (a test checks it). `TopDrive` is an `eqx.Module` of float64
arrays: it vmaps (a sweep over its gains) and differentiates (`tune_top_drive`).

`law="ztorque"` (after Dwars' Z-Torque) corrects the set-point by the pipe torque's
fluctuation through the pipe's impedance, so that the drive meets a torsional wave as the
impedance `z` would, whatever its inertia, while the (stiff) PI holds the mean speed: with
T_p = k_t (φ_rt − φ) the pipe torque at the top, low-pass filtered (`tau_lp`, the torque
measurement) to T_f and high-pass filtered (`tau_hp`) by subtracting its slow part S,

    Ṫ_f = (T_p − T_f)/tau_lp,   Ṡ = (T_f − S)/tau_hp,   ω_set = Ω_ref − (T_f − S)/z

and ω_set replaces Ω_ref in the PI law (states T_f, S after e_I).
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .fields import RULE_TEXT, NotANumber, ParameterInfo, checked_keywords, num, rule_holds
from .stiffness import torsional_inertia, torsional_stiffness

__all__ = ["TopDrive", "TOP_DRIVE_INFO", "LAWS", "DELTA_T", "motor_torque", "pipe_impedance", "set_point"]

DELTA_T = 10.0  # N m, width of the smooth saturation (docs/model.md section 9)
LAWS = ("pi", "ztorque")  # the laws of `TopDrive`; each is a drive of `StateLayout`

# name: (unit, rule, description, default, dimension, plausible low, high, source)
_INFO = {
    "j_td": ("kg m^2", "pos", "top-drive inertia (motor and gearbox, referred to the string)", 2900.0,
             "inertia", 100.0, 10e3, "top drives and rotary tables 500-3000 kg m² at the string; "
             "NORCE Simulator4nDOF 2900"),
    "k_p": ("N m s/rad", "nonneg", "speed controller's proportional gain", 1.2e3, "torsional_damping",
            0.0, 1e6, "0 (pure integral) to ~1000 times the pipe's impedance (~1.1e3 N m s/rad)"),
    "k_i": ("N m/rad", "pos", "speed controller's integral gain", 1.7e3, "torsional_stiffness",
            1.0, 1e7, "soft tunings ~1e3, stiff ~1e4 N m/rad (Simulator4nDOF 5 s⁻² J_td)"),
    "t_max": ("N m", "pos", "top drive's maximum torque", 60e3, "torque", 5e3, 150e3,
              "top-drive torque ratings 20-100 kN m; Simulator4nDOF 60 kN m"),
    "z": ("N m s/rad", "pos", "Z-Torque's impedance (law 'ztorque' only)", 1123.0, "torsional_damping",
          100.0, 1e4, "the drill pipe's torsional impedance, ~1.1e3 N m s/rad for 5-6 5/8 in pipe"),
    "tau_hp": ("s", "pos", "Z-Torque's high-pass time constant (law 'ztorque' only)", 6.0, "time", 0.5, 60.0,
               "below the stick-slip frequency (periods 3-20 s)"),
    "tau_lp": ("s", "pos", "Z-Torque's torque-measurement low-pass time constant (law 'ztorque' only)", 0.1,
               "time", 0.001, 2.0, "drive and sensor filters 10 ms-1 s"),
}
TOP_DRIVE_INFO: dict[str, ParameterInfo] = {
    name: ParameterInfo(unit=u, rule=r, description=d, name=name, default=v, valid=RULE_TEXT[r], dimension=dim,
                        plausible=(lo, hi), source=src)
    for name, (u, r, d, v, dim, lo, hi, src) in _INFO.items()
}
"""The `TopDrive`'s numeric fields, name -> `ParameterInfo` (SI units, defaults, valid and
plausible ranges; docs/model.md section 9). Sweeps, `--set` and `replace` take them by name."""


def pipe_impedance(p):
    """Characteristic torsional impedance of the drill pipe Z = (π/32)(D⁴ − d⁴) sqrt(G ρ),
    N m s/rad (≈ 1123 for the paper's pipe): the damping that absorbs a torsional wave."""
    return jnp.pi / 32 * (p.d_dp_out**4 - p.d_dp_in**4) * jnp.sqrt(p.G * p.rho)


@checked_keywords
class TopDrive(eqx.Module):
    """A top drive under a PI speed controller (docs/model.md section 9), SI units.

    - `j_td` (kg m²): inertia; `t_max` (N m): the largest torque the motor gives (it
      neither brakes nor exceeds it: T_m ∈ [0, t_max]);
    - `k_p` (N m s/rad) and `k_i` (N m/rad): the controller's gains on the speed error and
      its integral. The defaults are about `soft_speed` of the 5000 m string.

    Set it as `p.replace(top_drive=TopDrive(...))`; `None` (the `DrillString` default) is
    the paper's prescribed table speed. Its fields are sweep axes and `--set` names of their
    own (`k_p`, `k_i`, `j_td`, `t_max`). Concrete values are checked (`ValueError` naming
    the field); traced ones by `is_valid`.
    """

    j_td: Any = num(2900.0)
    k_p: Any = num(1.2e3)
    k_i: Any = num(1.7e3)
    t_max: Any = num(60e3)
    z: Any = num(1123.0)
    tau_hp: Any = num(6.0)
    tau_lp: Any = num(0.1)
    law: str = eqx.field(default="pi", static=True)

    def __check_init__(self):
        if self.law not in LAWS:
            raise ValueError(f"TopDrive `law` must be one of {LAWS}, got {self.law!r}.")
        for name, info in TOP_DRIVE_INFO.items():
            v = getattr(self, name)
            if isinstance(v, NotANumber):
                raise ValueError(f"TopDrive field `{name}` ({info.description}) needs a number in {info.unit}, "  # noqa: TRY004
                                 f"got {v.value!r}.")
            if isinstance(v, jax.core.Tracer):
                return
            a = np.asarray(v)
            if not np.all(np.isfinite(a)):
                shown = a.item() if a.ndim == 0 else a
                raise ValueError(f"TopDrive field `{name}` ({info.description}, {info.unit}) must be finite, got {shown}.")
            if not np.all(rule_holds(info.rule, a, xp=np)):
                shown = a.item() if a.ndim == 0 else a
                raise ValueError(f"TopDrive field `{name}` ({info.description}, {info.unit}) must be {info.valid}, "
                                 f"got {shown}.")

    @classmethod
    def stiff(cls, p, *, j_td: float = 2900.0, t_max: float = 60e3) -> "TopDrive":
        """The stiff PI of Simulator4nDOF for the string of `p` (a `DrillString`):
        k_p = 50 Z (`pipe_impedance`), k_i = 5 s⁻² j_td; nearly the prescribed speed."""
        return cls(j_td=j_td, k_p=50.0 * pipe_impedance(p), k_i=5.0 * j_td, t_max=t_max)

    @classmethod
    def soft_speed(cls, p, *, j_td: float = 2900.0, t_max: float = 60e3) -> "TopDrive":
        """The SoftSpeed tuning for the string of `p`: k_p = Z (impedance matching: the top
        drive absorbs the torsional wave) and k_i = j_td ω_t², ω_t = sqrt(k_t/J) the lumped
        string's torsional natural frequency (eq. 16, 18), where the inertia's reactance
        is then cancelled."""
        w2 = torsional_stiffness(p.G, p.d_dp_out, p.d_dp_in, p.l_dp) / torsional_inertia(p)
        return cls(j_td=j_td, k_p=pipe_impedance(p), k_i=j_td * w2, t_max=t_max)

    @classmethod
    def ztorque(cls, p, *, j_td: float = 2900.0, t_max: float = 60e3, tau_hp: float | None = None,
                tau_lp: float = 0.1) -> "TopDrive":
        """Z-Torque for the string of `p`: the stiff PI (`stiff`) on a set-point corrected
        by the pipe torque's fluctuation over z = Z (`pipe_impedance`), high-passed with
        `tau_hp` (default 5/ω_t: a fifth of the string's torsional frequency, eq. 16, 18)."""
        if tau_hp is None:
            w_t = jnp.sqrt(torsional_stiffness(p.G, p.d_dp_out, p.d_dp_in, p.l_dp) / torsional_inertia(p))
            tau_hp = 5.0 / w_t
        return cls(j_td=j_td, k_p=50.0 * pipe_impedance(p), k_i=5.0 * j_td, t_max=t_max, z=pipe_impedance(p),
                   tau_hp=tau_hp, tau_lp=tau_lp, law="ztorque")

    def replace(self, **changes) -> "TopDrive":
        """A copy with some fields changed (validated like a new `TopDrive`)."""
        unknown = sorted(set(changes) - set(TOP_DRIVE_INFO) - {"law"})
        if unknown:
            raise ValueError(f"Unknown TopDrive field(s) {unknown}; known fields: {sorted(TOP_DRIVE_INFO)}.")
        return TopDrive(**{**{n: getattr(self, n) for n in TOP_DRIVE_INFO}, "law": self.law, **changes})

    def is_valid(self):
        """Boolean JAX scalar (or array): every field's rule holds (traceable)."""
        ok = jnp.asarray(True)
        for name, info in TOP_DRIVE_INFO.items():
            ok = ok & rule_holds(info.rule, getattr(self, name))
        return ok

    def to_dict(self) -> dict:
        """Plain-Python dict of the fields (floats, or lists when batched) and the law."""
        out = {}
        for n in TOP_DRIVE_INFO:
            a = np.asarray(getattr(self, n))
            out[n] = a.item() if a.ndim == 0 else a.tolist()
        out["law"] = self.law
        return out


def set_point(td: TopDrive, omega_ref, torque_fluctuation=None):
    """The speed the PI law tracks: the set-point Ω_ref, or Z-Torque's corrected one
    Ω_ref − (T_f − S)/z, `torque_fluctuation` = T_f − S (N m) its high-passed pipe torque."""
    if td.law != "ztorque":
        return omega_ref
    return omega_ref - torque_fluctuation / td.z


def _softplus(x):
    # max(x, 0) + log1p(exp(-|x|)): overflow-free, and only primitives the native
    # kernel's generator translates (jax.nn.softplus goes through logaddexp's checks).
    return jnp.maximum(x, 0.0) + jnp.log1p(jnp.exp(-jnp.abs(x)))


def motor_torque(td: TopDrive, omega_ref, omega_td, e_i, smooth: bool):
    """Motor torque T_m (N m) of the PI law at set-point `omega_ref` (for Z-Torque, the
    corrected one: `set_point`), top-drive speed `omega_td` (rad/s) and error integral `e_i`
    (rad), saturated to [0, t_max]: exactly, or (`smooth`) by the softplus pair of width
    `DELTA_T`."""
    u = td.k_p * (omega_ref - omega_td) + td.k_i * e_i
    if smooth:
        return DELTA_T * (_softplus(u / DELTA_T) - _softplus((u - td.t_max) / DELTA_T))
    return jnp.minimum(jnp.maximum(u, 0.0), td.t_max)
