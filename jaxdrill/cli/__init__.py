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
jaxdrill sweep ... --scheduler tcp://host:8786 --out /shared/map.npz   # chunks on a Dask cluster
jaxdrill sweep ... --part 0/4 --out map.part0.npz      # part 0 of 4 (a job array task)
jaxdrill merge map.part*.npz --out map.npz              # the 4 parts joined
jaxdrill optimise --preset mitigation --max-changes 3 --out schedule.json --plot schedule.png
jaxdrill simulate --schedule schedule.json              # replay it, per-stage summary
jaxdrill info [--json]                  # versions, JAX devices, $XLA_FLAGS, the native kernel's status
```

Subcommands live in `SUBCOMMANDS` (name -> `Subcommand`); a new one is a function that
adds its options to an `argparse` parser and a function `run(args) -> int`, registered
with `register(...)`. The helpers in `jaxdrill.cli.common` (`add_parameter_options`,
`parameters_from_args`, `add_solver_options`, `solve_settings`, `CLIError`, ...) are
meant to be shared by them; each of the built-in subcommands is one module of this
package (`simulate`, `demo`, `sweep`, `merge`, `plot_sweep`, `optimise`, `info`: params,
presets and info).

Exit codes: 0 success; 1 a run failed (solver result code not 0); 2 bad arguments (one
line `jaxdrill: error: ...` on stderr, no traceback).
"""

from __future__ import annotations

import os
import sys
import warnings

import matplotlib

import jaxdrill as jd

from .common import PROG, Parser
from .common import CLIError as CLIError
from .common import SUBCOMMANDS as SUBCOMMANDS
from .common import Subcommand as Subcommand
from .common import add_parameter_options as add_parameter_options
from .common import add_solver_options as add_solver_options
from .common import parameters_from_args as parameters_from_args
from .common import register as register
from .common import solve_settings as solve_settings

# Importing a subcommand module registers it; this order is the order of `jaxdrill --help`.
from . import simulate, demo, sweep, merge, plot_sweep, optimise, info  # noqa: F401

__all__ = [
    "main", "Subcommand", "SUBCOMMANDS", "register", "CLIError",
    "add_parameter_options", "parameters_from_args", "add_solver_options", "solve_settings",
]


def _build_parser() -> Parser:
    parser = Parser(prog=PROG, description="Drill-string vibrations (axial-torsional-lateral "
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
