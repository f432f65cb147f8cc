"""Sweeps on a Dask cluster: `sweep(..., client=dask_client)`, `jaxdrill sweep --scheduler`.

Each task is a pure function of the sweep's description (`execute.SweepJob`) and a few of
its chunks: a chunk in reset mode, a block of walks in continue mode (a walk's chunks
follow each other, so they stay in one task). A worker runs them with the same chunk code
as a local sweep (`SweepJob.run`) on its own `jax.local_devices()`, and

- with `out`: reads a chunk that is already finished (written by an earlier run, another
  client, or an earlier try of this task), else computes it and writes it atomically to
  `<out>.parts/` (`ChunkStore.save_chunk`: a file of its own renamed into place, so two
  writers of one chunk leave one whole file); a chunk file that is not this sweep's is
  never accepted;
- returns the chunks' arrays, which the client gathers as tasks complete (progress per
  task) into the one `SweepResult`.

Faults: a worker that dies (killed, out of memory, its node lost) loses its running
task; the scheduler runs it again on another worker (up to its `allowed-failures`, 3 by
default, before it gives up with `KilledWorker`). Exceptions in a task are retried
`RETRIES` times (a shared file system's hiccup), then raised here. An interrupted client
cancels its tasks (the chunks already written stay and are reused by a rerun).

Needs `dask.distributed` (`pip install 'jaxdrill[dask]'`).
"""

from __future__ import annotations

import uuid

import numpy as np

from ..model.layout import state_layout
from .execute import Assembly, SweepJob
from .store import ChunkStore

__all__ = ["CHUNKS_COMPUTED", "RETRIES", "cluster_devices", "default_cluster_chunk", "run_cluster", "run_task"]

CHUNKS_COMPUTED = {"count": 0}  # chunks this process computed in tasks (tests read it on each worker)
RETRIES = 2  # reruns of a task that raised (a dead worker's task is rerun by the scheduler anyway)
TASKS_PER_WORKER = 4  # default chunking: about this many tasks per worker, for balance


def _distributed():
    try:
        import distributed
    except ImportError:
        raise ImportError("`client=` (a Dask cluster) needs dask.distributed: pip install 'jaxdrill[dask]' "
                          "(or pip install 'dask[distributed]').") from None
    return distributed


def _device_info():
    # Run on each worker by `client.run`: its JAX platform and local device count.
    # (float64 is on: unpickling this function imported jaxdrill.sweeps.cluster, and with it
    # the package, whose import enables it.)
    import jax

    devices = jax.local_devices()
    return devices[0].platform, len(devices)


def cluster_devices(client) -> tuple[str, int, int]:
    """(platform, devices per worker, number of workers) of the cluster behind `client`,
    waiting for a first worker if none has joined yet (a batch queue may take a while).
    Workers of different platforms are refused with `ValueError`."""
    distributed = _distributed()
    if not isinstance(client, distributed.Client):
        raise TypeError(f"`client` must be a dask.distributed.Client, got {type(client).__name__}.")
    client.wait_for_workers(1)
    info = client.run(_device_info)
    platforms = sorted({v[0] for v in info.values()})
    if len(platforms) != 1:
        raise ValueError(f"`client`: the workers run JAX on different platforms ({', '.join(platforms)}); "
                         "a sweep runs one engine configuration, so use workers of one kind.")
    return platforms[0], min(v[1] for v in info.values()), len(info)


def default_cluster_chunk(units: int, n_workers: int, engine_default: int) -> int:
    """Points per chunk (walks, in continue mode) with a client: about `TASKS_PER_WORKER`
    tasks per worker, ceil(units / (4 x workers)), at most the engine's default."""
    return int(max(1, min(engine_default, -(-int(units) // (TASKS_PER_WORKER * max(1, int(n_workers)))))))


def run_task(job: SweepJob, chunks: list, store_spec):
    """One task, on a worker: `chunks` is a list of (chunk index, chunk, start states or
    None); in continue mode a chunk after the first starts from the previous one's final
    states. Returns [(chunk index, flat arrays, computed now)]."""
    import jax

    devices = tuple(jax.local_devices())
    store = None if store_spec is None else ChunkStore.attach(*store_spec)
    y_final = np.full((job.n_points, state_layout(job.p).size), np.nan)  # this task's walks' final states
    done = []
    for ci, chunk, y0 in chunks:
        flat = store.load_chunk(ci) if store is not None else None
        computed = flat is None
        if computed:
            if y0 is None and chunk["prev"] is not None and done:
                y0 = y_final[np.asarray(chunk["prev"])]
            flat = job.run(chunk, y0, devices)
            CHUNKS_COMPUTED["count"] += 1
            if store is not None:
                store.save_chunk(ci, flat)
        y_final[np.asarray(chunk["idx"]).ravel()] = flat["y_final"]
        done.append((ci, flat, computed))
    return done


def _tasks(plan: list[dict], store, asm: Assembly, bar, y0_all) -> list[list]:
    """The tasks of `plan`: one per block (a chunk in reset mode; a group of walks in
    continue mode, its chunks in order). A block's finished chunks are read from `store`
    here (checked: a foreign or damaged file is refused as in a local sweep) up to its
    first unfinished one, from which its task starts."""
    blocks: dict[int, list[int]] = {}
    for ci, chunk in enumerate(plan):
        blocks.setdefault(chunk["block"], []).append(ci)
    tasks = []
    for cis in blocks.values():
        j = 0
        while j < len(cis) and store is not None and (flat := store.load_chunk(cis[j])) is not None:
            bar.update(asm.add(plan[cis[j]], flat, computed=False))
            j += 1
        if j < len(cis):
            first = plan[cis[j]]
            tasks.append([(cis[j], first, asm.start(first, y0_all))] + [(ci, plan[ci], None) for ci in cis[j + 1:]])
    return tasks


def run_cluster(client, job: SweepJob, plan: list[dict], asm: Assembly, y0_all, store, bar,
                max_chunks: int | None) -> Assembly:
    """Run `plan` on the cluster of `client` into `asm`: chunks finished in `store` are read
    here, the others sent as tasks; results gathered as they complete. Stops after
    `max_chunks` new chunks (the remaining tasks are cancelled)."""
    distributed = _distributed()
    tasks = _tasks(plan, store, asm, bar, y0_all)
    if not tasks or max_chunks == 0:
        return asm
    shipped = job.portable()
    spec = None if store is None else (str(store.out), store.fp)
    token = uuid.uuid4().hex[:8]  # this call's tasks (another client's run of the same sweep is its own)
    fp = store.fp[:12] if store is not None else "mem"
    futures = [client.submit(run_task, shipped, t, spec, key=f"jaxdrill-sweep-{fp}-{t[0][0]:06d}-{token}",
                             retries=RETRIES, pure=False)
               for t in tasks]
    worker_loaded = 0
    try:
        for fut in distributed.as_completed(futures):
            for ci, flat, computed in fut.result():
                bar.update(asm.add(plan[ci], flat, computed))
                worker_loaded += not computed
            if max_chunks is not None and asm.new_chunks >= max_chunks:
                break
    finally:
        client.cancel([f for f in futures if not f.done()])
        if store is not None:
            store.loaded += worker_loaded
    return asm
