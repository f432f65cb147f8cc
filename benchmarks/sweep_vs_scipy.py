"""Benchmark: a grid of operating points with `jd.sweep` against a loop of SciPy solves.

The same model (the independent numpy version of the equations in
`tests/reference_model.py` for SciPy), the same grid (default 8×8 rpm × wob around the
`bounce_whirl` preset = 64 points), 200 s each, the same rtol/atol and the same save grid
over the classification window. jaxdrill is timed after a warm-up call (compile time
excluded), with 1 and with 2 CPU devices (`--xla_force_host_platform_device_count=2` is
set below before JAX starts), with the lane-refilling engine and with plain `vmap`.

Also measured: the lane efficiency (needed / executed lane-steps), and in a child process
the peak resident memory of a 64×64 grid of 200 s simulations (`--skip-memory` to skip).

    python benchmarks/sweep_vs_scipy.py [--n 8] [--t1 200] [--scipy-points 64]
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import argparse  # noqa: E402
import json  # noqa: E402
import pathlib  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import reference_model as ref  # noqa: E402

import jax  # noqa: E402

import jaxdrill as jd  # noqa: E402

MEMORY_CHILD = """
import os, resource, sys, time, json
import numpy as np, jaxdrill as jd
n, t1 = int(sys.argv[1]), float(sys.argv[2])
p = jd.presets["bounce_whirl"].replace(start="steady")  # the SciPy loop starts from the steady state
grid = {"rpm": np.linspace(10, 80, n), "wob": np.linspace(10e3, 100e3, n)}
t0 = time.perf_counter()
res = jd.sweep(p, grid, t1=t1, t_transient=t1 / 2, progress=False)
wall = time.perf_counter() - t0
# a second run of the same grid, compiled already: the throughput without compile time
t0 = time.perf_counter()
jd.sweep(p, grid, t1=t1, t_transient=t1 / 2, progress=False)
warm = time.perf_counter() - t0
print(json.dumps(dict(maxrss_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, wall_s=wall, warm_s=warm,
                      points=n * n, lane_efficiency=res.meta["lane_efficiency"],
                      failed=int(res.failed.sum()))))
