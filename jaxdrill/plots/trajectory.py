"""Figures of one simulated run (a `Trajectory` and the `DrillString` it was simulated
with): the paper's four-panel phase portraits (Figs. 2-4) and stacked time histories.

The data flow of both figures: check the inputs, resolve the drawn window (save times in
`window` or after `t_transient`, finite state only), classify that window unless a
`Regime` is given, take the named arrays as numpy, draw, and name the critical vibrations
in a box under the panels.

Units drawn: displacements in mm, velocities in mm/s, angular speeds in rad/s, angles in
rad, forces in kN, torques in kN m, time in s.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from ..analysis.regime import STICK_TOL, Regime, classify, default_t_transient
from ..model import DrillString, derive
from ..solve.results import Trajectory
from .style import (
    CRITICAL, CURVE, FONT, REFERENCE, SHADE, SURFACE, TABLE, check_run, hline, run_title, scalar, style_axes,
    wall_visible,
)

# ----------------------------------------------------------------------------- helpers


def _finite(traj):
    return np.all(np.isfinite(np.asarray(traj.ys)), axis=-1)


def _default_transient(t):
    """The package's default transient (`default_t_transient`: min(100 s, half the run)),
    counted from the first save time."""
    return float(t[0]) + default_t_transient(float(t[-1]) - float(t[0]))


def _resolve_window(t, window, t_start_default, finite=None):
    """The (t_start, t_end) of the data drawn, and the mask of save times inside it (and,
    with `finite`, where the state is finite: a failed solve saves inf after the failure)."""
    if window is None:
        lo, hi = t_start_default, float(t[-1])
    else:
        try:
            lo, hi = (float(v) for v in window)
        except (TypeError, ValueError):
            raise ValueError(f"`window` must be a pair (t_start, t_end) in s, got {window!r}.") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"`window` must be finite with t_start < t_end, got {window!r}.")
    mask = (t >= lo) & (t <= hi)
    if not np.any(mask):
        raise ValueError(
            f"no save time to draw in t = {lo:g}..{hi:g} s (from `window` or `t_transient`; "
            f"the run covers {t[0]:g}..{t[-1]:g} s)."
        )
    if finite is not None:
        mask = mask & finite
        if not np.any(mask):
            raise ValueError(
                f"the trajectory has no finite state in the window ({lo:g}, {hi:g}) s "
                "(the solve failed before it; see `traj.message`)."
            )
    return lo, hi, mask


def _arrays(traj, mask):
    """The trajectory's named arrays as numpy, restricted to `mask`."""
    d = traj.to_dict()
    return {k: (v[mask] if np.ndim(v) == 1 and v.shape[0] == mask.shape[0] else v) for k, v in d.items()}


def _regime_for(traj, p, regime, mask):
    """`regime` if given (checked), else `classify` over the save times in `mask`."""
    if regime is not None:
        if not isinstance(regime, Regime):
            raise TypeError(f"`regime` must be a jaxdrill.Regime, got {type(regime).__name__}.")
        return regime
    sub = traj.take(mask)  # so that `classify` sees only the window
    return classify(sub, p, float(np.asarray(sub.t)[0]))


def _regime_text(regime: Regime) -> tuple[str, bool]:
    """One line naming the critical vibrations (and their sizes); True if any were found."""
    code = int(np.asarray(regime.result))
    if code != 0:
        return "run failed: " + regime.summary().removeprefix("run failed: "), True
    m = {k: scalar(v) for k, v in regime.metrics.items()}
    parts = []
    if bool(regime.bit_bounce):
        parts.append(f"bit-bounce (off rock {100 * m['off_rock_fraction']:.1f} %, min z = {1e3 * m['min_z']:.2f} mm)")
    if bool(regime.stick_slip):
        parts.append(
            f"stick-slip (stuck {100 * m['stuck_fraction']:.1f} %, severity {m['stick_slip_severity']:.2f})"
        )
    if bool(regime.whirl):
        kind = "backward" if bool(regime.backward_whirl) else "forward"
        parts.append(
            f"{kind} whirl (wall contact {100 * m['wall_contact_fraction']:.1f} %, "
            f"θ̇/Ω = {m['whirl_ratio']:+.2f})"
        )
    if not parts:
        return (
            f"Critical vibrations: none, normal drilling (min z = {1e3 * m['min_z']:.2f} mm, "
            f"φ̇ {m['min_phi_dot']:.2f}..{m['max_phi_dot']:.2f} rad/s, max r = {1e3 * m['max_r']:.1f} mm)",
            False,
        )
    return "Critical vibrations: " + "; ".join(parts), True


