"""Maps of a 2-D sweep (e.g. rpm × W_ob): the regime of every point as a category, and
heatmaps of severity metrics.

The data flow: check that the result is 2-D and pick the x and y axes (`_Grid2D`, which
also sorts both axes and converts them to plot units), arrange each grid-shaped array as
an image, draw it cell by cell with failed points hatched, then the legend or colour bars.

Units: swept coordinates as in `style.coord_scale`; metrics as in `_METRIC_DISPLAY`
(fractions in %, ROP in m/h, MSE in MPa, lengths in mm, torque in kN m).
"""

from __future__ import annotations

import math

import matplotlib
import numpy as np
from matplotlib.collections import PatchCollection
from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle
from matplotlib.ticker import LogFormatter

from ..analysis.regime import REGIME_NAMES
from ..sweeps.result import SweepResult
from .style import FONT, as_results, coord_label, coord_scale, sweep_title, title_width, wrap_title

_FAILED_HATCH = "xxx"  # failed cells: grey and cross-hatched, told apart on any colour map
_TICK_EVERY_VALUE = 10  # maps with at most this many values on an axis tick each value

# Regime codes of `REGIME_NAMES` -> colour (bounce warm, stick-slip red, whirl purple/blue).
_REGIME_COLORS = {
    -1: "#bdbdbd",
    0: "#d4ecd0",
    1: "#f5b041",
    2: "#e74c3c",
    3: "#922b21",
    4: "#a38fd6",
    5: "#d98cb3",
    6: "#2e86c1",
    7: "#1a1a2e",
}

# metric -> (scale from SI, unit, label, colour map); fractions shown in %.
_METRIC_DISPLAY = {
    "off_rock_fraction": (100.0, "%", "time off the rock", "YlOrRd"),
    "min_z": (1e3, "mm", "minimum bit displacement z", "viridis"),
    "z_below_so": (1.0, "–", "paper's bit-bounce flag z < −s_o", "Greys"),
    "stuck_fraction": (100.0, "%", "time stuck", "YlOrRd"),
    "stick_slip_severity": (1.0, "–", "stick-slip severity (max φ̇ − min φ̇)/(2 mean φ̇), as classify gives it", "YlOrRd"),
    "min_phi_dot": (1.0, "rad/s", "minimum bit speed", "viridis"),
    "max_phi_dot": (1.0, "rad/s", "maximum bit speed", "viridis"),
    "mean_phi_dot": (1.0, "rad/s", "mean bit speed", "viridis"),
    "wall_contact_fraction": (100.0, "%", "time in wall contact", "Purples"),
    "max_r": (1e3, "mm", "maximum radial displacement r", "viridis"),
    "max_wall_penetration": (1e3, "mm", "collars into the (penalty) wall, max(r − c_w)", "Purples"),
    "wall_penetration_fraction": (100.0, "% of c_w", "collars into the wall (over 10 %: a soft wall)", "Purples"),
    "max_rock_penetration": (1e3, "mm", "bit into the rock, max p_b", "viridis"),
    "whirl_ratio": (1.0, "–", "whirl ratio mean θ̇/Ω in contact", "RdBu_r"),
    "mean_rop": (3600.0, "m/h", "mean ROP", "viridis"),
    "mean_rop_on_rock": (3600.0, "m/h", "mean ROP on the rock", "viridis"),
    "mean_torque": (1e-3, "kN m", "mean bit torque T_ob", "viridis"),
    "mse": (1e-6, "MPa", "mechanical specific energy (Teale)", "cividis"),
}


# --------------------------------------------------------------------------- 2-D maps


def _edges(c: np.ndarray) -> np.ndarray:
    """Cell edges around sorted centres (midpoints; the end cells mirrored)."""
    if c.size == 1:
        w = 0.1 * abs(c[0]) if c[0] != 0 else 1.0
        return np.array([c[0] - w / 2, c[0] + w / 2])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


