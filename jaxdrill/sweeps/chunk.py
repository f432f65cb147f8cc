"""One chunk of a sweep: a group of points solved in one compiled call, sharded across
devices with `jax.shard_map`, and reduced to their per-point records.

The same code runs a chunk wherever it runs: in the sweep's own process
(`execute.run_local`) or in a task on a Dask worker (`cluster.run_task`), both through
`execute.SweepJob.run` → `run_chunk`. Four chunk functions, one per engine and mode:

- "reset" (the vmap engine): `vmap` of diffrax solves, one per point;
- "refill": the pure-JAX lane-refill engine (`refill.py`);
- "native": the compiled kernel (`native/`);
- "continue": a `lax.scan` along the walked axis, `vmap` across the walks, each point
  starting from the previous point's final state.

A compiled chunk function is cached per configuration (`ChunkConfig`, the static part of
the settings), engine, device set and lane count; `TRACE_COUNT` counts its traces (the
tests check that a second sweep of the same configuration does not retrace).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec

from ..analysis.regime import point_record
from ..model.code import fingerprint
from ..model.params import DrillString
from ..model.layout import state_layout
from ..model.vector_field import initial_state
from ..solve.integrate import build_field, run_field, start_state
from ..solve.settings import SolveSettings
from .native.engine import native_solve
from .plan import batched_params, pad_lanes
from .refill import RefillConfig, refill_solve

__all__ = ["ChunkConfig", "TRACE_COUNT", "chunk_fn", "run_chunk", "pilot_order"]

TRACE_COUNT = {"chunk": 0}  # traces of chunk functions (tests check no retracing)
_COMPILED: dict = {}


class ChunkConfig(eqx.Module):
    """The static part of a sweep's configuration (with the settings' static part, the
    key of one compiled function): horizon `t1` and window start `t_transient` (s), the
    window's save spacing `save_dt` (s), the classification's `stick_tol` and `n_peaks`."""

    t1: float
    t_transient: float
    save_dt: float
    stick_tol: float
    n_peaks: int

    @property
    def n_save(self) -> int:
        return max(int(round((self.t1 - self.t_transient) / self.save_dt)) + 1, 2)

    @property
    def ts(self):
        return jnp.linspace(self.t_transient, self.t1, self.n_save)


def _given_or_default(field, y0, use_y0):
    """The point's own start `y0` where `use_y0`, else the field's named start (`p.start`);
    one compiled function serves both (a traced switch)."""
    return jnp.where(use_y0, y0, initial_state(field.p, field.inputs, field.coeffs))


def _fields_and_starts(p, y0_given, use_y0, settings):
    """The batched vector fields of a chunk's points and their start states."""
    fields = jax.vmap(lambda pp: build_field(pp, None, settings))(p)
    y0 = jax.vmap(lambda f, y, u: start_state(f, _given_or_default(f, y, u)))(fields, y0_given, use_y0)
    return fields, y0


def _point(p: DrillString, y0, settings: SolveSettings, cfg: ChunkConfig, use_y0=None):
    """Solve one point from y0 (None: the default state; with `use_y0`, y0 where it is
    True) and reduce it to its record. The field is built once, for the start and the solve."""
    field = build_field(p, None, settings)
    if use_y0 is not None:
        y0 = _given_or_default(field, y0, use_y0)
    sol = run_field(field, y0, cfg.ts, cfg.t1, settings)
    return point_record(sol.field, cfg.ts, sol.ys, sol.code, sol.stats["num_steps"], cfg.t_transient,
                        cfg.stick_tol, cfg.n_peaks)


# The chunk functions of the four modes, traced under `shard_map` (each device its share of
# the points). `static` is the static part of the `SolveSettings`, `dyn` its numbers.

def _reset_body(cfg, static, lanes, p, y0, use_y0, dyn):
    TRACE_COUNT["chunk"] += 1
    s = eqx.combine(dyn, static)
    return jax.vmap(lambda pp, yy, uu: _point(pp, yy, s, cfg, uu))(p, y0, use_y0)


def _refill_body(cfg, static, lanes, p, y0_given, use_y0, dyn):
    TRACE_COUNT["chunk"] += 1
    s = eqx.combine(dyn, static)
    fields, y0 = _fields_and_starts(p, y0_given, use_y0, s)
    rc = RefillConfig(t1=cfg.t1, t_transient=cfg.t_transient, n_save=cfg.n_save, stick_tol=cfg.stick_tol,
                      n_peaks=cfg.n_peaks, max_steps=s.steps_for(cfg.t1), lanes=lanes)
    rec, executed = refill_solve(fields, y0, s, rc)
    # Per device: lane-steps executed, repeated per point (summed back on the host).
    return rec, jnp.full(y0.shape[:1], executed / y0.shape[0])


def _native_body(cfg, static, lanes, p, y0_given, use_y0, dyn):
    TRACE_COUNT["chunk"] += 1
    s = eqx.combine(dyn, static)
    fields, y0 = _fields_and_starts(p, y0_given, use_y0, s)
    rec, executed = native_solve(fields, y0, s, t1=cfg.t1, t_transient=cfg.t_transient, n_save=cfg.n_save,
                                 stick_tol=cfg.stick_tol, n_peaks=cfg.n_peaks, max_steps=s.steps_for(cfg.t1),
                                 lanes=lanes)
    return rec, jnp.full(y0.shape[:1], executed.astype(jnp.float64) / y0.shape[0])


