"""What a sweep will cost, estimated before it computes: the check at the start of every
`sweep`, and `jd.sweep_estimate` (the same numbers, with a measured rate, without running
the sweep).

- **Memory.** One point's record (flags, metrics, peaks and troughs, their counts, result
  code, step count, final state) in bytes, from the record's structure: `jax.eval_shape`
  of `ChunkConfig.record`, which every engine calls (nothing is computed), so a metric
  added to the record is counted without a change here. With `out=None` the records of
  every point are held in memory until the sweep returns: all points x that, plus the
  working memory of one chunk (`working_nbytes`). A sweep whose total exceeds
  `solve.memory.memory_limit()` (50 % of the memory available now, or
  `JAXDRILL_MEMORY_LIMIT`) is refused before it computes. With `out=` the records stream
  to disk (`records.FileRecords`) and only the working memory stays.
- **Time.** A rate in points/s measured after compilation: by `sweep_estimate` on a pilot
  of a few points spread over the grid (run twice: the first run compiles, the second is
  timed), and during a sweep on its computed chunks after the first (`RateClock`), which
  warns once when the sweep would run longer than `LONG_SWEEP_S`. Points differ in cost
  (stick-slip needs more steps), so a pilot's rate is an estimate, not a promise.
"""

from __future__ import annotations

import dataclasses
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from ..model.layout import state_layout
from ..solve.integrate import build_field
from ..solve.memory import size_text

__all__ = ["LONG_SWEEP_S", "POINT_OVERHEAD_BYTES", "SweepEstimate", "RateClock", "pilot_rate", "record_nbytes",
           "working_nbytes"]

LONG_SWEEP_S = 600.0  # s: a sweep expected to run longer warns once with its estimate
# Bytes per point besides its record, with or without `out`: the chunk plan's int64 index
# and the "finished" flag.
POINT_OVERHEAD_BYTES = 8 + 1


def record_nbytes(p, cfg, settings) -> int:
    """Bytes of one point's record as a sweep keeps it (codes and step counts as int64),
    for the window and `n_peaks` of `cfg` (a `config.ChunkConfig`)."""
    def one():
        code = jnp.zeros((), jnp.int64)
        return cfg.record(build_field(p, None, settings), jnp.zeros((cfg.n_save, state_layout(p).size)), code, code)

    leaves = jax.tree_util.tree_leaves(jax.eval_shape(one))
    return int(sum(int(np.prod(a.shape, dtype=np.int64)) * np.dtype(a.dtype).itemsize for a in leaves))


def working_nbytes(window_bytes: float, n_window_sets: int, chunk_points: int, bytes_per_point: int,
                   n_points: int) -> int:
    """Memory a sweep holds besides its records: the dense windows of one chunk
    (`window_bytes` per device x `n_window_sets`, the devices sharing this host's memory),
    a chunk's records twice (as the engine returns them, then as numpy) and
    `POINT_OVERHEAD_BYTES` per point."""
    return int(window_bytes * n_window_sets + 2 * chunk_points * bytes_per_point + POINT_OVERHEAD_BYTES * n_points)


