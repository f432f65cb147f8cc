"""Amplitude spectra of a run and the model's linear natural frequencies
(docs/model.md section 8).

`spectrum(traj, "z")` is the one-sided amplitude spectrum of one saved variable over the
window after the transient: mean removed, periodic Hann window, scaled so that a sinusoid
of amplitude A whose frequency falls on a bin shows a peak of height A. The save times
must be uniform (the default save grid of `simulate` is every 0.01 s).

`natural_frequencies(p)` gives the undamped natural frequencies f = sqrt(k/m)/(2π) (Hz) of
the model's axial, torsional and lateral equations with their own stiffness and mass (or
inertia) terms, linearised about static drilling; `jaxdrill.plots.spectra` marks them on
the spectra of z and φ̇.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from ..model.coefficients import derive
from ..model.params import DrillString, static_lateral_stiffness
from ..solve.results import Trajectory
from .regime import default_t_transient

__all__ = ["Spectrum", "spectrum", "NaturalFrequencies", "natural_frequencies", "chain_modes", "SPECTRUM_VARIABLES"]

# Named arrays of a Trajectory that `spectrum` accepts by name (`Trajectory.to_dict`).
SPECTRUM_VARIABLES = ("x", "y", "x_dot", "y_dot", "z", "z_dot", "phi", "phi_dot", "phi_rt", "r", "theta",
                      "r_dot", "theta_dot", "F_ob", "T_ob", "F_cr", "F_ct", "p_b", "omega", "wob", "rop")
"""The `Trajectory` arrays `spectrum` takes by name (SI units; any other array over `traj.t`
may be given instead)."""
# Save times count as uniform when every step is within this fraction of the mean step
# (a linspace grid in float64 deviates by ~1e-13; a non-uniform grid by far more).
_UNIFORM_RTOL = 1e-6


class Spectrum(NamedTuple):
    """One-sided amplitude spectrum: `frequency` (Hz, 0 to the Nyquist frequency in steps of
    `resolution` = 1/(n Δt)) and `amplitude` (unit of the variable: a sinusoid of amplitude
    A at a bin frequency gives A). Unpacks as `f, a = spectrum(...)`."""

    frequency: Any
    amplitude: Any

    @property
    def resolution(self) -> float:
        """Δf = 1/(n Δt) (Hz), the bin spacing: the accuracy of a peak frequency."""
        return float(self.frequency[1] - self.frequency[0])

    def peak(self, fmin: float = 0.0, fmax: float = math.inf) -> float:
        """The frequency (Hz) of the largest amplitude in fmin < f ≤ fmax (the mean, f = 0,
        is never a peak)."""
        f = np.asarray(self.frequency)
        sel = (f > max(fmin, 0.0)) & (f <= fmax)
        if not np.any(sel):
            raise ValueError(f"no frequency bin in ({fmin!r}, {fmax!r}] Hz (bins 0..{f[-1]:g} Hz).")
        return float(f[sel][np.argmax(np.asarray(self.amplitude)[sel])])


def _samples(traj, variable):
    if isinstance(variable, str):
        if variable not in SPECTRUM_VARIABLES:
            raise ValueError(f"`variable` must be one of {', '.join(SPECTRUM_VARIABLES)} or an array over `traj.t`, "
                             f"got {variable!r}.")
        return np.asarray(getattr(traj, variable), float)
    x = np.asarray(variable, float)
    n = np.shape(traj.t)[0]
    if x.shape != (n,):
        raise ValueError(f"`variable` as an array must have the shape of `traj.t`, ({n},), but has shape {x.shape}.")
    return x


def spectrum(traj: Trajectory, variable, t_transient: float | None = None, *, t_end: float | None = None) -> Spectrum:
    """The amplitude spectrum of `variable` over the save times `t_transient` ≤ t ≤ `t_end`.

    **Arguments**

    - `traj`: a single (unbatched) run saved on a uniform time grid.
    - `variable`: a name among `SPECTRUM_VARIABLES` (`"z"`, `"phi_dot"`, `"x"`, ...) or an
      array over `traj.t` (e.g. `traj.surface_torque(p)`).
    - `t_transient` (s): start of the analysed window; default `t[0]` + min(100 s, half
      the run), the package's one default (`default_t_transient`).
    - `t_end` (s): end of the window; default the end of the run.

    With n samples x_k at spacing Δt, mean x̄ and the periodic Hann window
    w_k = ½ (1 − cos(2π k/n)), the amplitude at f_j = j/(n Δt), j = 0 .. ⌊n/2⌋, is

        A_j = c_j |Σ_k w_k (x_k − x̄) e^(−2πi jk/n)| / Σ_k w_k,   c_j = 2 (c_0 = 1; c_{n/2} = 1)

    Returns a `Spectrum` (frequencies in Hz, amplitudes in the unit of the variable).
    Raises `ValueError` if the run is batched, the save times are not uniform, fewer than
    8 samples lie in the window or any of them is not finite (a failed solve).
    """
    if not isinstance(traj, Trajectory):
        raise TypeError(f"`traj` must be a jaxdrill.Trajectory, got {type(traj).__name__}.")
    t = np.asarray(traj.t, float)
    if t.ndim != 1:
        raise ValueError(f"`traj` must be a single (unbatched) trajectory, but `traj.t` has shape {t.shape}.")
    x = _samples(traj, variable)
    if t_transient is None:
        t_transient = float(t[0]) + default_t_transient(float(t[-1]) - float(t[0]))
    t_transient = float(t_transient)
    t_end = float(t[-1]) if t_end is None else float(t_end)
    if not (math.isfinite(t_transient) and math.isfinite(t_end)):
        raise ValueError(f"`t_transient` and `t_end` must be finite, got {t_transient!r} and {t_end!r}.")
    sel = (t >= t_transient) & (t <= t_end)
    n = int(np.count_nonzero(sel))
    if n < 8:
        raise ValueError(f"the window t = {t_transient:g}..{t_end:g} s (`t_transient`, `t_end`) holds {n} save times "
                         f"(at least 8 are needed; the run covers {t[0]:g}..{t[-1]:g} s).")
    t, x = t[sel], x[sel]
    dt = np.diff(t)
    step = float(np.mean(dt))
    if not (step > 0 and np.max(np.abs(dt - step)) <= _UNIFORM_RTOL * step):
        raise ValueError(f"`traj.t` must be uniformly spaced for a spectrum, but its steps range over "
                         f"{dt.min():.6g}..{dt.max():.6g} s in the window (simulate with uniform `ts`).")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"`{variable if isinstance(variable, str) else 'variable'}` is not finite in the window "
                         "(the solve failed; see `traj.message`).")
    w = 0.5 * (1.0 - np.cos(2.0 * np.pi * np.arange(n) / n))
    amp = np.abs(np.fft.rfft(w * (x - np.mean(x)))) / np.sum(w)
    # One-sided: every bin but f = 0 (and the Nyquist bin of an even n) also holds the
    # negative frequency's half of the power.
    amp[1:] *= 2.0
    if n % 2 == 0:
        amp[-1] /= 2.0
    return Spectrum(np.fft.rfftfreq(n, step), amp)


class NaturalFrequencies(NamedTuple):
    """Undamped natural frequencies (Hz) of the linearised equations of docs/model.md
    section 2, with the coefficients of eq. 14-19 (section 8 gives the derivation):

    - `axial_free`: sqrt(k_a/m_a)/(2π), eq. 3 with the bit off the rock (F_ob = 0);
    - `axial_rock`: sqrt((k_a + k_c)/m_a)/(2π), eq. 3 with the bit on the rock, eq. 5
      F_ob = k_c (z − s_o sin(n_b φ)) (the lobes enter as forcing, not stiffness);
    - `torsional`: sqrt(k_t/J)/(2π), eq. 4 (the bit torque enters as a load);
    - `lateral`: sqrt(k_r/m_l)/(2π), eq. 1-2 with k_r of eq. 19 at the static bit load
      F_ob = k_c W_ob/(k_a + k_c), T_ob = T₀ of section 5; NaN where k_r ≤ 0 (a buckled BHA,
      e.g. `lateral_stiffness="consistent"` at the defaults).

    With a distributed pipe (`pipe_segments` N ≥ 1, docs/model.md section 10) `axial_free`,
    `axial_rock` and `torsional` are the chain's N modes, ascending, shape (..., N): the
    undamped linearised chain of section 10 with the table fixed (φ_0 = u_0 = 0), the bit
    free (torsion, `axial_free`) or on the rock (`axial_rock`: k_c at the bit). They tend
    to the continuous pipe's, the roots of (kL) tan(kL) = pipe/BHA inertia (or mass), with
    the error falling as 1/N² (docs/model.md section 10).
    """

    axial_free: Any
    axial_rock: Any
    torsional: Any
    lateral: Any


def natural_frequencies(p: DrillString) -> NaturalFrequencies:
    """The axial, torsional and lateral natural frequencies (Hz) of `p` (`NaturalFrequencies`;
    docs/model.md section 8; with a distributed pipe the chain's modes, section 10). Works on
    batched parameters and under jit. Raises `TypeError` if `p` is not a `DrillString`."""
    if not isinstance(p, DrillString):
        raise TypeError(f"`p` must be a jaxdrill.DrillString, got {type(p).__name__}.")
    c = derive(p)
    two_pi = 2.0 * jnp.pi
    # eq. 19 at the static drilling state (the bit on the rock at the balance z_s of section
    # 5, turning with the table): the model's one formula, also behind the buckling check.
    k_r = static_lateral_stiffness(p)
    lateral = jnp.where(k_r > 0, jnp.sqrt(jnp.where(k_r > 0, k_r, 1.0) / c.m_l), jnp.nan) / two_pi
    if c.pipe is not None:
        k, n = c.pipe, p.pipe_segments
        return NaturalFrequencies(
            axial_free=chain_modes(k.k_a_seg, k.m_node, c.m_a, n),
            axial_rock=chain_modes(k.k_a_seg, k.m_node, c.m_a, n, k_end=p.k_c),
            torsional=chain_modes(k.k_t_seg, k.J_node, c.J, n),
            lateral=lateral,
        )
    return NaturalFrequencies(
        axial_free=jnp.sqrt(c.k_a / c.m_a) / two_pi,
        axial_rock=jnp.sqrt((c.k_a + p.k_c) / c.m_a) / two_pi,
        torsional=jnp.sqrt(c.k_t / c.J) / two_pi,
        lateral=lateral,
    )


def chain_modes(k_seg, m_node, m_end, n: int, k_end=0.0):
    """Natural frequencies (Hz, ascending, shape (..., n)) of a chain of `n` springs `k_seg`
    from a fixed top through n−1 nodes of mass `m_node` to an end mass `m_end` held by a
    spring `k_end` to ground (the rock; 0: free): K v = ω² M v, solved as the symmetric
    M^-1/2 K M^-1/2 (any consistent units: N/m and kg, or N m/rad and kg m²)."""
    k_seg, m_node, m_end, k_end = jnp.broadcast_arrays(*(jnp.asarray(v, jnp.float64) for v in
                                                         (k_seg, m_node, m_end, k_end)))
    eye = jnp.eye(n)
    tri = 2.0 * eye - jnp.eye(n, k=1) - jnp.eye(n, k=-1)
    tri = tri.at[n - 1, n - 1].set(1.0)  # the end node hangs from one spring only
    end = jnp.zeros((n, n)).at[n - 1, n - 1].set(1.0)
    K = k_seg[..., None, None] * tri + k_end[..., None, None] * end
    m = jnp.where(jnp.arange(n) == n - 1, m_end[..., None], m_node[..., None])  # (..., n)
    s = 1.0 / jnp.sqrt(m)
    w2 = jnp.linalg.eigvalsh(s[..., :, None] * K * s[..., None, :])
    return jnp.sqrt(jnp.maximum(w2, 0.0)) / (2.0 * jnp.pi)
