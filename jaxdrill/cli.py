"""The `jaxdrill` command line (also `python -m jaxdrill`).

```
jaxdrill simulate --preset bounce_whirl --set rpm=45 --set wob=66.72e3 --t1 200 \\
    --plot out.png --save run.npz          # regime summary; figures; arrays + metadata
jaxdrill simulate --preset normal --json   # the same as one JSON object
jaxdrill demo [--out jaxdrill_demo]        # the three typical responses, figures + table
jaxdrill sweep --preset bounce_whirl --grid rpm=10:80:64 --grid wob=10e3:100e3:64 \\
    --t1 200 --out map.npz --plot map.png   # regime counts; map.png, map_severity.png
jaxdrill sweep --preset bounce_whirl --grid rpm=10:80:64 --mode continue --reverse \\
    --out down.npz --plot down.png          # a down-sweep from the previous states
jaxdrill plot-sweep up.npz down.npz --plot updown.png   # bifurcation diagrams, overlaid
jaxdrill optimise --preset mitigation --max-changes 3 --out schedule.json --plot schedule.png
jaxdrill simulate --schedule schedule.json              # replay it, per-stage summary
```

Subcommands live in `SUBCOMMANDS` (name -> `Subcommand`); a new one is a function that
adds its options to an `argparse` parser and a function `run(args) -> int`, registered
with `register(...)`. The helpers here (`add_parameter_options`, `parameters_from_args`,
`add_solver_options`, `solver_kwargs`, `CLIError`) are meant to be shared by them.

Exit codes: 0 success; 1 a run failed (solver result code not 0); 2 bad arguments (one
line `jaxdrill: error: ...` on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Callable

import matplotlib
import numpy as np
from matplotlib.figure import Figure

import jaxdrill as jd

from ._params import PARAMETER_INFO
from ._simulate import _SOLVERS, DEFAULT_DELTA, DEFAULT_MAX_STEPS
from . import plots
from .plots import _classify
from .plots import _default_title

__all__ = [
    "main", "Subcommand", "SUBCOMMANDS", "register", "CLIError",
    "add_parameter_options", "parameters_from_args", "add_solver_options", "solver_kwargs",
]

PROG = "jaxdrill"
DEMO_PRESETS = ("normal", "bounce_stickslip", "bounce_whirl")
DEFAULT_T1 = 200.0
QUICK_T1 = 20.0
DPI = 150


class CLIError(Exception):
    """A user error: printed as one line `jaxdrill: error: <message>`, exit code 2."""


class _Parser(argparse.ArgumentParser):
    # argparse prints the usage and exits; we want one line and an exit code from `main`.
    def error(self, message):
        raise CLIError(message)


@dataclasses.dataclass(frozen=True)
class Subcommand:
    """A subcommand: `add_arguments(parser)` declares its options, `run(args)` returns the
    exit code."""

    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    description: str | None = None


SUBCOMMANDS: dict[str, Subcommand] = {}


def register(name: str, help: str, add_arguments, run, description: str | None = None) -> None:
    """Add (or replace) the subcommand `name`."""
    SUBCOMMANDS[name] = Subcommand(help=help, add_arguments=add_arguments, run=run, description=description)


# ------------------------------------------------------------------------ shared options


def add_parameter_options(parser: argparse.ArgumentParser, *, default_preset: str = "normal") -> None:
    """`--preset NAME` and repeatable `--set FIELD=VALUE`."""
    parser.add_argument(
        "--preset", default=default_preset, choices=sorted(jd.presets), metavar="NAME",
        help=f"named operating point ({', '.join(sorted(jd.presets))}; default {default_preset})",
    )
    parser.add_argument(
        "--set", dest="set", action="append", default=[], metavar="FIELD=VALUE",
        help="change one DrillString field, SI units, rpm in rev/min (repeatable), "
        "e.g. --set rpm=45 --set wob=66.72e3",
    )


def _parse_set(items: list[str]) -> dict:
    known = sorted(PARAMETER_INFO) + ["lateral_stiffness"]
    changes: dict = {}
    for item in items:
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name or not value:
            raise CLIError(f"--set expects FIELD=VALUE (e.g. --set rpm=45), got {item!r}")
        if name not in known:
            import difflib

            close = difflib.get_close_matches(name, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise CLIError(f"--set {item}: unknown DrillString field {name!r}{hint}; known fields: {', '.join(known)}")
        if name == "lateral_stiffness":
            changes[name] = value
            continue
        try:
            changes[name] = float(value)
        except ValueError:
            unit = PARAMETER_INFO[name][0]
            raise CLIError(f"--set {item}: {name} needs a number ({unit}), got {value!r}") from None
    return changes


def parameters_from_args(args: argparse.Namespace):
    """The `DrillString` of `--preset` with the `--set` changes; returns (p, changes).
    Invalid values raise `CLIError` with the package's message."""
    changes = _parse_set(args.set)
    try:
        p = jd.presets[args.preset].replace(**changes) if changes else jd.presets[args.preset]
    except ValueError as e:
        shown = " ".join(f"--set {item}" for item in args.set)
        raise CLIError(f"{shown}: {e}") from None
    return p, changes


def add_solver_options(parser: argparse.ArgumentParser) -> None:
    """`--contact --delta --solver --rtol --atol --max-steps`."""
    g = parser.add_argument_group("solver")
    g.add_argument("--contact", choices=("exact", "smooth"), default="exact",
                   help="contact law: exact switching or smooth surrogate (default exact)")
    g.add_argument("--delta", type=_positive_float("--delta"), default=DEFAULT_DELTA,
                   help=f"smooth-contact width in m (default {DEFAULT_DELTA:g})")
    g.add_argument("--solver", choices=sorted(_SOLVERS), default="tsit5",
                   help="diffrax solver (default tsit5)")
    g.add_argument("--rtol", type=_positive_float("--rtol"), default=1e-8, help="relative tolerance (default 1e-8)")
    g.add_argument("--atol", type=_positive_float("--atol"), default=1e-10, help="absolute tolerance (default 1e-10)")
    g.add_argument("--max-steps", type=_positive_int("--max-steps"), default=DEFAULT_MAX_STEPS,
                   help=f"solver step budget (default {DEFAULT_MAX_STEPS})")


