"""Getting out of backward whirl: the field's procedures (stop or slow the rotation, pick up
off bottom, restart with a ramp) tried on the model from the wall start.

Every run starts on the wall (`start="wall"`: backward whirl from t = 0), whirls for
`T_WHIRL` s at its operating point, then follows one procedure, a `jd.Schedule`: ramp down
over 10 s to `low` rpm (0 = the table stopped), with the weight on bit kept or lifted to 0
(`lift`: the bit unloaded; the model has no hook, so "off bottom" is W_ob = 0 with the bit
resting on the lobes), hold for `hold` s, ramp back over `ramp` s to the operating point,
then drill `AFTER` s more. Recovered: no wall contact (r ≤ c_w) over the last 100 s, with the
table turning again (mean ≥ `MIN_RPM`).
Measured per run: the wall contact in the hold and at the end, the lateral swing (largest r
in each 100 s of the hold) and the drilled depth lost against drilling on at the operating
point's quiet ROP (eq. 9).

    python experiments/whirl_recovery.py                 # the 5000 m string at 40 rpm, 44.76 kN, and a 3x3 map
    python experiments/whirl_recovery.py --size smoke    # a smoke test (short holds, one point)

Writes `whirl_recovery_<size>.json` and `.md`, `whirl_recovery_time.png` (one recovery in
time) and `whirl_recovery_map.png` (shortest recovering hold over rpm x WOB) to `--out`
(default `experiments/out/`).
"""

from __future__ import annotations

import json
import os
import pathlib
import time
import warnings

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxdrill as jd  # noqa: E402
from _sizes import size_args  # noqa: E402
from jaxdrill.analysis import ObjectiveWeights  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
T_WHIRL, AFTER, DOWN = 100.0, 300.0, 10.0  # s: whirl first, drill after the restart, ramp-down time
MIN_RPM = 5.0  # rev/min: a recovered run turns at least this fast over its last 100 s
SIZES = {
    "smoke": dict(holds=(20.0, 60.0), ramps=(10.0,), procedures=("stop+lift",), map_n=0, map_holds=(),
                  phase_holds=(20.0,), phases=2, lengths=(), opt_steps=0),
    "default": dict(holds=(100.0, 200.0, 300.0, 500.0, 800.0), ramps=(10.0, 60.0),
                    procedures=("stop+lift", "stop", "5 rpm+lift", "10 rpm"), map_n=3,
                    map_holds=(100.0, 300.0, 500.0, 800.0, 1200.0),
                    phase_holds=(100.0, 150.0, 200.0, 300.0), phases=8, lengths=(3000.0, 7000.0), opt_steps=30),
}
PROCEDURES = {"stop+lift": (0.0, True), "stop": (0.0, False), "5 rpm+lift": (5.0, True), "10 rpm": (10.0, False)}


def run(p: jd.DrillString, procedure: str, hold: float, ramp: float) -> tuple[dict, jd.Trajectory]:
    """One procedure from the wall start at `p`'s operating point: its measures and run."""
    low, lift = PROCEDURES[procedure]
    rec, tr = replay(p, procedure_schedule(p, low, lift, hold, ramp))
    return dict(procedure=procedure, **rec), tr


def procedure_schedule(p: jd.DrillString, low: float, lift: bool, hold: float, ramp: float) -> jd.Schedule:
    """Whirl `T_WHIRL` s at `p`'s operating point, ramp down over `DOWN` s to `low` rpm (W_ob
    kept, or 0 with `lift`), hold `hold` s, ramp back over `ramp` s. The bounds allow a
    stop (rpm 0) and a lift (W_ob 0)."""
    rpm, wob = float(p.rpm), float(p.wob)
    return jd.Schedule(rpm=[rpm, low, rpm], wob=[wob, 0.0 if lift else wob, wob],
                       t_switch=[T_WHIRL, T_WHIRL + DOWN + hold], ramp=[DOWN, ramp], rpm_bounds=(0.0, 80.0),
                       wob_bounds=(0.0, 90e3), max_rpm_rate=10.0, max_wob_rate=10e3)


