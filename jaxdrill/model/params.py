"""Drill-string parameters (paper Tables 1-2; docs/model.md section 4).

`DrillString` is an `eqx.Module` whose numeric fields are float64 JAX arrays, so a
`DrillString` is a pytree that `jax.vmap` batches and `jax.grad` differentiates. The one
non-numeric fields, `lateral_stiffness` and `start`, are static: they select a different
graph.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..warn import warn
from .contact import rate_of_penetration
from .fields import RULE_TEXT, NotANumber, ParameterInfo, as_float, checked_keywords, num, rule_holds
from .ranges import PLAUSIBLE, PlausibilityWarning
from .stiffness import axial_stiffness, lateral_stiffness, second_moment, static_bit_load
from .top_drive import TOP_DRIVE_INFO, TopDrive

__all__ = ["DrillString", "rpm_to_rad_s", "PARAMETER_INFO", "FIELD_INFO", "ParameterInfo", "START_STATES", "STATIC_FIELDS",
           "PIPE_SEGMENTS_MAX", "PIPE_SEGMENTS_INFO", "check_pipe_segments", "WALL_INFO",
           "PlausibilityWarning", "implausible_fields", "static_lateral_stiffness", "warn_implausible"]

_TWO_PI_OVER_60 = 2.0 * math.pi / 60.0


def rpm_to_rad_s(rpm):
    """Rotary speed in rev/min -> rad/s (30 rpm = pi rad/s; docs/model.md section 3 item 9)."""
    return rpm * _TWO_PI_OVER_60


# name -> ParameterInfo. Rules: "pos" (> 0), "nonneg" (>= 0), "any" (finite), "ge1" (>= 1);
# relations between fields are checked separately and listed in `valid`. `dimension` says
# which unit suffixes `jaxdrill.model.units.parse_quantity` accepts for the field.


_RELATIONS = {"d_co_in": "< d_co_out", "d_co_out": "> d_co_in, < d_well", "d_dp_in": "< d_dp_out",
              "d_dp_out": "> d_dp_in, < d_well", "d_well": "> d_co_out, > d_dp_out", "mu_d": "<= mu_e",
              "mu_e": ">= mu_d", "e_o": "< c_w = (d_well - d_co_out)/2",
              "wob": "k_r of eq. 19 > 0 at the static bit load"}

# name: (unit, rule, description, default, dimension)
_INFO = {
    "E": ("Pa", "pos", "Young's modulus", 210e9, "pressure"),
    "G": ("Pa", "pos", "shear modulus", 78e9, "pressure"),
    "rho": ("kg/m^3", "pos", "steel density", 7850.0, "density"),
    "rho_fl": ("kg/m^3", "nonneg", "drilling-fluid density", 1500.0, "density"),
    "e_o": ("m", "nonneg", "collar eccentricity (mass centre to geometric centre)", 0.0127, "length"),
    "c1": ("m s^-1 N^-1 (rad/s)^-1/2", "nonneg", "ROP law coefficient (eq. 9)", 1.35e-8, "none"),
    "c2": ("m/s", "any", "ROP law offset (eq. 9)", -1.9e-4, "velocity"),
    "mu_fl": ("N s/m^2", "nonneg", "fluid viscosity", 0.2, "viscosity"),
    "mu_e": ("-", "nonneg", "static friction coefficient", 0.35, "dimensionless"),
    "mu_d": ("-", "nonneg", "dynamic friction coefficient", 0.30, "dimensionless"),
    "c_a": ("N s/m", "nonneg", "axial damping", 4000.0, "damping"),
    "c_am": ("-", "nonneg", "added-mass coefficient", 1.7, "dimensionless"),
    "c_d": ("-", "nonneg", "fluid drag coefficient", 1.0, "dimensionless"),
    "zeta": ("-", "nonneg", "bit-rock cutting coefficient", 0.1, "dimensionless"),
    "k_c": ("N/m", "pos", "contact stiffness of the rock (and of the wall unless k_w is set)", 2.5e7, "stiffness"),
    "s_o": ("m", "nonneg", "rock-surface irregularity amplitude", 0.001, "length"),
    "n_b": ("-", "ge1", "number of bit blades (cones)", 3.0, "dimensionless"),
    "l_bha": ("m", "pos", "BHA (drill collar) length", 300.0, "length"),
    "l_dp": ("m", "pos", "drill-pipe length", 2000.0, "length"),
    "d_dp_in": ("m", "nonneg", "drill-pipe inner diameter", 0.1358, "length"),
    "d_dp_out": ("m", "pos", "drill-pipe outer diameter", 0.1683, "length"),
    "d_co_in": ("m", "nonneg", "collar inner diameter", 0.0762, "length"),
    "d_co_out": ("m", "pos", "collar outer diameter", 0.2286, "length"),
    "d_well": ("m", "pos", "well (borehole) diameter", 0.3810, "length"),
    "wob": ("N", "nonneg", "weight on bit", 44.763e3, "force"),
    "rpm": ("rev/min", "pos", "rotary-table speed", 30.0, "rotary_speed"),
    "eps": ("s/rad (bit), s/m (wall)", "pos", "friction-law regularisation", 100.0, "none"),
    "tau": ("s/rad (bit), s/m (wall)", "nonneg", "friction-law decay", 10.0, "none"),
    "c_a_pipe": ("N s/m per m", "nonneg", "axial damping along the drill pipe (distributed pipe only)", 0.0, "none"),
}

# The DrillString's own numeric fields (`PARAMETER_INFO`); `FIELD_INFO` adds the top drive's
# (`TOP_DRIVE_INFO`), which sweeps, `--set` and `replace` take by their own names too.
PARAMETER_INFO: dict[str, ParameterInfo] = {
    name: ParameterInfo(unit=unit, rule=rule, description=desc, name=name, default=default,
                        valid=", ".join(x for x in (RULE_TEXT[rule], _RELATIONS.get(name)) if x),
                        dimension=dim, plausible=PLAUSIBLE[name][:2], source=PLAUSIBLE[name][2])
    for name, (unit, rule, desc, default, dim) in _INFO.items()
}
"""The `DrillString`'s numeric fields, name -> `ParameterInfo` (unit, rule, description,
default, valid range, dimension, plausible range and its source): docs/model.md section 4
as data, printed by `jaxdrill params`. Units are the model's (SI, `rpm` in rev/min):
`PARAMETER_INFO["wob"].unit == "N"`."""

# The wall's own contact stiffness (issue: "a wall that is not a wall"): unset (None, the
# default) the wall is the paper's, k_c like the rock; set, a field like any other.
WALL_INFO: dict[str, ParameterInfo] = {
    "k_w": ParameterInfo(unit="N/m", rule="pos", name="k_w", default=2.5e7, valid="> 0 (or None: k_c)",
                         description="contact stiffness of the well wall (default None: k_c, the paper's one stiffness)",
                         dimension="stiffness", plausible=(1e6, 1e11),
                         source="the paper uses k_c for rock and wall; a rigid steel-on-rock wall is 1e9-1e11 N/m: "
                                "penetration under 10 % of the clearance needs k_w of about 1e9 N/m or more "
                                "(docs/model.md section 2)"),
}

FIELD_INFO: dict[str, ParameterInfo] = {**PARAMETER_INFO, **TOP_DRIVE_INFO, **WALL_INFO}
"""Every numeric field a sweep, `--set` or `DrillString.replace` takes by name: `PARAMETER_INFO`,
the top drive's (`TOP_DRIVE_INFO`) and the wall's own stiffness `k_w`; name -> `ParameterInfo`."""

_LATERAL_STIFFNESS = ("paper", "consistent")
# The named start states of docs/model.md section 5 (built by `initial_state`).
START_STATES = ("steady", "wall", "rest")
"""The named starts of docs/model.md sections 5 and 5b, `start=` of `DrillString`, `simulate`,
`sweep` and `initial_state` and `--start` of the command line."""
# The static (string) fields and their allowed values.
STATIC_FIELDS = {"lateral_stiffness": _LATERAL_STIFFNESS, "start": START_STATES}
# The structural integer field: the drill pipe's segments (docs/model.md section 10). It
# sets the state size, so it is static too (a new value is a new model, not new data).
PIPE_SEGMENTS_MAX = 1000
PIPE_SEGMENTS_INFO = ("number of drill-pipe segments: 0 the paper's lumped pipe (one spring), N >= 1 a chain of N "
                      "segments carrying torsional and axial waves (docs/model.md section 10)")


def _as_segments(n):
    """An integral `pipe_segments` (a numpy int, 40.0) as a Python int; anything else as given,
    for `check_pipe_segments` to refuse by name."""
    if isinstance(n, (int, float, np.integer, np.floating)) and not isinstance(n, bool) and float(n).is_integer():
        return int(n)
    return n


@checked_keywords
class DrillString(eqx.Module):
    """Parameters of the four-degree-of-freedom drill-string model, SI units.

    Every field of docs/model.md section 4 by its public name; defaults are the paper's Tables
    1-2 (with `l_dp = 2000 m`, docs/model.md section 3 item 9). `rpm` is in rev/min, everything
    else SI. `lateral_stiffness` is "paper" (eq. 19 as printed, the default) or
    "consistent" (the dimensionally consistent form). `start` names the default start
    state of runs of this drill string (docs/model.md section 5: "steady", the default,
    "wall" or "rest"; `simulate`, `sweep` and `initial_state` use it unless told otherwise).
    `top_drive`: None (the default: the paper's prescribed table speed, Ω(t) = the set-point)
    or a `TopDrive`, the table as an inertia under a PI speed controller (docs/model.md
    section 9; two more states). Its fields are set through `replace` by their own names
    (`p.replace(k_p=2e3)`) once `p` has a top drive. `pipe_segments` (an int, static):
    0, the default, is the paper's lumped pipe (one torsional and one axial spring, a third
    of the pipe at the BHA); N >= 1 divides the drill pipe into N segments whose N−1 interior
    nodes carry torsional and axial waves (docs/model.md section 10; 4(N−1) more states,
    `jd.state_layout(p)`), with `c_a_pipe` (N s/m per m) its axial damping per metre.

    Construction with concrete values checks every field and raises `ValueError` naming
    the field and its value. Under `jit`/`vmap` the values are traced: `simulate` then
    reports invalid values through its result code (see `DrillString.is_valid`).

    **Example**

    ```python
    p = jd.DrillString(l_dp=5000.0, rpm=20.0)
    p2 = p.replace(wob=60e3)
    ```
    """

    E: Any = num(210e9)
    G: Any = num(78e9)
    rho: Any = num(7850.0)
    rho_fl: Any = num(1500.0)
    e_o: Any = num(0.0127)
    c1: Any = num(1.35e-8)
    c2: Any = num(-1.9e-4)
    mu_fl: Any = num(0.2)
    mu_e: Any = num(0.35)
    mu_d: Any = num(0.30)
    c_a: Any = num(4000.0)
    c_am: Any = num(1.7)
    c_d: Any = num(1.0)
    zeta: Any = num(0.1)
    k_c: Any = num(2.5e7)
    s_o: Any = num(0.001)
    n_b: Any = num(3.0)
    l_bha: Any = num(300.0)
    l_dp: Any = num(2000.0)
    d_dp_in: Any = num(0.1358)
    d_dp_out: Any = num(0.1683)
    d_co_in: Any = num(0.0762)
    d_co_out: Any = num(0.2286)
    d_well: Any = num(0.3810)
    wob: Any = num(44.763e3)
    rpm: Any = num(30.0)
    eps: Any = num(100.0)
    tau: Any = num(10.0)
    c_a_pipe: Any = num(0.0)
    top_drive: Any = None
    k_w: Any = eqx.field(default=None, converter=lambda v: None if v is None else as_float(v))
    lateral_stiffness: str = eqx.field(default="paper", static=True)
    start: str = eqx.field(default="steady", static=True)
    pipe_segments: int = eqx.field(default=0, static=True, converter=_as_segments)

    def __check_init__(self):
        for name, allowed in STATIC_FIELDS.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"`{name}` must be one of {allowed}, got {getattr(self, name)!r}.")
        check_pipe_segments(self.pipe_segments)
        if self.top_drive is not None and not isinstance(self.top_drive, TopDrive):
            raise ValueError(f"DrillString field `top_drive` must be None (prescribed table speed) or a "  # noqa: TRY004
                             f"jaxdrill.TopDrive, got {self.top_drive!r}.")
        values = {}
        for name, info in {**PARAMETER_INFO, **({} if self.k_w is None else WALL_INFO)}.items():
            v = getattr(self, name)
            if isinstance(v, NotANumber):  # a bad value, as every other field check: ValueError
                raise ValueError(  # noqa: TRY004
                    f"DrillString field `{name}` ({info.description}) needs a number in {info.unit}, got {v.value!r}.")
            if isinstance(v, jax.core.Tracer):
                return  # traced: checked by `is_valid` inside the computation instead
            values[name] = np.asarray(v)
        if self.top_drive is not None:
            if any(isinstance(getattr(self.top_drive, n), jax.core.Tracer) for n in TOP_DRIVE_INFO):
                return  # traced gains (tuning): checked by `is_valid` as well
            values.update({n: np.asarray(getattr(self.top_drive, n)) for n in TOP_DRIVE_INFO})
        _check_concrete(values, self.lateral_stiffness)

    # -- convenience -----------------------------------------------------------------

    @property
    def structure(self) -> dict:
        """The non-numeric fields (static: each value is a model of its own): the
        `STATIC_FIELDS`' names and `pipe_segments`."""
        return {**{n: getattr(self, n) for n in STATIC_FIELDS}, "pipe_segments": self.pipe_segments}

    def replace(self, **changes) -> "DrillString":
        """A copy with some fields changed (validated like a new `DrillString`). The top
        drive's fields (`k_p`, `k_i`, `j_td`, `t_max`) change `top_drive`'s, which must
        be set (here or before); `k_w=None` gives the wall back the rock's `k_c`."""
        unknown = sorted(set(changes) - set(FIELD_INFO) - set(self.structure) - {"top_drive"})
        if unknown:
            raise ValueError(
                f"Unknown DrillString field(s) {unknown}; known fields: "
                f"{sorted(PARAMETER_INFO) + sorted(self.structure) + ['top_drive'] + sorted(TOP_DRIVE_INFO) + ['k_w']}."
            )
        fields = {n: getattr(self, n) for n in (*PARAMETER_INFO, "top_drive", "k_w")} | self.structure
        td_changes = {n: changes.pop(n) for n in list(changes) if n in TOP_DRIVE_INFO}
        fields.update(changes)
        if td_changes:
            if fields["top_drive"] is None:
                raise ValueError(f"{sorted(td_changes)}: fields of the top drive, but this DrillString has none "
                                 "(top_drive=None, the prescribed speed); set top_drive=jd.TopDrive(...) first.")
            fields["top_drive"] = fields["top_drive"].replace(**td_changes)
        return DrillString(**fields)

    def field_names(self) -> tuple[str, ...]:
        """The numeric fields of this drill string, in the order of its pytree leaves: the
        `PARAMETER_INFO` names, then the top drive's (`TOP_DRIVE_INFO`) if it has one, then
        `k_w` if the wall has its own stiffness."""
        return (tuple(PARAMETER_INFO) + (tuple(TOP_DRIVE_INFO) if self.top_drive is not None else ())
                + (("k_w",) if self.k_w is not None else ()))

    @property
    def wall_stiffness(self):
        """The wall's contact stiffness (N/m): `k_w`, or the rock's `k_c` where it is unset
        (the paper's model: one stiffness for both)."""
        return self.k_c if self.k_w is None else self.k_w

    def stacked(self, values: dict, *, check: bool = True) -> "DrillString":
        """This drill string as a batch of n: every numeric leaf of shape (n,), the fields
        of `values` (name -> (n,) values, any `field_names` entry) taking their values and
        the others broadcast; `jax.vmap` maps it lane by lane (a sweep's points, parameter
        samples, an optimiser's batch). `check=False` skips the checks (values already
        checked, e.g. a sweep's grid, whose invalid lanes must fail by result code
        instead)."""
        if not isinstance(values, dict) or not values:
            raise ValueError(f"`values` must be a non-empty dict field -> (n,) values, got {values!r}.")
        cols = {k: np.asarray(v, dtype=np.float64).reshape(-1) for k, v in values.items()}
        sizes = {k: v.size for k, v in cols.items()}
        if len(set(sizes.values())) != 1:
            raise ValueError(f"`values` must have one length, got {sizes}.")
        n = next(iter(sizes.values()))
        if "k_w" in cols and self.k_w is None:  # the wall gets its own leaf, starting from k_c
            return self.replace(k_w=self.k_c).stacked(values, check=check)
        unknown = sorted(set(cols) - set(self.field_names()))
        if unknown:
            raise ValueError(f"{unknown}: not numeric fields of this DrillString; known: {list(self.field_names())}.")
        if check:
            self.replace(**cols)  # the construction checks, on the (n,) arrays
        leaves = [jnp.asarray(cols[k]) if k in cols else jnp.broadcast_to(jnp.asarray(self.get(k), float), (n,))
                  for k in self.field_names()]
        # equinox's tree_unflatten bypasses __init__: no second check per lane
        return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(self), leaves)

    def get(self, name: str):
        """The value of the numeric field `name` (a `field_names` entry)."""
        if name in TOP_DRIVE_INFO and self.top_drive is not None:
            return getattr(self.top_drive, name)
        if name == "k_w" and self.k_w is not None:
            return self.k_w
        if name not in PARAMETER_INFO:
            raise ValueError(f"{name!r} is not a numeric field of this DrillString; known: {list(self.field_names())}.")
        return getattr(self, name)

    def to_dict(self) -> dict:
        """Plain-Python dict of every field (floats, or lists for batched fields; `top_drive`
        None or the `TopDrive`'s dict); `DrillString.from_dict` reads it back."""
        out = {}
        for n in PARAMETER_INFO:
            a = np.asarray(getattr(self, n))
            out[n] = a.item() if a.ndim == 0 else a.tolist()
        out["k_w"] = None if self.k_w is None else (lambda a: a.item() if a.ndim == 0 else a.tolist())(np.asarray(self.k_w))
        out.update(self.structure)
        out["top_drive"] = None if self.top_drive is None else self.top_drive.to_dict()
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "DrillString":
        """The `DrillString` of a `to_dict` (as saved in sweep and trajectory files'
        metadata); fields it lacks take their defaults."""
        d = dict(d)
        td = d.pop("top_drive", None)
        return cls(**d, top_drive=None if td is None else TopDrive(**td))

    def default_like(self) -> "DrillString":
        """The default drill string with this one's static fields and kind of table drive
        (the default `TopDrive` of its law if it has one): the same pytree structure, default values."""
        return DrillString(**self.structure, k_w=None if self.k_w is None else WALL_INFO["k_w"].default,
                           top_drive=None if self.top_drive is None else TopDrive(law=self.top_drive.law))

    @property
    def omega(self):
        """Rotary-table speed Ω in rad/s."""
        return rpm_to_rad_s(self.rpm)

    def is_valid(self):
        """Boolean JAX scalar (or array, for batched fields): every check of
        `__check_init__` holds (also the buckling check of the "paper" form of eq. 19).
        Used by `simulate` and `sweep` where values are traced."""
        ok = jnp.asarray(True)
        for name, info in PARAMETER_INFO.items():
            ok = ok & rule_holds(info.rule, getattr(self, name))
        if self.top_drive is not None:
            ok = ok & self.top_drive.is_valid()
        if self.k_w is not None:
            ok = ok & rule_holds("pos", self.k_w)
        ok = ok & (self.d_co_in < self.d_co_out) & (self.d_dp_in < self.d_dp_out)
        ok = ok & (self.d_co_out < self.d_well) & (self.d_dp_out < self.d_well) & (self.mu_d <= self.mu_e)
        ok = ok & (self.e_o < (self.d_well - self.d_co_out) / 2)
        if self.lateral_stiffness == "paper":
            ok = ok & (static_lateral_stiffness(self) > 0)
        return ok

    def implausible(self):
        """Which fields lie outside their plausible range (`PARAMETER_INFO[name].plausible`):
        a bitmask over `FIELD_INFO`'s order as float64 (0: every field plausible;
        `implausible_fields` names the bits). Traceable; one value per point when batched."""
        mask = jnp.zeros(())
        names = self.field_names()
        for bit, (name, info) in enumerate(FIELD_INFO.items()):
            if name not in names:
                continue
            v = self.get(name)
            lo, hi = info.plausible
            mask = mask + jnp.where((v < lo) | (v > hi), float(2**bit), 0.0)
        return mask