def solver_kwargs(args: argparse.Namespace) -> dict:
    """Keyword arguments of `jd.simulate` from `add_solver_options`."""
    return dict(contact=args.contact, delta=args.delta, solver=args.solver,
                rtol=args.rtol, atol=args.atol, max_steps=args.max_steps)


def _checked_number(cast, ok, need):
    """argparse type: `cast(text)` that must satisfy `ok(value)` (`need` says how)."""

    def conv(text):
        try:
            v = cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"needs {'an integer' if cast is int else 'a number'}, got {text!r}") from None
        if not ok(v):
            raise argparse.ArgumentTypeError(f"must be {need}, got {text!r}")
        return v

    return conv


def _positive_float(name):
    return _checked_number(float, lambda v: math.isfinite(v) and v > 0, "a finite number > 0")


def _nonneg_float(name):
    return _checked_number(float, lambda v: math.isfinite(v) and v >= 0, "a finite number >= 0")


def _positive_int(name):
    return _checked_number(int, lambda v: v > 0, "> 0")


def _transient(t1: float, t_transient: float | None) -> float:
    tt = min(100.0, t1 / 2) if t_transient is None else t_transient
    if tt >= t1:
        raise CLIError(f"--t-transient ({tt:g} s) must be shorter than --t1 ({t1:g} s)")
    return tt


# -------------------------------------------------------------------------------- output


def _jsonable(v):
    """Plain JSON values; non-finite floats (e.g. MSE = inf when ROP = 0) become null."""
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _flags(regime) -> dict:
    return {k: bool(getattr(regime, k)) for k in ("bit_bounce", "stick_slip", "whirl", "backward_whirl")}


def _flag_names(regime) -> str:
    f = _flags(regime)
    names = [n for n, k in (("bit-bounce", "bit_bounce"), ("stick-slip", "stick_slip")) if f[k]]
    if f["whirl"]:
        names.append("backward whirl" if f["backward_whirl"] else "forward whirl")
    return ", ".join(names) if names else "none"


def _check_figure_path(path: str, option: str) -> Path:
    out = Path(path)
    fmt = out.suffix.lstrip(".").lower()
    supported = Figure().canvas.get_supported_filetypes()
    if fmt not in supported:
        raise CLIError(f"{option} {path}: unsupported figure format {fmt or '(none)'!r}; use one of {', '.join(sorted(supported))}")
    return out


def _ensure_parent(path: Path, option: str) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise CLIError(f"{option} {path}: cannot create folder {path.parent}: {e.strerror or e}") from None


def _save_figure(fig, path: Path, option: str) -> None:
    try:
        fig.savefig(path, dpi=DPI)
    except OSError as e:
        raise CLIError(f"{option} {path}: cannot write: {e.strerror or e}") from None


def _time_path(phase_path: Path) -> Path:
    """`out.png` -> `out_time.png`."""
    return phase_path.with_name(f"{phase_path.stem}_time{phase_path.suffix}")


def _write_figures(traj, p, regime, t_transient, phase_path: Path, time_path: Path,
                   title: str, option: str) -> list[Path]:
    """Phase portraits to `phase_path`, time histories to `time_path`."""
    _ensure_parent(phase_path, option)
    _ensure_parent(time_path, option)
    try:
        phase = plots.phase_portraits(traj, p, t_transient=t_transient, regime=regime, title=title)
        history = plots.time_histories(traj, p, t_transient=t_transient, regime=regime, title=title)
    except ValueError as e:  # nothing finite to draw: the solve failed early
        print(f"{PROG}: warning: {option}: figures not written: {e}", file=sys.stderr)
        return []
    _save_figure(phase, phase_path, option)
    _save_figure(history, time_path, option)
    return [phase_path, time_path]


def _title(preset: str, changes: dict, p) -> str:
    head = preset + (" + " + ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                                      for k, v in changes.items()) if changes else "")
    return f"{head}: {_default_title(p)}"


# ------------------------------------------------------------------------------ simulate


def _simulate_arguments(parser: argparse.ArgumentParser) -> None:
    add_parameter_options(parser)
    parser.add_argument("--t1", type=_positive_float("--t1"), default=None,
                        help=f"simulated time in s (default {DEFAULT_T1:g}; with --schedule, the t1 saved in "
                        "the file, else the last ramp's end + 150 s)")
    parser.add_argument("--t-transient", type=_nonneg_float("--t-transient"), default=None,
                        help="transient excluded from the classification, s (default min(100, t1/2); with "
                        "--schedule, the final stage's last half)")
    parser.add_argument("--schedule", metavar="SCHEDULE.json", default=None,
                        help="replay a saved schedule (jd.Schedule.save, `jaxdrill optimise --out`) in place of "
                        "constant rpm/wob; also prints each stage's critical vibrations. Without --preset/--set, "
                        "the preset and changes saved by `jaxdrill optimise` are used")
    add_solver_options(parser)
    out = parser.add_argument_group("output")
    out.add_argument("--plot", metavar="OUT.png", default=None,
                     help="write the phase portraits to OUT.png and the time histories to OUT_time.png")
    out.add_argument("--save", metavar="RUN.npz", default=None,
                     help="write the trajectory arrays and JSON metadata (key 'metadata') to an .npz")
    out.add_argument("--json", action="store_true", help="print one JSON object instead of the text summary")


def _load_schedule_file(args: argparse.Namespace):
    """(schedule, the file's `objective` record or {}) for `simulate --schedule`."""
    try:
        schedule = jd.Schedule.load(args.schedule)
        record = json.loads(Path(args.schedule).read_text()).get("objective") or {}
    except (ValueError, TypeError, OSError) as e:
        raise CLIError(f"--schedule {args.schedule}: {' '.join(str(e).split())}") from None
    return schedule, record if isinstance(record, dict) else {}


