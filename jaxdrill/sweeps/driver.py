"""`sweep`: whole grids of operating points (RPM×WOB, length, well diameter, ...) in one
compiled, device-sharded call per chunk, keeping only the per-point records.

Data flow: grid -> flat list of points -> chunks of `chunk_size` points -> each chunk
solved under `shard_map` over the local devices by one engine -> per-point `Regime`
records (flags, metrics, peaks and troughs, result code, steps, final state) -> one
`SweepResult`. Dense trajectories exist only inside a chunk, on the window's save grid. The
chunks run here (`execute.run_local`) or as tasks on a Dask cluster's workers (`client=`,
`cluster.py`), with the same chunk code; `part=` keeps the chunks (or points) of one part of
several (`parts.py`, `plan.plan_chunks`).

Engines (`engine=`): "native" (`native/`: a compiled Tsit5 kernel called through the XLA
FFI, SIMD lanes with refill; reset mode, Tsit5 with the I-controller, CPU devices),
"refill" (`refill.py`: the pure-JAX lane-refill engine, any explicit RK solver, any device,
the reference) and "vmap" (`vmap` of diffrax solves, every lane stepping until the slowest
finishes). `engine=None` takes "native" where it applies (and the kernel builds), else
"refill" where that applies, else "vmap", and records which one ran; an explicit engine
that cannot run the request raises `ValueError`.

Two ways to start each point (the paper's "reset" and "previous"):
- `mode="reset"`: every point from the default initial state (docs/model.md section 5);
- `mode="continue"`: walk `axis` in order (or reversed), each point starting from the
  previous point's final state; a `lax.scan` over that axis, `vmap` across the others.
"""

from __future__ import annotations

import pathlib
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec

from ..analysis.regime import STICK_TOL, default_t_transient, point_record
from ..model.params import DrillString
from ..model.vector_field import check_start, initial_state
from ..solve.settings import EXACT, SolveSettings, resolve_settings
from ..solve.integrate import build_field, check_t1, run_field, start_state
from ..solve.memory import check_save_memory
from .plan import (batched_params, check_grid, check_point_starts, default_chunk_size, default_lanes, fingerprint,
                   pad_lanes, plan_chunks)
from .execute import SweepJob, run_local
from .parts import check_part
from .progress import Progress
from .native import build as native_build
from .native.engine import check_native, native_solve
from .refill import RefillConfig, check_refill_solver, refill_solve
from .result import FORMAT_VERSION, SweepResult
from .store import ChunkStore

__all__ = ["sweep", "SweepInterrupted", "TRACE_COUNT"]

TRACE_COUNT = {"chunk": 0}  # traces of chunk functions (tests check no retracing)
_COMPILED: dict = {}


class SweepInterrupted(RuntimeError):
    """Raised when `max_chunks` stops a sweep early (finished chunks are on disk)."""


class _Config(eqx.Module):
    """The static part of a sweep's configuration (with the settings' static part, the
    key of one compiled function): horizon, window grid, classification."""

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


def _point(p: DrillString, y0, settings: SolveSettings, cfg: _Config, use_y0=None):
    """Solve one point from y0 (None: the default state; with `use_y0`, y0 where it is
    True) and reduce it to its record. The field is built once, for the start and the solve."""
    field = build_field(p, None, settings)
    if use_y0 is not None:
        y0 = _given_or_default(field, y0, use_y0)
    sol = run_field(field, y0, cfg.ts, cfg.t1, settings)
    return point_record(sol.field, cfg.ts, sol.ys, sol.code, sol.stats["num_steps"], cfg.t_transient,
                        cfg.stick_tol, cfg.n_peaks)


