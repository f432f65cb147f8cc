"""The top drive of docs/model.md section 9 against the independent numpy/SciPy oracle
(tests/reference_model.py: `make_rhs_top_drive`, written from the section, importing
nothing of jaxdrill): the vector field point by point, the start states, a trajectory,
the named tunings; the stiff limit (k_p, k_i → ∞ gives the prescribed speed, the error
falling like 1/k_p); saturation at both ends; gradients of a smooth stick-slip measure
with respect to the gains against central differences; sweeps over the gains.
"""

import importlib.util
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd
import reference_model as rm
from jaxdrill.model import ConstantInput, DrillStringField
from jaxdrill.solve.integrate import solve_arrays
from conftest import PIN, REF_TIGHT, TIGHT

L5000 = dict(l_dp=5000.0, **PIN)


def _pair(kind="soft_speed", stiffness="paper", start="steady", **kw):
    """(jaxdrill DrillString with a top drive, reference dict, reference gains)."""
    p = jd.DrillString(**L5000, lateral_stiffness=stiffness, start=start, **kw)
    q = rm.params(**L5000, lateral_stiffness=stiffness, **kw)
    td = rm.top_drive_gains(q, kind)
    return p.replace(top_drive=getattr(jd.TopDrive, kind)(p)), q, td


def _field(p, contact="exact"):
    return DrillStringField(p=p, coeffs=jd.derive(p), inputs=ConstantInput.from_params(p),
                            delta=jnp.asarray(1e-4), contact=contact)


def _probe_states(q, td, n=40):
    """Random states about the steady start, the motor's PI output u ranging from far below
    0 to far above t_max (both saturations and the linear range)."""
    rng = np.random.default_rng(1)
    y0 = rm.initial_state_top_drive(q, td)
    out = []
    for k in range(n):
        y = y0.copy()
        y[:9] += rng.normal(scale=[5e-3, 5e-3, 0.1, 0.1, 1e-3, 0.01, 1.0, 1.0, 1.0])
        y[9] = y0[9] + rng.normal(scale=2.0)
        y[10] = rng.choice([-100.0, 0.0, y0[10], 20.0, 60.0]) + rng.normal(scale=0.5)
        out.append(y)
    return out


@pytest.mark.filterwarnings("ignore:DrillString. k_r of eq. 19")  # the consistent form buckles at 5000 m
@pytest.mark.parametrize("kind", ["stiff", "soft_speed"])
@pytest.mark.parametrize("stiffness", ["paper", "consistent"])
def test_vector_field_matches_reference(kind, stiffness):
    p, q, td = _pair(kind, stiffness)
    np.testing.assert_allclose([float(getattr(p.top_drive, n)) for n in ("j_td", "k_p", "k_i", "t_max")], td,
                               rtol=1e-14)
    f = jax.jit(jax.vmap(lambda y: _field(p)(0.3, y)))
    ys = np.stack(_probe_states(q, td))
    got = np.asarray(f(jnp.asarray(ys)))
    want = np.stack([rm.make_rhs_top_drive(q, td)(0.3, y) for y in ys])
    scale = np.maximum(np.abs(want), 1e-12)
    assert np.all(np.abs(got - want) <= 1e-11 * scale + 1e-14)
    # the probes cover both saturations and the linear range of the motor torque
    u = td[1] * (rm.derived(q)["omega"] - ys[:, 9]) + td[2] * ys[:, 10]
    assert np.any(u < 0) and np.any(u > td[3]) and np.any((u > 0) & (u < td[3]))


def test_smooth_saturation_matches_reference():
    p, q, td = _pair()
    ys = np.stack(_probe_states(q, td))
    field = _field(p, "smooth")
    got = np.asarray(jax.jit(jax.vmap(lambda y: field.forces(0.3, y).T_m))(jnp.asarray(ys)))
    u = td[1] * (rm.derived(q)["omega"] - ys[:, 9]) + td[2] * ys[:, 10]
    np.testing.assert_allclose(got, rm.motor_torque(u, td[3], smooth=True), rtol=1e-12, atol=1e-9)
    # within δ_T·ln 2 of the exact clip everywhere
    assert np.max(np.abs(got - np.clip(u, 0, td[3]))) <= 10.0 * np.log(2) + 1e-9


