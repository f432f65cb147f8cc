"""The penalty wall (docs/model.md section 2, "A penalty wall"): how the regimes change as the
wall's own stiffness `k_w` rises from the paper's k_c = 2.5e7 N/m to where the collars stay
within 10 % of the clearance.

1. The README's regime maps at 5000 m (rpm 10-80 x W_ob 10-100 kN, 200 s, window 100-200 s):
   `bounce_whirl` from its own wall start (the first sweep of the README) and from the steady
   start, with `k_w` as a third grid axis; per k_w: the deepest wall penetration, the points
   past 10 %, the regime shares and how many points change regime against k_w = k_c.
2. The multistability points of docs/model.md section 5b (5000 m, 40 rpm, 44.76 kN, from the
   steady, wall and rest starts): off-rock and wall-contact fractions, the whirl ratio and
   the penetration, per k_w.

    python experiments/wall_stiffness.py                 # default size (a few minutes on 2 cores)
    python experiments/wall_stiffness.py --size smoke

Writes `wall_stiffness_<size>.json` and `.md` to `--out` (default `experiments/out/`) and, at
the default size, `docs/data/wall_stiffness.json`.
"""

from __future__ import annotations

import datetime
import json
import os
import pathlib
import platform
import sys
import time

import numpy as np

import jaxdrill as jd
from _sizes import size_args, write_results

HERE = pathlib.Path(__file__).resolve().parent
SIZES = {
    "smoke": dict(n=3, t1=20.0, tt=10.0, k_w=(2.5e7, 1e9)),
    "default": dict(n=16, t1=200.0, tt=100.0, k_w=(2.5e7, 1e8, 1e9, 1e10)),
}
LIMIT = 0.1  # of the clearance: jaxdrill.analysis.WALL_PENETRATION_LIMIT


def map_rows(res, k_w) -> list[dict]:
    rows = []
    code = res.regime_code
    for j, k in enumerate(k_w):
        sel = (slice(None), slice(None), j)
        frac = np.asarray(res.metrics["wall_penetration_fraction"])[sel]
        f = {name: np.asarray(v)[sel] for name, v in res.flags.items()}
        rows.append(dict(k_w=float(k), max_penetration=float(np.nanmax(frac)),
                         points_over_limit=int(np.sum(np.nan_to_num(frac) > LIMIT)),
                         bounce=float(np.mean(f["bit_bounce"])), whirl=float(np.mean(f["whirl"])),
                         backward_whirl=float(np.mean(f["backward_whirl"])), stick_slip=float(np.mean(f["stick_slip"])),
                         normal=float(np.mean(code[sel] == 0)),
                         changed_vs_k_c=float(np.mean(code[sel] != code[:, :, 0])),
                         mean_whirl_ratio=float(np.nanmean(np.where(f["whirl"], np.asarray(
                             res.metrics["whirl_ratio"])[sel], np.nan))) if np.any(f["whirl"]) else float("nan"),
                         failed=int(np.sum(np.asarray(res.failed)[sel]))))
    return rows


def points(cfg) -> dict:
    p = jd.presets["bounce_whirl"].replace(rpm=40.0)
    out = {}
    for start in ("steady", "wall", "rest"):
        res = jd.sweep(p, {"k_w": np.asarray(cfg["k_w"])}, t1=cfg["t1"], t_transient=cfg["tt"], start=start,
                       progress=False)
        m = res.metrics
        out[start] = [dict(k_w=float(k), off_rock=float(m["off_rock_fraction"][j]),
                           wall_contact=float(m["wall_contact_fraction"][j]), whirl_ratio=float(m["whirl_ratio"][j]),
                           penetration=float(m["wall_penetration_fraction"][j]),
                           backward_whirl=bool(res.flags["backward_whirl"][j])) for j, k in enumerate(cfg["k_w"])]
    return out


def report(doc) -> list[str]:
    lines = [f"# The penalty wall ({doc['size']})", ""]
    for name, rows in doc["maps"].items():
        lines += [f"## {name}", "", "| k_w (N/m) | deepest (of c_w) | points > 10 % | bounce | whirl | backward | "
                  "normal | changed vs k_c |", "|---|---|---|---|---|---|---|---|"]
        for r in rows:
            lines.append(f"| {r['k_w']:.3g} | {100 * r['max_penetration']:.1f} % | {r['points_over_limit']} | "
                         f"{r['bounce']:.2f} | {r['whirl']:.2f} | {r['backward_whirl']:.2f} | {r['normal']:.2f} | "
                         f"{100 * r['changed_vs_k_c']:.1f} % |")
        lines.append("")
    lines += ["## 5000 m, 40 rpm, 44.76 kN", "", "| start | k_w (N/m) | off rock | wall contact | θ̇/Ω on the wall | "
              "deepest (of c_w) |", "|---|---|---|---|---|---|"]
    for start, rows in doc["points"].items():
        for r in rows:
            lines.append(f"| {start} | {r['k_w']:.3g} | {r['off_rock']:.2f} | {r['wall_contact']:.2f} | "
                         f"{r['whirl_ratio']:.2f} | {100 * r['penetration']:.1f} % |")
    return lines


def main(argv=None):
    args, cfg = size_args(__doc__, SIZES, argv)
    t0 = time.perf_counter()
    grid = {"rpm": np.linspace(10.0, 80.0, cfg["n"]), "wob": np.linspace(10e3, 100e3, cfg["n"]),
            "k_w": np.asarray(cfg["k_w"])}
    maps = {}
    for start in ("wall", "steady"):  # bounce_whirl's own start (the README's first sweep), then steady
        res = jd.sweep(jd.presets["bounce_whirl"], grid, t1=cfg["t1"], t_transient=cfg["tt"], start=start,
                       progress=False)
        maps[f"bounce_whirl map, {start} start"] = map_rows(res, cfg["k_w"])
        print(f"  {start}: {time.perf_counter() - t0:.0f} s", flush=True)
    doc = dict(size=args.size, grid={k: v.tolist() for k, v in grid.items()}, t1=cfg["t1"], t_transient=cfg["tt"],
               maps=maps, points=points(cfg), limit=LIMIT, command=" ".join([sys.executable, *sys.argv]),
               date=datetime.date.today().isoformat(), machine=dict(platform=platform.platform(), cpus=os.cpu_count()),
               jaxdrill_version=jd.__version__, wall_s=time.perf_counter() - t0)
    write_results(args.out, f"wall_stiffness_{args.size}", doc, report(doc))
    if args.size == "default":
        data = HERE.parent / "docs" / "data"
        data.mkdir(parents=True, exist_ok=True)
        (data / "wall_stiffness.json").write_text(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
