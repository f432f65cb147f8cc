"""Physical invariants of the model (issue 2, "Physical invariants").

1. With no unbalance (e_o = 0) and the collars at rest at the well centre, nothing drives
   the lateral motion: x = y = ẋ = ẏ = 0 is invariant, exactly (to the bit).
2. With, in addition, the bit off the rock (F_ob = T_ob = 0), the axial and torsional
   equations are two linear damped oscillators and their energy balance closes.

The runs use the same static configuration as the reference comparisons (Dopri8, rtol
1e-12, atol 1e-14, explicit y0, `N_SAVE` save times), so they reuse the compiled solve.
"""

import warnings

import numpy as np
import pytest
from scipy.integrate import cumulative_simpson

import jaxdrill as jd

from conftest import N_SAVE, PIN, TIGHT, save_grid


def _no_unbalance(**kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # ROP <= 0 when wob = 0
        return jd.presets["normal"].replace(e_o=0.0, **PIN, **kw)


@pytest.mark.parametrize(
    "stiffness, contact",
    [("paper", "exact"), ("consistent", "exact"), ("paper", "smooth")],
)
def test_lateral_motion_stays_exactly_zero(stiffness, contact):
    # "consistent" stiffness makes k_r < 0 (buckled BHA): the centre is then an unstable
    # equilibrium, but an exactly centred state still has no force to leave it.
    p = _no_unbalance(lateral_stiffness=stiffness)
    y0 = np.asarray(jd.initial_state(p)).copy()
    y0[:4] = 0.0
    tr = jd.simulate(p, t1=5.0, ts=save_grid(), y0=y0, contact=contact, **TIGHT)
    assert tr.success, tr.message
    for name in ("x", "y", "x_dot", "y_dot", "r", "r_dot", "theta_dot", "F_cr", "F_ct"):
        assert np.all(np.asarray(getattr(tr, name)) == 0.0), name
    # The axial and torsional motion is not trivial (the bit drills and oscillates).
    assert float(np.ptp(np.asarray(tr.z))) > 1e-4
    assert float(np.ptp(np.asarray(tr.phi_dot))) > 1e-2
    assert float(np.max(np.asarray(tr.F_ob))) > 0


# The energy balance. Off the rock, with e_o = 0 and no lateral motion, the equations are
#
#   m_a z̈ = W_ob − c_a ż − k_a z                         (axial, F_ob = 0)
#   J φ̈  = − c_t φ̇ − k_t (φ − φ_rt),   φ̇_rt = Ω          (torsion, T_ob = 0, no lateral)
#
# Multiply the first by ż and the second by φ̇, and use
#   d/dt ½ k_t (φ − φ_rt)² = k_t (φ − φ_rt)(φ̇ − Ω):
#
#   d/dt [½ m_a ż² + ½ k_a z² + ½ J φ̇² + ½ k_t (φ − φ_rt)²]
#       = W_ob ż − c_a ż² − c_t φ̇² − k_t (φ − φ_rt) Ω.
#
# The last term is the power the rotary table puts in through the pipe spring: the table
# torque on the pipe is −k_t (φ − φ_rt) (positive when the bit lags, φ < φ_rt) and it turns
# at Ω. (Writing it as + k_t (φ − φ_rt) Ω has the wrong sign.)


def _energy_run():
    p = _no_unbalance(wob=0.0)
    # Bit 2 mm above the rock (z < 0 is up) and moving up at 0.1 m/s: the free axial
    # oscillation (ω_a = sqrt(k_a/m_a) ≈ 2.26 rad/s, amplitude ≈ 4.4 cm about z = 0) stays
    # above z = −s_o for about 1.37 s. The drill string is twisted (φ − φ_rt = −1 rad) and
    # turning at 0.5 rad/s, so the table spring and the damper both do real work.
    y0 = np.array([0.0, 0.0, 0.0, 0.0, -2e-3, -0.1, -1.0, 0.5, 0.0])
    t1 = 1.2
    ts = save_grid(t1=t1, n=N_SAVE)
    tr = jd.simulate(p, t1=t1, ts=ts, y0=y0, **TIGHT)
    assert tr.success, tr.message
    return p, tr


def test_energy_balance_off_the_rock_closes():
    p, tr = _energy_run()
    c = jd.derive(p)
    # The premise: the bit never touches the rock (with a margin) and nothing moves laterally.
    assert np.all(np.asarray(tr.F_ob) == 0.0) and np.all(np.asarray(tr.T_ob) == 0.0)
    assert float(np.max(np.asarray(tr.p_b))) < -1e-4
    assert np.all(np.asarray(tr.r) == 0.0)

    z, zd = np.asarray(tr.z), np.asarray(tr.z_dot)
    phi, phid, phi_rt = np.asarray(tr.phi), np.asarray(tr.phi_dot), np.asarray(tr.phi_rt)
    t, om, wob = np.asarray(tr.t), np.asarray(tr.omega), np.asarray(tr.wob)
    m_a, k_a, J, k_t, c_t = (float(v) for v in (c.m_a, c.k_a, c.J, c.k_t, c.c_t))
    c_a = float(p.c_a)

    tw = phi - phi_rt
    energy = 0.5 * m_a * zd**2 + 0.5 * k_a * z**2 + 0.5 * J * phid**2 + 0.5 * k_t * tw**2
    power = wob * zd - c_a * zd**2 - c_t * phid**2 - k_t * tw * om
    work = np.concatenate([[0.0], cumulative_simpson(power, x=t)])
    residual = energy - energy[0] - work

    # Tolerance. Scale: the energies exchanged, max(E) + ∫|P| dt (≈ 1e3 J here).
    # - Solver: rtol 1e-12 on states of this size gives energy errors ~1e-11 relative.
    # - Quadrature: composite Simpson on a 2.4 ms grid; the power is a combination of
    #   oscillations at ≤ ~4.5 rad/s (twice the axial frequency), so the error is
    #   ~ T h^4 max|P''''| / 180 ~ 1e-10 relative.
    # Measured: ~3e-11. 1e-9 relative leaves a factor ~30 over that, and is far below the
    # size of any wrong term: the damping works are ~1e-3 of the scale (so a 1e-5 relative
    # error in c_a or c_t would show), the table-spring work ~0.5 of it.
    scale = float(np.max(energy) + np.sum(np.abs(power)) * (t[1] - t[0]))
    assert np.max(np.abs(residual)) <= 1e-9 * scale, np.max(np.abs(residual)) / scale

    # Every term matters at this tolerance (so the check is not vacuous).
    for term in (c_a * zd**2, c_t * phid**2, k_t * tw * om):
        assert abs(float(np.trapezoid(term, t))) > 1e-4 * scale
    # ... and the opposite sign of the table-spring power does not balance.
    wrong = energy - energy[0] - np.concatenate(
        [[0.0], cumulative_simpson(power + 2 * k_t * tw * om, x=t)]
    )
    assert np.max(np.abs(wrong)) > 1e-2 * scale


def test_energy_balance_axial_with_constant_wob_term():
    """The W_ob ż term, checked on the axial equation alone (the torsion does not see W_ob).

    Off the rock with W_ob > 0 the axial equation is m_a z̈ = W_ob − c_a ż − k_a z. The bit
    cannot be kept off the rock for long with W_ob > 0 in this model, so the balance is
    checked over the first 0.3 s of a run started well above the rock."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        p = jd.presets["normal"].replace(e_o=0.0, wob=20e3, **PIN)
    y0 = np.array([0.0, 0.0, 0.0, 0.0, -0.02, 0.0, -1.0, 0.5, 0.0])
    ts = save_grid(t1=0.3, n=N_SAVE)
    tr = jd.simulate(p, t1=0.3, ts=ts, y0=y0, **TIGHT)
    assert tr.success and np.all(np.asarray(tr.F_ob) == 0.0)
    c = jd.derive(p)
    m_a, k_a, c_a = float(c.m_a), float(c.k_a), float(p.c_a)
    t, z, zd = np.asarray(tr.t), np.asarray(tr.z), np.asarray(tr.z_dot)
    energy = 0.5 * m_a * zd**2 + 0.5 * k_a * z**2
    power = 20e3 * zd - c_a * zd**2
    work = np.concatenate([[0.0], cumulative_simpson(power, x=t)])
    scale = float(np.max(energy) + np.sum(np.abs(power)) * (t[1] - t[0]))
    assert np.max(np.abs(energy - energy[0] - work)) <= 1e-9 * scale
    assert abs(float(np.trapezoid(20e3 * zd, t))) > 0.1 * scale  # the W_ob term is large