@pytest.mark.parametrize("start", ["steady", "wall", "rest"])
def test_start_states_match_reference(start):
    p, q, td = _pair()
    y0 = np.asarray(jd.initial_state(p, start=start))
    np.testing.assert_allclose(y0, rm.initial_state_top_drive(q, td, start), rtol=1e-13, atol=1e-16)
    assert jd.state_names(p)[9:] == ("omega_td", "e_i") and y0.shape == (11,)
    if start != "rest":  # the motor gives the steady pipe torque: the top drive starts unaccelerated
        dy = np.asarray(_field(p)(0.0, jnp.asarray(y0)))
        assert abs(dy[9]) < 1e-12 and abs(dy[10]) < 1e-15


def test_trajectory_matches_reference():
    p, q, td = _pair("soft_speed", rpm=20.0, start="rest")
    ts = np.linspace(0.0, 5.0, 51)
    tr = jd.simulate(p, t1=5.0, ts=ts, **TIGHT)
    ref = rm.solve_ivp(rm.make_rhs_top_drive(q, td), (0.0, 5.0), rm.initial_state_top_drive(q, td, "rest"),
                       t_eval=ts, **REF_TIGHT)
    assert tr.success and ref.success
    for i, name in enumerate(jd.state_names(p)):
        got, want = np.asarray(tr.ys[:, i]), ref.y[i]
        assert np.max(np.abs(got - want)) <= 1e-6 * np.max(np.abs(want)) + 1e-12, name
    u = td[1] * (rm.derived(q)["omega"] - ref.y[9]) + td[2] * ref.y[10]
    np.testing.assert_allclose(np.asarray(tr.motor_torque), rm.motor_torque(u, td[3]), rtol=1e-6, atol=1e-3)
    np.testing.assert_array_equal(np.asarray(tr.omega_td), np.asarray(tr.ys[:, 9]))
    np.testing.assert_array_equal(np.asarray(tr.surface_torque(p)), np.asarray(tr.motor_torque))
    assert float(np.max(tr.omega_td)) > 0.5  # the motor spun the string up from rest


def test_stiff_limit_tends_to_prescribed_speed():
    # k_p, k_i → ∞ (no saturation): the top drive holds the set-point and the model tends to
    # the paper's; the largest bit-speed difference over 20 s falls like 1/k_p.
    p = jd.presets["mitigation"].replace(**PIN)
    ts = np.linspace(0.0, 20.0, 401)
    ref = jd.simulate(p, t1=20.0, ts=ts)
    err = []
    for kp in (1e4, 1e5, 1e6):
        with pytest.warns(jd.PlausibilityWarning, match="t_max"):
            q = p.replace(top_drive=jd.TopDrive(k_p=kp, k_i=2.0 * kp, t_max=1e9))
        tr = jd.simulate(q, t1=20.0, ts=ts)
        err.append(np.max(np.abs(np.asarray(tr.phi_dot) - np.asarray(ref.phi_dot))))
    ratios = np.asarray(err[:-1]) / np.asarray(err[1:])
    assert np.all((ratios > 8.0) & (ratios < 12.0)), (err, ratios)
    assert err[-1] < 2e-4


def test_saturation_at_both_ends():
    # The set-point steps 60 -> 10 rpm (the motor would brake: T_m = 0) with a t_max below
    # the drilling torque at 60 rpm (the motor stays at t_max while it can).
    p = jd.DrillString(**L5000, rpm=60.0)
    with pytest.warns(jd.PlausibilityWarning, match="t_max"):  # a small motor, on purpose
        p = p.replace(top_drive=jd.TopDrive.soft_speed(p, t_max=1.5e3))
    sched = jd.Schedule(rpm=[60.0, 10.0], wob=[p.wob, p.wob], t_switch=[5.0], ramp=1.0, max_rpm_rate=100.0)
    tr = jd.simulate(p, t1=30.0, ts=np.linspace(0, 30.0, 3001), schedule=sched)
    T = np.asarray(tr.motor_torque)
    assert tr.success and T.min() == 0.0 and T.max() == 1.5e3
    assert np.mean(T == 0.0) > 0.01 and np.mean(T == 1.5e3) > 0.01
    np.testing.assert_allclose(np.asarray(tr.omega)[-1], 10.0 * np.pi / 30, rtol=1e-12)  # Ω_ref follows the schedule


