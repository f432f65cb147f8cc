"""`jd.spectrum`, `jd.natural_frequencies` and the surface quantities of a `Trajectory`
(docs/model.md section 8).

References: a synthetic signal of known amplitudes and a direct DFT sum (the spectrum's
scaling); the coefficients table of docs/model.md section 4 (the natural frequencies); a
run whose equations are linear (the spectral peaks at the analytic frequencies); hand
formulas of k_t, k_a and finite differences of the saved velocities (eq. 3 and 4)."""

import math

import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill.solve.results import Trajectory

def _d4(v, h):
    """Fourth-order central difference of samples `v` at spacing `h` (drops two at each end)."""
    return (-v[4:] + 8 * v[3:-1] - 8 * v[1:-3] + v[:-4]) / (12 * h)


_OTHER = ("F_ob", "T_ob", "F_cr", "F_ct", "p_b", "omega", "wob", "rop")


def _synthetic(t, z):
    ys = np.zeros((t.size, 9))
    ys[:, 4] = z
    return Trajectory(t=t, ys=ys, result=np.asarray(0), stats={}, **{k: np.zeros_like(t) for k in _OTHER})


def test_amplitude_scaling_and_direct_dft():
    n, dt = 400, 0.05  # Δf = 0.05 Hz
    t = np.arange(n) * dt
    f1, f2 = 1.5, 4.0  # on bins 30 and 80
    z = 7.0 + 2.0 * np.sin(2 * np.pi * f1 * t) + 0.5 * np.cos(2 * np.pi * f2 * t + 0.3)
    spec = jd.spectrum(_synthetic(t, z), "z", t_transient=0.0)
    f, a = spec  # unpacks as a pair
    np.testing.assert_allclose(f, np.arange(n // 2 + 1) / (n * dt), rtol=1e-12)
    assert spec.resolution == pytest.approx(1 / (n * dt))
    assert a[30] == pytest.approx(2.0, rel=1e-10) and a[80] == pytest.approx(0.5, rel=1e-10)
    assert spec.peak() == pytest.approx(f1) and spec.peak(fmin=2.0) == pytest.approx(f2)
    assert a[0] < 1e-12  # the mean is removed
    # The definition in the docstring, as a direct sum (no FFT).
    k = np.arange(n)
    w = 0.5 * (1 - np.cos(2 * np.pi * k / n))
    x = z - z.mean()
    direct = np.abs(np.exp(-2j * np.pi * np.outer(np.arange(n // 2 + 1), k) / n) @ (w * x)) / w.sum()
    direct[1:-1] *= 2
    np.testing.assert_allclose(a, direct, rtol=1e-9, atol=1e-12)
    # An array over t is accepted as the variable; the window starts at t_transient.
    late = jd.spectrum(_synthetic(t, z), 3.0 * z, t_transient=10.0)
    assert late.frequency.size == 101 and late.peak() == pytest.approx(f1)


def test_bad_arguments():
    t = np.arange(100) * 0.1
    tr = _synthetic(t, np.sin(t))
    with pytest.raises(ValueError, match="variable"):
        jd.spectrum(tr, "nosuch")
    with pytest.raises(ValueError, match="shape"):
        jd.spectrum(tr, np.zeros(5))
    with pytest.raises(ValueError, match="save times"):
        jd.spectrum(tr, "z", t_transient=9.5)
    with pytest.raises(ValueError, match="uniformly spaced"):
        jd.spectrum(_synthetic(np.sort(np.r_[t, 0.05]), np.zeros(101)), "z", 0.0)
    with pytest.raises(ValueError, match="not finite"):
        jd.spectrum(_synthetic(t, np.where(t > 5, np.nan, 0.0)), "z", 0.0)
    with pytest.raises(TypeError, match="Trajectory"):
        jd.spectrum(np.zeros(3), "z")


def test_natural_frequencies_from_the_coefficient_table():
    # docs/model.md section 4's derived values at the defaults (independent numbers).
    m_a, J, k_a, k_t, m_l = 159990.2465, 861.06465, 815040.07, 1769.6991, 119367.6144
    nf = jd.natural_frequencies(jd.DrillString())
    two_pi = 2 * math.pi
    assert float(nf.axial_free) == pytest.approx(math.sqrt(k_a / m_a) / two_pi, rel=1e-6)
    assert float(nf.axial_rock) == pytest.approx(math.sqrt((k_a + 2.5e7) / m_a) / two_pi, rel=1e-6)
    assert float(nf.torsional) == pytest.approx(math.sqrt(k_t / J) / two_pi, rel=1e-6)
    # Section 2: k_r ≈ 1.43e4 N/m at the bit load of steady drilling (ω_n ≈ 0.35 rad/s).
    assert float(nf.lateral) == pytest.approx(math.sqrt(1.43e4 / m_l) / two_pi, rel=5e-3)
    # The consistent form buckles the 300 m BHA: no lateral frequency.
    assert math.isnan(float(jd.natural_frequencies(jd.DrillString(lateral_stiffness="consistent")).lateral))
    batch = jd.natural_frequencies(jd.DrillString(l_dp=np.array([2000.0, 8000.0])))
    # k_t ∝ 1/l_dp; J grows with l_dp (eq. 16), so the torsional frequency falls.
    assert batch.torsional.shape == (2,) and batch.torsional[1] < batch.torsional[0] / 2


@pytest.fixture(scope="module")
def linear_run():
    """A run whose equations are linear: no friction or cutting torque (μ_e = μ_d = ζ = 0:
    T_ob = 0), a flat rock (s_o = 0) that the bit never leaves, no eccentricity (e_o = 0)
    and the collars far from the wall. Then eq. 3 is m_a z̈ + c_a ż + (k_a + k_c) z = W_ob,
    eq. 4 is J φ̈ + c_t φ̇ + k_t (φ − Ω t) = 0 and eq. 1-2 are m_l ẍ = −k_r x − c_h V ẋ with a
    constant k_r (the drag is quadratic, about 1e-4 of the spring force here). Started out
    of balance in z, φ̇ and x, each oscillates at its own natural frequency."""
    p = jd.DrillString(mu_e=0.0, mu_d=0.0, zeta=0.0, e_o=0.0, s_o=0.0, start="rest")
    y0 = np.array(jd.initial_state(p))  # z at the balance W_ob/(k_a + k_c), φ̇ = 0 while Ω = π rad/s
    y0[4] *= 1.3
    y0[0] = 1e-3
    t1 = 200.0  # Δf = 0.005 Hz, 9 % of the lateral frequency
    return jd.simulate(p, t1=t1, y0=y0, ts=np.linspace(0.0, t1, 1001)), p


def test_linear_peaks_at_the_natural_frequencies(linear_run):
    tr, p = linear_run
    assert tr.success
    assert float(np.min(tr.p_b)) > 0 and float(np.max(tr.r)) < 0.01  # on the rock, off the wall: linear
    nf = jd.natural_frequencies(p)
    for variable, mode in (("z", "axial_rock"), ("phi_dot", "torsional"), ("x", "lateral")):
        spec = jd.spectrum(tr, variable, t_transient=0.0)
        f_n = float(getattr(nf, mode))
        assert abs(spec.peak() - f_n) <= spec.resolution, (variable, spec.peak(), f_n, spec.resolution)


def test_surface_torque_and_top_force_by_hand(linear_run):
    tr, p = linear_run
    k_t = float(p.G) * math.pi * (float(p.d_dp_out) ** 4 - float(p.d_dp_in) ** 4) / (32 * float(p.l_dp))  # eq. 18
    k_a = float(p.E) * math.pi * (float(p.d_dp_out) ** 2 - float(p.d_dp_in) ** 2) / (4 * float(p.l_dp))  # eq. 17
    np.testing.assert_allclose(tr.surface_torque(p), k_t * (np.asarray(tr.phi_rt) - np.asarray(tr.phi)), rtol=1e-12)
    np.testing.assert_allclose(tr.top_force(p), k_a * np.asarray(tr.z), rtol=1e-12)
    np.testing.assert_allclose(tr.surface_wob(p), np.asarray(tr.wob) - k_a * np.asarray(tr.z), rtol=1e-12)
    # Linear eq. 4 (T_ob = 0, e_o = 0): k_t (φ_rt − φ) = J φ̈ + c_t φ̇, with φ̈ by finite differences.
    c = jd.derive(p)
    h = float(tr.t[1] - tr.t[0])
    expected = float(c.J) * _d4(np.asarray(tr.phi_dot), h) + float(c.c_t) * np.asarray(tr.phi_dot)[2:-2]
    ts = np.asarray(tr.surface_torque(p))[2:-2]
    np.testing.assert_allclose(ts, expected, atol=0.01 * np.ptp(ts))
    with pytest.raises(TypeError, match="DrillString"):
        tr.surface_torque({"k_t": 1.0})


@pytest.fixture(scope="module")
def fine_run():
    # The run of test_plots.py/test_cli.py (one compilation serves all three files): the bit
    # bounces, so F_ob switches on and off.
    p = jd.presets["bounce_whirl"].replace(wob=50e3, start="steady")
    return jd.simulate(p, t1=10.0), p


def test_surface_quantities_obey_eq_3_and_4(fine_run):
    tr, p = fine_run
    c = jd.derive(p)
    h = float(tr.t[1] - tr.t[0])
    inner = slice(2, -2)
    # Finite differences are exact to O(h⁴) only where the contact does not switch inside
    # the five-point stencil (F_ob has a kink where the bit leaves or meets the rock).
    s = np.sign(np.asarray(tr.p_b))
    smooth = np.all([s[k:s.size - 4 + k] == s[2:-2] for k in range(5)], axis=0)
    assert 0.5 < smooth.mean() < 1.0  # the bit bounces: both branches of the contact are checked
    z_dot, phi_dot = np.asarray(tr.z_dot), np.asarray(tr.phi_dot)
    # eq. 3: W_ob − k_a z = F_ob + m_a z̈ + c_a ż.
    rhs = np.asarray(tr.F_ob)[inner] + float(c.m_a) * _d4(z_dot, h) + float(p.c_a) * z_dot[inner]
    swing = np.ptp(np.asarray(tr.top_force(p)))
    assert swing > 1e3  # the top force moves by kN: the check below is not trivially met
    np.testing.assert_allclose(np.asarray(tr.surface_wob(p))[inner][smooth], rhs[smooth], atol=5e-3 * swing)
    # eq. 4: k_t (φ_rt − φ) = T_ob + J φ̈ + c_t φ̇ less the drag and wall torques, which
    # are about 1 N m here (no wall contact, small orbit).
    rhs = np.asarray(tr.T_ob)[inner] + float(c.J) * _d4(phi_dot, h) + float(c.c_t) * phi_dot[inner]
    ts = np.asarray(tr.surface_torque(p))[inner]
    np.testing.assert_allclose(ts[smooth], rhs[smooth], atol=0.02 * np.ptp(ts))
