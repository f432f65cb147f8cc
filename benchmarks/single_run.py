"""Benchmark: one 200 s simulation of each preset, jaxdrill against SciPy.

Prints, after a warm-up call (compile time excluded), the wall time of jaxdrill (Tsit5,
exact contact) and of `scipy.integrate.solve_ivp` (RK45 and LSODA) on the independent
numpy version of the equations in `tests/reference_model.py`, all at the same rtol/atol
and the same save grid, and the ratios. Also the agreement of the three runs at t = 5 s
(beyond ~20 s the runs are chaotic in places and only statistics compare).

    python benchmarks/single_run.py [--t1 200] [--repeats 3]
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
import reference_model as ref  # noqa: E402

import jaxdrill as jd  # noqa: E402


def best_of(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t1", type=float, default=200.0)
    ap.add_argument("--rtol", type=float, default=1e-8)
    ap.add_argument("--atol", type=float, default=1e-10)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    ts = np.linspace(0.0, args.t1, int(round(args.t1 / 0.01)) + 1)
    print(f"200 s runs: t1={args.t1} s, rtol={args.rtol}, atol={args.atol}, save every 0.01 s; best of {args.repeats}")
    print(f"{'preset':18s} {'jaxdrill s':>10s} {'RK45 s':>8s} {'LSODA s':>8s} {'RK45/jd':>8s} {'LSODA/jd':>9s} {'steps':>7s}")
    rows = []
    for name in ["normal", "bounce_stickslip", "bounce_whirl", "mitigation"]:
        p = jd.presets[name]

        def run(p=p):
            return jd.simulate(p, t1=args.t1, ts=ts, rtol=args.rtol, atol=args.atol).ys.block_until_ready()

        run()  # warm-up: compile (once for all presets: same shapes and configuration)
        t_jd = best_of(run, args.repeats)
        pr = ref.params(**ref.PRESETS[name])
        y0 = ref.initial_state(pr, p.start)  # each preset's own start, for both
        t_rk = best_of(lambda: ref.solve(pr, ts, y0=y0, method="RK45", rtol=args.rtol, atol=args.atol), args.repeats)
        t_ls = best_of(lambda: ref.solve(pr, ts, y0=y0, method="LSODA", rtol=args.rtol, atol=args.atol), args.repeats)
        steps = int(jd.simulate(p, t1=args.t1, ts=ts, rtol=args.rtol, atol=args.atol).stats["num_steps"])
        rows.append((t_jd, t_rk, t_ls))
        print(f"{name:18s} {t_jd:10.3f} {t_rk:8.3f} {t_ls:8.3f} {t_rk / t_jd:8.1f} {t_ls / t_jd:9.1f} {steps:7d}")
    a = np.array(rows)
    print(f"{'total':18s} {a[:, 0].sum():10.3f} {a[:, 1].sum():8.3f} {a[:, 2].sum():8.3f} "
          f"{a[:, 1].sum() / a[:, 0].sum():8.1f} {a[:, 2].sum() / a[:, 0].sum():9.1f}")

    # Agreement at 5 s (all three at the benchmark tolerances).
    t5 = np.array([1.0, 2.0, 5.0])
    p = jd.presets["normal"]
    tr = jd.simulate(p, t1=5.0, ts=t5, rtol=args.rtol, atol=args.atol)
    pr = ref.params()
    for method in ("RK45", "LSODA", "DOP853"):
        rr = ref.solve(pr, t5, method=method, rtol=args.rtol if method != "DOP853" else 1e-12,
                       atol=args.atol if method != "DOP853" else 1e-14)
        err = np.max(np.abs(np.asarray(tr.r) - rr["r"]) / np.abs(rr["r"]))
        print(f"normal, r at t=1,2,5 s: max relative difference jaxdrill vs {method}: {err:.1e}")


if __name__ == "__main__":
    main()