"""


def time_sweep(p, grid, kw, repeats=1):
    jd.sweep(p, grid, progress=False, **kw)  # warm-up: compiles
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = jd.sweep(p, grid, progress=False, **kw)
        best = min(best, time.perf_counter() - t0)
    return best, res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=8, help="grid is n × n (rpm × wob)")
    ap.add_argument("--t1", type=float, default=200.0)
    ap.add_argument("--rtol", type=float, default=1e-8)
    ap.add_argument("--atol", type=float, default=1e-10)
    ap.add_argument("--scipy-points", type=int, default=None, help="SciPy loop on the first K points only (default all)")
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--memory-n", type=int, default=64)
    ap.add_argument("--json", type=str, default=None, help="also write the figures to this JSON file")
    args = ap.parse_args(argv)

    p = jd.presets["bounce_whirl"].replace(start="steady")
    grid = {"rpm": np.linspace(10, 80, args.n), "wob": np.linspace(10e3, 100e3, args.n)}
    npts = args.n**2
    tt = args.t1 / 2
    kw = dict(t1=args.t1, t_transient=tt, rtol=args.rtol, atol=args.atol)
    devs = jax.devices()
    print(f"grid {args.n}x{args.n} = {npts} points (rpm 10..80, wob 10..100 kN, l_dp 5000 m), t1 = {args.t1} s, "
          f"window t >= {tt} s saved every 0.01 s, rtol {args.rtol}, atol {args.atol}; {len(devs)} CPU devices")
    out = {}

    t_ref1, r1 = time_sweep(p, grid, dict(kw, devices=devs[:1]))
    out["jaxdrill_refill_1dev"] = npts / t_ref1
    print(f"jaxdrill refill engine, 1 device : {t_ref1:7.2f} s  {npts / t_ref1:8.2f} sims/s  lane efficiency {r1.meta['lane_efficiency']:.2f}")
    if len(devs) > 1:
        t_ref2, r2 = time_sweep(p, grid, dict(kw, devices=devs))
        out["jaxdrill_refill_2dev"] = npts / t_ref2
        print(f"jaxdrill refill engine, {len(devs)} devices: {t_ref2:7.2f} s  {npts / t_ref2:8.2f} sims/s  "
              f"speed-up {t_ref1 / t_ref2:.2f}x over 1 device")
        out["speedup_2dev"] = t_ref1 / t_ref2
    t_vm, rv = time_sweep(p, grid, dict(kw, devices=devs[:1], engine="vmap", chunk_size=npts))
    out["jaxdrill_vmap_1dev"] = npts / t_vm
    out["lane_efficiency_refill"] = r1.meta["lane_efficiency"]
    out["lane_efficiency_vmap"] = rv.meta["lane_efficiency"]
    print(f"jaxdrill vmap engine,   1 device : {t_vm:7.2f} s  {npts / t_vm:8.2f} sims/s  lane efficiency {rv.meta['lane_efficiency']:.2f}")
    agree = np.mean(r1.regime_code == rv.regime_code)
    print(f"regime agreement refill vs vmap engine: {100 * agree:.1f}% of points (chaotic points may differ)")

    ts = np.linspace(tt, args.t1, int(round((args.t1 - tt) / 0.01)) + 1)
    k = npts if args.scipy_points is None else min(args.scipy_points, npts)
    R, W = np.meshgrid(grid["rpm"], grid["wob"], indexing="ij")
    pts = list(zip(R.ravel(), W.ravel()))[:k]
    for method in ("RK45", "LSODA"):
        t0 = time.perf_counter()
        for rpm, wob in pts:
            ref.solve(ref.params(**dict(ref.PRESETS["bounce_whirl"], rpm=rpm, wob=wob)), ts,
                      method=method, rtol=args.rtol, atol=args.atol)
        dt = time.perf_counter() - t0
        out[f"scipy_{method}"] = k / dt
        print(f"SciPy {method:5s} loop ({k} points)  : {dt:7.2f} s  {k / dt:8.2f} sims/s")

    best = max(out.get("jaxdrill_refill_2dev", 0), out["jaxdrill_refill_1dev"])
    for method in ("RK45", "LSODA"):
        s = out[f"scipy_{method}"]
        print(f"ratio jaxdrill / SciPy {method}: {best / s:7.1f}x (best jaxdrill), "
              f"{out['jaxdrill_refill_1dev'] / s:7.1f}x (1 device vs 1 process)")
        out[f"ratio_{method}"] = best / s
        out[f"ratio_{method}_1dev"] = out["jaxdrill_refill_1dev"] / s

    if not args.skip_memory:
        env = dict(os.environ)
        r = subprocess.run([sys.executable, "-c", MEMORY_CHILD, str(args.memory_n), str(args.t1)],
                           capture_output=True, text=True, env=env)
        if r.returncode != 0:
            print("memory run failed:", r.stderr[-2000:])
        else:
            m = json.loads(r.stdout.strip().splitlines()[-1])
            out["memory"] = m
            print(f"{args.memory_n}x{args.memory_n} grid of {args.t1:.0f} s runs: peak RSS {m['maxrss_mib']:.0f} MiB, "
                  f"{m['wall_s']:.0f} s ({m['points'] / m['wall_s']:.1f} sims/s incl. compile), "
                  f"lane efficiency {m['lane_efficiency']:.2f}, failed points {m['failed']}")
            rate = m["points"] / m["warm_s"]
            out["jaxdrill_refill_large_grid"] = rate
            # The SciPy loops cost the same per point whatever the grid's size (one solve
            # after another), so their rates on the small grid (the same region of rpm × wob)
            # stand for the large grid; running them on all 4096 points would take ~70 min.
            print(f"  the same grid again (compiled): {m['warm_s']:.0f} s, {rate:.1f} sims/s = "
                  f"{rate / out['scipy_RK45']:.1f}x the SciPy RK45 loop's rate, {rate / out['scipy_LSODA']:.1f}x LSODA's "
                  f"(SciPy rates from the {args.n}x{args.n} grid)")
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
