"""Probability maps under a stated uncertainty beside the nominal regime map (issue 24
item 5, first half): how much of the nominally safe rpm x W_ob region of the 5000 m string
stays safe when the friction, the rock and the contact are known only to within ranges.

The string: the DrillString defaults (Table 3) at l_dp = 5000 m, every run from the steady
start (the model is multistable: the maps are those of that start, not of every history).
Nominal map: `jd.sweep` at the defaults. Under uncertainty: `jd.basin_stability` with the
six uncertain fields of `experiments/uncertainty.py` (`UNCERTAINTY`, imported; the ranges and
where they come from are in that script's docstring: μ_e ~ U(0.30, 0.40), μ_d ~ U(0.25, 0.30),
s_o ~ lognormal(σ = 0.3, median 1 mm), k_c ~ U(1.5e7, 3.5e7) N/m, ε ~ U(30, 300),
τ ~ U(3, 30)), n scrambled-Sobol' samples (seed 0, the same samples in every cell), no kicks
(`perturbation=None`: the uncertain parameters alone). A cell is safe when none of
bit-bounce, stick-slip and whirl shows in t >= t_transient; `jd.safe_region` at level 0.9
counts the nominally safe cells whose P(normal) >= 0.9, and (stricter) those whose Wilson
95 % lower bound is >= 0.9.

    python experiments/uncertainty_maps.py               # 12 x 12 grid, n = 64, about 3 min on 2 cores
    python experiments/uncertainty_maps.py --size smoke  # 2 x 2, n = 2, t1 = 20 s

Writes `uncertainty_maps_<size>.json` and `.md` to `--out` (default `experiments/out/`) and,
at the default size, `docs/figures/uncertainty_maps.png`.
"""

from __future__ import annotations

import os
import pathlib
import time

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402

import jaxdrill as jd  # noqa: E402
from _sizes import size_args, write_results  # noqa: E402
from jaxdrill import plots  # noqa: E402
from uncertainty import UNCERTAINTY  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
SIZES = {
    "smoke": dict(n_rpm=2, n_wob=2, n=2, t1=20.0, tt=10.0),
    "default": dict(n_rpm=12, n_wob=12, n=64, t1=200.0, tt=100.0),
}
L_DP, START, SEED, LEVEL = 5000.0, "steady", 0, 0.9
RPM = (10.0, 80.0)  # rev/min
WOB = (20e3, 90e3)  # N
REGIMES = ("bit_bounce", "stick_slip", "whirl", "backward_whirl", "normal")


def _stats(a: np.ndarray, where: np.ndarray | None = None) -> dict:
    """min, mean, max of the finite values of `a` (inside `where`, if given)."""
    v = a[np.isfinite(a) & (True if where is None else where)]
    if v.size == 0:
        return dict(min=None, mean=None, max=None)
    return dict(min=float(v.min()), mean=float(v.mean()), max=float(v.max()))


def _measure(cfg: dict) -> tuple:
    """(nominal SweepResult, BasinResult, wall times in s) on the size's grid."""
    p = jd.DrillString(l_dp=L_DP, start=START)
    grid = {"rpm": np.linspace(*RPM, cfg["n_rpm"]), "wob": np.linspace(*WOB, cfg["n_wob"])}
    t0 = time.perf_counter()
    nominal = jd.sweep(p, grid, t1=cfg["t1"], t_transient=cfg["tt"], engine="native", progress=False)
    t_nominal = time.perf_counter() - t0
    basin = jd.basin_stability(p, grid, n=cfg["n"], perturbation=None, uncertainty=UNCERTAINTY, seed=SEED,
                               t1=cfg["t1"], t_transient=cfg["tt"], engine="native", progress=False)
    t_basin = time.perf_counter() - t0 - t_nominal
    return nominal, basin, dict(nominal_s=t_nominal, basin_s=t_basin, basin_runs=int(basin.sweep.record.result.size))


