"""Figures of a simulated run: the paper's four-panel phase portraits (Figs. 2-4) and
stacked time histories, with units on every axis and the critical levels drawn in.

Every function takes a `Trajectory` and the `DrillString` it was simulated with, returns a
`matplotlib.figure.Figure` and accepts `window=(t_start, t_end)` (s) to restrict the data
drawn. Figures are built with the object-oriented API on `matplotlib.figure.Figure`
directly, never through `pyplot`, so nothing is registered in pyplot's global state and the
functions work under any backend (Agg included) and in threads. Save with
`fig.savefig("out.png", dpi=150)`; in Jupyter a returned figure displays itself.

```python
import jaxdrill as jd
from jaxdrill import plots
p = jd.presets["bounce_whirl"]
tr = jd.simulate(p, t1=200.0)
plots.phase_portraits(tr, p, t_transient=100.0).savefig("phase.png", dpi=150)
plots.time_histories(tr, p, t_transient=100.0).savefig("time.png", dpi=150)
```

Units drawn: displacements in mm, velocities in mm/s, angular speeds in rad/s, angles in
rad, forces in kN, torques in kN m, time in s.

Figures of a sweep (`jd.sweep` -> `SweepResult`), same conventions:

```python
rpm = np.linspace(10, 80, 64)
up = jd.sweep(p, {"rpm": rpm}, t1=200.0, mode="continue")
down = jd.sweep(p, {"rpm": rpm}, t1=200.0, mode="continue", reverse=True)
plots.bifurcation_panels([up, down]).savefig("bif.png", dpi=150)      # Figs. 10-11
res = jd.sweep(p, {"rpm": rpm, "wob": np.linspace(10e3, 100e3, 64)}, t1=200.0)
plots.regime_map(res).savefig("map.png", dpi=150)
plots.severity_maps(res).savefig("severity.png", dpi=150)
plots.bifurcation(plots.select_sweep(res, wob=22.24e3), "phi_dot")   # one row of a 2-D sweep
```

Swept coordinates are drawn in user units: rpm in rev/min, W_ob in kN, lengths and
diameters in m (`units={"d_well": "in"}` for inches); metrics: fractions in %, ROP in m/h,
MSE in MPa.
"""

from __future__ import annotations

import dataclasses
import math
import re

import equinox as eqx
import jax.numpy as jnp
import matplotlib
import numpy as np
from matplotlib.collections import PatchCollection
from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle
from matplotlib.ticker import LogFormatter

from ._classify import Regime, classify
from ._params import PARAMETER_INFO, DrillString
from ._simulate import Trajectory
from ._sweep import REGIME_NAMES, SweepResult

__all__ = [
    "phase_portraits", "time_histories",
    "bifurcation", "bifurcation_panels", "regime_map", "severity_maps", "select_sweep",
]

# Paper style: thin dark curves, critical levels in red, reference levels in grey.
_CURVE = "#1a1a2e"
_CRITICAL = "#c0392b"
_REFERENCE = "#7f8c8d"
_TABLE = "#2471a3"
_SHADE = {
    "transient": ("#bdbdbd", 0.3),
    "off_rock": ("#e67e22", 0.25),
    "stuck": ("#c0392b", 0.22),
    "wall": ("#8e44ad", 0.22),
}
_STICK_TOL = 0.05  # φ̇ ≤ tol·Ω counts as stuck (classify's default)
_WALL_SHOWN_FRACTION = 0.5  # draw the wall on the r axes when max r ≥ this · c_w
_FONT = 9


# ----------------------------------------------------------------------------- helpers


def _check_inputs(traj, p):
    if not isinstance(traj, Trajectory):
        raise TypeError(f"`traj` must be a jaxdrill.Trajectory, got {type(traj).__name__}.")
    if not isinstance(p, DrillString):
        raise TypeError(f"`p` must be a jaxdrill.DrillString, got {type(p).__name__}.")
    t = np.asarray(traj.t)
    if t.ndim != 1:
        raise ValueError(
            f"`traj` must be a single (unbatched) trajectory, but `traj.t` has shape {t.shape}."
        )
    for name in ("rpm", "wob", "l_dp", "s_o"):
        if np.ndim(getattr(p, name)) != 0:
            raise ValueError(f"`p` must be a single (unbatched) DrillString, but `p.{name}` is batched.")
    return t


def _finite(traj):
    return np.all(np.isfinite(np.asarray(traj.ys)), axis=-1)


def _default_transient(t):
    """min(100 s, half the run): the CLI's default transient."""
    return float(min(100.0, 0.5 * (t[-1] - t[0]) + t[0]))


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


def _slice(traj: Trajectory, mask) -> Trajectory:
    """The trajectory restricted to the save times in `mask` (so `classify` sees the window)."""
    idx = np.flatnonzero(mask)
    per_time = ("t", "ys", "F_ob", "T_ob", "F_cr", "F_ct", "p_b", "omega", "wob", "rop")
    return dataclasses.replace(traj, **{k: getattr(traj, k)[idx] for k in per_time})


def _classify(traj: Trajectory, p: DrillString, t_transient: float) -> Regime:
    """`jd.classify` (compiled once; the caller has checked `t_transient`)."""
    return classify(traj, p, float(t_transient))


def _regime_for(traj, p, regime, t_transient, mask):
    if regime is not None:
        if not isinstance(regime, Regime):
            raise TypeError(f"`regime` must be a jaxdrill.Regime, got {type(regime).__name__}.")
        return regime
    sub = _slice(traj, mask)
    return _classify(sub, p, float(np.asarray(sub.t)[0]))


def _scalar(v):
    return float(np.asarray(v))


def _regime_text(regime: Regime) -> tuple[str, bool]:
    """One line naming the critical vibrations (and their sizes); True if any were found."""
    code = int(np.asarray(regime.result))
    if code != 0:
        return "run failed: " + regime.summary().removeprefix("run failed: "), True
    m = {k: _scalar(v) for k, v in regime.metrics.items()}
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
    color = _CRITICAL if critical else "#1e8449"
    fig.supxlabel(
        _wrap(text), fontsize=_FONT, color=color, linespacing=1.4,
        bbox=dict(boxstyle="round,pad=0.4", fc="white", ec=color, lw=0.8),
    )


def _default_title(p: DrillString) -> str:
    return (
        f"l_dp = {_scalar(p.l_dp):g} m, {_scalar(p.rpm):g} rpm, "
        f"W_ob = {_scalar(p.wob) / 1e3:.2f} kN"
    )


def _style(ax):
    ax.tick_params(labelsize=_FONT - 0.5, direction="in", top=True, right=True)
    ax.grid(True, color="#e5e5e5", lw=0.5, zorder=0)
    ax.set_axisbelow(True)


# Reference levels are drawn above the curves: a dense orbit must not hide them.
def _hline(ax, y, color, ls, label):
    ax.axhline(y, color=color, ls=ls, lw=1.1, label=label, zorder=3)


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
    color, alpha = _SHADE[key]
    ax.fill_between(
        t, 0, 1, where=mask, step="mid", transform=ax.get_xaxis_transform(),
        color=color, alpha=alpha, lw=0, label=label, zorder=0.5,
    )
    return True


def _wall_visible(r_max, c_w):
    return r_max >= _WALL_SHOWN_FRACTION * c_w


def _wall_note(ax, c_w_mm, where="top"):
    y, va = (0.97, "top") if where == "top" else (0.03, "bottom")
    ax.text(
        0.98, y, f"wall r = c_w = {c_w_mm:.1f} mm (off scale)", transform=ax.transAxes,
        ha="right", va=va, fontsize=_FONT - 1.5, color=_CRITICAL,
        bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.8),
    )


