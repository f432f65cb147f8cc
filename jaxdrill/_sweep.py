"""`sweep`: whole grids of operating points (RPM×WOB, length, well diameter, ...) in one
compiled, vmapped, device-sharded call per chunk, keeping only per-point summaries.

Data flow: grid -> flat list of points -> chunks of `chunk_size` points -> each chunk is
`vmap(solve one point -> classify its window)` under `shard_map` over the local devices
-> per-point summaries (flags, metrics, peaks, result code, steps, final state) -> one
`SweepResult`. Dense trajectories exist only inside a chunk, on the window's save grid.

Two ways to start each point (the paper's "reset" and "previous"):
- `mode="reset"`: every point from the default initial state (MODEL.md section 5);
- `mode="continue"`: walk `axis` in order (or reversed), each point starting from the
  previous point's final state; a `lax.scan` over that axis, `vmap` across the others.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import pathlib
import time
import warnings
from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec

from ._classify import PEAK_VARIABLES, METRIC_INFO, classify_window, flat_summary
from ._inputs import ConstantInput
from ._params import PARAMETER_INFO, DrillString
from ._progress import Progress
from ._simulate import (
    DEFAULT_MAX_STEPS,
    RESULT_MESSAGES,
    SUCCESS,
    _get_solver,
    solve_arrays,
    trajectory_from_arrays,
)
from ._vector_field import initial_state
from ._batched import refill_solve

__all__ = ["sweep", "SweepResult", "SweepInterrupted", "FLAG_NAMES", "REGIME_NAMES"]

FLAG_NAMES = ("bit_bounce", "stick_slip", "whirl", "backward_whirl")
# Categorical regime code = 1·bit_bounce + 2·stick_slip + 4·whirl; -1 for failed points.
REGIME_NAMES = {
    -1: "failed",
    0: "normal",
    1: "bit-bounce",
    2: "stick-slip",
    3: "bit-bounce + stick-slip",
    4: "whirl",
    5: "bit-bounce + whirl",
    6: "stick-slip + whirl",
    7: "bit-bounce + stick-slip + whirl",
}
_FORMAT_VERSION = 1
NOT_COMPUTED = -1  # result code of points left to another part of a multi-process sweep


# ---------------------------------------------------------------------------------------
# Result container
# ---------------------------------------------------------------------------------------


@dataclasses.dataclass
class SweepResult:
    """Summaries of every point of a sweep, as numpy arrays of the grid's shape.

    - `coords`: ordered dict field -> 1-D values (the grid axes, in the order given).
    - `flags`: `bit_bounce`, `stick_slip`, `whirl`, `backward_whirl` (bool, grid shape).
    - `metrics`: every metric of `jaxdrill.classify` (grid shape; NaN where a point failed).
    - `peaks`: variable -> local maxima in the window, shape grid + (n_peaks,), NaN-padded.
    - `peak_counts`: variable -> number of maxima found (may exceed n_peaks).
    - `result`: int result code per point (0 = success; `jaxdrill.RESULT_MESSAGES`).
    - `num_steps`: solver steps per point. `y_final`: state at t1, grid + (9,).
    - `meta`: base parameters, configuration, mode, package version, timing, lane efficiency.
    """

    coords: dict
    flags: dict
    metrics: dict
    peaks: dict
    peak_counts: dict
    result: np.ndarray
    num_steps: np.ndarray
    y_final: np.ndarray
    meta: dict

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.coords.values())

    @property
    def dims(self) -> tuple[str, ...]:
        return tuple(self.coords)

    @property
    def failed(self) -> np.ndarray:
        """Points that were computed and did not succeed."""
        return (self.result != SUCCESS) & (self.result != NOT_COMPUTED)

    @property
    def computed(self) -> np.ndarray:
        return self.result != NOT_COMPUTED

    @classmethod
    def merge(cls, parts: list["SweepResult"]) -> "SweepResult":
        """Join the parts of one sweep computed by several processes (`sweep(part=...)`)."""
        if not parts:
            raise ValueError("`merge` needs at least one SweepResult.")
        fps = {r.meta.get("fingerprint") for r in parts}
        if len(fps) != 1:
            raise ValueError(f"`merge`: the parts come from different sweeps (fingerprints {sorted(map(str, fps))}).")
        base = parts[0]
        out = dataclasses.replace(
            base,
            flags={k: v.copy() for k, v in base.flags.items()},
            metrics={k: v.copy() for k, v in base.metrics.items()},
            peaks={k: v.copy() for k, v in base.peaks.items()},
            peak_counts={k: v.copy() for k, v in base.peak_counts.items()},
            result=base.result.copy(), num_steps=base.num_steps.copy(), y_final=base.y_final.copy(),
            meta=dict(base.meta),
        )
        for r in parts[1:]:
            m = r.computed
            for dst, src in ((out.flags, r.flags), (out.metrics, r.metrics), (out.peaks, r.peaks),
                             (out.peak_counts, r.peak_counts)):
                for k in dst:
                    dst[k][m] = src[k][m]
            out.result[m] = r.result[m]
            out.num_steps[m] = r.num_steps[m]
            out.y_final[m] = r.y_final[m]
        out.meta.pop("part", None)
        missing = int(np.sum(~out.computed))
        if missing:
            raise ValueError(f"`merge`: {missing} points are in none of the parts.")
        return out

    def regime_code(self) -> np.ndarray:
        """Categorical regime per point (see `REGIME_NAMES`): 1·bounce + 2·stick + 4·whirl,
        -1 for failed or not computed points."""
        code = (
            self.flags["bit_bounce"].astype(int)
            + 2 * self.flags["stick_slip"].astype(int)
            + 4 * self.flags["whirl"].astype(int)
        )
        return np.where(self.failed | ~self.computed, -1, code)

    def point(self, index) -> dict:
        """Coordinates, flags and metrics of one point, by grid index tuple."""
        index = tuple(np.atleast_1d(index))
        out = {d: float(self.coords[d][i]) for d, i in zip(self.dims, index)}
        out.update({k: bool(v[index]) for k, v in self.flags.items()})
        out.update({k: float(v[index]) for k, v in self.metrics.items()})
        out["result"] = int(self.result[index])
        return out

    def summary(self) -> str:
        n = int(np.prod(self.shape))
        codes = self.regime_code()
        lines = [
            f"sweep over {' x '.join(f'{d}[{len(v)}]' for d, v in self.coords.items())} = {n} points"
            f" ({self.meta.get('mode', 'reset')} mode, t1={self.meta['config']['t1']} s,"
            f" window t >= {self.meta['config']['t_transient']} s)"
        ]
        for k in sorted(REGIME_NAMES):
            c = int(np.sum(codes == k))
            if c:
                lines.append(f"  {REGIME_NAMES[k]:32s} {c:6d} ({100 * c / n:5.1f}%)")
        if np.any(self.failed):
            for code in np.unique(self.result[self.failed]):
                lines.append(f"  failed with code {int(code)}: {RESULT_MESSAGES.get(int(code), '?')}"
                             f" ({int(np.sum(self.result == code))} points)")
        t = self.meta.get("timing", {})
        if t:
            lines.append(
                f"  {t.get('computed_points', 0)} points computed in {t.get('wall_s', 0):.1f} s"
                f" ({t.get('sims_per_s', float('nan')):.1f} sims/s), lane efficiency "
                f"{self.meta.get('lane_efficiency', float('nan')):.2f}"
            )
        return "\n".join(lines)

    # -- persistence -----------------------------------------------------------------

    def save(self, path) -> pathlib.Path:
        """Write to `path` (.npz with a JSON metadata entry), atomically."""
        path = pathlib.Path(path)
        arrays = {"result": self.result, "num_steps": self.num_steps, "y_final": self.y_final}
        for d, v in self.coords.items():
            arrays[f"coord__{d}"] = np.asarray(v)
        for k, v in self.flags.items():
            arrays[f"flag__{k}"] = v
        for k, v in self.metrics.items():
            arrays[f"metric__{k}"] = v
        for k, v in self.peaks.items():
            arrays[f"peaks__{k}"] = v
        for k, v in self.peak_counts.items():
            arrays[f"peakcount__{k}"] = v
        meta = dict(self.meta, dims=list(self.dims), format_version=_FORMAT_VERSION)
        _atomic_savez(path, arrays, meta)
        return path

    @classmethod
    def load(cls, path) -> "SweepResult":
        """Read a file written by `save`."""
        arrays, meta = _load_npz(path)
        dims = meta["dims"]
        pick = lambda prefix: {k[len(prefix):]: arrays[k] for k in arrays if k.startswith(prefix)}
        coords = {d: arrays[f"coord__{d}"] for d in dims}
        return cls(
            coords=coords,
            flags={k: v.astype(bool) for k, v in pick("flag__").items()},
            metrics=pick("metric__"),
            peaks=pick("peaks__"),
            peak_counts=pick("peakcount__"),
            result=arrays["result"],
            num_steps=arrays["num_steps"],
            y_final=arrays["y_final"],
            meta=meta,
        )


def _atomic_savez(path: pathlib.Path, arrays: dict, meta: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as fh:
        np.savez(fh, __meta__=np.array(json.dumps(meta, default=_json_default)), **arrays)
    os.replace(tmp, path)  # atomic on POSIX: a reader sees the old file or the new one


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _load_npz(path):
    path = pathlib.Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        meta = json.loads(str(arrays.pop("__meta__")))
    except Exception as e:  # truncated, not an npz, no metadata, ...
        raise ValueError(f"{path} is not a readable jaxdrill sweep file ({type(e).__name__}: {e}).") from None
    return arrays, meta


# ---------------------------------------------------------------------------------------
# One point, traced
# ---------------------------------------------------------------------------------------


class _Config(eqx.Module):
    """Static configuration of a sweep (hashable: selects one compiled function)."""

    t1: float
    t_transient: float
    save_dt: float
    contact: str
    delta: float
    solver: Any
    rtol: float
    atol: float
    max_steps: int
    stick_tol: float
    n_peaks: int

    @property
    def ts(self):
        n = int(round((self.t1 - self.t_transient) / self.save_dt)) + 1
        return jnp.linspace(self.t_transient, self.t1, max(n, 2))


def _point(p: DrillString, y0, cfg: _Config) -> dict:
    """Solve one point from y0 and reduce it to its summary (all traced)."""
    inputs = ConstantInput.from_params(p)
    ts = cfg.ts
    ys, code, stats = solve_arrays(
        p, y0, ts, cfg.t1, inputs, contact=cfg.contact, delta=cfg.delta, solver=cfg.solver,
        rtol=cfg.rtol, atol=cfg.atol, max_steps=cfg.max_steps,
    )
    tr = trajectory_from_arrays(p, ts, ys, code, stats, inputs, cfg.contact, cfg.delta)
    reg = classify_window(tr, p, cfg.t_transient, cfg.stick_tol, cfg.n_peaks)
    out = flat_summary(reg)
    out["result"] = code
    out["num_steps"] = stats["num_steps"]
    out["y_final"] = ys[-1]
    return out


def _safe_restart(y_prev, y_default):
    """Continue from the previous final state where it is finite, else reset."""
    ok = jnp.all(jnp.isfinite(y_prev), axis=-1, keepdims=True)
    return jnp.where(ok, y_prev, y_default)


_COMPILED: dict = {}
TRACE_COUNT = {"chunk": 0}


def _mesh(devices):
    return Mesh(np.asarray(devices), ("batch",))


def _chunk_fn(cfg: _Config, mode: str, devices: tuple, lanes: int | None = None):
    """The compiled function for one chunk (cached per configuration and device set).
    `mode`: "reset" (vmap of diffrax solves), "refill" (the lane-refilling engine of
    `_batched`, `lanes` lanes per device) or "continue"."""
    key = (cfg, mode, devices, lanes if mode == "refill" else None)
    if key in _COMPILED:
        return _COMPILED[key]
    mesh = _mesh(devices)
    spec = PartitionSpec("batch")

    if mode == "reset":

        def body(p, y0):
            TRACE_COUNT["chunk"] += 1
            return jax.vmap(lambda pp, yy: _point(pp, yy, cfg))(p, y0)

        in_specs = (spec, spec)
    elif mode == "refill":

        def body(p, y0):
            TRACE_COUNT["chunk"] += 1
            return refill_solve(p, y0, cfg, lanes)

        in_specs = (spec, spec)
    else:
        # p: leaves (seg, lanes); y0: (lanes, 9). Scan along the axis, vmap across lanes.
        def body(p, y0):
            TRACE_COUNT["chunk"] += 1

            def step(y, p_k):
                y_def = jax.vmap(initial_state)(p_k)
                y_in = _safe_restart(y, y_def)
                out = jax.vmap(lambda pp, yy: _point(pp, yy, cfg))(p_k, y_in)
                return out["y_final"], out

            _, outs = jax.lax.scan(step, y0, p)
            return outs

        in_specs = (PartitionSpec(None, "batch"), spec)

    out_spec = PartitionSpec(None, "batch") if mode == "continue" else spec
    fn = jax.jit(jax.shard_map(body, mesh=mesh, in_specs=in_specs, out_specs=out_spec, check_vma=False))
    _COMPILED[key] = fn
    return fn


# ---------------------------------------------------------------------------------------
# Grid handling
# ---------------------------------------------------------------------------------------


def _check_grid(p: DrillString, grid) -> dict[str, np.ndarray]:
    if not isinstance(grid, dict) or not grid:
        raise ValueError(f"`grid` must be a non-empty dict field -> 1-D values, got {grid!r}.")
    out = {}
    for name, vals in grid.items():
        if name not in PARAMETER_INFO:
            raise ValueError(f"`grid` key {name!r} is not a DrillString field; known: {sorted(PARAMETER_INFO)}.")
        v = np.asarray(vals, dtype=np.float64)
        if v.ndim != 1 or v.size == 0:
            raise ValueError(f"`grid[{name!r}]` must be a non-empty 1-D array, got shape {v.shape}.")
        out[name] = v
        # Validate every value (cheap; gives the clear error before anything is computed).
        for x in np.unique(v):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)  # ROP <= 0: summarised below
                    p.replace(**{name: float(x)})
            except ValueError as e:
                raise ValueError(f"`grid[{name!r}]` contains an invalid value: {e}") from None
    return out


def _batched_params(p: DrillString, grid: dict[str, np.ndarray], idx: np.ndarray) -> DrillString:
    """DrillString whose every numeric leaf has shape (len(idx),): the points `idx` of the
    flattened Cartesian product (C order over the grid's axes)."""
    shape = tuple(len(v) for v in grid.values())
    sub = np.unravel_index(idx, shape)
    fields = {}
    for n in PARAMETER_INFO:
        fields[n] = np.full(len(idx), float(np.asarray(getattr(p, n))))
    for k, (n, v) in enumerate(grid.items()):
        fields[n] = v[sub[k]]
    # Build without re-validating each lane (values were checked in `_check_grid`);
    # equinox's tree_unflatten bypasses __init__.
    leaves = [jnp.asarray(fields[n]) for n in PARAMETER_INFO]
    treedef = jax.tree_util.tree_structure(p)
    return jax.tree_util.tree_unflatten(treedef, leaves)


def _fingerprint(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=_json_default).encode()).hexdigest()[:20]