def _run_simulate(args: argparse.Namespace) -> int:
    schedule, stage_list = None, None
    if args.schedule:
        schedule, saved = _load_schedule_file(args)
        given = any(a == "--preset" or a.startswith("--preset=") or a == "--set" or a.startswith("--set=")
                    for a in args.argv)
        if not given and saved.get("preset") in jd.presets:
            # Replay on the drill string the schedule was optimised for.
            args.preset = saved["preset"]
            args.set = [f"{k}={v}" for k, v in (saved.get("changed") or {}).items()]
        ends = np.asarray(schedule.t_switch) + np.asarray(schedule.ramp)
        last = float(ends[-1]) if ends.size else 0.0
        if args.t1 is None:
            args.t1 = float(saved.get("t1") or last + 150.0)
        if args.t1 <= last:
            raise CLIError(f"--t1 ({args.t1:g} s) must be after the schedule's last ramp (ends at {last:g} s)")
        starts = [0.0] + [float(v) for v in ends]
        stage_list = list(zip(starts, [float(v) for v in np.asarray(schedule.t_switch)] + [float(args.t1)]))
        if args.t_transient is None:
            args.t_transient = 0.5 * sum(stage_list[-1])
    elif args.t1 is None:
        args.t1 = DEFAULT_T1
    p, changes = parameters_from_args(args)
    t_tr = _transient(args.t1, args.t_transient)
    plot_path = _check_figure_path(args.plot, "--plot") if args.plot else None
    save_path = None
    if args.save:
        save_path = Path(args.save if args.save.endswith(".npz") else args.save + ".npz")

    start = time.perf_counter()
    if schedule is None:
        traj = jd.simulate(p, t1=args.t1, **solver_kwargs(args))
    else:
        traj = jd.simulate(p, t1=args.t1, schedule=schedule, **solver_kwargs(args))
    regime = _classify(traj, p, t_tr)
    regime_dict = regime.to_dict()  # blocks until the computation is done
    wall = time.perf_counter() - start

    record = {
        "command": [PROG] + list(args.argv),
        "jaxdrill_version": jd.__version__,
        "preset": args.preset,
        "changed": changes,
        "parameters": p.to_dict(),
        "t1": args.t1,
        "t_transient": t_tr,
        "solver": solver_kwargs(args),
        "flags": _flags(regime),
        "metrics": regime_dict["metrics"],
        "result": int(np.asarray(traj.result)),
        "success": traj.success,
        "message": traj.message,
        "num_steps": int(np.asarray(traj.stats["num_steps"])),
        "wall_time_s": wall,
    }
    if schedule is not None:
        from ._optimise import _stage_records

        record["schedule"] = dict(schedule.to_dict(), file=str(args.schedule))
        record["stages"] = _stage_records(traj, p, stage_list)
    files = []
    if save_path is not None:
        _ensure_parent(save_path, "--save")
        meta = json.dumps(_jsonable(record), ensure_ascii=False)
        try:
            np.savez(save_path, metadata=np.array(meta), **traj.to_dict())
        except OSError as e:
            raise CLIError(f"--save {save_path}: cannot write: {e.strerror or e}") from None
        files.append(save_path)
    if plot_path is not None:
        files += _write_figures(traj, p, regime, t_tr, plot_path, _time_path(plot_path),
                                _title(args.preset, changes, p), "--plot")
    record["files"] = [str(f) for f in files]

    if args.json:
        print(json.dumps(_jsonable(record), indent=2, ensure_ascii=False))
    else:
        changed = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in changes.items())
        print(f"jaxdrill {jd.__version__}: preset {args.preset}" + (f", changed {changed}" if changed else ""))
        print(f"  {_default_title(p)}{' (rpm, W_ob from --schedule)' if schedule is not None else ''}, t1 = {args.t1:g} s, "
              f"window t >= {t_tr:g} s, contact {args.contact}, solver {args.solver} "
              f"(rtol {args.rtol:g}, atol {args.atol:g})")
        print(f"  wall time {wall:.2f} s (including compilation), {record['num_steps']} solver steps, "
              f"result: {traj.message}")
        print(regime.summary())
        if schedule is not None:
            print(f"  schedule {args.schedule}: rpm {np.asarray(schedule.rpm).tolist()}, wob (kN) "
                  f"{(np.asarray(schedule.wob) / 1e3).round(3).tolist()}, t_switch (s) {np.asarray(schedule.t_switch).tolist()}, "
                  f"ramps (s) {np.asarray(schedule.ramp).tolist()}")
            print(_stage_table(record["stages"]))
        for f in files:
            print(f"wrote {f}")
    return 0 if traj.success else 1


def _stage_table(stages: list[dict]) -> str:
    """Per-stage critical vibrations as a Markdown table (`replay_strategy`'s records)."""
    head = ("stage", "t (s)", "window (s)", "rpm", "wob (kN)", "off-rock %", "wall %", "whirl ratio",
            "stuck %", "severity", "ROP (m/h)")
    rows = [[str(st["stage"]), f"{st['t_start']:g}-{st['t_end']:g}", f"{st['window'][0]:g}-{st['window'][1]:g}",
             f"{st['rpm']:.2f}", f"{st['wob'] / 1e3:.2f}", _fmt(100 * st["off_rock_fraction"], ".1f"),
             _fmt(100 * st["wall_contact_fraction"], ".1f"), _fmt(st["whirl_ratio"], "+.3f"),
             _fmt(100 * st["stuck_fraction"], ".1f"), _fmt(st["stick_slip_severity"], ".3f"),
             _fmt(3600 * st["mean_rop"], ".2f")] for st in stages]
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    line = lambda cells: "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths)) + " |"  # noqa: E731
    return "\n".join([line(head), "|" + "|".join("-" * (w + 2) for w in widths) + "|"] + [line(r) for r in rows])


register(
    "simulate",
    help="simulate one operating point and classify its critical vibrations",
    add_arguments=_simulate_arguments,
    run=_run_simulate,
    description="Simulate one operating point (a preset with optional --set changes), print the "
    "critical vibrations found after the transient, and optionally plot and save the run.",
)


