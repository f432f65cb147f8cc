"""Benchmark: the cost of the distributed pipe (docs/model.md section 10) through `jd.sweep`,
side by side in one run, N = 0 (the paper's lumped pipe), 10, 20, 40, 80 segments.

What is measured, for each N, on a grid of operating points at 5000 m (rpm 20-80 x W_ob
30-90 kN, steady start, t1 = 200 s, window t >= 100 s, native engine, rtol 1e-8):

- points per second and the multiple of real time (points x t1 / wall) on one core (one
  CPU device) and on two (two devices), compile time excluded (each configuration is run
  once to warm up, then timed `--repeats` times, round-robin, best kept);
- the mean solver steps per point and the cost per step (wall / steps, one core);
- the generated library's build time (its C++ generated from the JAX model and compiled,
  into an empty cache directory, one lane count);
- the chain's highest natural frequency f_max (`natural_frequencies`, Hz) and what it
  allows an explicit step: Tsit5's stability interval on the imaginary axis is about 3.4,
  so dt <= 3.4/(2π f_max), against the mean step the solver took.

    python benchmarks/pipe_speed.py [--n 4] [--t1 200] [--repeats 2] [--segments 0,10,20,40,80]
                                    [--json docs/data/bench_pipe.json]

Writes one JSON document (values, the command, date, machine, package version).
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import argparse  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import pathlib  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import jax  # noqa: E402

import jaxdrill as jd  # noqa: E402
from jaxdrill.solve.settings import SolveSettings  # noqa: E402
from jaxdrill.sweeps.native import build, models  # noqa: E402

TSIT5_IMAG_STABILITY = 3.4  # |h λ| on the imaginary axis inside Tsit5's stability region (about)


def _grid(n):
    return {"rpm": np.linspace(20.0, 80.0, n), "wob": np.linspace(30e3, 90e3, n)}


def _build_time(p) -> float:
    """Seconds to generate and compile the native library of `p`'s model into an empty cache."""
    model = models.generated_model(p, SolveSettings())
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        build.library_path(build.kernel_lanes(None), model, directory=tmp)
        return time.perf_counter() - t0


def _run(p, grid, t1, devices):
    t0 = time.perf_counter()
    res = jd.sweep(p, grid, t1=t1, t_transient=t1 / 2, engine="native", devices=devices, progress=False)
    return time.perf_counter() - t0, res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4, help="grid points per axis")
    ap.add_argument("--t1", type=float, default=200.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--segments", default="0,10,20,40,80")
    ap.add_argument("--json", type=pathlib.Path, default=None)
    args = ap.parse_args(argv)
    segs = [int(s) for s in args.segments.split(",")]
    grid = _grid(args.n)
    n_pts = args.n**2
    devs = {"1 core": jax.devices()[:1], "2 cores": jax.devices()[:2]}
    base = jd.DrillString(l_dp=5000.0)
    rows = {}
    for N in segs:
        p = base.replace(pipe_segments=N)
        row = {"N": N, "n_state": jd.state_layout(p).size, "build_s": _build_time(p)}
        for name, d in devs.items():  # warm-up: compile the sweep's programs (and load the library)
            row[f"warmup_s_{name}"] = _run(p, grid, args.t1, d)[0]
        nf = jd.natural_frequencies(p)
        row["f_max_hz"] = float(np.max(np.concatenate([np.ravel(nf.torsional), np.ravel(nf.axial_rock)])))
        rows[N] = row
        print(f"N = {N}: {row['n_state']} states, build {row['build_s']:.1f} s, warm-up "
              f"{row['warmup_s_1 core']:.1f} s", flush=True)
    best = {(N, name): np.inf for N in segs for name in devs}
    steps = {}
    for _ in range(args.repeats):  # round-robin: a passing load hits every configuration alike
        for N in segs:
            p = base.replace(pipe_segments=N)
            for name, d in devs.items():
                wall, res = _run(p, grid, args.t1, d)
                best[N, name] = min(best[N, name], wall)
                steps[N] = float(np.mean(res.num_steps))
                assert np.all(res.result == 0), res.summary()
    for N in segs:
        r = rows[N]
        for name in devs:
            r[f"points_per_s_{name}"] = n_pts / best[N, name]
            r[f"real_time_x_{name}"] = n_pts * args.t1 / best[N, name]
        r["mean_steps"] = steps[N]
        r["us_per_step_1_core"] = 1e6 * best[N, "1 core"] / (steps[N] * n_pts)
        r["mean_dt_s"] = args.t1 / steps[N]
        r["stable_dt_s"] = TSIT5_IMAG_STABILITY / (2 * np.pi * r["f_max_hz"])
        r["scaling_2_over_1"] = best[N, "1 core"] / best[N, "2 cores"]
    lump = rows[segs[0]]
    lines = ["| N | states | build (s) | points/s, 1 core | × real time, 1 core | 2 cores / 1 | steps/point | "
             "µs/step | mean dt (s) | stable dt (s) |", "|" + "---|" * 10]
    for N in segs:
        r = rows[N]
        lines.append(f"| {N} | {r['n_state']} | {r['build_s']:.1f} | {r['points_per_s_1 core']:.2f} | "
                     f"{r['real_time_x_1 core']:.0f} | {r['scaling_2_over_1']:.2f} | {r['mean_steps']:.0f} | "
                     f"{r['us_per_step_1_core']:.1f} | {r['mean_dt_s']:.4f} | {r['stable_dt_s']:.4f} |")
    print("\n".join(lines))
    print(f"cost per step relative to N = {lump['N']}: "
          + ", ".join(f"N={N}: {rows[N]['us_per_step_1_core'] / lump['us_per_step_1_core']:.1f}x "
                      f"(states {rows[N]['n_state'] / lump['n_state']:.1f}x)" for N in segs))
    doc = {"benchmark": "pipe_speed", "command": " ".join([sys.executable, *sys.argv]),
           "date": datetime.date.today().isoformat(), "machine": {"platform": platform.platform(),
                                                                    "cpus": os.cpu_count()},
           "jaxdrill_version": jd.__version__, "grid": {k: v.tolist() for k, v in grid.items()}, "t1": args.t1,
           "l_dp": 5000.0, "start": "steady", "engine": "native", "rows": [rows[N] for N in segs],
           "table": lines}
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=1))
    return doc


if __name__ == "__main__":
    main()