# ---------------------------------------------------------------------------------------
# The public function
# ---------------------------------------------------------------------------------------


def sweep(
    p: DrillString,
    grid: dict,
    *,
    t1: float = 200.0,
    t_transient: float = 100.0,
    mode: str = "reset",
    axis: str | None = None,
    reverse: bool = False,
    chunk_size: int | None = None,
    out=None,
    overwrite: bool = False,
    progress: bool | None = None,
    order: str = "given",
    engine: str = "refill",
    lanes: int | None = None,
    contact: str = "exact",
    delta: float = 1e-4,
    solver="tsit5",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int = DEFAULT_MAX_STEPS,
    save_dt: float = 0.01,
    stick_tol: float = 0.05,
    n_peaks: int = 32,
    devices=None,
    max_chunks: int | None = None,
    part: tuple[int, int] | None = None,
) -> SweepResult:
    """Simulate every point of the Cartesian product of `grid` and classify each.

    **Arguments**
    - `p`: base `DrillString`; `grid` maps field names to 1-D values, e.g.
      `{"rpm": np.linspace(10, 80, 64), "wob": np.linspace(10e3, 100e3, 64)}`.
    - `t1`, `t_transient`: horizon and start of the classification window (s).
    - `mode`: "reset" (every point from the default initial state) or "continue" (walk
      `axis` in order, each point from the previous point's final state; `reverse=True`
      walks it backwards, e.g. a down-sweep of rotary speed).
    - `engine`: "refill" (default; reset mode, Tsit5): each device runs `lanes` lanes and
      gives a lane the next point as soon as its current one finishes (see `_batched`;
      default `lanes`: about half of a device's share of a chunk, 8 to 64);
      with another `solver` the sweep runs through "vmap";
      "vmap": `vmap` of diffrax solves, every lane of a chunk stepping until the slowest
      finishes. Continue mode always uses vmap + scan.
    - `chunk_size`: points per compiled call (default 1024 for "refill", 128 for "vmap"
      and "continue"); memory holds one chunk's (vmap) or `lanes`' (refill) dense window.
      In "continue" mode it bounds lanes × axis steps per call.
    - `out`: path of a `.npz` result. Finished chunks go to `<out>.parts/` as they finish
      (atomically) and a rerun of the same sweep reuses them; a mismatched or corrupt file
      is refused with `ValueError` unless `overwrite=True`.
    - `progress`: progress bar over chunks (default: only on a terminal).
    - `order`: "given", or "pilot": a short pilot run of every point estimates its step
      count and points are grouped into chunks by it (better lane efficiency).
    - solver options as in `simulate`; `save_dt` spacing (s) of the window's save grid;
      `n_peaks` maxima kept per variable; `devices` (default all local devices) across
      which each chunk is sharded; `max_chunks` stops after that many new chunks (for
      tests of resumption).
    - `part=(k, n)`: compute only part k of n (one process of a multi-host run; see the
      README): the result holds code -1 ("not computed") elsewhere, and
      `SweepResult.merge` joins the n parts.

    Failed points keep their result code and NaN metrics; the other points stand.
    """
    t_start = time.perf_counter()
    if not isinstance(p, DrillString):
        raise TypeError(f"`p` must be a jaxdrill.DrillString, got {type(p).__name__}.")
    grid = _check_grid(p, grid)
    t1, t_transient = float(t1), float(t_transient)
    if not (np.isfinite(t1) and t1 > 0):
        raise ValueError(f"`t1` must be a time > 0 s, got {t1}.")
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
    if engine not in ("refill", "vmap"):
        raise ValueError(f"`engine` must be 'refill' or 'vmap', got {engine!r}.")
    if lanes is not None and not (isinstance(lanes, (int, np.integer)) and lanes > 0):
        raise ValueError(f"`lanes` must be a positive integer or None, got {lanes!r}.")
    if chunk_size is None:
        chunk_size = 1024 if (engine == "refill" and mode == "reset") else 128
    if not (isinstance(chunk_size, (int, np.integer)) and chunk_size > 0):
        raise ValueError(f"`chunk_size` must be a positive integer, got {chunk_size!r}.")
    if not (save_dt > 0 and save_dt <= t1 - t_transient):
        raise ValueError(f"`save_dt` must be in (0, t1 - t_transient], got {save_dt}.")
    solver_obj = _get_solver(solver)
    devices = tuple(jax.local_devices() if devices is None else devices)
    ndev = len(devices)
    cfg = _Config(t1=t1, t_transient=t_transient, save_dt=float(save_dt), contact=contact, delta=float(delta),
                  solver=solver_obj, rtol=float(rtol), atol=float(atol), max_steps=int(max_steps),
                  stick_tol=float(stick_tol), n_peaks=int(n_peaks))

    shape = tuple(len(v) for v in grid.values())
    n_points = int(np.prod(shape))
    if lanes is None:
        lanes = default_lanes(min(n_points, int(chunk_size)), ndev)
    import jaxdrill

    # The refill engine implements Tsit5 only; any other solver runs through vmap of diffrax.
    kind = "refill" if (engine == "refill" and mode == "reset" and type(solver_obj) is diffrax.Tsit5) else mode
    config_meta = dict(engine=kind if kind == "refill" else "vmap", lanes=int(lanes) if kind == "refill" else None,
                       t1=t1, t_transient=t_transient, save_dt=save_dt, contact=contact, delta=delta,
                       solver=type(solver_obj).__name__, rtol=rtol, atol=atol, max_steps=max_steps,
                       stick_tol=stick_tol, n_peaks=n_peaks)
    plan = _plan_chunks(p, grid, cfg, mode, axis, reverse, int(chunk_size), ndev, order, devices)
    meta = dict(
        params=p.to_dict(),
        grid={k: v.tolist() for k, v in grid.items()},
        config=config_meta,
        mode=mode,
        axis=axis,
        reverse=bool(reverse),
        order=order,
        version=jaxdrill.__version__,
    )
    fp = _fingerprint(dict(meta, chunks=[c["key"] for c in plan]))
    meta["fingerprint"] = fp

    if part is not None:
        k_part, n_part = (int(part[0]), int(part[1])) if len(part) == 2 else (-1, -1)
        if not (n_part >= 1 and 0 <= k_part < n_part):
            raise ValueError(f"`part` must be (k, n) with 0 <= k < n, got {part!r}.")
        mine = [c for c in plan if c["block"] % n_part == k_part]
        if not mine:
            raise ValueError(f"`part`={part}: this sweep has only {len(plan)} chunks; use fewer parts or smaller chunks.")
        meta["part"] = [k_part, n_part]
    store = None
    if out is not None:
        store_fp = fp if part is None else f"{fp}-part{k_part}of{n_part}"
        store = _ChunkStore(pathlib.Path(out), store_fp, overwrite)
        done = store.final_result()
        if done is not None:  # the finished sweep is on disk: nothing to compute
            done.meta["reused"] = True
            return done

    # Per-point buffers, flat in C order over the grid.
    buffers: dict[str, np.ndarray] = {}
    lane_stats = []
    computed = 0
    new_chunks = 0
    with Progress(len(plan), f"sweep {n_points} pts", enabled=progress) as bar:
        for ci, chunk in enumerate(plan):
            if part is not None and chunk["block"] % n_part != k_part:
                continue
            summ = store.load_chunk(ci) if store is not None else None
            if summ is None:
                if max_chunks is not None and new_chunks >= max_chunks:
                    break
                y0 = None
                if mode == "continue" and chunk["prev"] is not None:
                    y0 = _take_prev(buffers, chunk["prev"])
                summ = _run_chunk(p, grid, cfg, kind, chunk, y0, devices, int(lanes))
                computed += len(chunk["idx"].ravel())
                new_chunks += 1
                if store is not None:
                    store.save_chunk(ci, summ)
            executed = summ.pop("lane_steps_executed", None)
            _scatter(buffers, chunk["idx"].ravel(), summ, n_points)
            steps = summ["num_steps"]
            if executed is None:  # vmap: every lane steps as long as the slowest
                executed = np.max(steps) * steps.size
            lane_stats.append((float(np.sum(steps)), float(np.sum(executed))))
            bar.update(1)
    if part is None and not _is_filled(buffers, n_points):
        raise SweepInterrupted(f"sweep stopped after {new_chunks} new chunks (max_chunks); rerun to resume.")

    wall = time.perf_counter() - t_start
    needed = sum(a for a, _ in lane_stats)
    executed = sum(b for _, b in lane_stats)
    meta["lane_efficiency"] = needed / executed if executed else float("nan")
    meta["lane_efficiency_per_chunk"] = [a / b if b else float("nan") for a, b in lane_stats]
    meta["timing"] = dict(wall_s=wall, computed_points=computed, sims_per_s=computed / wall if computed else float("nan"),
                          devices=ndev)
    res = _assemble(buffers, grid, shape, meta)
    if store is not None:
        store.finish(res)
    return res


