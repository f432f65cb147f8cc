"""Top-drive control (docs/model.md section 9; docs/control.md): which controller and which
gains for the 5000 m string.

1. Tune (k_p, k_i) by gradients (`jd.tune_top_drive`, start "rest") on a batch of training
   operating points; validate on held-out points (exact model, 300 s, window 100-300 s)
   against soft_speed, stiff and the prescribed speed.
2. Stick-slip-severity maps over rpm x W_ob for the four controllers (native engine, start
   "rest"), one colour scale.
3. The landscape: severity over k_p x k_i at one operating point, soft_speed and the tuned
   gains marked.
4. One point's time history under the four controllers.

    python experiments/top_drive.py                 # the default size (about 5 min on 2 cores)
    python experiments/top_drive.py --size smoke    # a smoke test

Writes `top_drive_<size>.json` and `.md` to `--out` (default `experiments/out/`) and, at the
default size, the figures `docs/figures/top_drive_{maps,gains,histories}.png`.
"""

from __future__ import annotations

import json
import os
import pathlib
import time

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402

import jaxdrill as jd  # noqa: E402
from _sizes import size_args  # noqa: E402
from jaxdrill import plots  # noqa: E402
from jaxdrill.optimise import validate_top_drives  # noqa: E402
from jaxdrill.optimise.top_drive import VALIDATION_KEYS  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
SIZES = {
    "smoke": dict(train={"rpm": [20.0, 40.0]}, held={"rpm": [30.0]}, starts=2, steps=2, horizon=5.0, warmup=5.0,
                  t1=40.0, tt=20.0, map_n=3, gain_n=3, hist_rpm=20.0),
    "default": dict(train={"rpm": [20.0, 40.0], "wob": [40e3, 60e3]},
                    held={"rpm": [25.0, 35.0, 50.0], "wob": [35e3, 50e3, 70e3]},
                    starts=4, steps=40, horizon=20.0, warmup=40.0, t1=300.0, tt=100.0, map_n=16, gain_n=16,
                    hist_rpm=20.0),
}


def drives(p, tuned):
    return {"prescribed": None, "stiff": jd.TopDrive.stiff(p), "soft_speed": jd.TopDrive.soft_speed(p),
            "tuned": tuned, "ztorque": jd.TopDrive.ztorque(p)}


def tune(p, cfg):
    t0 = time.perf_counter()
    res = jd.tune_top_drive(p, cfg["train"], start="rest",
                            objective=jd.optimise.TopDriveObjective(horizon=cfg["horizon"], warmup=cfg["warmup"]),
                            descent=jd.Descent(steps=cfg["steps"], lr=0.2, n_starts=cfg["starts"], clip_norm=None,
                                               progress=True),
                            validation=jd.Validation(t1=cfg["t1"], t_transient=cfg["tt"], points=cfg["held"]))
    wall = time.perf_counter() - t0
    # Z-Torque (a third law, not a PI tuning) on the same held-out points
    validation = {**res.validation, **validate_top_drives(p.replace(start="rest"), cfg["held"],
                                                          {"ztorque": jd.TopDrive.ztorque(p)}, t1=cfg["t1"],
                                                          t_transient=cfg["tt"])}
    table = {name: {k: dict(mean=float(np.mean(row[k])), worst=float(np.max(row[k])) if k != "mean_rop"
                            else float(np.min(row[k]))) for k in VALIDATION_KEYS}
             for name, row in validation.items()}
    return res, dict(k_p=float(res.top_drive.k_p), k_i=float(res.top_drive.k_i), time_s=res.time_s,
                     wall_s=wall, history=res.history.tolist(), gains=res.gains.tolist(), scores=res.scores.tolist(),
                     validation=table, failed={n: int(np.sum(r["result"] != 0)) for n, r in validation.items()})


def maps(p, tuned, cfg):
    n = cfg["map_n"]
    grid = {"rpm": np.linspace(10.0, 80.0, n), "wob": np.linspace(20e3, 90e3, n)}
    out, times = {}, {}
    for name, td in drives(p, tuned).items():
        t0 = time.perf_counter()
        out[name] = jd.sweep(p.replace(top_drive=td), grid, t1=cfg["t1"], t_transient=cfg["tt"], start="rest",
                             engine="native", progress=False)
        times[name] = time.perf_counter() - t0
    summary = {name: dict(mean_severity=float(np.nanmean(r.metrics["stick_slip_severity"])),
                          stick_slip_share=float(np.mean(r.flags["stick_slip"])),
                          bounce_share=float(np.mean(r.flags["bit_bounce"])),
                          whirl_share=float(np.mean(r.flags["whirl"])), failed=int(np.sum(r.failed)), time_s=times[name])
               for name, r in out.items()}
    return out, summary


