"""Shared plumbing of the `experiments/` scripts (rebuilding Figs. 5-11 of the paper).

Every script:

- parses the same options (`parse_args`): `--full` for the paper-like resolution (default:
  a small resolution that runs in a minute or two on 2 CPU cores), `--out DIR` (default
  `experiments/out/`), `--t1` and `--t-transient` to override the horizon and the start of
  the classification window, `--points N` to override the number of points per swept axis,
  `--recompute` to ignore a finished result already on disk;
- runs its sweeps through `run_sweep`, which writes the result with `jd.sweep(..., out=...)`
  (so an interrupted `--full` run resumes where it stopped and a rerun with the same
  settings only re-plots), prints `SweepResult.summary()` and the regimes along the swept
  axis;
- saves its figure with `save_figure`.

Import this module *before* `jaxdrill`: it asks XLA for one CPU device per core (at most 2
by default, `--devices N` to change), so that `jd.sweep` shards each chunk across them.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
import sys
import time

# One host device per core, before JAX is imported (ignored on GPU back ends).
_N_DEV = os.environ.get("JAXDRILL_EXPERIMENT_DEVICES")
if _N_DEV is None:
    for i, a in enumerate(sys.argv):
        if a == "--devices" and i + 1 < len(sys.argv):
            _N_DEV = sys.argv[i + 1]
        elif a.startswith("--devices="):
            _N_DEV = a.split("=", 1)[1]
if _N_DEV is None:
    _N_DEV = str(max(1, min(2, os.cpu_count() or 1)))
if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={int(_N_DEV)}"
    ).strip()
os.environ.setdefault("MPLBACKEND", "Agg")

import jax  # noqa: E402
import numpy as np  # noqa: E402

import jaxdrill as jd  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
DEFAULT_OUT = HERE / "out"

# Section 4 of the paper (Table 3 and the text), SI units.
WOB_LOW = 22.24e3  # N, Figs. 5, 6, 9, 10
WOB_HIGH_LENGTH = 67.72e3  # N, Figs. 7, 8 (as printed in section 4.1)
WOB_HIGH_RPM = 66.72e3  # N, Fig. 11 (as printed in section 4.2)
RPM_TABLE3 = 30.0  # rev/min (= π rad/s; docs/model.md section 3 item 9)
D_WELL_26IN = 26 * 0.0254  # m (0.6604)

# Units used to print and label the swept axes.
_AXIS_UNITS = {"l_dp": (1.0, "m"), "rpm": (1.0, "rpm"), "d_well": (1 / 0.0254, "in"), "wob": (1e-3, "kN")}


def table3(**changes) -> jd.DrillString:
    """The base drill string of the paper's parametric analysis (section 4, Table 3):
    docs/model.md's defaults (e_o = 0.0127 m, D_w = 0.381 m, l_BHA = 300 m, ...) at 30 rpm and
    W_ob = 22.24 kN, with `changes` applied."""
    fields = dict(rpm=RPM_TABLE3, wob=WOB_LOW, e_o=0.0127, d_well=0.381)
    fields.update(changes)
    return jd.DrillString(**fields)


@dataclasses.dataclass
class Resolution:
    points: int
    t1: float
    t_transient: float


def parse_args(description: str, *, small: Resolution, full: Resolution, extra=None, argv=None) -> argparse.Namespace:
    """Options shared by every script; `args.res` is the chosen `Resolution` (with
    `--points`, `--t1`, `--t-transient` applied) and `args.tag` is "full" or "small".
    `extra(parser)` may add script-specific options."""
    ap = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    if extra is not None:
        extra(ap)
    ap.add_argument("--full", action="store_true",
                    help=f"paper-like resolution ({full.points} points per swept axis, t1={full.t1:g} s, "
                         f"window from {full.t_transient:g} s); default: {small.points} points, "
                         f"t1={small.t1:g} s, window from {small.t_transient:g} s")
    ap.add_argument("--out", type=pathlib.Path, default=DEFAULT_OUT, help="output folder (default: %(default)s)")
    ap.add_argument("--t1", type=float, default=None, help="simulated time per point (s)")
    ap.add_argument("--t-transient", type=float, default=None, help="start of the classification window (s)")
    ap.add_argument("--points", type=int, default=None, help="points per swept axis")
    ap.add_argument("--recompute", action="store_true",
                    help="recompute even if a finished result with the same settings is on disk")
    ap.add_argument("--devices", type=int, default=None,
                    help="number of CPU devices to shard over (default: min(2, cores)); must be given "
                         "on the command line (it is read before JAX starts)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    base = full if args.full else small
    args.res = Resolution(
        points=args.points if args.points is not None else base.points,
        t1=args.t1 if args.t1 is not None else base.t1,
        t_transient=args.t_transient if args.t_transient is not None else base.t_transient,
    )
    if not (args.res.points >= 2):
        ap.error("--points must be at least 2")
    if not (0 <= args.res.t_transient < args.res.t1):
        ap.error(f"need 0 <= --t-transient < --t1, got {args.res.t_transient} and {args.res.t1}")
    args.tag = "full" if args.full else "small"
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"[{pathlib.Path(sys.argv[0]).name}] {args.tag} resolution: {args.res.points} points per axis, "
          f"t1={args.res.t1:g} s, window t >= {args.res.t_transient:g} s; "
          f"{len(jax.local_devices())} device(s); output in {args.out}")
    return args


def run_sweep(args, name: str, p: jd.DrillString, grid: dict, **kw) -> jd.SweepResult:
    """`jd.sweep` with the script's resolution, written to `<out>/<name>_<tag>.npz`.

    A finished file with the same settings is reused (the sweep's own fingerprint check);
    one from other settings is replaced; `--recompute` always recomputes. Prints the
    summary and the regimes along the first swept axis."""
    path = args.out / f"{name}_{args.tag}.npz"
    if args.recompute and path.exists():
        path.unlink()
    t0 = time.perf_counter()
    res = jd.sweep(p, grid, t1=args.res.t1, t_transient=args.res.t_transient, out=path, overwrite=True,
                   progress=False if args.quiet else None, **kw)
    wall = time.perf_counter() - t0
    reused = bool(res.meta.get("reused", False))
    print(f"\n{name}: " + ("reused the finished result in " if reused else "") + f"{path} ({wall:.1f} s)")
    print(res.summary())
    if not reused:
        print(f"  wall time of this call {wall:.1f} s (compilation included)")
    print(describe_regimes(res))
    return res


def _fmt(dim, v):
    scale, unit = _AXIS_UNITS.get(dim, (1.0, ""))
    return f"{v * scale:g} {unit}".strip()


def _runs(res, codes, names, max_runs: int = 12):
    dims = res.dims
    ax = dims[-1]
    vals = res.coords[ax]
    lines = []
    others = list(np.ndindex(*codes.shape[:-1])) if codes.ndim > 1 else [()]
    for idx in others:
        row = codes[idx]
        head = ", ".join(_fmt(d, res.coords[d][i]) for d, i in zip(dims[:-1], idx))
        runs, start = [], 0
        for k in range(1, len(row) + 1):
            if k == len(row) or row[k] != row[start]:
                a, b = _fmt(ax, vals[start]), _fmt(ax, vals[k - 1])
                rng = a if start == k - 1 else f"{a} .. {b}"
                runs.append(f"{rng}: {names[int(row[start])]}")
                start = k
        prefix = "    " + (f"[{head}] " if head else "")
        if len(runs) <= max_runs:
            lines.append(prefix + " | ".join(runs))
        else:  # too fragmented to list: the share of each regime in each tenth of the axis
            lines.append(prefix + f"{len(runs)} runs; first: " + " | ".join(runs[:4]) + " | ...")
            for part in np.array_split(np.arange(len(row)), min(10, len(row))):
                counts = {names[int(c)]: int(np.sum(row[part] == c)) for c in np.unique(row[part])}
                share = ", ".join(f"{k} {100 * v / len(part):.0f}%" for k, v in
                                  sorted(counts.items(), key=lambda kv: -kv[1]))
                lines.append(f"{prefix}  {_fmt(ax, vals[part[0]])} .. {_fmt(ax, vals[part[-1]])}: {share}")
    return lines


def describe_regimes(res: jd.SweepResult) -> str:
    """Runs of equal regime along the last axis of `res`, one line per slice of the others
    (e.g. `100 m .. 900 m: normal | 1000 m .. 10000 m: bit-bounce`), and the same for the
    paper's own bit-bounce criterion, min z < -s_o."""
    ax = res.dims[-1]
    order = " (walked in reverse)" if res.meta.get("reverse") else ""
    out = [f"  regimes along {ax}{order}:"] + _runs(res, res.regime_code, jd.analysis.REGIME_NAMES)
    zb = np.where(res.failed, -1, np.nan_to_num(res.metrics["z_below_so"]).astype(int))
    out += ["  paper's bit-bounce criterion, min z < -s_o:"] + _runs(
        res, zb, {-1: "failed", 0: "no", 1: "yes"})
    out.append(f"  max r over the sweep {1e3 * np.nanmax(res.metrics['max_r']):.1f} mm "
               f"(wall at c_w = {1e3 * (float(np.max(_along(res, 'd_well'))) - float(_along(res, 'd_co_out'))) / 2:.1f} mm"
               f"{' at the largest well' if 'd_well' in res.dims else ''})")
    return "\n".join(out)


def _along(res, name):
    if name in res.coords:
        return np.asarray(res.coords[name], float)
    return np.asarray(res.meta["params"][name], float)


def window_text(args) -> str:
    return f"peaks and troughs for {args.res.t_transient:g} s <= t <= {args.res.t1:g} s"


def save_figure(args, fig, name: str) -> pathlib.Path:
    path = args.out / f"{name}_{args.tag}.png"
    fig.savefig(path, dpi=150, bbox_inches="tight")
    print(f"\nfigure: {path}")
    return path


def plots_module():
    """`jaxdrill.plots`, checked for the sweep figures the scripts need."""
    from jaxdrill import plots

    missing = [f for f in ("bifurcation", "bifurcation_panels") if not hasattr(plots, f)]
    if missing:
        raise SystemExit(
            f"jaxdrill.plots has no {', '.join(missing)} yet; the sweep results are saved, rerun "
            "the script once the plot functions exist (it will reuse them)."
        )
    return plots


def length_grid(args, lo: float = 100.0, hi: float = 10000.0) -> dict:
    """The paper's drill-string length axis (section 4.1, "0-10000 m"): `l_dp` from `lo` to
    `hi` with the script's number of points."""
    return {"l_dp": np.linspace(lo, hi, args.res.points)}


def length_pair(args, name: str, p: jd.DrillString, *, modes=("reset", "continue")) -> list:
    """The length sweep of `p` from the default initial state at every point ("reset") and
    from the previous length's final state, walking up in length ("previous")."""
    out = []
    for mode in modes:
        out.append(run_sweep(args, f"{name}_{'reset' if mode == 'reset' else 'previous'}", p, length_grid(args),
                             mode=mode, axis="l_dp" if mode == "continue" else None))
    return out


class Timer:
    def __init__(self):
        self.t0 = time.perf_counter()

    def report(self, script: str):
        print(f"\n[{script}] total {time.perf_counter() - self.t0:.1f} s")


def length_figure(doc, argv, name, wob, wob_text, figs):
    """The reset-vs-previous length sweep figure shared by Figs. 5-6 and 7-8: `wob` in N,
    `wob_text` its label, `figs` the paper's two figure numbers."""
    timer = Timer()
    args = parse_args(doc, small=Resolution(100, 200.0, 100.0), full=Resolution(397, 400.0, 200.0), argv=argv)
    reset, previous = length_pair(args, name, table3(wob=wob))
    fig = plots_module().bifurcation_panels(
        [reset, previous], variables=("z", "phi_dot", "r"),
        labels=[f"Fig. {figs[0]}: reset initial conditions", f"Fig. {figs[1]}: previous initial conditions"],
        title=f"Drill-string length sweep, $W_{{ob}}$ = {wob_text}, 30 rpm, $D_w$ = 15 in, $e_o$ = 0.5 in; "
              f"{window_text(args)}",
    )
    save_figure(args, fig, name)
    timer.report(name)