def _wrap(text: str, width: int = 105) -> str:
    """Break a "head: a; b; c" line at its "; " separators so it fits the figure width."""
    if len(text) <= width:
        return text
    lines, cur = [], ""
    for part in text.split("; "):
        cand = part if not cur else cur + "; " + part
        if cur and len(cand) > width:
            lines.append(cur + ";")
            cur = part
        else:
            cur = cand
    lines.append(cur)
    return "\n".join(lines)


def _regime_box(fig, regime):
    """The critical vibrations found, in a box under the panels (room kept by the layout)."""
    text, critical = _regime_text(regime)
    color = CRITICAL if critical else "#1e8449"
    fig.supxlabel(
        _wrap(text), fontsize=FONT, color=color, linespacing=1.4,
        bbox=dict(boxstyle="round,pad=0.4", fc="white", ec=color, lw=0.8),
    )


# Drawn above the curves, like `style.hline`.
def _vline(ax, x, color, ls, label):
    ax.axvline(x, color=color, ls=ls, lw=1.1, label=label, zorder=3)


def _headroom(ax, fraction):
    """Extend the y range upward so a legend at the top does not cover the data."""
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + fraction * (hi - lo))


def _shade(ax, t, mask, key, label=None):
    """Shade the spans of t where mask holds (full axes height)."""
    if not np.any(mask):
        return False
    color, alpha = SHADE[key]
    ax.fill_between(
        t, 0, 1, where=mask, step="mid", transform=ax.get_xaxis_transform(),
        color=color, alpha=alpha, lw=0, label=label, zorder=0.5,
    )
    return True


def _wall_note(ax, c_w_mm):
    """The wall's radius as a legend entry without a line, where it is off scale (as a free
    text in a corner it sat on the trace)."""
    ax.plot([], [], " ", label=f"wall r = c_w = {c_w_mm:.1f} mm (off scale)")


def _legend(ax, **kw):
    h, _ = ax.get_legend_handles_labels()
    if h:
        opts = dict(fontsize=FONT - 1.5, framealpha=0.85, loc="best", handlelength=1.8)
        opts.update(kw)
        ax.legend(**opts)


def _break_wraps(theta_wrapped, *others):
    """Insert NaN where the wrapped angle jumps by 2π so lines do not cross the panel."""
    jumps = np.flatnonzero(np.abs(np.diff(theta_wrapped)) > math.pi) + 1
    out = [np.insert(np.asarray(theta_wrapped, float), jumps, np.nan)]
    out += [np.insert(np.asarray(o, float), jumps, np.nan) for o in others]
    return out


def _whirl_speed_limits(ax, thd, om):
    """Robust y-limits for θ̇: it spikes as the orbit passes close to the well centre
    (θ̇ = r θ̇ / r with r → 0), and one spike would flatten the rest. Notes the clipping."""
    thd = np.asarray(thd)[np.isfinite(thd)]
    if thd.size == 0:
        return
    lo, hi = np.percentile(thd, [0.5, 99.5])
    lo, hi = min(lo, 0.0, om), max(hi, 0.0, om)
    pad = 0.08 * (hi - lo if hi > lo else 1.0)
    lo, hi = lo - pad, hi + pad
    if thd.min() < lo or thd.max() > hi:
        ax.set_ylim(lo, hi)
        # a legend entry without a line, so the note sits in the legend's box above the data
        # (as a free text in a corner it covered the trace)
        ax.plot([], [], " ", label=f"clipped: spikes to {thd.min():.3g}..{thd.max():.3g} rad/s near r ≈ 0")


