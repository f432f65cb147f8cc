"""What the parameter modules share: numeric fields stored as float64 arrays, and the
description of one field (`ParameterInfo`). Below `params` and `top_drive`, which both
build on it."""

from __future__ import annotations

import dataclasses
import difflib
import functools
import inspect

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["ParameterInfo", "NotANumber", "as_float", "num", "RULE_TEXT", "rule_holds", "cartesian",
           "checked_keywords", "did_you_mean"]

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


def did_you_mean(name: str, known) -> str:
    """" (did you mean 'x'?)" for the closest of `known` to `name`, or ""."""
    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def checked_keywords(cls):
    """Class decorator: an unknown keyword of `cls(...)` raises a `TypeError` that names it,
    the field it might mean and every field, instead of Python's bare "unexpected keyword
    argument" (for equinox Modules and dataclasses alike, whose `__init__` is generated)."""
    init = cls.__init__
    params = inspect.signature(init).parameters
    known = [n for n, prm in params.items() if n != "self" and prm.kind not in (prm.VAR_POSITIONAL, prm.VAR_KEYWORD)]

    @functools.wraps(init)
    def __init__(self, *args, **kwargs):
        unknown = [k for k in kwargs if k not in known]
        if unknown:
            hints = "; ".join(f"{k!r}{did_you_mean(k, known)}" for k in unknown)
            raise TypeError(f"{cls.__name__}: unknown field {hints}; its fields: {', '.join(known)}.")
        init(self, *args, **kwargs)

    cls.__init__ = __init__
    return cls
