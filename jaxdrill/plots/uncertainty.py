"""Figures of uncertainty: Sobol' indices as bars (`sobol_bars`), first-order and total
per uncertain field with their 95 % bootstrap intervals, ranked by the total index."""

from __future__ import annotations

import textwrap

import numpy as np
from matplotlib.figure import Figure

from ..analysis.sobol import SobolIndices
from ..model.params import FIELD_INFO
from .style import FONT, style_axes

__all__ = ["sobol_bars"]


def sobol_bars(indices: SobolIndices, *, output: int = 0, title: str | None = None, ax=None) -> Figure:
    """First-order (light) and total (dark) Sobol' indices of each uncertain field, ranked
    by the total index, with 95 % bootstrap intervals; `output`: which output row."""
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
