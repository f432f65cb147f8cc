"""Amplitude spectra of one run: the bit displacement z and the bit speed φ̇, with the
model's natural frequencies and the rotary excitations marked (docs/model.md section 8).

Data flow: check the inputs, take the spectra over t ≥ `t_transient`
(`jaxdrill.analysis.spectrum`: mean removed, Hann window, amplitude scaling), the natural
frequencies of the parameters (`natural_frequencies`) and the table frequencies of the
window, then draw. Units drawn: frequency in Hz, z amplitude in mm, φ̇ amplitude in rad/s.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..analysis.regime import default_t_transient
from ..analysis.spectrum import natural_frequencies, spectrum
from ..model import DrillString
from ..solve.results import Trajectory
from .style import CURVE, FONT, REFERENCE, TABLE, check_run, run_title, scalar, style_axes

__all__ = ["spectra", "marked_frequencies"]

# The marked frequencies: key -> (label, colour, line style).
_MARKS = {
    "axial_free": ("axial, bit off rock √(k_a/m_a)/2π", "#d35400", ":"),
    "axial_rock": ("axial, bit on rock √((k_a+k_c)/m_a)/2π", "#c0392b", "--"),
    "torsional": ("torsional √(k_t/J)/2π", "#8e44ad", "--"),
    "lateral": ("lateral √(k_r/m_l)/2π", "#1e8449", "--"),
    "table": ("table Ω/2π", TABLE, "-."),
    "lobes": ("bit lobes n_b Ω/2π", TABLE, ":"),
}
# With a distributed pipe (docs/model.md section 10) the first of the chain's modes.
_PIPE_LABELS = {"axial_free": "axial, bit off rock, first pipe mode", "axial_rock": "axial, bit on rock, first pipe mode",
                "torsional": "torsional, first pipe mode"}
_FMAX_MARGIN = 1.5  # default fmax: this times the highest marked frequency


def marked_frequencies(p: DrillString, omega_mean: float) -> dict[str, float]:
    """The frequencies (Hz) that `spectra` marks: the natural frequencies of `p`
    (`natural_frequencies`; the lateral one is NaN for a buckled BHA) and the table's
    rotation Ω/2π and bit-lobe passing n_b Ω/2π at the mean table speed `omega_mean`
    (rad/s). With a distributed pipe, the first mode of each of the chain's."""
    nf = natural_frequencies(p)
    out = {k: scalar(v if np.ndim(v) == 0 else np.asarray(v)[0]) for k, v in nf._asdict().items()}
    out["table"] = omega_mean / (2 * math.pi)
    out["lobes"] = scalar(p.n_b) * omega_mean / (2 * math.pi)
    return out


def _analysed_window(t, t_transient, window) -> tuple[float, float]:
    """(t_start, t_end) in s of the analysed data: `window`, else t ≥ `t_transient` (default
    the package's min(100 s, half the run), counted from the first save time)."""
    if window is None:
        if t_transient is None:
            return float(t[0]) + default_t_transient(float(t[-1]) - float(t[0])), float(t[-1])
        return float(t_transient), float(t[-1])
    try:
        lo, hi = (float(v) for v in window)
    except (TypeError, ValueError):
        raise ValueError(f"`window` must be a pair (t_start, t_end) in s, got {window!r}.") from None
    if not (lo < hi):
        raise ValueError(f"`window` must have t_start < t_end, got {window!r}.")
    return lo, hi


def _highest_frequency(fmax, marks, spec) -> float:
    """The highest frequency drawn (Hz): `fmax` checked, or a margin above the highest
    marked frequency; at most the Nyquist frequency of `spec`."""
    nyquist = float(spec.frequency[-1])
    if fmax is None:
        return min(nyquist, _FMAX_MARGIN * max(v for v in marks.values() if math.isfinite(v)))
    fmax = float(fmax)
    if not (math.isfinite(fmax) and fmax > spec.resolution):
        raise ValueError(f"`fmax` must be a frequency above the resolution {spec.resolution:g} Hz, got {fmax!r}.")
    return min(fmax, nyquist)


def _amplitudes(ax_z, ax_p, spec_z, spec_p, fmax):
    """The two amplitude curves, z in mm and φ̇ in rad/s, for 0 < f ≤ fmax (Hz)."""
    f = np.asarray(spec_z.frequency)
    sel = (f > 0) & (f <= fmax)  # f = 0 holds the removed mean: nothing to draw on a log axis
    ax_z.plot(f[sel], 1e3 * np.asarray(spec_z.amplitude)[sel], color=CURVE, lw=0.8, zorder=2)
    ax_p.plot(f[sel], np.asarray(spec_p.amplitude)[sel], color=CURVE, lw=0.8, zorder=2)
    ax_z.set_ylabel("amplitude of z (mm)", fontsize=FONT)
    ax_p.set_ylabel("amplitude of φ̇ (rad/s)", fontsize=FONT)
    ax_p.set_xlabel("frequency f (Hz)", fontsize=FONT)


