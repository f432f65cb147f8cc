"""Benchmark: the cost of the distributed pipe (docs/model.md section 10) through `jd.sweep`,
side by side in one run, N = 0 (the paper's lumped pipe), 10, 20, 40, 80 segments.

What is measured, for each N, on a grid of operating points at 5000 m (rpm 20-80 x W_ob
30-90 kN, steady start, t1 = 200 s, window t >= 100 s, native engine, rtol 1e-8):

- points per second and the multiple of real time (points x t1 / wall) on one core and on
  two. "One core" is a worker process pinned to one CPU (`os.sched_setaffinity`) with one
  JAX device; "two cores" a worker pinned to two CPUs with two devices (the grid sharded
  across them). Pinning makes the one-core figure honest: a process free to use both cores
  gets XLA's thread pool on the second one for the classifier even with one device. The
  workers are started alternately (1, 2, 1, 2, ...), each compiles once (not timed), then
  times `--repeats` sweeps; the best is kept;
- the mean solver steps per point and the cost per step and lane (wall / (steps x points),
  one core);
- the generated library's build time (its C++ generated from the JAX model and compiled,
  into an empty cache directory, one lane count);
- the chain's highest natural frequency f_max (`natural_frequencies`, Hz) and what it
  allows an explicit step: Tsit5's stability interval on the imaginary axis is about 3.4,
  so dt <= 3.4/(2π f_max), against the mean step the solver took, and ω_max dt, the phase
  the highest mode turns through per step.

    python benchmarks/pipe_speed.py [--n 16] [--t1 200] [--repeats 2] [--segments 0,10,20,40,80]
                                    [--json docs/data/bench_pipe.json]

Writes one JSON document (values, the command, date, machine, package version).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import platform
import subprocess
import sys
import tempfile
import time

TSIT5_IMAG_STABILITY = 3.4  # |h λ| on the imaginary axis inside Tsit5's stability region (about)


def _grid(n):
    import numpy as np

    return {"rpm": np.linspace(20.0, 80.0, n), "wob": np.linspace(30e3, 90e3, n)}


def worker(args) -> dict:
    """In a pinned process: compile, then time `repeats` sweeps of every N; the results."""
    import numpy as np

    import jaxdrill as jd

    out = {}
    for N in args.segments:
        p = jd.DrillString(l_dp=5000.0, pipe_segments=N)
        kw = dict(t1=args.t1, t_transient=args.t1 / 2, engine="native", progress=False)
        t0 = time.perf_counter()
        res = jd.sweep(p, _grid(args.n), **kw)  # compiles (not timed)
        warm = time.perf_counter() - t0
        best = np.inf
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            res = jd.sweep(p, _grid(args.n), **kw)
            best = min(best, time.perf_counter() - t0)
        assert np.all(res.result == 0), res.summary()
        out[N] = dict(wall_s=best, warmup_s=warm, mean_steps=float(np.mean(res.num_steps)),
                      lane_efficiency=float(res.meta["lane_efficiency"]))
    return out


def _spawn(args, cores: int) -> dict:
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={cores}", JAX_PLATFORMS="cpu")
    cmd = [sys.executable, __file__, "--worker", str(cores), "--n", str(args.n), "--t1", str(args.t1),
           "--repeats", str(args.repeats), "--segments", ",".join(map(str, args.segments))]
    run = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return {int(k): v for k, v in json.loads(run.stdout.strip().splitlines()[-1]).items()}


def _statics(segments) -> dict:
    """Build time and highest chain frequency per N (in this process, unpinned)."""
    import numpy as np

    import jaxdrill as jd
    from jaxdrill.solve.settings import SolveSettings
    from jaxdrill.sweeps.native import build, models

    out = {}
    for N in segments:
        p = jd.DrillString(l_dp=5000.0, pipe_segments=N)
        model = models.generated_model(p, SolveSettings())
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            build.library_path(build.kernel_lanes(None), model, directory=tmp)
            t_build = time.perf_counter() - t0
        nf = jd.natural_frequencies(p)
        f_max = float(np.max(np.concatenate([np.ravel(nf.torsional), np.ravel(nf.axial_rock)])))
        out[N] = dict(n_state=jd.state_layout(p).size, build_s=t_build, f_max_hz=f_max)
    return out


def _table(rows, segs) -> list[str]:
    lines = ["| N | states | build (s) | points/s, 1 core | × real time, 1 core | 2 cores / 1 core | steps/point | "
             "ns/step/lane | mean dt (s) | ω_max dt | stable dt (s) |", "|" + "---|" * 11]
    for N in segs:
        r = rows[N]
        lines.append(f"| {N} | {r['n_state']} | {r['build_s']:.1f} | {r['points_per_s_1core']:.1f} | "
                     f"{r['real_time_x_1core']:.0f} | {r['scaling_2_over_1']:.2f} | {r['mean_steps']:.0f} | "
                     f"{r['ns_per_step_1core']:.0f} | {r['mean_dt_s']:.4f} | {r['omega_max_dt']:.2f} | "
                     f"{r['stable_dt_s']:.4f} |")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=16, help="grid points per axis")
    ap.add_argument("--t1", type=float, default=200.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=2, help="worker pairs (1 core, 2 cores) started alternately")
    ap.add_argument("--segments", default="0,10,20,40,80")
    ap.add_argument("--json", type=pathlib.Path, default=None)
    ap.add_argument("--worker", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    args.segments = [int(s) for s in args.segments.split(",")]
    if args.worker is not None:  # pinned before JAX starts: this process and its threads
        os.sched_setaffinity(0, set(sorted(os.sched_getaffinity(0))[: args.worker]))
        print(json.dumps(worker(args)))
        return None
    import numpy as np

    import jaxdrill as jd

    rows = _statics(args.segments)
    n_pts = args.n**2
    best = {(N, c): np.inf for N in args.segments for c in (1, 2)}
    for rnd in range(args.rounds):
        for cores in (1, 2):
            for N, r in _spawn(args, cores).items():
                best[N, cores] = min(best[N, cores], r["wall_s"])
                rows[N].update({"mean_steps": r["mean_steps"], f"lane_efficiency_{cores}core": r["lane_efficiency"],
                                f"warmup_s_{cores}core": r["warmup_s"]})
            print(f"round {rnd + 1}, {cores} core(s): " + ", ".join(f"N={N}: {best[N, cores]:.2f} s"
                                                                     for N in args.segments), flush=True)
    for N in args.segments:
        r = rows[N]
        for c in (1, 2):
            r[f"wall_s_{c}core"] = best[N, c]
            r[f"points_per_s_{c}core"] = n_pts / best[N, c]
            r[f"real_time_x_{c}core"] = n_pts * args.t1 / best[N, c]
        r["ns_per_step_1core"] = 1e9 * best[N, 1] / (r["mean_steps"] * n_pts)
        r["mean_dt_s"] = args.t1 / r["mean_steps"]
        r["omega_max_dt"] = 2 * np.pi * r["f_max_hz"] * r["mean_dt_s"]
        r["stable_dt_s"] = TSIT5_IMAG_STABILITY / (2 * np.pi * r["f_max_hz"])
        r["scaling_2_over_1"] = best[N, 1] / best[N, 2]
    lump = rows[args.segments[0]]
    growth = {N: dict(cost=rows[N]["wall_s_1core"] / lump["wall_s_1core"], states=rows[N]["n_state"] / lump["n_state"],
                      steps=rows[N]["mean_steps"] / lump["mean_steps"],
                      per_step=rows[N]["ns_per_step_1core"] / lump["ns_per_step_1core"]) for N in args.segments}
    lines = _table(rows, args.segments)
    print("\n".join(lines))
    print("growth against N = 0: " + "; ".join(f"N={N}: cost {g['cost']:.1f}x = steps {g['steps']:.1f}x × per step "
                                                f"{g['per_step']:.1f}x (states {g['states']:.1f}x)"
                                                for N, g in growth.items()))
    doc = {"benchmark": "pipe_speed", "command": " ".join([sys.executable, *sys.argv]),
           "date": datetime.date.today().isoformat(), "machine": {"platform": platform.platform(),
                                                                    "cpus": os.cpu_count()},
           "jaxdrill_version": jd.__version__, "grid": {k: v.tolist() for k, v in _grid(args.n).items()},
           "points": n_pts, "t1": args.t1, "l_dp": 5000.0, "start": "steady", "engine": "native",
           "rows": [dict(N=N, **rows[N]) for N in args.segments], "growth": {str(k): v for k, v in growth.items()},
           "by_n": {str(N): rows[N] for N in args.segments}, "table": lines}
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=1))
    return doc


if __name__ == "__main__":
    main()
