"""`jaxdrill plot-sweep`: the figures of saved sweep results (maps, bifurcation diagrams)."""

from __future__ import annotations

import argparse

import jaxdrill as jd

from .. import plots
from .common import CLIError, add_mkdir_option, ensure_parent, output_path, register, save_figure, sweep_figures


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


def add_arguments(parser: argparse.ArgumentParser) -> None:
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
    parser.add_argument("--extrema", choices=("both", "max", "min"), default="both",
                        help="bifurcation diagrams: draw the peaks and troughs (both, default: min and max "
                        "envelopes), the peaks only (max, the paper's form) or the troughs only (min)")
    parser.add_argument("--metrics", default=None, metavar="M1,M2,...",
                        help="severity maps: comma-separated metric names (default off_rock_fraction, "
                        "stick_slip_severity, whirl_ratio, mean_rop, mse); 1-D sweeps: metrics drawn as "
                        "curves under the bifurcation diagrams (default none), e.g. stick_slip_severity")
    parser.add_argument("--x", default=None, metavar="FIELD", help="maps: the field on the horizontal axis")
    parser.add_argument("--title", default=None, help="figure title (default: from the saved metadata)")
    add_mkdir_option(parser)


def run(args: argparse.Namespace) -> int:
    plot_path = output_path(args.plot, "--plot", args.mkdir, figure=True)
    select = _parse_select(args.select)
    results = []
    for name in args.results:
        try:
            res = jd.SweepResult.load(name)
        except OSError as e:  # missing, a directory, unreadable: the path is in `name`
            raise CLIError(f"{name}: {e.strerror or e}") from None
        except (ValueError, KeyError) as e:  # the message names the path and what the file is
            raise CLIError(' '.join(str(e).split())) from None
        if select:
            unknown = sorted(set(select) - set(res.dims))
            if unknown:
                raise CLIError(f"--select {', '.join(unknown)}: not swept in {name} (axes: {', '.join(res.dims)})")
            res = res.select(**select)
        results.append(res)
    variables = [v.strip() for v in args.variables.split(",") if v.strip()]
    metrics = None if args.metrics is None else [m.strip() for m in args.metrics.split(",") if m.strip()]
    try:
        if len(results) == 1:
            files = sweep_figures(results[0], plot_path, "--plot", variables=variables, x=args.x,
                                  metrics=metrics, title=args.title, extrema=args.extrema)
        else:
            if any(len(r.dims) != 1 for r in results):
                raise CLIError("several results are drawn as bifurcation diagrams and must each be 1-D "
                               f"(got axes {[list(r.dims) for r in results]}); use --select")
            ensure_parent(plot_path, "--plot")
            fig = plots.bifurcation_panels(results, variables, title=args.title,
                                           layout=None if args.layout == "auto" else args.layout,
                                           extrema=args.extrema, metrics=metrics or ())
            save_figure(fig, plot_path, "--plot")
            files = [plot_path]
    except (ValueError, TypeError) as e:
        raise CLIError(" ".join(str(e).split())) from None
    for f in files:
        print(f"wrote {f}")
    return 0 if files else 1


register(
    "plot-sweep",
    help="replot saved sweep results (regime and severity maps, bifurcation diagrams)",
    add_arguments=add_arguments,
    run=run,
    description="Draw the figures of sweep results saved with `jaxdrill sweep --out`: a 2-D result "
    "as a regime map and severity maps, 1-D results as bifurcation diagrams (two side by side or "
    "overlaid).",
)