def _frequency_marks(axes, marks, fmax, pipe: bool = False):
    """A vertical line on every axes at each marked frequency up to `fmax` (Hz); returns the
    legend handles and the notes on the marks not drawn (none, or above fmax). `pipe`: the
    marks of a distributed pipe's first modes."""
    handles, notes = [], []
    for key, (label, color, ls) in _MARKS.items():
        label = _PIPE_LABELS.get(key, label) if pipe else label
        v = marks[key]
        if not math.isfinite(v):
            notes.append("lateral: none (k_r ≤ 0, buckled BHA)")
            continue
        if v > fmax:
            notes.append(f"{key.replace('_', ' ')} {v:.3g} Hz above fmax")
            continue
        for ax in axes:
            ax.axvline(v, color=color, ls=ls, lw=1.1, zorder=3, gid=key)
        handles.append(Line2D([], [], color=color, ls=ls, lw=1.1, label=f"{label} = {v:.3g} Hz"))
    return handles, notes


def _spectrum_decorations(fig, ax_z, ax_p, fmax, handles, notes):
    """Log amplitude axes, panel names, the notes and one legend under the panels."""
    for ax, letter, name in ((ax_z, "a", "axial: bit displacement z"), (ax_p, "b", "torsional: bit speed φ̇")):
        ax.set_yscale("log")
        style_axes(ax)
        ax.set_title(f"({letter}) {name}", fontsize=FONT + 1, loc="left")
    ax_p.set_xlim(0.0, fmax)
    if notes:
        ax_z.text(0.99, 0.97, "; ".join(notes), transform=ax_z.transAxes, ha="right", va="top",
                  fontsize=FONT - 1.5, color=REFERENCE)
    fig.legend(handles=handles, loc="outside lower center", ncol=2, fontsize=FONT - 1, framealpha=0.9)


def spectra(
    traj: Trajectory,
    p: DrillString,
    *,
    t_transient: float | None = None,
    fmax: float | None = None,
    title: str | None = None,
    window: tuple[float, float] | None = None,
) -> Figure:
    """Amplitude spectra of z (mm) and φ̇ (rad/s) after the transient, on a log scale,
    with vertical lines at the natural frequencies (axial off and on the rock, torsional,
    lateral: `jaxdrill.analysis.natural_frequencies`) and at the table's Ω/2π and the
    lobes' n_b Ω/2π (mean Ω of the window).

    **Arguments**

    - `traj`, `p`: a single run on a uniform save grid and its parameters.
    - `t_transient`: start of the analysed window in s; default min(100 s, half the run).
    - `fmax` (Hz): the highest frequency drawn; default 1.5 times the highest marked
      frequency, at most the Nyquist frequency 1/(2Δt).
    - `title`: first line of the figure title; default the operating point.
    - `window`: `(t_start, t_end)` in s; overrides `t_transient` as the analysed window.

    The frequency resolution Δf = 1/(window length) is printed in the title: a peak is
    located to within Δf. Returns a `matplotlib.figure.Figure` with two axes sharing the
    frequency axis.
    """
    t = check_run(traj, p)
    lo, hi = _analysed_window(t, t_transient, window)
    spec_z = spectrum(traj, "z", lo, t_end=hi)
    spec_p = spectrum(traj, "phi_dot", lo, t_end=hi)
    inside = (t >= lo) & (t <= hi)
    marks = marked_frequencies(p, float(np.mean(np.asarray(traj.omega)[inside])))
    fmax = _highest_frequency(fmax, marks, spec_z)

    fig = Figure(figsize=(9.0, 6.6), layout="constrained")
    ax_z, ax_p = fig.subplots(2, 1, sharex=True)
    _amplitudes(ax_z, ax_p, spec_z, spec_p, fmax)
    handles, notes = _frequency_marks((ax_z, ax_p), marks, fmax, pipe=p.pipe_segments > 0)
    _spectrum_decorations(fig, ax_z, ax_p, fmax, handles, notes)
    t_win = t[inside]
    head = title if title is not None else run_title(p)
    fig.suptitle(f"{head}   [Hann window, t = {t_win[0]:g}..{t_win[-1]:g} s, Δf = {spec_z.resolution:.3g} Hz]",
                 fontsize=FONT + 2)
    return fig
