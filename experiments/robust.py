"""Robust designs (issue 24 item 4): a schedule and the top drive's gains optimised at the
nominal parameters and under uncertainty, both validated side by side on held-out samples
with exact contact.

Uncertainty: that of `experiments/uncertainty.py` (μ_e, μ_d, s_o, k_c, ε, τ; ranges and
their sources in docs/uncertainty.md). Training samples: seed 0; held-out samples: seed 1 (an
independent scrambled Sobol' sequence), common to every design.

1. Schedule at 5000 m from the steady start at 40 rpm, 44.76 kN (which bounces): one change
   (the first level frozen: where the driller is), final level and switch time free, in two
   cases: "open" (rpm 10-80, W_ob at most 88.96 kN, the paper's ranges) and "capped" (rpm
   at most 50, W_ob at most 70 kN: a rig whose limits keep the optimum near the bouncing
   band) from 40 rpm, and "slow" (one constant level chosen freely from 20 rpm, 44.76 kN,
   rpm at most 28: just below the bouncing band, whose edge the uncertainty moves; the bounce
   weighted 3 instead of 1, since with the default weights the ROP gained at 28 rpm outweighs
   59 % of the time off the rock), and "margin" (one constant level from 55 rpm, 51.8 kN, a
   nominally safe point that bounces in a third of the samples; the drilling term weighted
   0.1 instead of 0.5, so that the dysfunction decides);
   `jd.optimise_schedule` nominal and with `robust=jd.Robust(u, n=...)`;
   `jd.validate_schedules` on the held-out samples: the final stage's off-rock fraction and
   stick-slip severity (nominal, median, 90th percentile, worst).
2. Top drive at 5000 m from rest: `jd.tune_top_drive` nominal and robust on training points;
   `validate_top_drives` on held-out points × held-out samples, with soft_speed beside them.

    python experiments/robust.py               # about 15 minutes on 2 cores (n = 16 training samples)
    python experiments/robust.py --size n4     # n = 4 training samples, the open case and the top drive
    python experiments/robust.py --size capped # the default's capped case alone, about 4 minutes
    python experiments/robust.py --size slow   # the default's slow case alone (one constant level)
    python experiments/robust.py --size margin # the default's margin case alone
    python experiments/robust.py --size smoke

Writes `robust_<size>.json` and `.md` to `--out` (default `experiments/out/`).
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402

import jaxdrill as jd  # noqa: E402
from _sizes import size_args, write_results  # noqa: E402
from jaxdrill.analysis import ObjectiveWeights  # noqa: E402
from jaxdrill.optimise import quantile_table  # noqa: E402
from jaxdrill.optimise.top_drive import validate_top_drives  # noqa: E402
from uncertainty import UNCERTAINTY  # noqa: E402

SIZES = {
    "smoke": dict(t_switch=10.0, t1=30.0, steps=1, starts=1, n=2, held=3, segments=1, cases=("capped",),
                  td_train={"rpm": [20.0]}, td_held={"rpm": [30.0]}, td_steps=1, td_horizon=3.0, td_warmup=3.0,
                  td_t1=20.0, td_tt=10.0),
    "default": dict(t_switch=100.0, t1=250.0, steps=20, starts=2, n=16, held=64, segments=4,
                    td_train={"rpm": [20.0, 40.0], "wob": [40e3, 60e3]},
                    td_held={"rpm": [25.0, 35.0, 50.0], "wob": [35e3, 50e3, 70e3]}, td_steps=20, td_horizon=20.0,
                    td_warmup=40.0, td_t1=300.0, td_tt=100.0),
}
SIZES["n4"] = dict(SIZES["default"], n=4, cases=("open",))
SIZES["capped"] = dict(SIZES["default"], cases=("capped",), top_drive=False)  # the default's capped case alone
SIZES["slow"] = dict(SIZES["default"], cases=("slow",), top_drive=False)  # the default's slow case alone
SIZES["margin"] = dict(SIZES["default"], cases=("margin",), top_drive=False)  # the default's margin case alone
# schedule cases: bounds (rev/min, N) and the start level (rpm, W_ob); "change": one change
# after the frozen start level, else one constant level chosen freely
CASES = {"open": dict(rpm_bounds=(10.0, 80.0), wob_bounds=(0.0, 88.96e3), start=(40.0, 44.763e3), change=True),
         "capped": dict(rpm_bounds=(10.0, 50.0), wob_bounds=(0.0, 70e3), start=(40.0, 44.763e3), change=True),
         "slow": dict(rpm_bounds=(10.0, 28.0), wob_bounds=(0.0, 88.96e3), start=(20.0, 44.763e3), change=False,
                      weights=ObjectiveWeights(bounce=3.0)),  # staying on the rock weighs 3x (default 1)
         "margin": dict(rpm_bounds=(10.0, 80.0), wob_bounds=(0.0, 88.96e3), start=(55.0, 51.8e3), change=False,
                        weights=ObjectiveWeights(rop=0.1))}  # little drilling reward: the dysfunction decides
KEYS = ("off_rock_fraction", "stick_slip_severity")


def _rows(table: dict, title: str) -> list[str]:
    lines = [f"### {title}", "", "| design | measure | nominal | mean | median | 90th pct | worst | failed |",
             "|---|---|---|---|---|---|---|---|"]
    for name, entry in table.items():
        for k in KEYS:
            e = entry.get(k, {})
            if not e:
                continue
            nom = f"{e['nominal']:.3f}" if "nominal" in e else "-"
            lines.append(f"| {name} | {k} | {nom} | {e['mean']:.3f} | {e['median']:.3f} | {e['p90']:.3f} | "
                         f"{e['max']:.3f} | {entry['failed']} |")
    return lines + [""]


def schedules(cfg, case: str) -> tuple[dict, list[str]]:
    c = CASES[case]
    (rpm0, wob0), bounds = c["start"], dict(rpm_bounds=c["rpm_bounds"], wob_bounds=c["wob_bounds"])
    p = jd.presets["mitigation"].replace(rpm=rpm0, wob=wob0)
    if c["change"]:
        s0 = jd.Schedule(rpm=[rpm0] * 2, wob=[wob0] * 2, t_switch=[cfg["t_switch"]], ramp=10.0, **bounds)
    else:
        s0 = jd.Schedule(rpm=[rpm0], wob=[wob0], t_switch=[], **bounds)
    kw = dict(t1=cfg["t1"], descent=jd.Descent(steps=cfg["steps"], n_starts=cfg["starts"], seed=0),
              objective=jd.optimise.ScheduleObjective(segments=cfg["segments"],
                                                      weights=c.get("weights", ObjectiveWeights())),
              search=jd.optimise.SearchSpace(min_stage=min(20.0, cfg["t_switch"]),
                                             freeze=("rpm[0]", "wob[0]") if c["change"] else ()))
    designs, doc = {"start": s0}, {}
    for name, robust in (("nominal", None), ("robust", jd.Robust(UNCERTAINTY, n=cfg["n"], seed=0))):
        t0 = time.perf_counter()
        res = jd.optimise_schedule(p, s0, robust=robust, **kw)
        wall = time.perf_counter() - t0
        print(res.summary(), flush=True)
        designs[name] = res.best
        doc[name] = dict(schedule=res.best.to_dict(), wall_s=wall, wall=res.wall_time,
                         robust_scores=None if robust is None else res.scores.tolist())
    t0 = time.perf_counter()
    val = jd.validate_schedules(p, designs, UNCERTAINTY, t1=cfg["t1"], n=cfg["held"], seed=1)
    doc["validation_s"] = time.perf_counter() - t0
    doc["table"] = quantile_table(val, KEYS)
    doc["samples"] = {n: {k: v["samples"][k].tolist() for k in KEYS} for n, v in val.items()}
    what = "one change after" if c["change"] else "one constant level, starting at"
    lines = _rows(doc["table"], f"Schedule ({case}: rpm {c['rpm_bounds'][0]:g}-{c['rpm_bounds'][1]:g}, W_ob <= "
                                f"{c['wob_bounds'][1] / 1e3:g} kN), 5000 m, {what} {rpm0:g} rpm / "
                                f"{wob0 / 1e3:.2f} kN, steady start: "
                                f"final stage on {cfg['held']} held-out samples, n = {cfg['n']} training samples "
                                f"({doc['validation_s']:.0f} s)")
    for name in ("nominal", "robust"):
        s = designs[name]
        lines.append(f"- {name}: rpm {np.round(np.asarray(s.rpm), 1).tolist()}, W_ob kN "
                     f"{np.round(np.asarray(s.wob) / 1e3, 1).tolist()}, t_switch {np.round(np.asarray(s.t_switch), 1).tolist()} s; "
                     f"optimised in {doc[name]['wall_s']:.0f} s")
    return doc, lines + [""]


def top_drives(cfg) -> tuple[dict, list[str]]:
    p = jd.DrillString(l_dp=5000.0, start="rest")
    kw = dict(start="rest", descent=jd.Descent(steps=cfg["td_steps"], lr=0.2, n_starts=cfg["starts"], clip_norm=None),
              objective=jd.optimise.TopDriveObjective(horizon=cfg["td_horizon"], warmup=cfg["td_warmup"]),
              validation=jd.Validation(t1=cfg["td_t1"], t_transient=cfg["td_tt"]))
    tuned, doc = {}, {}
    for name, robust in (("nominal", None), ("robust", jd.Robust(UNCERTAINTY, n=cfg["n"], seed=0))):
        res = jd.tune_top_drive(p, cfg["td_train"], robust=robust, **kw)
        print(res.summary(), flush=True)
        tuned[name] = res.top_drive
        doc[name] = dict(k_p=float(res.top_drive.k_p), k_i=float(res.top_drive.k_i), time_s=res.time_s,
                         scores=res.scores.tolist())
    drives = {"nominal": tuned["nominal"], "robust": tuned["robust"], "soft_speed": jd.TopDrive.soft_speed(p)}
    n_held = max(cfg["held"] // 4, 2)
    t0 = time.perf_counter()
    val = validate_top_drives(p, cfg["td_held"], drives, t1=cfg["td_t1"], t_transient=cfg["td_tt"],
                              uncertainty=UNCERTAINTY, n=n_held, seed=1)
    doc["validation_s"] = time.perf_counter() - t0
    doc["table"] = quantile_table(val, KEYS)
    n_pts = int(np.prod([len(v) for v in cfg["td_held"].values()]))
    lines = _rows(doc["table"], f"Top drive, 5000 m from rest: {n_pts} held-out points x {n_held} held-out samples "
                                f"({doc['validation_s']:.0f} s)")
    for name in ("nominal", "robust"):
        lines.append(f"- {name}: k_p {doc[name]['k_p']:.4g} N m s/rad, k_i {doc[name]['k_i']:.4g} N m/rad "
                     f"(descent {doc[name]['time_s']:.0f} s)")
    return doc, lines + [""]


def main(argv=None):
    args, cfg = size_args(__doc__, SIZES, argv)
    t0 = time.perf_counter()
    doc = {"size": args.size, "uncertainty": UNCERTAINTY.to_dict()}
    doc["schedule"], lines = {}, []
    for case in cfg.get("cases", CASES):
        doc["schedule"][case], more = schedules(cfg, case)
        lines += more
    doc["top_drive"], more = top_drives(cfg) if cfg.get("top_drive", True) else ({}, [])
    doc["wall_s"] = time.perf_counter() - t0
    lines = [f"# Robust designs ({args.size}), {doc['wall_s']:.0f} s", ""] + lines + more
    write_results(args.out, f"robust_{args.size}", doc, lines)


if __name__ == "__main__":
    main()