# ---------------------------------------------------------------------------------- demo


def _demo_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="jaxdrill_demo", metavar="DIR",
                        help="output folder (default jaxdrill_demo)")
    parser.add_argument("--t1", type=_positive_float("--t1"), default=None,
                        help=f"simulated time per preset in s (default {DEFAULT_T1:g}; {QUICK_T1:g} with --quick)")
    parser.add_argument("--quick", action="store_true", help=f"short runs (t1 = {QUICK_T1:g} s), for tests")


_TABLE_COLUMNS = ("preset", "rpm", "wob (kN)", "l_dp (m)", "flags", "off-rock %", "stuck %",
                  "max r (mm)", "ROP (m/h)", "MSE (MPa)")


def _fmt(v, spec):
    return "n/a" if v is None or not math.isfinite(v) else format(v, spec)


def _demo_row(name, p, regime) -> tuple[list[str], dict]:
    m = {k: float(v) for k, v in regime.to_dict()["metrics"].items()}
    row = [
        name, f"{float(p.rpm):g}", f"{float(p.wob) / 1e3:.2f}", f"{float(p.l_dp):g}", _flag_names(regime),
        _fmt(100 * m["off_rock_fraction"], ".1f"), _fmt(100 * m["stuck_fraction"], ".1f"),
        _fmt(1e3 * m["max_r"], ".2f"), _fmt(3600 * m["mean_rop"], ".2f"), _fmt(m["mse"] / 1e6, ".1f"),
    ]
    return row, m


def _markdown_table(rows: list[list[str]]) -> str:
    widths = [max(len(c), *(len(r[i]) for r in rows)) for i, c in enumerate(_TABLE_COLUMNS)]
    def line(cells):
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths)) + " |"
    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(_TABLE_COLUMNS), sep] + [line(r) for r in rows])


