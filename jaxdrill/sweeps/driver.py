"""`sweep`: whole grids of operating points (RPM×WOB, length, well diameter, ...) in one
compiled, device-sharded call per chunk, keeping only the per-point records.

Data flow, each step a function below: check the request (`_request`: grid, window,
starts) → choose the engine, devices and chunking (`_resources`) → the metadata and the
sweep's fingerprint (`_metadata`) → the chunk plan (`plan.plan_chunks`) → a finished
result on disk, or the chunks run here (`execute.run_local`) or on a Dask cluster
(`cluster.run_cluster`), each through the same chunk code (`chunk.run_chunk`) and written
as it finishes (`store.ChunkStore`) → one `SweepResult` (`_finish`). Dense trajectories
exist only inside a chunk, on the window's save grid.

Two ways to start each point (the paper's "reset" and "previous"):

- `mode="reset"`: every point from its start state (docs/model.md section 5);
- `mode="continue"`: walk `axis` in order (or reversed), each point starting from the
  previous point's final state; a `lax.scan` over that axis, `vmap` across the others.
"""

from __future__ import annotations

import dataclasses
import inspect
import pathlib
import time
from typing import Any, NamedTuple

import jax
import numpy as np

from ..analysis.regime import DEFAULT_N_PEAKS, STICK_TOL, default_t_transient, warn_wall_penetration
from ..model.params import DrillString
from ..model.layout import state_layout
from ..model.vector_field import check_start
from ..solve.integrate import check_t1
from ..solve.memory import check_save_memory, memory_limit, size_text
from ..solve.settings import EXACT, SolveSettings, resolve_settings
from ..version import __version__
from .chunk import pilot_order
from .cluster import cluster_devices, default_cluster_chunk, run_cluster
from .config import ChunkConfig
from .engines import EngineChoice, choose_engine
from .estimate import RateClock, SweepEstimate, pilot_rate, record_nbytes, working_nbytes
from .execute import Assembly, SweepJob, run_local
from .execution import EXECUTION_FIELDS, Execution, resolve_execution
from .plan import (check_grid, check_point_starts, default_chunk_size, fingerprint, first_point, plan_chunks,
                   point_grid)
from .progress import Progress
from .result import FORMAT_VERSION, SweepResult
from .store import ChunkStore

__all__ = ["sweep", "sweep_estimate", "SweepInterrupted", "split_options"]

_SETTINGS_FIELDS = tuple(f.name for f in dataclasses.fields(SolveSettings))


class SweepInterrupted(RuntimeError):
    """Raised when `max_chunks` stops a sweep early (finished chunks are on disk)."""


def split_options(settings, execution, options: dict) -> tuple[SolveSettings, Execution]:
    """The `SolveSettings` (default `EXACT`) and the `Execution` of a sweep, with the
    keyword `options` applied to whichever of the two has a field of that name."""
    if "schedule" in options:
        raise ValueError("`schedule`: a sweep runs every point with constant inputs (rpm, wob: grid axes or fields "
                         "of `p`); a time-varying Schedule goes to jd.simulate(p, schedule=...), "
                         "jd.replay_strategy or jd.optimise_schedule.")
    unknown = sorted(set(options) - set(_SETTINGS_FIELDS) - set(EXECUTION_FIELDS))
    if unknown:
        raise ValueError(f"Unknown sweep option(s) {unknown}: a keyword of `sweep` is a field of SolveSettings "
                         f"{list(_SETTINGS_FIELDS)} or of Execution {list(EXECUTION_FIELDS)}.")
    solve = {k: v for k, v in options.items() if k in _SETTINGS_FIELDS}
    run = {k: v for k, v in options.items() if k in EXECUTION_FIELDS and v is not None}
    return resolve_settings(settings, EXACT, solve), resolve_execution(execution, run)


class _Request(NamedTuple):
    """A checked sweep request: what is computed, and the classification's configuration."""

    p: DrillString
    grid: dict
    shape: tuple
    cfg: ChunkConfig
    mode: str
    axis: str | None
    reverse: bool
    y0_all: Any  # (n_points, n_state) per-point starts, or None (the named start of p)

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape))