def test_none_is_the_prescribed_model():
    p = jd.presets["normal"]
    assert p.top_drive is None and jd.state_names(p) == jd.model.STATE_NAMES
    tr = jd.simulate(p, t1=0.2)
    assert tr.ys.shape[-1] == 9 and not tr.has_top_drive
    np.testing.assert_array_equal(np.asarray(tr.omega_td), np.asarray(tr.omega))
    k_t = float(jd.derive(p).k_t)
    np.testing.assert_allclose(np.asarray(tr.motor_torque), k_t * np.asarray(tr.phi_rt - tr.phi), rtol=1e-15)


def _smooth_severity(log_gains, p, ts):
    """Variance of φ̇/Ω over the window t ≥ 2 s (smooth contact and saturation)."""
    q = p.replace(top_drive=p.top_drive.replace(k_p=jnp.exp(log_gains[0]), k_i=jnp.exp(log_gains[1])))
    sol = solve_arrays(q, None, ts, ts[-1], settings=jd.SolveSettings(contact="smooth", rtol=1e-10, atol=1e-12),
                       differentiated=True)
    w = sol.ys[ts >= 2.0, 7] / q.omega
    return jnp.var(w)


def test_gradient_of_smooth_severity_matches_central_differences():
    p = jd.DrillString(**L5000, rpm=20.0, start="rest")
    p = p.replace(top_drive=jd.TopDrive.soft_speed(p))
    ts = np.linspace(0.0, 4.0, 81)
    x0 = jnp.log(jnp.asarray([float(p.top_drive.k_p), float(p.top_drive.k_i)]))
    f = jax.jit(lambda x: _smooth_severity(x, p, ts))
    g = np.asarray(jax.jit(jax.grad(lambda x: _smooth_severity(x, p, ts)))(x0))
    h = 1e-4
    fd = [(float(f(x0.at[i].add(h))) - float(f(x0.at[i].add(-h)))) / (2 * h) for i in range(2)]
    np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-9 * abs(float(f(x0))))
    assert np.all(np.abs(g) > 1e-6 * float(f(x0)))  # the gains do move the measure


def test_sweep_over_the_gains_equals_simulate():
    p = jd.DrillString(**L5000, rpm=40.0)
    p = p.replace(top_drive=jd.TopDrive.soft_speed(p))
    grid = {"k_p": np.array([500.0, 2000.0]), "k_i": np.array([1e3, 4e3])}
    res = jd.sweep(p, grid, t1=20.0, t_transient=10.0, engine="vmap", progress=False)
    assert res.shape == (2, 2) and np.all(np.asarray(res.record.result) == 0)
    assert np.asarray(res.record.y_final).shape == (2, 2, 11)
    ts = np.linspace(10.0, 20.0, 1001)  # the sweep's save grid (save_dt 0.01 s over the window)
    for i, kp in enumerate(grid["k_p"]):
        for j, ki in enumerate(grid["k_i"]):
            q = p.replace(k_p=kp, k_i=ki)
            reg = jd.classify(jd.simulate(q, t1=20.0, ts=ts), q, t_transient=10.0)
            for m in ("stick_slip_severity", "off_rock_fraction", "max_r"):
                np.testing.assert_allclose(res.record.metrics[m][i, j], reg.metrics[m], rtol=1e-9, err_msg=m)


