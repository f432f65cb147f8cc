"""The paper's qualitative claims, scored against jaxdrill.

Each claim of sections 3-5 of the paper is turned into a test on sweeps (or replays) of the
model, with a stated criterion; values read off the paper's figures (an onset length, a
critical-free speed range) pass within ±25% (`TOL`). The sweeps carry `eps` and `tau` as
extra grid axes, so one call scores many (ε, τ) pairs at once: this is what
`calibrate.py` uses.

    python experiments/claims.py                     # defaults (ε = 100, τ = 10), every start
    python experiments/claims.py --eps 100 --tau 3   # another pair
    python experiments/claims.py --size calib        # coarser grids (what calibrate.py uses)
    python experiments/claims.py --starts own        # only the presets' own starts
    python experiments/claims.py --pipe-segments 20 --size calib   # on the distributed pipe (docs/model.md section 10)

The model is multistable (docs/model.md section 5b), so every claim is scored under each
start of `--starts`: "own" (each preset's own start: `bounce_whirl` on the wall,
`bounce_stickslip` from rest, the rest steady), and "steady", "wall", "rest" for every run.
A claim that no start reproduces gets a "mechanism" where a measurement explains it: which
starts produce its regime at all (from the same sweeps) and, for whirl, the smallest lateral
kick that tips the 5000 m string into whirl across 10-80 rpm (`jd.whirl_threshold`); for the
six bit-bounce claims (4, 7, 10, 12, 17, 19), the measurement of `experiments/mechanisms.py`
(the linear bit-bounce boundary and plausible-range scans of s_o and c_a), read from its
`mechanisms_<size>.json` in `--out` when it has run. The score counts claims "reproduced or
explained" and names those still open.

Writes `claims_<size>_eps<ε>_tau<τ>.json` and `.md` (the table) to `--out` (default
`experiments/out/`); sweeps are saved under `--out/claims_sweeps/` and reused by reruns.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import sys
import time

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402

import jaxdrill as jd  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
TOL = 0.25  # relative tolerance on values read off the paper's figures
WOB_LOW, WOB_FIG7, WOB_FIG11, WOB_HIGH = 22.24e3, 67.72e3, 66.72e3, 88.96e3  # N, as printed
D_WELL_26IN = 0.6604  # m

SIZES = {
    # lengths (points over 100-10 000 m), rpm step (10-80 rpm), horizon and window start (s)
    "smoke": dict(n_len=6, rpm_step=14.0, t1=40.0, t_transient=20.0, stage=30.0),  # tests the code only
    "calib": dict(n_len=34, rpm_step=2.0, t1=200.0, t_transient=100.0, stage=150.0),
    "default": dict(n_len=100, rpm_step=1.0, t1=200.0, t_transient=100.0, stage=150.0),
    "full": dict(n_len=397, rpm_step=0.25, t1=400.0, t_transient=200.0, stage=300.0),
}


@dataclasses.dataclass(frozen=True)
class Claim:
    key: str
    paper: str  # where the paper says it
    text: str  # the claim, in the paper's words as far as possible
    criterion: str  # how jaxdrill scores it
    figure: str  # where jaxdrill shows it


CLAIMS = [
    Claim("normal", "Sec. 3.1, Fig. 2", "Normal operation at Table 2 (2000 m, 30 rpm, 44.76 kN): no critical vibration",
          "preset `normal`: no bit-bounce, stick-slip or whirl in the window", "notebooks/01_typical_responses"),
    Claim("bounce_stickslip", "Sec. 3.2, Fig. 3", "Bit-bounce with stick-slip at 5000 m and 20 rpm",
          "preset `bounce_stickslip`: bit-bounce and stick-slip", "notebooks/01_typical_responses"),
    Claim("bounce_whirl", "Sec. 3.3, Fig. 4", "Bit-bounce with backward whirl at 5000 m and 40 rpm",
          "preset `bounce_whirl`: bit-bounce and backward whirl", "notebooks/01_typical_responses"),
    Claim("fig5_onset", "Sec. 4.1, Fig. 5", "22.24 kN, reset: efficient up to about 1500 m, bit-bounce dominates beyond",
          "bounce onset (first bouncing length from which ≥ half of the longer ones bounce) within 1500 m ± 25%",
          "docs/figures/fig05_06_length_22kN.png"),
    Claim("fig5_whirl", "Sec. 4.1, Fig. 5", "22.24 kN, reset: whirl at higher depths (around 7000 m and beyond 8000 m)",
          "whirl at some length ≥ 6000 m", "docs/figures/fig05_06_length_22kN.png"),
    Claim("fig6_fewer", "Sec. 4.1, Fig. 6", "22.24 kN: fewer critical vibrations with the previous state than with reset",
          "fewer critical points along l_dp in continue mode than in reset mode", "docs/figures/fig05_06_length_22kN.png"),
    Claim("fig6_extends", "Sec. 4.1, Fig. 6", "22.24 kN, previous state: appropriate conditions extend to about 7000 m",
          "≥ 90% of lengths ≤ 7000 m free of critical vibration in continue mode", "docs/figures/fig05_06_length_22kN.png"),
    Claim("fig7_onset", "Sec. 4.1, Fig. 7", "67.72 kN, reset: bit-bounce starts at about 3000 m",
          "bounce onset within 3000 m ± 25%", "notebooks/02_length_wob_diameter"),
    Claim("fig8_fewer", "Sec. 4.1, Fig. 8", "67.72 kN: fewer critical vibrations with the previous state",
          "fewer critical points in continue mode than in reset mode", "notebooks/02_length_wob_diameter"),
    Claim("fig8_free", "Sec. 4.1, Fig. 8", "67.72 kN, previous state: no critical vibration except near 500 m and near 10 000 m",
          "≥ 90% of lengths in 1000-9000 m free of critical vibration in continue mode", "notebooks/02_length_wob_diameter"),
    Claim("fig9_stickslip", "Sec. 4.1, Fig. 9", "26-inch well: stick-slip preponderant, no whirl",
          "stick-slip at ≥ half of the lengths and whirl at none (reset, 22.24 kN)", "notebooks/02_length_wob_diameter"),
    Claim("fig10_up", "Sec. 4.2, Fig. 10", "5000 m, 22.24 kN, up-sweep: critical-free until about 30 rpm, bit-bounce and whirl dominate above",
          "first critical speed of the up-sweep within 30 rpm ± 25%, and bounce or whirl at ≥ half of the speeds above it",
          "docs/figures/fig10_rpm_sweeps_22kN.png"),
    Claim("fig10_down", "Sec. 4.2, Fig. 10", "5000 m, 22.24 kN, down-sweep: critical-free below about 20 rpm",
          "lowest critical speed of the down-sweep within 20 rpm ± 25% (critical-free below it)",
          "docs/figures/fig10_rpm_sweeps_22kN.png"),
    Claim("fig11_wider", "Sec. 4.2, Fig. 11", "66.72 kN widens the range of non-critical responses (against 22.24 kN)",
          "more critical-free speeds (up- plus down-sweep) at 66.72 kN than at 22.24 kN", "docs/figures/fig11_rpm_sweeps_67kN.png"),
    Claim("fig11_stickslip", "Sec. 4.2, Fig. 11", "66.72 kN induces stick-slip at low rotation, especially on the down-sweep",
          "stick-slip at some speed ≤ 30 rpm on the 66.72 kN down-sweep", "docs/figures/fig11_rpm_sweeps_67kN.png"),
    Claim("fig13_start", "Sec. 5, Fig. 13", "45 rpm, 66.72 kN, 5000 m: bit-bounce and whirl",
          "first stage of the Fig. 12 strategy: bit-bounce and whirl", "notebooks/05_mitigation"),
    Claim("fig14_low", "Sec. 5, Fig. 14", "Down to 20 rpm: bit-bounce and whirl disappear",
          "second stage (20 rpm): no bit-bounce, no whirl", "notebooks/05_mitigation"),
    Claim("fig15_back", "Sec. 5, Fig. 15", "Back up to 40 rpm: bit-bounce not eliminated but less critical than at 45 rpm",
          "third stage: bit-bounce, with a smaller off-rock fraction than the first stage", "notebooks/05_mitigation"),
    Claim("fig17_wob", "Sec. 5, Figs. 16-17", "With W_ob raised to 88.96 kN: at 40 rpm bit-bounce eliminated, whirl as before",
          "third stage of the Fig. 16 strategy: no bit-bounce; whirl present iff present in its first stage",
          "notebooks/05_mitigation"),
]
CLAIM_KEYS = [c.key for c in CLAIMS]


# ------------------------------------------------------------------------------ sweeps


def _axes(size: str) -> tuple[np.ndarray, np.ndarray]:
    s = SIZES[size]
    lengths = np.linspace(100.0, 10_000.0, s["n_len"])
    rpms = np.arange(10.0, 80.0 + 1e-9, s["rpm_step"])
    return lengths, rpms


def run_sweeps(eps, tau, *, size: str = "default", out: pathlib.Path, families=None, progress=False,
               stiffness: str = "paper", start: str | None = None, pipe: tuple[int, float] = (0, 0.0)) -> dict:
    """All sweeps the claims need, with `eps` × `tau` as the first two grid axes, every
    point from `start` (None: each preset's own start); `pipe` = (pipe_segments, c_a_pipe)
    of the drill pipe (docs/model.md section 10; (0, 0): the paper's lumped pipe).

    Returns name -> `SweepResult` (arrays indexed [eps, tau, ...]) and "mitigation" ->
    per-pair stage records of the paper's two strategies."""
    eps = np.atleast_1d(np.asarray(eps, float))
    tau = np.atleast_1d(np.asarray(tau, float))
    cfg = SIZES[size]
    lengths, rpms = _axes(size)
    kw = dict(t1=cfg["t1"], t_transient=cfg["t_transient"], progress=progress)
    et = {"eps": eps, "tau": tau}
    values = lambda a: "-".join(f"{v:g}" for v in a)  # noqa: E731
    tag = (("" if stiffness == "paper" else f"{stiffness}_") + ("" if start is None else f"{start}_")
           + _pipe_tag(pipe) + f"{size}_e{values(eps)}_t{values(tau)}")
    out = pathlib.Path(out) / "claims_sweeps"
    out.mkdir(parents=True, exist_ok=True)
    def preset(name):  # docs/model.md section 3 item 6: "paper" (default) or "consistent" lateral stiffness
        p = jd.presets[name].replace(lateral_stiffness=stiffness, pipe_segments=pipe[0], c_a_pipe=pipe[1])
        return p if start is None else p.replace(start=start)

    normal = preset("normal")
    plan = {
        "normal": (normal, {**et}, {}),
        "bounce_stickslip": (preset("bounce_stickslip"), {**et}, {}),
        "bounce_whirl": (preset("bounce_whirl"), {**et}, {}),
        "length_reset": (normal, {**et, "wob": [WOB_LOW, WOB_FIG7], "l_dp": lengths}, {}),
        "well26_reset": (normal.replace(d_well=D_WELL_26IN, wob=WOB_LOW), {**et, "l_dp": lengths}, {}),
        "length_prev": (normal, {**et, "wob": [WOB_LOW, WOB_FIG7], "l_dp": lengths}, dict(mode="continue", axis="l_dp")),
        "rpm_up": (normal.replace(l_dp=5000.0), {**et, "wob": [WOB_LOW, WOB_FIG11], "rpm": rpms},
                   dict(mode="continue", axis="rpm")),
        "rpm_down": (normal.replace(l_dp=5000.0), {**et, "wob": [WOB_LOW, WOB_FIG11], "rpm": rpms},
                     dict(mode="continue", axis="rpm", reverse=True)),
    }
    families = list(plan) + ["mitigation"] if families is None else list(families)
    res = {}
    for name in families:
        if name == "mitigation":
            res[name] = _mitigation(eps, tau, cfg["stage"], out / f"mitigation_{tag}.json", stiffness, start, pipe)
            continue
        p, grid, extra = plan[name]
        t0 = time.perf_counter()
        # overwrite: a result saved with other settings (e.g. by an older jaxdrill) is replaced
        res[name] = jd.sweep(p, grid, out=out / f"{name}_{tag}.npz", overwrite=True, **kw, **extra)
        print(f"  {name}: {res[name].result.size} points in {time.perf_counter() - t0:.0f} s", flush=True)
    return res


def _pipe_tag(pipe) -> str:
    return "" if pipe[0] == 0 else f"pipe{pipe[0]}_ca{pipe[1]:g}_"


def _mitigation(eps, tau, stage, path: pathlib.Path, stiffness: str = "paper", start: str | None = None,
                pipe: tuple[int, float] = (0, 0.0)) -> dict:
    """Stage records of the paper's two strategies (Figs. 12 and 16) for every (ε, τ)."""
    if path.exists():
        return json.loads(path.read_text())
    t0 = time.perf_counter()
    p = jd.presets["mitigation"].replace(lateral_stiffness=stiffness, pipe_segments=pipe[0], c_a_pipe=pipe[1])
    p = p if start is None else p.replace(start=start)
    strategies = {"rpm": jd.optimise.paper_strategy_rpm(stage=stage), "rpm_wob": jd.optimise.paper_strategy_rpm_wob(stage=stage)}
    t1 = 3 * stage + 2 * 10.0
    out = {}
    for name, s in strategies.items():
        rows = []
        for e in eps:
            row = []
            for t in tau:
                recs = jd.replay_strategy(p.replace(eps=float(e), tau=float(t)), s, t1=t1)
                row.append([_stage_row(r) for r in recs])
            rows.append(row)
        out[name] = rows
    path.write_text(json.dumps(out))
    print(f"  mitigation: {2 * len(eps) * len(tau)} replays in {time.perf_counter() - t0:.0f} s", flush=True)
    return out


_STAGE_FLAGS = ("bit_bounce", "whirl", "backward_whirl", "stick_slip")


def _stage_row(stage) -> dict:
    """What the claims keep of a replayed `Stage`: its flags, off-rock fraction, mean ROP
    and result code (plain values, for the JSON cache)."""
    reg = stage.regime
    return {**{k: bool(getattr(reg, k)) for k in _STAGE_FLAGS},
            "off_rock_fraction": float(reg.metrics["off_rock_fraction"]), "mean_rop": float(reg.metrics["mean_rop"]),
            "result": float(reg.result)}


# ------------------------------------------------------------------------------ scoring


def _flags_at(res, *index) -> dict:
    """The flags of a `SweepResult` at a leading index (e.g. one (ε, τ) pair and WOB)."""
    return {k: v[index] for k, v in res.flags.items()}


def _critical(flags) -> np.ndarray:
    return flags["bit_bounce"] | flags["stick_slip"] | flags["whirl"]


def _onset(x: np.ndarray, bounce: np.ndarray) -> float:
    """First x that bounces and from which at least half of the larger x bounce (NaN if none)."""
    for i in np.flatnonzero(bounce):
        if np.mean(bounce[i:]) >= 0.5:
            return float(x[i])
    return float("nan")


def _near(v, target) -> bool:
    return bool(np.isfinite(v) and abs(v - target) <= TOL * target)


def _first_critical(x: np.ndarray, crit: np.ndarray) -> float:
    i = np.flatnonzero(crit)
    return float(x[i[0]]) if i.size else float("inf")


def score(res: dict, size: str = "default") -> dict:
    """claim key -> {"pass": bool array [eps, tau], "value": list of per-pair strings}.

    Claims whose sweeps are missing from `res` are "not evaluated" (and not passed)."""
    lengths, rpms = _axes(size)
    any_sweep = next(v for v in res.values() if isinstance(v, jd.SweepResult))
    ne, nt = any_sweep.shape[:2]
    # claims whose sweeps are not in `res` stay unscored ("not evaluated", not passed)
    out = {k: {"pass": np.zeros((ne, nt), bool), "value": [["not evaluated"] * nt for _ in range(ne)]}
           for k in CLAIM_KEYS}

    def put(key, i, j, ok, text):
        out[key]["pass"][i, j] = bool(ok)
        out[key]["value"][i][j] = text

    have = set(res)
    for i in range(ne):
        for j in range(nt):
            for name, want in (("normal", None), ("bounce_stickslip", "stick_slip"), ("bounce_whirl", "backward_whirl")):
                if name in have:
                    f = _flags_at(res[name], i, j)
                    ok = not _critical(f) if want is None else (f["bit_bounce"] and f[want])
                    put(name, i, j, ok, _regime(f))
            if "length_reset" in have:
                lr = res["length_reset"]
                for w, key_on, target in ((0, "fig5_onset", 1500.0), (1, "fig7_onset", 3000.0)):
                    on = _onset(lengths, lr.flags["bit_bounce"][i, j, w])
                    put(key_on, i, j, _near(on, target), f"onset {on:.0f} m" if np.isfinite(on) else "no onset")
                whirl_deep = lr.flags["whirl"][i, j, 0][lengths >= 6000.0]
                put("fig5_whirl", i, j, whirl_deep.any(), f"whirl at {int(whirl_deep.sum())} lengths ≥ 6000 m")
            if "length_prev" in have:
                lp = res["length_prev"]
                if "length_reset" in have:
                    for w, key in ((0, "fig6_fewer"), (1, "fig8_fewer")):
                        cr = int(_critical(_flags_at(lr, i, j, w)).sum())
                        cp = int(_critical(_flags_at(lp, i, j, w)).sum())
                        put(key, i, j, cp < cr, f"critical points: previous {cp}, reset {cr} (of {lengths.size})")
                crit_p = _critical(_flags_at(lp, i, j, 0))
                free = 1 - crit_p[lengths <= 7000.0].mean()
                put("fig6_extends", i, j, free >= 0.9, f"{100 * free:.0f}% of lengths ≤ 7000 m critical-free")
                crit_p = _critical(_flags_at(lp, i, j, 1))
                free = 1 - crit_p[(lengths >= 1000.0) & (lengths <= 9000.0)].mean()
                put("fig8_free", i, j, free >= 0.9, f"{100 * free:.0f}% of 1000-9000 m critical-free")
            if "well26_reset" in have:
                wr = res["well26_reset"]
                ss, wh = wr.flags["stick_slip"][i, j], wr.flags["whirl"][i, j]
                put("fig9_stickslip", i, j, ss.mean() >= 0.5 and not wh.any(),
                    f"stick-slip at {100 * ss.mean():.0f}% of lengths, whirl at {int(wh.sum())}")
            if {"rpm_up", "rpm_down"} <= have:
                up, dn = res["rpm_up"], res["rpm_down"]
                fr = {}
                for w in (0, 1):
                    cu = _critical(_flags_at(up, i, j, w))
                    cd = _critical(_flags_at(dn, i, j, w))
                    fr[w] = (cu, cd)
                cu, cd = fr[0]
                r_up = _first_critical(rpms, cu)
                above = rpms > r_up
                bw = up.flags["bit_bounce"][i, j, 0] | up.flags["whirl"][i, j, 0]
                dom = bw[above].mean() if above.any() else 0.0
                put("fig10_up", i, j, _near(r_up, 30.0) and dom >= 0.5,
                    f"first critical {r_up:g} rpm; bounce/whirl above it at {100 * dom:.0f}%")
                r_dn = _first_critical(rpms, cd)
                put("fig10_down", i, j, _near(r_dn, 20.0), f"critical-free below {r_dn:g} rpm")
                n_low = int((~fr[0][0]).sum() + (~fr[0][1]).sum())
                n_high = int((~fr[1][0]).sum() + (~fr[1][1]).sum())
                put("fig11_wider", i, j, n_high > n_low,
                    f"critical-free speeds: {n_high} at 66.72 kN, {n_low} at 22.24 kN")
                ssd = dn.flags["stick_slip"][i, j, 1] & (rpms <= 30.0)
                put("fig11_stickslip", i, j, ssd.any(), f"stick-slip at {int(ssd.sum())} speeds ≤ 30 rpm")
            if "mitigation" in have:
                a = res["mitigation"]["rpm"][i][j]
                b = res["mitigation"]["rpm_wob"][i][j]
                put("fig13_start", i, j, a[0]["bit_bounce"] and a[0]["whirl"], _stage_text(a[0]))
                put("fig14_low", i, j, not a[1]["bit_bounce"] and not a[1]["whirl"], _stage_text(a[1]))
                put("fig15_back", i, j, a[2]["bit_bounce"] and a[2]["off_rock_fraction"] < a[0]["off_rock_fraction"],
                    f"{_stage_text(a[2])} (first stage {100 * a[0]['off_rock_fraction']:.0f}% off)")
                put("fig17_wob", i, j, (not b[2]["bit_bounce"]) and (b[2]["whirl"] == b[0]["whirl"]),
                    _stage_text(b[2]))
    return out


def _regime(f) -> str:
    names = [n for n, k in (("bit-bounce", "bit_bounce"), ("stick-slip", "stick_slip")) if f[k]]
    if f["whirl"]:
        names.append("backward whirl" if f["backward_whirl"] else "forward whirl")
    return " + ".join(names) or "normal"


def _stage_text(r: dict) -> str:
    return f"{_regime(r)}, {100 * r['off_rock_fraction']:.0f}% off the rock"


def table(scored: dict, i: int = 0, j: int = 0) -> str:
    """Markdown table of the claims for one (ε, τ) pair."""
    lines = ["| # | paper | claim | criterion | jaxdrill | reproduced | shown in |", "|---|---|---|---|---|---|---|"]
    for n, c in enumerate(CLAIMS, 1):
        s = scored[c.key]
        lines.append(f"| {n} | {c.paper} | {c.text} | {c.criterion} | {s['value'][i][j]} | "
                     f"{'yes' if s['pass'][i, j] else 'no'} | {c.figure} |")
    total = sum(bool(scored[k]["pass"][i, j]) for k in CLAIM_KEYS)
    lines.append(f"\nScore: {total} of {len(CLAIMS)} claims reproduced.")
    return "\n".join(lines)


def totals(scored: dict) -> np.ndarray:
    return sum(scored[k]["pass"].astype(int) for k in CLAIM_KEYS)


# ------------------------------------------------------------------------------ starts

STARTS = ("own", "steady", "wall", "rest")
# The claims whose criterion is the presence of one regime (whirl, stick-slip), which the
# start selects: a measured start mechanism can explain them. Claims that also ask for an
# onset length or speed, or for bit-bounce to vanish (Figs. 10, 14, 17), it cannot.
WHIRL_CLAIMS = ("bounce_whirl", "fig5_whirl", "fig13_start")
STICK_CLAIMS = ("bounce_stickslip", "fig9_stickslip", "fig11_stickslip")


def regime_fractions(res: dict) -> dict:
    """Fraction of all swept points (every sweep of `res`) with each flag."""
    sweeps = [v for v in res.values() if isinstance(v, jd.SweepResult)]
    out = {}
    for k in ("bit_bounce", "stick_slip", "whirl"):
        hit = sum(int(np.sum(s.flags[k] & ~s.failed)) for s in sweeps)
        total = sum(int(np.sum(~s.failed)) for s in sweeps)
        out[k] = hit / max(total, 1)
    return out


def whirl_kicks(size: str, stiffness: str = "paper", pipe: tuple[int, float] = (0, 0.0)) -> dict:
    """The smallest radial lateral kick (m/s) of the steady start that whirls, at 5000 m and
    22.24 kN over 10-80 rpm (`jd.whirl_threshold`), with the linear estimate."""
    n = 4 if size == "smoke" else 8
    p = jd.presets["normal"].replace(l_dp=5000.0, wob=WOB_LOW, lateral_stiffness=stiffness, start="steady",
                                     pipe_segments=pipe[0], c_a_pipe=pipe[1])
    t1 = 40.0 if size == "smoke" else 100.0
    th = jd.whirl_threshold(p, {"rpm": np.linspace(10.0, 80.0, n)}, v_max=0.2, iterations=4 if size == "smoke" else 6,
                            t1=t1)
    return {"rpm": th.coords["rpm"].tolist(), "lo": th.lo.tolist(), "hi": th.hi.tolist(), "linear": th.linear.tolist()}


def mechanisms(fractions: dict, kicks: dict) -> dict:
    """claim key -> (explained: bool, text) for the claims whose regime the start selects:
    whirl (explained when no start-free sweep point whirls from the steady start, every
    wall start does, and one finite kick range tips every speed into whirl) and stick-slip
    (explained when it appears only from rest)."""
    f = fractions
    hi = np.asarray(kicks["hi"], float)
    lin = np.asarray(kicks["linear"], float)
    finite = np.all(np.isfinite(hi))
    w_text = (f"whirl is chosen by the start, not the speed: whirling points steady {100 * f['steady']['whirl']:.0f}%, "
              f"wall {100 * f['wall']['whirl']:.0f}%, rest {100 * f['rest']['whirl']:.0f}%; at 5000 m, 22.24 kN a radial "
              f"kick of {np.nanmin(hi):.3f}-{np.nanmax(hi):.3f} m/s tips the steady orbit into whirl at "
              + ("every speed" if finite else f"{int(np.sum(np.isfinite(hi)))} of {hi.size} speeds")
              + f" of {kicks['rpm'][0]:g}-{kicks['rpm'][-1]:g} rpm (linear estimate ω_n (c_w − e_o) = "
              f"{np.nanmin(lin):.3f}-{np.nanmax(lin):.3f} m/s), so whirl is not rpm-selective")
    w_ok = bool(f["steady"]["whirl"] < 0.1 and f["wall"]["whirl"] > 0.9 and finite)
    s_text = (f"stick-slip is chosen by the start: points with stick-slip steady {100 * f['steady']['stick_slip']:.0f}%, "
              f"wall {100 * f['wall']['stick_slip']:.0f}%, rest {100 * f['rest']['stick_slip']:.0f}%")
    s_ok = bool(f["rest"]["stick_slip"] > 2 * max(f["steady"]["stick_slip"], f["wall"]["stick_slip"], 1e-3))
    out = {k: (w_ok, w_text) for k in WHIRL_CLAIMS}
    out.update({k: (s_ok, s_text) for k in STICK_CLAIMS})
    return out


def measured_mechanisms(out: pathlib.Path, size: str) -> tuple[dict, str | None]:
    """claim key -> (explained, text) from `experiments/mechanisms.py`'s JSON in `out` (the
    same size if there, else its default size), with the file's name; ({}, None) if absent."""
    for s in dict.fromkeys((size, "default")):
        path = pathlib.Path(out) / f"mechanisms_{s}.json"
        if path.exists():
            m = json.loads(path.read_text())["claims"]
            return {k: (bool(v["explained"]), f"{v['text']} [mechanisms.py, size {s}]") for k, v in m.items()}, path.name
    return {}, None


def start_table(scored: dict, mech: dict) -> tuple[str, dict]:
    """Markdown table: one column per start (reproduced yes/no and jaxdrill's value), and a
    mechanism for the claims no start reproduces. Returns (text, counts)."""
    starts = list(scored)
    head = "| # | paper | claim | " + " | ".join(starts) + " | mechanism (claims no start reproduces) |"
    lines = [head, "|" + "---|" * (4 + len(starts))]
    n_any = n_expl = 0
    still_open = []
    for n, c in enumerate(CLAIMS, 1):
        cells = []
        hit = False
        for s in starts:
            ok = bool(scored[s][c.key]["pass"][0, 0])
            hit |= ok
            cells.append(f"{'**yes**' if ok else 'no'}: {scored[s][c.key]['value'][0][0]}")
        m = ""
        if not hit and c.key in mech:
            ok, text = mech[c.key]
            m = ("explained: " if ok else "not explained: ") + text
            n_expl += ok
        elif not hit:
            m = "not explained"
        if not hit and not m.startswith("explained"):
            still_open.append(n)
        n_any += hit
        lines.append(f"| {n} | {c.paper} | {c.text} | " + " | ".join(cells) + f" | {m} |")
    counts = {s: sum(bool(scored[s][k]["pass"][0, 0]) for k in CLAIM_KEYS) for s in starts}
    lines.append("")
    lines.append("Scores: " + ", ".join(f"{s} {counts[s]} of {len(CLAIMS)}" for s in starts)
                 + f"; reproduced under some start: {n_any}; explained by a measured mechanism: {n_expl}; "
                 f"reproduced or explained: {n_any + n_expl} of {len(CLAIMS)}; open: "
                 + (", ".join(f"claim {n}" for n in still_open) or "none") + ".")
    return "\n".join(lines), dict(per_start=counts, any_start=n_any, explained=n_expl, open=still_open)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--eps", type=float, default=float(jd.DrillString().eps))
    ap.add_argument("--tau", type=float, default=float(jd.DrillString().tau))
    ap.add_argument("--size", choices=list(SIZES), default="default")
    ap.add_argument("--stiffness", choices=["paper", "consistent"], default="paper",
                    help="lateral stiffness form (docs/model.md section 3 item 6)")
    ap.add_argument("--starts", default=",".join(STARTS),
                    help=f"comma-separated starts to score under (of {', '.join(STARTS)}; 'own' = each preset's own)")
    ap.add_argument("--pipe-segments", type=int, default=0,
                    help="the drill pipe as N segments (docs/model.md section 10; 0: the paper's lumped pipe)")
    ap.add_argument("--c-a-pipe", type=float, default=0.0, help="the pipe's axial damping, N s/m per m")
    ap.add_argument("--out", type=pathlib.Path, default=HERE / "out")
    ap.add_argument("--data", default=None, metavar="NAME",
                    help="also write the scores to docs/data/NAME.json, the data file the pages quote")
    args = ap.parse_args(argv)
    pipe = (args.pipe_segments, args.c_a_pipe)
    starts = [s for s in args.starts.split(",") if s]
    bad = sorted(set(starts) - set(STARTS))
    if bad:
        ap.error(f"--starts: unknown {bad}; use some of {', '.join(STARTS)}")
    t0 = time.perf_counter()
    scored, fractions, sections = {}, {}, []
    for s in starts:
        print(f"start {s}:", flush=True)
        res = run_sweeps([args.eps], [args.tau], size=args.size, out=args.out, stiffness=args.stiffness,
                         start=None if s == "own" else s, pipe=pipe)
        scored[s] = score(res, args.size)
        fractions[s] = regime_fractions(res)
        sections.append(f"### Start: {s}\n\n" + table(scored[s]))
    kicks = whirl_kicks(args.size, args.stiffness, pipe) if {"steady", "wall", "rest"} <= set(starts) else None
    mech = mechanisms(fractions, kicks) if kicks is not None else {}
    measured, source = measured_mechanisms(args.out, args.size)  # the six bit-bounce claims (mechanisms.py)
    mech.update(measured)
    summary, counts = start_table(scored, mech)
    md = "\n\n".join([summary] + sections)
    print(md)
    extra = ("" if args.stiffness == "paper" else f"_{args.stiffness}") + ("" if pipe[0] == 0 else "_" + _pipe_tag(pipe)[:-1])
    stem = args.out / f"claims_{args.size}_eps{args.eps:g}_tau{args.tau:g}{extra}"
    args.out.mkdir(parents=True, exist_ok=True)
    stem.with_suffix(".md").write_text(md + "\n")
    doc = json.dumps(
        {"eps": args.eps, "tau": args.tau, "size": args.size, "stiffness": args.stiffness, "version": jd.__version__,
         "pipe_segments": pipe[0], "c_a_pipe": pipe[1],
         "starts": {s: {"claims": {k: {"pass": bool(v["pass"][0, 0]), "value": v["value"][0][0]}
                                   for k, v in scored[s].items()},
                        "score": int(totals(scored[s])[0, 0]), "regime_fractions": fractions[s]} for s in starts},
         "whirl_kicks": kicks, "mechanisms_file": source, "mechanisms": {k: {"explained": ok, "text": t} for k, (ok, t) in mech.items()},
         "counts": counts, "of": len(CLAIMS), "summary_table": summary.splitlines(),
         "command": " ".join(["python", "experiments/claims.py", *(argv if argv is not None else sys.argv[1:])])},
        indent=1)
    stem.with_suffix(".json").write_text(doc)
    if args.data:
        (HERE.parent / "docs" / "data" / f"{args.data}.json").write_text(doc)
    print(f"wrote {stem}.md/.json in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
