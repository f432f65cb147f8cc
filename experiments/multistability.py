"""Multistability at 5000 m (docs/model.md section 5b): basin stability of whirl and
bit-bounce over an RPM × WOB grid, and the whirl-threshold map against the linear estimate.

- basin stability: every point of an `--n`×`--n` grid (rpm 20-80 × W_ob 30-90 kN, preset
  `mitigation`'s string, steady start) started `--samples` times with a random lateral
  velocity kick of up to `--kick` m/s, `--t1` s runs classified over the last half;
- whirl threshold: on an `--n-threshold`² grid of the same ranges, the smallest outward
  radial kick of the steady start that ends in whirl (bisection, `--iterations` halvings of
  [0, 0.2] m/s), with ω_n (c_w − e_o) beside it.

    python experiments/multistability.py                 # 16×16 × 32 samples, 200 s: a few minutes
    python experiments/multistability.py --quick         # a smoke test

Writes `multistability.json`, `basin_whirl.png`, `basin_bounce.png`, `whirl_threshold.png`
and the basin result (`basin.npz`) to `--out` (default `experiments/out/`).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import time

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402

import jaxdrill as jd  # noqa: E402
from jaxdrill import plots  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=16, help="basin grid points per axis (default 16)")
    ap.add_argument("--samples", type=int, default=32, help="kicked starts per point (default 32)")
    ap.add_argument("--kick", type=float, default=0.05, help="largest lateral velocity kick, m/s (default 0.05)")
    ap.add_argument("--t1", type=float, default=200.0, help="run length, s (default 200)")
    ap.add_argument("--n-threshold", type=int, default=8, help="threshold grid points per axis (default 8)")
    ap.add_argument("--iterations", type=int, default=6, help="bisection halvings (default 6)")
    ap.add_argument("--out", type=pathlib.Path, default=HERE / "out")
    ap.add_argument("--quick", action="store_true", help="3×3 × 4 samples, 40 s runs: a smoke test")
    args = ap.parse_args(argv)
    if args.quick:
        args.n, args.samples, args.t1, args.n_threshold, args.iterations = 3, 4, 40.0, 2, 3
    args.out.mkdir(parents=True, exist_ok=True)
    p = jd.presets["mitigation"].replace(start="steady")

    grid = {"rpm": np.linspace(20.0, 80.0, args.n), "wob": np.linspace(30e3, 90e3, args.n)}
    jd.basin_stability(p, {"rpm": grid["rpm"][:1], "wob": grid["wob"][:1]}, n=2, t1=args.t1, progress=False)  # warm-up
    t0 = time.perf_counter()
    basin = jd.basin_stability(p, grid, n=args.samples, perturbation=jd.Perturbation(lateral_velocity=args.kick),
                               seed=0, t1=args.t1, progress=False)
    basin_s = time.perf_counter() - t0
    basin.save(args.out / "basin.npz")
    for regime, name in (("whirl", "basin_whirl"), ("bit_bounce", "basin_bounce")):
        plots.basin_map(basin, regime).savefig(args.out / f"{name}.png", dpi=110)
    pw, pb = basin.probability("whirl"), basin.probability("bit_bounce")
    runs = args.n * args.n * args.samples
    engine = basin.sweep.meta["config"]["engine"]
    print(f"basin stability: {args.n}x{args.n} grid x {args.samples} kicked steady starts (lateral velocity up to "
          f"{args.kick:g} m/s) = {runs} runs of {args.t1:g} s in {basin_s:.1f} s ({runs / basin_s:.1f} runs/s, "
          f"engine {engine}, after a warm-up)")
    print(f"  P(whirl) {np.nanmin(pw):.2f}-{np.nanmax(pw):.2f} (mean {np.nanmean(pw):.2f}); "
          f"P(bit-bounce) {np.nanmin(pb):.2f}-{np.nanmax(pb):.2f} (mean {np.nanmean(pb):.2f})")

    tg = {"rpm": np.linspace(20.0, 80.0, args.n_threshold), "wob": np.linspace(30e3, 90e3, args.n_threshold)}
    t0 = time.perf_counter()
    th = jd.whirl_threshold(p, tg, v_max=0.2, iterations=args.iterations, t1=min(args.t1, 100.0))
    th_s = time.perf_counter() - t0
    plots.threshold_map(th).savefig(args.out / "whirl_threshold.png", dpi=110)
    est, lin = th.estimate, th.linear
    ratio = est / lin
    whirls = np.isfinite(th.hi)
    print(f"whirl threshold: {args.n_threshold}x{args.n_threshold} grid, {args.iterations} halvings of [0, 0.2] m/s "
          f"in {th_s:.1f} s; whirl reached at {int(whirls.sum())} of {whirls.size} points")
    print(f"  threshold {np.nanmin(est):.4f}-{np.nanmax(est):.4f} m/s (bracket width {0.2 / 2 ** args.iterations:.4f}); "
          f"linear estimate {np.nanmin(lin):.4f}-{np.nanmax(lin):.4f} m/s; ratio {np.nanmin(ratio):.2f}-{np.nanmax(ratio):.2f}")
    summary = {
        "basin": {"grid": {k: v.tolist() for k, v in grid.items()}, "samples": args.samples, "kick_m_s": args.kick,
                  "t1": args.t1, "wall_s": basin_s, "engine": engine, "p_whirl": pw.tolist(), "p_bounce": pb.tolist()},
        "threshold": {"grid": {k: v.tolist() for k, v in tg.items()}, "lo": th.lo.tolist(), "hi": th.hi.tolist(),
                      "linear": lin.tolist(), "wall_s": th_s},
    }
    (args.out / "multistability.json").write_text(json.dumps(summary, indent=1, default=float))
    print(f"wrote multistability.json and figures to {args.out}/")


if __name__ == "__main__":
    main()
