"""Figures of uncertainty: Sobol' indices as bars (`sobol_bars`), first-order and total
per uncertain field with their 95 % bootstrap intervals, ranked by the total index; the
nominal regime map beside the probabilities of bit-bounce and stick-slip under an
uncertainty, with the nominal and the robust safe regions outlined (`uncertainty_maps`).

Swept coordinates in user units as in `style.coord_scale` (rpm in rev/min, W_ob in kN);
probabilities from 0 to 1."""

from __future__ import annotations

import textwrap
import types

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..analysis.sobol import SobolIndices
from ..model.params import FIELD_INFO
from ..sweeps.basin import BasinResult, safe_region
from ..sweeps.result import SweepResult
from .basin import basin_map
from .maps import _Grid2D, regime_map
from .style import FONT, style_axes, title_width, wrap_title

__all__ = ["sobol_bars", "uncertainty_maps"]


def sobol_bars(indices: SobolIndices, *, output: int = 0, title: str | None = None, ax=None) -> Figure:
    """First-order (light) and total (dark) Sobol' indices (0 to 1) of each uncertain field,
    ranked by the total index, with 95 % bootstrap intervals; `output`: which output row
    (default 0); `ax`: draw on this axes instead of a new figure. Returns the `Figure`.
    Raises `TypeError` if `indices` is not a `SobolIndices` (`jd.sobol_indices`)."""
    if not isinstance(indices, SobolIndices):
        raise TypeError(f"`indices` must be a SobolIndices, got {type(indices).__name__}.")
    order = np.argsort(-indices.total[output], kind="stable")
    names = [indices.names[i] for i in order]
    labels = [n + ("\n" + textwrap.fill(FIELD_INFO[n].description, 18) if n in FIELD_INFO else "") for n in names]
    x = np.arange(len(names))
    fig = Figure(figsize=(max(5.0, 1.3 * len(names) + 2.0), 4.0), layout="constrained") if ax is None else ax.figure
    ax = fig.subplots() if ax is None else ax
    for k, (what, ci, shift, color) in enumerate((("first", indices.first_ci, -0.18, "#9ecae1"),
                                                   ("total", indices.total_ci, 0.18, "#08519c"))):
        v = getattr(indices, what)[output][order]
        lo, hi = ci[0][output][order], ci[1][output][order]
        err = np.vstack([np.maximum(v - lo, 0), np.maximum(hi - v, 0)])
        ax.bar(x + shift, v, width=0.36, color=color, yerr=err, capsize=3, label=f"{what}-order" if k == 0 else "total")
    ax.set_xticks(x, labels, fontsize=FONT - 1)
    ax.set_ylabel("Sobol' index", fontsize=FONT)
    ax.axhline(0.0, color="#424242", lw=0.8)
    ax.legend(fontsize=FONT - 1)
    style_axes(ax)
    what = indices.output or "the output"
    ax.set_title(title or f"Sobol' indices of {what} (n = {indices.n}, {indices.n_evaluations} runs; 95 % intervals)",
                 fontsize=FONT)
    return fig


def _distribution_text(d: dict) -> str:
    """A distribution of `Uncertainty.to_dict()` in words: U(lo, hi), lognormal(σ, median),
    else name(args, keywords)."""
    name, args, kw = d["distribution"], list(d["args"]), dict(d["kwds"])
    if name == "uniform":
        loc, scale = (args + [kw.get("loc", 0.0), kw.get("scale", 1.0)][len(args):])[:2]
        return f"U({loc:.4g}, {loc + scale:.4g})"
    if name == "lognorm" and len(args) == 1 and set(kw) <= {"scale"}:
        return f"lognormal(σ = {args[0]:.3g}, median {kw.get('scale', 1.0):.4g})"
    parts = [f"{a:.4g}" for a in args] + [f"{k}={v:.4g}" for k, v in kw.items()]
    return f"{name}({', '.join(parts)})"


def _uncertainty_text(config: dict) -> str:
    """One line saying what a basin-stability run drew: the uncertain fields with their
    distributions (model units), the sampler, n, seed, start and the kicks."""
    u = config.get("uncertainty")
    drawn = "; ".join(f"{k} ~ {_distribution_text(d)}" for k, d in u["fields"].items()) if u else "no uncertain fields"
    kicks = "no kicks" if config.get("perturbation") is None else "kicked starts"
    how = f" ({u['sampler']}{', correlated' if u.get('correlation') else ''})" if u else ""
    return (f"{drawn}{how}; n = {config['n']} samples per cell (seed {config['seed']}), "
            f"from the {config['start']} start, {kicks}")


