"""One solve pipeline: `SolveSettings` (checks, traced tolerances), the refill engine on
diffrax's public solver surface (every explicit RK method against a `diffrax.diffeqsolve`
of the model's field written out here), one chunk body for every engine, engine
combinations that cannot be honoured, and `SweepResult` as a pytree."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd
import jaxdrill.sweeps.chunk as chunk_mod
from jaxdrill.analysis import FLAG_NAMES, Regime, point_record
from jaxdrill.solve import EXACT, SMOOTH, RESULTS
from jaxdrill.solve.integrate import TRACE_COUNT, build_field
from jaxdrill.sweeps.native import available as native_available
from jaxdrill.sweeps.result import FORMAT_VERSION

P = jd.presets["bounce_whirl"].replace(start="steady")  # bouncing points, on-centre start
# No contact switching within the run (rpm 60-80 at 50-60 kN: the bit stays on the rock),
# so two integrators agree to their tolerance and flags must agree exactly.
GRID = {"rpm": np.array([60.0, 80.0]), "wob": np.array([50e3, 60e3])}
KW = dict(t1=2.0, t_transient=1.0, progress=False, chunk_size=4)


# --------------------------------------------------------------------------------------
# SolveSettings
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("kw, name", [
    (dict(rtol=0.0), "rtol"), (dict(atol=-1.0), "atol"), (dict(rtol=np.nan), "rtol"), (dict(delta=0.0), "delta"),
    (dict(contact="soft"), "contact"), (dict(max_steps=0), "max_steps"), (dict(max_steps=2.5), "max_steps"),
    (dict(solver="rk4"), "solver"), (dict(solver=diffrax.Euler()), "solver"), (dict(rtol="tight"), "rtol"),
    (dict(adjoint="fast"), "adjoint"),
])
def test_settings_check_themselves_and_name_the_field(kw, name):
    with pytest.raises(ValueError, match=f"`{name}`"):
        jd.SolveSettings(**kw)


def test_settings_defaults_replace_and_record():
    assert isinstance(EXACT.solver, diffrax.Tsit5) and EXACT.contact == "exact"
    assert float(EXACT.rtol) == 1e-8 and float(EXACT.atol) == 1e-10 and float(EXACT.delta) == 1e-4
    assert isinstance(SMOOTH.solver, diffrax.Dopri5) and SMOOTH.contact == "smooth" and float(SMOOTH.rtol) == 1e-7
    s = EXACT.replace(rtol=1e-9, solver="dopri8")
    assert isinstance(s.solver, diffrax.Dopri8) and float(s.rtol) == 1e-9 and float(EXACT.rtol) == 1e-8
    assert s.to_dict() == dict(solver="Dopri8", rtol=1e-9, atol=1e-10, contact="exact", delta=1e-4,
                               max_steps=None, adjoint=None)
    with pytest.raises(ValueError, match="Unknown solver setting"):
        EXACT.replace(tolerance=1e-3)
    # Budgets: forward solves a loop bound; differentiated ones sized by the horizon.
    assert EXACT.steps_for(5.0) == 1_000_000 and EXACT.steps_for(5.0, differentiated=True) == 4000
    assert EXACT.replace(max_steps=77).steps_for(5.0, differentiated=True) == 77
    # The numbers are array leaves (traced by filter_jit), the switches are static.
    leaves = jax.tree_util.tree_leaves(EXACT)
    assert len(leaves) == 3 and all(np.asarray(v).dtype == np.float64 for v in leaves)


def test_new_tolerance_does_not_retrace_simulate():
    p = jd.presets["normal"]
    ts = np.linspace(0.0, 0.5, 11)
    a = jd.simulate(p, t1=0.5, ts=ts, rtol=1e-6, atol=1e-8)
    n = TRACE_COUNT["solve"]
    b = jd.simulate(p, t1=0.5, ts=ts, rtol=1e-9, atol=1e-11)
    c = jd.simulate(p, t1=0.5, ts=ts, settings=jd.SolveSettings(rtol=1e-10, atol=1e-12, delta=3e-4))
    assert TRACE_COUNT["solve"] == n
    # ... and the tolerance was used: tighter runs take more steps.
    steps = [int(t.stats["num_steps"]) for t in (a, b, c)]
    assert steps[0] < steps[1] < steps[2], steps


def test_new_tolerance_does_not_retrace_sweep():
    jd.sweep(P, GRID, rtol=1e-6, atol=1e-8, **KW)
    n = chunk_mod.TRACE_COUNT["chunk"]
    a = jd.sweep(P, GRID, rtol=1e-7, atol=1e-9, **KW)
    b = jd.sweep(P, GRID, rtol=1e-9, atol=1e-11, **KW)
    assert chunk_mod.TRACE_COUNT["chunk"] == n
    assert np.all(b.num_steps > a.num_steps)
    assert a.meta["config"]["rtol"] == 1e-7 and b.meta["config"]["rtol"] == 1e-9


# --------------------------------------------------------------------------------------
# The refill engine runs the user's explicit RK method as diffeqsolve does
# --------------------------------------------------------------------------------------

# Heun is second order: a looser tolerance keeps its step count (and test time) small.
SOLVERS = [("tsit5", 1e-8), ("dopri5", 1e-8), ("dopri8", 1e-8), ("bosh3", 1e-8), ("heun", 1e-6)]


def _diffeqsolve_records(settings: jd.SolveSettings):
    """The records of GRID's points (C order) from `diffrax.diffeqsolve` called here: the
    model's vector field of each point, its named start, the user's solver, diffrax's
    PIDController at the settings' tolerances; the window classified by the one classifier
    (`point_record`). None of the sweep's engines is involved."""
    t1, tt = KW["t1"], KW["t_transient"]
    ts = jnp.linspace(tt, t1, round((t1 - tt) / 0.01) + 1)  # the sweep's default save_dt
    ps = [P.replace(rpm=float(r), wob=float(w)) for r in GRID["rpm"] for w in GRID["wob"]]
    batch = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *ps)

    def one(p):
        field = build_field(p, None, settings)
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(lambda t, y, args: field(t, y)), settings.solver, t0=0.0, t1=t1, dt0=None,
            y0=jd.initial_state(p), saveat=diffrax.SaveAt(ts=ts),
            stepsize_controller=diffrax.PIDController(rtol=settings.rtol, atol=settings.atol), max_steps=100_000)
        return point_record(field, ts, sol.ys, jnp.asarray(RESULTS.SUCCESS), sol.stats["num_steps"], tt)

    rec = jax.jit(jax.vmap(one))(batch)
    return jax.tree_util.tree_map(lambda a: np.asarray(a).reshape((2, 2) + a.shape[1:]), rec)