def _continue_body(cfg, static, lanes, p, y0, dyn):
    # p: leaves (seg, lanes); y0: (lanes, n_state). Scan along the axis, vmap across lanes.
    TRACE_COUNT["chunk"] += 1
    s = eqx.combine(dyn, static)

    def step(y, p_k):
        # Continue from the previous final state where it is finite, else reset.
        y_def = jax.vmap(initial_state)(p_k)
        y_in = jnp.where(jnp.all(jnp.isfinite(y), axis=-1, keepdims=True), y, y_def)
        rec = jax.vmap(lambda pp, yy: _point(pp, yy, s, cfg))(p_k, y_in)
        return rec.y_final, rec

    return jax.lax.scan(step, y0, p)[1]


_BODIES = {"reset": _reset_body, "refill": _refill_body, "native": _native_body, "continue": _continue_body}


def chunk_fn(cfg: ChunkConfig, static, mode: str, devices: tuple, lanes: int | None = None):
    """The compiled function of one chunk, cached per configuration, mode, device set and
    (refill, native) lane count. `static` is the static part of the `SolveSettings` (its
    numbers are arguments), and per version of the model's code (`model.code.fingerprint`:
    an edited vector field is compiled afresh, not served from the cache)."""
    key = (cfg, static, mode, devices, lanes if mode in ("refill", "native") else None, fingerprint())
    if key in _COMPILED:
        return _COMPILED[key]
    mesh = Mesh(np.asarray(devices), ("batch",))
    spec, rep = PartitionSpec("batch"), PartitionSpec()
    if mode == "continue":
        in_specs, out_specs = (PartitionSpec(None, "batch"), spec, rep), PartitionSpec(None, "batch")
    else:
        in_specs = (spec, spec, spec, rep)
        out_specs = spec if mode == "reset" else (spec, spec)  # refill, native: + lane-steps executed
    body = functools.partial(_BODIES[mode], cfg, static, lanes)
    fn = jax.jit(jax.shard_map(body, mesh=mesh, in_specs=in_specs, out_specs=out_specs, check_vma=False))
    _COMPILED[key] = fn
    return fn


def run_chunk(p, grid, cfg, settings, mode, chunk, y0_prev, devices, lanes=None):
    """One chunk: (flat record arrays with leading axis = its points, lane-steps executed
    or None). `y0_prev`: in reset mode the chunk's own start states (len(idx), n_state) or None
    (each point's named start); in continue mode the previous points' final states."""
    dyn, static = eqx.partition(settings, eqx.is_array)
    fn = chunk_fn(cfg, static, mode, devices, lanes)
    ndev = len(devices)
    idx = chunk["idx"]
    if mode != "continue":
        pb = pad_lanes(batched_params(p, grid, idx), len(idx), ndev)
        use = np.full(len(idx), y0_prev is not None)
        y0c = np.zeros((len(idx), state_layout(p).size)) if y0_prev is None else np.asarray(y0_prev, dtype=np.float64)
        out = fn(pb, pad_lanes(jnp.asarray(y0c), len(idx), ndev), pad_lanes(jnp.asarray(use), len(idx), ndev), dyn)
        rec, executed = (out, None) if mode == "reset" else out
        flat = {k: v[: len(idx)] for k, v in rec.to_flat().items()}
        return flat, (None if executed is None else float(np.sum(np.asarray(executed))))
    seg, lanes_ = idx.shape
    pb = batched_params(p, grid, idx.ravel())
    pb = jax.tree_util.tree_map(lambda a: a.reshape(seg, lanes_), pb)
    y0 = jax.vmap(initial_state)(jax.tree_util.tree_map(lambda a: a[0], pb)) if y0_prev is None else jnp.asarray(y0_prev)
    pb, y0 = pad_lanes(pb, lanes_, ndev, axis=1), pad_lanes(y0, lanes_, ndev)
    rec = fn(pb, y0, dyn)
    flat = {k: v[:, :lanes_].reshape((seg * lanes_,) + v.shape[2:]) for k, v in rec.to_flat().items()}
    return flat, None


def pilot_order(p, grid, cfg, settings, idx, devices, y0_all=None):
    """Short runs (10% of the horizon, coarse save grid) to estimate each point's step
    count; the points `idx` sorted by it, so that lanes of a chunk finish together."""
    t_p = max(min(cfg.t1, 10.0), 0.1 * cfg.t1)
    pcfg = ChunkConfig(t1=t_p, t_transient=0.5 * t_p, save_dt=0.5 * t_p / 4, stick_tol=cfg.stick_tol, n_peaks=2)
    y0 = None if y0_all is None else y0_all[idx]
    flat, _ = run_chunk(p, grid, pcfg, settings, "reset", dict(idx=idx), y0, devices)
    return idx[np.argsort(-flat["num_steps"], kind="stable")]