def _omega_level(omega):
    """A single Ω (rad/s) for reference lines: the value if constant, else its mean."""
    lo, hi = float(np.min(omega)), float(np.max(omega))
    return 0.5 * (lo + hi), hi - lo > 1e-9 * max(abs(hi), 1.0)


def _omega_label(symbol: str, om: float, varies: bool) -> str:
    return f"{symbol} = Ω = {om:.3g} rad/s" + (" (mean)" if varies else "")


def _finish(fig, p, title, t_start, t_end, regime):
    """The title (operating point and drawn window) and the box of critical vibrations."""
    head = title if title is not None else run_title(p)
    fig.suptitle(f"{head}   [t = {t_start:g}..{t_end:g} s]", fontsize=FONT + 2)
    _regime_box(fig, regime)


_CURVE_KW = dict(color=CURVE, lw=0.6, zorder=2)  # every data curve of these figures


# ----------------------------------------------------------------------- phase portraits


def _axial_phase(ax, a, s_o):
    """(a) z against ż (mm, mm/s) with the rock band |z| ≤ s_o, z = 0 and z = −s_o (mm)."""
    ax.axvspan(-s_o, s_o, color="#f3e5d0", alpha=0.7, lw=0, zorder=0.5,
               label=f"rock surface |z| ≤ s_o = {s_o:g} mm")
    _vline(ax, 0.0, REFERENCE, ":", "z = 0")
    _vline(ax, -s_o, CRITICAL, "--", "z = −s_o (paper's bit-bounce flag)")
    ax.plot(1e3 * a["z"], 1e3 * a["z_dot"], **_CURVE_KW)
    ax.set_xlabel("bit displacement z (mm)", fontsize=FONT)
    ax.set_ylabel("axial velocity ż (mm/s)", fontsize=FONT)


def _torsional_phase(ax, a, om, om_varies):
    """(b) the twist φ_rt − φ (rad) against φ̇ (rad/s), with φ̇ = 0 and φ̇ = Ω."""
    # The twist on the abscissa, as in the paper's Figs. 2b-4b (its reference [17]). The
    # printed text says "(φ̇_rt − φ̇) ... instead of φ̇", but Ω − φ̇ against φ̇ is a straight
    # line for constant Ω; the twist is bounded and informative.
    hline(ax, 0.0, CRITICAL, "--", "φ̇ = 0 (stick)")
    hline(ax, om, TABLE, "-.", _omega_label("φ̇", om, om_varies))
    ax.plot(a["phi_rt"] - a["phi"], a["phi_dot"], **_CURVE_KW)
    ax.set_xlabel("twist φ_rt − φ (rad)", fontsize=FONT)
    ax.set_ylabel("bit speed φ̇ (rad/s)", fontsize=FONT)


def _radial_phase(ax, a, c_w):
    """(c) r against ṙ (mm, mm/s), with the wall r = c_w (mm) when the orbit comes near it."""
    r_mm, rd_mm = 1e3 * a["r"], 1e3 * a["r_dot"]
    ax.plot(r_mm, rd_mm, **_CURVE_KW)
    if wall_visible(float(np.nanmax(r_mm)), c_w):
        ax.axvspan(c_w, max(float(np.nanmax(r_mm)), c_w) * 1.02, color=SHADE["wall"][0],
                   alpha=0.12, lw=0, zorder=0.5)
        _vline(ax, c_w, CRITICAL, "--", f"r = c_w = {c_w:.1f} mm (wall)")
    else:
        _wall_note(ax, c_w)
    ax.set_xlabel("radial displacement r (mm)", fontsize=FONT)
    ax.set_ylabel("radial velocity ṙ (mm/s)", fontsize=FONT)


