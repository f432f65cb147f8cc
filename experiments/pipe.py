"""What the distributed pipe changes (docs/model.md section 10; docs/results.md, "A pipe
that carries waves"), at 5000 m, steady start unless stated.

1. Convergence in N: the rpm x W_ob regime map for N = 5, 10, 20, 40, 80 segments; the
   fraction of grid points whose regime changes from one N to the next.
2. The lumped map beside the distributed one (at the N that 1 says is enough), with the
   pipe's axial damping c_a_pipe = 0 and 10 N s/m per m: where bit-bounce moves.
3. The top-drive controllers on the distributed pipe (start "rest", as docs/control.md):
   prescribed, stiff, soft_speed, Z-Torque and gains tuned by gradients on the distributed
   pipe itself, validated on held-out points; the ranking against the lumped pipe's.
4. Z-Torque and soft_speed at one point as N grows (is (3) a discretisation artefact?).
5. One run's waves: the pipe's rotation speed over depth and time (`plots.pipe_waves`).

    python experiments/pipe.py                  # the default size (about 40 min on 2 cores)
    python experiments/pipe.py --size smoke     # a smoke test (a minute)

Writes `pipe_<size>.json` and `.md` to `--out` (default `experiments/out/`) and, at the
default size, `docs/data/pipe.json` and the figures `docs/figures/pipe_{maps,waves,convergence}.png`.
The paper's claims on the distributed pipe: `python experiments/claims.py --pipe-segments N`.
"""

from __future__ import annotations

import datetime
import json
import os
import pathlib
import platform
import sys
import time

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import jaxdrill as jd  # noqa: E402
from _sizes import size_args, write_results  # noqa: E402
from jaxdrill import plots  # noqa: E402
from jaxdrill.optimise import validate_top_drives  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
SIZES = {
    "smoke": dict(n=3, t1=20.0, tt=10.0, segments=(2, 4), chosen=4, damping=(0.0, 10.0),
                  ctl_train={"rpm": [20.0]}, ctl_held={"rpm": [30.0]}, ctl_steps=1, ctl_starts=1,
                  ctl_t1=20.0, ctl_tt=10.0, ctl_horizon=3.0, ctl_warmup=2.0, wave_t1=5.0),
    "default": dict(n=16, t1=200.0, tt=100.0, segments=(5, 10, 20, 40, 80), chosen=None, damping=(0.0, 10.0, 30.0),
                    ctl_train={"rpm": [20.0, 40.0], "wob": [40e3, 60e3]},
                    ctl_held={"rpm": [25.0, 35.0, 50.0], "wob": [35e3, 50e3, 70e3]}, ctl_steps=20, ctl_starts=3,
                    ctl_t1=300.0, ctl_tt=100.0, ctl_horizon=20.0, ctl_warmup=40.0, wave_t1=12.0),
}
CONVERGED = 0.05  # N is enough when fewer than 5 % of the map's points change regime at 2N


def grid_of(cfg):
    return {"rpm": np.linspace(10.0, 80.0, cfg["n"]), "wob": np.linspace(10e3, 100e3, cfg["n"])}


def one_map(p, cfg):
    """One map, saved under `cfg["out"]` and reused by a rerun (its wall time is the run's
    that computed it, from the file's metadata)."""
    tag = f"N{p.pipe_segments}_c{float(p.c_a_pipe):g}_n{cfg['n']}_t{cfg['t1']:g}"
    res = jd.sweep(p, grid_of(cfg), t1=cfg["t1"], t_transient=cfg["tt"], engine="native", progress=False,
                   out=cfg["out"] / f"pipe_map_{tag}.npz")
    return res, float(res.meta["timing"]["wall_s"])


def shares(res) -> dict:
    f = res.flags
    return dict(bit_bounce=float(np.mean(f["bit_bounce"])), stick_slip=float(np.mean(f["stick_slip"])),
                whirl=float(np.mean(f["whirl"])), normal=float(np.mean(res.regime_code == 0)),
                failed=int(np.sum(res.failed)), mean_off_rock=float(np.nanmean(res.metrics["off_rock_fraction"])))


