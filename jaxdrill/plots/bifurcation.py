"""Bifurcation diagrams of a 1-D sweep (Figs. 5-11): the local maxima (peaks) and minima
(troughs) of a state variable after the transient against the swept parameter, with the
critical vibrations of every point marked along the axis, one row each.

Both envelopes are drawn by default: the critical levels (z = −s_o, the paper's bit-bounce
flag; φ̇ = 0 for stick) are reached by the troughs, so a point marked sticking, or bouncing
by the paper's flag, shows it in its panel. The bit-bounce marker is the classifier's flag,
the bit off the rock (p_b ≤ 0) somewhere in the window: its troughs lie below +s_o, not
necessarily below −s_o. `extrema="max"` gives the paper's maxima-only form.

The data flow: check the results (1-D, one common swept field) and the layout (side by
side or an up- and a down-sweep overlaid), draw the extrema and the variable's critical
levels on each axes, give every axes of a row the same y range with bands for the marker
rows below (and above, when overlaid) the data, draw the marks (`bifurcation_marks`),
then one legend; `bifurcation_panels` may add rows of a metric (`curves`).

Units: z, r in mm, ż, ṙ in mm/s, φ̇ in rad/s; swept coordinates as in `style.coord_scale`.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from ..model import DrillString, derive, rpm_to_rad_s
from ..sweeps.result import SweepResult
from . import curves
from .bifurcation_marks import draw_marks, figure_legend, mark_handles, marker_rows, set_bands, unique
from .style import (
    CRITICAL, CURVE, FONT, REFERENCE, TABLE, as_results, coord_label, coord_scale, fixed_param, hline,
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

EXTREMA = ("both", "max", "min")  # what the `extrema` option draws: both envelopes, peaks, troughs
_KINDS = {"both": ("peaks", "troughs"), "max": ("peaks",), "min": ("troughs",)}
_OVERLAY_COLORS = (CURVE, "#27ae60")  # first (e.g. up-sweep), second (down-sweep)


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


def _check_extrema(extrema) -> tuple:
    if not isinstance(extrema, str) or extrema not in _KINDS:
        raise ValueError(f"`extrema` must be one of {list(EXTREMA)}, got {extrema!r}.")
    return _KINDS[extrema]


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


def extremum_points(res: SweepResult, variable: str, xscale: float, kind: str = "peaks"):
    """(x, y) of every stored maximum (`kind="peaks"`) or minimum ("troughs") of
    `variable`, in plot units, NaN padding dropped: the arrays a bifurcation diagram draws."""
    scale = _PEAK_INFO[variable][0]
    c = np.asarray(res.coords[res.dims[0]], float) * xscale
    ex = np.asarray(getattr(res, kind)[variable], float) * scale
    x = np.repeat(c, ex.shape[-1])
    y = ex.reshape(-1)
    keep = np.isfinite(y)
    return x[keep], y[keep]


def _truncated(res: SweepResult, variable: str, kind: str) -> bool:
    counts = np.asarray(getattr(res, kind[:-1] + "_counts").get(variable, 0))
    return bool(np.any(counts > np.asarray(getattr(res, kind)[variable]).shape[-1]))


def _level(ax, x, values, color, ls, label):
    """One critical level over the swept axis `x` (plot units): a horizontal line where it
    is the same at every point, else a curve through the points in increasing x."""
    if values is None:
        return
    v = np.asarray(values, float)
    if np.ptp(v) <= 1e-12 * max(abs(float(v[0])), 1.0):
        hline(ax, float(v[0]), color, ls, label)
    else:
        order = np.argsort(x)
        ax.plot(x[order], v[order], color=color, ls=ls, lw=1.1, label=label, zorder=3)


def _reference_lines(ax, res: SweepResult, variable: str, xscale: float, peak_max: float):
    """Critical levels of the variable, as a line over the swept axis if it varies."""
    dim = res.dims[0]
    x = np.asarray(res.coords[dim], float) * xscale
    if variable == "z":
        s_o = _along(res, "s_o")
        _level(ax, x, np.zeros(len(x)), REFERENCE, ":", None)
        if s_o is not None:
            _level(ax, x, -1e3 * s_o, CRITICAL, "--", "z = −s_o (paper's bit-bounce flag)")
    elif variable == "phi_dot":
        _level(ax, x, np.zeros(len(x)), CRITICAL, "--", "φ̇ = 0 (stick)")
        rpm = _along(res, "rpm")
        if rpm is not None:
            _level(ax, x, rpm_to_rad_s(rpm), TABLE, "-.", "φ̇ = Ω")
    elif variable == "r":
        dw, dc = _along(res, "d_well"), _along(res, "d_co_out")
        if dw is not None and dc is not None:
            # the derived clearance of the drill strings along the axis (it varies with d_well)
            c_w = 1e3 * np.asarray(derive(DrillString(d_well=dw, d_co_out=dc)).c_w)
            if math.isfinite(peak_max) and wall_visible(peak_max, float(np.min(c_w))):
                _level(ax, x, c_w, CRITICAL, "--", "r = c_w (wall)")
            else:  # named in the legend only: drawing it would flatten the data
                wall = f"{float(np.min(c_w)):.1f}" if np.ptp(c_w) < 1e-9 else \
                    f"{float(np.min(c_w)):.1f}..{float(np.max(c_w)):.1f}"
                ax.plot([], [], color=CRITICAL, ls="--", lw=1.1, label=f"wall r = c_w = {wall} mm (off scale)")
    else:  # velocities
        _level(ax, x, np.zeros(len(x)), REFERENCE, ":", None)


def _extrema_label(label, band, overlay, kind, kinds) -> str:
    if overlay:
        name = f"{label} {kind}" if len(kinds) > 1 else label
        return f"{name}, markers {'below' if band == 'bottom' else 'above'}" if kind == kinds[0] else name
    return kind


def _extrema_title(res_list, variables, kinds) -> str:
    """Legend title: what the dots and rings are, and how many extrema per point were
    kept if some point had more."""
    n_pk = min(np.asarray(getattr(r, k)[v]).shape[-1] for r in res_list for v in variables for k in kinds)
    cut = any(_truncated(r, v, k) for r in res_list for v in variables for k in kinds)
    what = {("peaks",): "peaks: local maxima", ("troughs",): "troughs: local minima",
            ("peaks", "troughs"): "peaks (dots) and troughs (rings): local maxima and minima"}[kinds]
    return what + " after the transient" + (f" (first {n_pk} of each per point)" if cut else "")


def _draw_extrema(ax, res, variable, xscale, color, label, band, overlay, kinds):
    """The peaks as filled dots, the troughs as rings of the same colour; returns the
    largest value drawn (-inf if none)."""
    top = -math.inf
    for kind in kinds:
        x, y = extremum_points(res, variable, xscale, kind)
        ms = 1.8 if overlay else 1.5
        face = color if kind == "peaks" else "none"
        ax.plot(x, y, ls="", marker="o", ms=ms if kind == "peaks" else ms + 0.6, mew=0 if kind == "peaks" else 0.5,
                mfc=face, mec=color, color=color, alpha=0.75 if overlay else 1.0, zorder=2,
                label=_extrema_label(label, band, overlay, kind, kinds))
        if y.size:
            top = max(top, float(np.max(y)))
    return top


def _bifurcation_axes(axs_entries, variable, xlabel, xscale, kinds, show_ylabel=None):
    """Draw one row of bifurcation axes sharing a y range; returns the legend entries
    (handle, label) of the row, in drawing order.

    `axs_entries`: list of (ax, [(res, label, colour, band)]) where band is "bottom" or
    "top" (where the entry's critical-vibration markers go); `kinds`: "peaks" and/or
    "troughs".
    """
    scale, unit, what, _ = _PEAK_INFO[variable]
    lims = []
    for ax, entries in axs_entries:
        overlay = len(entries) > 1
        top = -math.inf
        for res, label, color, band in entries:
            top = max(top, _draw_extrema(ax, res, variable, xscale, color, label, band, overlay, kinds))
        _reference_lines(ax, entries[0][0], variable, xscale, top)
        ax.relim()
        ax.autoscale_view()
        lims.append(ax.get_ylim())
    lim = (min(l[0] for l in lims), max(l[1] for l in lims))
    drawn = set()
    for ax, entries in axs_entries:
        res_list = [e[0] for e in entries]
        n_rows = marker_rows(res_list)
        bands = {e[3] for e in entries}
        bottom, top = set_bands(ax, lim, n_rows if "bottom" in bands else 0, n_rows if "top" in bands else 0)
        for res, _, _, band in entries:
            drawn |= draw_marks(ax, res, xscale, bottom if band == "bottom" else top)
        _set_xlim(ax, res_list, xscale)
        style_axes(ax)
        ax.set_xlabel(xlabel, fontsize=FONT)
        if show_ylabel is None or show_ylabel(ax):
            name = {("peaks",): "peaks", ("troughs",): "troughs", ("peaks", "troughs"): "extrema"}[kinds]
            ax.set_ylabel(f"{name} of {what} ({unit})", fontsize=FONT)
    entries = []
    for ax, _ in axs_entries:
        entries += zip(*ax.get_legend_handles_labels())
    return entries + [(h, h.get_label()) for h in mark_handles(drawn)]


def _set_xlim(ax, res_list, xscale):
    xs = np.concatenate([np.asarray(r.coords[r.dims[0]], float) for r in res_list]) * xscale
    pad = 0.02 * (xs.max() - xs.min()) if xs.max() > xs.min() else max(abs(xs.max()) * 0.05, 0.5)
    ax.set_xlim(xs.min() - pad, xs.max() + pad)


def _entries(res_list, labels, layout):
    if layout == "overlay":
        return [[(r, lab, _OVERLAY_COLORS[i], ("bottom", "top")[i]) for i, (r, lab) in enumerate(zip(res_list, labels))]]
    return [[(r, lab, CURVE, "bottom")] for r, lab in zip(res_list, labels)]


def _common_dim(res_list) -> str:
    dims = {_check_1d(r, i) for i, r in enumerate(res_list)}
    if len(dims) != 1:
        raise ValueError(f"all results must sweep the same field, got {sorted(dims)}.")
    return dims.pop()


def _check_sweeps(res_list, extrema, layout, labels, units):
    """The checks both figures share, in order; returns the drawn extrema kinds, the
    swept field, the layout, the swept field's plot scale and the axes groups."""
    kinds = _check_extrema(extrema)
    dim = _common_dim(res_list)
    layout = _check_layout(layout, res_list)
    labels = _check_labels(labels, res_list)
    xscale, _ = coord_scale(dim, units)
    return kinds, dim, layout, xscale, _entries(res_list, labels, layout)


def _diagram_axes(ax, n: int, layout: str):
    """A new figure with `n` axes side by side sharing y, or the given axes (one per group);
    returns (figure, axes, whether the figure is new)."""
    if ax is None:
        fig = Figure(figsize=(5.2 * n + 1.4, 5.0), layout="constrained")
        return fig, np.atleast_1d(fig.subplots(1, n, sharey=True, squeeze=False)[0]), True
    axs = np.atleast_1d(np.asarray(ax, dtype=object))
    if len(axs) != n:
        raise ValueError(f"`ax` must hold {n} axes for layout {layout!r}, got {len(axs)}.")
    return axs[0].figure, axs, False


def _given_axes_legend(axs, entries, legend_title, title):
    """On axes the caller gave: the legend in the last one, `title` (if any) on the first."""
    handles, labs = unique(entries)
    axs[-1].legend(handles, labs, fontsize=FONT - 1.5, framealpha=0.9, loc="best",
                   title=legend_title, title_fontsize=FONT - 1.5)
    if title is not None:
        axs[0].set_title(title, fontsize=FONT + 1, loc="left")


def _figure_title(fig, res_list, title, what, with_mode):
    head = title if title is not None else sweep_title(res_list[0], what, with_mode=with_mode)
    fig.suptitle(wrap_title(head, title_width(fig, FONT + 2)), fontsize=FONT + 2)


def bifurcation(
    results,
    variable: str = "z",
    *,
    labels=None,
    ax=None,
    title: str | None = None,
    layout: str | None = None,
    units: dict | None = None,
    extrema: str = "both",
) -> Figure:
    """Bifurcation diagram (Figs. 5-11): the local maxima (peaks, small dots) and minima
    (troughs, small rings) of `variable` after the transient against the swept parameter,
    the min/max envelopes of every point; `extrema="max"` draws the peaks only, as the
    paper does.

    The critical vibrations of each point are marked along the horizontal axis, one row
    each: bit-bounce (▼, the bit off the rock somewhere in the window: metric
    `off_rock_fraction` > 0), stick-slip (■), whirl (○ forward, ● backward) and failed
    points (×, only if any). The critical level of the variable is drawn: z = −s_o (the
    paper's bit-bounce flag, metric `z_below_so`), φ̇ = 0 and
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
    - `extrema`: "both" (default: peaks and troughs), "max" (peaks only, the paper's
      form) or "min" (troughs only). Results saved before troughs were recorded have none
      to draw (NaN troughs).

    Returns the `matplotlib.figure.Figure`.
    """
    res_list = as_results(results)
    _check_variable(variable)
    kinds, dim, layout, xscale, groups = _check_sweeps(res_list, extrema, layout, labels, units)
    fig, axs, own = _diagram_axes(ax, len(groups), layout)
    pairs = list(zip(axs, groups))
    entries = _bifurcation_axes(pairs, variable, coord_label(dim, units), xscale, kinds,
                                show_ylabel=lambda a: a is axs[0])
    legend_title = _extrema_title(res_list, [variable], kinds)
    if layout == "side" and len(groups) > 1:
        for a, g in pairs:
            a.set_title(g[0][1], fontsize=FONT + 1, loc="left")
    if not own:
        _given_axes_legend(axs, entries, legend_title, title)
        return fig
    figure_legend(fig, entries, legend_title)
    _figure_title(fig, res_list, title, f"Bifurcation diagram, {_PEAK_INFO[variable][3]}",
                  len(groups) == 1 and layout == "side")
    return fig


def _check_rows(variables, metrics) -> tuple[list, list]:
    """The rows of `bifurcation_panels`: variables known to `_PEAK_INFO` (at least one),
    metrics known to `curves`."""
    variables = [variables] if isinstance(variables, str) else list(variables)
    metrics = [metrics] if isinstance(metrics, str) else list(metrics)
    if not variables:
        raise ValueError("`variables` must name at least one of " + ", ".join(_PEAK_INFO) + ".")
    for v in variables:
        _check_variable(v)
    for m in metrics:
        curves.metric_title(m)  # unknown names: ValueError
    return variables, metrics


def _letter(i: int) -> str:
    return chr(ord("a") + i)


def _variable_rows(axs, variables, groups, layout, xlabel, xscale, kinds) -> list:
    """One row of bifurcation axes per variable, titled (letter, panel name, and the
    result's label when side by side); returns the legend entries of every row."""
    nrow, ncol = axs.shape
    entries = []
    for i, v in enumerate(variables):
        row = list(axs[i])
        entries += _bifurcation_axes(list(zip(row, groups)), v, xlabel if i == nrow - 1 else "", xscale, kinds,
                                     show_ylabel=lambda a, first=row[0]: a is first)
        for j, a in enumerate(row):
            if j:
                a.tick_params(labelleft=False)
            col = f", {groups[j][0][1]}" if layout == "side" and ncol > 1 else ""
            a.set_title(f"({_letter(i)}) {_PEAK_INFO[v][3]}" + col, fontsize=FONT + 1, loc="left")
    return entries


def _metric_rows(axs, metrics, first: int, groups, xlabel, xscale):
    """One row of metric curves per metric, from row `first` down, each row sharing a y
    range (the results' labels stay out of the legend: the diagrams name them)."""
    nrow = axs.shape[0]
    for i, m in enumerate(metrics, start=first):
        row = list(axs[i])
        for j, (a, g) in enumerate(zip(row, groups)):
            curves.metric_axes(a, [(res, "_" + lab, color) for res, lab, color, _ in g], m, xscale,
                               xlabel if i == nrow - 1 else "", show_ylabel=j == 0)
            _set_xlim(a, [e[0] for e in g], xscale)
            if j:
                a.tick_params(labelleft=False)
            a.set_title(f"({_letter(i)}) {curves.metric_title(m)}", fontsize=FONT + 1, loc="left")
        lo, hi = min(a.get_ylim()[0] for a in row), max(a.get_ylim()[1] for a in row)
        for a in row:
            a.set_ylim(lo, hi)


def bifurcation_panels(
    results,
    variables=("z", "phi_dot", "r"),
    *,
    labels=None,
    title: str | None = None,
    layout: str | None = None,
    units: dict | None = None,
    extrema: str = "both",
    metrics=(),
) -> Figure:
    """The paper's stacked bifurcation figure: one row per variable, (a) axial z (mm),
    (b) torsional φ̇ (rad/s), (c) lateral r (mm) by default; with two results (e.g. reset
    and previous) side by side in two columns sharing each row's y range, or overlaid
    for an up- and a down-sweep (`layout` as in `bifurcation`).

    `results`, `labels`, `layout`, `units`, `extrema` as in `bifurcation`; `variables`
    any of "z", "z_dot", "phi_dot", "r", "r_dot". `metrics`: names of
    `jaxdrill.analysis.METRIC_INFO` drawn as curves in rows below the diagrams, e.g.
    `("stick_slip_severity",)` for the stick-slip severity against the rotary speed
    (`curves.sweep_metric`). Returns a `Figure` with (len(variables) + len(metrics)) ×
    columns axes.
    """
    res_list = as_results(results)
    variables, metrics = _check_rows(variables, metrics)
    kinds, dim, layout, xscale, groups = _check_sweeps(res_list, extrema, layout, labels, units)
    ncol, nrow = len(groups), len(variables) + len(metrics)

    heights = [1.0] * len(variables) + [0.7] * len(metrics)
    fig = Figure(figsize=(5.2 * ncol + 1.4, 2.75 * sum(heights) + 1.6), layout="constrained")
    axs = fig.subplots(nrow, ncol, sharex=True, squeeze=False, gridspec_kw={"height_ratios": heights})
    xlabel = coord_label(dim, units)
    entries = _variable_rows(axs, variables, groups, layout, xlabel, xscale, kinds)
    _metric_rows(axs, metrics, len(variables), groups, xlabel, xscale)
    figure_legend(fig, entries, _extrema_title(res_list, variables, kinds))
    _figure_title(fig, res_list, title, "Bifurcation diagrams", ncol == 1 and layout == "side")
    return fig
