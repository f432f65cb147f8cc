"""Schedules: levels, ramps, limits, the closed-form table angle, and simulate with them."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd


def smoothstep_ref(u):
    u = min(max(u, 0.0), 1.0)
    return 3 * u**2 - 2 * u**3


def test_levels_and_ramps_match_hand_values():
    s = jd.Schedule(rpm=[45.0, 20.0, 40.0], wob=[60e3, 80e3, 80e3], t_switch=[10.0, 30.0], ramp=5.0)
    for t in [0.0, 9.9, 10.0, 11.0, 12.5, 15.0, 29.0, 31.0, 40.0]:
        want = 45 + (20 - 45) * smoothstep_ref((t - 10) / 5) + (40 - 20) * smoothstep_ref((t - 30) / 5)
        om, w = s(jnp.asarray(t))
        assert float(om) == pytest.approx(want * 2 * np.pi / 60, rel=1e-14)
        assert float(w) == pytest.approx(60e3 + 20e3 * smoothstep_ref((t - 10) / 5), rel=1e-14)


def test_ramp_ends_and_stage_intervals_match_hand_values():
    s = jd.Schedule(rpm=[45.0, 20.0, 40.0], wob=[60e3, 80e3, 80e3], t_switch=[10.0, 30.0], ramp=[5.0, 2.5])
    ends = s.ramp_ends()
    assert isinstance(ends, np.ndarray)
    np.testing.assert_array_equal(ends, [15.0, 32.5])  # 10 + 5, 30 + 2.5
    # level 0 until ramp 0 starts, level 1 between the ramps, level 2 until t1
    stages = s.stage_intervals(50.0)
    assert stages == [(0.0, 10.0), (15.0, 30.0), (32.5, 50.0)]
    assert all(type(v) is float for st in stages for v in st)  # plain floats (JSON records)
    # no changes: one stage, the whole run
    c = jd.Schedule(rpm=[30.0], wob=[60e3], t_switch=[])
    assert c.ramp_ends().shape == (0,)
    assert c.stage_intervals(12.0) == [(0.0, 12.0)]


def test_phi_rt_closed_form_matches_quadrature_and_simulation():
    s = jd.Schedule(rpm=[45.0, 20.0, 40.0], wob=[66.72e3] * 3, t_switch=[3.0, 8.0], ramp=2.5)
    tq = np.linspace(0, 12.0, 24001)
    om = np.array([float(s(jnp.asarray(t))[0]) for t in tq[::100]])
    # trapezoid on a fine grid (independent of the closed form)
    om_f = np.interp(tq, tq[::100], om)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (om_f[1:] + om_f[:-1]) * np.diff(tq))])
    closed = np.asarray(jax.vmap(s.phi_rt)(jnp.asarray(tq)))
    assert np.max(np.abs(closed - integral)) < 2e-3  # the interpolated quadrature's own error
    # simulate integrates phi_rt as a state: equal to the closed form to solver tolerance
    p = jd.presets["mitigation"]
    tr = jd.simulate(p, t1=12.0, schedule=s, rtol=1e-10, atol=1e-12)
    exact = np.asarray(jax.vmap(s.phi_rt)(tr.t))
    np.testing.assert_allclose(np.asarray(tr.phi_rt), exact, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.asarray(tr.omega), np.asarray(jax.vmap(lambda t: s(t)[0])(tr.t)), rtol=1e-14)


def test_constant_schedule_equals_constant_simulation():
    p = jd.presets["normal"]
    s = jd.Schedule(rpm=[30.0], wob=[float(p.wob)], t_switch=[])
    a = jd.simulate(p, t1=3.0, schedule=s, rtol=1e-10, atol=1e-12)
    b = jd.simulate(p, t1=3.0, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.asarray(a.ys), np.asarray(b.ys), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(rpm=[45, 20, 40], wob=[6e4] * 3, t_switch=[10, 12], ramp=5.0), "t_switch"),
        (dict(rpm=[45, 20, 40], wob=[6e4] * 3, t_switch=[10, 30], ramp=1.0), "max_rpm_rate"),
        (dict(rpm=[45, 20], wob=[6e4, 9.5e4], t_switch=[10], ramp=5.0), "wob_bounds"),
        (dict(rpm=[45, 2], wob=[6e4, 6e4], t_switch=[10], ramp=5.0), "rpm_bounds"),
        (dict(rpm=[45, 20], wob=[6e4, 6e4], t_switch=[10], ramp=-5.0), "ramp"),
        (dict(rpm=[45, 45], wob=[6e4, 1e4], t_switch=[10], ramp=1.0), "max_wob_rate"),
        (dict(rpm=[45, 20, 40, 30, 20], wob=[6e4] * 5, t_switch=[10, 30, 50, 70], ramp=5.0), "max_changes"),
        (dict(rpm=[45, 20], wob=[6e4], t_switch=[10], ramp=5.0), "levels"),
        (dict(rpm=[45, float("nan")], wob=[6e4, 6e4], t_switch=[10], ramp=5.0), "finite"),
    ],
)
def test_limits_are_enforced_and_named(kwargs, name):
    with pytest.raises(ValueError, match=name):
        jd.Schedule(**kwargs)


def test_violations_are_traced_numbers():
    s = jd.Schedule(rpm=[45.0, 20.0], wob=[6e4, 6e4], t_switch=[10.0], ramp=5.0)
    v = jax.jit(lambda s: s.violation_dict())(s)
    assert all(float(x) == 0.0 for x in v.values())
    vb = jax.jit(lambda r: jd.Schedule(rpm=r, wob=[6e4, 6e4], t_switch=[10.0], ramp=5.0).violation_dict())(
        jnp.array([45.0, 300.0]))
    assert float(vb["rpm_bounds"]) == pytest.approx(100.0)


def test_violation_gradient_is_zero_on_a_bound_and_one_outside():
    # A level exactly on its bound (where the optimiser's projection puts it) must not be
    # pushed inwards: the bound's violation has gradient 0 there, 1 per rev/min beyond it.
    def v(r):
        sched = jd.Schedule(rpm=r, wob=[6e4, 6e4], t_switch=[10.0], ramp=5.0, rpm_bounds=(10.0, 80.0))
        return sched.violation_dict()["rpm_bounds"]

    g_on = jax.grad(v)(jnp.array([80.0, 10.0]))
    g_out = jax.grad(v)(jnp.array([80.5, 9.0]))
    assert np.asarray(g_on).tolist() == [0.0, 0.0]
    assert np.asarray(g_out).tolist() == [1.0, -1.0]


def test_gradient_wrt_levels_and_switch_times_matches_finite_differences():
    def om(params, t):
        r, ts = params
        return jd.Schedule(rpm=r, wob=[6e4, 6e4, 6e4], t_switch=ts, ramp=5.0)(t)[0]

    params = (jnp.array([45.0, 20.0, 40.0]), jnp.array([10.0, 30.0]))
    for t in [11.3, 13.7, 32.2]:
        g = jax.grad(om)(params, t)
        for i in range(2):
            h = 1e-5
            tp = params[1].at[i].add(h)
            tm = params[1].at[i].add(-h)
            fd = (om((params[0], tp), t) - om((params[0], tm), t)) / (2 * h)
            assert float(g[1][i]) == pytest.approx(float(fd), rel=1e-6, abs=1e-10)


def test_save_and_load_round_trip(tmp_path):
    s = jd.Schedule(rpm=[45.0, 20.0, 40.0], wob=[6e4, 8e4, 8e4], t_switch=[10.0, 30.0], ramp=[5.0, 4.0])
    s.save(tmp_path / "s.json")
    s2 = jd.Schedule.load(tmp_path / "s.json")
    assert s2.to_dict() == s.to_dict()
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match="cannot read schedule"):
        jd.Schedule.load(tmp_path / "bad.json")