class _Grid2D:
    """The two axes of a 2-D sweep in plot units; `image(a)` arranges a grid-shaped array
    as (ny, nx) with both axes sorted increasing."""

    def __init__(self, res: SweepResult, x, y, units):
        if len(res.dims) != 2:
            hint = " (a 1-D sweep: use plots.bifurcation)" if len(res.dims) == 1 else \
                " (select axes first with SweepResult.select)"
            raise ValueError(f"a map needs a 2-D sweep, got axes {list(res.dims)}{hint}.")
        dims = list(res.dims)
        if x is None and y is None:
            x, y = dims
        elif x is None:
            x = next(d for d in dims if d != y)
        elif y is None:
            y = next(d for d in dims if d != x)
        for name, v in (("x", x), ("y", y)):
            if v not in dims:
                raise ValueError(f"`{name}` must be one of the sweep's axes {dims}, got {v!r}.")
        if x == y:
            raise ValueError(f"`x` and `y` must differ, both are {x!r}.")
        self.x, self.y, self.units = x, y, units
        self.transpose = dims.index(x) == 0  # grid is (x, y): image wants (y, x)
        sx, _ = coord_scale(x, units)
        sy, _ = coord_scale(y, units)
        cx, cy = np.asarray(res.coords[x], float), np.asarray(res.coords[y], float)
        self.ox, self.oy = np.argsort(cx, kind="stable"), np.argsort(cy, kind="stable")
        self.cx, self.cy = cx[self.ox] * sx, cy[self.oy] * sy
        self.xe, self.ye = _edges(self.cx), _edges(self.cy)
        self.xlabel, self.ylabel = coord_label(x, units), coord_label(y, units)

    def image(self, a):
        a = np.asarray(a)
        a = a.T if self.transpose else a
        return a[np.ix_(self.oy, self.ox)]

    def axes(self, ax):
        ax.set_xlim(self.xe[0], self.xe[-1])
        ax.set_ylim(self.ye[0], self.ye[-1])
        ax.set_xlabel(self.xlabel, fontsize=FONT)
        ax.set_ylabel(self.ylabel, fontsize=FONT)
        ax.tick_params(labelsize=FONT - 0.5, direction="out")
        # Coarse grids: ticks on the grid values (the end cells reach past them).
        if len(self.cx) <= _TICK_EVERY_VALUE:
            ax.set_xticks(self.cx, [f"{v:.4g}" for v in self.cx])
        if len(self.cy) <= _TICK_EVERY_VALUE:
            ax.set_yticks(self.cy, [f"{v:.4g}" for v in self.cy])


def _hatch_cells(ax, g: _Grid2D, mask) -> int:
    """Grey, hatched cells where `mask` (ny, nx) holds; returns how many."""
    iy, ix = np.nonzero(mask)
    if iy.size == 0:
        return 0
    rects = [Rectangle((g.xe[i], g.ye[j]), g.xe[i + 1] - g.xe[i], g.ye[j + 1] - g.ye[j]) for j, i in zip(iy, ix)]
    ax.add_collection(PatchCollection(rects, facecolor=_REGIME_COLORS[-1], edgecolor="#616161",
                                      hatch=_FAILED_HATCH, lw=0.0, zorder=3))
    return int(iy.size)


def _failed_patch(n: int, total: int) -> Patch:
    return Patch(facecolor=_REGIME_COLORS[-1], edgecolor="#616161", hatch=_FAILED_HATCH, lw=0.0,
                 label=f"{REGIME_NAMES[-1]} ({_pct(n, total)})")


def _pct(n: int, total: int) -> str:
    p = 100.0 * n / total if total else 0.0
    return f"{p:.0f} %" if p >= 1 or p == 0 else f"{p:.1f} %"


def _regime_cells(ax, g: _Grid2D, codes) -> list:
    """Every cell in its regime's colour, failed ones hatched; returns the legend handles of
    the categories present, with their share of the grid."""
    keys = sorted(_REGIME_COLORS)
    cmap = ListedColormap([_REGIME_COLORS[k] for k in keys])
    norm = BoundaryNorm(np.arange(keys[0] - 0.5, keys[-1] + 1.0), cmap.N)
    ax.pcolormesh(g.xe, g.ye, codes.astype(float), cmap=cmap, norm=norm, shading="flat",
                  edgecolors="white" if max(codes.shape) <= 24 else "face", linewidth=0.3, zorder=1)
    n_failed = _hatch_cells(ax, g, codes == -1)
    total = codes.size
    handles = []
    for k in keys:
        n = int(np.sum(codes == k))
        if n == 0 or k == -1:
            continue
        handles.append(Patch(facecolor=_REGIME_COLORS[k], edgecolor="#9e9e9e", lw=0.5,
                             label=f"{REGIME_NAMES[k]} ({_pct(n, total)})"))
    if n_failed:
        handles.append(_failed_patch(n_failed, total))
    return handles


def _backward_dots(ax, g: _Grid2D, back) -> list:
    """A white dot on each cell where `back` (ny, nx) holds; its legend handle, if any."""
    if not np.any(back):
        return []
    iy, ix = np.nonzero(back)
    dot = dict(ls="", marker="o", mfc="white", mec="black", mew=0.8)  # seen on every colour
    ax.plot(g.cx[ix], g.cy[iy], ms=2.5 if back.size > 600 else 4.0, zorder=4, **dot)
    return [Line2D([], [], ms=4.0, label=f"backward whirl ({_pct(int(back.sum()), back.size)})", **dot)]