def _outline(ax, g: _Grid2D, mask, **line) -> None:
    """The boundary of the cells where `mask` ((ny, nx), as `g.image`) holds: every cell side
    that borders a cell outside the mask or the grid's edge."""
    m = np.pad(np.asarray(mask, bool), 1)
    segs = []
    for j, i in zip(*np.nonzero(m[1:-1, 1:-1])):
        x0, x1, y0, y1 = g.xe[i], g.xe[i + 1], g.ye[j], g.ye[j + 1]
        if not m[j, i + 1]:
            segs.append([(x0, y0), (x1, y0)])
        if not m[j + 2, i + 1]:
            segs.append([(x0, y1), (x1, y1)])
        if not m[j + 1, i]:
            segs.append([(x0, y0), (x0, y1)])
        if not m[j + 1, i + 2]:
            segs.append([(x1, y0), (x1, y1)])
    if segs:
        ax.add_collection(LineCollection(segs, zorder=5, capstyle="projecting", clip_on=False, **line))


def uncertainty_maps(nominal: SweepResult, basin: BasinResult, *, level: float = 0.9,
                     units: dict | None = None) -> Figure:
    """Three panels over one 2-D grid: (a) the nominal regime map, (b) P(bit_bounce) and
    (c) P(stick_slip) under the uncertainty of `basin` (0 to 1), with two outlines on (b)
    and (c): the cells that are nominally safe (solid cyan: no bit-bounce, stick-slip or
    whirl at the nominal parameters) and those with P(normal) >= `level` (dashed white). The
    title states the uncertain fields and their distributions, n and the start.

    **Arguments**

    - `nominal`: the `SweepResult` at the nominal parameters (`jd.sweep`).
    - `basin`: a `BasinResult` on the same grid (`jd.basin_stability(..., uncertainty=u)`).
    - `level`: the probability of "normal" the robust outline asks for, in (0, 1).
    - `units`: as in `plots.regime_map` (default rpm in rev/min, W_ob in kN).

    Returns the `Figure`; `jd.safe_region(nominal, basin, level)` gives the numbers.
    """
    region = safe_region(nominal, basin, level)  # checks the grids and the level
    g = _Grid2D(types.SimpleNamespace(dims=basin.dims, coords=basin.coords), None, None, units)
    fig = Figure(figsize=(17.5, 5.2), layout="constrained")
    axs = fig.subplots(1, 3, width_ratios=[1.25, 1.0, 1.0])
    regime_map(nominal, ax=axs[0], units=units, title="(a) nominal parameters: regime map")
    nominal_line = dict(colors="#00e5ff", linewidths=2.2, linestyles="solid")
    robust_line = dict(colors="white", linewidths=1.6, linestyles=(0, (4, 2)))
    for ax, regime, letter in ((axs[1], "bit_bounce", "b"), (axs[2], "stick_slip", "c")):
        basin_map(basin, regime, ax=ax, units=units)
        _outline(ax, g, g.image(region.nominal_safe), **nominal_line)
        _outline(ax, g, g.image(region.robust_safe), **robust_line)
        ax.set_title("")  # basin_map's centred title: the figure's title says what was drawn
        ax.set_title(f"({letter}) P({regime.replace('_', '-')}) under the uncertainty", fontsize=FONT, loc="left")
        ax.set_facecolor("0.8")
    handles = [Line2D([], [], color="#00e5ff", lw=2.2, label=f"nominally safe ({region.n_nominal_safe} cells)"),
               Line2D([], [], color="white", lw=1.6, ls=(0, (4, 2)),
                      label=f"P(normal) ≥ {level:g} ({region.n_robust_safe} cells)")]
    fig.legend(handles=handles, title="outlines on (b) and (c)", fontsize=FONT - 1, title_fontsize=FONT - 1,
               loc="outside lower right", ncols=2, facecolor="0.45", labelcolor="white", framealpha=1.0)
    head = (f"Nominal map and probabilities under uncertainty: {_uncertainty_text(basin.config)}; "
            f"{region.n_stays_safe} of {region.n_nominal_safe} nominally safe cells keep P(normal) ≥ {level:g}")
    fig.suptitle(wrap_title(head, title_width(fig, FONT + 1)), fontsize=FONT + 1)
    return fig