def _legend(ax, **kw):
    h, _ = ax.get_legend_handles_labels()
    if h:
        opts = dict(fontsize=_FONT - 1.5, framealpha=0.85, loc="best", handlelength=1.8)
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
        ax.text(
            0.01, 0.03, f"clipped: θ̇ spikes to {thd.min():.3g}..{thd.max():.3g} rad/s near r ≈ 0",
            transform=ax.transAxes, ha="left", va="bottom", fontsize=_FONT - 1.5, color=_REFERENCE,
            bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.8),
        )


def _omega_level(omega):
    """A single Ω (rad/s) for reference lines: the value if constant, else its mean."""
    lo, hi = float(np.min(omega)), float(np.max(omega))
    return 0.5 * (lo + hi), hi - lo > 1e-9 * max(abs(hi), 1.0)


# ----------------------------------------------------------------------- phase portraits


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
    t = _check_inputs(traj, p)
    t_tr = _default_transient(t) if t_transient is None else float(t_transient)
    lo, hi, mask = _resolve_window(t, window, t_tr, _finite(traj))
    regime = _regime_for(traj, p, regime, t_tr if window is None else lo, mask)
    a = _arrays(traj, mask)

    s_o = 1e3 * _scalar(p.s_o)
    c_w = 1e3 * (_scalar(p.d_well) - _scalar(p.d_co_out)) / 2
    om, om_varies = _omega_level(a["omega"])

    fig = Figure(figsize=(9.0, 7.6), layout="constrained")
    axs = fig.subplots(2, 2)
    (ax_a, ax_b), (ax_c, ax_d) = axs
    kw = dict(color=_CURVE, lw=0.6, zorder=2)

    # (a) axial
    ax_a.axvspan(-s_o, s_o, color="#f3e5d0", alpha=0.7, lw=0, zorder=0.5,
                 label=f"rock surface |z| ≤ s_o = {s_o:g} mm")
    _vline(ax_a, 0.0, _REFERENCE, ":", "z = 0")
    _vline(ax_a, -s_o, _CRITICAL, "--", "z = −s_o (bit-bounce)")
    ax_a.plot(1e3 * a["z"], 1e3 * a["z_dot"], **kw)
    ax_a.set_xlabel("bit displacement z (mm)", fontsize=_FONT)
    ax_a.set_ylabel("axial velocity ż (mm/s)", fontsize=_FONT)

    # (b) torsional: the twist φ_rt − φ on the abscissa, as in the paper's Figs. 2b-4b
    # (its reference [17]). The printed text says "(φ̇_rt − φ̇) ... instead of φ̇", but Ω − φ̇
    # against φ̇ is a straight line for constant Ω; the twist is bounded and informative.
    _hline(ax_b, 0.0, _CRITICAL, "--", "φ̇ = 0 (stick)")
    _hline(ax_b, om, _TABLE, "-.", f"φ̇ = Ω = {om:.3g} rad/s" + (" (mean)" if om_varies else ""))
    ax_b.plot(a["phi_rt"] - a["phi"], a["phi_dot"], **kw)
    ax_b.set_xlabel("twist φ_rt − φ (rad)", fontsize=_FONT)
    ax_b.set_ylabel("bit speed φ̇ (rad/s)", fontsize=_FONT)

    # (c) radial
    r_mm, rd_mm = 1e3 * a["r"], 1e3 * a["r_dot"]
    ax_c.plot(r_mm, rd_mm, **kw)
    if _wall_visible(float(np.nanmax(r_mm)), c_w):
        ax_c.axvspan(c_w, max(float(np.nanmax(r_mm)), c_w) * 1.02, color=_SHADE["wall"][0],
                     alpha=0.12, lw=0, zorder=0.5)
        _vline(ax_c, c_w, _CRITICAL, "--", f"r = c_w = {c_w:.1f} mm (wall)")
    else:
        _wall_note(ax_c, c_w)
    ax_c.set_xlabel("radial displacement r (mm)", fontsize=_FONT)
    ax_c.set_ylabel("radial velocity ṙ (mm/s)", fontsize=_FONT)

    # (d) whirl angle
    th = np.mod(a["theta"], 2 * math.pi)
    th_line, thd_line = _break_wraps(th, a["theta_dot"])
    _hline(ax_d, om, _TABLE, "-.", f"θ̇ = Ω = {om:.3g} rad/s" + (" (mean)" if om_varies else ""))
    _hline(ax_d, 0.0, _CRITICAL, "--", "θ̇ = 0 (backward below)")
    ax_d.plot(th_line, thd_line, **kw)
    ax_d.set_xlim(0, 2 * math.pi)
    _whirl_speed_limits(ax_d, a["theta_dot"], om)
    ax_d.set_xticks([0, math.pi / 2, math.pi, 3 * math.pi / 2, 2 * math.pi],
                    ["0", "π/2", "π", "3π/2", "2π"])
    ax_d.set_xlabel("whirl angle θ (rad, mod 2π)", fontsize=_FONT)
    ax_d.set_ylabel("whirl speed θ̇ (rad/s)", fontsize=_FONT)

    for ax, letter, name in zip(axs.flat, "abcd", ("axial", "torsional", "radial", "whirl angle")):
        _style(ax)
        ax.set_title(f"({letter}) {name}", fontsize=_FONT + 1, loc="left")
        n = len(ax.get_legend_handles_labels()[0])
        if n:
            _headroom(ax, 0.09 * ((n + 1) // 2) + 0.04)
            _legend(ax, loc="upper center", ncol=2)

    head = title if title is not None else _default_title(p)
    fig.suptitle(f"{head}   [t = {lo:g}..{float(a['t'][-1]):g} s]", fontsize=_FONT + 2)
    _regime_box(fig, regime)
    return fig


# ------------------------------------------------------------------------ time histories


def time_histories(
    traj: Trajectory,
    p: DrillString,
    *,
    t_transient: float | None = None,
    regime: Regime | None = None,
    title: str | None = None,
    window: tuple[float, float] | None = None,
) -> Figure:
    """Stacked time histories sharing the time axis t (s).

    Panels, top to bottom: z (mm) with z = −s_o and the spans with the bit off the rock
    (p_b ≤ 0) shaded; φ̇ (rad/s) with Ω(t) and the stuck spans (φ̇ ≤ 0.05 Ω) shaded; r (mm)
    with the wall r = c_w (when the orbit comes within half the clearance of it, else noted
    as off scale) and the wall-contact spans shaded; θ̇ (rad/s) with Ω(t) and 0; the bit
    force F_ob (kN); the bit torque T_ob (kN m). The transient (t < `t_transient`) is
    shaded grey on every panel.

    **Arguments**
    - `traj`, `p`: a single run and its parameters.
    - `t_transient`: end of the transient in s; default min(100 s, half the run); 0 for none.
    - `regime`: the run's `Regime` (named in the title); default `jd.classify` over
      t ≥ `t_transient` within the window.
    - `title`: first line of the figure title; default the operating point.
    - `window`: `(t_start, t_end)` in s; default the whole run.

    Returns a `matplotlib.figure.Figure` with six stacked axes.
    """
    t_all = _check_inputs(traj, p)
    t_tr = _default_transient(t_all) if t_transient is None else float(t_transient)
    lo, hi, mask = _resolve_window(t_all, window, float(t_all[0]), _finite(traj))
    after = mask & (t_all >= t_tr)
    if regime is None and not np.any(after):
        after = mask  # the window lies inside the transient: classify what is drawn
    regime = _regime_for(traj, p, regime, t_tr, after)
    a = _arrays(traj, mask)
    t = a["t"]

    s_o = 1e3 * _scalar(p.s_o)
    c_w = 1e3 * (_scalar(p.d_well) - _scalar(p.d_co_out)) / 2
    om = a["omega"]

    fig = Figure(figsize=(9.0, 11.0), layout="constrained")
    axs = fig.subplots(6, 1, sharex=True)
    ax_z, ax_p, ax_r, ax_th, ax_f, ax_t = axs
    kw = dict(color=_CURVE, lw=0.6, zorder=2)
    transient = t < t_tr
    for ax in axs:
        _shade(ax, t, transient, "transient")

    # z
    _shade(ax_z, t, a["p_b"] <= 0, "off_rock", "bit off rock (p_b ≤ 0)")
    _hline(ax_z, -s_o, _CRITICAL, "--", "z = −s_o")
    ax_z.plot(t, 1e3 * a["z"], **kw)
    _hline(ax_z, 0.0, _REFERENCE, ":", None)
    ax_z.set_ylabel("z (mm)", fontsize=_FONT)

    # φ̇ and Ω
    _shade(ax_p, t, a["phi_dot"] <= _STICK_TOL * om, "stuck", f"stuck (φ̇ ≤ {_STICK_TOL:g} Ω)")
    ax_p.plot(t, a["phi_dot"], label="bit φ̇", **kw)
    ax_p.plot(t, om, color=_TABLE, ls="-.", lw=1.1, label="table Ω(t)", zorder=3)
    _hline(ax_p, 0.0, _CRITICAL, "--", "φ̇ = 0")
    ax_p.set_ylabel("φ̇ (rad/s)", fontsize=_FONT)

    # r and the wall
    r_mm = 1e3 * a["r"]
    _shade(ax_r, t, r_mm > c_w, "wall", "wall contact (r > c_w)")
    ax_r.plot(t, r_mm, **kw)
    if _wall_visible(float(np.nanmax(r_mm)), c_w):
        _hline(ax_r, c_w, _CRITICAL, "--", f"wall r = c_w = {c_w:.1f} mm")
    else:
        _wall_note(ax_r, c_w, where="bottom")
    ax_r.set_ylabel("r (mm)", fontsize=_FONT)

    # θ̇
    ax_th.plot(t, a["theta_dot"], label="whirl θ̇", **kw)
    ax_th.plot(t, om, color=_TABLE, ls="-.", lw=1.1, label="Ω(t)", zorder=3)
    _hline(ax_th, 0.0, _CRITICAL, "--", "θ̇ = 0")
    ax_th.set_ylabel("θ̇ (rad/s)", fontsize=_FONT)
    _whirl_speed_limits(ax_th, a["theta_dot"], float(np.max(om)))

    # bit force and torque
    ax_f.plot(t, 1e-3 * a["F_ob"], **kw)
    _hline(ax_f, 1e-3 * float(np.mean(a["wob"])), _TABLE, "-.", "W_ob")
    ax_f.set_ylabel("F_ob (kN)", fontsize=_FONT)
    ax_t.plot(t, 1e-3 * a["T_ob"], **kw)
    ax_t.set_ylabel("T_ob (kN m)", fontsize=_FONT)
    ax_t.set_xlabel("time t (s)", fontsize=_FONT)
    ax_t.set_xlim(float(t[0]), float(t[-1]))

    for ax in axs:
        _style(ax)
        ax.yaxis.set_label_coords(-0.06, 0.5)  # aligned labels whatever the tick widths
    if np.any(transient):
        ax_z.plot([], [], color=_SHADE["transient"][0], alpha=0.8, lw=6,
                  label=f"transient (t < {t_tr:g} s)")
    for ax in axs:
        n = len(ax.get_legend_handles_labels()[0])
        if n:
            _headroom(ax, 0.25)
            _legend(ax, loc="upper right", ncol=n)

    head = title if title is not None else _default_title(p)
    fig.suptitle(f"{head}   [t = {lo:g}..{float(t[-1]):g} s]", fontsize=_FONT + 2)
    _regime_box(fig, regime)
    return fig


# =========================================================================== sweep figures
#
# Figures of a `jaxdrill.SweepResult` (`jd.sweep`): the paper's bifurcation diagrams
# (Figs. 5-11: the local maxima of a state variable after the transient against the swept
# parameter, with the critical vibrations marked along the axis) and RPM x WOB maps (the
# regime of every point as a category; heatmaps of severity metrics). Units as above;
# swept coordinates in user units: rpm in rev/min, W_ob in kN, lengths and diameters in m
# (diameters optionally in inches: `units={"d_well": "in"}`).

# variable -> (scale from SI, unit, axis label, panel name)
_PEAK_INFO = {
    "z": (1e3, "mm", "bit displacement z", "axial"),
    "z_dot": (1e3, "mm/s", "axial velocity ż", "axial"),
    "phi_dot": (1.0, "rad/s", "bit speed φ̇", "torsional"),
    "r": (1e3, "mm", "radial displacement r", "lateral"),
    "r_dot": (1e3, "mm/s", "radial velocity ṙ", "lateral"),
}

# Names of the swept coordinates on the axes (other fields: PARAMETER_INFO's description).
_COORD_NAMES = {
    "rpm": "rotary speed Ω",
    "wob": "weight on bit W_ob",
    "l_dp": "drill-pipe length l_dp",
    "l_bha": "BHA length l_BHA",
    "d_well": "well diameter D_w",
    "d_co_out": "collar outer diameter De_co",
    "d_co_in": "collar inner diameter Di_co",
    "d_dp_out": "drill-pipe outer diameter de_dp",
    "d_dp_in": "drill-pipe inner diameter di_dp",
    "e_o": "collar eccentricity e_o",
    "s_o": "rock irregularity s_o",
}
_LENGTH_UNITS = {"m": 1.0, "mm": 1e3, "in": 1 / 0.0254, "ft": 1 / 0.3048}

# Critical vibrations marked along the axis of a bifurcation diagram: one row each.
# flag -> (legend label, marker, colour). Whirl: open circle forward, filled backward.
_MARKS = {
    "bit_bounce": ("bit-bounce", "v", _SHADE["off_rock"][0]),
    "stick_slip": ("stick-slip", "s", _CRITICAL),
    "whirl": ("whirl", "o", _SHADE["wall"][0]),
}
_FAILED = "#9e9e9e"
_FAILED_HATCH = "xxx"
_OVERLAY_COLORS = (_CURVE, "#27ae60")  # first (e.g. up-sweep), second (down-sweep)
_ROW = 0.045  # height of one marker row, axes fraction
_TICK_EVERY_VALUE = 10  # maps with at most this many values on an axis tick each value

# Regime codes of `REGIME_NAMES` -> colour (bounce warm, stick-slip red, whirl purple/blue).
_REGIME_COLORS = {
    -1: "#bdbdbd",
    0: "#d4ecd0",
    1: "#f5b041",
    2: "#e74c3c",
    3: "#922b21",
    4: "#a38fd6",
    5: "#d98cb3",
    6: "#2e86c1",
    7: "#1a1a2e",
}

# metric -> (scale from SI, unit, label, colour map); fractions shown in %.
_METRIC_DISPLAY = {
    "off_rock_fraction": (100.0, "%", "time off the rock", "YlOrRd"),
    "min_z": (1e3, "mm", "minimum bit displacement z", "viridis"),
    "z_below_so": (1.0, "–", "paper's bit-bounce flag z < −s_o", "Greys"),
    "stuck_fraction": (100.0, "%", "time stuck", "YlOrRd"),
    "stick_slip_severity": (100.0, "%", "stick-slip severity (max φ̇ − min φ̇)/(2 mean φ̇)", "YlOrRd"),
    "min_phi_dot": (1.0, "rad/s", "minimum bit speed", "viridis"),
    "max_phi_dot": (1.0, "rad/s", "maximum bit speed", "viridis"),
    "mean_phi_dot": (1.0, "rad/s", "mean bit speed", "viridis"),
    "wall_contact_fraction": (100.0, "%", "time in wall contact", "Purples"),
    "max_r": (1e3, "mm", "maximum radial displacement r", "viridis"),
    "whirl_ratio": (1.0, "–", "whirl ratio mean θ̇/Ω in contact", "RdBu_r"),
    "mean_rop": (3600.0, "m/h", "mean ROP", "viridis"),
    "mean_rop_on_rock": (3600.0, "m/h", "mean ROP on the rock", "viridis"),
    "mean_torque": (1e-3, "kN m", "mean bit torque T_ob", "viridis"),
    "mse": (1e-6, "MPa", "mechanical specific energy (Teale)", "cividis"),
}


# ----------------------------------------------------------------------- sweep helpers


def _as_results(results) -> list:
    seq = [results] if isinstance(results, SweepResult) else list(results) if isinstance(results, (list, tuple)) else None
    if not seq:
        raise TypeError(
            f"`results` must be a jaxdrill.SweepResult or a non-empty list of them, got {type(results).__name__}."
        )
    for i, r in enumerate(seq):
        if not isinstance(r, SweepResult):
            raise TypeError(f"`results[{i}]` must be a jaxdrill.SweepResult, got {type(r).__name__}.")
    return seq


def _coord_scale(name: str, units: dict | None) -> tuple[float, str]:
    """(scale from SI, unit) of a swept field on an axis."""
    si_unit = PARAMETER_INFO[name][0] if name in PARAMETER_INFO else ""
    if name == "wob":
        options, default = {"kN": 1e-3, "N": 1.0}, "kN"
    elif name == "rpm":
        options, default = {"rev/min": 1.0, "rpm": 1.0}, "rev/min"
    elif si_unit == "m":
        options, default = _LENGTH_UNITS, "m"
    else:
        options, default = {si_unit: 1.0}, si_unit
    unit = (units or {}).get(name, default)
    if unit not in options:
        raise ValueError(f"`units[{name!r}]` must be one of {sorted(options)}, got {unit!r}.")
    return options[unit], unit


def _coord_label(name: str, units: dict | None) -> str:
    _, unit = _coord_scale(name, units)
    what = _COORD_NAMES.get(name)
    if what is None:
        what = f"{PARAMETER_INFO[name][2]} {name}" if name in PARAMETER_INFO else name
    return f"{what} ({unit})" if unit and unit != "-" else what


def _sweep_label(res: SweepResult) -> str:
    """"reset", or "previous (up-sweep)"/"previous (down-sweep)" (the paper's words)."""
    if res.meta.get("mode", "reset") != "continue":
        return "reset"
    axis = res.meta.get("axis") or res.dims[0]
    c = np.asarray(res.coords.get(axis, [0.0, 1.0]), float)
    up = (c[-1] >= c[0]) != bool(res.meta.get("reverse", False))
    return f"previous ({'up' if up else 'down'}-sweep)"


def _param(res: SweepResult, name: str):
    """The value of a DrillString field held fixed in the sweep (None if unknown)."""
    v = res.meta.get("params", {}).get(name)
    return None if v is None or isinstance(v, (list, str)) else float(v)


def _along(res: SweepResult, name: str):
    """Values (SI) of field `name` at each point of a 1-D sweep, or None if unknown."""
    if name in res.coords:
        return np.asarray(res.coords[name], float)
    v = _param(res, name)
    return None if v is None else np.full(res.shape[0], v)


def _fixed_text(res: SweepResult) -> str:
    """The operating point held fixed: l_dp, rpm, W_ob, D_w (those not swept)."""
    parts = []
    for name, fmt in (("l_dp", "l_dp = {:g} m"), ("rpm", "{:g} rpm"), ("wob", "W_ob = {:.2f} kN"),
                      ("d_well", "D_w = {:.4g} m ({:.4g} in)")):
        if name in res.coords:
            continue
        v = _param(res, name)
        if v is None:
            continue
        if name == "wob":
            parts.append(fmt.format(v / 1e3))
        elif name == "d_well":
            parts.append(fmt.format(v, v / 0.0254))
        else:
            parts.append(fmt.format(v))
    return ", ".join(parts)


def _run_text(res: SweepResult) -> str:
    cfg = res.meta.get("config", {})
    t1, tt = cfg.get("t1"), cfg.get("t_transient")
    if t1 is None:
        return ""
    return f"t1 = {t1:g} s, window t ≥ {tt:g} s"


def _wrap_title(text: str, width: int) -> str:
    """Break a title after "; " or ", " (greedy), so that lines fit `width` characters."""
    parts = re.split(r"(?<=[;,]) ", text)
    lines, cur = [], ""
    for part in parts:
        cand = part if not cur else cur + " " + part
        if cur and len(cand) > width:
            lines.append(cur)
            cur = part
        else:
            cur = cand
    lines.append(cur)
    return "\n".join(lines)


def _title_width(fig, fontsize) -> int:
    """Characters of a title at `fontsize` (pt) that fit the figure's width."""
    return max(20, int(0.92 * 72 * fig.get_figwidth() / (0.56 * fontsize)))


def _default_sweep_title(res: SweepResult, what: str, with_mode: bool = True) -> str:
    bits = [b for b in (_fixed_text(res), _run_text(res)) if b]
    mode = _sweep_label(res) if with_mode else ""
    head = what + (f", {mode}" if mode else "")
    return head + (": " + "; ".join(bits) if bits else "")


def select_sweep(result: SweepResult, **fixed) -> SweepResult:
    """The sub-sweep with some axes fixed, e.g. `select_sweep(res, wob=3)` (index 3 of the
    wob axis) or `select_sweep(res, wob=22.24e3)` (the wob value nearest 22.24 kN, SI).

    An `int` selects by index, a `float` by nearest value (SI units). The fixed axes are
    dropped; their values go into `meta["params"]` (so titles and reference lines use
    them) and are listed in `meta["selected"]`. Use it to draw a bifurcation diagram from
    a 2-D sweep.
    """
    _as_results(result)
    index, chosen = [], {}
    for d in result.dims:
        if d not in fixed:
            index.append(slice(None))
            continue
        v, c = fixed.pop(d), np.asarray(result.coords[d], float)
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise TypeError(f"`{d}` must be an index (int) or a value (float), got {v!r}.")
        if isinstance(v, (int, np.integer)):
            if not -len(c) <= v < len(c):
                raise ValueError(f"`{d}` index {v} out of range for an axis of {len(c)} values.")
            i = int(v) % len(c)
        else:
            i = int(np.argmin(np.abs(c - float(v))))
        index.append(i)
        chosen[d] = float(c[i])
    if fixed:
        raise ValueError(f"{sorted(fixed)} not swept; the sweep's axes are {list(result.dims)}.")
    ix = tuple(index)
    meta = dict(result.meta)
    meta["params"] = dict(meta.get("params", {}), **chosen)
    meta["selected"] = dict(meta.get("selected", {}), **chosen)
    return dataclasses.replace(
        result,
        coords={d: v for d, v in result.coords.items() if d not in chosen},
        flags={k: v[ix] for k, v in result.flags.items()},
        metrics={k: v[ix] for k, v in result.metrics.items()},
        peaks={k: v[ix] for k, v in result.peaks.items()},
        peak_counts={k: v[ix] for k, v in result.peak_counts.items()},
        result=result.result[ix],
        num_steps=result.num_steps[ix],
        y_final=result.y_final[ix],
        meta=meta,
    )


# ------------------------------------------------------------------ bifurcation diagrams


def _check_1d(res: SweepResult, i: int) -> str:
    if len(res.dims) != 1:
        extra = ", ".join(f"{d}=<index>" for d in res.dims[1:])
        raise ValueError(
            f"a bifurcation diagram needs a 1-D sweep, but `results[{i}]` sweeps {list(res.dims)} "
            f"(shape {res.shape}); select the other axes first, e.g. "
            f"`plots.select_sweep(result, {extra})`."
        )
    return res.dims[0]


def _check_variable(variable: str) -> None:
    if variable not in _PEAK_INFO:
        raise ValueError(f"`variable` must be one of {list(_PEAK_INFO)}, got {variable!r}.")


def _auto_layout(res_list) -> str:
    """Overlay an up-sweep and a down-sweep of the same axis; otherwise side by side."""
    if len(res_list) == 2 and all(r.meta.get("mode") == "continue" for r in res_list):
        a, b = (_sweep_label(r) for r in res_list)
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
        return [_sweep_label(r) for r in res_list]
    labels = [labels] if isinstance(labels, str) else list(labels)
    if len(labels) != len(res_list):
        raise ValueError(f"`labels` must have one entry per result ({len(res_list)}), got {len(labels)}.")
    return [str(s) for s in labels]


def _peak_points(res: SweepResult, variable: str, xscale: float):
    """(x, y) of every stored maximum, in plot units, NaN padding dropped."""
    scale = _PEAK_INFO[variable][0]
    c = np.asarray(res.coords[res.dims[0]], float) * xscale
    pk = np.asarray(res.peaks[variable], float) * scale
    x = np.repeat(c, pk.shape[-1])
    y = pk.reshape(-1)
    keep = np.isfinite(y)
    return x[keep], y[keep]


def _truncated(res: SweepResult, variable: str) -> bool:
    counts = np.asarray(res.peak_counts.get(variable, 0))
    return bool(np.any(counts > np.asarray(res.peaks[variable]).shape[-1]))


def _reference_lines(ax, res: SweepResult, variable: str, xscale: float, peak_max: float):
    """Critical levels of the variable, as a line over the swept axis if it varies."""
    dim = res.dims[0]
    x = np.asarray(res.coords[dim], float) * xscale
    order = np.argsort(x)

    def level(values, color, ls, label):
        if values is None:
            return
        v = np.asarray(values, float)
        if np.ptp(v) <= 1e-12 * max(abs(float(v[0])), 1.0):
            _hline(ax, float(v[0]), color, ls, label)
        else:
            ax.plot(x[order], v[order], color=color, ls=ls, lw=1.1, label=label, zorder=3)

    if variable == "z":
        s_o = _along(res, "s_o")
        level(np.zeros(len(x)), _REFERENCE, ":", None)
        if s_o is not None:
            level(-1e3 * s_o, _CRITICAL, "--", "z = −s_o (bit-bounce)")
    elif variable == "phi_dot":
        level(np.zeros(len(x)), _CRITICAL, "--", "φ̇ = 0 (stick)")
        rpm = _along(res, "rpm")
        if rpm is not None:
            level(rpm * 2 * math.pi / 60, _TABLE, "-.", "φ̇ = Ω")
    elif variable == "r":
        dw, dc = _along(res, "d_well"), _along(res, "d_co_out")
        if dw is not None and dc is not None:
            c_w = 1e3 * (dw - dc) / 2
            if math.isfinite(peak_max) and _wall_visible(peak_max, float(np.min(c_w))):
                level(c_w, _CRITICAL, "--", "r = c_w (wall)")
            else:  # named in the legend only: drawing it would flatten the data
                wall = f"{float(np.min(c_w)):.1f}" if np.ptp(c_w) < 1e-9 else \
                    f"{float(np.min(c_w)):.1f}..{float(np.max(c_w)):.1f}"
                ax.plot([], [], color=_CRITICAL, ls="--", lw=1.1, label=f"wall r = c_w = {wall} mm (off scale)")
    else:  # velocities
        level(np.zeros(len(x)), _REFERENCE, ":", None)


def _marker_rows(res_list) -> int:
    failed = any(np.any(r.failed) for r in res_list)
    return len(_MARKS) + int(failed)


def _set_bands(ax, lim, n_bottom: int, n_top: int):
    """Set the y range so that the data (`lim`) leaves `n_bottom` marker rows below and
    `n_top` above; returns the rows' centres (axes fraction), bottom and top."""
    lo, hi = lim
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        lo, hi = (lo - 1.0, lo + 1.0) if math.isfinite(lo) else (0.0, 1.0)
    b = n_bottom * _ROW + (0.012 if n_bottom else 0.0)
    t = n_top * _ROW + (0.012 if n_top else 0.0)
    span = (hi - lo) / (1.0 - b - t)
    ax.set_ylim(lo - b * span, hi + t * span)
    # No value ticks in the marker bands: they are not on the data scale.
    ticks = [v for v in ax.yaxis.get_major_locator().tick_values(lo, hi) if lo <= v <= hi]
    if len(ticks) >= 2:
        ax.set_yticks(ticks)
    kw = dict(color="#cfcfcf", lw=0.6, zorder=1)
    if n_bottom:
        ax.axhline(lo - 0.006 * span, **kw)
    if n_top:
        ax.axhline(hi + 0.006 * span, **kw)
    bottom = [(i + 0.5) * _ROW + 0.004 for i in range(n_bottom)]
    top = [1.0 - 0.004 - (i + 0.5) * _ROW for i in range(n_top)]
    return bottom, top


def _draw_marks(ax, res: SweepResult, xscale: float, rows) -> set:
    """The critical vibrations of each point as symbols on the rows (axes fraction y);
    returns the names of the marks drawn (for the legend)."""
    x = np.asarray(res.coords[res.dims[0]], float) * xscale
    tr = ax.get_xaxis_transform()
    drawn = set()
    ms = 4.2 if len(x) <= 80 else 3.0
    for row, (flag, (label, marker, color)) in zip(rows, _MARKS.items()):
        on = np.asarray(res.flags[flag], bool) & ~res.failed
        if flag == "whirl":
            back = on & np.asarray(res.flags.get("backward_whirl", np.zeros_like(on)), bool)
            fwd = on & ~back
            for mask, face, name in ((fwd, "white", "forward whirl"), (back, color, "backward whirl")):
                if np.any(mask):
                    ax.plot(x[mask], np.full(mask.sum(), row), ls="", marker=marker, ms=ms, mec=color,
                            mfc=face, mew=0.9, transform=tr, clip_on=False, zorder=4)
                    drawn.add(name)
        elif np.any(on):
            ax.plot(x[on], np.full(on.sum(), row), ls="", marker=marker, ms=ms, mec=color, mfc=color,
                    mew=0.6, transform=tr, clip_on=False, zorder=4)
            drawn.add(label)
    if len(rows) > len(_MARKS) and np.any(res.failed):
        f = res.failed
        ax.plot(x[f], np.full(f.sum(), rows[len(_MARKS)]), ls="", marker="x", ms=ms, mec=_FAILED,
                mew=1.0, transform=tr, clip_on=False, zorder=4)
        drawn.add("failed point")
    return drawn


def _mark_handles(drawn: set) -> list:
    out = []
    for name, marker, face, edge in (
        ("bit-bounce", "v", _MARKS["bit_bounce"][2], _MARKS["bit_bounce"][2]),
        ("stick-slip", "s", _CRITICAL, _CRITICAL),
        ("forward whirl", "o", "white", _MARKS["whirl"][2]),
        ("backward whirl", "o", _MARKS["whirl"][2], _MARKS["whirl"][2]),
        ("failed point", "x", _FAILED, _FAILED),
    ):
        if name in drawn:
            out.append(Line2D([], [], ls="", marker=marker, ms=5, mfc=face, mec=edge, label=name))
    return out


def _peaks_label(label, band, overlay) -> str:
    if overlay:
        return f"{label}, markers {'below' if band == 'bottom' else 'above'}"
    return "peaks"


def _peaks_title(res_list, variables) -> str:
    """Legend title: what the dots are, and how many maxima per point were kept if some
    point had more."""
    n_pk = min(np.asarray(r.peaks[v]).shape[-1] for r in res_list for v in variables)
    cut = any(_truncated(r, v) for r in res_list for v in variables)
    return "peaks: local maxima after the transient" + (f" (first {n_pk} per point)" if cut else "")


def _bifurcation_axes(axs_entries, variable, xlabel, xscale, show_ylabel=None):
    """Draw one row of bifurcation axes sharing a y range; returns the legend entries
    (handle, label) of the row, in drawing order.

    `axs_entries`: list of (ax, [(res, label, colour, band)]) where band is "bottom" or
    "top" (where the entry's critical-vibration markers go).
    """
    scale, unit, what, _ = _PEAK_INFO[variable]
    lims = []
    for ax, entries in axs_entries:
        overlay = len(entries) > 1
        peak_max = -math.inf
        for res, label, color, band in entries:
            x, y = _peak_points(res, variable, xscale)
            ax.plot(x, y, ls="", marker="o", ms=1.8 if overlay else 1.5, mew=0, color=color,
                    alpha=0.75 if overlay else 1.0, zorder=2,
                    label=_peaks_label(label, band, overlay))
            if y.size:
                peak_max = max(peak_max, float(np.max(y)))
        _reference_lines(ax, entries[0][0], variable, xscale, peak_max)
        ax.relim()
        ax.autoscale_view()
        lims.append(ax.get_ylim())
    lim = (min(l[0] for l in lims), max(l[1] for l in lims))
    drawn = set()
    for ax, entries in axs_entries:
        res_list = [e[0] for e in entries]
        n_rows = _marker_rows(res_list)
        bands = {e[3] for e in entries}
        bottom, top = _set_bands(ax, lim, n_rows if "bottom" in bands else 0, n_rows if "top" in bands else 0)
        for res, _, _, band in entries:
            drawn |= _draw_marks(ax, res, xscale, bottom if band == "bottom" else top)
        xs = np.concatenate([np.asarray(r.coords[r.dims[0]], float) for r in res_list]) * xscale
        pad = 0.02 * (xs.max() - xs.min()) if xs.max() > xs.min() else max(abs(xs.max()) * 0.05, 0.5)
        ax.set_xlim(xs.min() - pad, xs.max() + pad)
        _style(ax)
        ax.set_xlabel(xlabel, fontsize=_FONT)
        if show_ylabel is None or show_ylabel(ax):
            ax.set_ylabel(f"peaks of {what} ({unit})", fontsize=_FONT)
    entries = []
    for ax, _ in axs_entries:
        entries += zip(*ax.get_legend_handles_labels())
    return entries + [(h, h.get_label()) for h in _mark_handles(drawn)]


def _figure_legend(fig, entries, title=None):
    """One legend under the panels: unique labels, peaks first, then levels, then marks;
    as many columns as fit the figure's width."""
    handles, labels = _unique(entries)
    if not handles:
        return
    width_pt = 72 * fig.get_figwidth()
    per_col = 0.55 * (_FONT - 1) * max(len(s) for s in labels) + 40  # text + handle, in points
    ncol = max(1, min(4, len(handles), int(0.95 * width_pt // per_col)))
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=_FONT - 1,
               framealpha=0.9, handlelength=1.8, title=title, title_fontsize=_FONT - 1)


def _unique(entries):
    """Unique labelled entries; the tiny peak dots get a legible proxy."""
    seen, handles, labels = set(), [], []
    for h, lab in _sort_entries(entries):
        if not lab or lab.startswith("_") or lab in seen:
            continue
        seen.add(lab)
        if isinstance(h, Line2D) and h.get_linestyle() in ("None", "", " ") and h.get_marker() == "o" \
                and h.get_markersize() < 3:
            h = Line2D([], [], ls="", marker="o", ms=4, mew=0, color=h.get_color(), alpha=h.get_alpha())
        handles.append(h)
        labels.append(lab)
    return handles, labels


def _sort_entries(entries):
    """Peaks, then reference levels, then critical-vibration marks (stable)."""
    marks = {"bit-bounce", "stick-slip", "forward whirl", "backward whirl", "failed point"}

    def rank(e):
        lab = e[1]
        return 2 if lab in marks else 0 if (lab == "peaks" or ", markers " in lab) else 1

    return sorted(entries, key=rank)


def _entries(res_list, labels, layout):
    if layout == "overlay":
        return [[(r, lab, _OVERLAY_COLORS[i], ("bottom", "top")[i]) for i, (r, lab) in enumerate(zip(res_list, labels))]]
    return [[(r, lab, _CURVE, "bottom")] for r, lab in zip(res_list, labels)]


def _common_dim(res_list) -> str:
    dims = {_check_1d(r, i) for i, r in enumerate(res_list)}
    if len(dims) != 1:
        raise ValueError(f"all results must sweep the same field, got {sorted(dims)}.")
    return dims.pop()


def bifurcation(
    results,
    variable: str = "z",
    *,
    labels=None,
    ax=None,
    title: str | None = None,
    layout: str | None = None,
    units: dict | None = None,
) -> Figure:
    """Bifurcation diagram in the paper's style (Figs. 5-11): the local maxima of
    `variable` after the transient, as small dots, against the swept parameter.

    The critical vibrations of each point are marked along the horizontal axis, one row
    each: bit-bounce (▼), stick-slip (■), whirl (○ forward, ● backward) and failed points
    (×, only if any). The critical level of the variable is drawn: z = −s_o, φ̇ = 0 and
    φ̇ = Ω, the wall r = c_w (or a note when it is off scale).

    **Arguments**
    - `results`: a 1-D `SweepResult` or a list of them over the same field (e.g. reset and
      continue, or an up- and a down-sweep). For a 2-D sweep select the other axis first:
      `plots.select_sweep(res, wob=0)` (by index) or `wob=22.24e3` (nearest value).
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

    Returns the `matplotlib.figure.Figure`.
    """
    res_list = _as_results(results)
    _check_variable(variable)
    dim = _common_dim(res_list)
    layout = _check_layout(layout, res_list)
    labels = _check_labels(labels, res_list)
    xscale, _ = _coord_scale(dim, units)
    groups = _entries(res_list, labels, layout)

    if ax is None:
        ncol = len(groups)
        fig = Figure(figsize=(5.2 * ncol + 1.4, 5.0), layout="constrained")
        axs = np.atleast_1d(fig.subplots(1, ncol, sharey=True, squeeze=False)[0])
        own = True
    else:
        axs = np.atleast_1d(np.asarray(ax, dtype=object))
        if len(axs) != len(groups):
            raise ValueError(f"`ax` must hold {len(groups)} axes for layout {layout!r}, got {len(axs)}.")
        fig, own = axs[0].figure, False
    pairs = list(zip(axs, groups))
    entries = _bifurcation_axes(pairs, variable, _coord_label(dim, units), xscale,
                                show_ylabel=lambda a: a is axs[0])
    legend_title = _peaks_title(res_list, [variable])
    kind = _PEAK_INFO[variable][3]
    if layout == "side" and len(groups) > 1:
        for a, g in pairs:
            a.set_title(g[0][1], fontsize=_FONT + 1, loc="left")
    if own:
        _figure_legend(fig, entries, legend_title)
        head = title if title is not None else _default_sweep_title(
            res_list[0], f"Bifurcation diagram, {kind}", with_mode=len(groups) == 1 and layout == "side")
        fig.suptitle(_wrap_title(head, _title_width(fig, _FONT + 2)), fontsize=_FONT + 2)
    else:
        handles, labs = _unique(entries)
        axs[-1].legend(handles, labs, fontsize=_FONT - 1.5, framealpha=0.9, loc="best",
                       title=legend_title, title_fontsize=_FONT - 1.5)
        if title is not None:
            axs[0].set_title(title, fontsize=_FONT + 1, loc="left")
    return fig


def bifurcation_panels(
    results,
    variables=("z", "phi_dot", "r"),
    *,
    labels=None,
    title: str | None = None,
    layout: str | None = None,
    units: dict | None = None,
) -> Figure:
    """The paper's stacked bifurcation figure: one row per variable, (a) axial z (mm),
    (b) torsional φ̇ (rad/s), (c) lateral r (mm) by default; with two results (e.g. reset
    and previous) side by side in two columns sharing each row's y range, or overlaid
    for an up- and a down-sweep (`layout` as in `bifurcation`).

    `results`, `labels`, `layout`, `units` as in `bifurcation`; `variables` any of "z",
    "z_dot", "phi_dot", "r", "r_dot". Returns a `Figure` with len(variables) × columns axes.
    """
    res_list = _as_results(results)
    variables = [variables] if isinstance(variables, str) else list(variables)
    if not variables:
        raise ValueError("`variables` must name at least one of " + ", ".join(_PEAK_INFO) + ".")
    for v in variables:
        _check_variable(v)
    dim = _common_dim(res_list)
    layout = _check_layout(layout, res_list)
    labels = _check_labels(labels, res_list)
    xscale, _ = _coord_scale(dim, units)
    groups = _entries(res_list, labels, layout)
    ncol, nrow = len(groups), len(variables)

    fig = Figure(figsize=(5.2 * ncol + 1.4, 2.75 * nrow + 1.6), layout="constrained")
    axs = fig.subplots(nrow, ncol, sharex=True, squeeze=False)
    xlabel = _coord_label(dim, units)
    entries = []
    for i, v in enumerate(variables):
        row = list(axs[i])
        entries += _bifurcation_axes(list(zip(row, groups)), v, xlabel if i == nrow - 1 else "", xscale,
                                     show_ylabel=lambda a, first=row[0]: a is first)
        for j, a in enumerate(row):
            if j:
                a.tick_params(labelleft=False)
            name = f"({chr(ord('a') + i)}) {_PEAK_INFO[v][3]}"
            col = f", {groups[j][0][1]}" if layout == "side" and ncol > 1 else ""
            a.set_title(name + col, fontsize=_FONT + 1, loc="left")
    head = title if title is not None else _default_sweep_title(
        res_list[0], "Bifurcation diagrams", with_mode=ncol == 1 and layout == "side")
    _figure_legend(fig, entries, _peaks_title(res_list, variables))
    fig.suptitle(_wrap_title(head, _title_width(fig, _FONT + 2)), fontsize=_FONT + 2)
    return fig


# --------------------------------------------------------------------------- 2-D maps


def _edges(c: np.ndarray) -> np.ndarray:
    """Cell edges around sorted centres (midpoints; the end cells mirrored)."""
    if c.size == 1:
        w = 0.1 * abs(c[0]) if c[0] != 0 else 1.0
        return np.array([c[0] - w / 2, c[0] + w / 2])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


class _Grid2D:
    """The two axes of a 2-D sweep in plot units; `image(a)` arranges a grid-shaped array
    as (ny, nx) with both axes sorted increasing."""

    def __init__(self, res: SweepResult, x, y, units):
        if len(res.dims) != 2:
            hint = " (a 1-D sweep: use plots.bifurcation)" if len(res.dims) == 1 else \
                " (select axes first with plots.select_sweep)"
            raise ValueError(f"a map needs a 2-D sweep, got axes {list(res.dims)}{hint}.")
        dims = list(res.dims)
        if x is None and y is None:
            x, y = dims
        elif x is None:
            x = next(d for d in dims if d != y)
        elif y is None:
            y = next(d for d in dims if d != x)
        for name, v in (("x", x), ("y", y)):
            if v not in dims:
                raise ValueError(f"`{name}` must be one of the sweep's axes {dims}, got {v!r}.")
        if x == y:
            raise ValueError(f"`x` and `y` must differ, both are {x!r}.")
        self.x, self.y, self.units = x, y, units
        self.transpose = dims.index(x) == 0  # grid is (x, y): image wants (y, x)
        sx, _ = _coord_scale(x, units)
        sy, _ = _coord_scale(y, units)
        cx, cy = np.asarray(res.coords[x], float), np.asarray(res.coords[y], float)
        self.ox, self.oy = np.argsort(cx, kind="stable"), np.argsort(cy, kind="stable")
        self.cx, self.cy = cx[self.ox] * sx, cy[self.oy] * sy
        self.xe, self.ye = _edges(self.cx), _edges(self.cy)
        self.xlabel, self.ylabel = _coord_label(x, units), _coord_label(y, units)

    def image(self, a):
        a = np.asarray(a)
        a = a.T if self.transpose else a
        return a[np.ix_(self.oy, self.ox)]

    def axes(self, ax):
        ax.set_xlim(self.xe[0], self.xe[-1])
        ax.set_ylim(self.ye[0], self.ye[-1])
        ax.set_xlabel(self.xlabel, fontsize=_FONT)
        ax.set_ylabel(self.ylabel, fontsize=_FONT)
        ax.tick_params(labelsize=_FONT - 0.5, direction="out")
        # Coarse grids: ticks on the grid values (the end cells reach past them).
        if len(self.cx) <= _TICK_EVERY_VALUE:
            ax.set_xticks(self.cx, [f"{v:.4g}" for v in self.cx])
        if len(self.cy) <= _TICK_EVERY_VALUE:
            ax.set_yticks(self.cy, [f"{v:.4g}" for v in self.cy])


def _hatch_cells(ax, g: _Grid2D, mask) -> int:
    """Grey, hatched cells where `mask` (ny, nx) holds; returns how many."""
    iy, ix = np.nonzero(mask)
    if iy.size == 0:
        return 0
    rects = [Rectangle((g.xe[i], g.ye[j]), g.xe[i + 1] - g.xe[i], g.ye[j + 1] - g.ye[j]) for j, i in zip(iy, ix)]
    ax.add_collection(PatchCollection(rects, facecolor=_REGIME_COLORS[-1], edgecolor="#616161",
                                      hatch=_FAILED_HATCH, lw=0.0, zorder=3))
    return int(iy.size)


def _failed_patch(n: int, total: int) -> Patch:
    return Patch(facecolor=_REGIME_COLORS[-1], edgecolor="#616161", hatch=_FAILED_HATCH, lw=0.0,
                 label=f"{REGIME_NAMES[-1]} ({_pct(n, total)})")


def _pct(n: int, total: int) -> str:
    p = 100.0 * n / total if total else 0.0
    return f"{p:.0f} %" if p >= 1 or p == 0 else f"{p:.1f} %"


def regime_map(
    result: SweepResult,
    *,
    x: str | None = None,
    y: str | None = None,
    title: str | None = None,
    ax=None,
    units: dict | None = None,
    mark_backward: bool = True,
) -> Figure:
    """Categorical map of the critical vibrations over a 2-D sweep (e.g. rpm × wob): each
    cell coloured by its regime code (`jaxdrill.REGIME_NAMES`: the combination of
    bit-bounce, stick-slip and whirl; failed points grey and hatched). The legend lists
    only the categories present, with their share of the grid. Cells with backward whirl
    carry a white dot when `mark_backward`.

    **Arguments**
    - `result`: a 2-D `SweepResult` (select other axes of a larger one first).
    - `x`, `y`: which swept field goes on which axis (default: the first on x).
    - `title`: axes title (default the fixed operating point, mode and window).
    - `ax`: draw on this axes instead of a new figure.
    - `units`: e.g. `{"d_well": "in"}`; default rpm in rev/min, wob in kN, lengths in m.

    Returns the `Figure`.
    """
    _as_results(result)
    g = _Grid2D(result, x, y, units)
    codes = g.image(result.regime_code())
    total = codes.size
    if ax is None:
        fig = Figure(figsize=(8.4, 5.6), layout="constrained")
        ax = fig.subplots()
    else:
        fig = ax.figure
    keys = sorted(_REGIME_COLORS)
    cmap = ListedColormap([_REGIME_COLORS[k] for k in keys])
    norm = BoundaryNorm(np.arange(keys[0] - 0.5, keys[-1] + 1.0), cmap.N)
    ax.pcolormesh(g.xe, g.ye, codes.astype(float), cmap=cmap, norm=norm, shading="flat",
                  edgecolors="white" if max(codes.shape) <= 24 else "face", linewidth=0.3, zorder=1)
    n_failed = _hatch_cells(ax, g, codes == -1)
    handles = []
    for k in keys:
        n = int(np.sum(codes == k))
        if n == 0 or k == -1:
            continue
        handles.append(Patch(facecolor=_REGIME_COLORS[k], edgecolor="#9e9e9e", lw=0.5,
                             label=f"{REGIME_NAMES[k]} ({_pct(n, total)})"))
    if n_failed:
        handles.append(_failed_patch(n_failed, total))
    if mark_backward and "backward_whirl" in result.flags:
        back = g.image(result.flags["backward_whirl"]) & (codes >= 0)
        if np.any(back):
            iy, ix = np.nonzero(back)
            dot = dict(ls="", marker="o", mfc="white", mec="black", mew=0.8)  # seen on every colour
            ax.plot(g.cx[ix], g.cy[iy], ms=2.5 if total > 600 else 4.0, zorder=4, **dot)
            handles.append(Line2D([], [], ms=4.0, label=f"backward whirl ({_pct(int(back.sum()), total)})", **dot))
    g.axes(ax)
    ax.legend(handles=handles, title="critical vibrations", title_fontsize=_FONT, fontsize=_FONT - 0.5,
              loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, framealpha=0.95)
    head = title if title is not None else _default_sweep_title(result, "Regime map")
    ax.set_title(_wrap_title(head, _title_width(fig, _FONT + 1) * 2 // 3), fontsize=_FONT + 1)
    return fig


def _metric_display(name: str):
    if name not in _METRIC_DISPLAY:
        known = [k for k in _METRIC_DISPLAY]
        raise ValueError(f"unknown metric {name!r}; known: {known}.")
    return _METRIC_DISPLAY[name]


def severity_maps(
    result: SweepResult,
    metrics=("off_rock_fraction", "stick_slip_severity", "whirl_ratio", "mean_rop", "mse"),
    *,
    x: str | None = None,
    y: str | None = None,
    title: str | None = None,
    units: dict | None = None,
    ncols: int | None = None,
) -> Figure:
    """Heatmaps of severity metrics over a 2-D sweep, one panel each with a colour bar in
    display units: fractions and stick-slip severity in %, ROP in m/h, MSE in MPa (log
    scale when it spans more than a decade), whirl ratio θ̇/Ω signed around 0 (blue
    backward, red forward; light grey where the collars never touch the wall), lengths in
    mm, torque in kN m.

    Failed points are grey and hatched; values that are not finite at a successful point
    (MSE where ROP = 0) are light grey, as noted in the panel.

    **Arguments**
    - `result`: a 2-D `SweepResult`; `metrics`: names of `SweepResult.metrics`.
    - `x`, `y`, `units`: as in `regime_map`; `title`: figure title.
    - `ncols`: panels per row (default up to 3).

    Returns the `Figure`.
    """
    _as_results(result)
    metrics = [metrics] if isinstance(metrics, str) else list(metrics)
    if not metrics:
        raise ValueError("`metrics` must name at least one metric.")
    for m in metrics:
        _metric_display(m)
        if m not in result.metrics:
            raise ValueError(f"metric {m!r} is not in this result (it has {sorted(result.metrics)}).")
    g = _Grid2D(result, x, y, units)
    ncols = min(3, len(metrics)) if ncols is None else int(ncols)
    if ncols < 1:
        raise ValueError(f"`ncols` must be >= 1, got {ncols}.")
    nrows = math.ceil(len(metrics) / ncols)
    fig = Figure(figsize=(4.5 * ncols + 0.4, 3.7 * nrows + 0.7), layout="constrained")
    axs = fig.subplots(nrows, ncols, squeeze=False)
    failed = g.image(result.failed)
    for k, (ax, name) in enumerate(zip(axs.flat, metrics)):
        scale, unit, label, cmap_name = _metric_display(name)
        v = g.image(result.metrics[name]).astype(float) * scale
        if name == "whirl_ratio" and "wall_contact_fraction" in result.metrics:
            # 0 by convention without wall contact: no whirl to rate, so shown as "none".
            no_contact = g.image(result.metrics["wall_contact_fraction"]) == 0
            v = np.where(no_contact, np.nan, v)
        bad = ~np.isfinite(v) & ~failed
        data = np.ma.masked_invalid(v)
        cmap = matplotlib.colormaps[cmap_name].with_extremes(bad="#e6e6e6")
        finite = v[np.isfinite(v)]
        if name == "whirl_ratio":
            m = float(np.max(np.abs(finite))) if finite.size else 0.0
            m = m if m > 0 else 1.0
            norm = Normalize(-m, m)
        elif name == "mse" and finite.size and finite.min() > 0 and finite.max() / finite.min() > 10:
            norm = LogNorm(finite.min(), finite.max())
        elif finite.size and finite.max() > finite.min():
            norm = Normalize(finite.min(), finite.max())
        elif finite.size:
            c = float(finite[0])
            norm = Normalize(c - 0.5 if c == 0 else c * 0.95, c + 0.5 if c == 0 else c * 1.05)
            norm = Normalize(min(norm.vmin, norm.vmax), max(norm.vmin, norm.vmax))
        else:
            norm = Normalize(0.0, 1.0)
        mesh = ax.pcolormesh(g.xe, g.ye, data, cmap=cmap, norm=norm, shading="flat", zorder=1)
        n_failed = _hatch_cells(ax, g, failed)
        cb = fig.colorbar(mesh, ax=ax, pad=0.02, fraction=0.07)
        cb.set_label(f"{_short_metric(name)} ({unit})", fontsize=_FONT - 0.5)
        cb.ax.tick_params(which="both", labelsize=_FONT - 1)
        if isinstance(norm, LogNorm):  # 30, 100, 300 rather than 3×10¹, 10², 3×10²
            cb.ax.yaxis.set_major_formatter(LogFormatter(labelOnlyBase=False))
            cb.ax.yaxis.set_minor_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(2, 0.5)))
        g.axes(ax)
        ax.set_title(f"({chr(ord('a') + k)}) {label}", fontsize=_FONT, loc="left")
        notes = []
        if np.any(bad):
            why = {"mse": " (ROP = 0: MSE infinite)", "whirl_ratio": ""}.get(name, " (not finite)")
            notes.append(("light grey: no wall contact" if name == "whirl_ratio" else "light grey") + why)
        if n_failed:
            notes.append(f"hatched: failed ({n_failed})")
        if notes:
            ax.text(0.01, 0.01, "; ".join(notes), transform=ax.transAxes, ha="left", va="bottom",
                    fontsize=_FONT - 2, color="#424242", zorder=5,
                    bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.85))
    for ax in list(axs.flat)[len(metrics):]:
        fig.delaxes(ax)
    head = title if title is not None else _default_sweep_title(result, "Severity maps")
    fig.suptitle(_wrap_title(head, _title_width(fig, _FONT + 2)), fontsize=_FONT + 2)
    return fig


def _short_metric(name: str) -> str:
    return {
        "off_rock_fraction": "off rock", "stuck_fraction": "stuck", "wall_contact_fraction": "wall contact",
        "stick_slip_severity": "severity", "whirl_ratio": "θ̇/Ω", "mean_rop": "ROP", "mean_rop_on_rock": "ROP",
        "mse": "MSE", "min_z": "min z", "max_r": "max r", "mean_torque": "T_ob", "min_phi_dot": "min φ̇",
        "max_phi_dot": "max φ̇", "mean_phi_dot": "mean φ̇", "z_below_so": "z < −s_o",
    }.get(name, name)