@pytest.mark.parametrize("solver, rtol", SOLVERS)
def test_refill_matches_diffeqsolve_for_each_explicit_rk_solver(solver, rtol):
    s = jd.SolveSettings(solver=solver, rtol=rtol, atol=rtol * 1e-2)
    ref = _diffeqsolve_records(s)
    res = jd.sweep(P, GRID, engine="refill", settings=s, **KW)
    assert res.meta["config"]["engine"] == "refill" and res.meta["config"]["solver"] == type(s.solver).__name__
    np.testing.assert_array_equal(res.result, RESULTS.SUCCESS)
    for k in FLAG_NAMES:
        np.testing.assert_array_equal(res.flags[k], getattr(ref, k), err_msg=k)
    # Solver tolerance: two step sequences of the same method (the refill engine also
    # ends steps on save times), each with local error ~rtol, over 2 s.
    tol = 100 * rtol
    for k in ("min_z", "max_phi_dot", "min_phi_dot", "mean_phi_dot", "max_r", "mean_torque", "mean_rop"):
        np.testing.assert_allclose(res.metrics[k], ref.metrics[k], rtol=tol, err_msg=k)
    # final states (diffeqsolve's last save is t1), each component against its own scale (x, y cross zero)
    err = np.abs(res.y_final - ref.y_final) / np.max(np.abs(ref.y_final), axis=(0, 1))
    assert np.max(err) < tol, np.max(err, axis=(0, 1))
    # Same method and controller; the refill engine may shorten a step so that at most two
    # save times fall inside it (never lengthen one), which costs high-order methods with
    # long steps (Dopri8 here: ~0.04 s steps against 0.01 s saves) extra steps.
    ratio = res.num_steps / ref.num_steps
    assert np.all((ratio > 0.85) & (ratio < 1.7)), ratio


def test_refill_reads_the_tableau_it_is_given():
    # Different tableaux give different step sequences: the engine does not run Tsit5 for all.
    steps = {name: jd.sweep(P, GRID, engine="refill", solver=name, rtol=1e-8, atol=1e-10, **KW).num_steps
             for name in ("tsit5", "dopri8")}
    assert np.all(steps["dopri8"] < steps["tsit5"]), steps


# --------------------------------------------------------------------------------------
# One chunk body serves every engine
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("engine, mode", [("vmap", "reset"), ("refill", "reset"), ("native", "reset"),
                                          ("vmap", "continue")])
def test_one_chunk_body_serves_every_engine(engine, mode, monkeypatch):
    if engine == "native" and not native_available()[0]:
        pytest.skip(f"native kernel not available: {native_available()[1]}")
    seen = []
    body = chunk_mod._body

    def spy(eng, cfg, static, walk, *args):  # the one body, traced once per compiled chunk
        seen.append((eng.name, walk))
        return body(eng, cfg, static, walk, *args)

    monkeypatch.setattr(chunk_mod, "_body", spy)
    monkeypatch.setattr(chunk_mod, "_COMPILED", {})  # compile afresh (a trace), from the persistent cache
    n = chunk_mod.TRACE_COUNT["chunk"]
    grid = GRID if mode == "reset" else {"rpm": GRID["rpm"]}
    res = jd.sweep(P, grid, mode=mode, engine=engine, **KW)
    assert seen == [(engine, mode == "continue")] and chunk_mod.TRACE_COUNT["chunk"] == n + 1
    assert res.meta["config"]["engine"] == engine
    np.testing.assert_array_equal(res.result, RESULTS.SUCCESS)