def _request(p, grid, t1, t_transient, mode, axis, reverse, start, y0, save_dt, stick_tol, n_peaks) -> _Request:
    if not isinstance(p, DrillString):
        raise TypeError(f"`p` must be a jaxdrill.DrillString, got {type(p).__name__}.")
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
    if y0 is not None and start is not None:
        raise ValueError(f"Give `y0` or `start`, not both (got start={start!r} and a y0 array).")
    if start is not None:
        p = p.replace(start=check_start(start))
    if not (save_dt > 0 and save_dt <= t1 - t_transient):
        raise ValueError(f"`save_dt` must be in (0, t1 - t_transient], got {save_dt}.")
    if not (0 <= stick_tol < 1):
        raise ValueError(f"`stick_tol` must be in [0, 1), got {stick_tol!r}.")
    shape = tuple(len(v) for v in grid.values())
    cfg = ChunkConfig(t1=t1, t_transient=t_transient, save_dt=float(save_dt), stick_tol=float(stick_tol),
                      n_peaks=int(n_peaks))
    return _Request(p, grid, shape, cfg, mode, axis, bool(reverse), check_point_starts(y0, shape, mode, state_layout(p)))


class _Resources(NamedTuple):
    """Where and how the chunks run."""

    engine: EngineChoice
    cfg: ChunkConfig  # the request's, with the engine's lanes
    devices: tuple | None  # local devices (None with a client)
    platform: str
    ndev: int  # devices per process
    n_workers: int | None
    chunk_size: int
    window_bytes: float  # dense windows of a chunk per device (bytes)


