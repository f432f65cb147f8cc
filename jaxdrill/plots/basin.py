"""Maps of basin stability (probability of a regime after random kicks, `jd.basin_stability`)
and of the whirl threshold (smallest lateral kick that ends in whirl, `jd.whirl_threshold`)
over a grid of operating points: `basin_map` (a 1-D grid: a curve with error bars) and
`threshold_map`.

Swept coordinates are drawn in user units as in `style.coord_scale` (rpm in rev/min, W_ob
in kN); probabilities from 0 to 1, lateral velocity kicks in m/s.
"""

from __future__ import annotations

import types

import numpy as np
from matplotlib.figure import Figure

from ..sweeps.basin import BasinResult, WhirlThreshold
from .maps import _Grid2D
from .style import FONT, coord_label, coord_scale

__all__ = ["basin_map", "threshold_map"]


def _title(basin: BasinResult, regime: str) -> str:
    c = basin.config
    what = f"kicked {c['start']} starts" if not c.get("uncertainty") else basin.what()
    return f"P({regime}) over n = {c['n']} {what}"


def _axes(ax):
    if ax is None:
        fig = Figure(figsize=(5.6, 4.4), layout="constrained")
        return fig, fig.add_subplot()
    return ax.figure, ax


def basin_map(basin: BasinResult, regime: str = "whirl", *, ax=None, units: dict | None = None) -> Figure:
    """The probability P(regime) (0 to 1) over the grid of a basin-stability run.

    A 2-D grid: cells coloured by P(regime) over the grid's two axes, each annotated with
    its Wilson 95 % half-width where the grid has at most 64 points. A 1-D grid: P(regime)
    against the swept field with its Wilson 95 % interval as error bars.

    **Arguments**

    - `basin`: a `BasinResult` (`jd.basin_stability`).
    - `regime`: "bit_bounce", "stick_slip", "whirl" (default), "backward_whirl" or "normal".
    - `ax`: draw on this axes instead of a new figure.
    - `units`: unit of a swept field, e.g. `{"d_well": "in"}` (default rpm in rev/min, wob
      in kN, lengths in m).

    Returns the `matplotlib.figure.Figure`.
    """
    if not isinstance(basin, BasinResult):
        raise TypeError(f"`basin` must be a jaxdrill.sweeps.BasinResult, got {type(basin).__name__}.")
    prob = basin.probability(regime)
    c = basin.config
    if len(basin.dims) == 1:
        return _probability_line(basin, regime, prob, c, ax, units)
    g = _Grid2D(types.SimpleNamespace(dims=basin.dims, coords=basin.coords), None, None, units)
    fig, ax = _axes(ax)
    m = ax.pcolormesh(g.xe, g.ye, g.image(prob), cmap="magma", vmin=0.0, vmax=1.0)
    g.axes(ax)
    ax.set_title(_title(basin, regime), fontsize=FONT)
    fig.colorbar(m, ax=ax, label=f"probability of {regime.replace('_', ' ')}")
    if prob.size <= 64:
        lo, hi = basin.interval(regime)
        img, w = g.image(prob), g.image(0.5 * (hi - lo))
        for iy, yv in enumerate(g.cy):
            for ix, xv in enumerate(g.cx):
                if np.isfinite(img[iy, ix]):
                    ax.text(xv, yv, f"{img[iy, ix]:.2f}\n±{w[iy, ix]:.2f}", ha="center", va="center",
                            fontsize=FONT - 2, color="w" if img[iy, ix] < 0.6 else "k")
    return fig


def _probability_line(basin, regime, prob, c, ax, units):
    (d,) = basin.dims
    scale, _ = coord_scale(d, units)
    x = np.asarray(basin.coords[d], float) * scale
    lo, hi = basin.interval(regime)
    fig, ax = _axes(ax)
    ax.errorbar(x, prob, yerr=[prob - lo, hi - prob], fmt="o-", capsize=3, label="P ± Wilson 95 %")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel(coord_label(d, units), fontsize=FONT)
    ax.set_ylabel(f"probability of {regime.replace('_', ' ')}", fontsize=FONT)
    ax.set_title(_title(basin, regime), fontsize=FONT)
    ax.legend(fontsize=FONT - 1)
    return fig


def threshold_map(th: WhirlThreshold, *, ax=None, units: dict | None = None) -> Figure:
    """Two panels over a 2-D grid: the measured whirl threshold (bracket midpoint, m/s;
    grey where no whirl up to `v_max`) and its ratio to the linear estimate ω_n (c_w − e_o)
    (0 to 2; grey where not finite).

    **Arguments**

    - `th`: a `WhirlThreshold` (`jd.whirl_threshold`) over a 2-D grid.
    - `ax`: two axes to draw into instead of a new figure (their figure is returned).
    - `units`: as in `basin_map`.

    Returns the `matplotlib.figure.Figure`. Raises `TypeError` if `th` is not a
    `WhirlThreshold`.
    """
    if not isinstance(th, WhirlThreshold):
        raise TypeError(f"`th` must be a jaxdrill.sweeps.WhirlThreshold, got {type(th).__name__}.")
    dims = tuple(th.coords)
    g = _Grid2D(types.SimpleNamespace(dims=dims, coords=th.coords), None, None, units)
    if ax is None:
        fig = Figure(figsize=(10.5, 4.2), layout="constrained")
        axs = fig.subplots(1, 2)
    else:
        fig, axs = ax[0].figure, ax
    est = th.estimate
    m0 = axs[0].pcolormesh(g.xe, g.ye, g.image(est), cmap="viridis")
    axs[0].set_facecolor("0.8")
    g.axes(axs[0])
    axs[0].set_title(f"whirl threshold, {th.start} start + radial kick (m/s)", fontsize=FONT)
    fig.colorbar(m0, ax=axs[0], label="lateral velocity kick (m/s)")
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = est / th.linear
    m1 = axs[1].pcolormesh(g.xe, g.ye, g.image(ratio), cmap="coolwarm", vmin=0.0, vmax=2.0)
    axs[1].set_facecolor("0.8")
    g.axes(axs[1])
    axs[1].set_title("measured / linear estimate ω_n (c_w − e_o)", fontsize=FONT)
    fig.colorbar(m1, ax=axs[1], label="ratio")
    return fig
