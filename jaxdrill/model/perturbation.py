"""Random kicks added to a start state (docs/model.md section 5b): how large a lateral,
axial or torsional disturbance tips an operating point into whirl or bounce.

Sampling is on the host with numpy and deterministic: the kicks of grid point `i` come from
`numpy.random.default_rng((seed, i))`, so a basin-stability sweep and an explicit loop over
the same points draw the same starts, whatever the chunking or the devices.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .fields import checked_keywords
from .layout import StateLayout

__all__ = ["Perturbation", "perturb_states"]


def _range(name, v):
    lo, hi = (0.0, float(v)) if np.ndim(v) == 0 else (float(v[0]), float(v[1]))
    if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo <= hi):
        raise ValueError(f"`{name}` must be a magnitude >= 0 or a range (lo, hi) with 0 <= lo <= hi, got {v!r}.")
    return (lo, hi)


@checked_keywords
@dataclasses.dataclass(frozen=True)
class Perturbation:
    """Ranges of the kick magnitudes added to a start state; each is a maximum (range
    (0, v)) or a range (lo, hi), magnitudes drawn uniformly in it.

    - `lateral_displacement` (m): |(Δx, Δy)|, in a uniformly random direction;
    - `lateral_velocity` (m/s): |(Δẋ, Δẏ)|, in an independent random direction;
    - `axial_velocity` (m/s): |Δż|, random sign;
    - `torsional_velocity` (rad/s): |Δφ̇|, random sign.

    The default (lateral velocity up to 0.05 m/s) straddles the measured whirl threshold
    of about 0.02 m/s at 5000 m (docs/model.md section 5b).
    """

    lateral_displacement: float | tuple = 0.0
    lateral_velocity: float | tuple = 0.05
    axial_velocity: float | tuple = 0.0
    torsional_velocity: float | tuple = 0.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _range(f.name, getattr(self, f.name)))

    def to_dict(self) -> dict:
        return {f.name: list(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, d: dict) -> Perturbation:
        return cls(**{k: tuple(v) for k, v in d.items()})


def perturb_states(y0, perturbation: Perturbation, n: int, seed: int, index: int,
                   layout: StateLayout) -> np.ndarray:
    """`n` kicked copies (n, n_state) of the start `y0` (n_state,; its entries as `layout`
    says) of grid point `index` (its flat index), drawn from `default_rng((seed, index))`.
    Only the BHA's states are kicked (its lateral position and velocity, ż, φ̇), not a top
    drive's nor a distributed pipe's nodes. A `perturbation` that is not a `Perturbation`
    raises `TypeError`."""
    if not isinstance(perturbation, Perturbation):
        raise TypeError(f"`perturbation` must be a jaxdrill Perturbation, got {type(perturbation).__name__}.")
    rng = np.random.default_rng((int(seed), int(index)))
    u = rng.random((int(n), 8))  # 4 magnitudes, 2 directions, 2 signs
    P = perturbation

    def mag(rng_pair, col):
        lo, hi = rng_pair
        return lo + (hi - lo) * u[:, col]

    out = np.repeat(np.asarray(y0, dtype=np.float64)[None], int(n), axis=0)
    a_d, a_v = 2 * np.pi * u[:, 4], 2 * np.pi * u[:, 5]
    d, v = mag(P.lateral_displacement, 0), mag(P.lateral_velocity, 1)
    L = layout
    out[:, L.x] += d * np.cos(a_d)
    out[:, L.y] += d * np.sin(a_d)
    out[:, L.x_dot] += v * np.cos(a_v)
    out[:, L.y_dot] += v * np.sin(a_v)
    s_ax = np.where(u[:, 6] < 0.5, -1.0, 1.0)  # u's columns: the draws, not states
    s_to = np.where(u[:, 7] < 0.5, -1.0, 1.0)
    out[:, L.z_dot] += s_ax * mag(P.axial_velocity, 2)
    out[:, L.phi_dot] += s_to * mag(P.torsional_velocity, 3)
    return out