def convergence(base, cfg):
    """Maps for each N, and the fraction of points whose regime changes from N to the next."""
    maps, rows = {}, []
    for N in cfg["segments"]:
        maps[N], wall = one_map(base.replace(pipe_segments=N), cfg)
        rows.append(dict(N=N, time_s=wall, **shares(maps[N])))
        print(f"  N = {N}: {wall:.0f} s, {shares(maps[N])}", flush=True)
    segs = list(cfg["segments"])
    for a, b in zip(rows, rows[1:]):
        ca, cb = maps[a["N"]].regime_code, maps[b["N"]].regime_code
        a["changed_vs_next"] = float(np.mean(ca != cb))
        a["off_rock_diff_vs_next"] = float(np.nanmean(np.abs(maps[a["N"]].metrics["off_rock_fraction"]
                                                              - maps[b["N"]].metrics["off_rock_fraction"])))
    enough = next((r["N"] for r in rows[:-1] if r["changed_vs_next"] < CONVERGED), segs[-1])
    return maps, rows, enough


def side_by_side(base, cfg, N, lumped):
    """Lumped vs distributed (N segments) at each pipe damping: shares and where bounce moves."""
    out, maps = {}, {"lumped": lumped}
    for c in cfg["damping"]:
        res, wall = one_map(base.replace(pipe_segments=N, c_a_pipe=c), cfg)
        maps[f"N={N}, c_a_pipe={c:g}"] = res
        bl, bd = np.asarray(lumped.flags["bit_bounce"]), np.asarray(res.flags["bit_bounce"])
        out[f"{c:g}"] = dict(time_s=wall, **shares(res), regime_changed=float(np.mean(lumped.regime_code
                                                                                      != res.regime_code)),
                             bounce_gained=float(np.mean(bd & ~bl)), bounce_lost=float(np.mean(bl & ~bd)),
                             bounce_rpm_lumped=_bounce_rpm(lumped), bounce_rpm_distributed=_bounce_rpm(res))
    return maps, out


def _bounce_rpm(res) -> list:
    """The share of W_ob values that bounce at each rpm of the map (bounce over rpm)."""
    return np.mean(np.asarray(res.flags["bit_bounce"]), axis=1).round(3).tolist()


def controllers(base, cfg, N):
    """Severity under each controller, lumped and distributed, at held-out points (rest start);
    gains tuned by gradients on each pipe."""
    out = {}
    for label, q in (("lumped", base), (f"N={N}", base.replace(pipe_segments=N))):
        t0 = time.perf_counter()
        tuned = jd.tune_top_drive(
            q, cfg["ctl_train"], start="rest",
            objective=jd.optimise.TopDriveObjective(horizon=cfg["ctl_horizon"], warmup=cfg["ctl_warmup"]),
            descent=jd.Descent(steps=cfg["ctl_steps"], lr=0.2, n_starts=cfg["ctl_starts"], clip_norm=None),
            validation=jd.Validation(t1=cfg["ctl_t1"], t_transient=cfg["ctl_tt"])).top_drive
        t_tune = time.perf_counter() - t0
        drives = {"prescribed": None, "stiff": jd.TopDrive.stiff(q), "soft_speed": jd.TopDrive.soft_speed(q),
                  "ztorque": jd.TopDrive.ztorque(q), "tuned": tuned}
        val = validate_top_drives(q.replace(start="rest"), cfg["ctl_held"], drives, t1=cfg["ctl_t1"],
                                  t_transient=cfg["ctl_tt"])
        rows = {name: dict(severity_mean=float(np.mean(r["stick_slip_severity"])),
                           severity_worst=float(np.max(r["stick_slip_severity"])),
                           off_rock_mean=float(np.mean(r["off_rock_fraction"])),
                           rms_torque_kNm=float(np.mean(r["rms_motor_torque"])) / 1e3,
                           failed=int(np.sum(r["result"] != 0))) for name, r in val.items()}
        ranking = sorted(rows, key=lambda n: rows[n]["severity_mean"])
        out[label] = dict(rows=rows, ranking=ranking, tuned_k_p=float(tuned.k_p), tuned_k_i=float(tuned.k_i),
                          tune_s=t_tune)
        print(f"  controllers, {label}: ranking {ranking}", flush=True)
    return out