def regime_map(
    result: SweepResult,
    *,
    x: str | None = None,
    y: str | None = None,
    title: str | None = None,
    ax=None,
    units: dict | None = None,
    mark_backward: bool = True,
) -> Figure:
    """Categorical map of the critical vibrations over a 2-D sweep (e.g. rpm × wob): each
    cell coloured by its regime code (`jaxdrill.analysis.REGIME_NAMES`: the combination of
    bit-bounce, stick-slip and whirl; failed points grey and hatched). The legend lists
    only the categories present, with their share of the grid. Cells with backward whirl
    carry a white dot when `mark_backward`.

    **Arguments**

    - `result`: a 2-D `SweepResult` (select other axes of a larger one first).
    - `x`, `y`: which swept field goes on which axis (default: the first on x).
    - `title`: axes title (default the fixed operating point, mode and window).
    - `ax`: draw on this axes instead of a new figure.
    - `units`: e.g. `{"d_well": "in"}`; default rpm in rev/min, wob in kN, lengths in m.

    Returns the `Figure`.
    """
    as_results(result)
    g = _Grid2D(result, x, y, units)
    codes = g.image(result.regime_code)
    if ax is None:
        fig = Figure(figsize=(8.4, 5.6), layout="constrained")
        ax = fig.subplots()
    else:
        fig = ax.figure
    handles = _regime_cells(ax, g, codes)
    if mark_backward and "backward_whirl" in result.flags:
        handles += _backward_dots(ax, g, g.image(result.flags["backward_whirl"]) & (codes >= 0))
    g.axes(ax)
    ax.legend(handles=handles, title="critical vibrations\n(bit-bounce: bit off rock)", title_fontsize=FONT, fontsize=FONT - 0.5,
              loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, framealpha=0.95)
    head = title if title is not None else sweep_title(result, "Regime map")
    ax.set_title(wrap_title(head, title_width(fig, FONT + 1) * 2 // 3), fontsize=FONT + 1)
    return fig


def _metric_display(name: str):
    if name not in _METRIC_DISPLAY:
        known = [k for k in _METRIC_DISPLAY]
        raise ValueError(f"unknown metric {name!r}; known: {known}.")
    return _METRIC_DISPLAY[name]


def _check_metrics(result: SweepResult, metrics) -> list:
    """The names to draw, each known to `_METRIC_DISPLAY` and held by `result`."""
    metrics = [metrics] if isinstance(metrics, str) else list(metrics)
    if not metrics:
        raise ValueError("`metrics` must name at least one metric.")
    for m in metrics:
        _metric_display(m)
        if m not in result.metrics:
            raise ValueError(f"metric {m!r} is not in this result (it has {sorted(result.metrics)}).")
    return metrics


def _metric_image(result: SweepResult, g: _Grid2D, name: str) -> np.ndarray:
    """The metric as an (ny, nx) image in display units; the whirl ratio NaN (drawn as
    "none") where the collars never touch the wall."""
    v = g.image(result.metrics[name]).astype(float) * _metric_display(name)[0]
    if name == "whirl_ratio" and "wall_contact_fraction" in result.metrics:
        # 0 by convention without wall contact: no whirl to rate, so shown as "none".
        no_contact = g.image(result.metrics["wall_contact_fraction"]) == 0
        v = np.where(no_contact, np.nan, v)
    return v


def _metric_norm(name: str, v: np.ndarray):
    """The colour scale of a panel: signed around 0 for the whirl ratio, log for an MSE
    spanning more than a decade, else the finite range (widened when it is one value)."""
    finite = v[np.isfinite(v)]
    if name == "whirl_ratio":
        m = float(np.max(np.abs(finite))) if finite.size else 0.0
        m = m if m > 0 else 1.0
        return Normalize(-m, m)
    if name == "mse" and finite.size and finite.min() > 0 and finite.max() / finite.min() > 10:
        return LogNorm(finite.min(), finite.max())
    if finite.size and finite.max() > finite.min():
        return Normalize(finite.min(), finite.max())
    if finite.size:
        c = float(finite[0])
        norm = Normalize(c - 0.5 if c == 0 else c * 0.95, c + 0.5 if c == 0 else c * 1.05)
        return Normalize(min(norm.vmin, norm.vmax), max(norm.vmin, norm.vmax))
    return Normalize(0.0, 1.0)


def _metric_colorbar(fig, ax, mesh, name: str):
    """The panel's colour bar, labelled with the metric's short name and display unit."""
    cb = fig.colorbar(mesh, ax=ax, pad=0.02, fraction=0.07)
    cb.set_label(f"{_short_metric(name)} ({_metric_display(name)[1]})", fontsize=FONT - 0.5)
    cb.ax.tick_params(which="both", labelsize=FONT - 1)
    if isinstance(mesh.norm, LogNorm):  # 30, 100, 300 rather than 3×10¹, 10², 3×10²
        cb.ax.yaxis.set_major_formatter(LogFormatter(labelOnlyBase=False))
        cb.ax.yaxis.set_minor_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(2, 0.5)))


