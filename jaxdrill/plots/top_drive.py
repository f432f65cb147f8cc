"""Figures of the top drive (docs/model.md section 9): one metric over rpm × W_ob for several
controllers side by side on one colour scale (`controller_maps`), a metric over the gains
k_p × k_i with named tunings marked (`gain_map`: the landscape `tune_top_drive` walks on),
and one operating point's bit speed and motor torque under several controllers
(`controller_histories`).

```python
maps = {name: jd.sweep(p.replace(top_drive=td), {"rpm": rpm, "wob": wob}, t1=300.0, start="rest")
        for name, td in {"prescribed": None, "soft_speed": jd.TopDrive.soft_speed(p)}.items()}
plots.controller_maps(maps).savefig("controllers.png", dpi=150)
```
"""

from __future__ import annotations

import matplotlib
import numpy as np
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from ..analysis.regime import STICK_TOL
from ..solve.results import Trajectory
from ..sweeps.result import SweepResult
from .maps import _Grid2D, _hatch_cells, _metric_display, _metric_image, _short_metric
from .style import FONT, TABLE, style_axes, title_width, wrap_title

__all__ = ["controller_maps", "gain_map", "controller_histories"]

_MARK_STYLE = {"marker": "o", "ms": 8, "mfc": "none", "mew": 1.8, "ls": "none"}
_MARK_COLORS = ("#1f77b4", "#2ca02c", "#d62728", "#9467bd", "#8c564b")


def _check_results(results: dict) -> dict:
    if not isinstance(results, dict) or not results:
        raise ValueError(f"`results` must be a non-empty dict name -> SweepResult, got {results!r}.")
    for name, r in results.items():
        if not isinstance(r, SweepResult):
            raise TypeError(f"`results[{name!r}]` must be a SweepResult, got {type(r).__name__}.")
    return results


def controller_maps(results: dict, metric: str = "stick_slip_severity", *, x: str | None = None,
                    y: str | None = None, title: str | None = None, units: dict | None = None) -> Figure:
    """One heatmap of `metric` (default "stick_slip_severity") per controller (`results`:
    name -> 2-D `SweepResult`, e.g. rpm × W_ob), side by side with one colour scale and one
    colour bar (display units as in `severity_maps`: severity and fractions in %); `x`, `y`,
    `units` as in `regime_map`. Failed points are hatched. Returns the `Figure`."""
    results = _check_results(results)
    grids = {n: _Grid2D(r, x, y, units) for n, r in results.items()}
    images = {n: _metric_image(r, grids[n], metric) for n, r in results.items()}
    finite = np.concatenate([v[np.isfinite(v)] for v in images.values()])
    norm = Normalize(float(finite.min()), float(finite.max())) if finite.size else Normalize(0, 1)
    cmap = matplotlib.colormaps[_metric_display(metric)[3]].with_extremes(bad="#e6e6e6")
    n = len(results)
    fig = Figure(figsize=(3.6 * n + 1.2, 3.9), layout="constrained")
    axs = fig.subplots(1, n, squeeze=False, sharey=True)[0]
    mesh = None
    for k, (ax, (name, res)) in enumerate(zip(axs, results.items())):
        g = grids[name]
        mesh = ax.pcolormesh(g.xe, g.ye, np.ma.masked_invalid(images[name]), cmap=cmap, norm=norm, shading="flat")
        _hatch_cells(ax, g, g.image(res.failed))
        g.axes(ax)
        finite_k = images[name][np.isfinite(images[name])]
        mean = f", mean {np.mean(finite_k):.0f}" if finite_k.size else ""
        ax.set_title(f"({chr(ord('a') + k)}) {name}{mean}", fontsize=FONT, loc="left")
        if k:
            ax.set_ylabel("")
    cb = fig.colorbar(mesh, ax=list(axs), pad=0.02, fraction=0.05)
    cb.set_label(f"{_short_metric(metric)} ({_metric_display(metric)[1]})", fontsize=FONT - 0.5)
    cb.ax.tick_params(labelsize=FONT - 1)
    head = title if title is not None else f"{_metric_display(metric)[2]} under each top-drive controller"
    fig.suptitle(wrap_title(head, title_width(fig, FONT + 2)), fontsize=FONT + 2)
    return fig


def _log_edges(c: np.ndarray) -> np.ndarray:
    """Cell edges around sorted positive centres, midway on a log scale."""
    lc = np.log(c)
    mid = 0.5 * (lc[1:] + lc[:-1])
    return np.exp(np.concatenate([[lc[0] - (mid[0] - lc[0])], mid, [lc[-1] + (lc[-1] - mid[-1])]]))


