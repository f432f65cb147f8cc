"""`jd.axial_response`: the axial mode's linear forced response on the rock and the weight
on bit below which the bit must leave it (docs/model.md section 6b).

References: the steady state of m z̈ + c ż + k z = W + k_c s_o sin(ω t) solved here in
complex arithmetic (numpy); a simulation of a short string far from the boundary (the bit
stays on the rock, its z a least-squares fit on sin/cos(n_b φ) of the simulated φ); and a
short W_ob sweep across the predicted boundary W_c."""

import numpy as np
import pytest

import jaxdrill as jd


def _numpy_response(p):
    """Independent steady state: z = z_s + Im(A e^{iωt}) with A from the complex impedance."""
    c = jd.derive(p)
    k_a, m_a = float(c.k_a), float(c.m_a)
    om = float(p.n_b) * float(p.rpm) * 2 * np.pi / 60
    k = k_a + float(p.k_c)
    a = float(p.k_c) * float(p.s_o) / (k - m_a * om**2 + 1j * float(p.c_a) * om)
    swing = abs(a - float(p.s_o))  # p_b = z − s_o sin(ωt) swings by |A − s_o|
    return om, float(p.wob) / k, abs(a), swing, k * swing


@pytest.mark.parametrize("fields", [{}, {"l_dp": 5000.0, "rpm": 40.0, "wob": 88.96e3},
                                    {"rpm": 80.0, "c_a": 5e4, "s_o": 3e-3, "n_b": 5.0}])
def test_matches_complex_steady_state(fields):
    p = jd.presets["normal"].replace(**fields)
    r = jd.axial_response(p)
    om, z_s, amp, swing, w_c = _numpy_response(p)
    np.testing.assert_allclose([r.omega_f, r.z_s, r.amplitude, r.swing, r.w_critical], [om, z_s, amp, swing, w_c],
                               rtol=1e-12)
    assert bool(r.bounces) == (float(p.wob) < w_c)
    assert float(r.margin) == pytest.approx(swing / z_s - 1.0, rel=1e-12)


def test_batched_fields_and_type_check():
    p = jd.presets["normal"].replace(wob=np.array([10e3, 30e3, 60e3]))
    r = jd.axial_response(p)
    w_c = float(jd.axial_response(jd.presets["normal"]).w_critical)  # W_c does not depend on W_ob
    np.testing.assert_allclose(np.broadcast_to(r.w_critical, (3,)), w_c, rtol=1e-12)
    np.testing.assert_array_equal(np.asarray(r.bounces), np.asarray(p.wob) < w_c)
    with pytest.raises(TypeError):
        jd.axial_response({"wob": 1.0})


def test_simulated_bit_follows_the_linear_response():
    """500 m, Table 2 speed and load (W_ob = 3.2 W_c): the bit stays on the rock and z
    follows z_s + |A| sin(n_b φ + ψ), with the simulated φ (its speed varies by ±4 %)."""
    p = jd.presets["normal"].replace(l_dp=500.0)
    r = jd.axial_response(p)
    assert not bool(r.bounces)
    tr = jd.simulate(p, t1=200.0, ts=np.arange(150.0, 200.0, 0.005))
    z, phi = np.asarray(tr.z), np.asarray(tr.phi)
    assert np.asarray(tr.p_b).min() > 0  # on the rock throughout the window
    n = float(p.n_b)
    coef, *_ = np.linalg.lstsq(np.stack([np.ones_like(z), np.sin(n * phi), np.cos(n * phi)], 1), z, rcond=None)
    assert coef[0] == pytest.approx(float(r.z_s), rel=1e-3)
    assert np.hypot(coef[1], coef[2]) == pytest.approx(float(r.amplitude), rel=0.01)
    assert np.ptp(z) == pytest.approx(2 * float(r.amplitude), rel=0.05)  # peak-to-peak, with the torsional wobble


def test_bit_leaves_the_rock_below_the_boundary():
    """Below W_c the quiet state does not exist, so every start bounces; well above it the
    steady start drills on the rock. (Just above W_c the steady start may still bounce: the
    bouncing state coexists there, docs/model.md section 6b.)"""
    p = jd.presets["normal"].replace(l_dp=500.0)
    w_c = float(jd.axial_response(p).w_critical)
    res = jd.sweep(p, {"wob": w_c * np.array([0.9, 0.97, 1.5])}, t1=150.0, t_transient=75.0, start="steady",
                   progress=False)
    np.testing.assert_array_equal(res.flags["bit_bounce"], [True, True, False])
