"""The distributed drill pipe of docs/model.md section 10 against physics and the independent
numpy/SciPy chain of tests/reference_model.py (`make_rhs_pipe`, written from the section,
importing nothing of jaxdrill): the state layout, the vector field point by point and over a
trajectory, the start states, energy conservation of the undamped contact-free chain, the
torsional wave's arrival at the bit after L/c, the chain's frequencies converging to the
continuous pipe's at second order, N = 1 against the lumped model with half the pipe at the
BHA, and the lumped default unchanged.
"""

import math
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd
import reference_model as rm
from jaxdrill.model import ConstantInput, DrillStringField, StateLayout
from jaxdrill.solve.integrate import solve_field
from jaxdrill.solve.settings import SolveSettings
from conftest import PIN, REF_TIGHT, TIGHT

L5000 = dict(l_dp=5000.0, **PIN)
DRIVES = (None, "soft_speed", "ztorque")


def _pair(N, drive=None, stiffness="paper", c_a_pipe=0.0, **kw):
    """(jaxdrill DrillString, reference dict, reference td, reference ztorque) for N segments."""
    p = jd.DrillString(**L5000, lateral_stiffness=stiffness, pipe_segments=N, c_a_pipe=c_a_pipe, **kw)
    q = rm.params(**L5000, lateral_stiffness=stiffness, **kw)
    td = zt = None
    if drive == "soft_speed":
        p = p.replace(top_drive=jd.TopDrive.soft_speed(p))
    elif drive == "ztorque":
        p = p.replace(top_drive=jd.TopDrive.ztorque(p))
        zt = tuple(float(getattr(p.top_drive, n)) for n in ("z", "tau_hp", "tau_lp"))
    if drive is not None:
        td = tuple(float(getattr(p.top_drive, n)) for n in ("j_td", "k_p", "k_i", "t_max"))
    return p, q, td, zt


def _field(p, contact="exact"):
    return DrillStringField(p=p, coeffs=jd.derive(p), inputs=ConstantInput.from_params(p),
                            delta=jnp.asarray(1e-4), contact=contact)


