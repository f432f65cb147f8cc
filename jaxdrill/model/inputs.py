"""Operating inputs: the rotary-table speed Ω(t) (rad/s) and the weight on bit W_ob(t) (N).

The vector field asks an input object for `(Ω(t), W_ob(t))`; the table angle φ_rt is a
state (docs/model.md section 1), so any Ω(t) is integrated exactly. A constant operating
point is `ConstantInput`; a time-varying one is a `Schedule` (`model/schedule.py`).
Following equinox's rule, `AbstractInput` is abstract and every concrete input is final.
"""

from __future__ import annotations

import abc
from typing import Any

import equinox as eqx

from .params import DrillString, rpm_to_rad_s

__all__ = ["AbstractInput", "ConstantInput"]


class AbstractInput(eqx.Module):
    """Ω(t), W_ob(t) for the vector field: subclasses define `__call__` and `jump_ts`."""

    @abc.abstractmethod
    def __call__(self, t) -> tuple[Any, Any]:
        """Return (Ω in rad/s, W_ob in N) at time t (s)."""

    @property
    @abc.abstractmethod
    def jump_ts(self):
        """Times (s) where Ω or W_ob has a kink, declared to the step-size controller, or
        None."""


class ConstantInput(AbstractInput):
    """Constant rotary speed `omega` (rad/s) and weight on bit `wob` (N)."""

    omega: Any
    wob: Any

    @classmethod
    def from_params(cls, p: DrillString) -> "ConstantInput":
        return cls(omega=rpm_to_rad_s(p.rpm), wob=p.wob)

    def __call__(self, t):
        return self.omega, self.wob

    @property
    def jump_ts(self):
        return None