def _p_table(basin, region) -> list[str]:
    """P(normal) per cell as a markdown table (rows W_ob in kN, columns rpm); a * marks the
    nominally safe cells."""
    rpm, wob = basin.coords["rpm"], basin.coords["wob"]
    p = region.p_normal
    lines = ["| W_ob (kN) \\ rpm | " + " | ".join(f"{r:.0f}" for r in rpm) + " |",
             "|---" * (len(rpm) + 1) + "|"]
    for j in range(len(wob))[::-1]:
        cells = [f"{p[i, j]:.2f}{'*' if region.nominal_safe[i, j] else ''}" for i in range(len(rpm))]
        lines.append(f"| {wob[j] / 1e3:.1f} | " + " | ".join(cells) + " |")
    return lines


def _report(args, cfg, nominal, basin, region, times) -> tuple[dict, list[str]]:
    """The JSON document and the markdown lines."""
    prob = {r: basin.probability(r) for r in REGIMES}
    lo, hi = basin.interval("normal")
    doc = dict(size=args.size, l_dp=L_DP, start=START, seed=SEED, level=LEVEL, uncertainty=UNCERTAINTY.to_dict(),
               grid=dict(rpm=basin.coords["rpm"].tolist(), wob=basin.coords["wob"].tolist()), **cfg,
               times=times, region=region.to_dict(),
               nominal_failed=int(np.sum(nominal.failed)), basin_failed=int(np.sum(basin.sweep.failed)),
               p=_probability_stats(prob, region), mean_wilson_half_width_normal=float(np.nanmean(0.5 * (hi - lo))),
               p_normal=region.p_normal.tolist(), p_normal_lower=region.p_normal_lower.tolist(),
               nominal_safe=region.nominal_safe.tolist(), regime_code=nominal.regime_code.tolist())
    lines = [f"# Safe region under uncertainty, l_dp = {L_DP:.0f} m, {START} start ({args.size})", "",
             f"grid rpm {RPM[0]:.0f}-{RPM[1]:.0f} x W_ob {WOB[0] / 1e3:.0f}-{WOB[1] / 1e3:.0f} kN, "
             f"{cfg['n_rpm']} x {cfg['n_wob']} cells; n = {cfg['n']} samples (seed {SEED}, no kicks); "
             f"t1 = {cfg['t1']:g} s, window t >= {cfg['tt']:g} s; engine native",
             f"uncertainty: {UNCERTAINTY!r}", "",
             f"times: nominal map {times['nominal_s']:.1f} s, basin {times['basin_s']:.1f} s "
             f"({times['basin_runs']} runs, {times['basin_runs'] / times['basin_s']:.0f} runs/s); "
             f"failed runs: nominal {doc['nominal_failed']}, basin {doc['basin_failed']}", "",
             "```", nominal.summary(), "", basin.summary(), "", region.summary(), "```", ""]
    for r, s in doc["p"].items():
        lines.append(f"- P({r}): all cells {_fmt(s['all'])}; nominally safe cells {_fmt(s['nominal_safe'])}")
    lines += ["", "P(normal) per cell (* nominally safe):", ""] + _p_table(basin, region)
    return doc, lines


def _probability_stats(prob: dict, region) -> dict:
    return {r: dict(all=_stats(v), nominal_safe=_stats(v, region.nominal_safe)) for r, v in prob.items()}


def _fmt(s: dict) -> str:
    if s["mean"] is None:
        return "none"
    return f"min {s['min']:.2f}, mean {s['mean']:.3f}, max {s['max']:.2f}"


def main(argv=None):
    args, cfg = size_args(__doc__, SIZES, argv)
    nominal, basin, times = _measure(cfg)
    region = jd.safe_region(nominal, basin, level=LEVEL)
    doc, lines = _report(args, cfg, nominal, basin, region, times)
    if args.size == "default":
        plots.uncertainty_maps(nominal, basin, level=LEVEL).savefig(
            HERE.parent / "docs" / "figures" / "uncertainty_maps.png", dpi=130)
    write_results(args.out, f"uncertainty_maps_{args.size}", doc, lines)


if __name__ == "__main__":
    main()