# --------------------------------------------------------------------------------------
# What cannot be honoured raises; nothing is swapped silently
# --------------------------------------------------------------------------------------


def test_refill_with_an_implicit_solver_raises():
    with pytest.raises(ValueError, match="engine='refill'.*Kvaerno5"):
        jd.sweep(P, GRID, engine="refill", solver=diffrax.Kvaerno5(), **KW)


def test_refill_in_continue_mode_raises():
    with pytest.raises(ValueError, match="engine='refill' runs reset-mode"):
        jd.sweep(P, {"rpm": GRID["rpm"]}, mode="continue", engine="refill", **KW)


# --------------------------------------------------------------------------------------
# SweepResult is a pytree: merge, select and assembly are tree maps; save/load round-trip
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def grid_result():
    return jd.sweep(P, GRID, **KW)


def _leaves_equal(a, b):
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_sweep_result_is_a_pytree(grid_result):
    res = grid_result
    leaves, treedef = jax.tree_util.tree_flatten(res)
    again = jax.tree_util.tree_unflatten(treedef, leaves)
    assert again.dims == res.dims and again.meta == res.meta
    _leaves_equal(again, res)
    # every leaf of the record has the grid's shape in front
    for leaf in jax.tree_util.tree_leaves(res.record):
        assert np.shape(leaf)[:2] == res.shape
    doubled = jax.tree_util.tree_map(lambda a: np.concatenate([a, a]), res.record)
    assert doubled.result.shape == (2 * res.shape[0], res.shape[1])


def test_merge_of_split_parts_gives_the_whole(grid_result):
    res = grid_result
    mask = np.array([[True, False], [False, True]])

    def part(keep, label=None):
        def hide(a):
            m = keep.reshape(keep.shape + (1,) * (a.ndim - keep.ndim))
            fill = RESULTS.NOT_COMPUTED if a.dtype.kind in "iu" else (False if a.dtype == bool else np.nan)
            return np.where(m, a, fill)

        return jd.SweepResult(dims=res.dims, axes=res.axes, record=jax.tree_util.tree_map(hide, res.record),
                              meta=dict(res.meta) if label is None else dict(res.meta, part=label))

    merged = jd.SweepResult.merge([part(mask, [0, 2]), part(~mask, [1, 2])])
    _leaves_equal(merged.record, res.record)
    assert "part" not in merged.meta
    with pytest.raises(ValueError, match="part 1/2 of this sweep is missing"):
        jd.SweepResult.merge([part(mask, [0, 2])])
    with pytest.raises(ValueError, match="none of the parts"):  # unlabelled parts: the points decide
        jd.SweepResult.merge([part(mask)])


def test_select_save_load_round_trip(grid_result, tmp_path):
    row = grid_result.select(wob=60e3)
    assert row.dims == ("rpm",) and row.shape == (2,)
    _leaves_equal(row.record, jax.tree_util.tree_map(lambda a: a[:, 1], grid_result.record))
    path = row.save(tmp_path / "row.npz")
    back = jd.SweepResult.load(path)
    assert back.dims == row.dims
    _leaves_equal(back, row)
    assert isinstance(back.record, Regime) and back.record.bit_bounce.dtype == bool


def test_load_refuses_records_of_another_format(grid_result, tmp_path):
    # Only the current record format is read: a file of format 1 (prefixed names), 2 (no
    # troughs) or 3 (no penetrations) is refused by name, never read as if it were whole.
    from jaxdrill.files import atomic_savez

    res = grid_result
    arrays = {k: v for k, v in res.record.to_flat().items() if not k.startswith("trough")}
    arrays.update({f"coord__{d}": np.asarray(v) for d, v in res.coords.items()})
    for version in (1, 2, 3):
        atomic_savez(tmp_path / "old.npz", arrays, dict(res.meta, dims=list(res.dims), format_version=version))
        with pytest.raises(ValueError, match=f"format {version}; this jaxdrill reads format {FORMAT_VERSION} only"):
            jd.SweepResult.load(tmp_path / "old.npz")
    # the current format without its troughs is an incomplete file, not a record with NaN troughs
    atomic_savez(tmp_path / "cut.npz", arrays, dict(res.meta, dims=list(res.dims), format_version=FORMAT_VERSION))
    with pytest.raises(ValueError, match=r"not a complete jaxdrill sweep file \(missing 'troughs"):
        jd.SweepResult.load(tmp_path / "cut.npz")
    res.save(tmp_path / "now.npz")
    _leaves_equal(jd.SweepResult.load(tmp_path / "now.npz").record, res.record)