class SweepInterrupted(RuntimeError):
    """Raised when `max_chunks` stops a sweep early (finished chunks are on disk)."""


def default_lanes(points_per_chunk: int, ndev: int) -> int:
    """Refill lanes per device: about half a device's share of a chunk, as a power of two
    in [8, 64]. With as many lanes as points nothing is left to refill and lanes idle once
    their point finishes (lane efficiency ~0.4-0.5 measured); fewer lanes refill but each
    step is dearer per lane. Measured on a 64-point grid over 2 CPU devices (32 points
    each): 64 lanes 44.9 sims/s, 32: 46.2, 16: 53.3, 8: 45.2, 4: 35.8."""
    share = max(1, points_per_chunk // max(1, ndev))
    return int(min(64, max(8, 2 ** int(np.floor(np.log2(max(1, share // 2)))))))


def _plan_chunks(p, grid, cfg, mode, axis, reverse, chunk_size, ndev, order, devices):
    """List of chunks: each has `idx` (flat point indices; (seg, lanes) in continue mode),
    `prev` (flat indices whose final states start it, or None) and a `key` for the
    fingerprint."""
    shape = tuple(len(v) for v in grid.values())
    n = int(np.prod(shape))
    flat = np.arange(n).reshape(shape)
    chunks = []
    if mode == "reset":
        idx = np.arange(n)
        if order == "pilot" and n > chunk_size:
            idx = _pilot_order(p, grid, cfg, idx, devices)
        for s in range(0, n, chunk_size):
            part = idx[s:s + chunk_size]
            chunks.append(dict(idx=part, prev=None, key=[int(part[0]), int(len(part))], block=len(chunks)))
        return chunks
    ax = list(grid).index(axis)
    walk = np.moveaxis(flat, ax, 0).reshape(shape[ax], -1)  # (n_axis, n_other)
    if reverse:
        walk = walk[::-1]
    n_axis, n_other = walk.shape
    lanes = min(n_other, chunk_size)
    seg = max(1, chunk_size // lanes)
    for b in range(0, n_other, lanes):
        prev = None
        for s in range(0, n_axis, seg):
            part = walk[s:s + seg, b:b + lanes]
            chunks.append(dict(idx=part, prev=prev, key=[int(part[0, 0]), list(part.shape)], block=b // lanes))
            prev = part[-1]
    return chunks


def _pilot_order(p, grid, cfg, idx, devices):
    """Short runs (10% of the horizon, coarse save grid) to estimate each point's step
    count; points sorted by it so that lanes of a chunk finish together."""
    t_p = max(min(cfg.t1, 10.0), 0.1 * cfg.t1)
    pcfg = _Config(
        t1=t_p, t_transient=0.5 * t_p, save_dt=0.5 * t_p / 4, contact=cfg.contact, delta=cfg.delta,
        solver=cfg.solver, rtol=cfg.rtol, atol=cfg.atol, max_steps=cfg.max_steps, stick_tol=cfg.stick_tol,
        n_peaks=2)
    fn = _chunk_fn(pcfg, "reset", devices)
    pb = _batched_params(p, grid, idx)
    y0 = jax.vmap(initial_state)(pb)
    pb, y0, pad = _pad((pb, y0), len(idx), len(devices))
    steps = np.asarray(fn(pb, y0)["num_steps"])[: len(idx)]
    return idx[np.argsort(-steps, kind="stable")]


def _pad(tree, n, ndev):
    """Pad the leading axis to a multiple of the device count by repeating the last lane."""
    m = (-n) % ndev
    if m == 0:
        return (*tree, 0) if isinstance(tree, tuple) else (tree, 0)

    def pad(a):  # noqa: E306
        return jnp.concatenate([a, jnp.repeat(a[-1:], m, axis=0)], axis=0)

    padded = jax.tree_util.tree_map(pad, tree)
    return (*padded, m)


def _run_chunk(p, grid, cfg, mode, chunk, y0_prev, devices, lanes=None) -> dict[str, np.ndarray]:
    fn = _chunk_fn(cfg, mode, devices, lanes)
    ndev = len(devices)
    if mode in ("reset", "refill"):
        idx = chunk["idx"]
        pb = _batched_params(p, grid, idx)
        y0 = jax.vmap(initial_state)(pb)
        pb, y0, _ = _pad((pb, y0), len(idx), ndev)
        outs = fn(pb, y0)
        return {k: np.asarray(v)[: len(idx)] for k, v in outs.items()}
    idx = chunk["idx"]  # (seg, lanes)
    seg, lanes = idx.shape
    pb = _batched_params(p, grid, idx.ravel())
    pb = jax.tree_util.tree_map(lambda a: a.reshape(seg, lanes), pb)
    if y0_prev is None:
        p0 = jax.tree_util.tree_map(lambda a: a[0], pb)
        y0 = jax.vmap(initial_state)(p0)
    else:
        y0 = jnp.asarray(y0_prev)
    m = (-lanes) % ndev
    if m:
        pb = jax.tree_util.tree_map(lambda a: jnp.concatenate([a, jnp.repeat(a[:, -1:], m, axis=1)], axis=1), pb)
        y0 = jnp.concatenate([y0, jnp.repeat(y0[-1:], m, axis=0)], axis=0)
    outs = fn(pb, y0)
    return {k: np.asarray(v)[:, :lanes].reshape((seg * lanes,) + np.asarray(v).shape[2:]) for k, v in outs.items()}


def _take_prev(buffers, prev_idx):
    return buffers["y_final"][np.asarray(prev_idx)]


def _scatter(buffers, idx, summ, n):
    for k, v in summ.items():
        v = np.asarray(v)
        if k not in buffers:
            fill = False if v.dtype == bool else (-1 if np.issubdtype(v.dtype, np.integer) else np.nan)
            buffers[k] = np.full((n,) + v.shape[1:], fill, dtype=v.dtype)
            buffers.setdefault("__filled__", np.zeros(n, bool))
        buffers[k][idx] = v
    buffers["__filled__"][idx] = True


def _is_filled(buffers, n):
    return "__filled__" in buffers and bool(np.all(buffers["__filled__"]))


def _assemble(buffers, grid, shape, meta) -> SweepResult:
    def g(k):
        v = buffers[k]
        return v.reshape(shape + v.shape[1:])

    pick = lambda prefix: {k[len(prefix):]: g(k) for k in buffers if k.startswith(prefix)}
    return SweepResult(
        coords={k: np.asarray(v) for k, v in grid.items()},
        flags={k: v.astype(bool) for k, v in pick("flag__").items()},
        metrics=pick("metric__"),
        peaks=pick("peaks__"),
        peak_counts=pick("peakcount__"),
        result=g("result").astype(np.int64),
        num_steps=g("num_steps").astype(np.int64),
        y_final=g("y_final"),
        meta=meta,
    )


class _ChunkStore:
    """Finished chunks of one sweep under `<out>.parts/`, with a manifest holding the
    sweep's fingerprint; the final result at `<out>`."""

    def __init__(self, out: pathlib.Path, fingerprint: str, overwrite: bool):
        self.out, self.fp = out, fingerprint
        self.dir = out.with_name(out.name + ".parts")
        if out.exists():
            try:
                _, meta = _load_npz(out)
                their = meta.get("store_fingerprint", meta.get("fingerprint"))
            except ValueError as e:
                if not overwrite:
                    raise ValueError(f"{e} Refusing to overwrite it; pass overwrite=True or remove it.") from None
                their = None
            if their != fingerprint and not overwrite:
                raise ValueError(
                    f"{out} holds a different sweep (fingerprint {their} != {fingerprint}); "
                    "refusing to overwrite it. Pass overwrite=True or choose another path."
                )
            if their != fingerprint:
                out.unlink()
        manifest = self.dir / "manifest.json"
        if self.dir.exists():
            try:
                theirs = json.loads(manifest.read_text())["fingerprint"]
            except Exception:
                theirs = None
            if theirs != fingerprint:
                if not overwrite:
                    raise ValueError(
                        f"{self.dir} holds parts of a different or unreadable sweep; refusing to mix "
                        "them. Pass overwrite=True or remove that folder."
                    )
                for f in self.dir.glob("*"):
                    f.unlink()
        self.overwrite = overwrite
        self.loaded = 0

    def _ensure_dir(self):
        # Created on the first finished chunk only: reusing a finished result leaves no folder.
        if not self.dir.exists():
            self.dir.mkdir(parents=True)
            (self.dir / "manifest.json").write_text(json.dumps({"fingerprint": self.fp}))

    def final_result(self):
        if self.out.exists():
            res = SweepResult.load(self.out)
            if res.meta.get("store_fingerprint", res.meta.get("fingerprint")) == self.fp:
                return res
        return None

    def _path(self, ci):
        return self.dir / f"chunk_{ci:06d}.npz"

    def load_chunk(self, ci):
        path = self._path(ci)
        if not path.exists():
            return None
        try:
            arrays, meta = _load_npz(path)
            if meta.get("fingerprint") != self.fp or meta.get("chunk") != ci:
                raise ValueError(f"{path} does not belong to this sweep.")
        except ValueError as e:
            if self.overwrite:  # recompute that chunk
                path.unlink()
                return None
            raise ValueError(f"{e} Remove the folder {self.dir} or pass overwrite=True to recompute it.") from None
        self.loaded += 1
        return arrays

    def save_chunk(self, ci, summ):
        self._ensure_dir()
        _atomic_savez(self._path(ci), summ, {"fingerprint": self.fp, "chunk": ci})

    def finish(self, res: SweepResult):
        res.meta["resumed_chunks"] = self.loaded
        res.meta["store_fingerprint"] = self.fp
        res.save(self.out)
        if self.dir.exists():
            for f in self.dir.glob("*"):
                f.unlink()
            self.dir.rmdir()
