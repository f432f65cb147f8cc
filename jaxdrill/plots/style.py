"""The look shared by every figure of `jaxdrill.plots`, and the helpers that more than one
plot module uses: colours, font size, units of the swept coordinates, axis styling, the
reference-line style, the wall-visibility rule, title wrapping and the default titles.

Helpers used by a single module live in that module (with a leading underscore).
"""

from __future__ import annotations

import re

import numpy as np

from ..model import FIELD_INFO, DrillString
from ..solve.results import Trajectory
from ..sweeps.result import SweepResult

# Paper style: thin dark curves, critical levels in red, reference levels in grey.
CURVE = "#1a1a2e"
CRITICAL = "#c0392b"
REFERENCE = "#7f8c8d"
TABLE = "#2471a3"
SURFACE = "#117a65"  # quantities read at the surface (torque, weight on bit)
SHADE = {
    "transient": ("#bdbdbd", 0.3),
    "off_rock": ("#e67e22", 0.25),
    "stuck": ("#c0392b", 0.22),
    "wall": ("#8e44ad", 0.22),
}
FONT = 9  # pt, axis labels; titles and legends are sized relative to it
_WALL_SHOWN_FRACTION = 0.5  # draw the wall on the r axes when max r ≥ this · c_w

# Names of the swept coordinates on the axes (other fields: FIELD_INFO's description).
_COORD_NAMES = {
    "rpm": "rotary speed Ω",
    "wob": "weight on bit W_ob",
    "l_dp": "drill-pipe length l_dp",
    "l_bha": "BHA length l_BHA",
    "d_well": "well diameter D_w",
    "d_co_out": "collar outer diameter De_co",
    "d_co_in": "collar inner diameter Di_co",
    "d_dp_out": "drill-pipe outer diameter de_dp",
    "d_dp_in": "drill-pipe inner diameter di_dp",
    "e_o": "collar eccentricity e_o",
    "s_o": "rock irregularity s_o",
}
_LENGTH_UNITS = {"m": 1.0, "mm": 1e3, "in": 1 / 0.0254, "ft": 1 / 0.3048}


# ------------------------------------------------------------------------------- runs


def check_run(traj, p) -> np.ndarray:
    """The save times of a single run `traj` (a `Trajectory`) and its scalar `DrillString`
    `p`, or `TypeError`/`ValueError` saying what is wrong."""
    if not isinstance(traj, Trajectory):
        raise TypeError(f"`traj` must be a jaxdrill.Trajectory, got {type(traj).__name__}.")
    if not isinstance(p, DrillString):
        raise TypeError(f"`p` must be a jaxdrill.DrillString, got {type(p).__name__}.")
    t = np.asarray(traj.t)
    if t.ndim != 1:
        raise ValueError(
            f"`traj` must be a single (unbatched) trajectory, but `traj.t` has shape {t.shape}."
        )
    for name in ("rpm", "wob", "l_dp", "s_o"):
        if np.ndim(getattr(p, name)) != 0:
            raise ValueError(f"`p` must be a single (unbatched) DrillString, but `p.{name}` is batched.")
    return t


# ------------------------------------------------------------------------------- axes


def scalar(v) -> float:
    """A 0-d array (or number) as a Python float."""
    return float(np.asarray(v))


def style_axes(ax):
    """Ticks inside on all four sides and a light grid below the data."""
    ax.tick_params(labelsize=FONT - 0.5, direction="in", top=True, right=True)
    ax.grid(True, color="#e5e5e5", lw=0.5, zorder=0)
    ax.set_axisbelow(True)


# Reference levels are drawn above the curves: a dense orbit must not hide them.
def hline(ax, y, color, ls, label):
    ax.axhline(y, color=color, ls=ls, lw=1.1, label=label, zorder=3)


def wall_visible(r_max, c_w) -> bool:
    """Whether to draw the wall r = c_w on an r axis reaching `r_max` (same units as c_w):
    only when the orbit comes within half the clearance of it, else it would flatten the data."""
    return r_max >= _WALL_SHOWN_FRACTION * c_w


# ------------------------------------------------------------------------------ titles


def run_title(p: DrillString) -> str:
    """The default title of a run's figure: its operating point (l_dp in m, rpm, W_ob in kN)
    and its start state (docs/model.md section 5: the model is multistable)."""
    return (
        f"l_dp = {scalar(p.l_dp):g} m, {scalar(p.rpm):g} rpm, "
        f"W_ob = {scalar(p.wob) / 1e3:.2f} kN, {p.start} start"
    )


def wrap_title(text: str, width: int) -> str:
    """Break a title after "; " or ", " (greedy), so that lines fit `width` characters."""
    parts = re.split(r"(?<=[;,]) ", text)
    lines, cur = [], ""
    for part in parts:
        cand = part if not cur else cur + " " + part
        if cur and len(cand) > width:
            lines.append(cur)
            cur = part
        else:
            cur = cand
    lines.append(cur)
    return "\n".join(lines)


