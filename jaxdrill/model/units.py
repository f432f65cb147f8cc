"""Numbers with unit suffixes for `DrillString` fields: `"66.72kN"`, `"15klbf"`, `"5000ft"`,
`"9in"`, `"45rpm"`, `"0.5m"`, converted to the model's units (SI, `rpm` in rev/min).

Each field has a dimension (`FIELD_INFO[name].dimension`: the DrillString's and the top drive's fields); a suffix is accepted only
if it is a unit of that dimension, so `wob=5000ft` is an error, not a silent 5000 N. A bare
number is taken in the model's unit (`FIELD_INFO[name].unit`). The command line's
`--set` and `--grid` go through `parse_quantity`; Python users can too:

```python
from jaxdrill.model.units import parse_quantity
p = jd.presets["normal"].replace(wob=parse_quantity("wob", "15klbf"), l_dp=parse_quantity("l_dp", "5000ft"))
```
"""

from __future__ import annotations

import math
import re

from .params import FIELD_INFO

__all__ = ["UNITS", "format_units", "parse_quantity", "units_of"]

_LBF = 4.4482216152605  # N (exact, by definition of the pound-force)
_IN = 0.0254  # m (exact)
_FT = 0.3048  # m (exact)

# dimension -> {suffix: factor to the model's unit}. The model's unit has factor 1.
UNITS: dict[str, dict[str, float]] = {
    "force": {"N": 1.0, "kN": 1e3, "MN": 1e6, "lbf": _LBF, "klbf": 1e3 * _LBF},
    "length": {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "km": 1e3, "in": _IN, "ft": _FT},
    "rotary_speed": {"rpm": 1.0, "rev/min": 1.0, "rev/s": 60.0, "rad/s": 60.0 / (2.0 * math.pi)},
    "pressure": {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "GPa": 1e9, "psi": _LBF / _IN**2, "ksi": 1e3 * _LBF / _IN**2},
    "density": {"kg/m^3": 1.0, "kg/m3": 1.0, "g/cm^3": 1e3, "g/cm3": 1e3, "sg": 1e3,
                "ppg": 0.45359237 / 3.785411784e-3, "lb/ft^3": 0.45359237 / _FT**3},
    "velocity": {"m/s": 1.0, "m/h": 1.0 / 3600.0, "ft/h": _FT / 3600.0},
    "viscosity": {"Pa s": 1.0, "Pa*s": 1.0, "N s/m^2": 1.0, "mPa s": 1e-3, "cP": 1e-3},
    "damping": {"N s/m": 1.0, "N*s/m": 1.0, "Ns/m": 1.0, "kN s/m": 1e3},
    "stiffness": {"N/m": 1.0, "kN/m": 1e3, "MN/m": 1e6, "kN/mm": 1e6, "lbf/in": _LBF / _IN},
    "dimensionless": {"-": 1.0},
    "time": {"s": 1.0, "ms": 1e-3, "min": 60.0},
    "inertia": {"kg m^2": 1.0, "kg*m^2": 1.0, "kg m2": 1.0},
    "torque": {"N m": 1.0, "N*m": 1.0, "Nm": 1.0, "kN m": 1e3, "kN*m": 1e3, "kNm": 1e3, "ft lbf": _FT * _LBF,
               "kft lbf": 1e3 * _FT * _LBF},
    "torsional_damping": {"N m s/rad": 1.0, "Nms/rad": 1.0, "kN m s/rad": 1e3},
    "torsional_stiffness": {"N m/rad": 1.0, "Nm/rad": 1.0, "kN m/rad": 1e3},
    "none": {},  # compound units (c1, eps, tau): the model's unit only, no suffix
}

_NUMBER = re.compile(r"\s*([+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*(.*?)\s*$")


def units_of(name: str) -> dict[str, float]:
    """The suffixes accepted for the field `name` (suffix -> factor to its model unit)."""
    return UNITS[FIELD_INFO[name].dimension]


def format_units(name: str) -> str:
    """The accepted suffixes of `name` as text, e.g. "N, kN, MN, lbf, klbf"."""
    units = [u for u in units_of(name) if u != "-"]
    return ", ".join(units) if units else "none (a plain number)"


def _dimension_of(suffix: str) -> str | None:
    for dim, table in UNITS.items():
        if suffix in table:
            return dim
    return None


def _lookup(table: dict[str, float], suffix: str) -> str | None:
    if suffix in table:
        return suffix
    folded = [u for u in table if u.lower() == suffix.lower()]  # "RPM", "KN": one match only
    return folded[0] if len(folded) == 1 else None


def parse_quantity(name: str, text) -> float:
    """`text` (e.g. "66.72kN", "5000 ft", "45", 45.0) as a float in the model's unit of the
    `DrillString` field `name`. A number without suffix is in the model's unit.

    Raises `ValueError` naming the field, the value and the expected unit for: an unknown
    field, text that is not a finite number, an unknown suffix, or a suffix of another
    dimension (e.g. `wob` in ft)."""
    if name not in FIELD_INFO:
        raise ValueError(f"{name!r} is not a numeric DrillString field; known fields: {', '.join(sorted(FIELD_INFO))}.")
    info = FIELD_INFO[name]
    expected = f"{name} ({info.description}) is in {info.unit}; accepted suffixes: {format_units(name)}"
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        value = float(text)
        if not math.isfinite(value):
            raise ValueError(f"{name}={text!r}: needs a finite number; {expected}.")
        return value
    m = _NUMBER.fullmatch(str(text))
    if m is None:
        raise ValueError(f"{name}={text!r}: needs a finite number with an optional unit (e.g. "
                         f"{_example(name)}); {expected}.")
    number, suffix = float(m.group(1)), m.group(2)
    if not math.isfinite(number):  # e.g. 1e400
        raise ValueError(f"{name}={text!r}: needs a finite number; {expected}.")
    if not suffix:
        return number
    table = units_of(name)
    unit = _lookup(table, suffix)
    if unit is None:
        other = _dimension_of(suffix) or next((d for d, t in UNITS.items() if _lookup(t, suffix)), None)
        why = (f"{suffix!r} is a unit of {other.replace('_', ' ')}" if other
               else f"unknown unit {suffix!r}")
        raise ValueError(f"{name}={text!r}: {why}; {expected}.")
    return number * table[unit]


def _example(name: str) -> str:
    units = [u for u in units_of(name) if u != "-"]
    default = FIELD_INFO[name].default
    return f"{name}={default:g}" + (f" or {name}={default:g}{units[0]}" if units else "")