def replay(p: jd.DrillString, sched: jd.Schedule) -> tuple[dict, jd.Trajectory]:
    """`sched` (three levels: the operating point, the procedure's level, the operating point
    again) from the wall start on the exact model, then `AFTER` s more: its measures and run."""
    t_sw, ramps = np.asarray(sched.t_switch, float), np.asarray(sched.ramp, float)
    hold0, hold1 = t_sw[0] + ramps[0], t_sw[1]  # the procedure's level
    t_back = t_sw[1] + ramps[1]  # the operating point again
    t1 = t_back + AFTER
    ts = np.linspace(0.0, t1, int(round(t1 * 4)) + 1)  # every 0.25 s
    tr = jd.simulate(p.replace(start="wall"), schedule=sched, t1=t1, ts=ts, max_steps=8_000_000)
    t, r = np.asarray(tr.t), np.asarray(tr.r)
    c_w = float(jd.derive(p).c_w)
    in_hold = (t >= hold0) & (t < hold1)
    swings = [float(r[(t >= a) & (t < a + 100.0)].max()) for a in np.arange(hold0, hold1, 100.0)]
    rop0 = float(jd.derive(p).rop)  # quiet drilling's ROP at the operating point (eq. 9), m/s
    proc = (t >= t_sw[0]) & (t <= t_back)
    on_rock = np.asarray(tr.p_b) > 0  # eq. 9 drills only while the bit is on the rock
    drilled = float(np.trapezoid((np.asarray(tr.rop) * on_rock)[proc], t[proc]))
    rec = dict(hold_s=float(hold1 - hold0), ramp_s=float(ramps[1]), rpm=float(p.rpm), wob=float(p.wob),
               level_rpm=float(np.asarray(sched.rpm)[1]), level_wob=float(np.asarray(sched.wob)[1]),
               success=bool(tr.success), whirl_before=float(np.mean(r[(t >= t_sw[0] - 50) & (t < t_sw[0])] > c_w)),
               contact_in_hold=float(np.mean(r[in_hold] > c_w)) if in_hold.any() else float("nan"),
               contact_last_100s=float(np.mean(r[t >= t1 - 100.0] > c_w)),
               rpm_last_100s=float(np.mean(np.asarray(tr.omega)[t >= t1 - 100.0])) * 60.0 / (2.0 * np.pi),
               swing_mm=[round(1e3 * s, 1) for s in swings],
               depth_lost_m=rop0 * (t_back - t_sw[0]) - drilled, duration_s=float(t_back - t_sw[0]))
    # Recovered: off the wall over the last 100 s, and drilling again (the table turning at
    # 5 rpm or more: a schedule that never restarts is not a recovery).
    rec["recovered"] = rec["success"] and rec["contact_last_100s"] == 0.0 and rec["rpm_last_100s"] >= MIN_RPM
    return rec, tr


def decay_time(swing_mm: list[float]) -> float:
    """τ (s) of the hyperbolic decay A(t) = A0 / (1 + t/τ) that quadratic drag gives a free
    swing, fitted to the largest r of successive 100 s windows (least squares on A0/A − 1)."""
    a = np.asarray(swing_mm, float)
    if a.size < 3:
        return float("nan")
    t = 100.0 * np.arange(a.size)
    y = a[0] / a - 1.0
    return float(np.sum(t * t) / np.sum(t * y)) if np.sum(t * y) > 0 else float("inf")


def scan(p, cfg) -> list[dict]:
    out = []
    for procedure in cfg["procedures"]:
        for ramp in cfg["ramps"]:
            for hold in cfg["holds"]:
                t0 = time.perf_counter()
                rec, _ = run(p, procedure, hold, ramp)
                out.append(rec)
                print(f"  {procedure:11s} hold {hold:5.0f} s ramp {ramp:3.0f} s: recovered {rec['recovered']!s:5s} "
                      f"(contact in hold {100 * rec['contact_in_hold']:4.1f}%, last 100 s "
                      f"{100 * rec['contact_last_100s']:5.1f}%, depth lost {rec['depth_lost_m']:.3f} m) "
                      f"[{time.perf_counter() - t0:.0f} s]", flush=True)
    return out