def _run_demo(args: argparse.Namespace) -> int:
    t1 = args.t1 if args.t1 is not None else (QUICK_T1 if args.quick else DEFAULT_T1)
    t_tr = _transient(t1, None)
    out = Path(args.out)
    _ensure_parent(out / "summary.md", "--out")

    start = time.perf_counter()
    rows, records, ok = [], [], True
    for name in DEMO_PRESETS:
        p = jd.presets[name]
        t0 = time.perf_counter()
        traj = jd.simulate(p, t1=t1)
        regime = _classify(traj, p, t_tr)
        row, metrics = _demo_row(name, p, regime)
        files = _write_figures(traj, p, regime, t_tr, out / f"{name}_phase.png", out / f"{name}_time.png",
                               _title(name, {}, p), "--out")
        ok &= traj.success
        rows.append(row)
        records.append({
            "preset": name, "parameters": p.to_dict(), "flags": _flags(regime), "metrics": metrics,
            "result": int(traj.result), "message": traj.message,
            "files": [f.name for f in files], "wall_time_s": time.perf_counter() - t0,
        })
        print(f"  {name}: {_flag_names(regime)} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr)

    table = _markdown_table(rows)
    md = [
        "# jaxdrill demo: the paper's three typical responses",
        "",
        f"Each preset simulated for t1 = {t1:g} s from the default initial state (MODEL.md section 5), "
        f"exact contact, Tsit5 at rtol 1e-8; critical vibrations classified over t >= {t_tr:g} s. "
        "Flags and percentages are outcomes of the model, not promises of the presets.",
        "",
        table,
        "",
        "off-rock %: time with the bit off the rock (p_b <= 0); stuck %: time with the bit speed "
        "at most 5 % of the table speed; max r: largest radial displacement of the collars "
        f"(wall clearance c_w = {1e3 * (float(jd.presets['normal'].d_well) - float(jd.presets['normal'].d_co_out)) / 2:.1f} mm); "
        "ROP: eq. 9 averaged over the window; MSE: Teale's mechanical specific energy.",
        "",
        "Figures (phase portraits / time histories): "
        + ", ".join(" / ".join(f"`{f}`" for f in r["files"]) for r in records if r["files"]) + ".",
        "",
    ]
    summary = {
        "command": [PROG] + list(args.argv), "jaxdrill_version": jd.__version__,
        "t1": t1, "t_transient": t_tr, "presets": records,
        "wall_time_s": time.perf_counter() - start,
    }
    try:
        (out / "summary.md").write_text("\n".join(md), encoding="utf-8")
        (out / "summary.json").write_text(json.dumps(_jsonable(summary), indent=2, ensure_ascii=False), encoding="utf-8")
    except OSError as e:
        raise CLIError(f"--out {out}: cannot write: {e.strerror or e}") from None

    print(table)
    n_fig = sum(len(r["files"]) for r in records)
    print(f"\nwrote {n_fig} figures, summary.md and summary.json to {out}/ "
          f"({time.perf_counter() - start:.1f} s)")
    return 0 if ok else 1


register(
    "demo",
    help="run the three typical-response presets; write figures and a summary table",
    add_arguments=_demo_arguments,
    run=_run_demo,
    description="Simulate the presets normal, bounce_stickslip and bounce_whirl, write each one's "
    "phase portraits and time histories and a summary table (summary.md, summary.json).",
)


# --------------------------------------------------------------------------------- sweep


def _parse_grid(items: list[str]) -> dict[str, np.ndarray]:
    """`--grid FIELD=START:STOP:N` (N values, np.linspace) or `FIELD=v1,v2,...` (SI units,
    rpm in rev/min), repeatable; the grid is their Cartesian product, in the order given."""
    grid: dict[str, np.ndarray] = {}
    for item in items:
        name, sep, spec = item.partition("=")
        name, spec = name.strip(), spec.strip()
        if not sep or not name or not spec:
            raise CLIError(f"--grid expects FIELD=START:STOP:N or FIELD=v1,v2,... (e.g. --grid rpm=10:80:64), got {item!r}")
        if name not in PARAMETER_INFO:
            import difflib

            close = difflib.get_close_matches(name, list(PARAMETER_INFO), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise CLIError(f"--grid {item}: {name!r} is not a numeric DrillString field{hint}; "
                           f"known fields: {', '.join(sorted(PARAMETER_INFO))}")
        if name in grid:
            raise CLIError(f"--grid {item}: {name} is already swept by an earlier --grid")
        unit = PARAMETER_INFO[name][0]
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) != 3:
                raise CLIError(f"--grid {item}: a range is START:STOP:N (three parts), got {len(parts)}")
            try:
                start, stop = float(parts[0]), float(parts[1])
            except ValueError:
                raise CLIError(f"--grid {item}: START and STOP must be numbers ({unit})") from None
            try:
                n = int(parts[2])
            except ValueError:
                raise CLIError(f"--grid {item}: N must be an integer number of values, got {parts[2]!r}") from None
            if n < 1:
                raise CLIError(f"--grid {item}: N must be >= 1, got {n}")
            values = np.linspace(start, stop, n)
        else:
            try:
                values = np.array([float(v) for v in spec.split(",")])
            except ValueError:
                raise CLIError(f"--grid {item}: values must be numbers ({unit}) separated by commas") from None
        if not np.all(np.isfinite(values)):
            raise CLIError(f"--grid {item}: values must be finite")
        grid[name] = values
    if not grid:
        raise CLIError("--grid is required (e.g. --grid rpm=10:80:64 --grid wob=10e3:100e3:64)")
    return grid


def _sweep_arguments(parser: argparse.ArgumentParser) -> None:
    add_parameter_options(parser)
    g = parser.add_argument_group("grid")
    g.add_argument("--grid", action="append", default=[], metavar="FIELD=START:STOP:N",
                   help="swept field: N values from START to STOP, or FIELD=v1,v2,... (SI, rpm in rev/min; "
                   "repeatable: the grid is the Cartesian product)")
    g.add_argument("--t1", type=_positive_float("--t1"), default=DEFAULT_T1,
                   help=f"simulated time per point in s (default {DEFAULT_T1:g})")
    g.add_argument("--t-transient", type=_nonneg_float("--t-transient"), default=None,
                   help="start of the classification window, s (default min(100, t1/2))")
    g.add_argument("--mode", choices=("reset", "continue"), default="reset",
                   help="reset: every point from the default initial state; continue: walk --axis, each "
                   "point from the previous point's final state (default reset)")
    g.add_argument("--axis", metavar="FIELD", default=None,
                   help="the field walked in continue mode (default the only one of a 1-D grid)")
    g.add_argument("--reverse", action="store_true", help="walk --axis backwards (e.g. a down-sweep)")
    g.add_argument("--chunk-size", type=_positive_int("--chunk-size"), default=None,
                   help="points per compiled call (default 1024 for the refill engine, 128 otherwise)")
    g.add_argument("--engine", choices=("refill", "vmap"), default="refill",
                   help="refill: lanes take the next point when theirs finishes (default); vmap: vmap of diffrax solves")
    g.add_argument("--lanes", type=_positive_int("--lanes"), default=None,
                   help="lanes per device of the refill engine (default: about half a device's points, 8-64)")
    g.add_argument("--order", choices=("given", "pilot"), default="given",
                   help="pilot: group points of similar step counts into chunks (default given)")
    add_solver_options(parser)
    out = parser.add_argument_group("output")
    out.add_argument("--out", metavar="MAP.npz", default=None,
                     help="save the result (.npz with JSON metadata); finished chunks are kept in "
                     "MAP.npz.parts/ so an interrupted run resumes when rerun")
    out.add_argument("--overwrite", action="store_true", help="replace an --out file of a different sweep")
    out.add_argument("--plot", metavar="MAP.png", default=None,
                     help="2-D grid: regime map to MAP.png and severity maps to MAP_severity.png; "
                     "1-D grid: bifurcation diagrams (z, phi_dot, r) to MAP.png")
    out.add_argument("--json", action="store_true", help="print one JSON object instead of the text summary")
    out.add_argument("--quiet", action="store_true", help="no progress bar")


def _severity_path(path: Path) -> Path:
    """`map.png` -> `map_severity.png`."""
    return path.with_name(f"{path.stem}_severity{path.suffix}")


def _npz_path(text: str) -> Path:
    return Path(text if text.endswith(".npz") else text + ".npz")


def _sweep_figures(res, path: Path, option: str, what: str = "", variables=("z", "phi_dot", "r"),
                   x=None, y=None, metrics=None, title=None) -> list:
    """The figures of one result: regime and severity maps (2-D) or bifurcation panels
    (1-D); a warning and no figure for other shapes."""
    _ensure_parent(path, option)
    prefix = f" of {what}" if what else ""
    if len(res.dims) == 2:
        kw = {} if metrics is None else {"metrics": metrics}
        fig_map = plots.regime_map(res, x=x, y=y, title=title or plots._default_sweep_title(res, "Regime map" + prefix))
        fig_sev = plots.severity_maps(res, x=x, y=y, title=title or plots._default_sweep_title(res, "Severity maps" + prefix), **kw)
        _save_figure(fig_map, path, option)
        sev = _severity_path(path)
        _save_figure(fig_sev, sev, option)
        return [path, sev]
    if len(res.dims) == 1:
        fig = plots.bifurcation_panels(res, variables, title=title or plots._default_sweep_title(res, "Bifurcation diagrams" + prefix))
        _save_figure(fig, path, option)
        return [path]
    print(f"{PROG}: warning: {option}: figures need a 1-D or 2-D grid, got {len(res.dims)} axes; none written",
          file=sys.stderr)
    return []


def _regime_counts(res) -> dict:
    codes = res.regime_code()
    return {jd.REGIME_NAMES[k]: int(np.sum(codes == k)) for k in sorted(jd.REGIME_NAMES)}


def _sweep_error(e: Exception) -> CLIError:
    # The package names keyword arguments; the command line names options.
    msg = " ".join(str(e).split())
    for a, b in (("Pass overwrite=True", "Pass --overwrite"), ("pass overwrite=True", "pass --overwrite"),
                 ("unless `overwrite=True`", "unless --overwrite")):
        msg = msg.replace(a, b)
    return CLIError(msg)


def _run_sweep(args: argparse.Namespace) -> int:
    p, changes = parameters_from_args(args)
    grid = _parse_grid(args.grid)
    both = sorted(set(grid) & set(changes))
    if both:
        raise CLIError(f"{', '.join(both)} given both to --set and to --grid; choose one")
    t_tr = _transient(args.t1, args.t_transient)
    axis = args.axis
    if args.mode != "continue":
        if axis is not None or args.reverse:
            raise CLIError("--axis and --reverse need --mode continue")
    else:
        if axis is None:
            if len(grid) != 1:
                raise CLIError(f"--mode continue needs --axis FIELD, one of {', '.join(grid)}")
            axis = next(iter(grid))
        if axis not in grid:
            raise CLIError(f"--axis {axis}: not a swept field; the grid sweeps {', '.join(grid)}")
    plot_path = _check_figure_path(args.plot, "--plot") if args.plot else None
    out_path = _npz_path(args.out) if args.out else None
    before = None
    if out_path is not None:
        _ensure_parent(out_path, "--out")
        before = out_path.stat().st_mtime_ns if out_path.exists() else None

    start = time.perf_counter()
    try:
        res = jd.sweep(
            p, grid, t1=args.t1, t_transient=t_tr, mode=args.mode, axis=axis, reverse=args.reverse,
            chunk_size=args.chunk_size, engine=args.engine, lanes=args.lanes, out=out_path, overwrite=args.overwrite,
            progress=False if args.quiet else None, order=args.order, **solver_kwargs(args),
        )
    except (ValueError, TypeError) as e:
        raise _sweep_error(e) from None
    except KeyboardInterrupt:
        if out_path is not None:
            print(f"{PROG}: finished chunks are kept in {out_path}.parts/; rerun the same command to resume",
                  file=sys.stderr)
        raise

    wall = time.perf_counter() - start
    # `jd.sweep` returns a finished result of the same sweep from --out without computing.
    reused = before is not None and out_path.exists() and out_path.stat().st_mtime_ns == before
    files = [out_path] if out_path is not None and not reused else []
    preset = args.preset + (" + " + ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                                             for k, v in changes.items()) if changes else "")
    if plot_path is not None:
        files += _sweep_figures(res, plot_path, "--plot", what=preset)

    n_failed = int(np.sum(res.failed))
    if args.json:
        meta = res.meta
        record = {
            "command": [PROG] + list(args.argv),
            "jaxdrill_version": jd.__version__,
            "preset": args.preset,
            "changed": changes,
            "parameters": p.to_dict(),
            "dims": list(res.dims),
            "shape": list(res.shape),
            "coords": {k: np.asarray(v).tolist() for k, v in res.coords.items()},
            "mode": args.mode,
            "axis": axis,
            "reverse": args.reverse,
            "order": args.order,
            "chunk_size": args.chunk_size,
            "t1": args.t1,
            "t_transient": t_tr,
            "solver": solver_kwargs(args),
            "regime_counts": _regime_counts(res),
            "failed_points": n_failed,
            "result_codes": {str(int(c)): int(np.sum(res.result == c)) for c in np.unique(res.result)},
            "timing": meta.get("timing", {}),
            "lane_efficiency": meta.get("lane_efficiency"),
            "resumed_chunks": meta.get("resumed_chunks", 0),
            "reused_result": reused,
            "wall_time_s": wall,
            "out": str(out_path) if out_path is not None else None,
            "files": [str(f) for f in files],
        }
        print(json.dumps(_jsonable(record), indent=2, ensure_ascii=False))
    else:
        changed = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in changes.items())
        print(f"jaxdrill {jd.__version__}: sweep of preset {args.preset}" + (f", changed {changed}" if changed else ""))
        walk = f", walking {axis}{' backwards' if args.reverse else ''}" if args.mode == "continue" else ""
        print(f"  contact {args.contact}, solver {args.solver} (rtol {args.rtol:g}, atol {args.atol:g}), "
              f"engine {args.engine}, chunks of {args.chunk_size or 'default size'}, order {args.order}{walk}")
        print(res.summary())
        if reused:
            print(f"  (the finished result of this sweep was read from {out_path}: nothing computed; "
                  "timing above is from its run)")
        elif meta_resumed := res.meta.get("resumed_chunks", 0):
            print(f"  resumed: {meta_resumed} finished chunks read from {out_path}.parts/")
        for f in files:
            print(f"wrote {f}")
    return 0 if n_failed == 0 else 1