def ztorque_by_n(cfg) -> list[dict]:
    """Z-Torque and soft_speed at one held-out point (35 rpm, 50 kN, rest start) as N grows:
    whether what (c) finds on the distributed pipe depends on the discretisation."""
    out = []
    for N in (0, *cfg["segments"]):
        p = jd.DrillString(l_dp=5000.0, rpm=35.0, wob=50e3, start="rest", pipe_segments=N)
        row = {"N": N}
        for name, td in (("ztorque", jd.TopDrive.ztorque(p)), ("soft_speed", jd.TopDrive.soft_speed(p))):
            q = p.replace(top_drive=td)
            tr = jd.simulate(q, t1=cfg["ctl_t1"])
            reg = jd.classify(tr, q, t_transient=cfg["ctl_tt"])
            w = np.asarray(tr.t) >= cfg["ctl_tt"]
            row[name] = dict(severity=float(reg.metrics["stick_slip_severity"]),
                             off_rock=float(reg.metrics["off_rock_fraction"]),
                             rms_torque_kNm=float(np.sqrt(np.mean(np.asarray(tr.motor_torque)[w] ** 2))) / 1e3)
        out.append(row)
    return out


def convergence_figure(rows) -> Figure:
    fig = Figure(figsize=(6.4, 3.6), layout="constrained")
    ax = fig.subplots()
    n = [r["N"] for r in rows[:-1]]
    ax.plot(n, [100 * r["changed_vs_next"] for r in rows[:-1]], "o-", color="#1a1a2e", label="regime changed")
    ax.plot(n, [100 * r["off_rock_diff_vs_next"] for r in rows[:-1]], "s--", color="#d35400",
            label="mean |Δ off-rock fraction|")
    ax.axhline(100 * CONVERGED, color="#7f8c8d", lw=0.8, ls=":", label=f"{100 * CONVERGED:.0f} %")
    ax.set_xscale("log")
    ax.set_xticks(n, [str(v) for v in n])
    ax.set_xlabel("segments N (against 2N)")
    ax.set_ylabel("share of the map's points (%)")
    ax.legend(fontsize=8)
    ax.set_title("Regime map at 5000 m: change from N to the next N", fontsize=9, loc="left")
    return fig