def recovery_map(p, cfg) -> dict:
    """Over an rpm x WOB grid: the shortest hold of `cfg["map_holds"]` (stop + lift, 60 s
    ramp back) after which the whirl does not return (inf: none of them)."""
    n = cfg["map_n"]
    rpms, wobs = np.linspace(20.0, 80.0, n), np.linspace(30e3, 90e3, n)
    best = np.full((n, n), np.inf)
    for i, rpm in enumerate(rpms):
        for j, wob in enumerate(wobs):
            for hold in cfg["map_holds"]:
                rec, _ = run(p.replace(rpm=float(rpm), wob=float(wob)), "stop+lift", hold, 60.0)
                if rec["recovered"]:
                    best[i, j] = hold
                    break
            print(f"  map {rpm:4.0f} rpm {wob / 1e3:5.1f} kN: shortest recovering hold {best[i, j]:g} s", flush=True)
    return {"rpm": rpms.tolist(), "wob": wobs.tolist(), "shortest_hold_s": best.tolist()}


def swing_period(t: np.ndarray, xy: np.ndarray, a: float, b: float) -> float:
    """The period (s) of r(t) in [a, b]: half the median spacing of the upward zero crossings
    of the collars' wider-swinging coordinate (x or y, `xy` (n, 2)). The free swing runs
    nearly through the centre along a line, so r = |x, y| repeats every π/ω_n, half the
    mode's period (axial ripples put small extra wiggles in r, not in x or y)."""
    m = (t >= a) & (t <= b)
    tt, q = t[m], xy[m]
    u = q[:, int(np.argmax(q.var(axis=0)))]
    i = np.flatnonzero((u[:-1] < 0) & (u[1:] >= 0))
    up = tt[i] - u[i] * (tt[i + 1] - tt[i]) / (u[i + 1] - u[i])  # linear interpolation of the crossing
    return float(np.median(np.diff(up))) / 2 if up.size > 2 else float("nan")


def phase_scan(p, cfg) -> dict:
    """Restarts timed to the swing: stop + lift, 10 s ramp back, the ramp starting at
    `cfg["phases"]` points evenly over one period of r after each hold of
    `cfg["phase_holds"]`; per run, r and dr/dt (from the run itself) when the table turns."""
    h_max = max(cfg["phase_holds"])
    _, probe = run(p, "stop+lift", h_max + 60.0, 10.0)  # one long stop: the swing's period near each hold
    t_p, xy = np.asarray(probe.t), np.asarray(probe.ys)[:, :2]
    out, periods = [], {}
    for h in cfg["phase_holds"]:
        t_h = T_WHIRL + DOWN + h
        # The period lengthens through the hold (impacts on the wall shorten it while the
        # swing is wide), so it is measured around each restart.
        period = periods[h] = swing_period(t_p, xy, t_h - 40.0, t_h + 40.0)
        for k in range(cfg["phases"]):
            rec, tr = run(p, "stop+lift", h + k * period / cfg["phases"], 10.0)
            t, r = np.asarray(tr.t), np.asarray(tr.r)
            t_go = T_WHIRL + DOWN + rec["hold_s"]
            win = (t >= t_go - period) & (t <= t_go)
            rec.update(nominal_hold_s=h, phase=k / cfg["phases"], period_s=period,
                       r_restart_mm=1e3 * float(np.interp(t_go, t, r)),
                       rdot_restart_mm_s=1e3 * float(np.interp(t_go, t, np.gradient(r, t))),
                       amplitude_mm=1e3 * float(r[win].max()))
            out.append(rec)
            print(f"  timed restart: hold {h:g} s + {k}/{cfg['phases']} of {period:.2f} s: r {rec['r_restart_mm']:5.1f} mm"
                  f" (swing {rec['amplitude_mm']:.1f} mm), dr/dt {rec['rdot_restart_mm_s']:+6.1f} mm/s: "
                  f"recovered {rec['recovered']}", flush=True)
    return {"period_s": periods, "runs": out}


def lengths_scan(p, cfg) -> list[dict]:
    """The shortest recovering stop + lift (60 s ramp back, holds `cfg["map_holds"]`) at
    other string lengths, same operating point, wall start."""
    out = []
    for length in cfg["lengths"]:
        q = p.replace(l_dp=float(length))
        nf = jd.natural_frequencies(q)
        best, rec0 = float("inf"), None
        for hold in cfg["map_holds"]:
            rec, _ = run(q, "stop+lift", hold, 60.0)
            rec0 = rec0 or rec
            if rec["recovered"]:
                best = hold
                break
        out.append(dict(l_dp=float(length), whirl_before=rec0["whirl_before"], shortest_hold_s=best,
                        lateral_hz=float(nf.lateral), first_swing_mm=rec0["swing_mm"][:1]))
        print(f"  {length:g} m: whirl before {100 * rec0['whirl_before']:.0f}%, shortest recovering hold {best:g} s",
              flush=True)
    return out


