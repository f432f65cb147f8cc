"""Benchmark: a sweep on a Dask `LocalCluster` against the local sweep (issue "beyond one
machine", speed item).

What is measured: points per second (wall clock) of a 32×32 grid, rpm 15–75 × W_ob 15–95 kN
on preset `bounce_whirl`, every point from the default start to t1 = 100 s (window t ≥ 50 s,
save_dt 0.01 s, the native engine's defaults), through

- `local1`, `local2`: `jd.sweep` in this process on 1 and 2 CPU devices (default chunk size:
  the whole grid in one chunk; `--xla_force_host_platform_device_count=2` is set below);
- `local1_cs`: on 1 device with the chunks of the 1-worker cluster (the reference of the
  overhead per chunk);
- `dask1`, `dask2`: `jd.sweep(..., client=...)` on a `LocalCluster` of 1 and 2 worker
  processes with 1 thread each and 1 CPU device each (the default chunk size with a client:
  ceil(points / (4 × workers))).

Each case runs twice, back to back: the first run includes the JAX compilation in every
process that computes (and a worker's JAX import), the second is the throughput
(reported). The overhead per chunk is (dask1 − local1_cs) / chunks: scheduling, sending the
sweep's description, gathering the records; measured again where compute is negligible: 64
one-point chunks of 1 s runs, dask1 against local on 1 device (third of three runs each).

    python benchmarks/cluster.py [--small] [--n 32] [--t1 100] [--json OUT]

`--small`: an 8×8 grid of 20 s runs (a minute or two). XLA's CPU client uses every core
for a process whatever the Dask thread count, so on a machine with few cores workers
compete for them: the figures say what a cluster costs, not what more nodes gain.
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import argparse  # noqa: E402
import json  # noqa: E402
import logging  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

import jaxdrill as jd  # noqa: E402
from jaxdrill.sweeps.cluster import default_cluster_chunk  # noqa: E402


def _timed(fn):
    t = time.perf_counter()
    res = fn()
    return time.perf_counter() - t, res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--small", action="store_true", help="8x8 grid of 20 s runs")
    ap.add_argument("--n", type=int, default=32, help="grid points per axis (default 32)")
    ap.add_argument("--t1", type=float, default=100.0, help="horizon per point, s (default 100)")
    ap.add_argument("--json", default=None, help="write the figures to this JSON file")
    args = ap.parse_args()
    n, t1 = (8, 20.0) if args.small else (args.n, args.t1)
    p = jd.presets["bounce_whirl"]
    grid = {"rpm": np.linspace(15, 75, n), "wob": np.linspace(15e3, 95e3, n)}
    n_points = n * n
    kw = dict(t1=t1, progress=False)
    devs = jax.local_devices()
    assert len(devs) >= 2, "needs 2 CPU devices (XLA_FLAGS)"
    print(f"grid {n}x{n} = {n_points} points, t1 = {t1:g} s, preset bounce_whirl, machine: {os.cpu_count()} cores")
    rows, ref = {}, None

    def record(name, runs, chunks, res):
        (cold, _), (warm, _) = runs
        rows[name] = dict(cold_s=cold, warm_s=warm, points_per_s=n_points / warm, chunks=chunks,
                          engine=res.meta["config"]["engine"])
        print(f"  {name:10s} chunks {chunks:4d}  first run {cold:7.1f} s  second {warm:7.1f} s  "
              f"{n_points / warm:8.1f} points/s", flush=True)

    for name, d, cs in [("local1", 1, None), ("local2", 2, None),
                        ("local1_cs", 1, default_cluster_chunk(n_points, 1, 1024))]:
        runs = [_timed(lambda: jd.sweep(p, grid, devices=devs[:d], chunk_size=cs, **kw)) for _ in range(2)]
        res = runs[1][1]
        ref = res if ref is None else ref
        record(name, runs, -(-n_points // (cs or 1024)), res)

    from distributed import Client, LocalCluster

    for workers in (1, 2):
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                          silence_logs=logging.ERROR,
                          env={"XLA_FLAGS": "--xla_force_host_platform_device_count=1"}) as cluster, \
                Client(cluster) as client:
            runs = [_timed(lambda: jd.sweep(p, grid, client=client, **kw)) for _ in range(2)]
            res = runs[1][1]
            same = bool(np.array_equal(res.regime_code, ref.regime_code))
            record(f"dask{workers}", runs, -(-n_points // default_cluster_chunk(n_points, workers, 1024)), res)
            rows[f"dask{workers}"]["regimes_equal_local"] = same
            if workers == 1:  # the fixed cost of a chunk: 64 one-point chunks of a 1 s run, warm
                tiny = {"rpm": np.linspace(15, 75, 8), "wob": np.linspace(15e3, 95e3, 8)}
                tkw = dict(t1=1.0, chunk_size=1, progress=False)
                t_dask = [_timed(lambda: jd.sweep(p, tiny, client=client, **tkw))[0] for _ in range(3)][-1]
                t_loc = [_timed(lambda: jd.sweep(p, tiny, devices=devs[:1], **tkw))[0] for _ in range(3)][-1]
                tiny_over = (t_dask - t_loc) / 64
                print(f"  64 one-point chunks of 1 s runs: local {t_loc:.2f} s, dask1 {t_dask:.2f} s: "
                      f"{1e3 * tiny_over:.1f} ms more per chunk", flush=True)
    over = (rows["dask1"]["warm_s"] - rows["local1_cs"]["warm_s"]) / rows["dask1"]["chunks"]
    print(f"overhead per chunk (dask1 - local1_cs, second runs): {1e3 * over:.1f} ms over {rows['dask1']['chunks']} "
          f"chunks; from the 64 tiny chunks: {1e3 * tiny_over:.1f} ms")
    print(f"dask2 / dask1: {rows['dask1']['warm_s'] / rows['dask2']['warm_s']:.2f}x; "
          f"local2 / local1: {rows['local1']['warm_s'] / rows['local2']['warm_s']:.2f}x")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(dict(n=n, t1=t1, points=n_points, cases=rows, overhead_per_chunk_s=over,
                           overhead_per_tiny_chunk_s=tiny_over), fh, indent=2)


if __name__ == "__main__":
    main()