def test_top_drive_fields_are_checked():
    with pytest.raises(ValueError, match="k_i"):
        jd.TopDrive(k_i=0.0)
    with pytest.raises(ValueError, match="j_td"):
        jd.TopDrive(j_td="heavy")
    with pytest.raises(ValueError, match="top_drive"):
        jd.DrillString(top_drive="stiff")
    with pytest.raises(ValueError, match="set top_drive"):
        jd.DrillString().replace(k_p=1e3)
    with pytest.raises(ValueError, match="k_p.*top drive"):
        jd.sweep(jd.DrillString(), {"k_p": [1e3, 2e3]}, t1=1.0)
    with pytest.raises(ValueError, match=r"shape \(11,\)"):
        jd.simulate(jd.DrillString(top_drive=jd.TopDrive()), t1=0.1, y0=np.zeros(9))
    p = jd.DrillString(top_drive=jd.TopDrive(k_p=2e3))
    assert jd.DrillString.from_dict(p.to_dict()).to_dict() == p.to_dict()
    assert jd.DrillString.from_dict(jd.DrillString().to_dict()).top_drive is None


def test_cli_top_drive_simulate_save_and_load(tmp_path):
    from _cli_util import is_png, run_main

    out = run_main("simulate", "--preset", "bounce_stickslip", "--top-drive", "soft_speed", "--set", "k_p=2kN m s/rad",
                   "--set", "t_max=40kNm", "--t1", "4", "--json", "--save", tmp_path / "run.npz",
                   "--plot", tmp_path / "run.png")
    assert out.returncode == 0, out.stderr
    import json

    rec = json.loads(out.stdout)
    assert rec["changed"]["top_drive"] == "soft_speed" and rec["changed"]["k_p"] == 2e3
    assert rec["parameters"]["top_drive"]["t_max"] == 40e3
    p = jd.DrillString.from_dict(rec["parameters"])
    ref = jd.simulate(p, t1=4.0)
    tr = jd.Trajectory.load(tmp_path / "run.npz")
    assert tr.has_top_drive and tr.ys.shape[-1] == 11
    np.testing.assert_allclose(np.asarray(tr.omega_td), np.asarray(ref.omega_td), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.asarray(tr.motor_torque), np.asarray(ref.motor_torque), rtol=1e-12, atol=1e-9)
    assert is_png(tmp_path / "run.png")
    bad = run_main("simulate", "--set", "k_p=2000", "--t1", "1")
    assert bad.returncode == 2 and "--top-drive" in bad.stderr
    bad = run_main("simulate", "--top-drive", "soft_speed", "--set", "k_i=5m", "--t1", "1")
    assert bad.returncode == 2 and "k_i" in bad.stderr


def test_xarray_export_has_the_top_drive():
    pytest.importorskip("xarray")
    p = jd.DrillString(top_drive=jd.TopDrive())
    tr = jd.simulate(p, t1=0.2)
    ds = tr.to_xarray(p)
    assert ds["omega_td"].attrs["units"] == "rad/s" and ds["motor_torque"].attrs["units"] == "N m"
    np.testing.assert_array_equal(ds["surface_torque"].values, np.asarray(tr.motor_torque))


def test_native_engine_follows_the_top_drive():
    # The generated native kernel takes the 11-state model (no C++ edit): its records equal
    # the refill engine's on a quiet, non-chaotic grid (steady start, on the rock).
    p = jd.presets["mitigation"].replace(**PIN)
    p = p.replace(top_drive=jd.TopDrive.soft_speed(p))
    grid = {"k_p": np.array([600.0, 1200.0]), "rpm": np.array([45.0, 50.0])}
    kw = dict(t1=10.0, t_transient=5.0, progress=False)
    nat = jd.sweep(p, grid, engine="native", **kw)
    ref = jd.sweep(p, grid, engine="refill", **kw)
    assert np.all(np.asarray(nat.record.result) == 0)
    for m in ("mean_phi_dot", "max_phi_dot", "min_phi_dot", "max_r", "mean_torque"):
        np.testing.assert_allclose(nat.record.metrics[m], ref.record.metrics[m], rtol=1e-6, err_msg=m)
    np.testing.assert_allclose(nat.record.y_final, ref.record.y_final, rtol=1e-6, atol=1e-9)