def maps_figure(maps: dict) -> Figure:
    cols = 2
    rows = -(-len(maps) // cols)
    fig = Figure(figsize=(11.0, 4.4 * rows), layout="constrained")
    for ax, (name, res) in zip(fig.subplots(rows, cols).ravel(), maps.items()):
        plots.regime_map(res, ax=ax, title=name)
    fig.suptitle("Regime maps at 5000 m, steady start: the paper's lumped pipe and the distributed pipe")
    return fig


def tables(doc) -> dict[str, list[str]]:
    """The measured tables as markdown lines (kept in the data file: the pages render them)."""
    conv = ["| N | time (s) | bit-bounce | stick-slip | whirl | normal | regime changed at 2N | mean abs. change of off-rock fraction at 2N |",
            "|---|---|---|---|---|---|---|---|"]
    for r in doc["convergence"]:
        ch = (f"{100 * r['changed_vs_next']:.1f} % | {r['off_rock_diff_vs_next']:.3f}" if "changed_vs_next" in r
              else "- | -")
        conv.append(f"| {r['N']} | {r['time_s']:.0f} | {r['bit_bounce']:.2f} | {r['stick_slip']:.2f} | {r['whirl']:.2f}"
                    f" | {r['normal']:.2f} | {ch} |")
    lump = doc["lumped"]
    maps = ["| pipe | bit-bounce | stick-slip | whirl | normal | regime changed vs lumped | bounce gained | bounce lost |",
            "|---|---|---|---|---|---|---|---|",
            f"| lumped (the paper's) | {lump['bit_bounce']:.2f} | {lump['stick_slip']:.2f} | {lump['whirl']:.2f} | "
            f"{lump['normal']:.2f} | - | - | - |"]
    for c, r in doc["side_by_side"].items():
        maps.append(f"| N = {doc['chosen']}, c_a_pipe = {c} N s/m per m | {r['bit_bounce']:.2f} | {r['stick_slip']:.2f} | "
                    f"{r['whirl']:.2f} | {r['normal']:.2f} | {r['regime_changed']:.2f} | {r['bounce_gained']:.2f} | "
                    f"{r['bounce_lost']:.2f} |")
    ctl = ["| pipe | controller | severity mean (-) | severity worst (-) | off-rock mean (-) | RMS motor torque (kN m) |",
           "|---|---|---|---|---|---|"]
    for pipe, c in doc["controllers"].items():
        for name, r in c["rows"].items():
            ctl.append(f"| {pipe} | {name} | {r['severity_mean']:.3f} | {r['severity_worst']:.3f} | "
                       f"{r['off_rock_mean']:.3f} | {r['rms_torque_kNm']:.2f} |")
        ctl.append(f"| {pipe} | ranking (best first) | {' < '.join(c['ranking'])} | | | |")
    zt = ["| N | Z-Torque severity (-) | Z-Torque RMS torque (kN m) | soft_speed severity (-) | "
          "soft_speed RMS torque (kN m) |", "|---|---|---|---|---|"]
    for r in doc.get("ztorque_by_n", []):
        zt.append(f"| {r['N']} | {r['ztorque']['severity']:.2f} | {r['ztorque']['rms_torque_kNm']:.1f} | "
                  f"{r['soft_speed']['severity']:.2f} | {r['soft_speed']['rms_torque_kNm']:.1f} |")
    return {"convergence": conv, "maps": maps, "controllers": ctl, "ztorque_by_n": zt}


def report(doc) -> list[str]:
    t = tables(doc)
    return ([f"# The distributed pipe ({doc['size']})", "", "## Convergence in N", ""] + t["convergence"]
            + ["", f"N used below: {doc['chosen']}", "", "## Lumped against distributed", ""] + t["maps"]
            + ["", "## Controllers (held-out points, rest start)", ""] + t["controllers"]
            + ["", "## Z-Torque and soft_speed against N (35 rpm, 50 kN, rest start)", ""] + t["ztorque_by_n"])


def main(argv=None):
    args, cfg = size_args(__doc__, SIZES, argv)
    t0 = time.perf_counter()
    base = jd.DrillString(l_dp=5000.0)
    cfg = dict(cfg, out=args.out)
    args.out.mkdir(parents=True, exist_ok=True)
    lumped, t_lumped = one_map(base, cfg)
    maps, rows, enough = convergence(base, cfg)
    N = cfg["chosen"] or enough
    sbs_maps, sbs = side_by_side(base, cfg, N, lumped)
    saved = args.out / f"pipe_controllers_{args.size}_N{N}.json"  # the slow part: kept for a rerun
    if saved.exists():
        ctl = json.loads(saved.read_text())
    else:
        ctl = controllers(base, cfg, N)
        saved.write_text(json.dumps(ctl, indent=1))
    zt = ztorque_by_n(cfg)
    wave_p = base.replace(pipe_segments=max(N, 40), rpm=60.0, start="rest")
    waves = plots.pipe_waves(jd.simulate(wave_p, t1=cfg["wave_t1"]), wave_p)
    doc = dict(size=args.size, l_dp=5000.0, start="steady", grid={k: v.tolist() for k, v in grid_of(cfg).items()},
               t1=cfg["t1"], t_transient=cfg["tt"], lumped=dict(time_s=t_lumped, **shares(lumped)),
               convergence=rows, chosen=N, converged_below=CONVERGED, side_by_side=sbs, controllers=ctl, ztorque_by_n=zt,
               command=" ".join([sys.executable, *sys.argv]), date=datetime.date.today().isoformat(),
               machine=dict(platform=platform.platform(), cpus=os.cpu_count()), jaxdrill_version=jd.__version__,
               wall_s=time.perf_counter() - t0)
    doc["tables"] = tables(doc)
    write_results(args.out, f"pipe_{args.size}", doc, report(doc))
    figs = HERE.parent / "docs" / "figures" if args.size == "default" else args.out
    if args.size == "default":
        data = HERE.parent / "docs" / "data"
        data.mkdir(parents=True, exist_ok=True)
        (data / "pipe.json").write_text(json.dumps(doc, indent=1))
    maps_figure(sbs_maps).savefig(figs / "pipe_maps.png", dpi=120)
    convergence_figure(rows).savefig(figs / "pipe_convergence.png", dpi=130)
    waves.savefig(figs / "pipe_waves.png", dpi=120)


if __name__ == "__main__":
    main()