def _chunk_fn(cfg: _Config, static, mode: str, devices: tuple, lanes: int | None = None):
    """The compiled function of one chunk, cached per configuration, engine and device
    set. `static` is the static part of the `SolveSettings` (its numbers are arguments)."""
    key = (cfg, static, mode, devices, lanes if mode == "refill" else None)
    if key in _COMPILED:
        return _COMPILED[key]
    mesh = Mesh(np.asarray(devices), ("batch",))
    spec, rep = PartitionSpec("batch"), PartitionSpec()

    if mode == "reset":

        def body(p, y0, use_y0, dyn):
            TRACE_COUNT["chunk"] += 1
            s = eqx.combine(dyn, static)
            return jax.vmap(lambda pp, yy, uu: _point(pp, yy, s, cfg, uu))(p, y0, use_y0)

        in_specs, out_spec = (spec, spec, spec, rep), spec
    elif mode == "refill":

        def body(p, y0_given, use_y0, dyn):
            TRACE_COUNT["chunk"] += 1
            s = eqx.combine(dyn, static)
            fields, y0 = _fields_and_starts(p, y0_given, use_y0, s)
            rc = RefillConfig(t1=cfg.t1, t_transient=cfg.t_transient, n_save=cfg.n_save, stick_tol=cfg.stick_tol,
                              n_peaks=cfg.n_peaks, max_steps=s.steps_for(cfg.t1), lanes=lanes)
            rec, executed = refill_solve(fields, y0, s, rc)
            # Per device: lane-steps executed, repeated per point (summed back on the host).
            return rec, jnp.full(y0.shape[:1], executed / y0.shape[0])

        in_specs, out_spec = (spec, spec, spec, rep), (spec, spec)
    elif mode == "native":

        def body(p, y0_given, use_y0, dyn):
            TRACE_COUNT["chunk"] += 1
            s = eqx.combine(dyn, static)
            fields, y0 = _fields_and_starts(p, y0_given, use_y0, s)
            rec, executed = native_solve(fields, y0, s, t1=cfg.t1, t_transient=cfg.t_transient, n_save=cfg.n_save,
                                         stick_tol=cfg.stick_tol, n_peaks=cfg.n_peaks,
                                         max_steps=s.steps_for(cfg.t1))
            return rec, jnp.full(y0.shape[:1], executed.astype(jnp.float64) / y0.shape[0])

        in_specs, out_spec = (spec, spec, spec, rep), (spec, spec)
    else:
        # p: leaves (seg, lanes); y0: (lanes, 9). Scan along the axis, vmap across lanes.
        def body(p, y0, dyn):
            TRACE_COUNT["chunk"] += 1
            s = eqx.combine(dyn, static)

            def step(y, p_k):
                # Continue from the previous final state where it is finite, else reset.
                y_def = jax.vmap(initial_state)(p_k)
                y_in = jnp.where(jnp.all(jnp.isfinite(y), axis=-1, keepdims=True), y, y_def)
                rec = jax.vmap(lambda pp, yy: _point(pp, yy, s, cfg))(p_k, y_in)
                return rec.y_final, rec

            return jax.lax.scan(step, y0, p)[1]

        in_specs, out_spec = (PartitionSpec(None, "batch"), spec, rep), PartitionSpec(None, "batch")
    fn = jax.jit(jax.shard_map(body, mesh=mesh, in_specs=in_specs, out_specs=out_spec, check_vma=False))
    _COMPILED[key] = fn
    return fn


def _run_chunk(p, grid, cfg, settings, mode, chunk, y0_prev, devices, lanes=None):
    """One chunk: (flat record arrays with leading axis = its points, lane-steps executed).
    `y0_prev`: in reset mode the chunk's own start states (len(idx), 9) or None (each
    point's named start); in continue mode the previous points' final states."""
    dyn, static = eqx.partition(settings, eqx.is_array)
    fn = _chunk_fn(cfg, static, mode, devices, lanes)
    ndev = len(devices)
    idx = chunk["idx"]
    if mode in ("reset", "refill", "native"):
        pb = pad_lanes(batched_params(p, grid, idx), len(idx), ndev)
        use = np.full(len(idx), y0_prev is not None)
        y0c = np.zeros((len(idx), 9)) if y0_prev is None else np.asarray(y0_prev, dtype=np.float64)
        out = fn(pb, pad_lanes(jnp.asarray(y0c), len(idx), ndev), pad_lanes(jnp.asarray(use), len(idx), ndev), dyn)
        rec, executed = out if mode in ("refill", "native") else (out, None)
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


def _pilot_order(p, grid, cfg, settings, idx, devices, y0_all=None):
    """Short runs (10% of the horizon, coarse save grid) to estimate each point's step
    count; points sorted by it so that lanes of a chunk finish together."""
    t_p = max(min(cfg.t1, 10.0), 0.1 * cfg.t1)
    pcfg = _Config(t1=t_p, t_transient=0.5 * t_p, save_dt=0.5 * t_p / 4, stick_tol=cfg.stick_tol, n_peaks=2)
    y0 = None if y0_all is None else y0_all[idx]
    flat, _ = _run_chunk(p, grid, pcfg, settings, "reset", dict(idx=idx), y0, devices)
    return idx[np.argsort(-flat["num_steps"], kind="stable")]