_TUNE = dict(objective=jd.optimise.TopDriveObjective(horizon=3.0, warmup=3.0),
             descent=jd.Descent(steps=2, lr=0.2, n_starts=2, clip_norm=None),
             validation=jd.Validation(t1=8.0, t_transient=4.0, points={"rpm": [30.0]}))


@pytest.fixture(scope="module")
def tiny_tune():
    """A tiny tuning: one training point (20 rpm from rest), 2 starts x 2 steps, exact runs
    of 8 s; and the traces of the driver's step it made."""
    from jaxdrill.optimise.descent import TRACES

    p = jd.DrillString(**L5000)
    n = len(TRACES)
    res = jd.tune_top_drive(p, {"rpm": [20.0]}, **_TUNE)
    return p, res, TRACES[n:]


def _exact_severity(q, t1=8.0, t_transient=4.0):
    """The stick-slip severity of one exact run of `q`, on the save grid of the tuner's
    exact runs (every 0.05 s of the window)."""
    ts = np.linspace(t_transient, t1, int(round((t1 - t_transient) / 0.05)) + 1)
    return float(jd.classify(jd.simulate(q, t1=t1, ts=ts), q, t_transient=t_transient).metrics["stick_slip_severity"])


def test_tune_top_drive_tiny(tiny_tune):
    from jaxdrill.optimise.top_drive import VALIDATION_KEYS

    p, res, _ = tiny_tune
    soft = jd.TopDrive.soft_speed(p)
    assert res.history.shape == (3, 2) and res.gains.shape == (3, 2, 2) and res.grad_norm.shape == (2, 2)
    # the first start is soft_speed's gains; the best is the exact model's choice among the finals
    np.testing.assert_allclose(res.gains[0, 0], [float(soft.k_p), float(soft.k_i)], rtol=1e-12)
    assert res.best_index == int(np.argmin(res.scores)) and res.scores[0] != res.scores[1]
    np.testing.assert_allclose([float(res.top_drive.k_p), float(res.top_drive.k_i)], res.gains[-1, res.best_index],
                               rtol=1e-12)
    # the exact re-scoring is an exact run's severity at the training point (rest start)
    q = p.replace(rpm=20.0, start="rest", top_drive=res.top_drive)
    assert res.scores[res.best_index] == pytest.approx(_exact_severity(q), rel=1e-6)
    # ... and the validation one at the held-out point
    assert set(res.validation) == {"tuned", "soft_speed", "stiff", "prescribed"}
    assert all(set(VALIDATION_KEYS) <= set(row) for row in res.validation.values())
    assert res.validation["tuned"]["stick_slip_severity"][0] == pytest.approx(
        _exact_severity(q.replace(rpm=30.0)), rel=1e-6)
    text = res.summary()
    assert f"k_p = {float(res.top_drive.k_p):.4g} N m s/rad" in text and "2 steps x 2 starts" in text
    assert f"{np.mean(res.validation['stiff']['stick_slip_severity']):22.4g}" in text
    # every column in a unit: ROP in m/h as every other table, the torque in kN m
    assert "mean ROP (m/h)" in text and "RMS motor torque (kN m)" in text
    assert f"{3600 * np.mean(res.validation['stiff']['mean_rop']):22.4g}" in text
    import dataclasses

    with pytest.raises(dataclasses.FrozenInstanceError):
        res.top_drive = soft
    with pytest.raises(ValueError, match="steps"):
        jd.Descent(steps=-1)
    with pytest.raises(TypeError, match="descent"):
        jd.tune_top_drive(p, {"rpm": [20.0]}, descent={"steps": 1})
    with pytest.raises(ValueError, match="warmup"):
        jd.optimise.TopDriveObjective(warmup=-1.0)


def test_tuning_starts_run_batched_and_compile_once(tiny_tune):
    # one trace of the driver's step for both starts (u of shape (n_starts, 2)), and another
    # call of the same shapes (other learning rate and seed) does not trace it again
    from jaxdrill.optimise.descent import TRACES

    p, res, traces = tiny_tune
    assert len(traces) <= 1 and (2, 2) in TRACES
    n = len(TRACES)
    again = jd.tune_top_drive(p, {"rpm": [20.0]}, **dict(_TUNE, descent=jd.Descent(steps=0, lr=0.5, n_starts=2,
                                                                                   clip_norm=None, seed=0),
                                                          validation=jd.Validation(t1=8.0, t_transient=4.0)))
    assert len(TRACES) == n and again.validation is None
    np.testing.assert_array_equal(again.history[0], res.history[0])  # the same starts (seed 0)