def title_width(fig, fontsize) -> int:
    """Characters of a title at `fontsize` (pt) that fit the figure's width."""
    return max(20, int(0.92 * 72 * fig.get_figwidth() / (0.56 * fontsize)))


# ------------------------------------------------------------------------------ sweeps


def as_results(results) -> list:
    """`results` (one `SweepResult` or a non-empty list of them) as a list, type-checked."""
    seq = [results] if isinstance(results, SweepResult) else list(results) if isinstance(results, (list, tuple)) else None
    if not seq:
        raise TypeError(
            f"`results` must be a jaxdrill.SweepResult or a non-empty list of them, got {type(results).__name__}."
        )
    for i, r in enumerate(seq):
        if not isinstance(r, SweepResult):
            raise TypeError(f"`results[{i}]` must be a jaxdrill.SweepResult, got {type(r).__name__}.")
    return seq


def coord_scale(name: str, units: dict | None) -> tuple[float, str]:
    """(scale from SI, unit) of a swept field on an axis: rpm in rev/min, wob in kN,
    lengths in m unless `units` names another ("mm", "in", "ft")."""
    si_unit = FIELD_INFO[name].unit if name in FIELD_INFO else ""
    if name == "wob":
        options, default = {"kN": 1e-3, "N": 1.0}, "kN"
    elif name == "rpm":
        options, default = {"rev/min": 1.0, "rpm": 1.0}, "rev/min"
    elif si_unit == "m":
        options, default = _LENGTH_UNITS, "m"
    else:
        options, default = {si_unit: 1.0}, si_unit
    unit = (units or {}).get(name, default)
    if unit not in options:
        raise ValueError(f"`units[{name!r}]` must be one of {sorted(options)}, got {unit!r}.")
    return options[unit], unit


def coord_label(name: str, units: dict | None) -> str:
    """Axis label of a swept field, with its unit."""
    _, unit = coord_scale(name, units)
    what = _COORD_NAMES.get(name)
    if what is None:
        what = f"{FIELD_INFO[name].description} {name}" if name in FIELD_INFO else name
    return f"{what} ({unit})" if unit and unit != "-" else what


def sweep_label(res: SweepResult) -> str:
    """"reset", or "previous (up-sweep)"/"previous (down-sweep)" (the paper's words)."""
    if res.meta.get("mode", "reset") != "continue":
        return "reset"
    axis = res.meta.get("axis") or res.dims[0]
    c = np.asarray(res.coords.get(axis, [0.0, 1.0]), float)
    up = (c[-1] >= c[0]) != bool(res.meta.get("reverse", False))
    return f"previous ({'up' if up else 'down'}-sweep)"


def fixed_param(res: SweepResult, name: str):
    """The value (SI) of a DrillString field held fixed in the sweep (None if unknown)."""
    v = res.meta.get("params", {}).get(name)
    return None if v is None or isinstance(v, (list, str)) else float(v)


def _fixed_text(res: SweepResult) -> str:
    """The operating point held fixed: l_dp, rpm, W_ob, D_w (those not swept)."""
    parts = []
    for name, fmt in (("l_dp", "l_dp = {:g} m"), ("rpm", "{:g} rpm"), ("wob", "W_ob = {:.2f} kN"),
                      ("d_well", "D_w = {:.4g} m ({:.4g} in)")):
        if name in res.coords:
            continue
        v = fixed_param(res, name)
        if v is None:
            continue
        if name == "wob":
            parts.append(fmt.format(v / 1e3))
        elif name == "d_well":
            parts.append(fmt.format(v, v / 0.0254))
        else:
            parts.append(fmt.format(v))
    return ", ".join(parts)


def _run_text(res: SweepResult) -> str:
    cfg = res.meta.get("config", {})
    t1, tt = cfg.get("t1"), cfg.get("t_transient")
    if t1 is None:
        return ""
    return f"t1 = {t1:g} s, window t ≥ {tt:g} s"


def sweep_title(res: SweepResult, what: str, with_mode: bool = True) -> str:
    """The default title of a sweep's figure: `what`, the sweep mode (with `with_mode`) and
    its start, named once ("reset from the wall start", "previous (up-sweep) from the steady
    start"), the operating point held fixed and the run length and classification window (s)."""
    bits = [b for b in (_fixed_text(res), _run_text(res)) if b]
    start = res.start_text()
    mode = sweep_label(res) if with_mode else ""
    how = " ".join(b for b in (mode, f"from {start}" if start else "") if b)
    head = what + (f", {how}" if how else "")
    return head + (": " + "; ".join(bits) if bits else "")
