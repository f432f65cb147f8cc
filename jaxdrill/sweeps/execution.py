"""`Execution`: how and where a sweep runs and what it keeps on disk, in one object that
checks itself once; none of it changes a point's record beyond solver tolerance.

`sweep` (and `basin_stability`, `whirl_threshold`) take `execution=Execution(...)`, or any
of its fields as a keyword shortcut, as they take `settings=` or the fields of a
`SolveSettings`: `jd.sweep(p, grid, engine="refill", out="map.npz")` is
`jd.sweep(p, grid, execution=Execution(engine="refill", out="map.npz"))`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..model.fields import checked_keywords
from .engines import engine_named
from .parts import check_part

__all__ = ["Execution", "EXECUTION_FIELDS", "resolve_execution"]


def _count(name, v, minimum):
    ok = v is None or (isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= minimum)
    if not ok:
        what = "a positive integer" if minimum else "a non-negative integer"
        raise ValueError(f"`{name}` must be {what} or None, got {v!r}.")


@checked_keywords
@dataclasses.dataclass(frozen=True)
class Execution:
    """How a sweep runs (all keyword, all optional).

    **Engine and batching**

    - `engine`: None (default: the first that applies of "native", "refill", "vmap", the
      names of the engines of `jaxdrill.sweeps.engines.ENGINES`) or one of them
      (`ValueError` if it cannot run the sweep).
    - `lanes`: lanes per device of a lane engine: the refill engine's (any positive count;
      default about half a device's share of a chunk, 8 to 64) or the native kernel's SIMD
      lanes (4, 8, 16 or 32 doubles, a multiple of the CPU's vector width; default one
      native vector, 4 with AVX2, 8 with AVX-512). The native kernel is compiled once per
      lane count, then cached (3-8 s for 4 or 8 lanes, 35 s for 16, 80 s for 32, on 2
      cores); with `engine=None` a lane count it has no kernel for leaves it out, with a
      `UserWarning` (and `res.meta["config"]["engine_reason"]`) saying so.
    - `chunk_size`: points per compiled call (default on the CPU 1024 for the native and
      refill engines, 128 for vmap and continue mode, 64x that on an accelerator; with a
      `client`, ceil(points / (4 x workers)) at most that).
    - `order`: "given" (default) or "pilot": a short pilot run of every point estimates its
      step count and chunks group points of similar cost.

    **Where**

    - `devices`: the devices each chunk is sharded across (default all local devices).
    - `client`: a `dask.distributed.Client`: chunks run as tasks on its workers, each on its
      own `jax.local_devices()` (docs/cluster.md; `devices` does not apply).
    - `part=(k, n)`: compute only part k of n (a job-array task or one process of several;
      `SweepResult.merge` joins the parts).

    **Files and progress**

    - `out`: path of the `.npz` result; finished chunks go to `<out>.parts/` as they finish,
      so a rerun of the same sweep resumes; `overwrite=True` replaces a file of another
      sweep (refused otherwise). The records stream to disk (memory holds one chunk's) and
      the result returned is opened memory-mapped (`SweepResult.load`); while the file is
      written the disk holds the records about three times (chunk files, the assembled
      arrays, the result), once after. Without `out` every point's record is held in memory.
    - `progress`: None (default: a header line, then a bar or plain lines on stderr) or
      False (nothing). `max_chunks`: stop after that many new chunks (`SweepInterrupted`).
    """

    engine: str | None = None
    lanes: int | None = None
    chunk_size: int | None = None
    order: str = "given"
    devices: Any = None
    client: Any = None
    part: tuple[int, int] | None = None
    out: Any = None
    overwrite: bool = False
    progress: bool | None = None
    max_chunks: int | None = None

    def __post_init__(self):
        # The field stays the user-facing name; the engine object checks the lanes.
        engine = None if self.engine is None else engine_named(self.engine)
        _count("lanes", self.lanes, 1)
        if engine is not None:
            engine.check_lanes(self.lanes)
        _count("chunk_size", self.chunk_size, 1)
        _count("max_chunks", self.max_chunks, 0)
        if self.order not in ("given", "pilot"):
            raise ValueError(f"`order` must be 'given' or 'pilot', got {self.order!r}.")
        if self.progress not in (None, True, False):
            raise ValueError(f"`progress` must be None, True or False, got {self.progress!r}.")
        if not isinstance(self.overwrite, bool):
            raise ValueError(f"`overwrite` must be True or False, got {self.overwrite!r}.")
        if self.client is not None and self.devices is not None:
            raise ValueError("`devices` applies to a local sweep; with `client` every worker uses its own "
                             f"jax.local_devices() (got devices={self.devices!r}).")
        object.__setattr__(self, "part", check_part(self.part))

    def replace(self, **changes) -> "Execution":
        """A copy with some fields changed (checked like a new `Execution`)."""
        return dataclasses.replace(self, **changes)


EXECUTION_FIELDS = tuple(f.name for f in dataclasses.fields(Execution))


def resolve_execution(execution: Execution | None, shortcuts: dict) -> Execution:
    """`execution` (default `Execution()`) with the keyword `shortcuts` applied."""
    if execution is None:
        execution = Execution()
    elif not isinstance(execution, Execution):
        raise TypeError(f"`execution` must be a jaxdrill.sweeps.Execution, got {type(execution).__name__}.")
    return execution.replace(**shortcuts) if shortcuts else execution