def test_tuning_objective_is_each_starts_and_its_discrete_adjoint(tiny_tune, monkeypatch):
    """Row 0 of the history is the smooth objective of each start's gains, computed alone
    (the warm state from `simulate`, then `top_drive_loss`); its gradient is the discrete
    adjoint's (`SolveSettings.adjoint` None), which equals diffrax's checkpoint adjoint."""
    import diffrax

    from jaxdrill.optimise.top_drive import top_drive_loss
    from jaxdrill.solve import SMOOTH, integrate

    p, res, _ = tiny_tune
    ts = jnp.linspace(0.0, 3.0, 61)
    calls, real = [], integrate.solve_saved_discrete
    monkeypatch.setattr(integrate, "solve_saved_discrete", lambda *a, **k: calls.append(1) or real(*a, **k))
    checkpoint = SMOOTH.replace(adjoint=diffrax.RecursiveCheckpointAdjoint())
    f = jax.jit(jax.value_and_grad(lambda u, q, y: top_drive_loss(u, q, y, ts, 3.0, SMOOTH, 1.0)))
    f_ck = jax.jit(jax.value_and_grad(lambda u, q, y: top_drive_loss(u, q, y, ts, 3.0, checkpoint, 1.0)))
    for i in range(2):
        k_p, k_i = res.gains[0, i]
        q = p.replace(rpm=20.0, start="rest", top_drive=jd.TopDrive.soft_speed(p).replace(k_p=k_p, k_i=k_i))
        y_w = jd.simulate(q, t1=3.0, ts=[3.0], settings=SMOOTH).ys[-1]
        u = jnp.log(jnp.asarray(res.gains[0, i]))
        (J, g), (J_ck, g_ck) = f(u, q, y_w), f_ck(u, q, y_w)
        assert float(J) == pytest.approx(res.history[0, i], rel=1e-8)
        assert float(J) == float(J_ck) and np.all(np.asarray(g) != 0.0)
        np.testing.assert_allclose(np.asarray(g), np.asarray(g_ck), rtol=1e-9)
    assert calls  # the default traced the discrete adjoint


def test_sweep_file_export_and_basin_with_a_top_drive(tmp_path):
    p = jd.DrillString(l_dp=5000.0, rpm=40.0)
    p = p.replace(top_drive=jd.TopDrive.soft_speed(p))
    res = jd.sweep(p, {"k_p": [800.0, 1600.0]}, t1=2.0, t_transient=1.0, engine="vmap", progress=False,
                   out=tmp_path / "gains.npz")
    back = jd.SweepResult.load(tmp_path / "gains.npz")
    np.testing.assert_array_equal(back.metrics["max_r"], res.metrics["max_r"])
    assert jd.DrillString.from_dict(back.meta["params"]).top_drive.to_dict() == p.top_drive.to_dict()
    if importlib.util.find_spec("xarray"):
        ds = back.to_xarray()
        assert list(ds["state"].values[-2:]) == ["omega_td", "e_i"] and ds["k_p"].attrs["units"] == "N m s/rad"
    # basin stability: the kicks move the string's states, never the drive's
    basin = jd.basin_stability(p, {"rpm": [40.0]}, n=2, t1=2.0, t_transient=1.0, engine="vmap", progress=False)
    assert basin.probability("whirl").shape == (1,)
    y0 = np.asarray(jd.initial_state(p))
    kicked = jd.model.perturb_states(y0, jd.Perturbation(lateral_velocity=0.05), 3, 0, 0, jd.state_layout(p))
    assert kicked.shape == (3, 11) and np.all(kicked[:, 9:] == y0[9:])