def _resources(req: _Request, settings: SolveSettings, ex: Execution) -> _Resources:
    n_workers = None
    if ex.client is not None:  # each worker runs its chunks on its own jax.local_devices()
        platform, ndev, n_workers = cluster_devices(ex.client)
        devices = None
    else:
        devices = tuple(jax.local_devices() if ex.devices is None else ex.devices)
        platform, ndev = devices[0].platform, len(devices)
    choice = choose_engine(ex.engine, req.mode, settings, platform, ex.lanes)
    engine = choice.engine
    chunk_size = ex.chunk_size
    if chunk_size is None:
        chunk_size = default_chunk_size(engine.name, platform)
        if ex.client is not None:
            walks = req.n_points // req.shape[list(req.grid).index(req.axis)] if req.mode == "continue" else req.n_points
            chunk_size = default_cluster_chunk(walks, n_workers, chunk_size)
    chunk_points = min(req.n_points, int(chunk_size))
    cfg = dataclasses.replace(req.cfg, lanes=engine.config_lanes(ex.lanes, chunk_points, ndev, platform))
    in_flight = engine.window_points(cfg, -(-chunk_points // ndev))  # dense windows in memory at once, per device
    t1, tt = cfg.t1, cfg.t_transient
    window_bytes = check_save_memory(
        cfg.n_save, in_flight, "sweep",
        f"shorten the window t1 - t_transient ({t1:g} - {tt:g} s), raise `save_dt` ({cfg.save_dt:g} s) "
        f"or lower `{engine.window_knob}`", None if devices is None else devices[0])
    return _Resources(choice, cfg, devices, platform, ndev, n_workers, int(chunk_size), window_bytes)


def _estimate(req: _Request, settings: SolveSettings, ex: Execution, res: _Resources) -> SweepEstimate:
    """The memory estimate of a sweep (no rate yet; `estimate` module)."""
    per_point = record_nbytes(first_point(req.p), req.cfg, settings)
    # The devices of a local CPU sweep share this host's memory; accelerators and Dask
    # workers hold their windows elsewhere.
    window_sets = res.ndev if (res.platform == "cpu" and ex.client is None) else 0
    working = working_nbytes(res.window_bytes, window_sets, min(req.n_points, res.chunk_size), per_point,
                             req.n_points) + (0 if req.y0_all is None else req.y0_all.nbytes)  # per-point starts
    limit, limit_text = memory_limit()
    return SweepEstimate(dims=tuple(req.grid), shape=req.shape, points_to_compute=req.n_points,
                         n_peaks=req.cfg.n_peaks, bytes_per_point=per_point, working_bytes=working,
                         limit_bytes=limit, limit_text=limit_text, out=None if ex.out is None else str(ex.out))


def _metadata(req: _Request, settings: SolveSettings, ex: Execution, res: _Resources, whole: list) -> dict:
    """The result's metadata, with the identity (fingerprint) of the whole sweep (its chunk
    plan `whole`), the same in each of its parts (`SweepResult.merge` checks it)."""
    c = res.cfg
    lanes = res.engine.engine.recorded_lanes(c.lanes)  # the lanes that ran (None: the vmap engine)
    config = dict(engine=res.engine.name, engine_reason=res.engine.reason, lanes=lanes, t1=c.t1,
                  t_transient=c.t_transient, start="y0" if req.y0_all is not None else req.p.start,
                  y0_sha=None if req.y0_all is None else fingerprint(req.y0_all.tolist()),
                  save_dt=c.save_dt, stick_tol=c.stick_tol, n_peaks=c.n_peaks, **settings.to_dict())
    lay = state_layout(req.p)
    meta = dict(params=req.p.to_dict(), grid={k: v.tolist() for k, v in req.grid.items()}, config=config,
                mode=req.mode, axis=req.axis, reverse=req.reverse, order=ex.order, version=__version__,
                record_format=FORMAT_VERSION, layout=lay.to_dict(), states=list(lay.names))
    # The identity leaves out why an engine was chosen (the engine itself is in it).
    ident = dict(meta, config={k: v for k, v in config.items() if k != "engine_reason"})
    meta["fingerprint"] = fingerprint(dict(ident, chunks=[ch["key"] for ch in whole]))
    if ex.part is not None:
        meta["part"] = list(ex.part)
    return meta


def _header(req: _Request, res: _Resources, ex: Execution, n_chunks: int, est: SweepEstimate) -> str:
    axes_text = " x ".join(f"{k}[{len(v)}]" for k, v in req.grid.items())
    where = f", on {res.n_workers} Dask workers" if ex.client is not None else ""
    part = f", part {ex.part[0]}/{ex.part[1]}" if ex.part is not None else ""
    records = "in memory" if ex.out is None else f"to {ex.out}"
    engine = res.engine.name
    if res.engine.reason is not None:
        engine += f" (why not a faster one: {res.engine.reason})"
    return (f"jaxdrill sweep: {axes_text} = {req.n_points} points, {req.mode} mode, engine {engine}, "
            f"t1 = {req.cfg.t1:g} s, window t >= {req.cfg.t_transient:g} s, {n_chunks} chunks of <= "
            f"{res.chunk_size} points{where}{part}, records {size_text(est.record_bytes)} {records}")


def _finish(req: _Request, res: _Resources, ex: Execution, meta: dict, asm, store, t_start: float) -> SweepResult:
    """Lane efficiency, timing and the estimate into `meta`; the `SweepResult`, in memory,
    or with `out` written from the record files and opened lazily."""
    wall = time.perf_counter() - t_start
    needed = sum(a for a, _ in asm.lane_stats)
    executed = sum(b for _, b in asm.lane_stats)
    meta["lane_efficiency"] = needed / executed if executed else float("nan")
    meta["lane_efficiency_per_chunk"] = [a / b if b else float("nan") for a, b in asm.lane_stats]
    computed = asm.computed_points
    meta["timing"] = dict(wall_s=wall, computed_points=computed,
                          sims_per_s=computed / wall if computed else float("nan"), devices=res.ndev)
    if ex.client is not None:
        meta["timing"].update(workers=res.n_workers, devices_per_worker=res.ndev)
    meta["estimate"] = asm.clock.estimate.to_dict()
    if store is None:
        out = SweepResult.from_flat(req.grid, asm.records.arrays, meta)
    else:
        asm.records.fill_missing(asm.filled)
        out = store.finish(meta, lambda path, m: SweepResult.write_files(path, req.grid, asm.records.paths, m))
    warn_wall_penetration(out.metrics["wall_penetration_fraction"], "this sweep")
    return out


def sweep(p: DrillString, grid: dict | None = None, *, points: dict | None = None, t1: float = 200.0, t_transient: float | None = None, mode: str = "reset",
          axis: str | None = None, reverse: bool = False, start: str | None = None, y0=None, save_dt: float = 0.01,
          stick_tol: float = STICK_TOL, n_peaks: int = DEFAULT_N_PEAKS, settings: SolveSettings | None = None,
          execution: Execution | None = None, **options) -> SweepResult:
    """Simulate every point of the Cartesian product of `grid` (or of the point list
    `points`) and classify each.

    **What is computed**

    - `p`: base `DrillString`; `grid`: field names -> 1-D values (SI, rpm in rev/min), e.g.
      `{"rpm": np.linspace(10, 80, 64), "wob": np.linspace(10e3, 100e3, 64)}`; an index
      axis `"sample"` (values 0..n−1) labels several starts per point (`basin_stability`).
    - or `points`: field names -> equal-length 1-D values, one point per index (any
      design: Monte Carlo, Latin hypercube, a list of cases); the result has the one axis
      `"point"` and `SweepResult.points` gives the fields' values per point.
    - `t1` (s, default 200): the horizon. `mode`: "reset" (the default: every point from
      its start) or "continue"
      (walk `axis` in order, `reverse=True` backwards, each point from the previous
      point's final state).
    - `start`: the named start of every point ("steady", "wall", "rest"; default `p.start`);
      or `y0`: every point's own start, shape grid shape + (n_state,) (reset mode; the
      state of `jd.state_layout(p)`).

    **Classification** (`jd.classify`'s, per point): the window t >= `t_transient`
    (default min(100 s, t1/2), `jaxdrill.analysis.default_t_transient`) saved every
    `save_dt` s (default 0.01); `stick_tol` (default 0.05); `n_peaks` (default 32) maxima
    and minima kept per variable.

    **How** (keywords, or their objects): `settings` (a `SolveSettings`, default `EXACT`)
    or its fields (`rtol=`, `solver=`, `contact=`, ...); `execution` (an `Execution`) or
    its fields: `engine`, `lanes`, `chunk_size`, `order`, `devices`, `client` (Dask),
    `part=(k, n)`, `out` (a resumable `.npz`), `overwrite`, `progress`, `max_chunks`
    (see `Execution`). `res.meta["config"]` records the engine that ran and, where an
    automatic choice passed over a faster one, why (`engine_reason`).

    **Memory** (`jaxdrill.sweeps.estimate`): before anything is computed, the records of
    all points are estimated from the record's structure; without `out` they are held in
    memory, and a sweep whose records would not fit (50 % of the memory available now, or
    `JAXDRILL_MEMORY_LIMIT`) is refused with `ValueError`. With `out` they stream to disk
    and the result returned is opened lazily (memory-mapped, `SweepResult.load`).
    `jd.sweep_estimate` gives the memory and a measured time without running the sweep;
    `res.meta["estimate"]` holds them, with the rate measured after the first chunk (a
    sweep expected to take over 10 min warns once with its estimate).

    Failed points keep their result code and NaN metrics; the other points stand. Returns
    a `SweepResult`. Raises `ValueError` naming the argument and its value for an unknown
    field or keyword, grid values that repeat or are not numbers, unequal point lists, a
    `y0` of the wrong shape, a window outside [0, t1), or records that would not fit in
    memory (without `out`); a file of another sweep at `out` is refused the same way.
    """
    t_start = time.perf_counter()
    settings, ex = split_options(settings, execution, options)
    p, grid = point_grid(p, grid, points)
    req = _request(p, grid, t1, t_transient, mode, axis, reverse, start, y0, save_dt, stick_tol, n_peaks)
    res = _resources(req, settings, ex)
    est = _estimate(req, settings, ex, res)
    est.check()  # before anything is computed (the pilot of order="pilot" included)
    plan, meta, store = _plan(req, settings, ex, res)
    if store is not None and store.has_final():  # the finished sweep is on disk: nothing to compute
        done = SweepResult.load(store.out)
        done.meta["reused"] = True
        return done
    job = SweepJob(p=req.p, grid=req.grid, cfg=res.cfg, settings=settings, engine=res.engine.engine, mode=req.mode,
                   n_points=req.n_points)
    n_todo = sum(c["idx"].size for c in plan)
    est = dataclasses.replace(est, points_to_compute=n_todo)
    asm = Assembly(req.shape, None if store is None else store.out, RateClock(est))
    try:
        with Progress(n_todo, "sweep", enabled=ex.progress, header=_header(req, res, ex, len(plan), est)) as bar:
            if ex.client is None:
                run_local(job, plan, asm, req.y0_all, store, bar, res.devices, ex.max_chunks)
            else:
                run_cluster(ex.client, job, plan, asm, req.y0_all, store, bar, ex.max_chunks)
        if int(np.sum(asm.filled)) < n_todo:
            raise SweepInterrupted(f"sweep stopped after {asm.new_chunks} new chunks (max_chunks); rerun to resume.")
        return _finish(req, res, ex, meta, asm, store, t_start)
    finally:
        asm.remove()  # the record files of `out` (their records are in <out> now, or in its chunk files)


def _plan(req: _Request, settings: SolveSettings, ex: Execution, res: _Resources):
    """(the chunks this process computes, the metadata, the `ChunkStore` of `out` or None):
    the pilot of order="pilot", the whole sweep's plan (its fingerprint) and a part's."""
    order_idx = None
    if req.mode == "reset" and ex.order == "pilot" and req.n_points > res.chunk_size:
        order_idx = pilot_order(req.p, req.grid, req.cfg, settings, np.arange(req.n_points),
                                tuple(jax.local_devices()) if res.devices is None else res.devices, req.y0_all)
    whole = plan_chunks(req.grid, req.mode, req.axis, req.reverse, res.chunk_size, order_idx)
    meta = _metadata(req, settings, ex, res, whole)
    plan = whole if ex.part is None else plan_chunks(req.grid, req.mode, req.axis, req.reverse, res.chunk_size,
                                                     order_idx, ex.part)
    store = None
    if ex.out is not None:
        # A part's chunk files are numbered in its own plan: its store is named by that plan.
        fp = meta["fingerprint"]
        store_fp = fp if ex.part is None else fingerprint([fp, list(ex.part), [c["key"] for c in plan]])
        store = ChunkStore(pathlib.Path(ex.out), store_fp, ex.overwrite)
    return plan, meta, store


def sweep_estimate(p: DrillString, grid: dict | None = None, *, pilot_points: int = 128, **keywords) -> SweepEstimate:
    """The memory and time `sweep(p, grid, **keywords)` would take (the same keywords),
    without running the sweep. Returns a `jaxdrill.sweeps.SweepEstimate`: `record_bytes`
    (all points' records, from the record's structure), `memory_bytes` (what the sweep
    would hold: the records without `out`, plus one chunk's working memory) against
    `limit_bytes`, and with `pilot_points` > 0 a `rate` (points/s) and `seconds`.

    The rate is measured here on a pilot of `pilot_points` points drawn at random (seed 0)
    from the grid, run twice with the sweep's engine and settings: the first run compiles
    (`compile_s`: its extra time), the second is timed. Points differ in cost, and a small
    pilot fills a lane engine's lanes less well than a full chunk, so it is an estimate:
    for a 2000x2000 rpm x wob grid of 200 s runs on 2 CPU cores, pilots of 32, 128 and
    1024 points measured 62, 112-146 and 139 points/s. `pilot_points=0` computes nothing
    (memory only). With `client=`, the pilot runs on this process's devices, not the
    cluster's.
    `sweep` makes the same memory estimate at its start (refusing, without `out`, records
    that would not fit), and measures its rate after its first chunk (`res.meta["estimate"]`).
    """
    if isinstance(pilot_points, bool) or not isinstance(pilot_points, (int, np.integer)) or pilot_points < 0:
        raise ValueError(f"`pilot_points` must be an integer >= 0, got {pilot_points!r}.")
    a = inspect.signature(sweep).bind(p, grid, **keywords)
    a.apply_defaults()
    a = dict(a.arguments)
    settings, ex = split_options(a["settings"], a["execution"], a["options"])
    a["p"], a["grid"] = point_grid(a["p"], a["grid"], a["points"])
    req = _request(*(a[k] for k in ("p", "grid", "t1", "t_transient", "mode", "axis", "reverse", "start", "y0",
                                     "save_dt", "stick_tol", "n_peaks")))
    res = _resources(req, settings, ex)
    est = _estimate(req, settings, ex, res)
    if ex.part is not None:
        plan = plan_chunks(req.grid, req.mode, req.axis, req.reverse, res.chunk_size, None, ex.part)
        est = dataclasses.replace(est, points_to_compute=sum(c["idx"].size for c in plan))
    if pilot_points:  # a walk's pilot: its points from their own starts (reset mode)
        job = SweepJob(p=req.p, grid=req.grid, cfg=res.cfg, settings=settings, engine=res.engine.engine,
                       mode="reset", n_points=req.n_points)
        devices = tuple(jax.local_devices()) if res.devices is None else res.devices
        rate, compile_s, how = pilot_rate(job, req.n_points, req.y0_all, devices, pilot_points)
        est = dataclasses.replace(est, rate=rate, rate_text=how, compile_s=compile_s)
    return est