def check_pipe_segments(n) -> int:
    """`n` if it is a valid `pipe_segments` (an int, 0 <= n <= PIPE_SEGMENTS_MAX), else a
    `ValueError` naming the field."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 0 <= n <= PIPE_SEGMENTS_MAX:
        raise ValueError(f"DrillString field `pipe_segments` ({PIPE_SEGMENTS_INFO}) must be an int in "
                         f"0..{PIPE_SEGMENTS_MAX}, got {n!r}.")
    return int(n)


def implausible_fields(mask) -> list[str]:
    """The field names of one `DrillString.implausible()` bitmask (or of the record's metric
    `implausible` at one point), in `FIELD_INFO`'s order."""
    m = float(np.asarray(mask))
    if not np.isfinite(m):
        return []
    bits = int(m)
    return [name for bit, name in enumerate(FIELD_INFO) if bits >> bit & 1]


def static_lateral_stiffness(p):
    """k_r of eq. 19 (N/m) at the static bit load (bit force k_c z_s and torque T_s of
    `stiffness.static_bit_load` at the operating point): where it is <= 0 the BHA buckles
    under its own bit load and the one-mode lateral model stops meaning anything. `p`: a
    `DrillString` or any object with its fields (numbers or arrays); traceable."""
    k_a = axial_stiffness(p.E, p.d_dp_out, p.d_dp_in, p.l_dp)
    z_s, T_s = static_bit_load(p, k_a, p.d_well / 2, rpm_to_rad_s(p.rpm), p.wob)
    EI = p.E * second_moment(p.d_co_out, p.d_co_in)
    return lateral_stiffness(p.lateral_stiffness, EI, p.l_bha, T_s, p.k_c * z_s)