def gain_map(result: SweepResult, metric: str = "stick_slip_severity", *, marks: dict | None = None,
             title: str | None = None) -> Figure:
    """`metric` (default "stick_slip_severity", in %) over a k_p × k_i sweep (log axes,
    N m s/rad and N m/rad), with `marks` (name -> `TopDrive` or (k_p, k_i)) drawn as rings:
    where the named tunings and the tuned gains sit on the landscape. Returns the `Figure`.
    Raises `ValueError` for a sweep over other axes than exactly k_p and k_i, or with fewer
    than two positive values of either."""
    if sorted(result.dims) != ["k_i", "k_p"]:
        raise ValueError(f"gain_map needs a sweep over exactly k_p and k_i, got axes {list(result.dims)}.")
    kp, ki = (np.asarray(result.coords[n], float) for n in ("k_p", "k_i"))
    if np.any(kp <= 0) or np.any(ki <= 0) or len(kp) < 2 or len(ki) < 2:
        raise ValueError("gain_map needs at least two positive values of k_p and of k_i (log axes).")
    ox, oy = np.argsort(kp), np.argsort(ki)
    v = np.asarray(result.metrics[metric], float) * _metric_display(metric)[0]
    v = v if list(result.dims) == ["k_i", "k_p"] else v.T  # image rows: k_i
    v = v[np.ix_(oy, ox)]
    fig = Figure(figsize=(6.0, 4.8), layout="constrained")
    ax = fig.subplots()
    cmap = matplotlib.colormaps[_metric_display(metric)[3]].with_extremes(bad="#e6e6e6")
    mesh = ax.pcolormesh(_log_edges(kp[ox]), _log_edges(ki[oy]), np.ma.masked_invalid(v), cmap=cmap, shading="flat")
    ax.set_xscale("log")
    ax.set_yscale("log")
    for (name, td), color in zip((marks or {}).items(), _MARK_COLORS):
        k_p, k_i = (float(td.k_p), float(td.k_i)) if hasattr(td, "k_p") else (float(td[0]), float(td[1]))
        ax.plot([k_p], [k_i], color=color, label=f"{name} ({k_p:.3g}, {k_i:.3g})", **_MARK_STYLE)
    if marks:
        ax.legend(fontsize=FONT - 1, loc="best", framealpha=0.9)
    ax.set_xlabel("proportional gain k_p (N m s/rad)", fontsize=FONT)
    ax.set_ylabel("integral gain k_i (N m/rad)", fontsize=FONT)
    cb = fig.colorbar(mesh, ax=ax, pad=0.02)
    cb.set_label(f"{_short_metric(metric)} ({_metric_display(metric)[1]})", fontsize=FONT - 0.5)
    style_axes(ax)
    fig.suptitle(title or f"{_metric_display(metric)[2]} over the controller's gains", fontsize=FONT + 1)
    return fig


def controller_histories(trajs: dict, *, window: tuple[float, float] | None = None, title: str | None = None) -> Figure:
    """One operating point under several controllers (`trajs`: name -> `Trajectory`): per
    controller a panel of the bit speed φ̇ (rad/s) with the top-drive speed ω_td and the
    set-point (stuck spans shaded), and a last panel with every controller's motor torque
    (kN m); `window`: (t_start, t_end) in s, default the whole runs. Returns the `Figure`.
    Raises `ValueError` for an empty `trajs` and `TypeError` for an entry that is not a
    `Trajectory`."""
    if not isinstance(trajs, dict) or not trajs:
        raise ValueError(f"`trajs` must be a non-empty dict name -> Trajectory, got {trajs!r}.")
    n = len(trajs)
    fig = Figure(figsize=(9.0, 2.0 * (n + 1) + 0.6), layout="constrained")
    axs = fig.subplots(n + 1, 1, sharex=True)
    for k, ((name, tr), ax) in enumerate(zip(trajs.items(), axs)):
        if not isinstance(tr, Trajectory):
            raise TypeError(f"`trajs[{name!r}]` must be a Trajectory, got {type(tr).__name__}.")
        t = np.asarray(tr.t)
        m = np.ones_like(t, bool) if window is None else (t >= window[0]) & (t <= window[1])
        om, phid = np.asarray(tr.omega)[m], np.asarray(tr.phi_dot)[m]
        ax.fill_between(t[m], 0, 1, where=phid <= STICK_TOL * om, color="#f4cccc", transform=ax.get_xaxis_transform(),
                        lw=0, label="stuck")
        ax.plot(t[m], phid, color="#1a1a1a", lw=0.8, label="bit φ̇")
        if tr.has_top_drive:
            ax.plot(t[m], np.asarray(tr.omega_td)[m], color="#e67e22", lw=0.9, label="top drive ω_td")
        ax.plot(t[m], om, color=TABLE, ls="-.", lw=1.1, label="set-point Ω")
        ax.set_ylabel("rad/s", fontsize=FONT)
        ax.set_title(f"({chr(ord('a') + k)}) {name}", fontsize=FONT, loc="left")
        ax.legend(fontsize=FONT - 1.5, loc="upper right", ncol=4, framealpha=0.9)
        style_axes(ax)
        axs[-1].plot(t[m], 1e-3 * np.asarray(tr.motor_torque)[m], lw=0.9, label=name)
    axs[-1].set_ylabel("motor torque (kN m)", fontsize=FONT)
    axs[-1].set_xlabel("time t (s)", fontsize=FONT)
    axs[-1].legend(fontsize=FONT - 1.5, loc="upper right", ncol=n, framealpha=0.9)
    style_axes(axs[-1])
    fig.suptitle(title or "bit speed and motor torque under each controller", fontsize=FONT + 1)
    return fig