register(
    "sweep",
    help="simulate a grid of operating points; regime counts, saved result, maps or bifurcation diagrams",
    add_arguments=_sweep_arguments,
    run=_run_sweep,
    description="Simulate every point of the Cartesian product of the --grid values in vmapped, "
    "compiled chunks, classify each point's critical vibrations after the transient and print the "
    "regime counts. Exit code 1 if some point's solve failed (its code is in the result).",
)


# ---------------------------------------------------------------------------- plot-sweep


def _parse_select(items: list[str]) -> dict:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise CLIError(f"--select expects FIELD=VALUE (SI units; the nearest grid value is used), got {item!r}") from None
        if not sep:
            raise CLIError(f"--select expects FIELD=VALUE, got {item!r}")
    return out


def _plot_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("results", nargs="+", metavar="MAP.npz",
                        help="saved sweep(s) (jaxdrill sweep --out); two 1-D sweeps are drawn side by side "
                        "(reset and continue) or overlaid (an up- and a down-sweep)")
    parser.add_argument("--plot", metavar="OUT.png", required=True,
                        help="figure path (2-D: also OUT_severity.png)")
    parser.add_argument("--select", action="append", default=[], metavar="FIELD=VALUE",
                        help="fix a swept field at the grid value nearest VALUE (SI; repeatable), e.g. to draw "
                        "bifurcation diagrams from one row of a 2-D map")
    parser.add_argument("--variables", default="z,phi_dot,r", metavar="V1,V2,...",
                        help="bifurcation panels: comma-separated among z, z_dot, phi_dot, r, r_dot (default z,phi_dot,r)")
    parser.add_argument("--layout", choices=("auto", "side", "overlay"), default="auto",
                        help="two 1-D sweeps: side by side or overlaid (default auto: overlay up/down sweeps)")
    parser.add_argument("--metrics", default=None, metavar="M1,M2,...",
                        help="severity maps: comma-separated metric names (default off_rock_fraction, "
                        "stick_slip_severity, whirl_ratio, mean_rop, mse)")
    parser.add_argument("--x", default=None, metavar="FIELD", help="maps: the field on the horizontal axis")
    parser.add_argument("--title", default=None, help="figure title (default: from the saved metadata)")