def gains(p, tuned, cfg):
    n = cfg["gain_n"]
    soft = jd.TopDrive.soft_speed(p)
    grid = {"k_p": float(soft.k_p) * np.logspace(-1.5, 1.5, n), "k_i": float(soft.k_i) * np.logspace(-1.5, 1.5, n)}
    q = p.replace(rpm=cfg["hist_rpm"], top_drive=soft, start="rest")
    res = jd.sweep(q, grid, t1=cfg["t1"], t_transient=cfg["tt"], start="rest", engine="native", progress=False)
    sev = np.asarray(res.metrics["stick_slip_severity"])
    i, j = np.unravel_index(np.nanargmin(sev), sev.shape)
    at = validate_top_drives(q, {"rpm": [cfg["hist_rpm"]]}, {"soft_speed": soft, "tuned": tuned,
                                                             "ztorque": jd.TopDrive.ztorque(p)},
                             t1=cfg["t1"], t_transient=cfg["tt"])
    return res, dict(rpm=cfg["hist_rpm"], grid_min=float(sev[i, j]), at_k_p=float(grid["k_p"][i]),
                     at_k_i=float(grid["k_i"][j]), **{n: float(r["stick_slip_severity"][0]) for n, r in at.items()})


def histories(p, tuned, cfg):
    q = p.replace(rpm=cfg["hist_rpm"], start="rest")
    return {name: jd.simulate(q.replace(top_drive=td), t1=cfg["t1"]) for name, td in drives(p, tuned).items()}


def write(out: pathlib.Path, size: str, doc: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / f"top_drive_{size}.json").write_text(json.dumps(doc, indent=1))
    v = doc["tuning"]["validation"]
    lines = [f"# Top-drive tuning ({size})", "",
             f"tuned k_p = {doc['tuning']['k_p']:.4g} N m s/rad, k_i = {doc['tuning']['k_i']:.4g} N m/rad, "
             f"descent {doc['tuning']['time_s']:.0f} s", "",
             "| controller | " + " | ".join(f"{k} mean / worst" for k in VALIDATION_KEYS) + " |",
             "|---" * (len(VALIDATION_KEYS) + 1) + "|"]
    for name, row in v.items():
        lines.append(f"| {name} | " + " | ".join(f"{row[k]['mean']:.3g} / {row[k]['worst']:.3g}"
                                                  for k in VALIDATION_KEYS) + " |")
    lines += ["", "| controller | mean severity | stick-slip share | bounce share | whirl share | time s |",
              "|---|---|---|---|---|---|"]
    for name, s in doc["maps"].items():
        lines.append(f"| {name} | {s['mean_severity']:.3f} | {s['stick_slip_share']:.2f} | {s['bounce_share']:.2f} | "
                     f"{s['whirl_share']:.2f} | {s['time_s']:.0f} |")
    lines += ["", f"gain landscape at {doc['gains']['rpm']:g} rpm: " + json.dumps(doc["gains"])]
    (out / f"top_drive_{size}.md").write_text("\n".join(lines) + "\n")


def main(argv=None):
    args, cfg = size_args(__doc__, SIZES, argv)
    p = jd.DrillString(l_dp=5000.0)
    res, tuning = tune(p, cfg)
    tuned = res.top_drive
    print(res.summary(), flush=True)
    map_res, map_summary = maps(p, tuned, cfg)
    gain_res, gain_summary = gains(p, tuned, cfg)
    trajs = histories(p, tuned, cfg)
    doc = dict(size=args.size, start="rest", l_dp=5000.0, tuning=tuning, maps=map_summary, gains=gain_summary)
    write(args.out, args.size, doc)
    figs = HERE.parent / "docs" / "figures" if args.size == "default" else args.out
    plots.controller_maps(map_res).savefig(figs / "top_drive_maps.png", dpi=130)
    plots.gain_map(gain_res, marks={"soft_speed": jd.TopDrive.soft_speed(p), "tuned": tuned,
                                    "stiff": jd.TopDrive.stiff(p)}).savefig(figs / "top_drive_gains.png", dpi=130)
    t_end = cfg["t1"]
    plots.controller_histories(trajs, window=(max(0.0, t_end - 100.0), t_end)).savefig(
        figs / "top_drive_histories.png", dpi=130)
    print(json.dumps(doc["maps"], indent=1), json.dumps(doc["gains"], indent=1))


if __name__ == "__main__":
    main()