def _shown(v):
    return v.item() if v.ndim == 0 else v


def _check_concrete(values: dict[str, np.ndarray], form: str) -> None:
    for name, info in {**PARAMETER_INFO, **WALL_INFO}.items():
        if name not in values:  # k_w unset: the wall is k_c
            continue
        unit, rule, desc = info.unit, info.rule, info.description
        v = values[name]
        shown = _shown(v)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"DrillString field `{name}` ({desc}) must be finite, got {shown}.")
        if rule == "pos" and not np.all(v > 0):
            raise ValueError(f"DrillString field `{name}` ({desc}, {unit}) must be > 0, got {shown}.")
        if rule == "nonneg" and not np.all(v >= 0):
            raise ValueError(f"DrillString field `{name}` ({desc}, {unit}) must be >= 0, got {shown}.")
        if rule == "ge1" and not np.all(v >= 1):
            raise ValueError(f"DrillString field `{name}` ({desc}) must be >= 1, got {shown}.")

    def pair(a, b, op, text):
        va, vb = values[a], values[b]
        if not np.all(op(va, vb)):
            raise ValueError(f"DrillString needs `{a}` {text} `{b}`, got {a}={_shown(va)}, {b}={_shown(vb)}.")

    pair("d_co_in", "d_co_out", np.less, "<")
    pair("d_dp_in", "d_dp_out", np.less, "<")
    pair("d_co_out", "d_well", np.less, "<")
    pair("d_dp_out", "d_well", np.less, "<")
    pair("mu_d", "mu_e", np.less_equal, "<=")
    _check_relations(values, form)
    _warn_implausible(values)