def _run_plot_sweep(args: argparse.Namespace) -> int:
    plot_path = _check_figure_path(args.plot, "--plot")
    select = _parse_select(args.select)
    results = []
    for name in args.results:
        try:
            res = jd.SweepResult.load(name)
        except (OSError, ValueError, KeyError) as e:
            raise CLIError(f"{name}: {' '.join(str(e).split())}") from None
        if select:
            unknown = sorted(set(select) - set(res.dims))
            if unknown:
                raise CLIError(f"--select {', '.join(unknown)}: not swept in {name} (axes: {', '.join(res.dims)})")
            res = plots.select_sweep(res, **select)
        results.append(res)
    variables = [v.strip() for v in args.variables.split(",") if v.strip()]
    metrics = None if args.metrics is None else [m.strip() for m in args.metrics.split(",") if m.strip()]
    try:
        if len(results) == 1:
            files = _sweep_figures(results[0], plot_path, "--plot", variables=variables, x=args.x,
                                   metrics=metrics, title=args.title)
        else:
            if any(len(r.dims) != 1 for r in results):
                raise CLIError("several results are drawn as bifurcation diagrams and must each be 1-D "
                               f"(got axes {[list(r.dims) for r in results]}); use --select")
            _ensure_parent(plot_path, "--plot")
            fig = plots.bifurcation_panels(results, variables, title=args.title,
                                           layout=None if args.layout == "auto" else args.layout)
            _save_figure(fig, plot_path, "--plot")
            files = [plot_path]
    except (ValueError, TypeError) as e:
        raise CLIError(" ".join(str(e).split())) from None
    for f in files:
        print(f"wrote {f}")
    return 0 if files else 1


register(
    "plot-sweep",
    help="replot saved sweep results (regime and severity maps, bifurcation diagrams)",
    add_arguments=_plot_sweep_arguments,
    run=_run_plot_sweep,
    description="Draw the figures of sweep results saved with `jaxdrill sweep --out`: a 2-D result "
    "as a regime map and severity maps, 1-D results as bifurcation diagrams (two side by side or "
    "overlaid).",
)


# ------------------------------------------------------------------------------ optimise


def _parse_bounds(text: str, option: str) -> tuple[float, float]:
    lo, sep, hi = text.partition(":")
    try:
        lo_f, hi_f = float(lo), float(hi)
    except ValueError:
        raise CLIError(f"{option} expects LO:HI (numbers), got {text!r}") from None
    if not sep or not (math.isfinite(lo_f) and math.isfinite(hi_f) and lo_f < hi_f):
        raise CLIError(f"{option} expects LO:HI with LO < HI, got {text!r}")
    return lo_f, hi_f


def _optimise_arguments(parser: argparse.ArgumentParser) -> None:
    add_parameter_options(parser, default_preset="mitigation")
    g = parser.add_argument_group("schedule")
    g.add_argument("--max-changes", type=_positive_int("--max-changes"), default=3,
                   help="number of changes of the schedule, at most 3 (the field-manual rule; default 3)")
    g.add_argument("--stage", type=_positive_float("--stage"), default=150.0,
                   help="length of each stage in s (default 150); t1 = (changes + 1) stage + changes ramp")
    g.add_argument("--ramp", type=_positive_float("--ramp"), default=10.0, help="ramp duration in s (default 10)")
    g.add_argument("--rpm-bounds", default="10:80", metavar="LO:HI",
                   help="allowed rotary speeds, rev/min (default 10:80, the paper's range)")
    g.add_argument("--wob-max", type=_positive_float("--wob-max"), default=88.96e3,
                   help="mechanical WOB limit in N (default 88.96e3)")
    g.add_argument("--initial", choices=("paper", "constant"), default="paper",
                   help="first guess: the paper's shape (down to 20 rpm, back up to 40) or the start held "
                   "constant (default paper)")
    o = parser.add_argument_group("optimiser")
    o.add_argument("--steps", type=_checked_number(int, lambda v: v >= 0, ">= 0"), default=30,
                   help="Adam steps (default 30)")
    o.add_argument("--lr", type=_positive_float("--lr"), default=0.3,
                   help="learning rate in units of 10 rev/min, 10 kN, 10 s (default 0.3)")
    o.add_argument("--horizon", type=_positive_float("--horizon"), default=5.0,
                   help="differentiated seconds per segment (default 5; gradients blow up on longer ones)")
    o.add_argument("--window", type=_positive_float("--window"), default=2.5,
                   help="measured seconds per segment (default 2.5)")
    o.add_argument("--segments", type=_positive_int("--segments"), default=8,
                   help="segments per stage (default 8)")
    o.add_argument("--starts", type=_positive_int("--starts"), default=4, help="starts batched with vmap (default 4)")
    o.add_argument("--seed", type=int, default=0, help="random seed of the perturbed starts (default 0)")
    o.add_argument("--delta", type=_positive_float("--delta"), default=DEFAULT_DELTA,
                   help=f"smooth-contact width in m (default {DEFAULT_DELTA:g})")
    out = parser.add_argument_group("output")
    out.add_argument("--out", metavar="SCHEDULE.json", default=None,
                     help="write the best schedule (readable by jd.Schedule.load and `simulate --schedule`)")
    out.add_argument("--plot", metavar="SCHEDULE.png", default=None,
                     help="the best schedule replayed on the exact model: schedule on top, responses below")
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


