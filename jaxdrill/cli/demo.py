"""`jaxdrill demo`: the paper's three typical responses, their figures and a summary table."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jaxdrill as jd

from .common import (
    DEFAULT_T1, PROG, QUICK_T1, CLIError, ensure_parent, figure_title, flags, fmt, jsonable, markdown_table,
    positive_float, register, solve_settings, transient, write_figures,
)

DEMO_PRESETS = ("normal", "bounce_stickslip", "bounce_whirl")

# What a preset's response does after the demo's horizon, where it has not settled by then
# (measured 2026-12-21 with the package defaults, `jd.simulate(p, t1=5000)`, peak-to-peak z
# and the range of the bit speed in successive 50 s and 100 s windows). normal and
# bounce_whirl have settled by 300 s (their 100 s windows then repeat to 0.1 %).
DEMO_NOTES = {
    "bounce_stickslip": (
        "bounce_stickslip: from rest this is a transient, not a settled regime. The bouncing "
        "grows through the default 200 s (peak-to-peak z 38, 81, 95 mm in the windows 100-150, "
        "150-200, 200-250 s); the bit last sticks near 310 s; the bit-bounce then goes on "
        "irregularly and stops at a time that depends on the solver's tolerance (2420 s at rtol "
        "1e-8, 790 s at 1e-10), after which the string drills normally (no critical vibration "
        "over 2900-3000 s)."
    ),
}

_TABLE_COLUMNS = ("preset", "start", "rpm", "wob (kN)", "l_dp (m)", "flags", "off-rock %", "stuck %",
                  "max r (mm)", "ROP (m/h)", "MSE (MPa)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="jaxdrill_demo", metavar="DIR",
                        help="output folder (default jaxdrill_demo)")
    parser.add_argument("--t1", type=positive_float("--t1"), default=None,
                        help=f"simulated time per preset in s (default {DEFAULT_T1:g}; {QUICK_T1:g} with --quick)")
    parser.add_argument("--quick", action="store_true", help=f"short runs (t1 = {QUICK_T1:g} s), for tests")


def _flag_names(regime) -> str:
    f = flags(regime)
    names = [n for n, k in (("bit-bounce", "bit_bounce"), ("stick-slip", "stick_slip")) if f[k]]
    if f["whirl"]:
        names.append("backward whirl" if f["backward_whirl"] else "forward whirl")
    return ", ".join(names) if names else "none"


def _demo_row(name, p, regime) -> tuple[list[str], dict]:
    m = {k: float(v) for k, v in regime.to_dict()["metrics"].items()}
    row = [
        name, p.start, f"{float(p.rpm):g}", f"{float(p.wob) / 1e3:.2f}", f"{float(p.l_dp):g}", _flag_names(regime),
        fmt(100 * m["off_rock_fraction"], ".1f"), fmt(100 * m["stuck_fraction"], ".1f"),
        fmt(1e3 * m["max_r"], ".2f"), fmt(3600 * m["mean_rop"], ".2f"), fmt(m["mse"] / 1e6, ".1f"),
    ]
    return row, m


def run(args: argparse.Namespace) -> int:
    t1 = args.t1 if args.t1 is not None else (QUICK_T1 if args.quick else DEFAULT_T1)
    t_tr = transient(t1, None)
    out = Path(args.out)
    ensure_parent(out / "summary.md", "--out")

    start = time.perf_counter()
    rows, records, ok = [], [], True
    for name in DEMO_PRESETS:
        p = jd.presets[name]
        t0 = time.perf_counter()
        # The demo has no solver options: this is the package defaults, as summary.md says.
        traj = jd.simulate(p, t1=t1, settings=solve_settings(args))
        regime = jd.classify(traj, p, t_tr)
        row, metrics = _demo_row(name, p, regime)
        files = write_figures(traj, p, regime, t_tr, out / f"{name}_phase.png", out / f"{name}_time.png",
                              figure_title(name, {}, p), "--out")
        ok &= traj.success
        rows.append(row)
        records.append({
            "preset": name, "start": p.start, "parameters": p.to_dict(), "flags": flags(regime), "metrics": metrics,
            "result": int(traj.result), "message": traj.message, "note": DEMO_NOTES.get(name),
            "files": [f.name for f in files], "wall_time_s": time.perf_counter() - t0,
        })
        print(f"  {name}: {_flag_names(regime)} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr)

    table = markdown_table(_TABLE_COLUMNS, rows)
    md = [
        "# jaxdrill demo: the paper's three typical responses",
        "",
        f"Each preset simulated for t1 = {t1:g} s from its own start state (column start; docs/model.md "
        f"section 5: steady drilling, collars on the wall whirling backward, or the string at rest), "
        f"exact contact, Tsit5 at rtol 1e-8; critical vibrations classified over t >= {t_tr:g} s. "
        "The model is multistable: from another start the same operating point can drill normally, "
        "bounce or whirl (`jaxdrill simulate --preset NAME --start steady|wall|rest`).",
        "",
        table,
        "",
        "off-rock %: time with the bit off the rock (p_b <= 0); stuck %: time with the bit speed "
        "at most 5 % of the table speed; max r: largest radial displacement of the collars "
        f"(wall clearance c_w = {1e3 * float(jd.derive(jd.presets['normal']).c_w):.1f} mm); "
        "ROP: eq. 9 averaged over the window; MSE: Teale's mechanical specific energy.",
        "",
        *[f"Note: {DEMO_NOTES[name]}\n" for name in DEMO_PRESETS if name in DEMO_NOTES],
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
        (out / "summary.json").write_text(json.dumps(jsonable(summary), indent=2, ensure_ascii=False), encoding="utf-8")
    except OSError as e:
        raise CLIError(f"--out {out}: cannot write: {e.strerror or e}") from None

    print(table)
    for name in DEMO_PRESETS:
        if name in DEMO_NOTES:
            print(f"\nnote: {DEMO_NOTES[name]}")
    n_fig = sum(len(r["files"]) for r in records)
    print(f"\nwrote {n_fig} figures, summary.md and summary.json to {out}/ "
          f"({time.perf_counter() - start:.1f} s)")
    return 0 if ok else 1


register(
    "demo",
    help="run the three typical-response presets; write figures and a summary table",
    add_arguments=add_arguments,
    run=run,
    description="Simulate the presets normal, bounce_stickslip and bounce_whirl, write each one's "
    "phase portraits and time histories and a summary table (summary.md, summary.json).",
)
