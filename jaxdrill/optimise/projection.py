"""The optimiser's parameter space: schedule levels and switch times in normalised units,
their projection onto the schedule's bounds after every step, and frozen entries."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..model.schedule import Schedule

__all__ = ["SCALE", "PARAM_NAMES", "project", "to_u", "from_u", "frozen_masks"]

# Parameters are optimised in these units (so one Adam learning rate suits all of them).
SCALE = {"rpm": 10.0, "wob": 10e3, "t_switch": 10.0}  # rev/min, N, s
PARAM_NAMES = ("rpm", "wob", "t_switch")


def project(u: dict, template: Schedule, frozen: dict, t1: float, min_stage: float, final_stage: float) -> dict:
    """Project normalised parameters onto the schedule's bounds (traceable).

    Levels are clipped to their bounds; then, level by level, each difference to the
    previous level is clipped to the ramp-rate limit times the ramp duration (the clip
    interval is intersected with the bounds, and it always contains the previous level, so
    the result satisfies both). Switch times are kept ordered: each ramp starts at least
    `min_stage` s after the previous one ends (the first at >= `min_stage`), and the last
    ramp ends at least `final_stage` s before `t1`. Frozen entries keep the template's
    values."""
    ramp = template.ramp
    out = {}
    for name, lo, hi, rate in (("rpm", *template.rpm_bounds, template.max_rpm_rate),
                               ("wob", *template.wob_bounds, template.max_wob_rate)):
        x = u[name] * SCALE[name]
        x = jnp.where(frozen[name], getattr(template, name), x)
        x = jnp.clip(x, lo, hi)
        vals = [x[0]]
        for k in range(1, x.shape[0]):
            d = rate * ramp[k - 1]
            vals.append(jnp.clip(x[k], jnp.maximum(lo, vals[-1] - d), jnp.minimum(hi, vals[-1] + d)))
        out[name] = jnp.stack(vals) / SCALE[name]
    ts = u["t_switch"] * SCALE["t_switch"]
    ts = jnp.where(frozen["t_switch"], template.t_switch, ts)
    k = ts.shape[0]
    if k:
        # Upper limits from the end backwards, then lower limits forwards (the lower ones win
        # if the two conflict, which `optimise_schedule` rules out for schedule0).
        ub = [None] * k
        ub[-1] = t1 - final_stage - ramp[-1]
        for i in range(k - 2, -1, -1):
            ub[i] = ub[i + 1] - min_stage - ramp[i]
        vals = []
        for i in range(k):
            lo_i = min_stage if i == 0 else vals[-1] + ramp[i - 1] + min_stage
            vals.append(jnp.maximum(jnp.minimum(ts[i], ub[i]), lo_i))
        ts = jnp.stack(vals)
    out["t_switch"] = ts / SCALE["t_switch"]
    return out


def to_u(params):
    return {k: jnp.asarray(params[k], float) / SCALE[k] for k in PARAM_NAMES}


def from_u(u):
    return {k: u[k] * SCALE[k] for k in PARAM_NAMES}


def frozen_masks(template: Schedule, freeze) -> dict:
    k = template.t_switch.shape[0]
    masks = {"rpm": np.zeros(k + 1, bool), "wob": np.zeros(k + 1, bool), "t_switch": np.zeros(k, bool)}
    for item in freeze:
        if item in masks:
            masks[item][:] = True
            continue
        name, _, idx = item.partition("[")
        if name not in masks or not idx.endswith("]"):
            raise ValueError(f"`freeze` entries are 'rpm', 'wob', 't_switch' or e.g. 'rpm[0]', got {item!r}.")
        try:
            masks[name][int(idx[:-1])] = True
        except (ValueError, IndexError):
            raise ValueError(f"`freeze` entry {item!r}: index out of range for {name} of length {masks[name].size}.") from None
    return {k_: jnp.asarray(v) for k_, v in masks.items()}
