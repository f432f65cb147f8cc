"""What the parameter modules share: numeric fields stored as float64 arrays, and the
description of one field (`ParameterInfo`). Below `params` and `top_drive`, which both
build on it."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["ParameterInfo", "NotANumber", "as_float", "num", "RULE_TEXT", "rule_holds", "cartesian"]

# Rules of a field's valid range: "pos" (> 0), "nonneg" (>= 0), "any" (finite), "ge1" (>= 1).
RULE_TEXT = {"pos": "> 0", "nonneg": ">= 0", "any": "finite", "ge1": ">= 1"}


@dataclasses.dataclass(frozen=True)
class ParameterInfo:
    """What one numeric field is: `unit` (the model's unit: SI, `rpm` in rev/min),
    `rule` (the check: "pos", "nonneg", "any", "ge1"), `description`, `name`, `default`
    (the paper's value, Tables 1-2, or the top drive's of docs/model.md section 9),
    `valid` (the valid range, in words: outside it a `ValueError`), `dimension` (the kind
    of quantity, for unit suffixes), `plausible` (low, high): where real strings lie,
    outside it a `PlausibilityWarning`, and `source`, where that range comes from."""

    unit: str
    rule: str
    description: str
    name: str
    default: float
    valid: str
    dimension: str
    plausible: tuple[float, float]
    source: str


class NotANumber:
    """A value given for a numeric field that is not a number (kept so that the module's
    `__check_init__` can name the field in its `ValueError`)."""

    def __init__(self, value):
        self.value = value


def as_float(x):
    """Concrete numbers as float64 arrays (so `filter_jit` treats them as traced data, not
    as static constants that would force a recompile per value); tracers pass through; a
    value that is not a number becomes `NotANumber` (a converter does not know its field)."""
    if isinstance(x, jax.core.Tracer):
        return x
    try:
        return jnp.asarray(x, dtype=jnp.float64)
    except (TypeError, ValueError):
        return NotANumber(x)


def num(default):
    """A numeric `eqx.Module` field with a default, stored through `as_float`."""
    return eqx.field(default=default, converter=as_float)


def rule_holds(rule: str, v, xp=jnp):
    """Whether `v` satisfies `rule`, elementwise: traceable with `xp=jnp` (numbers, arrays,
    tracers), on the host with `xp=numpy` (concrete values, also inside a trace)."""
    ok = xp.isfinite(v)
    if rule == "pos":
        ok = ok & (v > 0)
    elif rule == "nonneg":
        ok = ok & (v >= 0)
    elif rule == "ge1":
        ok = ok & (v >= 1)
    return ok


def cartesian(grid: dict) -> dict:
    """The Cartesian product of `grid` (field -> 1-D values) as field -> flat values, C
    order (the last field varies fastest), for `DrillString.stacked`."""
    mesh = np.meshgrid(*[np.asarray(v, np.float64).reshape(-1) for v in grid.values()], indexing="ij")
    return {k: m.ravel() for k, m in zip(grid, mesh)}
