"""What the subcommands share: the parser and the registry, the shared options, number
converters, and the JSON, figure and table helpers.

A subcommand module imports from here only; nothing here imports a subcommand, so the
modules can be read (and registered) one by one.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
from pathlib import Path
from typing import Callable

from matplotlib.figure import Figure

import jaxdrill as jd

from .. import plots
from ..analysis.regime import default_t_transient
from ..model import FIELD_INFO, TOP_DRIVE_INFO
from ..model.params import PIPE_SEGMENTS_MAX, START_STATES, STATIC_FIELDS, check_pipe_segments
from ..model.units import parse_quantity
from ..plots.style import run_title, sweep_title
from ..solve.settings import DEFAULT_MAX_STEPS, EXACT, SOLVERS, SolveSettings

__all__ = [
    "PROG", "DEFAULT_T1", "QUICK_T1", "DPI",
    "CLIError", "Parser", "Subcommand", "SUBCOMMANDS", "register",
    "add_parameter_options", "parameters_from_args", "field_assignment", "quantity", "record_head", "add_solver_options", "solve_settings", "settings_text",
    "checked_number", "positive_float", "nonneg_float", "positive_int", "transient",
    "jsonable", "flags", "fmt", "markdown_table", "number_list", "time_span", "stage_table", "preset_text", "run_title", "sweep_title",
    "figure_title", "check_figure_path", "add_mkdir_option", "output_path", "ensure_parent", "save_figure", "write_figures", "sweep_figures",
]

PROG = "jaxdrill"
DEFAULT_T1 = 200.0
QUICK_T1 = 20.0
DPI = 150


class CLIError(Exception):
    """A user error: printed as one line `jaxdrill: error: <message>`, exit code 2."""


class Parser(argparse.ArgumentParser):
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
"""The registry of the `jaxdrill` command: name -> `Subcommand`, in the order of
`jaxdrill --help` (filled by `register`)."""


def register(name: str, help: str, add_arguments, run, description: str | None = None) -> None:
    """Add (or replace) the subcommand `name`."""
    SUBCOMMANDS[name] = Subcommand(help=help, add_arguments=add_arguments, run=run, description=description)


# ------------------------------------------------------------------------ number options


def checked_number(cast, ok, need):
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


# `name` is not in the messages: argparse already prefixes them with the option.
def positive_float(name):
    return checked_number(float, lambda v: math.isfinite(v) and v > 0, "a finite number > 0")


def nonneg_float(name):
    return checked_number(float, lambda v: math.isfinite(v) and v >= 0, "a finite number >= 0")


def positive_int(name):
    return checked_number(int, lambda v: v > 0, "> 0")


def transient(t1: float, t_transient: float | None) -> float:
    """The classification window's start: `--t-transient`, default min(100, t1/2)
    (`jaxdrill.analysis.default_t_transient`, the package's one rule)."""
    tt = default_t_transient(t1, t_transient)
    if tt >= t1:
        raise CLIError(f"--t-transient ({tt:g} s) must be shorter than --t1 ({t1:g} s)")
    return tt


# ------------------------------------------------------------------------ shared options


def add_parameter_options(parser: argparse.ArgumentParser, *, default_preset: str = "normal") -> None:
    """`--preset NAME` (default `default_preset`), repeatable `--set FIELD=VALUE` and
    `--top-drive none|stiff|soft_speed|ztorque`: the options of `jaxdrill simulate`, `sweep`
    and `optimise` that build the drill string (docs/api/cli.md)."""
    parser.add_argument(
        "--preset", default=default_preset, choices=sorted(jd.presets), metavar="NAME",
        help=f"named operating point ({', '.join(sorted(jd.presets))}; default {default_preset})",
    )
    parser.add_argument(
        "--set", dest="set", action="append", default=[], metavar="FIELD=VALUE",
        help="change one DrillString field (repeatable, each field once), SI units and rpm in rev/min, "
        "or with a unit suffix: --set rpm=45 --set wob=66.72kN (or 15klbf) --set l_dp=5000ft "
        "(`jaxdrill params` lists fields, units and suffixes); the top drive's k_p, k_i, j_td, t_max (z, tau_hp, tau_lp: ztorque) "
        "(e.g. --set k_p=2000 or --set t_max=40kNm) need --top-drive",
    )
    parser.add_argument(
        "--top-drive", dest="top_drive", choices=("none", "stiff", "soft_speed", "ztorque"), default="none",
        help="the table drive (docs/model.md section 9): none = the paper's prescribed speed (default); stiff = "
        "a stiff PI speed loop (k_p = 50 Z, k_i = 5 J_td); soft_speed = impedance-matched (k_p = Z, k_i = J_td k_t/J), "
        "for the string as --set changes it; ztorque = the stiff PI on a set-point corrected by the pipe torque's "
        "fluctuation over the impedance Z (after Dwars); --set k_p=..., k_i=..., tau_hp=... then change its fields",
    )


def field_assignment(item: str, option: str, known, form: str, what: str) -> tuple[str, str]:
    """`FIELD=VALUE` of a repeatable option, split and checked: `form` is the expected shape
    (for the message), `known` the accepted field names, `what` names them. An unknown name
    gets a "did you mean" hint."""
    name, sep, value = item.partition("=")
    name, value = name.strip(), value.strip()
    if not sep or not name or not value:
        raise CLIError(f"{option} expects {form}, got {item!r}")
    if name not in known:
        import difflib

        close = difflib.get_close_matches(name, list(known), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise CLIError(f"{option} {item}: {name!r} is not {what}{hint}; known fields: {', '.join(sorted(known))}")
    return name, value


def _parse_set(items: list[str]) -> dict:
    known = sorted(FIELD_INFO) + sorted(STATIC_FIELDS) + ["pipe_segments"]
    changes: dict = {}
    given: dict = {}
    for item in items:
        name, value = field_assignment(item, "--set", known, "FIELD=VALUE (e.g. --set rpm=45)",
                                       "a DrillString field")
        if name in given:
            raise CLIError(f"--set {item}: {name} is already set by --set {given[name]}; give each field once")
        given[name] = item
        if name in STATIC_FIELDS:  # lateral_stiffness, start: a name, checked by DrillString
            changes[name] = value
            continue
        if name == "pipe_segments":  # an integer count (docs/model.md section 10)
            try:
                changes[name] = check_pipe_segments(int(value))
            except ValueError:
                raise CLIError(f"--set {item}: pipe_segments must be an integer 0..{PIPE_SEGMENTS_MAX} (0: the "
                               "paper's lumped pipe; N >= 1: N segments)") from None
            continue
        changes[name] = quantity(name, value, f"--set {item}")
    return changes


def quantity(name: str, text: str, option: str) -> float:
    """`text` with an optional unit suffix (`66.72kN`, `5000ft`, `45rpm`) in the model's unit
    of the field `name` (`jaxdrill.model.units.parse_quantity`); errors name `option`."""
    try:
        return parse_quantity(name, text)
    except ValueError as e:
        raise CLIError(f"{option}: {str(e).rstrip('.')}") from None


def record_head(args: argparse.Namespace, changes: dict, p=None) -> dict:
    """The first entries of every subcommand's JSON record: the command, the version, the
    preset and its changes (and the parameters, when `p` is given)."""
    head = {"command": [PROG] + list(args.argv), "jaxdrill_version": jd.__version__, "preset": args.preset,
            "changed": changes}
    if p is not None:
        head["parameters"] = p.to_dict()
    return head


def parameters_from_args(args: argparse.Namespace):
    """The `DrillString` of `--preset` with the `--set` changes; returns (p, changes).
    Invalid values raise `CLIError` with the package's message."""
    changes = _parse_set(args.set)
    drive = getattr(args, "top_drive", None) or "none"
    td_changes = {k: v for k, v in changes.items() if k in TOP_DRIVE_INFO}
    if td_changes and drive == "none":
        raise CLIError(f"--set {', '.join(sorted(td_changes))}: fields of the top drive; choose one with "
                       "--top-drive stiff|soft_speed (the preset's table speed is prescribed)")
    try:
        p = jd.presets[args.preset]
        p = p.replace(**{k: v for k, v in changes.items() if k not in TOP_DRIVE_INFO})
        if drive != "none":  # the named tuning for the string as changed, then its own --set fields
            p = p.replace(top_drive=getattr(jd.TopDrive, drive)(p), **td_changes)
    except ValueError as e:
        shown = " ".join(f"--set {item}" for item in args.set)
        raise CLIError(f"{shown}: {e}") from None
    if drive != "none":
        changes = dict(changes, top_drive=drive)
    return p, changes


def add_solver_options(parser: argparse.ArgumentParser, default: SolveSettings = EXACT,
                       title: str = "solver") -> None:
    """`--contact --delta --solver --rtol --atol --max-steps`: the fields of a
    `SolveSettings`, each defaulting to `default`'s (shown in the help)."""
    d = default.to_dict()
    g = parser.add_argument_group(title)
    g.add_argument("--contact", choices=("exact", "smooth"), default=None,
                   help=f"contact law: exact switching or smooth surrogate (default {d['contact']})")
    g.add_argument("--delta", type=positive_float("--delta"), default=None,
                   help=f"smooth-contact width in m (default {d['delta']:g})")
    g.add_argument("--solver", choices=sorted(SOLVERS), default=None,
                   help=f"diffrax solver (default {d['solver'].lower()})")
    g.add_argument("--rtol", type=positive_float("--rtol"), default=None, help=f"relative tolerance (default {d['rtol']:g})")
    g.add_argument("--atol", type=positive_float("--atol"), default=None, help=f"absolute tolerance (default {d['atol']:g})")
    g.add_argument("--max-steps", type=positive_int("--max-steps"), default=None,
                   help=f"step budget of one solve (default automatic: {DEFAULT_MAX_STEPS} for a forward run, "
                   "400 per simulated second + 2000 for a differentiated one)")


def add_start_option(parser: argparse.ArgumentParser) -> None:
    """`--start steady|wall|rest`: the named start state of docs/model.md section 5."""
    parser.add_argument("--start", choices=START_STATES, default=None,
                        help="start state (docs/model.md section 5): steady drilling, collars on the wall whirling "
                        "backward, or the string at rest (default: the preset's own start); the model is "
                        "multistable, so the start can decide the regime")


def settings_text(s: SolveSettings) -> str:
    """One line of a run's solver choices, for the text summaries."""
    d = s.to_dict()
    return f"contact {d['contact']}, solver {d['solver'].lower()} (rtol {d['rtol']:g}, atol {d['atol']:g})"


def solve_settings(args: argparse.Namespace, default: SolveSettings = EXACT) -> SolveSettings:
    """The `SolveSettings` of the command line: `default` with the options of
    `add_solver_options` that were given. Every subcommand reads its solver choices here
    and only here (demo declares none: the package defaults). An invalid combination
    raises `CLIError` with `SolveSettings`' message."""
    given = {k: getattr(args, k) for k in ("contact", "delta", "solver", "rtol", "atol", "max_steps")
             if getattr(args, k, None) is not None}
    try:
        return default.replace(**given)
    except ValueError as e:
        raise CLIError(" ".join(str(e).split())) from None


# -------------------------------------------------------------------------------- output


def jsonable(v):
    """Plain JSON values; non-finite floats (e.g. MSE = inf when ROP = 0) become null."""
    if isinstance(v, dict):
        return {k: jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def flags(regime) -> dict:
    """The regime's four flags as plain booleans (JSON records)."""
    return {k: bool(getattr(regime, k)) for k in ("bit_bounce", "stick_slip", "whirl", "backward_whirl")}


def fmt(v, spec):
    """`format(v, spec)`, or "n/a" for a missing or non-finite value (table cells)."""
    return "n/a" if v is None or not math.isfinite(v) else format(v, spec)


def markdown_table(head, rows: list[list[str]]) -> str:
    """A Markdown table with left-aligned columns as wide as their longest cell."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]

    def line(cells):
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths)) + " |"

    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(head), sep] + [line(r) for r in rows])


def number_list(values, digits: int) -> str:
    """`values` as "[a, b, c]" with at most `digits` decimals each (trailing zeros dropped),
    for text summaries: [35.36, 20, 40.5], not [35.359571449231126, 20.0, 40.5]."""
    import numpy as np

    return "[" + ", ".join(_short(float(v), digits) for v in np.ravel(np.asarray(values, dtype=float))) + "]"


def _short(v: float, digits: int) -> str:
    if not math.isfinite(v):
        return "n/a"
    text = f"{v:.{digits}f}"
    text = text.rstrip("0").rstrip(".") if "." in text else text
    return "0" if text in ("-0", "") else text


def time_span(a: float, b: float, digits: int = 1) -> str:
    """A time interval in s as "a-b" with `digits` decimals ("0.0-40.9", "100.0-140.9")."""
    return f"{a:.{digits}f}-{b:.{digits}f}"


def stage_table(stages) -> str:
    """Per-stage critical vibrations as a Markdown table (`replay_strategy`'s `Stage`
    records); times to 0.1 s."""
    head = ("stage", "t (s)", "window (s)", "rpm", "wob (kN)", "off-rock %", "wall %", "whirl ratio",
            "stuck %", "severity", "ROP (m/h)")
    rows = []
    for st in stages:
        m = st.regime.metrics
        rows.append([str(st.index), time_span(st.t_start, st.t_end), time_span(*st.window), f"{st.rpm:.2f}",
                     f"{st.wob / 1e3:.2f}", fmt(100 * m["off_rock_fraction"], ".1f"),
                     fmt(100 * m["wall_contact_fraction"], ".1f"), fmt(m["whirl_ratio"], "+.3f"),
                     fmt(100 * m["stuck_fraction"], ".1f"), fmt(m["stick_slip_severity"], ".3f"),
                     fmt(3600 * m["mean_rop"], ".2f")])
    return markdown_table(head, rows)


def preset_text(preset: str, changes: dict, joiner: str = " + ") -> str:
    """`preset` and the `--set` changes, e.g. "normal + rpm=45, wob=66720" (titles) or,
    with `joiner=", changed "`, "normal, changed rpm=45" (summaries); `preset` alone
    without changes."""
    if not changes:
        return preset
    return preset + joiner + ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                                       for k, v in changes.items())


def figure_title(preset: str, changes: dict, p) -> str:
    """The title of one run's figures: preset, changes and operating point."""
    return f"{preset_text(preset, changes)}: {run_title(p)}"


def check_figure_path(path: str, option: str) -> Path:
    """`path` as a `Path` if matplotlib can write its format (checked before any solve)."""
    out = Path(path)
    ext = out.suffix.lstrip(".").lower()
    supported = Figure().canvas.get_supported_filetypes()
    if ext not in supported:
        raise CLIError(f"{option} {path}: unsupported figure format {ext or '(none)'!r}; use one of {', '.join(sorted(supported))}")
    return out


def add_mkdir_option(parser) -> None:
    """`--mkdir`: create missing output folders (without it, a missing folder is an error)."""
    parser.add_argument("--mkdir", action="store_true",
                        help="create the folders of the output files if missing (default: a missing folder is an error)")


def output_path(text: str, option: str, mkdir: bool = False, *, suffix: str | None = None,
                figure: bool = False) -> Path:
    """The output file of `option`, checked before anything is computed: `suffix` appended
    if missing, a format matplotlib writes (`figure=True`), not an existing directory, its
    folder present (created with `mkdir`) and writable. Errors are `CLIError`s naming the
    option, the path and the cause."""
    if text.endswith(("/", os.sep)) or Path(text).is_dir():
        example = Path(text) / ("out" + (suffix or (".png" if figure else "")))
        raise CLIError(f"{option} {text}: is a directory; name a file in it, e.g. {example}")
    path = Path(text if suffix is None or text.endswith(suffix) else text + suffix)
    if figure:
        check_figure_path(str(path), option)
    folder = path.parent
    if not folder.exists():
        if not mkdir:
            raise CLIError(f"{option} {path}: folder {folder} does not exist (create it, or pass --mkdir)")
        ensure_parent(path, option)
    elif not folder.is_dir():
        raise CLIError(f"{option} {path}: {folder} is not a folder")
    probe = folder / f".{path.name}.probe{os.getpid()}"
    try:
        probe.touch()
        probe.unlink()
    except OSError as e:
        raise CLIError(f"{option} {path}: cannot write in {folder}: {e.strerror or e}") from None
    return path


def ensure_parent(path: Path, option: str) -> None:
    """Create `path`'s folder; a failure is a user error naming `option`."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise CLIError(f"{option} {path}: cannot create folder {path.parent}: {e.strerror or e}") from None


def save_figure(fig, path: Path, option: str) -> None:
    try:
        fig.savefig(path, dpi=DPI)
    except OSError as e:
        raise CLIError(f"{option} {path}: cannot write: {e.strerror or e}") from None


def write_figures(traj, p, regime, t_transient, phase_path: Path, time_path: Path,
                  title: str, option: str) -> list[Path]:
    """Phase portraits to `phase_path`, time histories to `time_path`."""
    ensure_parent(phase_path, option)
    ensure_parent(time_path, option)
    try:
        phase = plots.phase_portraits(traj, p, t_transient=t_transient, regime=regime, title=title)
        history = plots.time_histories(traj, p, t_transient=t_transient, regime=regime, title=title)
    except ValueError as e:  # nothing finite to draw: the solve failed early
        print(f"{PROG}: warning: {option}: figures not written: {e}", file=sys.stderr)
        return []
    save_figure(phase, phase_path, option)
    save_figure(history, time_path, option)
    return [phase_path, time_path]


def _severity_path(path: Path) -> Path:
    """`map.png` -> `map_severity.png`."""
    return path.with_name(f"{path.stem}_severity{path.suffix}")


def sweep_figures(res, path: Path, option: str, what: str = "", variables=("z", "phi_dot", "r"),
                  x=None, y=None, metrics=None, title=None, extrema="both") -> list:
    """The figures of one sweep result (`sweep --plot`, `plot-sweep`): regime and severity
    maps (2-D) or bifurcation panels (1-D; `extrema` as in `plots.bifurcation`, `metrics`
    as rows under them); a warning and no figure for other shapes."""
    ensure_parent(path, option)
    prefix = f" of {what}" if what else ""
    if len(res.dims) == 2:
        kw = {} if metrics is None else {"metrics": metrics}
        fig_map = plots.regime_map(res, x=x, y=y, title=title or sweep_title(res, "Regime map" + prefix))
        fig_sev = plots.severity_maps(res, x=x, y=y, title=title or sweep_title(res, "Severity maps" + prefix), **kw)
        save_figure(fig_map, path, option)
        sev = _severity_path(path)
        save_figure(fig_sev, sev, option)
        return [path, sev]
    if len(res.dims) == 1:
        fig = plots.bifurcation_panels(res, variables, title=title or sweep_title(res, "Bifurcation diagrams" + prefix),
                                       extrema=extrema, metrics=metrics or ())
        save_figure(fig, path, option)
        return [path]
    print(f"{PROG}: warning: {option}: figures need a 1-D or 2-D grid, got {len(res.dims)} axes; none written",
          file=sys.stderr)
    return []
