"""Operating schedules: rotary speed Ω(t) and weight on bit W_ob(t) as piecewise-constant
levels joined by smooth ramps, differentiable in the levels and the switch times.

Level k holds from the end of ramp k-1 to the start of ramp k; ramp k starts at `t_switch[k]`
and lasts `ramp[k]` seconds, with the C¹ smoothstep s(u) = 3u² − 2u³ (u ∈ [0, 1]), so Ω and
W_ob are continuously differentiable in t and in every parameter. The table angle
φ_rt(t) = ∫Ω dt has a closed form (`phi_rt`), used by the tests; the solver integrates it
as a state.
"""

from __future__ import annotations

import json
import pathlib
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .fields import checked_keywords
from .inputs import AbstractInput
from ..version import __version__
from .params import rpm_to_rad_s

__all__ = ["Schedule"]


def _smoothstep(u):
    u = jnp.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _smoothstep_integral(u):
    """∫_0^u s(v) dv for u ≥ 0 (s = 1 beyond u = 1)."""
    uc = jnp.clip(u, 0.0, 1.0)
    return uc**3 - 0.5 * uc**4 + jnp.maximum(u - 1.0, 0.0)


@checked_keywords
class Schedule(AbstractInput):
    """Ω(t), W_ob(t) as levels joined by smooth ramps (at most `max_changes` changes).

    **Arguments**

    - `rpm`: levels in rev/min, shape (K+1,); `wob`: levels in N, shape (K+1,).
    - `t_switch`: start times of the K ramps in s (increasing, ramps not overlapping).
    - `ramp`: ramp durations in s, scalar or shape (K,), > 0.
    - `rpm_bounds`, `wob_bounds`: (min, max) allowed levels (a mechanical WOB limit).
    - `max_rpm_rate` (rev/min per s) and `max_wob_rate` (N/s): ramp-rate limits.
    - `max_changes`: the field-manual rule of at most three changes.

    Concrete values are checked at construction (`ValueError` naming the argument);
    `violations()` returns the same checks as traced numbers (for optimisers).
    """

    rpm: Any
    wob: Any
    t_switch: Any
    ramp: Any
    rpm_bounds: tuple = eqx.field(static=True, default=(5.0, 200.0))
    wob_bounds: tuple = eqx.field(static=True, default=(0.0, 88.96e3))
    max_rpm_rate: float = eqx.field(static=True, default=10.0)
    max_wob_rate: float = eqx.field(static=True, default=10e3)
    max_changes: int = eqx.field(static=True, default=3)

    def __init__(self, rpm, wob, t_switch, ramp=10.0, *, rpm_bounds=(5.0, 200.0), wob_bounds=(0.0, 88.96e3),
                 max_rpm_rate=10.0, max_wob_rate=10e3, max_changes=3):
        self.rpm = jnp.asarray(rpm, jnp.float64)
        self.wob = jnp.asarray(wob, jnp.float64)
        self.t_switch = jnp.asarray(t_switch, jnp.float64).reshape(-1)
        self.ramp = jnp.broadcast_to(jnp.asarray(ramp, jnp.float64), self.t_switch.shape)
        self.rpm_bounds = tuple(float(b) for b in rpm_bounds)
        self.wob_bounds = tuple(float(b) for b in wob_bounds)
        self.max_rpm_rate = float(max_rpm_rate)
        self.max_wob_rate = float(max_wob_rate)
        self.max_changes = int(max_changes)

    def __check_init__(self):
        k = self.t_switch.shape[0]
        if self.rpm.shape != (k + 1,) or self.wob.shape != (k + 1,):
            raise ValueError(
                f"Schedule needs K+1 levels for K switch times: got rpm {self.rpm.shape}, wob {self.wob.shape}, "
                f"t_switch {self.t_switch.shape}."
            )
        if k > self.max_changes:
            raise ValueError(f"Schedule has {k} changes; at most `max_changes`={self.max_changes} are allowed.")
        for name, (lo, hi), unit in (("rpm_bounds", self.rpm_bounds, "rev/min"), ("wob_bounds", self.wob_bounds, "N")):
            if not (np.isfinite(lo) and np.isfinite(hi)):
                raise ValueError(f"Schedule `{name}` must be finite, got {(lo, hi)} {unit}.")
            if lo > hi:
                raise ValueError(f"Schedule `{name}` is inverted: low {lo:g} > high {hi:g} {unit}; give (low, high).")
        for name in ("max_rpm_rate", "max_wob_rate"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"Schedule `{name}` must be a finite rate > 0, got {v!r}.")
        if any(isinstance(a, jax.core.Tracer) for a in (self.rpm, self.wob, self.t_switch, self.ramp)):
            return
        bad = {name: v for name, v in self.violation_dict().items() if float(v) > 1e-9}
        if "finite" in bad:  # a NaN or inf level, switch time or ramp: named first, not as a bound
            for field in ("rpm", "wob", "t_switch", "ramp"):
                a = np.asarray(getattr(self, field))
                if not np.all(np.isfinite(a)):
                    raise ValueError(f"Schedule `{field}` must be finite, got {a.tolist()}.")
        if bad:
            name = next(iter(bad))
            raise ValueError(f"Schedule violates `{name}` (by {float(bad[name]):.4g}): {self._describe(name)}")

    def _describe(self, name):
        return {
            "rpm_bounds": f"rpm levels {np.asarray(self.rpm).tolist()} must lie in {self.rpm_bounds} rev/min",
            "wob_bounds": f"wob levels {np.asarray(self.wob).tolist()} must lie in {self.wob_bounds} N",
            "ramp": f"ramp durations {np.asarray(self.ramp).tolist()} s must be > 0",
            "t_switch": f"switch times {np.asarray(self.t_switch).tolist()} s must be >= 0, increasing, and each ramp "
                        "must end before the next starts",
            "max_rpm_rate": f"rpm ramps must not exceed {self.max_rpm_rate} rev/min per s",
            "max_wob_rate": f"wob ramps must not exceed {self.max_wob_rate} N/s",
            "finite": "every value must be finite",
        }[name]

    def violation_dict(self) -> dict:
        """Each constraint's violation (0 where it holds), as JAX scalars."""
        # `where`, not `maximum`: JAX gives max(x, 0) the gradient 1/2 at x = 0, which would
        # push a level that sits exactly on its bound (where projection puts it) inwards.
        relu = lambda x: jnp.sum(jnp.where(x > 0, x, 0.0))  # noqa: E731
        lo, hi = self.rpm_bounds
        wlo, whi = self.wob_bounds
        d_rpm = jnp.abs(jnp.diff(self.rpm))
        d_wob = jnp.abs(jnp.diff(self.wob))
        ramp_ok = jnp.where(self.ramp > 0, self.ramp, 1.0)
        gaps = self.t_switch[1:] - (self.t_switch[:-1] + self.ramp[:-1])
        finite = jnp.all(jnp.isfinite(jnp.concatenate([self.rpm, self.wob, self.t_switch, self.ramp])))
        return {
            "finite": jnp.where(finite, 0.0, 1.0),
            "rpm_bounds": relu(lo - self.rpm) + relu(self.rpm - hi),
            "wob_bounds": relu(wlo - self.wob) + relu(self.wob - whi),
            "ramp": relu(-self.ramp),
            "t_switch": relu(-self.t_switch) + relu(-gaps),
            "max_rpm_rate": relu(d_rpm / ramp_ok - self.max_rpm_rate),
            "max_wob_rate": relu(d_wob / ramp_ok - self.max_wob_rate),
        }

    # -- the inputs ------------------------------------------------------------------

    def _level(self, levels, t):
        u = (t - self.t_switch) / self.ramp
        return levels[0] + jnp.sum(jnp.diff(levels) * _smoothstep(u))

    def rpm_at(self, t):
        """Rotary speed in rev/min at time t (s)."""
        return self._level(self.rpm, t)

    def __call__(self, t):
        return rpm_to_rad_s(self._level(self.rpm, t)), self._level(self.wob, t)

    def phi_rt(self, t):
        """Closed-form table angle ∫_0^t Ω dt (rad)."""
        u = (t - self.t_switch) / self.ramp
        turns = self.rpm[0] * t + jnp.sum(jnp.diff(self.rpm) * self.ramp * _smoothstep_integral(u))
        return rpm_to_rad_s(turns)

    @property
    def jump_ts(self):
        # Ω and W_ob are C¹; their second derivative jumps at each ramp's start and end.
        if self.t_switch.shape[0] == 0:
            return None
        ts = jnp.concatenate([self.t_switch, self.t_switch + self.ramp])
        return jax.lax.stop_gradient(jnp.sort(ts))

    # -- stages --------------------------------------------------------------------

    def ramp_ends(self) -> np.ndarray:
        """End times of the ramps in s, shape (K,) (concrete values)."""
        return np.asarray(self.t_switch) + np.asarray(self.ramp)

    def stage_intervals(self, t1: float) -> list[tuple[float, float]]:
        """(start, end) in s of each of the K+1 stages: level k holds from the end of ramp
        k−1 (0 for the first) to the start of ramp k (`t1` for the last)."""
        starts = [0.0] + [float(v) for v in self.ramp_ends()]
        ends = [float(v) for v in np.asarray(self.t_switch)] + [float(t1)]
        return list(zip(starts, ends))

    # -- persistence -----------------------------------------------------------------

    def to_dict(self) -> dict:
        """The schedule as plain numbers (rev/min, N, s; what `save` writes)."""
        return dict(
            rpm=np.asarray(self.rpm).tolist(), wob=np.asarray(self.wob).tolist(),
            t_switch=np.asarray(self.t_switch).tolist(), ramp=np.asarray(self.ramp).tolist(),
            rpm_bounds=list(self.rpm_bounds), wob_bounds=list(self.wob_bounds),
            max_rpm_rate=self.max_rpm_rate, max_wob_rate=self.max_wob_rate, max_changes=self.max_changes,
        )

    @classmethod
    def from_dict(cls, d: dict) -> "Schedule":
        """The schedule of `to_dict`'s form; unknown or missing keys raise `ValueError`."""
        known = {"rpm", "wob", "t_switch", "ramp", "rpm_bounds", "wob_bounds", "max_rpm_rate", "max_wob_rate",
                 "max_changes"}
        unknown = set(d) - known - {"kind", "jaxdrill_version", "objective"}
        if unknown:
            raise ValueError(f"Schedule: unknown keys {sorted(unknown)}; known: {sorted(known)}.")
        missing = {"rpm", "wob", "t_switch"} - set(d)
        if missing:
            raise ValueError(f"Schedule: missing keys {sorted(missing)}.")
        return cls(**{k: d[k] for k in known if k in d})

    def save(self, path) -> None:
        """Write the schedule to `path` as JSON (`jaxdrill simulate --schedule` replays it)."""
        pathlib.Path(path).write_text(json.dumps(dict(self.to_dict(), kind="jaxdrill.Schedule",
                                                      jaxdrill_version=__version__), indent=2))

    @classmethod
    def load(cls, path) -> "Schedule":
        """The schedule saved at `path` (`save`, `jaxdrill optimise --out`); a file that cannot
        be read or is not a schedule raises `ValueError`."""
        try:
            d = json.loads(pathlib.Path(path).read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ValueError(f"cannot read schedule {path}: {e}") from None
        return cls.from_dict(d)
