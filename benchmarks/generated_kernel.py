"""Benchmark: the native kernel with its model generated from JAX against the hand-written
kernel it replaced (`benchmarks/hand_kernel/`, jaxdrill 477206d) and a hand-written numba loop
on one core, side by side in one run (issue 22 item 3).

The same batch of points goes through both kernels (`engines.kernel_run`): preset `bounce_whirl` (5000 m) from the
steady start over an n×n grid rpm 15–75 × W_ob 15–95 kN, t1 s, classified over t ≥ t_transient
every 0.01 s, rtol 1e-8, atol 1e-10, one device (one core), the kernel's default lanes. Each
side is one jitted function (fields -> kernel -> the JAX classifier), compiled and warmed up
first (excluded), then timed round-robin for `--repeats` rounds, best of each kept. numba runs
`--numba-points` points spread over the grid (default all), extrapolated per point. Printed:
points/s, the ratios generated/hand and generated/numba, and whether the two kernels give the
same step counts and flags.

    python benchmarks/generated_kernel.py                          # 16x16, 50 s
    python benchmarks/generated_kernel.py --n 64 --t1 200 --t-transient 100 --repeats 1 --numba-points 256
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import time

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=1")

import jax  # noqa: E402
import numpy as np  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))

import jaxdrill as jd  # noqa: E402
from engines import kernel_run  # noqa: E402  (benchmarks/engines.py: the same kernel-only runs)
from jaxdrill.sweeps.native import build  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=16)
    ap.add_argument("--t1", type=float, default=50.0)
    ap.add_argument("--t-transient", type=float, default=25.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--numba-points", type=int, default=None, help="numba runs this many points (default all)")
    ap.add_argument("--contact", choices=("exact", "smooth"), default="exact")
    args = ap.parse_args(argv)
    import warnings

    warnings.simplefilter("ignore")  # the grid's corners are outside the plausible ranges; not the subject
    p = jd.presets["bounce_whirl"].replace(start="steady")
    grid = {"rpm": np.linspace(15.0, 75.0, args.n), "wob": np.linspace(15e3, 95e3, args.n)}
    kw = dict(t1=args.t1, t_transient=args.t_transient, save_dt=0.01, rtol=1e-8, atol=1e-10)
    lanes = build.kernel_lanes()
    sides = {which: kernel_run(which, p, grid, kw, contact=args.contact) for which in ("generated", "hand-written")}
    npts = args.n * args.n
    counts = {"generated": npts, "hand-written": npts}
    if args.contact == "exact":
        import numba_engine as ne
        import reference_model as ref

        pts = ne.points_from_grid(ref.preset("bounce_whirl"), grid)
        k = npts if args.numba_points is None else min(args.numba_points, npts)
        idx = np.linspace(0, npts - 1, k).round().astype(int)
        sub = [pts[i] for i in idx]
        nkw = dict(t1=args.t1, t_transient=args.t_transient, save_dt=0.01, rtol=1e-8, atol=1e-10)
        ne.sweep_numba(pts[:2], parallel=False, **dict(nkw, t1=1.0, t_transient=0.5))  # compile
        sides["numba 1 core"] = lambda: ne.sweep_numba(sub, parallel=False, **nkw)
        counts["numba 1 core"] = k
    print(time.strftime("started %H:%M:%S"), f"load {os.getloadavg()[0]:.2f}; grid {args.n}x{args.n}, t1 {args.t1} s, "
          f"{args.contact} contact, {lanes} lanes, {jax.devices()[0].device_kind}")
    warm = {}
    for name, fn in sides.items():
        t0 = time.perf_counter()
        fn()
        warm[name] = time.perf_counter() - t0
    print("warm-up (compile + first run, excluded): " + ", ".join(f"{k} {v:.1f} s" for k, v in warm.items()))
    best, last = {k: np.inf for k in sides}, {}
    for r in range(args.repeats):
        for name, fn in sides.items():
            t0 = time.perf_counter()
            last[name] = fn()
            best[name] = min(best[name], time.perf_counter() - t0)
        print(f"  round {r + 1}: " + ", ".join(f"{k} {v:.2f} s" for k, v in best.items()), flush=True)
    rate = {k: counts[k] / best[k] for k in sides}
    for k in sides:
        print(f"{k:14s} {counts[k]:6d} points  best {best[k]:8.2f} s  {rate[k]:9.1f} points/s")
    print(f"ratio generated / hand-written: {rate['generated'] / rate['hand-written']:.3f}x")
    if "numba 1 core" in rate:
        print(f"ratio generated / numba 1 core: {rate['generated'] / rate['numba 1 core']:.2f}x; "
              f"hand-written / numba 1 core: {rate['hand-written'] / rate['numba 1 core']:.2f}x")
    rg, rh = last["generated"], last["hand-written"]
    same_steps = rg.num_steps == rh.num_steps
    same_flags = np.all([rg.flags[f] == rh.flags[f] for f in rg.flags], axis=0)
    print(f"generated vs hand-written: equal step counts at {same_steps.sum()} of {npts} points, equal flags at "
          f"{same_flags.sum()}; lane efficiency {rg.meta['lane_efficiency']:.3f} vs {rh.meta['lane_efficiency']:.3f}")


if __name__ == "__main__":
    main()