def _check_relations(values: dict[str, np.ndarray], form: str) -> None:
    """The relations that need more than two fields: the eccentricity inside the clearance,
    the BHA not buckled at its static load, a cutting ROP (eq. 9)."""
    c_w = (values["d_well"] - values["d_co_out"]) / 2
    if not np.all(values["e_o"] < c_w):
        raise ValueError(
            f"DrillString needs the collar eccentricity `e_o` smaller than the radial clearance "
            f"c_w = (d_well - d_co_out)/2 = {_shown(np.asarray(1e3 * c_w))} mm, got e_o = "
            f"{_shown(np.asarray(1e3 * values['e_o']))} mm: the mass centre's orbit would not fit in the well.")
    k_r = np.asarray(static_lateral_stiffness(SimpleNamespace(**values, lateral_stiffness=form)))
    if np.any(k_r <= 0):
        at = {k: _shown(values[k]) for k in ("wob", "l_bha", "d_co_out")}
        text = (f"k_r of eq. 19 ({form!r} form) is {np.min(k_r):.4g} N/m <= 0 at the static bit load "
                f"(wob={at['wob']} N, l_bha={at['l_bha']} m, d_co_out={at['d_co_out']} m): the BHA buckles")
        if form == "paper":
            raise ValueError(f"DrillString: {text}, where the one-mode lateral model means nothing; lower `wob`, "
                             "or take a shorter or stiffer BHA (`l_bha`, `d_co_out`).")
        # The consistent form buckles at the paper's own defaults (docs/model.md section 3
        # item 6) and the model's check values run it there: a warning, not an error.
        warn(f"DrillString: {text}; only the wall holds the collars (docs/model.md section 3 item 6).",
             PlausibilityWarning)
    rop = np.asarray(rate_of_penetration(values["c1"], values["c2"], values["wob"],
                                         rpm_to_rad_s(values["rpm"]), clip=False))
    if np.any(rop <= 0):
        warn(f"Rate of penetration (eq. 9) is <= 0 (ROP = {np.min(rop):.3g} m/s at wob={_shown(values['wob'])} N): "
             "the cutting term of the bit torque is set to 0 and ROP is reported as 0.", RuntimeWarning)


