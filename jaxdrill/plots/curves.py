"""A per-point metric of 1-D sweeps against the swept field, e.g. the stick-slip severity
against the rotary speed (the curve drillers read next to the bifurcation diagrams):
`sweep_metric` draws one, and `bifurcation_panels(..., metrics=...)` adds such rows under
its diagrams.

The values drawn are the sweep's own `metrics[name]` (`jaxdrill.classify`), in the
display units of the severity maps (fractions and the severity in %, ROP in m/h, MSE in
MPa); failed points leave a gap.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .maps import _metric_display, _short_metric
from .style import CURVE, FONT, as_results, coord_label, coord_scale, style_axes, sweep_label, sweep_title

_COLORS = (CURVE, "#27ae60", "#2471a3", "#e67e22")  # one per result (the overlay colours first)


def metric_points(res, metric: str, xscale: float):
    """(x, y) of `metric` at every point of the 1-D sweep `res`, in plot units, sorted by
    x; NaN (failed points) kept, so the line has a gap there."""
    scale = _metric_display(metric)[0]
    x = np.asarray(res.coords[res.dims[0]], float) * xscale
    y = np.asarray(res.metrics[metric], float) * scale
    order = np.argsort(x, kind="stable")
    return x[order], y[order]


def metric_axes(ax, entries, metric: str, xscale: float, xlabel: str, show_ylabel=True):
    """Draw `metric` of every (result, label, colour) in `entries` on `ax`."""
    _metric_display(metric)  # unknown names: ValueError
    unit = _metric_display(metric)[1]
    for res, label, color in entries:
        x, y = metric_points(res, metric, xscale)
        ax.plot(x, y, color=color, lw=1.0, marker="o", ms=2.2, mew=0, label=label, zorder=2)
    style_axes(ax)
    ax.set_xlabel(xlabel, fontsize=FONT)
    if show_ylabel:
        ax.set_ylabel(f"{_short_metric(metric)} ({unit})", fontsize=FONT)
    if metric == "stick_slip_severity":
        ax.set_ylim(bottom=0.0)


def metric_title(metric: str) -> str:
    return _metric_display(metric)[2]


def sweep_metric(
    results,
    metric: str = "stick_slip_severity",
    *,
    labels=None,
    ax=None,
    title: str | None = None,
    units: dict | None = None,
) -> Figure:
    """A metric of `jaxdrill.classify` against the swept field of 1-D sweeps, one line per
    result: by default the stick-slip severity (max φ̇ − min φ̇)/(2 mean φ̇), in %, against
    the rotary speed of an rpm sweep.

    - `results`: a 1-D `SweepResult` or a list of them over the same field (e.g. an up- and
      a down-sweep); `labels`: one per result (default from each result's mode).
    - `metric`: any name of `jaxdrill.analysis.METRIC_INFO`.
    - `ax`: draw on this axes instead of a new figure; `title`: the figure's (or, with
      `ax`, the axes') title; `units`: unit of the swept field as in `bifurcation`.

    Returns the `matplotlib.figure.Figure`. Raises `ValueError` for more results than
    colours, a result that is not 1-D, results over different fields, or `labels` of
    another length.
    """
    res_list = as_results(results)
    if len(res_list) > len(_COLORS):
        raise ValueError(f"`results` holds at most {len(_COLORS)} sweeps, got {len(res_list)}.")
    dims = set()
    for i, r in enumerate(res_list):
        if len(r.dims) != 1:
            raise ValueError(f"`results[{i}]` sweeps {list(r.dims)}; select one axis first, e.g. "
                             f"`result.select({r.dims[-1]}=0)`.")
        dims.add(r.dims[0])
    if len(dims) != 1:
        raise ValueError(f"all results must sweep the same field, got {sorted(dims)}.")
    dim = dims.pop()
    if labels is None:
        labels = [sweep_label(r) for r in res_list]
    labels = [labels] if isinstance(labels, str) else list(labels)
    if len(labels) != len(res_list):
        raise ValueError(f"`labels` must have one entry per result ({len(res_list)}), got {len(labels)}.")
    xscale, _ = coord_scale(dim, units)
    entries = [(r, str(lab), _COLORS[i]) for i, (r, lab) in enumerate(zip(res_list, labels))]
    own = ax is None
    if own:
        fig = Figure(figsize=(6.4, 3.8), layout="constrained")
        ax = fig.subplots()
    else:
        fig = ax.figure
    metric_axes(ax, entries, metric, xscale, coord_label(dim, units))
    ax.set_title(metric_title(metric), fontsize=FONT, loc="left")
    if len(entries) > 1:
        ax.legend(fontsize=FONT - 1, framealpha=0.9)
    if own:
        fig.suptitle(title if title is not None else sweep_title(res_list[0], metric_title(metric).capitalize(),
                                                                 with_mode=len(entries) == 1),
                     fontsize=FONT + 1)
    elif title is not None:
        ax.set_title(title, fontsize=FONT + 1, loc="left")
    return fig