def _choose_engine(engine, mode, settings, platform: str = "cpu") -> str:
    if engine not in (None, "native", "refill", "vmap"):
        raise ValueError(f"`engine` must be 'native', 'refill', 'vmap' or None (automatic), got {engine!r}.")
    if engine == "native":
        if mode != "reset":
            raise ValueError("engine='native' runs reset-mode sweeps only (mode='continue' walks an axis with "
                             "vmap + scan); pass engine='vmap' or engine=None.")
        check_native(settings, platform)
        return "native"
    if engine is None and mode == "reset" and platform == "cpu":
        try:
            check_native(settings, platform)
            return "native"
        except ValueError:
            pass
    if engine == "refill":
        if mode != "reset":
            raise ValueError("engine='refill' runs reset-mode sweeps only (mode='continue' walks an axis with "
                             "vmap + scan); pass engine='vmap' or engine=None.")
        check_refill_solver(settings)
        return "refill"
    if engine is None and mode == "reset":
        try:
            check_refill_solver(settings)
            return "refill"
        except ValueError:
            return "vmap"
    return "vmap"


def sweep(
    p: DrillString,
    grid: dict,
    *,
    t1: float = 200.0,
    t_transient: float | None = None,
    mode: str = "reset",
    axis: str | None = None,
    reverse: bool = False,
    chunk_size: int | None = None,
    out=None,
    overwrite: bool = False,
    progress: bool | None = None,
    order: str = "given",
    engine: str | None = None,
    lanes: int | None = None,
    settings: SolveSettings | None = None,
    save_dt: float = 0.01,
    stick_tol: float = STICK_TOL,
    n_peaks: int = 32,
    devices=None,
    max_chunks: int | None = None,
    part: tuple[int, int] | None = None,
    start: str | None = None,
    y0=None,
    client=None,
    **shortcuts,
) -> SweepResult:
    """Simulate every point of the Cartesian product of `grid` and classify each.

    **Arguments**
    - `p`: base `DrillString`; `grid` maps field names to 1-D values, e.g.
      `{"rpm": np.linspace(10, 80, 64), "wob": np.linspace(10e3, 100e3, 64)}`.
    - `t1`, `t_transient`: horizon and start of the classification window (s);
      `t_transient=None` (default) is min(100 s, t1/2), the package's one rule
      (`jaxdrill.analysis.default_t_transient`).
    - `mode`: "reset" (every point from its start state) or "continue" (walk
      `axis` in order, each point from the previous point's final state; `reverse=True`
      walks it backwards, e.g. a down-sweep of rotary speed).
    - `engine`: None (default: "native" for reset mode with Tsit5 and the I-controller on
      CPU devices where the kernel builds, else "refill" for reset mode with an explicit
      Runge-Kutta solver, else "vmap"), "native" (the compiled kernel of `native/`: SIMD
      lanes with refill, its lane count fixed by the build; `lanes` does not apply),
      "refill" (each device runs `lanes` lanes and gives a lane the
      next point as soon as its current one finishes; default `lanes`: about half of a
      device's share of a chunk, 8 to 64) or "vmap" (`vmap` of diffrax solves, every lane
      of a chunk stepping until the slowest finishes). `res.meta["config"]["engine"]`
      records the engine that ran.
    - `chunk_size`: points per compiled call (default on the CPU 1024 for "native" and "refill", 128 for
      "vmap" and "continue", 64x that on an accelerator); memory holds one chunk's (vmap) or
      `lanes`' (refill) dense window.
      In "continue" mode it bounds lanes × axis steps per call.
    - `out`: path of a `.npz` result. Finished chunks go to `<out>.parts/` as they finish
      (atomically) and a rerun of the same sweep reuses them; a mismatched or corrupt file
      is refused with `ValueError` unless `overwrite=True`.
    - `progress`: None (default) shows a header line saying what is swept, then progress
      over points with rate and ETA on stderr (a tqdm bar on a terminal, a widget in a
      notebook, a plain line every 10 % or 10 s elsewhere); False shows nothing.
    - `order`: "given", or "pilot": a short pilot run of every point estimates its step
      count and points are grouped into chunks by it (better lane efficiency; with
      `client`, the pilot runs in this process).
    - `settings`: a `SolveSettings` (default `EXACT`), or its fields as keyword shortcuts
      (`rtol=`, `solver=`, `contact=`, ...). `save_dt`: spacing (s) of the window's save
      grid; `stick_tol`, `n_peaks` (maxima, and minima, kept per variable): the classification.
    - `start`: the named start state of every point ("steady", "wall" or "rest";
      docs/model.md section 5); default `p.start`. In continue mode it starts each walk.
      Or `y0`: every point's own start, an array of shape grid shape + (9,) (reset mode;
      a grid may carry an index axis `"sample"`, values 0..n−1, for several starts per
      operating point, as `basin_stability` does).
    - `devices` (default all local devices): across which each chunk is sharded;
      `max_chunks` stops after that many new chunks (for tests of resumption).
    - `part=(k, n)`: compute only part k of n (one process of a multi-host run or one task
      of a job array; docs/cluster.md): the result holds code -1 ("not computed") elsewhere,
      and `SweepResult.merge` joins the n parts. Whole chunks where the sweep has at least n
      (the merge then equals the one-process sweep to the last bit), else every n-th point
      (every n-th walk in continue mode), so any grid of at least n points (walks) splits.
    - `client`: a `dask.distributed.Client` (`pip install 'jaxdrill[dask]'`): the chunks
      run as tasks on the cluster's workers, each on its own `jax.local_devices()` with the
      same engine (`devices` does not apply); a task of a worker that dies is run again
      elsewhere. With `out` (a path every worker can reach) each finished chunk is written
      by its worker, so a rerun recomputes no finished chunk; without it the chunks are
      gathered here. Default `chunk_size`: ceil(points / (4 x workers)) (walks in continue
      mode), at most the engine's default, so that every worker gets work. docs/cluster.md.

    Failed points keep their result code and NaN metrics; the other points stand.
    """
    t_start = time.perf_counter()
    if not isinstance(p, DrillString):
        raise TypeError(f"`p` must be a jaxdrill.DrillString, got {type(p).__name__}.")
    settings = resolve_settings(settings, EXACT, shortcuts)
    grid = check_grid(p, grid)
    t1 = check_t1(t1)
    t_transient = float(default_t_transient(t1, t_transient))
    if not (0 <= t_transient < t1):
        raise ValueError(f"`t_transient` must be in [0, t1={t1}) s, got {t_transient}.")
    if mode not in ("reset", "continue"):
        raise ValueError(f"`mode` must be 'reset' or 'continue', got {mode!r}.")
    if mode == "continue":
        if axis is None and len(grid) == 1:
            axis = next(iter(grid))
        if axis not in grid:
            raise ValueError(f"`axis` must name a grid field for mode='continue', got {axis!r} (grid: {list(grid)}).")
    if order not in ("given", "pilot"):
        raise ValueError(f"`order` must be 'given' or 'pilot', got {order!r}.")
    if y0 is not None and start is not None:
        raise ValueError(f"Give `y0` or `start`, not both (got start={start!r} and a y0 array).")
    if start is not None:
        p = p.replace(start=check_start(start))
    if lanes is not None and not (isinstance(lanes, (int, np.integer)) and lanes > 0):
        raise ValueError(f"`lanes` must be a positive integer or None, got {lanes!r}.")
    part = check_part(part)
    if max_chunks is not None and not (isinstance(max_chunks, (int, np.integer)) and max_chunks >= 0):
        raise ValueError(f"`max_chunks` must be a non-negative integer or None, got {max_chunks!r}.")
    shape = tuple(len(v) for v in grid.values())
    n_points = int(np.prod(shape))
    if client is not None:  # each worker runs its chunks on its own jax.local_devices()
        from .cluster import cluster_devices, default_cluster_chunk

        if devices is not None:
            raise ValueError("`devices` applies to a local sweep; with `client` every worker uses its own "
                             f"jax.local_devices() (got devices={devices!r}).")
        platform, ndev, n_workers = cluster_devices(client)
    else:
        devices = tuple(jax.local_devices() if devices is None else devices)
        platform, ndev = devices[0].platform, len(devices)
    kind = _choose_engine(engine, mode, settings, platform)
    if chunk_size is None:
        chunk_size = default_chunk_size(kind, platform)
        if client is not None:
            walks = n_points // shape[list(grid).index(axis)] if mode == "continue" else n_points
            chunk_size = default_cluster_chunk(walks, n_workers, chunk_size)
    if not (isinstance(chunk_size, (int, np.integer)) and chunk_size > 0):
        raise ValueError(f"`chunk_size` must be a positive integer, got {chunk_size!r}.")
    if not (save_dt > 0 and save_dt <= t1 - t_transient):
        raise ValueError(f"`save_dt` must be in (0, t1 - t_transient], got {save_dt}.")
    if not (0 <= stick_tol < 1):
        raise ValueError(f"`stick_tol` must be in [0, 1), got {stick_tol!r}.")
    cfg = _Config(t1=t1, t_transient=t_transient, save_dt=float(save_dt), stick_tol=float(stick_tol),
                  n_peaks=int(n_peaks))

    y0_all = check_point_starts(y0, shape, mode)
    if lanes is None:
        lanes = default_lanes(min(n_points, int(chunk_size)), ndev, platform)
    # Dense windows in memory at once, per device: the refill engine's lanes, or a chunk's points.
    in_flight = int(lanes) if kind == "refill" else -(-min(n_points, int(chunk_size)) // ndev)
    check_save_memory(cfg.n_save, in_flight, "sweep",
                      f"shorten the window t1 - t_transient ({t1:g} - {t_transient:g} s), raise `save_dt` "
                      f"({save_dt:g} s) or lower `{'lanes' if kind == 'refill' else 'chunk_size'}`",
                      None if client is not None else devices[0])
    from .. import __version__

    native_lanes = native_build.lanes() if kind == "native" else None
    config_meta = dict(engine=kind, lanes=int(lanes) if kind == "refill" else native_lanes, t1=t1, t_transient=t_transient,
                       start="y0" if y0_all is not None else p.start,
                       y0_sha=None if y0_all is None else fingerprint(y0_all.tolist()),
                       save_dt=save_dt, stick_tol=stick_tol, n_peaks=n_peaks, **settings.to_dict())
    order_idx = None
    if mode == "reset" and order == "pilot" and n_points > chunk_size:
        order_idx = _pilot_order(p, grid, cfg, settings, np.arange(n_points),
                                 tuple(jax.local_devices()) if devices is None else devices, y0_all)
    whole = plan_chunks(grid, mode, axis, reverse, int(chunk_size), order_idx)
    meta = dict(params=p.to_dict(), grid={k: v.tolist() for k, v in grid.items()}, config=config_meta, mode=mode,
                axis=axis, reverse=bool(reverse), order=order, version=__version__, record_format=FORMAT_VERSION)
    # The identity of the whole sweep, the same in each of its parts (`SweepResult.merge` checks it).
    meta["fingerprint"] = fp = fingerprint(dict(meta, chunks=[c["key"] for c in whole]))
    plan = whole if part is None else plan_chunks(grid, mode, axis, reverse, int(chunk_size), order_idx, part)

    store = None
    if part is not None:
        meta["part"] = list(part)
    if out is not None:
        # A part's chunk files are numbered in its own plan: its store is named by that plan.
        store_fp = fp if part is None else fingerprint([fp, list(part), [c["key"] for c in plan]])
        store = ChunkStore(pathlib.Path(out), store_fp, overwrite)
        if store.has_final():  # the finished sweep is on disk: nothing to compute
            done = SweepResult.load(store.out)
            done.meta["reused"] = True
            return done

    # The chunk function: vmap of diffrax solves ("reset"), the refill engine, or the walk.
    fn_kind = "continue" if mode == "continue" else (kind if kind in ("refill", "native") else "reset")
    job = SweepJob(p=p, grid=grid, cfg=cfg, settings=settings, kind=fn_kind, lanes=int(lanes), n_points=n_points)
    axes_text = " x ".join(f"{k}[{len(v)}]" for k, v in grid.items())
    where = f", on {n_workers} Dask workers" if client is not None else ""
    header = (f"jaxdrill sweep: {axes_text} = {n_points} points, {mode} mode, engine {kind}, t1 = {t1:g} s, "
              f"window t >= {t_transient:g} s, {len(plan)} chunks of <= {int(chunk_size)} points{where}"
              + (f", part {part[0]}/{part[1]}" if part is not None else ""))
    n_todo = sum(c["idx"].size for c in plan)
    with Progress(n_todo, "sweep", enabled=progress, header=header) as bar:
        if client is None:
            asm = run_local(job, plan, y0_all, store, bar, devices, max_chunks)
        else:
            from .cluster import run_cluster

            asm = run_cluster(client, job, plan, y0_all, store, bar, max_chunks)
    if int(np.sum(asm.filled)) < n_todo:
        raise SweepInterrupted(f"sweep stopped after {asm.new_chunks} new chunks (max_chunks); rerun to resume.")

    wall = time.perf_counter() - t_start
    needed = sum(a for a, _ in asm.lane_stats)
    executed = sum(b for _, b in asm.lane_stats)
    meta["lane_efficiency"] = needed / executed if executed else float("nan")
    meta["lane_efficiency_per_chunk"] = [a / b if b else float("nan") for a, b in asm.lane_stats]
    computed = asm.computed_points
    meta["timing"] = dict(wall_s=wall, computed_points=computed,
                          sims_per_s=computed / wall if computed else float("nan"), devices=ndev)
    if client is not None:
        meta["timing"].update(workers=n_workers, devices_per_worker=ndev)
    res = SweepResult.from_flat(grid, asm.buffers, meta)
    if store is not None:
        store.finish(res)
    return res
