"""`jaxdrill sweep`: a grid of operating points, regime counts, a saved (resumable) result
and its maps or bifurcation diagrams."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

import jaxdrill as jd

from ..model import FIELD_INFO
from ..analysis import REGIME_NAMES
from ..sweeps.parts import parse_part
from .common import (
    DEFAULT_T1, PROG, CLIError, add_mkdir_option, add_parameter_options, add_solver_options, add_start_option, jsonable,
    nonneg_float, output_path, parameters_from_args, positive_float, positive_int, preset_text, quantity,
    register, field_assignment, record_head, settings_text, solve_settings, sweep_figures, transient,
)


def _parse_grid(items: list[str]) -> dict[str, np.ndarray]:
    """`--grid FIELD=START:STOP:N` (N values, np.linspace) or `FIELD=v1,v2,...`, values in the
    model's units (SI, rpm in rev/min) or with unit suffixes (`wob=10kN:100kN:64`,
    `l_dp=3000ft,5000ft`), repeatable; the grid is their Cartesian product, in the order given."""
    grid: dict[str, np.ndarray] = {}
    for item in items:
        name, spec = field_assignment(item, "--grid", FIELD_INFO,
                                      "FIELD=START:STOP:N or FIELD=v1,v2,... (e.g. --grid rpm=10:80:64)",
                                      "a numeric DrillString field")
        if name in grid:
            raise CLIError(f"--grid {item}: {name} is already swept by an earlier --grid")
        option = f"--grid {item}"
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) != 3:
                raise CLIError(f"{option}: a range is START:STOP:N (three parts), got {len(parts)}")
            start, stop = quantity(name, parts[0], option), quantity(name, parts[1], option)
            try:
                n = int(parts[2])
            except ValueError:
                raise CLIError(f"{option}: N must be an integer number of values, got {parts[2]!r}") from None
            if n < 1:
                raise CLIError(f"{option}: N must be >= 1, got {n}")
            values = np.linspace(start, stop, n)
        else:
            values = np.array([quantity(name, v, option) for v in spec.split(",")])
        grid[name] = values
    if not grid:
        raise CLIError("--grid is required (e.g. --grid rpm=10:80:64 --grid wob=10e3:100e3:64)")
    return grid


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_parameter_options(parser)
    add_start_option(parser)
    g = parser.add_argument_group("grid")
    g.add_argument("--grid", action="append", default=[], metavar="FIELD=START:STOP:N",
                   help="swept field: N values from START to STOP, or FIELD=v1,v2,... (SI, rpm in rev/min, or "
                   "with unit suffixes: wob=10kN:100kN:64, l_dp=3000ft,5000ft; repeatable: the grid is the "
                   "Cartesian product)")
    g.add_argument("--t1", type=positive_float("--t1"), default=DEFAULT_T1,
                   help=f"simulated time per point in s (default {DEFAULT_T1:g})")
    g.add_argument("--t-transient", type=nonneg_float("--t-transient"), default=None,
                   help="start of the classification window, s (default min(100, t1/2))")
    g.add_argument("--save-dt", type=positive_float("--save-dt"), default=0.01,
                   help="spacing of the classification window's save grid in s (default 0.01)")
    g.add_argument("--mode", choices=("reset", "continue"), default="reset",
                   help="reset: every point from the start state (--start, default the preset's own); continue: "
                   "walk --axis, the first point from that start and each next one from the previous point's "
                   "final state (default reset)")
    g.add_argument("--axis", metavar="FIELD", default=None,
                   help="the field walked in continue mode (default the only one of a 1-D grid)")
    g.add_argument("--reverse", action="store_true", help="walk --axis backwards (e.g. a down-sweep)")
    g.add_argument("--chunk-size", type=positive_int("--chunk-size"), default=None,
                   help="points per compiled call (default on the CPU 1024 for the native and refill engines, "
                   "128 for vmap and continue mode)")
    g.add_argument("--engine", choices=("auto", "native", "refill", "vmap"), default="auto",
                   help="auto (default): the native kernel where it can run the sweep (reset mode, Tsit5, CPU "
                   "devices, a C++ compiler), else refill, else vmap (continue mode: vmap), with a warning where "
                   "the native kernel cannot run here (`jaxdrill info` says why) or has no kernel for --lanes "
                   "(the header and the report name the engine that ran and why); native: the compiled CPU kernel; refill: pure-JAX lanes that take the next point "
                   "when theirs finishes (any explicit Runge-Kutta solver, any device); vmap: vmap of diffrax "
                   "solves (any solver, continue mode)")
    g.add_argument("--lanes", type=positive_int("--lanes"), default=None,
                   help="lanes per device: the native kernel's SIMD lanes (4, 8, 16 or 32, a multiple of the "
                   "CPU's vector width; default one native vector) or the refill engine's (default about half a "
                   "device's points, 8-64)")
    g.add_argument("--order", choices=("given", "pilot"), default="given",
                   help="pilot: group points of similar step counts into chunks (default given)")
    add_solver_options(parser)
    c = parser.add_argument_group("cluster (docs/cluster.md)")
    c.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run the chunks on a Dask cluster: the scheduler's address (tcp://host:8786) or its "
                   "scheduler file (JSON); needs pip install 'jaxdrill[dask]'; --out must be a path every "
                   "worker can reach")
    c.add_argument("--part", metavar="K/N", default=None,
                   help="compute only part K of N (K = 0..N-1), e.g. --part $SLURM_ARRAY_TASK_ID/"
                   "$SLURM_ARRAY_TASK_COUNT in a job array; join the parts with `jaxdrill merge`")
    out = parser.add_argument_group("output")
    out.add_argument("--out", metavar="MAP.npz", default=None,
                     help="save the result (.npz with JSON metadata); finished chunks are kept in "
                     "MAP.npz.parts/ so an interrupted run resumes when rerun")
    out.add_argument("--overwrite", action="store_true", help="replace an --out file of a different sweep")
    out.add_argument("--plot", metavar="MAP.png", default=None,
                     help="2-D grid: regime map to MAP.png and severity maps to MAP_severity.png; "
                     "1-D grid: bifurcation diagrams (z, phi_dot, r) to MAP.png")
    add_mkdir_option(out)
    out.add_argument("--json", action="store_true", help="print one JSON object instead of the text summary")
    out.add_argument("--quiet", action="store_true",
                     help="no progress (default: a header and a bar on a terminal, a line every 10 %% or 10 s "
                     "otherwise, on stderr)")


def _regime_counts(res) -> dict:
    codes = res.regime_code
    return {REGIME_NAMES[k]: int(np.sum(codes == k)) for k in sorted(REGIME_NAMES)}


def _sweep_error(e: Exception) -> CLIError:
    # The package names keyword arguments; the command line names options.
    msg = " ".join(str(e).split())
    for a, b in (("Pass overwrite=True", "Pass --overwrite"), ("pass overwrite=True", "pass --overwrite"),
                 ("unless `overwrite=True`", "unless --overwrite"), ("`save_dt`", "--save-dt"),
                 ("`chunk_size`", "--chunk-size"), ("`lanes`", "--lanes"), ("`t1`", "--t1"),
                 ("`part`=", "--part "), ("`part`", "--part"), ("pass out='map.npz'", "pass --out MAP.npz"),
                 (" or a smaller `n_peaks`", "")):
        msg = msg.replace(a, b)
    return CLIError(msg)


@contextlib.contextmanager
def _client(address: str | None):
    """A `dask.distributed.Client` of the scheduler at `address` (or of a scheduler file),
    closed afterwards; None without `--scheduler`."""
    if address is None:
        yield None
        return
    try:
        import distributed
    except ImportError:
        raise CLIError("--scheduler needs dask.distributed: pip install 'jaxdrill[dask]'") from None
    kw = {"scheduler_file": address} if os.path.isfile(address) else {"address": address}
    try:
        client = distributed.Client(timeout="30s", **kw)
    except (OSError, ValueError, TimeoutError) as e:
        raise CLIError(f"--scheduler {address}: cannot connect to a Dask scheduler: {' '.join(str(e).split())}") from None
    with client:
        yield client


class _Request(NamedTuple):
    """A sweep's arguments, checked and converted."""

    p: jd.DrillString
    changes: dict
    grid: dict
    axis: str | None
    t_transient: float
    plot_path: Path | None
    out_path: Path | None
    out_mtime: int | None  # of an --out file there before the run (None: none)
    part: tuple[int, int] | None
    settings: jd.SolveSettings