def test_sensitivities_include_the_gains():
    # reverse-mode sensitivities of the smooth measures with respect to the drive's gains
    # too, against a central difference in k_p
    p = jd.DrillString(**L5000, rpm=20.0)
    p = p.replace(top_drive=jd.TopDrive.soft_speed(p))
    kw = dict(t1=3.0, t_transient=1.0, fields=("k_p", "k_i", "wob"))
    s = jd.sensitivities(p, **kw)
    assert set(s.fields) == {"k_p", "k_i", "wob"}
    h = 1e-4 * float(p.top_drive.k_p)
    up = jd.sensitivities(p.replace(k_p=float(p.top_drive.k_p) + h), **kw).values["bounce"]
    dn = jd.sensitivities(p.replace(k_p=float(p.top_drive.k_p) - h), **kw).values["bounce"]
    g = s.gradient["bounce"]["k_p"]
    assert abs(g) > 1e-12 and g == pytest.approx((up - dn) / (2 * h), rel=1e-3)


def _zt_pair(**kw):
    p, q, _ = _pair(**kw)
    p = p.replace(top_drive=jd.TopDrive.ztorque(p))
    td = rm.top_drive_gains(q, "stiff")
    d = rm.derived(q)
    Z = math.pi / 32 * (q["d_dp_out"] ** 4 - q["d_dp_in"] ** 4) * math.sqrt(q["G"] * q["rho"])
    return p, q, td, (Z, 5.0 / math.sqrt(d["k_t"] / d["J"]), 0.1)


def test_ztorque_matches_reference():
    p, q, td, zt = _zt_pair()
    assert jd.state_names(p)[-2:] == ("torque_lp", "torque_slow") and jd.state_layout(p).drive_names[2:] == ("torque_lp", "torque_slow")
    rng = np.random.default_rng(2)
    ys = []
    for y in _probe_states(q, td, n=20):
        T0 = -rm.derived(q)["k_t"] * y[6]
        ys.append(np.concatenate([y, T0 + rng.normal(scale=500.0, size=2)]))
    ys = np.stack(ys)
    got = np.asarray(jax.jit(jax.vmap(lambda y: _field(p)(0.3, y)))(jnp.asarray(ys)))
    want = np.stack([rm.make_rhs_top_drive(q, td, ztorque=zt)(0.3, y) for y in ys])
    assert np.all(np.abs(got - want) <= 1e-11 * np.maximum(np.abs(want), 1e-12) + 1e-14)
    for start in ("steady", "rest"):
        np.testing.assert_allclose(np.asarray(jd.initial_state(p, start=start)), rm.initial_state_ztorque(q, td, start),
                                   rtol=1e-13, atol=1e-16)
    p, q, td, zt = _zt_pair(rpm=20.0, start="rest")
    ts = np.linspace(0.0, 3.0, 31)
    tr = jd.simulate(p, t1=3.0, ts=ts, **TIGHT)
    ref = rm.solve_ivp(rm.make_rhs_top_drive(q, td, ztorque=zt), (0.0, 3.0), rm.initial_state_ztorque(q, td, "rest"),
                       t_eval=ts, **REF_TIGHT)
    for i, name in enumerate(jd.state_names(p)):
        assert np.max(np.abs(np.asarray(tr.ys[:, i]) - ref.y[i])) <= 1e-6 * np.max(np.abs(ref.y[i])) + 1e-12, name
    assert tr.torque_lp.shape == tr.t.shape and np.all(np.isnan(jd.simulate(jd.DrillString(), t1=0.1).torque_lp))


def test_cli_builds_ztorque_with_units():
    import types

    from jaxdrill.cli.common import parameters_from_args

    args = types.SimpleNamespace(set=["tau_hp=3s", "l_dp=5000"], preset="normal", top_drive="ztorque")
    p, changes = parameters_from_args(args)
    assert p.top_drive.law == "ztorque" and float(p.top_drive.tau_hp) == 3.0 and changes["top_drive"] == "ztorque"
    assert float(p.top_drive.z) == pytest.approx(float(jd.model.top_drive.pipe_impedance(p)))
    assert jd.DrillString.from_dict(p.to_dict()).top_drive.law == "ztorque"