@dataclasses.dataclass(frozen=True)
class SweepEstimate:
    """Memory and time of a sweep, estimated before it runs (`jd.sweep_estimate`, and
    `res.meta["estimate"]` of a finished sweep).

    - `dims`, `shape`: the grid; `n_points`; `points_to_compute` (a part's points, else all).
    - `bytes_per_point`: one point's record (with `n_peaks` maxima and minima of 5
      variables); `record_bytes`: all points' records.
    - `working_bytes`: one chunk's dense windows and records, and the per-point bookkeeping.
    - `memory_bytes`: what the sweep holds in memory: `record_bytes` (with `out=None`)
      + `working_bytes`; `limit_bytes` and `limit_text`: what it may hold
      (`solve.memory.memory_limit`); `out`: where the records go (None: memory).
    - `rate` (points/s, None: not measured), `rate_text` (how it was measured),
      `compile_s` (the pilot's first run minus its second, s); `seconds`:
      `points_to_compute / rate`.
    """

    dims: tuple
    shape: tuple
    points_to_compute: int
    n_peaks: int
    bytes_per_point: int
    working_bytes: int
    limit_bytes: float
    limit_text: str
    out: str | None = None
    rate: float | None = None
    rate_text: str = "not measured"
    compile_s: float | None = None

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape))

    @property
    def record_bytes(self) -> int:
        return self.n_points * self.bytes_per_point

    @property
    def memory_bytes(self) -> int:
        return (self.record_bytes if self.out is None else 0) + self.working_bytes

    @property
    def seconds(self) -> float | None:
        return self.points_to_compute / self.rate if self.rate else None

    def _grid_text(self) -> str:
        return " x ".join(f"{d}[{n}]" for d, n in zip(self.dims, self.shape)) + f" = {self.n_points:,} points"

    def text(self) -> str:
        """One line: points, records and where they go, memory, and the time where measured."""
        where = "in memory" if self.out is None else f"streamed to {self.out}"
        line = (f"{self._grid_text()}, records {size_text(self.record_bytes)} {where} "
                f"({self.bytes_per_point:,} B per point), memory ~{size_text(self.memory_bytes)} of "
                f"{size_text(self.limit_bytes)} allowed")
        if self.rate:
            line += f", time ~{_duration(self.seconds)} at {self.rate:,.1f} points/s ({self.rate_text})"
        return line

    def to_dict(self) -> dict:
        """Plain values for `meta` (JSON)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out.update(dims=list(self.dims), shape=list(self.shape), n_points=self.n_points,
                   record_bytes=self.record_bytes, memory_bytes=self.memory_bytes, seconds=self.seconds)
        return out

    def check(self) -> None:
        """`ValueError` before anything is computed when the records of a sweep without
        `out` and its working memory would exceed the limit."""
        if self.out is not None or self.memory_bytes <= self.limit_bytes:
            return
        raise ValueError(
            f"sweep: the records of {self._grid_text()} would take {size_text(self.record_bytes)} in memory "
            f"({self.bytes_per_point:,} B per point with n_peaks={self.n_peaks}), plus "
            f"{size_text(self.working_bytes)} for one chunk: {size_text(self.memory_bytes)}, more than the "
            f"{size_text(self.limit_bytes)} allowed ({self.limit_text}); pass out='map.npz' to stream the records "
            "to disk (memory then holds one chunk at a time), or sweep fewer points or a smaller `n_peaks`.")


def _duration(s: float) -> str:
    return f"{s / 3600:.1f} h" if s >= 3600 else (f"{s / 60:.1f} min" if s >= 60 else f"{s:.1f} s")


def pilot_rate(job, n_points: int, y0_all, devices, k: int) -> tuple[float, float, str]:
    """(points/s, compile s, how) of a pilot chunk of `k` points drawn at random (seed 0)
    from the `n_points` of `job` (an `execute.SweepJob`), run twice on `devices`: the first
    run compiles, the second is timed."""
    idx = np.sort(np.random.default_rng(0).choice(n_points, size=min(int(k), n_points), replace=False))
    chunk = dict(idx=idx, prev=None)
    y0 = None if y0_all is None else y0_all[idx]
    t0 = time.perf_counter()
    job.run(chunk, y0, devices)
    t1 = time.perf_counter()
    job.run(chunk, y0, devices)
    t2 = time.perf_counter()
    how = f"measured on a pilot of {idx.size} points spread over the grid, after compiling"
    return idx.size / max(t2 - t1, 1e-9), max(0.0, (t1 - t0) - (t2 - t1)), how


class RateClock:
    """The rate of a running sweep, measured on its computed chunks after the first (whose
    time includes the compilation), kept in `estimate`; when first measured (at the second
    computed chunk) and the sweep's `points_to_compute` would take longer than `long_s`,
    one `UserWarning` with `estimate.text()`."""

    def __init__(self, estimate: SweepEstimate, long_s: float = LONG_SWEEP_S):
        self.estimate, self.long_s = estimate, float(long_s)
        self._first: float | None = None
        self._points = 0

    def tick(self, n: int) -> None:
        """A computed chunk of `n` points has finished."""
        now = time.perf_counter()
        if self._first is None:
            self._first = now
            return
        first_measure = self._points == 0
        self._points += int(n)
        rate = self._points / max(now - self._first, 1e-9)
        self.estimate = dataclasses.replace(
            self.estimate, rate=rate, rate_text="measured on the computed chunks after the first, which compiled")
        if first_measure and self.estimate.seconds > self.long_s:
            warnings.warn(f"jaxdrill sweep: {self.estimate.text()}", UserWarning, stacklevel=2)
