"""`jaxdrill simulate`: one operating point (or a saved schedule), its critical vibrations,
optional figures and saved arrays."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import jaxdrill as jd

from .. import plots
from .common import (
    DEFAULT_T1, PROG, CLIError, add_mkdir_option, add_parameter_options, add_solver_options, add_start_option,
    figure_title, flags, jsonable, nonneg_float, number_list, output_path, parameters_from_args, positive_float,
    preset_text, register,
    record_head, run_title, save_figure, settings_text, solve_settings, stage_table, transient, write_figures,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_parameter_options(parser)
    parser.add_argument("--t1", type=positive_float("--t1"), default=None,
                        help=f"simulated time in s (default {DEFAULT_T1:g}; with --schedule, the t1 saved in "
                        "the file, else the last ramp's end + 150 s)")
    parser.add_argument("--t-transient", type=nonneg_float("--t-transient"), default=None,
                        help="transient excluded from the classification, s (default min(100, t1/2); with "
                        "--schedule, the final stage's: min(100 s, half the stage) after its start)")
    parser.add_argument("--schedule", metavar="SCHEDULE.json", default=None,
                        help="replay a saved schedule (jd.Schedule.save, `jaxdrill optimise --out`) in place of "
                        "constant rpm/wob; also prints each stage's critical vibrations. Without --preset/--set, "
                        "the preset and changes saved by `jaxdrill optimise` are used")
    add_start_option(parser)
    add_solver_options(parser)
    out = parser.add_argument_group("output")
    out.add_argument("--plot", metavar="OUT.png", default=None,
                     help="write the phase portraits to OUT.png and the time histories to OUT_time.png")
    out.add_argument("--spectra", action="store_true",
                     help="with --plot, also write the amplitude spectra of z and the bit speed, with the "
                     "natural frequencies marked, to OUT_spectra.png")
    out.add_argument("--save", metavar="RUN.npz", default=None,
                     help="write the trajectory arrays and JSON metadata (key 'metadata') to an .npz "
                     "(read it with jd.Trajectory.load)")
    add_mkdir_option(out)
    out.add_argument("--json", action="store_true", help="print one JSON object instead of the text summary")


def _sibling_path(phase_path: Path, kind: str) -> Path:
    """`out.png` -> `out_<kind>.png` (`out_time.png`, `out_spectra.png`)."""
    return phase_path.with_name(f"{phase_path.stem}_{kind}{phase_path.suffix}")


def _write_spectra(traj, p, t_transient, path: Path, title: str) -> list[Path]:
    """The spectra figure (`plots.spectra`) to `path`; a warning and no file where the run
    gives no spectrum (a failed solve, too short a window)."""
    try:
        fig = plots.spectra(traj, p, t_transient=t_transient, title=title)
    except ValueError as e:
        print(f"{PROG}: warning: --spectra: figure not written: {e}", file=sys.stderr)
        return []
    save_figure(fig, path, "--spectra")
    return [path]


def _load_schedule_file(args: argparse.Namespace):
    """(schedule, the file's `objective` record or {}) for `simulate --schedule`."""
    try:
        schedule = jd.Schedule.load(args.schedule)
        record = json.loads(Path(args.schedule).read_text()).get("objective") or {}
    except (ValueError, TypeError, OSError) as e:
        raise CLIError(f"--schedule {args.schedule}: {' '.join(str(e).split())}") from None
    return schedule, record if isinstance(record, dict) else {}


def _use_schedule_file(args: argparse.Namespace):
    """With `--schedule`: the loaded `Schedule`, after taking the preset and changes saved
    by `jaxdrill optimise` (unless --preset/--set are given) and the saved `t1` (unless
    --t1 is). Without it: None, and `--t1` defaults to `DEFAULT_T1`."""
    if not args.schedule:
        if args.t1 is None:
            args.t1 = DEFAULT_T1
        return None
    schedule, saved = _load_schedule_file(args)
    given = any(a == "--preset" or a.startswith("--preset=") or a == "--set" or a.startswith("--set=")
                for a in args.argv)
    if not given and saved.get("preset") in jd.presets:
        # Replay on the drill string the schedule was optimised for.
        args.preset = saved["preset"]
        args.set = [f"{k}={v}" for k, v in (saved.get("changed") or {}).items()]
    ends = schedule.ramp_ends()
    last = float(ends[-1]) if ends.size else 0.0
    if args.t1 is None:
        args.t1 = float(saved.get("t1") or last + 150.0)
    if args.t1 <= last:
        raise CLIError(f"--t1 ({args.t1:g} s) must be after the schedule's last ramp (ends at {last:g} s)")
    return schedule


def _solve(args: argparse.Namespace, p, schedule, settings, start_state):
    """`(trajectory, stages)`: `jd.simulate`, or with a schedule `jd.replay_strategy` (the
    same run, on the same save grid, and its per-stage records; stages None without)."""
    try:
        if schedule is None:
            return jd.simulate(p, t1=args.t1, settings=settings, start=start_state), None
        stages, traj = jd.replay_strategy(p, schedule, t1=args.t1, settings=settings, start=start_state,
                                          return_trajectory=True)
        return traj, stages
    except ValueError as e:  # e.g. a save grid too large for memory
        msg = " ".join(str(e).split()).replace("`t1`", "--t1")
        # simulate's and replay_strategy's hints name options the command line does not have
        for hint in (" or pass coarser save times `ts` (default every 0.01 s)",
                     " or pass a coarser `save_dt` (0.01 s)"):
            msg = msg.replace(hint, "")
        raise CLIError(msg) from None


def run(args: argparse.Namespace) -> int:
    schedule = _use_schedule_file(args)
    p, changes = parameters_from_args(args)
    # With a schedule and no --t-transient, the run is classified like its final stage.
    t_tr = transient(args.t1, args.t_transient) if args.t_transient is not None or schedule is None else None
    plot_path = output_path(args.plot, "--plot", args.mkdir, figure=True) if args.plot else None
    if args.spectra and plot_path is None:
        raise CLIError("--spectra needs --plot OUT.png (the spectra are written to OUT_spectra.png)")
    save_path = output_path(args.save, "--save", args.mkdir, suffix=".npz") if args.save else None

    settings = solve_settings(args)
    start_state = args.start or p.start
    p = p.replace(start=start_state)  # records and figure titles name the start that ran
    start = time.perf_counter()
    traj, stages = _solve(args, p, schedule, settings, start_state)
    t_tr = stages[-1].window[0] if t_tr is None else t_tr
    regime = jd.classify(traj, p, t_tr)
    regime_dict = regime.to_dict()  # blocks until the computation is done
    wall = time.perf_counter() - start

    record = {
        **record_head(args, changes, p),
        "t1": args.t1,
        "t_transient": t_tr,
        "start": start_state,
        "solver": settings.to_dict(),
        "flags": flags(regime),
        "metrics": regime_dict["metrics"],
        "result": int(np.asarray(traj.result)),
        "success": traj.success,
        "message": traj.message,
        "num_steps": int(np.asarray(traj.stats["num_steps"])),
        "wall_time_s": wall,
    }
    if schedule is not None:
        record["schedule"] = dict(schedule.to_dict(), file=str(args.schedule))
        record["stages"] = [st.to_dict() for st in stages]
    record["files"] = [str(f) for f in _write_outputs(args, changes, p, traj, regime, t_tr, record, save_path,
                                                       plot_path)]
    if args.json:
        print(json.dumps(jsonable(record), indent=2, ensure_ascii=False))
    else:
        _print_summary(args, changes, p, schedule, stages, settings, regime, record)
    return 0 if traj.success else 1


def _write_outputs(args, changes, p, traj, regime, t_tr, record, save_path, plot_path) -> list[Path]:
    """`--save` (arrays and the record as metadata) and `--plot`/`--spectra` (figures):
    the files written."""
    files = []
    if save_path is not None:
        try:
            traj.save(save_path, meta=jsonable(record))
        except OSError as e:
            raise CLIError(f"--save {save_path}: {e.strerror or e}") from None
        files.append(save_path)
    if plot_path is not None:
        title = figure_title(args.preset, changes, p)
        files += write_figures(traj, p, regime, t_tr, plot_path, _sibling_path(plot_path, "time"), title, "--plot")
        if args.spectra:
            files += _write_spectra(traj, p, t_tr, _sibling_path(plot_path, "spectra"), title)
    return files


def _print_summary(args, changes, p, schedule, stages, settings, regime, record) -> None:
    """The text summary of `jaxdrill simulate` (without --json)."""
    print(f"jaxdrill {jd.__version__}: preset {preset_text(args.preset, changes, ', changed ')}")
    # run_title names the start (p.start is the start that ran): once, not again here
    print(f"  {run_title(p)}{' (rpm, W_ob from --schedule)' if schedule is not None else ''}, t1 = {args.t1:g} s, "
          f"window t >= {record['t_transient']:g} s, {settings_text(settings)}")
    print(f"  wall time {record['wall_time_s']:.2f} s (including compilation), {record['num_steps']} solver steps, "
          f"result: {record['message']}")
    print(regime.summary())
    if schedule is not None:
        print(f"  schedule {args.schedule}: rpm {number_list(schedule.rpm, 2)}, wob (kN) "
              f"{number_list(np.asarray(schedule.wob) / 1e3, 2)}, t_switch (s) {number_list(schedule.t_switch, 1)}, "
              f"ramps (s) {number_list(schedule.ramp, 1)}")
        print(stage_table(stages))
    for f in record["files"]:
        print(f"wrote {f}")


register(
    "simulate",
    help="simulate one operating point and classify its critical vibrations",
    add_arguments=add_arguments,
    run=run,
    description="Simulate one operating point (a preset with optional --set changes), print the "
    "critical vibrations found after the transient, and optionally plot and save the run.",
)