def _request(args: argparse.Namespace) -> _Request:
    """The command line's sweep, checked; `CLIError` naming the option otherwise."""
    p, changes = parameters_from_args(args)
    if args.start is not None:
        p = p.replace(start=args.start)
    grid = _parse_grid(args.grid)
    both = sorted(set(grid) & set(changes))
    if both:
        raise CLIError(f"{', '.join(both)} given both to --set and to --grid; choose one")
    t_tr = transient(args.t1, args.t_transient)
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
    plot_path = output_path(args.plot, "--plot", args.mkdir, figure=True) if args.plot else None
    out_path = output_path(args.out, "--out", args.mkdir, suffix=".npz") if args.out else None
    out_mtime = out_path.stat().st_mtime_ns if out_path is not None and out_path.exists() else None
    try:
        part = None if args.part is None else parse_part(args.part)
    except ValueError as e:
        raise CLIError(str(e).rstrip(".")) from None
    return _Request(p, changes, grid, axis, t_tr, plot_path, out_path, out_mtime, part, solve_settings(args))


def _run_sweep(args: argparse.Namespace, req: _Request):
    """`jd.sweep` of the request, its errors as `CLIError` in the options' names."""
    try:
        with _client(args.scheduler) as client:
            return jd.sweep(
                req.p, req.grid, t1=args.t1, t_transient=req.t_transient, mode=args.mode, axis=req.axis,
                reverse=args.reverse, chunk_size=args.chunk_size,
                engine=None if args.engine == "auto" else args.engine, lanes=args.lanes, out=req.out_path,
                overwrite=args.overwrite, progress=False if args.quiet else None, order=args.order,
                settings=req.settings, save_dt=args.save_dt, part=req.part, client=client,
            )
    except (ValueError, TypeError) as e:
        raise _sweep_error(e) from None
    except OSError as e:  # writing --out or its chunks (the message names the file)
        raise CLIError(f"--out: {e.strerror or e}") from None
    except KeyboardInterrupt:
        if req.out_path is not None:
            print(f"{PROG}: finished chunks are kept in {req.out_path}.parts/; rerun the same command to resume",
                  file=sys.stderr)
        raise