def _warn_implausible(values: dict[str, np.ndarray], context: str = "") -> None:
    """One `PlausibilityWarning` naming every field outside its plausible range."""
    parts = []
    for name, info in FIELD_INFO.items():
        if name not in values:  # the top drive's fields, where there is none
            continue
        v = values[name]
        lo, hi = info.plausible
        out = (v < lo) | (v > hi)
        if np.any(out):
            worst = np.max(v[out]) if np.any(v > hi) else np.min(v[out])
            count = "" if v.ndim == 0 else f" ({int(np.sum(out))} of {v.size} values)"
            parts.append(f"{name} = {float(worst):g} {info.unit} is outside [{lo:g}, {hi:g}]{count}: {info.source}")
    if parts:
        warn("DrillString outside the plausible range of real strings: " + "; ".join(parts)
             + ". The model computes it, but the answer may describe no real rig" + context
             + " (`jaxdrill params` lists the ranges).", PlausibilityWarning)


def warn_implausible(p: DrillString, axes: dict | None = None, context: str = "") -> None:
    """One `PlausibilityWarning` for `p` with the 1-D value arrays `axes` (field -> values,
    e.g. a sweep's grid) in place of its fields, naming every field with a value outside
    its plausible range; `context` is added to the message."""
    values = {n: np.asarray(p.get(n)) for n in p.field_names()}
    values.update({n: np.asarray(v, np.float64) for n, v in (axes or {}).items() if n in values})
    _warn_implausible(values, context)