def _whirl_phase(ax, a, om, om_varies):
    """(d) θ (rad, wrapped to [0, 2π)) against θ̇ (rad/s), with θ̇ = Ω and θ̇ = 0."""
    th = np.mod(a["theta"], 2 * math.pi)
    th_line, thd_line = _break_wraps(th, a["theta_dot"])
    hline(ax, om, TABLE, "-.", _omega_label("θ̇", om, om_varies))
    hline(ax, 0.0, CRITICAL, "--", "θ̇ = 0 (backward below)")
    ax.plot(th_line, thd_line, **_CURVE_KW)
    ax.set_xlim(0, 2 * math.pi)
    _whirl_speed_limits(ax, a["theta_dot"], om)
    ax.set_xticks([0, math.pi / 2, math.pi, 3 * math.pi / 2, 2 * math.pi],
                  ["0", "π/2", "π", "3π/2", "2π"])
    ax.set_xlabel("whirl angle θ (rad, mod 2π)", fontsize=FONT)
    ax.set_ylabel("whirl speed θ̇ (rad/s)", fontsize=FONT)


def _phase_decorations(axs):
    """Panel letters and names; legends at the top with room kept above the data."""
    for ax, letter, name in zip(axs.flat, "abcd", ("axial", "torsional", "radial", "whirl angle")):
        style_axes(ax)
        ax.set_title(f"({letter}) {name}", fontsize=FONT + 1, loc="left")
        labels = ax.get_legend_handles_labels()[1]
        if labels:
            # two columns of long labels are wider than a panel (they covered the tick labels)
            ncol = 1 if max(map(len, labels)) > 24 else 2
            _headroom(ax, 0.09 * -(-len(labels) // ncol) + 0.04)
            _legend(ax, loc="upper center", ncol=ncol)


def phase_portraits(
    traj: Trajectory,
    p: DrillString,
    *,
    t_transient: float | None = None,
    regime: Regime | None = None,
    title: str | None = None,
    window: tuple[float, float] | None = None,
) -> Figure:
    """The paper's four phase spaces (Figs. 2-4) of the motion after the transient.

    Panels: (a) axial z (mm) against ż (mm/s), with the rock-surface band |z| ≤ s_o, the
    level z = 0 and the paper's bit-bounce level z = −s_o; (b) torsional, the twist
    φ_rt − φ (rad) on the abscissa and the bit speed φ̇ (rad/s) on the ordinate, with the
    stick level φ̇ = 0 and φ̇ = Ω; (c) radial r (mm) against ṙ (mm/s), with the wall r = c_w
    drawn when the orbit comes within half the clearance of it (else noted as off scale);
    (d) whirl angle θ (wrapped to [0, 2π), rad) against whirl speed θ̇ (rad/s), with
    θ̇ = Ω (forward synchronous whirl) and θ̇ = 0 (below it: backward whirl).

    **Arguments**

    - `traj`, `p`: a single run and its parameters.
    - `t_transient`: start of the drawn (and classified) window in s; default
      min(100 s, half the run).
    - `regime`: the run's `Regime`; default `jd.classify` over the drawn window.
    - `title`: first line of the figure title; default the operating point.
    - `window`: `(t_start, t_end)` in s; overrides `t_transient` as the drawn window.

    Returns a `matplotlib.figure.Figure` with four axes.
    """
    t = check_run(traj, p)
    t_tr = _default_transient(t) if t_transient is None else float(t_transient)
    lo, _, mask = _resolve_window(t, window, t_tr, _finite(traj))
    regime = _regime_for(traj, p, regime, mask)
    a = _arrays(traj, mask)
    om, om_varies = _omega_level(a["omega"])

    fig = Figure(figsize=(9.0, 7.6), layout="constrained")
    axs = fig.subplots(2, 2)
    (ax_a, ax_b), (ax_c, ax_d) = axs
    _axial_phase(ax_a, a, 1e3 * scalar(p.s_o))
    _torsional_phase(ax_b, a, om, om_varies)
    _radial_phase(ax_c, a, 1e3 * scalar(derive(p).c_w))
    _whirl_phase(ax_d, a, om, om_varies)
    _phase_decorations(axs)
    _finish(fig, p, title, lo, float(a["t"][-1]), regime)
    return fig


# ------------------------------------------------------------------------ time histories


def _z_history(ax, t, a, s_o):
    """z (mm) with z = −s_o (mm) and the spans with the bit off the rock shaded."""
    _shade(ax, t, a["p_b"] <= 0, "off_rock", "bit off rock (p_b ≤ 0)")
    hline(ax, -s_o, CRITICAL, "--", "z = −s_o")
    ax.plot(t, 1e3 * a["z"], **_CURVE_KW)
    hline(ax, 0.0, REFERENCE, ":", None)
    ax.set_ylabel("z (mm)", fontsize=FONT)


def _phi_history(ax, t, a):
    """φ̇ and the table's Ω(t) (rad/s), with the stuck spans shaded; with a top drive its
    speed ω_td beside the set-point."""
    om = a["omega"]
    _shade(ax, t, a["phi_dot"] <= STICK_TOL * om, "stuck", f"stuck (φ̇ ≤ {STICK_TOL:g} Ω)")
    ax.plot(t, a["phi_dot"], label="bit φ̇", **_CURVE_KW)
    if "omega_td" in a:
        ax.plot(t, a["omega_td"], color=SURFACE, lw=0.9, label="top drive ω_td", zorder=2.5)
    ax.plot(t, om, color=TABLE, ls="-.", lw=1.1, label="set-point Ω(t)" if "omega_td" in a else "table Ω(t)",
            zorder=3)
    hline(ax, 0.0, CRITICAL, "--", "φ̇ = 0")
    ax.set_ylabel("φ̇ (rad/s)", fontsize=FONT)


def _r_history(ax, t, a, c_w):
    """r (mm) with the wall r = c_w (mm) when the orbit comes near it, contact spans shaded."""
    r_mm = 1e3 * a["r"]
    _shade(ax, t, r_mm > c_w, "wall", "wall contact (r > c_w)")
    ax.plot(t, r_mm, **_CURVE_KW)
    if wall_visible(float(np.nanmax(r_mm)), c_w):
        hline(ax, c_w, CRITICAL, "--", f"wall r = c_w = {c_w:.1f} mm")
    else:
        _wall_note(ax, c_w)
    ax.set_ylabel("r (mm)", fontsize=FONT)


def _theta_history(ax, t, a):
    """θ̇ and Ω(t) (rad/s), with θ̇ = 0 and the spikes near r ≈ 0 clipped."""
    ax.plot(t, a["theta_dot"], label="whirl θ̇", **_CURVE_KW)
    ax.plot(t, a["omega"], color=TABLE, ls="-.", lw=1.1, label="Ω(t)", zorder=3)
    hline(ax, 0.0, CRITICAL, "--", "θ̇ = 0")
    ax.set_ylabel("θ̇ (rad/s)", fontsize=FONT)
    _whirl_speed_limits(ax, a["theta_dot"], float(np.max(a["omega"])))


def _load_histories(ax_f, ax_t, t, a, surface, traj, p, mask):
    """The bit force F_ob (kN) with W_ob and the bit torque T_ob (kN m); with `surface`,
    also the weight on bit and torque read at the surface."""
    ax_f.plot(t, 1e-3 * a["F_ob"], label="bit F_ob" if surface else None, **_CURVE_KW)
    hline(ax_f, 1e-3 * float(np.mean(a["wob"])), TABLE, "-.", "W_ob")
    top_drive = "omega_td" in a
    ax_t.plot(t, 1e-3 * a["T_ob"], label="bit T_ob" if surface or top_drive else None, **_CURVE_KW)
    if top_drive:  # the motor torque is what the driller reads (docs/model.md section 9)
        ax_t.plot(t, 1e-3 * a["motor_torque"], color=SURFACE, lw=0.9, label="top-drive motor T_m", zorder=2.5)
    if surface:
        ax_f.plot(t, 1e-3 * np.asarray(traj.surface_wob(p))[mask], color=SURFACE, lw=0.9,
                  label="surface W_ob − k_a z", zorder=2.5)
        if not top_drive:
            ax_t.plot(t, 1e-3 * np.asarray(traj.surface_torque(p))[mask], color=SURFACE, lw=0.9,
                      label="surface k_t (φ_rt − φ)", zorder=2.5)
    ax_f.set_ylabel("force (kN)" if surface else "F_ob (kN)", fontsize=FONT)
    ax_t.set_ylabel("torque (kN m)" if surface or top_drive else "T_ob (kN m)", fontsize=FONT)
    ax_t.set_xlabel("time t (s)", fontsize=FONT)
    ax_t.set_xlim(float(t[0]), float(t[-1]))


def _history_decorations(axs, transient, t_tr):
    """Aligned labels, the transient named in the top legend, legends with headroom."""
    for ax in axs:
        style_axes(ax)
        ax.yaxis.set_label_coords(-0.06, 0.5)  # aligned labels whatever the tick widths
    if np.any(transient):
        axs[0].plot([], [], color=SHADE["transient"][0], alpha=0.8, lw=6,
                    label=f"transient (t < {t_tr:g} s)")
    for ax in axs:
        n = len(ax.get_legend_handles_labels()[0])
        if n:
            _headroom(ax, 0.25)
            _legend(ax, loc="upper right", ncol=n)


def time_histories(
    traj: Trajectory,
    p: DrillString,
    *,
    t_transient: float | None = None,
    regime: Regime | None = None,
    title: str | None = None,
    window: tuple[float, float] | None = None,
    surface: bool = False,
) -> Figure:
    """Stacked time histories sharing the time axis t (s).

    Panels, top to bottom: z (mm) with z = −s_o and the spans with the bit off the rock
    (p_b ≤ 0) shaded; φ̇ (rad/s) with Ω(t) and the stuck spans (φ̇ ≤ 0.05 Ω) shaded; r (mm)
    with the wall r = c_w (when the orbit comes within half the clearance of it, else noted
    as off scale) and the wall-contact spans shaded; θ̇ (rad/s) with Ω(t) and 0; the bit
    force F_ob (kN); the bit torque T_ob (kN m). The transient (t < `t_transient`) is
    shaded grey on every panel. With `surface=True` the last two panels also show what is
    read at the surface (docs/model.md section 8): the weight on bit W_ob − k_a z
    (`Trajectory.surface_wob`) beside F_ob, and the surface torque k_t (φ_rt − φ)
    (`Trajectory.surface_torque`) beside T_ob. With a top drive (docs/model.md section 9)
    the φ̇ panel also shows its speed ω_td and the torque panel its motor torque T_m.

    **Arguments**

    - `traj`, `p`: a single run and its parameters.
    - `t_transient`: end of the transient in s; default min(100 s, half the run); 0 for none.
    - `regime`: the run's `Regime` (named in the title); default `jd.classify` over
      t ≥ `t_transient` within the window.
    - `title`: first line of the figure title; default the operating point.
    - `window`: `(t_start, t_end)` in s; default the whole run.
    - `surface`: also draw the surface weight on bit and torque (default False).

    Returns a `matplotlib.figure.Figure` with six stacked axes.
    """
    t_all = check_run(traj, p)
    t_tr = _default_transient(t_all) if t_transient is None else float(t_transient)
    lo, _, mask = _resolve_window(t_all, window, float(t_all[0]), _finite(traj))
    after = mask & (t_all >= t_tr)
    if regime is None and not np.any(after):
        after = mask  # the window lies inside the transient: classify what is drawn
    regime = _regime_for(traj, p, regime, after)
    a = _arrays(traj, mask)
    t = a["t"]

    fig = Figure(figsize=(9.0, 11.0), layout="constrained")
    axs = fig.subplots(6, 1, sharex=True)
    transient = t < t_tr
    for ax in axs:
        _shade(ax, t, transient, "transient")
    _z_history(axs[0], t, a, 1e3 * scalar(p.s_o))
    _phi_history(axs[1], t, a)
    _r_history(axs[2], t, a, 1e3 * scalar(derive(p).c_w))
    _theta_history(axs[3], t, a)
    _load_histories(axs[4], axs[5], t, a, surface, traj, p, mask)
    _history_decorations(axs, transient, t_tr)
    _finish(fig, p, title, lo, float(t[-1]), regime)
    return fig
