"""The figure of a replayed operating schedule (`jd.replay_strategy`), in the paper's style
(Figs. 12-17): the schedule on top, the responses below, stage boundaries dotted.

Units drawn: Ω in rev/min, W_ob and F_ob in kN, z and r in mm, φ̇ in rad/s, t in s.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..analysis.regime import STICK_TOL
from ..model import DrillString, derive
from ..model import Schedule
from ..solve.results import Trajectory
from .style import CRITICAL, CURVE, FONT, REFERENCE, SHADE, TABLE, scalar, wall_visible


def _finite_arrays(traj: Trajectory) -> dict:
    """The drawn arrays in plot units, at the save times with a finite state (a failed
    solve saves inf after the failure): t (s), Ω (rev/min and rad/s), W_ob and F_ob (kN),
    z and r (mm), φ̇ (rad/s), and the off-rock and stuck masks."""
    ok = np.all(np.isfinite(np.asarray(traj.ys)), axis=-1)
    om = np.asarray(traj.omega)[ok]
    phid = np.asarray(traj.phi_dot)[ok]
    return dict(
        t=np.asarray(traj.t)[ok], rpm=om * 60 / (2 * np.pi), om=om, wob=np.asarray(traj.wob)[ok] / 1e3,
        z=1e3 * np.asarray(traj.z)[ok], phid=phid, r=1e3 * np.asarray(traj.r)[ok],
        fob=np.asarray(traj.F_ob)[ok] / 1e3, off=np.asarray(traj.p_b)[ok] <= 0, stuck=phid <= STICK_TOL * om,
    )


def _schedule_panel(ax_s, d):
    """Ω (rev/min) on the left axis, W_ob (kN, dashed) on a twin right axis, both from 0."""
    ax_s.plot(d["t"], d["rpm"], color=TABLE, lw=1.4)
    ax_s.set_ylabel("Ω (rev/min)", color=TABLE, fontsize=FONT)
    ax_w = ax_s.twinx()
    ax_w.plot(d["t"], d["wob"], color=CRITICAL, lw=1.4, ls="--")
    ax_w.set_ylabel("W_ob (kN)", color=CRITICAL, fontsize=FONT)
    ax_w.set_ylim(0, max(1.1 * float(np.max(d["wob"])), 1.0))
    ax_s.set_ylim(0, 1.15 * float(np.max(d["rpm"])))


def _shade_spans(ax, t, mask, color):
    """Shade each run of consecutive save times where `mask` holds, from its first to the
    save time after its last."""
    if not np.any(mask):
        return
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[a], t[min(b, len(t) - 1)], color=color, alpha=0.25, lw=0)


def _response_panels(ax_z, ax_p, ax_r, ax_f, d, s_o, c_w):
    """z with −s_o and the off-rock spans, φ̇ with Ω and the stuck spans, r with the wall
    r = c_w when near it, F_ob (s_o, c_w in mm)."""
    t = d["t"]
    ax_z.plot(t, d["z"], color=CURVE, lw=0.5)
    ax_z.axhline(-s_o, color=CRITICAL, ls="--", lw=0.8)
    _shade_spans(ax_z, t, d["off"], SHADE["off_rock"][0])
    ax_z.set_ylabel("z (mm)", fontsize=FONT)
    ax_p.plot(t, d["phid"], color=CURVE, lw=0.5)
    ax_p.plot(t, d["om"], color=TABLE, lw=1.0)
    _shade_spans(ax_p, t, d["stuck"], SHADE["stuck"][0])
    ax_p.set_ylabel("φ̇ (rad/s)", fontsize=FONT)
    ax_r.plot(t, d["r"], color=CURVE, lw=0.5)
    if wall_visible(float(np.max(d["r"])), c_w):
        ax_r.axhline(c_w, color=CRITICAL, ls="--", lw=0.8)
    ax_r.set_ylabel("r (mm)", fontsize=FONT)
    ax_f.plot(t, d["fob"], color=CURVE, lw=0.5)
    ax_f.set_ylabel("F_ob (kN)", fontsize=FONT)
    ax_f.set_xlabel("t (s)", fontsize=FONT)


def _stage_marks(axs, schedule: Schedule, stages):
    """Dotted stage boundaries on every panel; with `stages`, each stage's off-rock
    percentage over the z panel and its classification window shaded on the schedule."""
    ax_s, ax_z = axs[0], axs[1]
    # Stage boundaries: where each ramp starts (switch time) and ends (switch time + ramp).
    ends_of_ramps = schedule.ramp_ends()
    bounds = sorted({float(v) for v in np.asarray(schedule.t_switch)} | {float(v) for v in ends_of_ramps})
    for ax in axs:
        for b in bounds:
            ax.axvline(b, color=REFERENCE, ls=":", lw=0.8)
        ax.tick_params(labelsize=FONT - 1)
        ax.grid(True, alpha=0.3)
    for st in stages or ():
        x = 0.5 * (st.t_start + st.t_end)
        ax_z.text(x, 1.0, f"off rock {100 * st.regime.metrics['off_rock_fraction']:.0f}%",
                  transform=ax_z.get_xaxis_transform(), ha="center", va="bottom", fontsize=FONT - 1)
        w0, w1 = st.window
        ax_s.axvspan(w0, w1, color="#bdbdbd", alpha=0.2, lw=0)


def plot_schedule(p: DrillString, schedule: Schedule, traj: Trajectory, *, stages: tuple | None = None,
                  title: str | None = None) -> Figure:
    """The paper's style (Figs. 12-17): the schedule on top (Ω in rev/min and W_ob in kN),
    the responses below (z with −s_o and the off-rock spans shaded, φ̇ with Ω(t) and the
    stuck spans, r with the wall when near, and the bit force F_ob), stage boundaries as
    dotted lines and each stage's off-rock percentage written in its span.

    `traj`: the replayed run (`replay_strategy(..., return_trajectory=True)`); `stages`:
    its `Stage` records (labels). The title's second line names `p.l_dp` and `p.start` (the
    start of a replay without `start=` or `y0=`). Returns a `matplotlib.figure.Figure`.
    """
    d = _finite_arrays(traj)
    fig = Figure(figsize=(9.0, 10.0), layout="constrained")
    axs = fig.subplots(5, 1, sharex=True, gridspec_kw={"height_ratios": [1.2, 1, 1, 1, 1]})
    _schedule_panel(axs[0], d)
    _response_panels(*axs[1:], d, 1e3 * float(p.s_o), 1e3 * scalar(derive(p).c_w))
    _stage_marks(axs, schedule, stages)
    head = title or "Schedule and responses"
    fig.suptitle(f"{head}\nl_dp = {float(p.l_dp):g} m, {p.start} start; shaded: off rock (z panel), stuck (φ̇ panel); "
                 "grey band on top: classification windows", fontsize=FONT)
    return fig