OPT_STARTS = {  # name: (level rpm, lift, hold s, ObjectiveWeights overrides)
    "from 5 rpm + lift, 100 s; default weights": (5.0, True, 100.0, {}),
    "from stop + lift, 100 s; whirl weight 10": (0.0, True, 100.0, {"whirl": 10.0}),
}


def optimised(p, cfg) -> list[dict]:
    """`optimise_schedule` (4 starts, `cfg["opt_steps"]` Adam steps) on the procedure's level
    and switch times, the first stage frozen, with bounds that allow a stop and a lift; the
    best start replayed on the exact model with `replay`'s measures."""
    out = []
    for name, (low, lift, hold, w) in OPT_STARTS.items():
        s0 = procedure_schedule(p, low, lift, hold, 60.0)
        t1 = float(s0.ramp_ends()[-1]) + AFTER
        t0 = time.perf_counter()
        res = jd.optimise_schedule(p.replace(start="wall"), s0, t1=t1,
                                   descent=jd.Descent(steps=cfg["opt_steps"], n_starts=4),
                                   objective=jd.optimise.ScheduleObjective(weights=ObjectiveWeights(**w)))
        rec, _ = replay(p, res.best)
        rec.update(start=name, t_switch=np.asarray(res.best.t_switch).tolist(), levels_rpm=np.asarray(res.best.rpm).tolist(),
                   levels_wob=np.asarray(res.best.wob).tolist(), best_start=int(res.best_index),
                   wall_s=time.perf_counter() - t0,
                   objective=[float(np.min(res.history[0])), float(np.min(res.history[-1]))])
        out.append(rec)
        print(f"  optimised {name}: levels {np.round(rec['levels_rpm'], 2).tolist()} rpm, "
              f"{np.round(np.asarray(rec['levels_wob']) / 1e3, 2).tolist()} kN, hold {rec['hold_s']:.0f} s (start "
              f"{rec['best_start']}), recovered {rec['recovered']} ({rec['wall_s']:.0f} s)", flush=True)
    return out


def figures(p, cfg, out: pathlib.Path, maps: dict | None) -> None:
    hold = cfg["holds"][-1]
    rec, tr = run(p, "stop+lift", hold, cfg["ramps"][-1])
    t, r = np.asarray(tr.t), np.asarray(tr.r)
    fig, ax = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    ax[0].plot(t, 1e3 * r, lw=0.5)
    ax[0].axhline(1e3 * float(jd.derive(p).c_w), color="k", ls="--", lw=0.8, label="wall r = c_w")
    ax[0].set_ylabel("r (mm)")
    ax[0].legend(loc="upper right", fontsize=8)
    ax[1].plot(t, np.asarray(tr.omega) * 60 / (2 * np.pi), label="table (rpm)")
    ax[1].plot(t, np.asarray(tr.wob) / 1e3, label="W_ob (kN)")
    ax[1].set_xlabel("t (s)")
    ax[1].legend(loc="upper right", fontsize=8)
    for a in ax:
        a.axvspan(T_WHIRL, T_WHIRL + DOWN + hold + cfg["ramps"][-1], color="0.9", zorder=0)
    fig.suptitle(f"Out of backward whirl from the wall start: {p.rpm:g} rpm, {float(p.wob) / 1e3:.2f} kN, "
                 f"{float(p.l_dp):g} m; stop + lift {hold:g} s, recovered: {rec['recovered']}", fontsize=9)
    fig.savefig(out / "whirl_recovery_time.png", dpi=120)
    if maps:
        fig, ax = plt.subplots(figsize=(5, 4))
        b = np.asarray(maps["shortest_hold_s"], float)
        im = ax.pcolormesh(maps["wob"], maps["rpm"], np.where(np.isfinite(b), b, np.nan), shading="nearest")
        fig.colorbar(im, ax=ax, label="shortest recovering hold (s)")
        for i, rpm in enumerate(maps["rpm"]):
            for j, wob in enumerate(maps["wob"]):
                ax.text(wob, rpm, "none" if not np.isfinite(b[i, j]) else f"{b[i, j]:g}", ha="center", fontsize=7)
        ax.set_xlabel("W_ob (N)")
        ax.set_ylabel("rpm")
        ax.set_title("stop + lift, 60 s ramp back, from the wall start", fontsize=9)
        fig.savefig(out / "whirl_recovery_map.png", dpi=120)


