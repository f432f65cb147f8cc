"""Which uncertainty matters (issue 24 item 3, first measurement): Sobol' indices of the
off-rock fraction (bit-bounce) and of the stick-slip severity at two operating points of the
5000 m string, with respect to six uncertain fields.

Uncertainty assumed (model units; where each range comes from: docs/uncertainty.md):
μ_e ~ U(0.30, 0.40) and μ_d ~ U(0.25, 0.30) (the defaults 0.35 and 0.30, so μ_d ≤ μ_e
always); s_o ~ lognormal(σ = 0.3, median 1 mm); k_c ~ U(1.5e7, 3.5e7) N/m (the paper's
2.5e7 ± 40 %); ε ~ U(30, 300), τ ~ U(3, 30) (the paper gives none; around the defaults 100
and 10, inside the calibration's search, docs/results.md).

    python experiments/uncertainty.py               # n = 512 (4096 runs per index set), about 2 min
    python experiments/uncertainty.py --size smoke

Writes `uncertainty_<size>.json` and `.md` to `--out` (default `experiments/out/`) and, at the
default size, `docs/figures/sobol_<point>.png`.
"""

from __future__ import annotations

import os
import pathlib
import time

os.environ.setdefault("MPLBACKEND", "Agg")

from scipy import stats  # noqa: E402

import jaxdrill as jd  # noqa: E402
from _sizes import size_args, write_results  # noqa: E402
from jaxdrill import plots  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
SIZES = {"smoke": dict(n=4, t1=20.0, tt=10.0), "default": dict(n=512, t1=200.0, tt=100.0)}
POINTS = {  # name: (DrillString changes, start)
    "bounce_40rpm": (dict(l_dp=5000.0, rpm=40.0, wob=44.763e3), "steady"),
    "stickslip_20rpm": (dict(l_dp=5000.0, rpm=20.0, wob=44.763e3), "rest"),
}
UNCERTAINTY = jd.Uncertainty(mu_e=stats.uniform(0.30, 0.10), mu_d=stats.uniform(0.25, 0.05),
                             s_o=stats.lognorm(0.3, scale=1e-3), k_c=stats.uniform(1.5e7, 2.0e7),
                             eps=stats.uniform(30.0, 270.0), tau=stats.uniform(3.0, 27.0))
OUTPUTS = ("off_rock_fraction", "stick_slip_severity")


def main(argv=None):
    args, cfg = size_args(__doc__, SIZES, argv)
    doc, lines = {"size": args.size, "uncertainty": UNCERTAINTY.to_dict(), "points": {}}, []
    for name, (changes, start) in POINTS.items():
        p = jd.DrillString(**changes, start=start)
        for output in OUTPUTS:
            t0 = time.perf_counter()
            s = jd.sobol_indices(p, UNCERTAINTY, output=output, n=cfg["n"], t1=cfg["t1"], t_transient=cfg["tt"],
                                 engine="native")
            wall = time.perf_counter() - t0
            doc["points"].setdefault(name, {})[output] = dict(
                names=list(s.names), first=s.first[0].tolist(), total=s.total[0].tolist(),
                total_ci=[s.total_ci[0][0].tolist(), s.total_ci[1][0].tolist()], ranking=s.ranking(),
                runs=s.n_evaluations, time_s=wall)
            lines += [f"## {name} ({start} start), {output}: {s.n_evaluations} runs, {wall:.0f} s", "", s.summary(), ""]
            print(lines[-4], flush=True)
            if args.size == "default" and output == "off_rock_fraction":
                plots.sobol_bars(s, title=f"Sobol' indices of the off-rock fraction, {name} ({start} start)").savefig(
                    HERE.parent / "docs" / "figures" / f"sobol_{name}.png", dpi=130)
    write_results(args.out, f"uncertainty_{args.size}", doc, lines)


if __name__ == "__main__":
    main()
