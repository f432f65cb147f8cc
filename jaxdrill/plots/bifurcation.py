"""Bifurcation diagrams of a 1-D sweep in the paper's style (Figs. 5-11): the local maxima
of a state variable after the transient against the swept parameter, with the critical
vibrations of every point marked along the axis, one row each.

The data flow: check the results (1-D, one common swept field) and the layout (side by
side or an up- and a down-sweep overlaid), draw the peaks and the variable's critical
levels on each axes, give every axes of a row the same y range with bands for the marker
rows below (and above, when overlaid) the data, draw the marks, then one legend.

Units: z, r in mm, ż, ṙ in mm/s, φ̇ in rad/s; swept coordinates as in `style.coord_scale`.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..model import DrillString, derive, rpm_to_rad_s
from ..sweeps.result import SweepResult
from .style import (
    CRITICAL, CURVE, FONT, REFERENCE, SHADE, TABLE, as_results, coord_label, coord_scale, fixed_param, hline,
    style_axes, sweep_label, sweep_title, title_width, wall_visible, wrap_title,
)

# variable -> (scale from SI, unit, axis label, panel name)
_PEAK_INFO = {
    "z": (1e3, "mm", "bit displacement z", "axial"),
    "z_dot": (1e3, "mm/s", "axial velocity ż", "axial"),
    "phi_dot": (1.0, "rad/s", "bit speed φ̇", "torsional"),
    "r": (1e3, "mm", "radial displacement r", "lateral"),
    "r_dot": (1e3, "mm/s", "radial velocity ṙ", "lateral"),
}

# Critical vibrations marked along the axis of a bifurcation diagram: one row each.
# flag -> (legend label, marker, colour). Whirl: open circle forward, filled backward.
_MARKS = {
    "bit_bounce": ("bit-bounce", "v", SHADE["off_rock"][0]),
    "stick_slip": ("stick-slip", "s", CRITICAL),
    "whirl": ("whirl", "o", SHADE["wall"][0]),
}
_FAILED = "#9e9e9e"
_OVERLAY_COLORS = (CURVE, "#27ae60")  # first (e.g. up-sweep), second (down-sweep)
_ROW = 0.045  # height of one marker row, axes fraction


def _along(res: SweepResult, name: str):
    """Values (SI) of field `name` at each point of a 1-D sweep, or None if unknown."""
    if name in res.coords:
        return np.asarray(res.coords[name], float)
    v = fixed_param(res, name)
    return None if v is None else np.full(res.shape[0], v)


# ------------------------------------------------------------------ bifurcation diagrams


def _check_1d(res: SweepResult, i: int) -> str:
    if len(res.dims) != 1:
        extra = ", ".join(f"{d}=<index>" for d in res.dims[1:])
        raise ValueError(
            f"a bifurcation diagram needs a 1-D sweep, but `results[{i}]` sweeps {list(res.dims)} "
            f"(shape {res.shape}); select the other axes first, e.g. "
            f"`result.select({extra})`."
        )
    return res.dims[0]


def _check_variable(variable: str) -> None:
    if variable not in _PEAK_INFO:
        raise ValueError(f"`variable` must be one of {list(_PEAK_INFO)}, got {variable!r}.")


def _auto_layout(res_list) -> str:
    """Overlay an up-sweep and a down-sweep of the same axis; otherwise side by side."""
    if len(res_list) == 2 and all(r.meta.get("mode") == "continue" for r in res_list):
        a, b = (sweep_label(r) for r in res_list)
        if res_list[0].dims == res_list[1].dims and a != b:
            return "overlay"
    return "side"


def _check_layout(layout, res_list) -> str:
    layout = _auto_layout(res_list) if layout is None else layout
    if layout not in ("side", "overlay"):
        raise ValueError(f"`layout` must be 'side', 'overlay' or None, got {layout!r}.")
    if layout == "overlay" and len(res_list) > 2:
        raise ValueError(f"`layout='overlay'` draws at most 2 results (markers below and above), got {len(res_list)}.")
    return layout


def _check_labels(labels, res_list) -> list[str]:
    if labels is None:
        return [sweep_label(r) for r in res_list]
    labels = [labels] if isinstance(labels, str) else list(labels)
    if len(labels) != len(res_list):
        raise ValueError(f"`labels` must have one entry per result ({len(res_list)}), got {len(labels)}.")
    return [str(s) for s in labels]


def _peak_points(res: SweepResult, variable: str, xscale: float):
    """(x, y) of every stored maximum, in plot units, NaN padding dropped."""
    scale = _PEAK_INFO[variable][0]
    c = np.asarray(res.coords[res.dims[0]], float) * xscale
    pk = np.asarray(res.peaks[variable], float) * scale
    x = np.repeat(c, pk.shape[-1])
    y = pk.reshape(-1)
    keep = np.isfinite(y)
    return x[keep], y[keep]


def _truncated(res: SweepResult, variable: str) -> bool:
    counts = np.asarray(res.peak_counts.get(variable, 0))
    return bool(np.any(counts > np.asarray(res.peaks[variable]).shape[-1]))


def _reference_lines(ax, res: SweepResult, variable: str, xscale: float, peak_max: float):
    """Critical levels of the variable, as a line over the swept axis if it varies."""
    dim = res.dims[0]
    x = np.asarray(res.coords[dim], float) * xscale
    order = np.argsort(x)

    def level(values, color, ls, label):
        if values is None:
            return
        v = np.asarray(values, float)
        if np.ptp(v) <= 1e-12 * max(abs(float(v[0])), 1.0):
            hline(ax, float(v[0]), color, ls, label)
        else:
            ax.plot(x[order], v[order], color=color, ls=ls, lw=1.1, label=label, zorder=3)

    if variable == "z":
        s_o = _along(res, "s_o")
        level(np.zeros(len(x)), REFERENCE, ":", None)
        if s_o is not None:
            level(-1e3 * s_o, CRITICAL, "--", "z = −s_o (bit-bounce)")
    elif variable == "phi_dot":
        level(np.zeros(len(x)), CRITICAL, "--", "φ̇ = 0 (stick)")
        rpm = _along(res, "rpm")
        if rpm is not None:
            level(rpm_to_rad_s(rpm), TABLE, "-.", "φ̇ = Ω")
    elif variable == "r":
        dw, dc = _along(res, "d_well"), _along(res, "d_co_out")
        if dw is not None and dc is not None:
            # the derived clearance of the drill strings along the axis (it varies with d_well)
            c_w = 1e3 * np.asarray(derive(DrillString(d_well=dw, d_co_out=dc)).c_w)
            if math.isfinite(peak_max) and wall_visible(peak_max, float(np.min(c_w))):
                level(c_w, CRITICAL, "--", "r = c_w (wall)")
            else:  # named in the legend only: drawing it would flatten the data
                wall = f"{float(np.min(c_w)):.1f}" if np.ptp(c_w) < 1e-9 else \
                    f"{float(np.min(c_w)):.1f}..{float(np.max(c_w)):.1f}"
                ax.plot([], [], color=CRITICAL, ls="--", lw=1.1, label=f"wall r = c_w = {wall} mm (off scale)")
    else:  # velocities
        level(np.zeros(len(x)), REFERENCE, ":", None)


def _marker_rows(res_list) -> int:
    failed = any(np.any(r.failed) for r in res_list)
    return len(_MARKS) + int(failed)


def _set_bands(ax, lim, n_bottom: int, n_top: int):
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


def _draw_marks(ax, res: SweepResult, xscale: float, rows) -> set:
    """The critical vibrations of each point as symbols on the rows (axes fraction y);
    returns the names of the marks drawn (for the legend)."""
    x = np.asarray(res.coords[res.dims[0]], float) * xscale
    tr = ax.get_xaxis_transform()
    drawn = set()
    ms = 4.2 if len(x) <= 80 else 3.0
    for row, (flag, (label, marker, color)) in zip(rows, _MARKS.items()):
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
    if len(rows) > len(_MARKS) and np.any(res.failed):
        f = res.failed
        ax.plot(x[f], np.full(f.sum(), rows[len(_MARKS)]), ls="", marker="x", ms=ms, mec=_FAILED,
                mew=1.0, transform=tr, clip_on=False, zorder=4)
        drawn.add("failed point")
    return drawn


def _mark_handles(drawn: set) -> list:
    out = []
    for name, marker, face, edge in (
        ("bit-bounce", "v", _MARKS["bit_bounce"][2], _MARKS["bit_bounce"][2]),
        ("stick-slip", "s", CRITICAL, CRITICAL),
        ("forward whirl", "o", "white", _MARKS["whirl"][2]),
        ("backward whirl", "o", _MARKS["whirl"][2], _MARKS["whirl"][2]),
        ("failed point", "x", _FAILED, _FAILED),
    ):
        if name in drawn:
            out.append(Line2D([], [], ls="", marker=marker, ms=5, mfc=face, mec=edge, label=name))
    return out


def _peaks_label(label, band, overlay) -> str:
    if overlay:
        return f"{label}, markers {'below' if band == 'bottom' else 'above'}"
    return "peaks"


def _peaks_title(res_list, variables) -> str:
    """Legend title: what the dots are, and how many maxima per point were kept if some
    point had more."""
    n_pk = min(np.asarray(r.peaks[v]).shape[-1] for r in res_list for v in variables)
    cut = any(_truncated(r, v) for r in res_list for v in variables)
    return "peaks: local maxima after the transient" + (f" (first {n_pk} per point)" if cut else "")


def _bifurcation_axes(axs_entries, variable, xlabel, xscale, show_ylabel=None):
    """Draw one row of bifurcation axes sharing a y range; returns the legend entries
    (handle, label) of the row, in drawing order.

    `axs_entries`: list of (ax, [(res, label, colour, band)]) where band is "bottom" or
    "top" (where the entry's critical-vibration markers go).
    """
    scale, unit, what, _ = _PEAK_INFO[variable]
    lims = []
    for ax, entries in axs_entries:
        overlay = len(entries) > 1
        peak_max = -math.inf
        for res, label, color, band in entries:
            x, y = _peak_points(res, variable, xscale)
            ax.plot(x, y, ls="", marker="o", ms=1.8 if overlay else 1.5, mew=0, color=color,
                    alpha=0.75 if overlay else 1.0, zorder=2,
                    label=_peaks_label(label, band, overlay))
            if y.size:
                peak_max = max(peak_max, float(np.max(y)))
        _reference_lines(ax, entries[0][0], variable, xscale, peak_max)
        ax.relim()
        ax.autoscale_view()
        lims.append(ax.get_ylim())
    lim = (min(l[0] for l in lims), max(l[1] for l in lims))
    drawn = set()
    for ax, entries in axs_entries:
        res_list = [e[0] for e in entries]
        n_rows = _marker_rows(res_list)
        bands = {e[3] for e in entries}
        bottom, top = _set_bands(ax, lim, n_rows if "bottom" in bands else 0, n_rows if "top" in bands else 0)
        for res, _, _, band in entries:
            drawn |= _draw_marks(ax, res, xscale, bottom if band == "bottom" else top)
        xs = np.concatenate([np.asarray(r.coords[r.dims[0]], float) for r in res_list]) * xscale
        pad = 0.02 * (xs.max() - xs.min()) if xs.max() > xs.min() else max(abs(xs.max()) * 0.05, 0.5)
        ax.set_xlim(xs.min() - pad, xs.max() + pad)
        style_axes(ax)
        ax.set_xlabel(xlabel, fontsize=FONT)
        if show_ylabel is None or show_ylabel(ax):
            ax.set_ylabel(f"peaks of {what} ({unit})", fontsize=FONT)
    entries = []
    for ax, _ in axs_entries:
        entries += zip(*ax.get_legend_handles_labels())
    return entries + [(h, h.get_label()) for h in _mark_handles(drawn)]


def _figure_legend(fig, entries, title=None):
    """One legend under the panels: unique labels, peaks first, then levels, then marks;
    as many columns as fit the figure's width."""
    handles, labels = _unique(entries)
    if not handles:
        return
    width_pt = 72 * fig.get_figwidth()
    per_col = 0.55 * (FONT - 1) * max(len(s) for s in labels) + 40  # text + handle, in points
    ncol = max(1, min(4, len(handles), int(0.95 * width_pt // per_col)))
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=FONT - 1,
               framealpha=0.9, handlelength=1.8, title=title, title_fontsize=FONT - 1)


def _unique(entries):
    """Unique labelled entries; the tiny peak dots get a legible proxy."""
    seen, handles, labels = set(), [], []
    for h, lab in _sort_entries(entries):
        if not lab or lab.startswith("_") or lab in seen:
            continue
        seen.add(lab)
        if isinstance(h, Line2D) and h.get_linestyle() in ("None", "", " ") and h.get_marker() == "o" \
                and h.get_markersize() < 3:
            h = Line2D([], [], ls="", marker="o", ms=4, mew=0, color=h.get_color(), alpha=h.get_alpha())
        handles.append(h)
        labels.append(lab)
    return handles, labels


def _sort_entries(entries):
    """Peaks, then reference levels, then critical-vibration marks (stable)."""
    marks = {"bit-bounce", "stick-slip", "forward whirl", "backward whirl", "failed point"}

    def rank(e):
        lab = e[1]
        return 2 if lab in marks else 0 if (lab == "peaks" or ", markers " in lab) else 1

    return sorted(entries, key=rank)


def _entries(res_list, labels, layout):
    if layout == "overlay":
        return [[(r, lab, _OVERLAY_COLORS[i], ("bottom", "top")[i]) for i, (r, lab) in enumerate(zip(res_list, labels))]]
    return [[(r, lab, CURVE, "bottom")] for r, lab in zip(res_list, labels)]


def _common_dim(res_list) -> str:
    dims = {_check_1d(r, i) for i, r in enumerate(res_list)}
    if len(dims) != 1:
        raise ValueError(f"all results must sweep the same field, got {sorted(dims)}.")
    return dims.pop()


def bifurcation(
    results,
    variable: str = "z",
    *,
    labels=None,
    ax=None,
    title: str | None = None,
    layout: str | None = None,
    units: dict | None = None,
) -> Figure:
    """Bifurcation diagram in the paper's style (Figs. 5-11): the local maxima of
    `variable` after the transient, as small dots, against the swept parameter.

    The critical vibrations of each point are marked along the horizontal axis, one row
    each: bit-bounce (▼), stick-slip (■), whirl (○ forward, ● backward) and failed points
    (×, only if any). The critical level of the variable is drawn: z = −s_o, φ̇ = 0 and
    φ̇ = Ω, the wall r = c_w (or a note when it is off scale).

    **Arguments**
    - `results`: a 1-D `SweepResult` or a list of them over the same field (e.g. reset and
      continue, or an up- and a down-sweep). For a 2-D sweep select the other axis first:
      `res.select(wob=0)` (by index) or `wob=22.24e3` (nearest value).
    - `variable`: one of "z", "z_dot" (mm, mm/s), "phi_dot" (rad/s), "r", "r_dot" (mm, mm/s).
    - `labels`: one per result; default "reset" / "previous (up-sweep)" / "previous
      (down-sweep)" from each result's mode.
    - `layout`: "side" (one axes per result, shared y range) or "overlay" (at most two, in
      distinct colours; the first result's markers below the data, the second's above, as
      in Figs. 10-11). Default: overlay for an up- and a down-sweep, otherwise side.
    - `ax`: draw on this axes ("overlay" or a single result) or these axes (one per
      result, "side"), instead of a new figure.
    - `title`: figure title (default the fixed operating point and the window); with
      `ax` given, the axes' title, if any.
    - `units`: unit of the swept field, e.g. `{"d_well": "in"}` (default SI; wob in kN).

    Returns the `matplotlib.figure.Figure`.
    """
    res_list = as_results(results)
    _check_variable(variable)
    dim = _common_dim(res_list)
    layout = _check_layout(layout, res_list)
    labels = _check_labels(labels, res_list)
    xscale, _ = coord_scale(dim, units)
    groups = _entries(res_list, labels, layout)

    if ax is None:
        ncol = len(groups)
        fig = Figure(figsize=(5.2 * ncol + 1.4, 5.0), layout="constrained")
        axs = np.atleast_1d(fig.subplots(1, ncol, sharey=True, squeeze=False)[0])
        own = True
    else:
        axs = np.atleast_1d(np.asarray(ax, dtype=object))
        if len(axs) != len(groups):
            raise ValueError(f"`ax` must hold {len(groups)} axes for layout {layout!r}, got {len(axs)}.")
        fig, own = axs[0].figure, False
    pairs = list(zip(axs, groups))
    entries = _bifurcation_axes(pairs, variable, coord_label(dim, units), xscale,
                                show_ylabel=lambda a: a is axs[0])
    legend_title = _peaks_title(res_list, [variable])
    kind = _PEAK_INFO[variable][3]
    if layout == "side" and len(groups) > 1:
        for a, g in pairs:
            a.set_title(g[0][1], fontsize=FONT + 1, loc="left")
    if own:
        _figure_legend(fig, entries, legend_title)
        head = title if title is not None else sweep_title(
            res_list[0], f"Bifurcation diagram, {kind}", with_mode=len(groups) == 1 and layout == "side")
        fig.suptitle(wrap_title(head, title_width(fig, FONT + 2)), fontsize=FONT + 2)
    else:
        handles, labs = _unique(entries)
        axs[-1].legend(handles, labs, fontsize=FONT - 1.5, framealpha=0.9, loc="best",
                       title=legend_title, title_fontsize=FONT - 1.5)
        if title is not None:
            axs[0].set_title(title, fontsize=FONT + 1, loc="left")
    return fig


def bifurcation_panels(
    results,
    variables=("z", "phi_dot", "r"),
    *,
    labels=None,
    title: str | None = None,
    layout: str | None = None,
    units: dict | None = None,
) -> Figure:
    """The paper's stacked bifurcation figure: one row per variable, (a) axial z (mm),
    (b) torsional φ̇ (rad/s), (c) lateral r (mm) by default; with two results (e.g. reset
    and previous) side by side in two columns sharing each row's y range, or overlaid
    for an up- and a down-sweep (`layout` as in `bifurcation`).

    `results`, `labels`, `layout`, `units` as in `bifurcation`; `variables` any of "z",
    "z_dot", "phi_dot", "r", "r_dot". Returns a `Figure` with len(variables) × columns axes.
    """
    res_list = as_results(results)
    variables = [variables] if isinstance(variables, str) else list(variables)
    if not variables:
        raise ValueError("`variables` must name at least one of " + ", ".join(_PEAK_INFO) + ".")
    for v in variables:
        _check_variable(v)
    dim = _common_dim(res_list)
    layout = _check_layout(layout, res_list)
    labels = _check_labels(labels, res_list)
    xscale, _ = coord_scale(dim, units)
    groups = _entries(res_list, labels, layout)
    ncol, nrow = len(groups), len(variables)

    fig = Figure(figsize=(5.2 * ncol + 1.4, 2.75 * nrow + 1.6), layout="constrained")
    axs = fig.subplots(nrow, ncol, sharex=True, squeeze=False)
    xlabel = coord_label(dim, units)
    entries = []
    for i, v in enumerate(variables):
        row = list(axs[i])
        entries += _bifurcation_axes(list(zip(row, groups)), v, xlabel if i == nrow - 1 else "", xscale,
                                     show_ylabel=lambda a, first=row[0]: a is first)
        for j, a in enumerate(row):
            if j:
                a.tick_params(labelleft=False)
            name = f"({chr(ord('a') + i)}) {_PEAK_INFO[v][3]}"
            col = f", {groups[j][0][1]}" if layout == "side" and ncol > 1 else ""
            a.set_title(name + col, fontsize=FONT + 1, loc="left")
    head = title if title is not None else sweep_title(
        res_list[0], "Bifurcation diagrams", with_mode=ncol == 1 and layout == "side")
    _figure_legend(fig, entries, _peaks_title(res_list, variables))
    fig.suptitle(wrap_title(head, title_width(fig, FONT + 2)), fontsize=FONT + 2)
    return fig

