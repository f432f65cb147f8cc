"""The distributed pipe's waves (docs/model.md section 10): the drill pipe's rotation speed
(and axial velocity) over depth and time, a space–time map on which a torsional wave is a
slanted band crossing the pipe in L/c.

```python
p = jd.DrillString(l_dp=5000.0, rpm=60.0, pipe_segments=40, start="rest")
tr = jd.simulate(p, t1=10.0)
plots.pipe_waves(tr, p).savefig("waves.png", dpi=150)
```
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from ..model import DrillString
from ..solve.results import Trajectory
from .style import FONT, check_run, run_title, style_axes

__all__ = ["pipe_waves"]


def _speed_field(traj: Trajectory, p: DrillString):
    """Depths (m, the table's 0 to the bit's l_dp) and the rotation speeds (rad/s) there:
    the table (Ω, or ω_td with a top drive), the interior nodes, the bit."""
    depth = np.concatenate([[0.0], traj.node_depths(p), [float(np.asarray(p.l_dp))]])
    speed = np.vstack([np.asarray(traj.omega_td)[None], np.asarray(traj.pipe_phi_dot), np.asarray(traj.phi_dot)[None]])
    axial = np.vstack([np.zeros_like(np.asarray(traj.t))[None], np.asarray(traj.pipe_u_dot), np.asarray(traj.z_dot)[None]])
    return depth, speed, axial


def _wave_line(ax, t0: float, t1: float, l_dp: float, c: float, label: str, color: str):
    """The path depth = c (t − t0) of a wave leaving the table at t0, dashed, to the bit."""
    t_end = min(t1, t0 + l_dp / c)
    ax.plot([t0, t_end], [0.0, c * (t_end - t0)], color=color, ls="--", lw=1.0, label=label)


def pipe_waves(traj: Trajectory, p: DrillString, *, window: tuple[float, float] | None = None,
               axial: bool = True, title: str | None = None) -> Figure:
    """Space–time maps of the drill pipe: (a) its rotation speed over Ω (the table at depth 0,
    the interior nodes, the bit at l_dp) and, with `axial`, (b) its axial velocity (mm/s),
    against time; a dashed line marks the path of a torsional wave leaving the table at the
    window's start, at c = sqrt(G/ρ) (and the axial one at sqrt(E/ρ)).

    **Arguments**

    - `traj`, `p`: one run of a distributed pipe (`p.pipe_segments` >= 2, so that it has
      interior nodes) and its `DrillString`.
    - `window`: `(t_start, t_end)` in s; default the whole run.
    - `axial`: draw the axial panel too (default True).
    - `title`: the figure's title; default the operating point.

    Returns a `matplotlib.figure.Figure`. Raises `ValueError` for a run without interior
    pipe nodes (the lumped pipe, or N = 1).
    """
    t = check_run(traj, p)
    if traj.layout.pipe_nodes == 0:
        raise ValueError(f"`pipe_waves` needs a distributed pipe with interior nodes (pipe_segments >= 2); this run "
                         f"has pipe_segments = {traj.layout.pipe_segments}.")
    lo, hi = (float(t[0]), float(t[-1])) if window is None else (float(window[0]), float(window[1]))
    if not lo < hi:
        raise ValueError(f"`window` must have t_start < t_end, got {window!r}.")
    sel = (t >= lo) & (t <= hi)
    depth, speed, ax_vel = _speed_field(traj, p)
    omega = float(np.mean(np.asarray(traj.omega)[sel]))
    l_dp = float(np.asarray(p.l_dp))
    fig = Figure(figsize=(9.0, 6.4 if axial else 3.8), layout="constrained")
    axs = np.atleast_1d(fig.subplots(2 if axial else 1, 1, sharex=True))
    m0 = axs[0].pcolormesh(t[sel], depth, speed[:, sel] / omega, shading="nearest", cmap="viridis")
    fig.colorbar(m0, ax=axs[0], label="rotation speed / Ω (-)")
    axs[0].set_title("(a) drill-pipe rotation speed", fontsize=FONT + 1, loc="left")
    c_t = math.sqrt(float(np.asarray(p.G)) / float(np.asarray(p.rho)))
    _wave_line(axs[0], lo, hi, l_dp, c_t, f"torsional wave, c = {c_t:.0f} m/s", "white")
    if axial:
        vmax = float(np.max(np.abs(ax_vel[:, sel]))) * 1e3 or 1.0
        m1 = axs[1].pcolormesh(t[sel], depth, 1e3 * ax_vel[:, sel], shading="nearest", cmap="RdBu_r",
                               vmin=-vmax, vmax=vmax)
        fig.colorbar(m1, ax=axs[1], label="axial velocity (mm/s, down +)")
        axs[1].set_title("(b) drill-pipe axial velocity", fontsize=FONT + 1, loc="left")
        c_a = math.sqrt(float(np.asarray(p.E)) / float(np.asarray(p.rho)))
        _wave_line(axs[1], lo, hi, l_dp, c_a, f"axial wave, c = {c_a:.0f} m/s", "black")
    for ax in axs:
        ax.set_ylim(l_dp, 0.0)  # depth down the page
        ax.set_ylabel("depth below the table (m)", fontsize=FONT)
        ax.legend(loc="lower right", fontsize=FONT - 1, framealpha=0.6)
        style_axes(ax)
    axs[-1].set_xlabel("time t (s)", fontsize=FONT)
    head = title if title is not None else run_title(p)
    fig.suptitle(f"{head}   [pipe of {traj.layout.pipe_segments} segments]", fontsize=FONT + 2)
    return fig