def main(argv=None):
    args, cfg = size_args(__doc__, SIZES, argv)
    args.out.mkdir(parents=True, exist_ok=True)
    warnings.simplefilter("ignore", jd.PenetrationWarning)  # whirl on the wall is the subject here
    p = jd.presets["bounce_whirl"]  # 5000 m, 40 rpm, 44.76 kN; wall start
    t0 = time.perf_counter()
    records = scan(p, cfg)
    long = max((r for r in records if r["procedure"] == "stop+lift"), key=lambda r: r["hold_s"])
    maps = recovery_map(p, cfg) if cfg["map_n"] else None
    phases = phase_scan(p, cfg)
    lengths = lengths_scan(p, cfg)
    opt = optimised(p, cfg) if cfg["opt_steps"] else []
    figures(p, cfg, args.out, maps)
    c = jd.derive(p)
    summary = dict(size=args.size, start="wall", t_whirl_s=T_WHIRL, after_s=AFTER, runs=records, map=maps,
                   timed_restarts=phases, lengths=lengths, optimised=opt,
                   decay_time_s=decay_time(long["swing_mm"]), m_l_kg=float(c.m_l), c_h_kg_per_m=float(c.c_h),
                   wall_s=time.perf_counter() - t0)
    (args.out / f"whirl_recovery_{args.size}.json").write_text(json.dumps(summary, indent=1))
    lines = ["| procedure | hold (s) | ramp back (s) | wall contact in hold | at the end | recovered | depth lost (m) |",
             "|---|---|---|---|---|---|---|"]
    for r in records:
        lines.append(f"| {r['procedure']} | {r['hold_s']:g} | {r['ramp_s']:g} | {100 * r['contact_in_hold']:.1f}% | "
                     f"{100 * r['contact_last_100s']:.1f}% | {'yes' if r['recovered'] else 'no'} | "
                     f"{r['depth_lost_m']:.3f} |")
    lines += ["", "Restarts timed to the swing (stop + lift, 10 s ramp back):", "",
              "| hold (s) | r's period there (s) | phases that recover | r at restart of those (mm) | r at restart of the others (mm) |",
              "|---|---|---|---|---|"]
    for h in cfg["phase_holds"]:
        rs = [r for r in phases["runs"] if r["nominal_hold_s"] == h]
        ok = [f"{r['r_restart_mm']:.0f}" for r in rs if r["recovered"]]
        no = [f"{r['r_restart_mm']:.0f}" for r in rs if not r["recovered"]]
        lines.append(f"| {h:g} | {phases['period_s'][h]:.2f} | {len(ok)} of {len(rs)} | {', '.join(ok) or '-'} | {', '.join(no) or '-'} |")
    if lengths:
        lines += ["", "| length (m) | lateral mode (Hz) | whirl before | shortest recovering stop + lift (s) |",
                  "|---|---|---|---|"]
        lines += [f"| {r['l_dp']:g} | {r['lateral_hz']:.4f} | {100 * r['whirl_before']:.0f}% | {r['shortest_hold_s']:g} |"
                  for r in lengths]
    if opt:
        lines += ["", "| optimise_schedule | levels rpm | levels W_ob (kN) | hold (s) | recovered | depth lost (m) | "
                  "objective |", "|---|---|---|---|---|---|---|"]
        lines += [f"| {r['start']} | {', '.join(f'{v:.2f}' for v in r['levels_rpm'])} | "
                  f"{', '.join(f'{v / 1e3:.2f}' for v in r['levels_wob'])} | {r['hold_s']:.0f} | "
                  f"{'yes' if r['recovered'] else 'no'} | {r['depth_lost_m']:.3f} | "
                  f"{r['objective'][0]:+.3f} -> {r['objective'][1]:+.3f} |" for r in opt]
    (args.out / f"whirl_recovery_{args.size}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"lateral swing decay time (A0/(1 + t/τ) fit, stop + lift {long['hold_s']:g} s): "
          f"τ = {summary['decay_time_s']:.0f} s; wrote {args.out}")


if __name__ == "__main__":
    main()
