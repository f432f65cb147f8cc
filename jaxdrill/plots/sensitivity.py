"""Ranked bar charts of parameter sensitivities (`jd.sensitivities` -> `Sensitivities`): one
panel per measure, the fields ordered by their scaled sensitivity f · ∂m/∂f (dimensionless:
the change of the measure for a 100 % change of the field, to first order), largest at the
top, positive red and negative blue.

A measure whose value and every scaled sensitivity lie below the result's noise floor
(`Sensitivities.negligible`) gets a panel that says so instead of bars: round-off ranked
as if it were signal would mislead.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..analysis.sensitivity import MEASURES, Sensitivities

__all__ = ["sensitivity_bars"]


def _check_measures(measures) -> tuple:
    measures = tuple(measures)
    bad = [m for m in measures if m not in MEASURES]
    if bad or not measures:
        raise ValueError(f"`measures` must be names among {MEASURES}, got {list(measures)}.")
    return measures


def _bar_axes(ax, n: int, top: int):
    """A new figure with `n` panels side by side (height for `top` bars), or the given axes."""
    if ax is None:
        fig = Figure(figsize=(4.2 * n, 0.32 * top + 1.4), layout="constrained")
        return fig, fig.subplots(1, n, squeeze=False)[0]
    axes = np.atleast_1d(ax)
    return axes[0].figure, axes


def _negligible_panel(a, s: Sensitivities, m: str):
    a.text(0.5, 0.5, f"negligible:\n|{m}| and every |f·∂m/∂f|\nbelow {s.floor:g}", ha="center",
           va="center", transform=a.transAxes)
    a.set_title(f"{m} = {s.values[m]:.3g}")
    a.set_xticks([])
    a.set_yticks([])


def _ranked_bars(a, s: Sensitivities, m: str, top: int):
    """The `top` largest |f·∂m/∂f| of measure `m` as horizontal bars, the largest on top."""
    rows = s.ranked(m)[:top][::-1]
    names = [f for f, _ in rows]
    vals = np.array([v for _, v in rows])
    a.barh(names, vals, color=np.where(vals >= 0, "tab:red", "tab:blue"))
    a.axvline(0.0, color="k", lw=0.6)
    a.set_title(f"{m} = {s.values[m]:.3g}")
    a.set_xlabel(f"f · ∂measure/∂f (noise floor {s.floor:g})")


def sensitivity_bars(s: Sensitivities, measures=MEASURES, top: int = 12, *, ax=None) -> Figure:
    """Ranked horizontal bar charts of the scaled sensitivities f · ∂m/∂f (dimensionless),
    one panel per measure, titled with the measure's value; a negligible measure (below
    `s.floor`) gets a panel that says so instead of bars.

    **Arguments**

    - `s`: a `Sensitivities` (`jd.sensitivities`).
    - `measures`: names among "bounce", "stick_slip", "whirl" (default all three, in that
      order); `ValueError` otherwise.
    - `top`: the number of fields drawn per panel, largest |f·∂m/∂f| first (default 12).
    - `ax`: one axes per measure to draw into instead of a new figure (their figure is
      returned).

    Returns a `matplotlib.figure.Figure` built directly: nothing is registered in pyplot's
    global state.
    """
    if not isinstance(s, Sensitivities):
        raise TypeError(f"`s` must be a jaxdrill.analysis.Sensitivities, got {type(s).__name__}.")
    measures = _check_measures(measures)
    fig, axes = _bar_axes(ax, len(measures), top)
    for a, m in zip(axes, measures):
        if s.negligible(m):
            _negligible_panel(a, s, m)
        else:
            _ranked_bars(a, s, m, top)
    return fig
