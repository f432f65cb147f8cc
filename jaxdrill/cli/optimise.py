"""`jaxdrill optimise`: an RPM/WOB schedule optimised by gradient descent through the
solver, validated on the exact model."""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

import jaxdrill as jd

from .. import plots
from ..optimise import ScheduleObjective, SearchSpace
from ..solve.settings import SMOOTH
from .common import (
    CLIError, add_mkdir_option, add_parameter_options, add_solver_options, checked_number, ensure_parent, jsonable,
    nonneg_float, output_path, parameters_from_args, positive_float, positive_int, preset_text, record_head, register,
    save_figure, solve_settings, stage_table,
)


def _parse_bounds(text: str, option: str) -> tuple[float, float]:
    lo, sep, hi = text.partition(":")
    try:
        lo_f, hi_f = float(lo), float(hi)
    except ValueError:
        raise CLIError(f"{option} expects LO:HI (numbers), got {text!r}") from None
    if not sep or not (math.isfinite(lo_f) and math.isfinite(hi_f) and lo_f < hi_f):
        raise CLIError(f"{option} expects LO:HI with LO < HI, got {text!r}")
    return lo_f, hi_f


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_parameter_options(parser, default_preset="mitigation")
    g = parser.add_argument_group("schedule")
    g.add_argument("--max-changes", type=positive_int("--max-changes"), default=3,
                   help="number of changes of the schedule, at most 3 (the field-manual rule; default 3)")
    g.add_argument("--stage", type=positive_float("--stage"), default=150.0,
                   help="length of each stage in s (default 150); t1 = (changes + 1) stage + changes ramp")
    g.add_argument("--ramp", type=positive_float("--ramp"), default=10.0, help="ramp duration in s (default 10)")
    g.add_argument("--rpm-bounds", default="10:80", metavar="LO:HI",
                   help="allowed rotary speeds, rev/min (default 10:80, the paper's range)")
    g.add_argument("--wob-max", type=positive_float("--wob-max"), default=88.96e3,
                   help="mechanical WOB limit in N (default 88.96e3)")
    g.add_argument("--initial", choices=("paper", "constant"), default="paper",
                   help="first guess: the paper's shape (down to 20 rpm, back up to 40) or the start held "
                   "constant (default paper)")
    o = parser.add_argument_group("optimiser")
    o.add_argument("--steps", type=checked_number(int, lambda v: v >= 0, ">= 0"), default=30,
                   help="Adam steps (default 30)")
    o.add_argument("--lr", type=positive_float("--lr"), default=0.3,
                   help="learning rate in units of 10 rev/min, 10 kN, 10 s (default 0.3)")
    o.add_argument("--horizon", type=positive_float("--horizon"), default=5.0,
                   help="differentiated seconds per segment (default 5; gradients blow up on longer ones)")
    o.add_argument("--t-transient", type=nonneg_float("--t-transient"), default=None,
                   help="seconds discarded at each segment's start; the rest is measured (default "
                   "min(100, horizon/2) = 2.5 for the default horizon)")
    o.add_argument("--segments", type=positive_int("--segments"), default=8,
                   help="segments per stage (default 8)")
    o.add_argument("--starts", type=positive_int("--starts"), default=4, help="starts batched with vmap (default 4)")
    o.add_argument("--seed", type=int, default=0, help="random seed of the perturbed starts (default 0)")
    add_solver_options(parser, default=SMOOTH, title="training solver (the differentiated smooth objective; the "
                       "validating replay uses the exact defaults)")
    out = parser.add_argument_group("output")
    out.add_argument("--out", metavar="SCHEDULE.json", default=None,
                     help="write the best schedule (readable by jd.Schedule.load and `simulate --schedule`)")
    out.add_argument("--plot", metavar="SCHEDULE.png", default=None,
                     help="the best schedule replayed on the exact model: schedule on top, responses below")
    add_mkdir_option(out)
    out.add_argument("--json", action="store_true", help="print one JSON object instead of the text summary")
    out.add_argument("--quiet", action="store_true", help="no per-step progress lines")


def _initial_schedule(p, args, rpm_bounds) -> "jd.Schedule":
    k = args.max_changes
    rpm0, wob0 = float(p.rpm), float(p.wob)
    if args.initial == "paper":
        rpm = ([rpm0, 20.0, 40.0] + [40.0] * k)[: k + 1]
    else:
        rpm = [rpm0] * (k + 1)
    t_switch = [args.stage * (i + 1) + args.ramp * i for i in range(k)]
    try:
        return jd.Schedule(rpm=rpm, wob=[wob0] * (k + 1), t_switch=t_switch, ramp=args.ramp,
                           rpm_bounds=rpm_bounds, wob_bounds=(0.0, args.wob_max))
    except ValueError as e:
        raise CLIError(f"first guess: {' '.join(str(e).split())} (start: --preset/--set rpm, wob; --rpm-bounds, "
                       "--wob-max, --ramp)") from None


