"""Self-checks of the oracle's distributed drill pipe (tests/reference_model.py, written from
docs/model.md section 10; numpy/SciPy only, nothing of jaxdrill): the continuous pipe's
frequencies, the chain's second-order convergence to them, energy conservation without
damping, the torsional wave's arrival at the bit, N = 1 against the lumped vector field, the
top drive (and Z-Torque) on the pipe, and the start states.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import reference_model as rm

PIN = dict(eps=100.0, tau=10.0)  # docs/model.md section 5: pinned against a change of defaults


def _blocks(s, N):
    """The four pipe blocks (phi, phi_dot, u, u_dot) of a state: its last 4 (N - 1) numbers."""
    M = N - 1
    tail = np.asarray(s)[len(s) - 4 * M:]
    return tail[:M], tail[M:2 * M], tail[2 * M:3 * M], tail[3 * M:]


def test_continuous_frequencies_at_5000_m():
    p = rm.params(l_dp=5000.0, **PIN)
    np.testing.assert_allclose(rm.continuous_frequencies(p, 3, "torsional"), [0.1183, 0.3800, 0.6709], rtol=1e-3)
    np.testing.assert_allclose(rm.continuous_frequencies(p, 3, "axial"), [0.1890, 0.6158, 1.0948], rtol=1e-3)
    # each root solves (kL) tan(kL) = pipe/BHA inside its bracket (j pi, (j + 1/2) pi)
    q, d = rm.derived_pipe(p, 1), rm.derived(p)
    c = math.sqrt(p["G"] / p["rho"])
    kL = 2 * math.pi * rm.continuous_frequencies(p, 5, "torsional") * p["l_dp"] / c
    ratio = p["rho"] * q["J_p"] * p["l_dp"] / q["J_col"]
    np.testing.assert_allclose(kL * np.tan(kL), ratio, rtol=1e-10)
    assert np.all((kL > np.arange(5) * math.pi) & (kL < (np.arange(5) + 0.5) * math.pi))
    c = math.sqrt(p["E"] / p["rho"])
    kL = 2 * math.pi * rm.continuous_frequencies(p, 5, "axial") * p["l_dp"] / c
    np.testing.assert_allclose(kL * np.tan(kL), p["rho"] * q["A_p"] * p["l_dp"] / (d["m_bha"] + d["m_ad"]),
                               rtol=1e-10)


@pytest.mark.parametrize("kind", ["torsional", "axial"])
def test_chain_converges_at_second_order(kind):
    p = rm.params(l_dp=5000.0, **PIN)
    exact = rm.continuous_frequencies(p, 3, kind)
    err = {N: np.abs(rm.chain_frequencies(p, N, kind)[:3] / exact - 1.0) for N in (10, 20, 40, 80)}
    for N in (10, 20, 40):
        assert np.all(err[2 * N] < err[N] / 3.5), (N, err[N], err[2 * N])
    order = np.log2(err[20] / err[40])  # measured 1.9999, 1.9989, 1.9975 (torsion and axial alike)
    assert np.all((order >= 1.8) & (order <= 2.2)), order
    assert np.all(err[80] < 4e-4)
    f = rm.chain_frequencies(p, 40, kind)
    assert f.shape == (40,) and np.all(np.diff(f) > 0) and f[0] > 0


def test_energy_is_conserved_without_damping_or_contact():
    # No damping (mu_fl = 0: c_t = c_pt = 0; c_a = c_a_pipe = 0), no rock (W_ob = 0, s_o = 0
    # and a negligible k_c, so that the bit's torque and spring do no work even where z > 0),
    # no lateral motion (e_o = 0 and the collars at rest in the centre stay there), the table
    # all but still (rpm 1e-12: its work over 20 s is ~1e-13 of the energy).
    p = rm.params(mu_fl=0.0, c_a=0.0, wob=0.0, s_o=0.0, e_o=0.0, rpm=1e-12, k_c=1e-12, **PIN)
    N, M = 10, 9
    rng = np.random.default_rng(0)
    y0 = rm.initial_state_pipe(p, N, "rest")
    y0[4:8] = rng.normal(scale=[1e-3, 1e-2, 0.5, 1.0])
    y0[9:] = np.concatenate([rng.normal(scale=0.5, size=M), rng.normal(scale=1.0, size=M),
                             rng.normal(scale=1e-3, size=M), rng.normal(scale=1e-2, size=M)])
    ts = np.linspace(0.0, 20.0, 201)
    sol = solve_ivp(rm.make_rhs_pipe(p, N), (0.0, 20.0), y0, method="DOP853", t_eval=ts, rtol=1e-12, atol=1e-14)
    assert sol.success
    E = rm.pipe_energy(p, N, sol.y)
    assert E.shape == ts.shape and E[0] > 0
    assert np.max(np.abs(E / E[0] - 1.0)) < 1e-8  # measured 3.7e-13
    assert np.all(sol.y[:4] == 0.0)  # the collars never moved (so the wall was never touched)
    # the single-state form agrees with the array form, and damping does dissipate
    assert rm.pipe_energy(p, N, y0) == pytest.approx(E[0], rel=1e-14)
    q = rm.params(c_a=0.0, wob=0.0, s_o=0.0, e_o=0.0, rpm=1e-12, k_c=1e-12, **PIN)  # mu_fl back at 0.2
    sol = solve_ivp(rm.make_rhs_pipe(q, N, c_a_pipe=10.0), (0.0, 5.0), y0, method="DOP853", rtol=1e-10, atol=1e-12)
    assert rm.pipe_energy(q, N, sol.y[:, -1]) < 0.99 * rm.pipe_energy(q, N, y0)


def test_torsional_wave_reaches_the_bit_after_L_over_c():
    # docs/model.md section 10: from rest, no rock (W_ob = 0, s_o = 0), no lateral forcing
    # (e_o = 0), the table stepping to 60 rpm. The bit is still until the wave arrives at L/c
    # (measured 1.0e-5 Omega at 0.9 L/c), then accelerates towards 2 Omega (a step reflected at
    # a nearly free end) with the time constant J_b/Z = 0.56 s of the BHA inertia on the pipe's
    # impedance: 2 Omega (1 - exp(-(t - L/c) Z/J_b)) gives 0.49 Omega at 1.1 L/c and 0.86 Omega
    # at 1.2 L/c (measured 0.489, 0.859), and the chain follows it within 0.032 Omega over
    # 1.3-2.8 L/c (the pipe's damping and the chain's dispersion). Below 2 Omega until the
    # reflection from the table returns at 3 L/c (measured max 1.959 Omega up to 2.9 L/c).
    p = rm.params(l_dp=5000.0, wob=0.0, s_o=0.0, e_o=0.0, rpm=60.0, **PIN)
    N = 100
    q = rm.derived_pipe(p, N)
    omega = rm.derived(p)["omega"]
    T = p["l_dp"] / math.sqrt(p["G"] / p["rho"])  # L/c = 1.586 s
    Z = math.pi / 32 * (p["d_dp_out"] ** 4 - p["d_dp_in"] ** 4) * math.sqrt(p["G"] * p["rho"])
    ts = np.linspace(0.0, 2.9 * T, 291)  # 0.01 L/c apart
    sol = solve_ivp(rm.make_rhs_pipe(p, N), (0.0, ts[-1]), rm.initial_state_pipe(p, N, "rest"),
                    method="DOP853", t_eval=ts, rtol=1e-8, atol=1e-10)
    assert sol.success
    w = sol.y[7] / omega
    assert np.all(sol.y[:6] == 0.0)  # the bit never touches the rock, the collars never move
    assert np.max(np.abs(w[ts <= 0.9 * T])) < 0.01
    assert np.interp(1.2 * T, ts, w) > 0.5
    lag = 2.0 * (1.0 - np.exp(-np.clip(ts - T, 0.0, None) * Z / q["J"]))
    late = (ts >= 1.3 * T) & (ts <= 2.8 * T)
    assert np.max(np.abs(w - lag)[late]) < 0.05
    assert 1.9 < np.max(w) < 2.0
    # the lumped pipe's bit instead moves at once: 0.28 Omega after 1 s (0.63 L/c)
    lumped = solve_ivp(rm.make_rhs(p), (0.0, 1.0), rm.initial_state(p, "rest"), method="DOP853",
                       rtol=1e-10, atol=1e-12)
    assert lumped.y[7, -1] / omega == pytest.approx(0.28, abs=0.01)


def _probe_states(p, y0, n, rng):
    """Random states about y0 (9 BHA numbers first): the bit on and off the rock, the
    collars in and out of wall contact, the bit turning both ways."""
    d = rm.derived(p)
    out = []
    for k in range(n):
        y = np.array(y0, dtype=float)
        y[:9] += rng.normal(scale=[5e-3, 5e-3, 0.1, 0.1, 2e-3, 0.02, 1.0, 2.0, 1.0])
        if k % 3 == 1:  # on the wall
            th = rng.uniform(0, 2 * math.pi)
            y[0], y[1] = (d["c_w"] + rng.uniform(0, 3e-3)) * np.array([math.cos(th), math.sin(th)])
        out.append(y)
    return out


@pytest.mark.parametrize("stiffness", ["paper", "consistent"])
def test_one_segment_is_the_lumped_model_with_half_the_pipe(stiffness):
    c_a_pipe = 7.0
    p = rm.params(lateral_stiffness=stiffness, **PIN)
    d, q = rm.derived(p), rm.derived_pipe(p, 1, c_a_pipe)
    assert q["k_te"] == pytest.approx(d["k_t"], rel=1e-14) and q["k_ae"] == pytest.approx(d["k_a"], rel=1e-14)
    # the lumped model with J = J_col + J_e/2, m_a = m_bha + m_ad + m_e/2, c_t + c_pt l_dp/2, c_a + c_pa l_dp/2
    lumped = rm.make_rhs(rm.params(lateral_stiffness=stiffness, c_a=p["c_a"] + c_a_pipe * p["l_dp"] / 2, **PIN),
                         overrides={"J": q["J_col"] + q["J_e"] / 2, "m_a": d["m_bha"] + d["m_ad"] + q["m_e"] / 2,
                                    "c_t": d["c_t"] + q["c_pt"] * p["l_dp"] / 2})
    pipe = rm.make_rhs_pipe(p, 1, c_a_pipe=c_a_pipe)
    rng = np.random.default_rng(5)
    ys = _probe_states(p, rm.initial_state(p), 20, rng)
    got = np.stack([pipe(0.3, y) for y in ys])
    want = np.stack([lumped(0.3, y) for y in ys])
    assert got.shape == (20, 9)
    scale = np.max(np.abs(want), axis=0)  # per component, over the probes
    assert np.all(np.abs(got - want) <= 1e-12 * np.abs(want) + 1e-12 * scale), np.max(np.abs(got - want) / scale)
    F = [rm.forces(y, p) for y in ys]
    assert any(f["F_ob"] > 0 for f in F) and any(f["F_ob"] == 0 for f in F) and any(f["F_cr"] > 0 for f in F)
    # overrides leave the default lumped field as it was, and reject unknown names
    y = ys[0]
    assert rm.make_rhs(p, overrides={})(0.0, y) == rm.make_rhs(p)(0.0, y)
    with pytest.raises(KeyError):
        rm.make_rhs(p, overrides={"nope": 1.0})


def test_top_drive_and_ztorque_on_the_pipe():
    p = rm.params(l_dp=5000.0, **PIN)
    N, M = 5, 4
    q, omega = rm.derived_pipe(p, N), rm.derived(p)["omega"]
    td = rm.top_drive_gains(p, "soft_speed")
    j_td, k_p, k_i, t_max = td
    rng = np.random.default_rng(7)
    base = rm.initial_state_pipe(p, N)
    y = np.concatenate([base[:9], [omega + 0.3, base[8] + 2.0], base[9:]])
    y[:9] = _probe_states(p, y[:9], 1, rng)[0]
    y[11:] += rng.normal(scale=0.1, size=4 * M)
    ds = rm.make_rhs_pipe(p, N, td=td)(0.3, y)
    assert ds.shape == (11 + 4 * M,)
    T_m = float(np.clip(k_p * (omega - y[9]) + k_i * y[10], 0.0, t_max))
    assert 0.0 < T_m < t_max
    assert ds[8] == y[9]
    assert ds[9] == pytest.approx((T_m - q["k_te"] * (y[8] - y[11])) / j_td, rel=1e-13)
    assert ds[10] == pytest.approx(omega - y[9], rel=1e-14)
    # the BHA and the chain are those of the prescribed table at the same phi_rt
    plain = rm.make_rhs_pipe(p, N)(0.3, np.concatenate([y[:9], y[11:]]))
    np.testing.assert_array_equal(ds[:8], plain[:8])
    np.testing.assert_array_equal(ds[11:], plain[9:])
    # Z-Torque: the same pipe torque through the filters, the set-point lowered by (T_f - S)/z
    zt = (1123.0, 5.0, 0.1)
    yz = np.concatenate([y[:11], [900.0, 700.0], y[11:]])
    dz = rm.make_rhs_pipe(p, N, td=td, ztorque=zt)(0.3, yz)
    T_p = q["k_te"] * (y[8] - y[11])
    target = omega - (900.0 - 700.0) / zt[0]
    T_m = float(np.clip(k_p * (target - y[9]) + k_i * y[10], 0.0, t_max))
    np.testing.assert_allclose(dz[9:13], [(T_m - T_p) / j_td, target - y[9], (T_p - 900.0) / zt[2],
                                          (900.0 - 700.0) / zt[1]], rtol=1e-13)
    np.testing.assert_array_equal(dz[13:], plain[9:])
    # N = 1: the pipe torque is k_te (phi_rt - phi)
    y1 = np.concatenate([y[:9], y[9:11]])
    d1 = rm.make_rhs_pipe(p, 1, td=td)(0.3, y1)
    T_m = float(np.clip(k_p * (omega - y[9]) + k_i * y[10], 0.0, t_max))
    assert d1[9] == pytest.approx((T_m - rm.derived_pipe(p, 1)["k_te"] * (y[8] - y[6])) / j_td, rel=1e-13)
    with pytest.raises(ValueError):
        rm.make_rhs_pipe(p, N, ztorque=zt)


@pytest.mark.parametrize("N", [1, 2, 20])
def test_start_states(N):
    p = rm.params(l_dp=5000.0, **PIN)
    d, q = rm.derived(p), rm.derived_pipe(p, N)
    M = N - 1
    td, zt = rm.top_drive_gains(p, "stiff"), (1123.0, 5.0, 0.1)
    lumped = rm.initial_state(p)
    T0 = -d["k_t"] * lumped[6]
    z_s = p["wob"] / (d["k_a"] + p["k_c"])
    y = rm.initial_state_pipe(p, N)
    assert y.shape == (9 + 4 * M,)
    np.testing.assert_array_equal(y[[0, 1, 2, 3, 6, 7, 8]], lumped[[0, 1, 2, 3, 6, 7, 8]])
    A = p["k_c"] * p["s_o"] / (d["k_a"] + p["k_c"] - q["m_a"] * (p["n_b"] * d["omega"]) ** 2)
    A = min(max(A, -10 * p["s_o"]), 10 * p["s_o"])  # N = 1 at 5000 m, 30 rpm: clipped (near resonance)
    assert y[4] == pytest.approx(z_s + A * math.sin(p["n_b"] * y[6]), rel=1e-14)
    ph, phd, u, ud = _blocks(y, N)
    i = np.arange(1, N)
    np.testing.assert_allclose(ph, -i * T0 / q["k_te"], rtol=1e-14)
    np.testing.assert_allclose(u, i * z_s / N, rtol=1e-14)
    assert np.all(phd == d["omega"]) and np.all(ud == 0.0)
    # the pipe carries T0 and the static stretch uniformly: no net spring force on any node
    # but the last, which feels the BHA's offset z - z_s (the axial amplitude's start)
    ds = rm.make_rhs_pipe(p, N)(0.0, y)
    _, phdd, _, udd = _blocks(ds, N)
    np.testing.assert_allclose(phdd, -q["c_pt"] * d["omega"] / (p["rho"] * q["J_p"]), rtol=1e-9)
    np.testing.assert_allclose(udd[:-1], 0.0, atol=1e-12)
    if M:
        assert udd[-1] == pytest.approx(q["k_ae"] * (y[4] - z_s) / q["m_e"], rel=1e-9)
    # with a top drive and Z-Torque: omega_td = Omega, e_I = T0/k_i, both filters at T0
    yt = rm.initial_state_pipe(p, N, td=td, ztorque=zt)
    assert yt.shape == (13 + 4 * M,)
    np.testing.assert_allclose(yt[9:13], [d["omega"], T0 / td[2], T0, T0], rtol=1e-14)
    np.testing.assert_array_equal(np.delete(yt, [9, 10, 11, 12]), y)
    assert rm.make_rhs_pipe(p, N, td=td, ztorque=zt)(0.0, yt)[9] == pytest.approx(0.0, abs=1e-9)
    # rest: everything still, the pipe stretched statically, the controller at zero
    yr = rm.initial_state_pipe(p, N, "rest", td=td)
    ph, phd, u, ud = _blocks(yr, N)
    np.testing.assert_array_equal(yr[:9], rm.initial_state(p, "rest"))
    assert np.all(yr[9:11] == 0.0) and np.all(ph == 0) and np.all(phd == 0) and np.all(ud == 0)
    np.testing.assert_allclose(u, i * z_s / N, rtol=1e-14)
    assert rm.pipe_energy(p, N, yr) == pytest.approx(0.5 * d["k_a"] * z_s**2, rel=1e-12)
