"""One chunk of a sweep: a group of points solved in one compiled call, sharded across
devices with `jax.shard_map`, and reduced to their per-point records.

The same code runs a chunk wherever it runs: in the sweep's own process
(`execute.run_local`) or in a task on a Dask worker (`cluster.run_task`), both through
`execute.SweepJob.run` → `run_chunk`. One chunk body serves every engine (`engines.py`):
it builds the points' vector fields and start states once and hands them to the engine's
`solve`; in continue mode it scans that along the walked axis (`lax.scan`; the engines
that run continue mode are vmap across the walks), each point starting from the previous
point's final state.

A compiled chunk function is cached per configuration (`ChunkConfig`), the settings'
static part, engine, mode and device set; `TRACE_COUNT` counts its traces (the tests check
that a second sweep of the same configuration does not retrace).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec

from ..model.code import fingerprint
from ..model.layout import state_layout
from ..model.vector_field import initial_state
from ..solve.integrate import build_field, start_state
from .config import ChunkConfig
from .engines import AbstractEngine, VmapEngine
from .plan import batched_params, pad_lanes

__all__ = ["TRACE_COUNT", "chunk_fn", "run_chunk", "pilot_order"]

TRACE_COUNT = {"chunk": 0}  # traces of chunk functions (tests check no retracing)
_COMPILED: dict = {}


def _fields_and_starts(p, y0, settings):
    """The batched vector fields of a group of points and their start states: a point's
    row of `y0` where it is finite (its own start, or the previous point's final state),
    else the field's named start (`p.start`); one compiled function serves both (a traced
    switch)."""
    fields = jax.vmap(lambda pp: build_field(pp, None, settings))(p)

    def start(f, y):
        named = initial_state(f.p, f.inputs, f.coeffs)
        return start_state(f, jnp.where(jnp.all(jnp.isfinite(y)), y, named))

    return fields, jax.vmap(start)(fields, y0)


def _solve(engine: AbstractEngine, cfg: ChunkConfig, settings, p, y0):
    fields, y = _fields_and_starts(p, y0, settings)
    rec, executed = engine.solve(fields, y, settings, cfg)
    # Per device: lane-steps executed, repeated per point (summed back on the host).
    steps = None if executed is None else jnp.full(y.shape[:1], executed.astype(jnp.float64) / y.shape[0])
    return rec, steps


def _body(engine: AbstractEngine, cfg: ChunkConfig, static, walk: bool, p, y0, dyn):
    """The chunk function, traced under `shard_map` (each device its share of the points):
    `static` is the static part of the `SolveSettings`, `dyn` its numbers. Reset mode: p's
    leaves and y0 have the points in front; a walk (continue mode): p's leaves are
    (segments, walks), y0 (walks, n_state)."""
    TRACE_COUNT["chunk"] += 1
    s = eqx.combine(dyn, static)
    if not walk:
        return _solve(engine, cfg, s, p, y0)

    def step(y, p_k):  # y: the previous points' final states (NaN where they failed: reset)
        rec, steps = _solve(engine, cfg, s, p_k, y)
        return rec.y_final, (rec, steps)

    return jax.lax.scan(step, y0, p)[1]


def chunk_fn(cfg: ChunkConfig, static, engine: AbstractEngine, mode: str, devices: tuple):
    """The compiled function of one chunk, cached per configuration (its lanes included),
    the static part of the `SolveSettings` (its numbers are arguments), engine, mode and
    device set, and per version of the model's code (`model.code.fingerprint`: an edited
    vector field is compiled afresh, not served from the cache)."""
    key = (cfg, static, engine, mode, devices, fingerprint())
    if key in _COMPILED:
        return _COMPILED[key]
    mesh = Mesh(np.asarray(devices), ("batch",))
    walk = mode == "continue"
    points = PartitionSpec(None, "batch") if walk else PartitionSpec("batch")
    in_specs, out_specs = (points, PartitionSpec("batch"), PartitionSpec()), (points, points)
    body = functools.partial(_body, engine, cfg, static, walk)
    fn = jax.jit(jax.shard_map(body, mesh=mesh, in_specs=in_specs, out_specs=out_specs, check_vma=False))
    _COMPILED[key] = fn
    return fn


def run_chunk(p, grid, cfg: ChunkConfig, settings, engine: AbstractEngine, mode: str, chunk, y0_prev, devices):
    """One chunk: (flat record arrays with leading axis = its points, lane-steps executed
    or None). `y0_prev`: in reset mode the chunk's own start states (len(idx), n_state) or
    None (each point's named start); in continue mode the previous points' final states,
    or None (the walks' first points from their named start)."""
    dyn, static = eqx.partition(settings, eqx.is_array)
    fn = chunk_fn(cfg, static, engine, mode, devices)
    ndev = len(devices)
    idx = chunk["idx"]
    walks = idx.shape[-1]  # reset mode: the points; continue mode: (segments, walks)
    pb = batched_params(p, grid, idx.ravel())
    if mode == "continue":
        pb = jax.tree_util.tree_map(lambda a: a.reshape(idx.shape), pb)
        if y0_prev is None:
            # The walks' first points from their named start, evaluated here op by op as
            # ever (the compiled chunk's fused arithmetic differs in the last bit): their
            # records stay those of earlier versions, bit for bit.
            y0_prev = jax.vmap(initial_state)(jax.tree_util.tree_map(lambda a: a[0], pb))
    # NaN: no start given, the point's named start (`_fields_and_starts`)
    y0 = np.full((walks, state_layout(p).size), np.nan) if y0_prev is None else np.asarray(y0_prev, np.float64)
    pb = pad_lanes(pb, walks, ndev, axis=1 if mode == "continue" else 0)
    rec, steps = fn(pb, pad_lanes(jnp.asarray(y0), walks, ndev), dyn)
    if mode == "continue":
        flat = {k: v[:, :walks].reshape((idx.size,) + v.shape[2:]) for k, v in rec.to_flat().items()}
    else:
        flat = {k: v[:walks] for k, v in rec.to_flat().items()}
    return flat, (None if steps is None else float(np.sum(np.asarray(steps))))


def pilot_order(p, grid, cfg: ChunkConfig, settings, idx, devices, y0_all=None):
    """Short runs of the vmap engine (10% of the horizon, coarse save grid) to estimate each
    point's step count; the points `idx` sorted by it, so that lanes of a chunk finish
    together."""
    t_p = max(min(cfg.t1, 10.0), 0.1 * cfg.t1)
    pcfg = ChunkConfig(t1=t_p, t_transient=0.5 * t_p, save_dt=0.5 * t_p / 4, stick_tol=cfg.stick_tol, n_peaks=2)
    y0 = None if y0_all is None else y0_all[idx]
    flat, _ = run_chunk(p, grid, pcfg, settings, VmapEngine(), "reset", dict(idx=idx), y0, devices)
    return idx[np.argsort(-flat["num_steps"], kind="stable")]