def run(args: argparse.Namespace) -> int:
    if args.max_changes > 3:
        raise CLIError(f"--max-changes {args.max_changes}: at most 3 changes are allowed (the field-manual rule)")
    p, changes = parameters_from_args(args)
    rpm_bounds = _parse_bounds(args.rpm_bounds, "--rpm-bounds")
    plot_path = output_path(args.plot, "--plot", args.mkdir, figure=True) if args.plot else None
    out_path = output_path(args.out, "--out", args.mkdir) if args.out else None
    s0 = _initial_schedule(p, args, rpm_bounds)
    k = args.max_changes
    t1 = (k + 1) * args.stage + k * args.ramp
    start = time.perf_counter()
    try:
        res = jd.optimise_schedule(
            p, s0, t1=t1,
            objective=ScheduleObjective(horizon=args.horizon, t_transient=args.t_transient, segments=args.segments),
            search=SearchSpace(min_stage=min(20.0, 0.5 * args.stage)),
            descent=jd.Descent(steps=args.steps, lr=args.lr, n_starts=args.starts, seed=args.seed,
                               progress=not (args.quiet or args.json)),
            train=solve_settings(args, SMOOTH),
        )
    except ValueError as e:
        raise CLIError(" ".join(str(e).split())) from None
    best = res.best
    # The optimiser already replayed every start on the exact model: its best replay is
    # the table and the figure (no second solve).
    stages, traj = res.final.stages, res.trajectory
    wall = time.perf_counter() - start
    final = res.final
    record = {
        **record_head(args, changes),
        "t1": t1,
        "initial": s0.to_dict(),
        "best": best.to_dict(),
        "best_index": res.best_index,
        "objective": final.objective,
        "score": final.score,
        "terms": final.terms,
        "stages": [st.to_dict() for st in stages],
        "history": np.asarray(res.history).tolist(),
        "settings": res.settings,
        "wall_time_s": wall,
    }
    files = _write_outputs(args, p, best, traj, stages, record, out_path, plot_path)
    record["files"] = [str(f) for f in files]
    ok = all(st.regime.result == 0 for st in stages)
    if args.json:
        print(json.dumps(jsonable(record), indent=2, ensure_ascii=False))
    else:
        print(f"jaxdrill {jd.__version__}: optimise from preset {preset_text(args.preset, changes, ', changed ')}, "
              f"every run from the {p.start} start")
        print(f"  {k} changes, stages of {args.stage:g} s, ramps of {args.ramp:g} s, t1 = {t1:g} s; rpm in "
              f"{rpm_bounds[0]:g}..{rpm_bounds[1]:g}, W_ob <= {args.wob_max / 1e3:g} kN; wall time {wall:.1f} s")
        print(res.summary())
        print(f"best schedule (start {res.best_index}), replayed with exact contact:")
        print(stage_table(stages))
        for f in files:
            print(f"wrote {f}")
    return 0 if ok else 1


def _write_outputs(args, p, best, traj, stages, record, out_path, plot_path) -> list:
    """`--out` (the best schedule, with the run's record under "objective", readable by
    `jd.Schedule.load` and `simulate --schedule`) and `--plot` (its exact replay): the
    files written."""
    files = []
    if out_path is not None:
        doc = dict(best.to_dict(), kind="jaxdrill.Schedule", jaxdrill_version=jd.__version__,
                   objective=jsonable({k_: record[k_] for k_ in ("command", "preset", "changed", "t1", "objective",
                                                                "score", "terms", "stages", "settings")}))
        try:
            out_path.write_text(json.dumps(jsonable(doc), indent=2, ensure_ascii=False), encoding="utf-8")
        except OSError as e:
            raise CLIError(f"--out {out_path}: cannot write: {e.strerror or e}") from None
        files.append(out_path)
    if plot_path is not None:
        ensure_parent(plot_path, "--plot")
        fig = plots.plot_schedule(p, best, traj, stages=stages,
                                  title=f"Optimised schedule, preset {args.preset}, exact contact")
        save_figure(fig, plot_path, "--plot")
        files.append(plot_path)
    return files


register(
    "optimise",
    help="optimise an RPM/WOB schedule by gradient descent through the solver; validate on the exact model",
    add_arguments=add_arguments,
    run=run,
    description="Starting from the preset's operating point, optimise the levels and switch times of a "
    "schedule with at most --max-changes changes (Adam through the smooth-contact solver, several "
    "starts batched), replay the best one with exact contact and print each stage's critical "
    "vibrations. Exit code 1 if the replay failed.",
)