def _panel_notes(ax, name: str, bad, n_failed: int):
    """What the light grey (not finite at a successful point) and hatched cells mean."""
    notes = []
    if np.any(bad):
        why = {"mse": " (ROP = 0: MSE infinite)", "whirl_ratio": ""}.get(name, " (not finite)")
        notes.append(("light grey: no wall contact" if name == "whirl_ratio" else "light grey") + why)
    if n_failed:
        notes.append(f"hatched: failed ({n_failed})")
    if notes:
        ax.text(0.01, 0.01, "; ".join(notes), transform=ax.transAxes, ha="left", va="bottom",
                fontsize=FONT - 2, color="#424242", zorder=5,
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.85))


def _metric_panel(fig, ax, result: SweepResult, g: _Grid2D, name: str, failed, letter: str):
    """One heatmap: the metric cell by cell, failed cells hatched, colour bar, notes."""
    v = _metric_image(result, g, name)
    cmap = matplotlib.colormaps[_metric_display(name)[3]].with_extremes(bad="#e6e6e6")
    mesh = ax.pcolormesh(g.xe, g.ye, np.ma.masked_invalid(v), cmap=cmap, norm=_metric_norm(name, v),
                         shading="flat", zorder=1)
    n_failed = _hatch_cells(ax, g, failed)
    _metric_colorbar(fig, ax, mesh, name)
    g.axes(ax)
    ax.set_title(f"({letter}) {_metric_display(name)[2]}", fontsize=FONT, loc="left")
    _panel_notes(ax, name, ~np.isfinite(v) & ~failed, n_failed)


def severity_maps(
    result: SweepResult,
    metrics=("off_rock_fraction", "stick_slip_severity", "whirl_ratio", "wall_penetration_fraction", "mean_rop",
             "mse"),
    *,
    x: str | None = None,
    y: str | None = None,
    title: str | None = None,
    units: dict | None = None,
    ncols: int | None = None,
) -> Figure:
    """Heatmaps of severity metrics over a 2-D sweep, one panel each with a colour bar in
    display units: fractions and stick-slip severity in %, ROP in m/h, MSE in MPa (log
    scale when it spans more than a decade), whirl ratio θ̇/Ω signed around 0 (blue
    backward, red forward; light grey where the collars never touch the wall), lengths in
    mm, torque in kN m.

    Failed points are grey and hatched; values that are not finite at a successful point
    (MSE where ROP = 0) are light grey, as noted in the panel.

    **Arguments**

    - `result`: a 2-D `SweepResult`; `metrics`: names of `SweepResult.metrics`.
    - `x`, `y`, `units`: as in `regime_map`; `title`: figure title.
    - `ncols`: panels per row (default up to 3).

    Returns the `Figure`. Raises `ValueError` for `ncols` < 1, an unknown metric, or a result
    that is not 2-D.
    """
    as_results(result)
    metrics = _check_metrics(result, metrics)
    g = _Grid2D(result, x, y, units)
    ncols = min(3, len(metrics)) if ncols is None else int(ncols)
    if ncols < 1:
        raise ValueError(f"`ncols` must be >= 1, got {ncols}.")
    nrows = math.ceil(len(metrics) / ncols)
    fig = Figure(figsize=(4.5 * ncols + 0.4, 3.7 * nrows + 0.7), layout="constrained")
    axs = fig.subplots(nrows, ncols, squeeze=False)
    failed = g.image(result.failed)
    for k, (ax, name) in enumerate(zip(axs.flat, metrics)):
        _metric_panel(fig, ax, result, g, name, failed, chr(ord("a") + k))
    for ax in list(axs.flat)[len(metrics):]:
        fig.delaxes(ax)
    head = title if title is not None else sweep_title(result, "Severity maps")
    fig.suptitle(wrap_title(head, title_width(fig, FONT + 2)), fontsize=FONT + 2)
    return fig


def _short_metric(name: str) -> str:
    return {
        "off_rock_fraction": "off rock", "stuck_fraction": "stuck", "wall_contact_fraction": "wall contact",
        "stick_slip_severity": "severity", "whirl_ratio": "θ̇/Ω", "mean_rop": "ROP", "mean_rop_on_rock": "ROP",
        "mse": "MSE", "min_z": "min z", "max_r": "max r", "mean_torque": "T_ob", "min_phi_dot": "min φ̇",
        "max_phi_dot": "max φ̇", "mean_phi_dot": "mean φ̇", "z_below_so": "z < −s_o",
        "max_wall_penetration": "into wall", "wall_penetration_fraction": "into wall",
        "max_rock_penetration": "into rock",
    }.get(name, name)