def _run_optimise(args: argparse.Namespace) -> int:
    import jax

    if args.max_changes > 3:
        raise CLIError(f"--max-changes {args.max_changes}: at most 3 changes are allowed (the field-manual rule)")
    p, changes = parameters_from_args(args)
    rpm_bounds = _parse_bounds(args.rpm_bounds, "--rpm-bounds")
    plot_path = _check_figure_path(args.plot, "--plot") if args.plot else None
    out_path = Path(args.out) if args.out else None
    if out_path is not None:
        _ensure_parent(out_path, "--out")
    s0 = _initial_schedule(p, args, rpm_bounds)
    k = args.max_changes
    t1 = (k + 1) * args.stage + k * args.ramp
    start = time.perf_counter()
    try:
        res = jd.optimise_schedule(
            p, s0, t1=t1, steps=args.steps, lr=args.lr, horizon=args.horizon, window=args.window,
            segments=args.segments, n_starts=args.starts, key=jax.random.PRNGKey(args.seed), delta=args.delta,
            min_stage=min(20.0, 0.5 * args.stage),
            progress=not (args.quiet or args.json),
        )
    except ValueError as e:
        raise CLIError(" ".join(str(e).split())) from None
    best = res.best
    stages, traj = jd.replay_strategy(p, best, t1=t1, return_trajectory=True)
    wall = time.perf_counter() - start
    final = res.final
    record = {
        "command": [PROG] + list(args.argv),
        "jaxdrill_version": jd.__version__,
        "preset": args.preset,
        "changed": changes,
        "t1": t1,
        "initial": s0.to_dict(),
        "best": best.to_dict(),
        "best_index": res.best_index,
        "objective": final["objective"],
        "score": final["score"],
        "terms": final["terms"],
        "stages": stages,
        "history": np.asarray(res.history).tolist(),
        "settings": {k_: v for k_, v in res.settings.items() if k_ not in ("objective_kwargs", "replay_kwargs")},
        "wall_time_s": wall,
    }
    files = []
    if out_path is not None:
        doc = dict(best.to_dict(), kind="jaxdrill.Schedule", jaxdrill_version=jd.__version__,
                   objective=_jsonable({k_: record[k_] for k_ in ("command", "preset", "changed", "t1", "objective",
                                                                 "score", "terms", "stages", "settings")}))
        try:
            out_path.write_text(json.dumps(_jsonable(doc), indent=2, ensure_ascii=False), encoding="utf-8")
        except OSError as e:
            raise CLIError(f"--out {out_path}: cannot write: {e.strerror or e}") from None
        files.append(out_path)
    if plot_path is not None:
        _ensure_parent(plot_path, "--plot")
        fig = jd.plot_schedule(p, best, traj, stages=stages,
                               title=f"Optimised schedule, preset {args.preset}, exact contact")
        _save_figure(fig, plot_path, "--plot")
        files.append(plot_path)
    record["files"] = [str(f) for f in files]
    ok = all(st["result"] == 0 for st in stages)
    if args.json:
        print(json.dumps(_jsonable(record), indent=2, ensure_ascii=False))
    else:
        changed = ", ".join(f"{k_}={v:g}" if isinstance(v, float) else f"{k_}={v}" for k_, v in changes.items())
        print(f"jaxdrill {jd.__version__}: optimise from preset {args.preset}" + (f", changed {changed}" if changed else ""))
        print(f"  {k} changes, stages of {args.stage:g} s, ramps of {args.ramp:g} s, t1 = {t1:g} s; rpm in "
              f"{rpm_bounds[0]:g}..{rpm_bounds[1]:g}, W_ob <= {args.wob_max / 1e3:g} kN; wall time {wall:.1f} s")
        print(res.summary())
        print(f"best schedule (start {res.best_index}), replayed with exact contact:")
        print(_stage_table(stages))
        for f in files:
            print(f"wrote {f}")
    return 0 if ok else 1


register(
    "optimise",
    help="optimise an RPM/WOB schedule by gradient descent through the solver; validate on the exact model",
    add_arguments=_optimise_arguments,
    run=_run_optimise,
    description="Starting from the preset's operating point, optimise the levels and switch times of a "
    "schedule with at most --max-changes changes (Adam through the smooth-contact solver, several "
    "starts batched), replay the best one with exact contact and print each stage's critical "
    "vibrations. Exit code 1 if the replay failed.",
)


# ---------------------------------------------------------------------------------- main


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="Drill-string vibrations (axial-torsional-lateral "
                     "nonsmooth model) simulated with JAX and diffrax.")
    parser.add_argument("--version", action="version", version=f"{PROG} {jd.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, cmd in SUBCOMMANDS.items():
        sp = sub.add_parser(name, help=cmd.help, description=cmd.description or cmd.help)
        cmd.add_arguments(sp)
    return parser


def _warning_line(message, category, filename, lineno, file=None, line=None):
    # Package warnings (e.g. ROP <= 0) as one line each, without source excerpts.
    print(f"{PROG}: warning: {message}", file=sys.stderr if file is None else file)


def main(argv: list[str] | None = None) -> int:
    """Run the command line with `argv` (default `sys.argv[1:]`); returns the exit code."""
    matplotlib.use("Agg")  # figures are only written to files
    argv = list(sys.argv[1:] if argv is None else argv)
    old_showwarning = warnings.showwarning
    warnings.showwarning = _warning_line
    try:
        parser = _build_parser()
        args = parser.parse_args(argv)
        args.argv = argv
        return int(SUBCOMMANDS[args.command].run(args))
    except CLIError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except SystemExit as e:  # --help / --version
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    except BrokenPipeError:  # e.g. `jaxdrill simulate | head`: stop quietly
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return 141
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    finally:
        warnings.showwarning = old_showwarning


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
