"""The marker rows and the legend of the bifurcation diagrams (`plots.bifurcation`): the
critical vibrations of every point as symbols in bands below (and, overlaid, above) the
data, the y range that leaves room for them, and one figure legend that orders the
extrema, then the reference levels, then the marks.

Helpers of `bifurcation.py` only, split off to keep each module one reading.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.lines import Line2D

from ..sweeps.result import SweepResult
from .style import CRITICAL, FONT, SHADE

# Critical vibrations marked along the axis of a bifurcation diagram: one row each.
# flag -> (legend label, marker, colour). Whirl: open circle forward, filled backward.
# The bit-bounce mark is the classifier's flag: the bit leaves the rock (p_b <= 0) in the
# window, which can happen with z above -s_o (z < s_o sin(n_b phi) suffices); the paper's
# flag min z < -s_o is the level line of the z panel (metric `z_below_so`).
BOUNCE_LABEL = "bit-bounce (bit off rock)"
MARKS = {
    "bit_bounce": (BOUNCE_LABEL, "v", SHADE["off_rock"][0]),
    "stick_slip": ("stick-slip", "s", CRITICAL),
    "whirl": ("whirl", "o", SHADE["wall"][0]),
}
_FAILED = "#9e9e9e"
_ROW = 0.045  # height of one marker row, axes fraction
_MARK_LABELS = {BOUNCE_LABEL, "stick-slip", "forward whirl", "backward whirl", "failed point"}


def marker_rows(res_list) -> int:
    failed = any(np.any(r.failed) for r in res_list)
    return len(MARKS) + int(failed)


def set_bands(ax, lim, n_bottom: int, n_top: int):
    """Set the y range so that the data (`lim`) leaves `n_bottom` marker rows below and
    `n_top` above; returns the rows' centres (axes fraction), bottom and top."""
    lo, hi = lim
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        lo, hi = (lo - 1.0, lo + 1.0) if math.isfinite(lo) else (0.0, 1.0)
    b = n_bottom * _ROW + (0.012 if n_bottom else 0.0)
    t = n_top * _ROW + (0.012 if n_top else 0.0)
    span = (hi - lo) / (1.0 - b - t)
    ax.set_ylim(lo - b * span, hi + t * span)
    # No value ticks in the marker bands: they are not on the data scale.
    ticks = [v for v in ax.yaxis.get_major_locator().tick_values(lo, hi) if lo <= v <= hi]
    if len(ticks) >= 2:
        ax.set_yticks(ticks)
    kw = dict(color="#cfcfcf", lw=0.6, zorder=1)
    if n_bottom:
        ax.axhline(lo - 0.006 * span, **kw)
    if n_top:
        ax.axhline(hi + 0.006 * span, **kw)
    bottom = [(i + 0.5) * _ROW + 0.004 for i in range(n_bottom)]
    top = [1.0 - 0.004 - (i + 0.5) * _ROW for i in range(n_top)]
    return bottom, top


def draw_marks(ax, res: SweepResult, xscale: float, rows) -> set:
    """The critical vibrations of each point as symbols on the rows (axes fraction y);
    returns the names of the marks drawn (for the legend)."""
    x = np.asarray(res.coords[res.dims[0]], float) * xscale
    tr = ax.get_xaxis_transform()
    drawn = set()
    ms = 4.2 if len(x) <= 80 else 3.0
    for row, (flag, (label, marker, color)) in zip(rows, MARKS.items()):
        on = np.asarray(res.flags[flag], bool) & ~res.failed
        if flag == "whirl":
            back = on & np.asarray(res.flags.get("backward_whirl", np.zeros_like(on)), bool)
            fwd = on & ~back
            for mask, face, name in ((fwd, "white", "forward whirl"), (back, color, "backward whirl")):
                if np.any(mask):
                    ax.plot(x[mask], np.full(mask.sum(), row), ls="", marker=marker, ms=ms, mec=color,
                            mfc=face, mew=0.9, transform=tr, clip_on=False, zorder=4)
                    drawn.add(name)
        elif np.any(on):
            ax.plot(x[on], np.full(on.sum(), row), ls="", marker=marker, ms=ms, mec=color, mfc=color,
                    mew=0.6, transform=tr, clip_on=False, zorder=4)
            drawn.add(label)
    if len(rows) > len(MARKS) and np.any(res.failed):
        f = res.failed
        ax.plot(x[f], np.full(f.sum(), rows[len(MARKS)]), ls="", marker="x", ms=ms, mec=_FAILED,
                mew=1.0, transform=tr, clip_on=False, zorder=4)
        drawn.add("failed point")
    return drawn


def mark_handles(drawn: set) -> list:
    out = []
    for name, marker, face, edge in (
        (BOUNCE_LABEL, "v", MARKS["bit_bounce"][2], MARKS["bit_bounce"][2]),
        ("stick-slip", "s", CRITICAL, CRITICAL),
        ("forward whirl", "o", "white", MARKS["whirl"][2]),
        ("backward whirl", "o", MARKS["whirl"][2], MARKS["whirl"][2]),
        ("failed point", "x", _FAILED, _FAILED),
    ):
        if name in drawn:
            out.append(Line2D([], [], ls="", marker=marker, ms=5, mfc=face, mec=edge, label=name))
    return out


def figure_legend(fig, entries, title=None):
    """One legend under the panels: unique labels, extrema first, then levels, then marks;
    as many columns as fit the figure's width."""
    handles, labels = unique(entries)
    if not handles:
        return
    width_pt = 72 * fig.get_figwidth()
    per_col = 0.55 * (FONT - 1) * max(len(s) for s in labels) + 40  # text + handle, in points
    ncol = max(1, min(4, len(handles), int(0.95 * width_pt // per_col)))
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=FONT - 1,
               framealpha=0.9, handlelength=1.8, title=title, title_fontsize=FONT - 1)


def unique(entries):
    """Unique labelled entries; the tiny extremum dots and rings get a legible proxy."""
    seen, handles, labels = set(), [], []
    for h, lab in _sort_entries(entries):
        if not lab or lab.startswith("_") or lab in seen:
            continue
        seen.add(lab)
        if isinstance(h, Line2D) and h.get_linestyle() in ("None", "", " ") and h.get_marker() == "o" \
                and h.get_markersize() < 3:
            h = Line2D([], [], ls="", marker="o", ms=4.5, mew=h.get_markeredgewidth() * 1.6,
                       mfc=h.get_markerfacecolor(), mec=h.get_markeredgecolor(), alpha=h.get_alpha())
        handles.append(h)
        labels.append(lab)
    return handles, labels


def is_extrema_label(label: str) -> bool:
    return label.startswith(("peaks", "troughs")) or ", markers " in label or label.endswith((" peaks", " troughs"))


def _sort_entries(entries):
    """Extrema, then reference levels, then critical-vibration marks (stable)."""

    def rank(e):
        lab = e[1]
        return 2 if lab in _MARK_LABELS else 0 if is_extrema_label(lab) else 1

    return sorted(entries, key=rank)
