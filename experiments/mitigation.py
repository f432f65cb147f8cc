"""Mitigation (paper section 4.3, Figs. 12-17): the paper's two hand-made strategies against
a schedule found by gradient descent through the solver, all validated on the exact model.

From two starts:

- (a) the paper's: preset `mitigation` (l_dp = 5000 m, 45 rpm, W_ob = 66.72 kN);
- (b) one that bounces under the current defaults: 40 rpm at 44.76 kN (checked below with
  `jd.simulate` + `jd.classify`: a 300 s run held there, classified over 200-300 s);

the script replays, with exact contact over the full horizon (three stages of `--stage` s
joined by `--ramp` s ramps):

- `hold`: the start held constant (reference);
- `paper_rpm`: the paper's first strategy shape, down to 20 rpm and back up to 40 at the
  start's W_ob (Fig. 12);
- `paper_rpm_wob`: the same with W_ob raised to 88.96 kN in the first ramp (Fig. 16);
- `optimised`: `jd.optimise_schedule` from the `paper_rpm` shape (the first level frozen at
  the start: that is where the driller is), rpm in 10-80 (the paper's range), W_ob at most
  88.96 kN, then replayed like the others.

It prints one comparison table (final stage, classified over its last half: off-rock
fraction, whirl, stick-slip, mean ROP of eq. 9, max W_ob over the run), checks the issue's
validation rule (the optimised schedule spends less time off the rock in its final stage
than each paper strategy wherever theirs is above zero, and never more; at a mean ROP not
below theirs; within 88.96 kN) and writes figures in the paper's style (schedule on top,
responses below), the optimised schedules (JSON, replayable with `jaxdrill simulate
--schedule`) and a JSON summary to `--out` (default `experiments/out/`).

    python experiments/mitigation.py            # about 4-5 minutes on 2 cores
    python experiments/mitigation.py --quick    # short stages and few steps: a smoke test
    python experiments/mitigation.py --start-state wall   # mitigation from backward whirl

`--start-state` is the state each run starts from (docs/model.md section 5; default
"steady"). With "wall" (the collars on the wall, whirling backward: the paper's section 5
story, since the steady start at 45 rpm, 66.72 kN drills normally) only start (a) is run,
the optimiser's whirl penalty is checked to be non-zero there (it must see the wall), and
the table says whether any schedule brings the collars off the wall (wall-contact % of the
final stage).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import time

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402

import jaxdrill as jd  # noqa: E402
from jaxdrill import plots  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
WOB_LIMIT = 88.96e3  # N
RPM_BOUNDS = (10.0, 80.0)  # rev/min, the paper's swept range (Figs. 10-11)
STARTS = {
    "a_paper_45rpm_66.72kN": (45.0, 66.72e3),
    "b_bouncing_40rpm_44.76kN": (40.0, 44.76e3),
}


def check_start(p, name, rpm, wob):
    """Held 300 s at the start, classified over 200-300 s (the issue's check of a start)."""
    q = p.replace(rpm=rpm, wob=wob)
    reg = jd.classify(jd.simulate(q, t1=300.0), q, t_transient=200.0)
    off = float(reg.metrics["off_rock_fraction"])
    print(f"  start {name}: held 300 s, off the rock {100 * off:.1f}% of 200-300 s "
          f"({'bounces' if off > 0 else 'stays on the rock'})")
    return off


def strategies(rpm0, wob0, stage, ramp):
    kw = dict(stage=stage, ramp=ramp)
    hold = jd.Schedule(rpm=[rpm0] * 3, wob=[wob0] * 3, t_switch=[stage, 2 * stage + ramp], ramp=ramp)
    return {
        "hold": hold,
        "paper_rpm": jd.optimise.paper_strategy_rpm(rpm0=rpm0, wob0=wob0, **kw),
        "paper_rpm_wob": jd.optimise.paper_strategy_rpm_wob(rpm0=rpm0, wob0=wob0, wob_high=WOB_LIMIT, **kw),
    }


def row(start, name, s, final, wall=None):
    f = {k: float(v) for k, v in final.regime.metrics.items()}  # the final `Stage`'s measures
    return {
        "start": start, "strategy": name,
        "rpm": [round(float(v), 2) for v in np.asarray(s.rpm)],
        "wob_kN": [round(float(v) / 1e3, 2) for v in np.asarray(s.wob)],
        "t_switch": [round(float(v), 1) for v in np.asarray(s.t_switch)],
        "off_rock_pct": 100 * f["off_rock_fraction"],
        "wall_pct": 100 * f["wall_contact_fraction"],
        "whirl_ratio": f["whirl_ratio"],
        "stuck_pct": 100 * f["stuck_fraction"],
        "severity": f["stick_slip_severity"],
        "rop_m_h": 3600 * f["mean_rop"],
        "rop_on_rock_m_h": 3600 * f["mean_rop_on_rock"],
        "max_wob_kN": final.max_wob / 1e3,
        "result": int(final.regime.result),
        "optimise_wall_s": wall,
    }


def table(rows):
    head = ["start", "strategy", "rpm levels", "W_ob levels (kN)", "off-rock %", "whirl: wall % / ratio",
            "stuck % / severity", "ROP m/h (on rock)", "max W_ob kN"]
    cells = [[r["start"].split("_")[0], r["strategy"], "/".join(f"{v:g}" for v in r["rpm"]),
              "/".join(f"{v:g}" for v in r["wob_kN"]), f"{r['off_rock_pct']:.1f}",
              f"{r['wall_pct']:.1f} / {r['whirl_ratio']:+.2f}", f"{r['stuck_pct']:.1f} / {r['severity']:.3f}",
              f"{r['rop_m_h']:.2f} ({r['rop_on_rock_m_h']:.2f})", f"{r['max_wob_kN']:.2f}"] for r in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(head)]
    line = lambda cs: "| " + " | ".join(c.ljust(w) for c, w in zip(cs, widths)) + " |"  # noqa: E731
    return "\n".join([line(head), "|" + "|".join("-" * (w + 2) for w in widths) + "|"] + [line(c) for c in cells])


def validate(rows):
    """The issue's rule, per start: optimised vs each paper strategy (final stage)."""
    out = []
    for start in {r["start"] for r in rows}:
        by = {r["strategy"]: r for r in rows if r["start"] == start}
        o = by["optimised"]
        for name in ("paper_rpm", "paper_rpm_wob"):
            t = by[name]
            off_ok = o["off_rock_pct"] < t["off_rock_pct"] if t["off_rock_pct"] > 0 else o["off_rock_pct"] == 0
            rop_ok = o["rop_m_h"] >= t["rop_m_h"] - 1e-9
            wob_ok = o["max_wob_kN"] <= WOB_LIMIT / 1e3 + 1e-9
            out.append((start, name, off_ok, rop_ok, wob_ok))
    return sorted(out)


def _finite(v):
    """JSON-safe: non-finite floats (MSE = inf when ROP = 0) become null."""
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stage", type=float, default=150.0, help="stage length in s (default 150)")
    ap.add_argument("--ramp", type=float, default=10.0, help="ramp duration in s (default 10)")
    ap.add_argument("--steps", type=int, default=30, help="optimiser steps (default 30)")
    ap.add_argument("--starts", type=int, default=4, help="optimiser starts batched with vmap (default 4)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(HERE / "out"), help="output folder (default experiments/out/)")
    ap.add_argument("--quick", action="store_true", help="stages of 40 s, 4 steps, 2 starts: a smoke test")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--start-state", choices=jd.model.START_STATES, default="steady",
                    help="start state of every run (docs/model.md section 5; default steady)")
    args = ap.parse_args(argv)
    if args.quick:
        args.stage, args.steps, args.starts = 40.0, 4, 2
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    p = jd.presets["mitigation"].replace(start=args.start_state)
    points = STARTS if args.start_state == "steady" else dict(list(STARTS.items())[:1])
    t1 = 3 * args.stage + 2 * args.ramp
    tag = ("_quick" if args.quick else "") + ("" if args.start_state == "steady" else f"_{args.start_state}")
    print(f"jaxdrill {jd.__version__}: mitigation strategies, l_dp = {float(p.l_dp):g} m, three stages of "
          f"{args.stage:g} s with {args.ramp:g} s ramps (t1 = {t1:g} s), exact contact; each stage classified over "
          f"its last half; every run from the {args.start_state} start")
    t_all = time.perf_counter()
    for name, (rpm, wob) in points.items():
        check_start(p, name, rpm, wob)

    rows, summary = [], {"t1": t1, "stage": args.stage, "ramp": args.ramp, "starts": {}}
    for start, (rpm0, wob0) in points.items():
        print(f"\nstart {start}")
        entries = {}
        for name, s in strategies(rpm0, wob0, args.stage, args.ramp).items():
            stages, tr = jd.replay_strategy(p, s, t1=t1, return_trajectory=True)
            entries[name] = (s, stages, tr, None)
        s0 = jd.optimise.paper_strategy_rpm(rpm0=rpm0, wob0=wob0, stage=args.stage, ramp=args.ramp, rpm_bounds=RPM_BOUNDS,
                                   wob_bounds=(0.0, WOB_LIMIT))
        # The optimiser must see the wall: its smooth whirl term at the starting schedule.
        _, aux = jd.optimise.schedule_objective(jd.optimise.schedule_params(s0), p, s0, t1=t1, horizon=5.0,
                                                t_transient=2.5, segments=8)
        summary.setdefault("whirl_term_at_start", {})[start] = float(aux["whirl"])
        print(f"  smooth whirl term of the objective at the starting schedule: {float(aux['whirl']):.4g} "
              f"({'non-zero: the optimiser sees the wall' if float(aux['whirl']) > 0 else 'zero'})")
        t0 = time.perf_counter()
        res = jd.optimise_schedule(p, s0, t1=t1, descent=jd.Descent(steps=args.steps, n_starts=args.starts,
                                                                     seed=args.seed))
        wall = time.perf_counter() - t0
        print(res.summary())
        print(f"  optimisation wall time {wall:.1f} s ({res.wall_time['optimise']:.1f} s of Adam steps incl. "
              f"compilation, {res.wall_time['evaluate']:.1f} s evaluating the starts on the exact model)")
        # the optimiser's own exact-model replay of the best schedule (no second solve)
        stages, tr = res.final.stages, res.trajectory
        entries["optimised"] = (res.best, stages, tr, wall)
        (out / f"mitigation_{start}_optimised{tag}.json").write_text(
            json.dumps(dict(res.best.to_dict(), kind="jaxdrill.Schedule", jaxdrill_version=jd.__version__,
                            objective={"preset": "mitigation", "changed": {}, "t1": t1,
                                       "objective": res.final.objective, "score": res.final.score}), indent=2))
        for name, (s, stages, tr, w) in entries.items():
            rows.append(row(start, name, s, stages[-1], w))
            if not args.no_figures:
                fig = plots.plot_schedule(p, s, tr, stages=stages, title=f"start {start}: {name}")
                fig.savefig(out / f"mitigation_{start}_{name}{tag}.png", dpi=120)
        summary["starts"][start] = {
            "history": np.asarray(res.history).tolist(), "best_index": res.best_index,
            "optimise_wall_s": wall, "stages": {n: [st.to_dict() for st in e[1]] for n, e in entries.items()},
        }

    print("\nFinal stage of each strategy (exact contact, last half of the stage):\n")
    print(table(rows))
    checks = validate(rows)
    print("\nvalidation (optimised vs paper, final stage): off-rock less where theirs > 0 and never more; "
          "ROP not below; W_ob within 88.96 kN")
    for start, name, off_ok, rop_ok, wob_ok in checks:
        print(f"  {start} vs {name}: off-rock {'ok' if off_ok else 'FAIL'}, ROP {'ok' if rop_ok else 'FAIL'}, "
              f"W_ob {'ok' if wob_ok else 'FAIL'}")
    summary["rows"] = rows
    summary["validation"] = [dict(start=a, strategy=b, off_rock=c, rop=d, wob=e) for a, b, c, d, e in checks]
    summary["wall_time_s"] = time.perf_counter() - t_all
    summary["start_state"] = args.start_state
    off_wall = [r["strategy"] for r in rows if r["wall_pct"] < 1.0]
    print(f"\nfinal stages with the collars off the wall (< 1 % wall contact): {off_wall or 'none'}")
    summary["off_the_wall"] = off_wall
    (out / f"mitigation_summary{tag}.json").write_text(json.dumps(_finite(summary), indent=2, default=str))
    (out / f"mitigation_table{tag}.md").write_text(table(rows) + "\n")
    print(f"\nwrote figures, schedules and mitigation_summary{tag}.json to {out}/ "
          f"({summary['wall_time_s']:.0f} s in all)")
    return 0 if all(all(c[2:]) for c in checks) else 1


if __name__ == "__main__":
    raise SystemExit(main())