def _files(args: argparse.Namespace, req: _Request, res) -> tuple[list, bool]:
    """The files written (the result, the figures) and whether the result was read from a
    finished --out of the same sweep (`jd.sweep` then computes nothing)."""
    out = req.out_path
    reused = req.out_mtime is not None and out.exists() and out.stat().st_mtime_ns == req.out_mtime
    files = [out] if out is not None and not reused else []
    if req.plot_path is not None:
        files += sweep_figures(res, req.plot_path, "--plot", what=preset_text(args.preset, req.changes))
    return files, reused


def _json_report(args: argparse.Namespace, req: _Request, res, files: list, reused: bool, wall: float) -> None:
    meta = res.meta
    record = {
        **record_head(args, req.changes, req.p),
        "dims": list(res.dims),
        "shape": list(res.shape),
        "coords": {k: np.asarray(v).tolist() for k, v in res.coords.items()},
        "mode": args.mode,
        "start": req.p.start,
        "axis": req.axis,
        "reverse": args.reverse,
        "order": args.order,
        "chunk_size": args.chunk_size,
        "t1": args.t1,
        "t_transient": req.t_transient,
        "save_dt": args.save_dt,
        "solver": req.settings.to_dict(),
        "engine": meta["config"].get("engine"),
        "engine_reason": meta["config"].get("engine_reason"),
        "lanes": meta["config"].get("lanes"),
        "part": list(req.part) if req.part is not None else None,
        "scheduler": args.scheduler,
        "regime_counts": _regime_counts(res),
        "failed_points": int(np.sum(res.failed)),
        "result_codes": {str(int(c)): int(np.sum(res.result == c)) for c in np.unique(res.result)},
        "timing": meta.get("timing", {}),
        "lane_efficiency": meta.get("lane_efficiency"),
        "resumed_chunks": meta.get("resumed_chunks", 0),
        "reused_result": reused,
        "wall_time_s": wall,
        "out": str(req.out_path) if req.out_path is not None else None,
        "files": [str(f) for f in files],
    }
    print(json.dumps(jsonable(record), indent=2, ensure_ascii=False))


def _start_text(args: argparse.Namespace, req: _Request) -> str:
    """The header's one mention of where the points start."""
    if args.mode == "continue":
        return f"first point from the {req.p.start} start, each next from the previous point's final state"
    return f"every point from the {req.p.start} start"


def _text_report(args: argparse.Namespace, req: _Request, res, files: list, reused: bool) -> None:
    print(f"jaxdrill {jd.__version__}: sweep of preset {preset_text(args.preset, req.changes, ', changed ')}, "
          f"{_start_text(args, req)}")
    walk = f", walking {req.axis}{' backwards' if args.reverse else ''}" if args.mode == "continue" else ""
    print(f"  {settings_text(req.settings)}, engine {res.meta['config'].get('engine')}, "
          f"chunks of {args.chunk_size or 'default size'}, order {args.order}{walk}")
    if res.meta["config"].get("engine_reason"):
        print(f"  engine chosen automatically: {res.meta['config']['engine_reason']}")
    print(res.summary())
    if req.part is not None:
        k, n = req.part
        print(f"  part {k}/{n}: {int(np.sum(res.computed))} of {res.computed.size} points; "
              f"join the {n} parts with `{PROG} merge PARTS... --out FILE`")
    if reused:
        print(f"  (the finished result of this sweep was read from {req.out_path}: nothing computed; "
              "timing above is from its run)")
    elif resumed := res.meta.get("resumed_chunks", 0):
        print(f"  resumed: {resumed} finished chunks read from {req.out_path}.parts/")
    for f in files:
        print(f"wrote {f}")


def run(args: argparse.Namespace) -> int:
    """Arguments -> sweep -> files -> report; exit code 1 where some point failed."""
    req = _request(args)
    start = time.perf_counter()
    res = _run_sweep(args, req)
    wall = time.perf_counter() - start
    files, reused = _files(args, req, res)
    if args.json:
        _json_report(args, req, res, files, reused, wall)
    else:
        _text_report(args, req, res, files, reused)
    return 0 if int(np.sum(res.failed)) == 0 else 1


register(
    "sweep",
    help="simulate a grid of operating points; regime counts, saved result, maps or bifurcation diagrams",
    add_arguments=add_arguments,
    run=run,
    description="Simulate every point of the Cartesian product of the --grid values in compiled chunks "
    "(by default on the native kernel where it runs here, else on the pure-JAX refill engine: --engine), "
    "each from the start state (--start, default the preset's own), classify each point's critical "
    "vibrations after the transient and print the regime counts. Exit code 1 if some point's solve failed "
    "(its code is in the result).",
)
