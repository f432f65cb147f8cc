"""Running a planned sweep's chunks: the description of a sweep that any process needs to
compute any of its chunks (`SweepJob`), the local chunk loop, and the assembly of finished
chunks into per-point buffers.

The Dask executor (`cluster.py`) sends the same `SweepJob` to its workers, which run
`SweepJob.run` on their own devices: one code path for a chunk, wherever it runs.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import numpy as np

from . import chunk as chunk_code
from .config import ChunkConfig
from .engines import AbstractEngine
from .records import FileRecords, MemoryRecords

__all__ = ["SweepJob", "Assembly", "run_local", "LANE_STEPS"]

LANE_STEPS = "__lane_steps_executed__"  # the chunk-file entry of the lane-steps of the engines that count them


class SweepJob(NamedTuple):
    """What computes any chunk of one sweep: the base parameters `p`, the checked `grid`,
    the static configuration `cfg` (`config.ChunkConfig`: horizon, window, classification,
    lanes), the `settings`, the `engine` (an `engines.AbstractEngine`), the `mode`
    ("reset" or "continue") and the number of points. Picklable (numpy leaves, see
    `portable`)."""

    p: Any
    grid: dict
    cfg: ChunkConfig
    settings: Any
    engine: AbstractEngine
    mode: str
    n_points: int

    def portable(self) -> "SweepJob":
        """This job with numpy leaves instead of JAX arrays: a process that unpickles it
        needs no JAX state (float64 arrays are never cast by a process that has not yet
        enabled x64; the chunk code turns them back into JAX arrays)."""
        def to_numpy(tree):
            return jax.tree_util.tree_map(lambda a: np.asarray(a) if isinstance(a, jax.Array) else a, tree)

        return self._replace(p=to_numpy(self.p), settings=to_numpy(self.settings))

    def run(self, chunk: dict, y0, devices) -> dict:
        """Compute one chunk on `devices`: its flat record arrays (numpy, leading axis its
        points in `chunk["idx"]` C order), with the lane-steps executed under `LANE_STEPS`
        for the engines that count them. `y0`: the chunk's start states or None (see
        `chunk.run_chunk`, looked up at call time, so a test can replace it)."""
        flat, executed = chunk_code.run_chunk(self.p, self.grid, self.cfg, self.settings, self.engine, self.mode,
                                              chunk, y0, tuple(devices))
        flat = {k: np.asarray(v) for k, v in flat.items()}
        if executed is not None:
            flat[LANE_STEPS] = np.asarray(executed)
        return flat


class Assembly:
    """Finished chunks gathered into flat per-point buffers (C order over the grid of
    `shape`): in memory, or with `out` (a path) in `records.FileRecords` beside it; with
    the counts a `SweepResult`'s metadata reports. `clock` (an `estimate.RateClock`, or
    None) is told of each computed chunk."""

    def __init__(self, shape: tuple, out=None, clock=None):
        self.shape, self.out, self.clock = tuple(shape), out, clock
        self.n_points = int(np.prod(self.shape))
        self.records = None  # MemoryRecords or FileRecords, made from the first chunk's arrays
        self.filled = np.zeros(self.n_points, bool)
        self.lane_stats: list[tuple[float, float]] = []
        self.computed_points = 0
        self.new_chunks = 0

    def add(self, chunk: dict, flat: dict, computed: bool) -> int:
        """Store one chunk's arrays (`computed`: now, rather than read from disk); returns
        its number of points."""
        flat = dict(flat)
        executed = flat.pop(LANE_STEPS, None)
        if self.records is None:
            self.records = (MemoryRecords(flat, self.n_points) if self.out is None
                            else FileRecords(flat, self.shape, self.out))
        rows = np.asarray(chunk["idx"]).ravel()
        self.records.write(rows, flat)
        self.filled[rows] = True
        steps = flat["num_steps"]
        # An engine that does not count lane-steps (vmap): every lane steps as long as the slowest.
        ex = float(np.max(steps) * steps.size) if executed is None else float(executed)
        self.lane_stats.append((float(np.sum(steps)), ex))
        if computed:
            self.computed_points += int(rows.size)
            self.new_chunks += 1
            if self.clock is not None:
                self.clock.tick(int(rows.size))
        return int(rows.size)

    def start(self, chunk: dict, y0_all):
        """A chunk's start states: a walk's previous final states (continue mode, from the
        chunks already added), the points' own `y0_all` rows, or None (named starts)."""
        if chunk["prev"] is not None:
            return self.records.take("y_final", np.asarray(chunk["prev"]))
        return None if y0_all is None else y0_all[chunk["idx"]]

    def remove(self) -> None:
        """Delete the record files (with `out`; after the result is written, or on failure)."""
        if isinstance(self.records, FileRecords):
            self.records.remove()


def run_local(job: SweepJob, plan: list[dict], asm: Assembly, y0_all, store, bar, devices,
              max_chunks: int | None) -> Assembly:
    """The chunks of `plan` in order on this process's `devices` into `asm`, each read from
    `store` where finished there, else computed (and saved); stops before the
    (max_chunks+1)-th new chunk."""
    for ci, chunk in enumerate(plan):
        flat = store.load_chunk(ci) if store is not None else None
        computed = flat is None
        if computed:
            if max_chunks is not None and asm.new_chunks >= max_chunks:
                break
            flat = job.run(chunk, asm.start(chunk, y0_all), devices)
            if store is not None:
                store.save_chunk(ci, flat)
        bar.update(asm.add(chunk, flat, computed))
    return asm
