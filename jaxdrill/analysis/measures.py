"""Smooth measures of bit-bounce, stick-slip and whirl: the differentiable counterparts of
`classify`'s time fractions (docs/model.md section 6), and the weights and widths with
which the schedule objective combines them.

They are functions of saved states, so a gradient through a smooth-contact solve
(`contact="smooth"`) reaches every parameter and input. Used by the schedule optimiser
(`optimise/objective.py`) and by `sensitivities`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..model.coefficients import derive
from ..model.contact import safe_norm
from ..model.layout import state_layout
from ..model.params import DrillString
from .regime import STICK_TOL

__all__ = ["ObjectiveWeights", "smooth_terms", "BOUNCE_MEASURES"]

BOUNCE_MEASURES = ("indicator", "depth")


class ObjectiveWeights(eqx.Module):
    """Weights and widths of `schedule_objective` (all dimensionless unless stated).

    - `bounce` (1.0): weight of the bit-bounce measure (mean of a smooth lost-contact
      indicator sigmoid(−p_b/`bounce_width`), a time fraction in [0, 1]; or, with
      `bounce_measure="depth"`, the mean lost-contact depth softplus in units of s_o).
    - `stick_slip` (1.0): weight of mean softplus_w(stick_tol − φ̇/Ω), the smooth mean
      shortfall of the bit speed below `stick_tol`·Ω (relative to Ω), width `stick_width`.
    - `whirl` (1.0): weight of mean softplus_w(r − c_w)/e_o, the smooth mean wall
      penetration of the collars in units of the eccentricity, width `whirl_width` (m).
    - `rop` (0.5): weight of the drilling-efficiency term, mean ROP (eq. 9) over the window
      divided by the reference ROP (eq. 9 at the schedule's first level unless
      `rop_ref` is given to the objective). It enters with a minus sign, so that
      "stop drilling" (ROP = 0, the bit off the rock) is never optimal.
    - `violation` (100.0): weight of the sum of squared constraint violations
      (`Schedule.violation_dict()`), each in natural units: rev/min, kN, s and rates
      relative to their limits.
    - `bounce_width` (m, 2.5e-4 = s_o/4), `stick_tol` (0.05), `stick_width` (0.02),
      `whirl_width` (m, 1e-3): the smoothing widths and the stuck threshold. A wider
      `bounce_width` also rewards a margin of penetration on the rock (a run that stays
      on the rock but comes close to leaving it scores above 0).
    """

    bounce: float = 1.0
    stick_slip: float = 1.0
    whirl: float = 1.0
    rop: float = 0.5
    violation: float = 100.0
    bounce_width: float = 2.5e-4
    stick_tol: float = STICK_TOL
    stick_width: float = 0.02
    whirl_width: float = 1e-3


def smooth_terms(ys, omega, p: DrillString, w: ObjectiveWeights, bounce_measure: str = "indicator"):
    """Pointwise smooth bit-bounce, stick-slip and whirl measures of saved states.

    `ys` (..., n_state) states of `p`'s model (`state_layout(p)`), `omega` (...) table
    speed in rad/s at the same times. Returns
    `(bounce, stick, whirl)`, each of shape `ys.shape[:-1]` (see `schedule_objective`
    for their definitions and `ObjectiveWeights` for the widths); their means over a
    window are the differentiable counterparts of `classify`'s time fractions.
    """
    lay = state_layout(p)
    z, phi, phid = ys[..., lay.z], ys[..., lay.phi], ys[..., lay.phi_dot]
    p_b = z - p.s_o * jnp.sin(p.n_b * phi)
    if bounce_measure == "indicator":
        bounce = jax.nn.sigmoid(-p_b / w.bounce_width)
    else:
        bounce = w.bounce_width * jax.nn.softplus(-p_b / w.bounce_width) / p.s_o
    # Where Ω = 0 the ratio is undefined; the `where` keeps both branches finite.
    rel = phid / jnp.where(omega > 0, omega, 1.0)
    stick = w.stick_width * jax.nn.softplus((w.stick_tol - rel) / w.stick_width)
    c_w = derive(p).c_w
    r = safe_norm(ys[..., lay.x], ys[..., lay.y])
    whirl = w.whirl_width * jax.nn.softplus((r - c_w) / w.whirl_width) / p.e_o
    return bounce, stick, whirl