def _probes(y0, lay: StateLayout, n=20, seed=3):
    """Random states about `y0`: the BHA off and on the rock and the wall, a twisted and
    stretched pipe, its nodes moving."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        y = np.array(y0, float)
        y[:9] += rng.normal(scale=[5e-3, 5e-3, 0.1, 0.1, 1e-3, 0.01, 1.0, 1.0, 1.0])
        if k % 4 == 0:  # in wall contact
            y[lay.x] = 0.08 * np.cos(k)
            y[lay.y] = 0.08 * np.sin(k)
        if lay.pipe_nodes:
            y[lay.pipe_phi] += rng.normal(scale=0.5, size=lay.pipe_nodes)
            y[lay.pipe_phi_dot] += rng.normal(scale=1.0, size=lay.pipe_nodes)
            y[lay.pipe_u] += rng.normal(scale=1e-3, size=lay.pipe_nodes)
            y[lay.pipe_u_dot] += rng.normal(scale=1e-2, size=lay.pipe_nodes)
        if lay.has_top_drive:
            y[lay.omega_td] += rng.normal(scale=1.0)
        out.append(y)
    return np.stack(out)


def test_layout_names_blocks_and_files():
    lay = StateLayout(drive="ztorque", pipe_segments=4)
    assert lay.size == 9 + 4 + 4 * 3 and len(lay.names) == lay.size
    assert lay.names[:9] == jd.model.STATE_NAMES and lay.names[9:13] == ("omega_td", "e_i", "torque_lp", "torque_slow")
    assert lay.names[lay.pipe_phi][0] == "pipe_phi_1" and lay.names[lay.pipe_u_dot][-1] == "pipe_u_dot_3"
    assert lay.index("pipe_u_2") == lay.pipe_u.start + 1 and lay.torque_slow == 12
    assert StateLayout.from_names(lay.names) == lay
    # N = 0 and N = 1 have the same names: the file's layout dict tells them apart
    one = StateLayout(pipe_segments=1)
    assert one.names == StateLayout().names and StateLayout.from_names(one.names, one.to_dict()) == one
    with pytest.raises(ValueError, match="no top drive"):
        StateLayout().omega_td
    with pytest.raises(ValueError, match="pipe_segments"):
        StateLayout(pipe_segments=-1)
    with pytest.raises(ValueError, match="do not match"):
        StateLayout.from_names(lay.names[:-1])
    with pytest.raises(ValueError, match="missing"):
        lay.pack({"x": 0.0})
    p = jd.DrillString(pipe_segments=6)
    assert jd.state_layout(p) == StateLayout(pipe_segments=6) and jd.state_names(p) == StateLayout(None, 6).names
    for bad in (-1, 2.5, "40", True, 10**6):
        with pytest.raises(ValueError, match="pipe_segments"):
            jd.DrillString(pipe_segments=bad)
    assert jd.DrillString(pipe_segments=np.int64(40)).pipe_segments == 40 and p.replace(rpm=50.0).pipe_segments == 6
    assert jd.DrillString.from_dict(p.to_dict()) == p


@pytest.mark.filterwarnings("ignore:DrillString. k_r of eq. 19")  # the consistent form buckles at 5000 m
@pytest.mark.parametrize("N,drive,stiffness", [(1, None, "paper"), (2, "soft_speed", "paper"),
                                               (7, None, "consistent"), (7, "ztorque", "paper")])
def test_vector_field_matches_reference(N, drive, stiffness):
    p, q, td, zt = _pair(N, drive, stiffness, c_a_pipe=7.0)
    lay = jd.state_layout(p)
    ys = _probes(rm.initial_state_pipe(q, N, "steady", td, zt), lay)
    got = np.asarray(jax.jit(jax.vmap(lambda y: _field(p)(0.3, y)))(jnp.asarray(ys)))
    f = rm.make_rhs_pipe(q, N, c_a_pipe=7.0, td=td, ztorque=zt)
    want = np.stack([f(0.3, y) for y in ys])
    scale = np.maximum(np.abs(want), np.max(np.abs(want), axis=0) * 1e-9)
    assert np.all(np.abs(got - want) <= 1e-11 * scale + 1e-14), np.max(np.abs(got - want) / scale)


@pytest.mark.parametrize("N,drive", [(1, None), (5, None), (5, "soft_speed"), (3, "ztorque")])
@pytest.mark.parametrize("start", ["steady", "wall", "rest"])
def test_start_states_match_reference(N, drive, start):
    p, q, td, zt = _pair(N, drive)
    y0 = np.asarray(jd.initial_state(p, start=start))
    np.testing.assert_allclose(y0, rm.initial_state_pipe(q, N, start, td, zt), rtol=1e-13, atol=1e-16)
    lay = jd.state_layout(p)
    if lay.pipe_nodes and start != "rest":  # twisted by the steady torque, evenly: φ_i = −i T₀/k_t,e
        twist = np.diff(np.concatenate([[0.0], y0[lay.pipe_phi], [y0[lay.phi]]]))
        np.testing.assert_allclose(twist, twist[0], rtol=1e-12)


@pytest.mark.parametrize("drive", [None, "soft_speed"])
def test_trajectory_matches_reference(drive):
    N = 6
    p, q, td, zt = _pair(N, drive, rpm=40.0, c_a_pipe=5.0)
    start = "rest" if drive else "steady"
    ts = np.linspace(0.0, 5.0, 51)
    tr = jd.simulate(p, t1=5.0, ts=ts, start=start, **TIGHT)
    ref = rm.solve_ivp(rm.make_rhs_pipe(q, N, c_a_pipe=5.0, td=td), (0.0, 5.0),
                       rm.initial_state_pipe(q, N, start, td), t_eval=ts, **REF_TIGHT)
    assert tr.success and ref.success
    for i, name in enumerate(jd.state_names(p)):
        got, want = np.asarray(tr.ys[:, i]), ref.y[i]
        assert np.max(np.abs(got - want)) <= 1e-6 * np.max(np.abs(ref.y[i])) + 1e-12, name
    lay = jd.state_layout(p)
    np.testing.assert_array_equal(np.asarray(tr.pipe_phi_dot), np.asarray(tr.ys[:, lay.pipe_phi_dot]).T)
    assert tr.pipe_u.shape == (N - 1, ts.size)
    # the surface torque is the top segment's k_t,e (φ_rt − φ_1) at a prescribed speed
    if drive is None:
        k_te = rm.derived_pipe(q, N)["k_te"]
        np.testing.assert_allclose(np.asarray(tr.surface_torque(p)), k_te * (ref.y[8] - ref.y[lay.pipe_phi.start]),
                                   rtol=1e-6, atol=1e-3)


@pytest.mark.filterwarnings("ignore::jaxdrill.PlausibilityWarning", "ignore:Rate of penetration")
def test_undamped_contact_free_chain_conserves_energy():
    # no damping anywhere (μ_fl = 0: c_t = c_pt = 0), no bit contact (k_c tiny), no lateral
    # forcing (e_o = 0, the collars at rest in the centre), the table almost still.
    N = 10
    kw = dict(mu_fl=0.0, c_a=0.0, e_o=0.0, wob=0.0, s_o=0.0, k_c=1e-12, rpm=1e-12)
    p = jd.DrillString(l_dp=5000.0, pipe_segments=N, **kw)
    q = rm.params(l_dp=5000.0, **kw)
    lay = jd.state_layout(p)
    rng = np.random.default_rng(0)
    y0 = np.zeros(lay.size)
    y0[lay.pipe_phi] = rng.normal(scale=0.5, size=N - 1)
    y0[lay.pipe_u] = rng.normal(scale=1e-3, size=N - 1)
    y0[lay.phi_dot], y0[lay.z_dot] = 0.3, 1e-3
    tr = jd.simulate(p, t1=20.0, ts=np.linspace(0, 20.0, 201), y0=y0, **TIGHT)
    assert tr.success
    e = rm.pipe_energy(q, N, np.asarray(tr.ys).T)
    assert np.max(np.abs(e / e[0] - 1.0)) < 1e-8
    assert np.max(np.abs(np.asarray(tr.r))) == 0.0  # the wall was never near


@pytest.mark.filterwarnings("ignore:Rate of penetration")
def test_table_step_reaches_the_bit_after_L_over_c():
    # From rest, no bit contact and no lateral forcing: the torsional wave the table's step
    # sends down takes L/c to reach the bit (c = sqrt(G/ρ)); the lumped bit moves at once.
    kw = dict(wob=0.0, s_o=0.0, e_o=0.0, rpm=60.0, start="rest")
    p = jd.DrillString(l_dp=5000.0, pipe_segments=60, **kw)
    q = rm.params(l_dp=5000.0, **{k: v for k, v in kw.items() if k != "start"})
    t_wave = 5000.0 / math.sqrt(78e9 / 7850.0)  # 1.586 s
    ts = t_wave * np.linspace(0.0, 2.8, 57)
    tr = jd.simulate(p, t1=float(ts[-1]), ts=ts, rtol=1e-10, atol=1e-12)
    om = 2 * math.pi
    rel = np.asarray(tr.phi_dot) / om
    assert tr.success and np.max(np.abs(rel[ts <= 0.9 * t_wave])) < 0.01
    assert rel[np.argmin(np.abs(ts - 1.2 * t_wave))] > 0.5
    # ... towards 2Ω over J_b/Z until the reflection returns at 3L/c
    assert 1.8 < np.max(rel) < 2.0
    ref = rm.solve_ivp(rm.make_rhs_pipe(q, 60), (0.0, ts[-1]), rm.initial_state_pipe(q, 60, "rest"), t_eval=ts,
                       method="DOP853", rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(rel, ref.y[7] / om, atol=1e-6)
    # the wave is visible along the pipe: node i starts turning after i h/c
    lay = jd.state_layout(p)
    started = np.argmax(np.asarray(tr.pipe_phi_dot) > 0.1 * om, axis=1)  # first save time above 0.1 Ω
    assert np.all(np.diff(ts[started]) >= 0) and ts[started][0] < ts[started][-1]
    lumped = jd.simulate(p.replace(pipe_segments=0), t1=1.0, ts=np.array([0.0, 1.0]))
    assert float(lumped.phi_dot[-1]) / om > 0.2  # the lumped bit: 0.28 Ω after 1 s
    assert lay.pipe_nodes == 59


def test_frequencies_converge_to_the_continuous_pipe():
    p = jd.DrillString(**L5000)
    q = rm.params(**L5000)
    errs = {}
    for kind, field in (("torsional", "torsional"), ("axial", "axial_free")):
        exact = rm.continuous_frequencies(q, 3, kind)
        np.testing.assert_allclose(exact, {"torsional": [0.1183, 0.3800, 0.6709],
                                           "axial": [0.1890, 0.6158, 1.0948]}[kind], rtol=1e-3)
        for N in (10, 20, 40, 80):
            # jitted: one compilation per N instead of every primitive's eager dispatch
            f = np.asarray(getattr(jax.jit(jd.natural_frequencies)(p.replace(pipe_segments=N)), field))
            assert f.shape == (N,) and np.all(np.diff(f) > 0)
            np.testing.assert_allclose(f, rm.chain_frequencies(q, N, kind), rtol=1e-10)  # the same discrete chain
            errs[kind, N] = np.abs(f[:3] - exact) / exact
        for N in (10, 20, 40):
            order = np.log2(errs[kind, N] / errs[kind, 2 * N])
            assert np.all((order > 1.9) & (order < 2.1)), (kind, N, order)  # second order in h
    assert np.all(errs["torsional", 80] < 5e-4)
    # on the rock the axial modes stiffen; the lumped model keeps its scalars
    N = 20
    nf = jd.natural_frequencies(p.replace(pipe_segments=N))
    assert np.all(np.asarray(nf.axial_rock) > np.asarray(nf.axial_free))
    assert np.ndim(jd.natural_frequencies(p).torsional) == 0


def test_one_segment_is_the_lumped_model_with_half_the_pipe():
    # N = 1: the paper's equations with half (not a third) of the pipe at the BHA and half a
    # segment's pipe damping added to the BHA's; built here on the lumped path by hand.
    p1 = jd.DrillString(**L5000, pipe_segments=1, c_a_pipe=3.0, rpm=40.0)
    c1 = jd.derive(p1)
    lumped = p1.replace(pipe_segments=0, c_a=float(p1.c_a) + 3.0 * 5000.0 / 2)
    c0 = jd.derive(lumped)
    c0 = eqx.tree_at(lambda c: (c.J, c.m_a, c.c_t), c0, (c1.J, c1.m_a, c1.c_t + c1.pipe.c_t_node / 2))
    f1 = _field(p1)
    f0 = DrillStringField(p=lumped, coeffs=c0, inputs=ConstantInput.from_params(lumped), delta=jnp.asarray(1e-4))
    ys = _probes(np.asarray(jd.initial_state(p1)), StateLayout())
    a = np.asarray(jax.vmap(lambda y: f1(0.2, y))(jnp.asarray(ys)))
    b = np.asarray(jax.vmap(lambda y: f0(0.2, y))(jnp.asarray(ys)))
    np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13)
    # and the paper's own lumped model differs (a third of the pipe, not half)
    c = np.asarray(jax.vmap(lambda y: _field(lumped)(0.2, y))(jnp.asarray(ys)))
    assert np.max(np.abs(c[:, 7] - a[:, 7])) > 1e-3 * np.max(np.abs(a[:, 7]))
    # over a run too, the same solver on both paths
    settings = SolveSettings()
    ts = jnp.linspace(0.0, 5.0, 11)
    y0 = jd.initial_state(p1)
    ya = solve_field(f1, y0, ts, 5.0, settings, max_steps=100_000)[0]
    yb = solve_field(f0, y0, ts, 5.0, settings, max_steps=100_000)[0]
    np.testing.assert_allclose(np.asarray(ya), np.asarray(yb), rtol=1e-9, atol=1e-12)


def test_lumped_default_unchanged():
    # pipe_segments = 0 is the paper's model: the same coefficients, state and field as before
    p = jd.presets["bounce_whirl"].replace(**PIN)
    assert p.pipe_segments == 0 and jd.state_layout(p) == StateLayout() and jd.derive(p).pipe is None
    q = rm.params(**{k: v for k, v in p.to_dict().items() if k in rm.DEFAULTS})
    d = rm.derived(q)
    c = jd.derive(p)
    for k in ("m_a", "J", "k_a", "k_t", "c_t"):
        assert float(getattr(c, k)) == pytest.approx(d[k], rel=1e-14)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        jd.DrillString(c_a_pipe=10.0)  # a plausible pipe damping; unused by the lumped pipe
