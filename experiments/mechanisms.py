"""Measured mechanisms for the six claims of the paper the model reproduces from no start.

Claims 4, 7, 10, 12, 17 and 19 of docs/results.md ask for bit-bounce to start later or to
vanish where jaxdrill bounces. This script measures why:

(a) the axial mode's linear bit-bounce boundary W_c (`jd.axial_response`, docs/model.md
    section 6b) drawn over two simulated regime maps, an rpm × W_ob map at 5000 m and a
    length × W_ob map at 30 rpm, every point reset from the steady start; the agreement of
    "bounces iff W_ob < W_c" with the simulated flag (fraction and confusion counts), and
    the factor κ for which "bounces iff W_ob < κ W_c" separates the map best (the bouncing
    state coexists above W_c: section 6b);
(b) for each claim: the linear prediction at its point, the simulated result from the
    steady start and from rest (the model is multistable, section 5b), and scans of the
    rock-surface amplitude s_o and the axial damping c_a within their plausible ranges
    (`jd.PARAMETER_INFO[...].plausible`) under the claim's own criterion
    (`experiments/claims.py`), naming the value, if any, that gives the paper's result.
    The values are explanations, not new defaults: nothing of the model is changed.

    python experiments/mechanisms.py                  # default size (a few minutes on 2 cores)
    python experiments/mechanisms.py --size smoke     # tests the code only

Writes `mechanisms_<size>.json`, `.md` (the table) and `mechanisms_<size>.png` (the maps
with W_c) to `--out` (default `experiments/out/`).
"""

from __future__ import annotations

import _common  # noqa: F401  (first: one host device per core)

import argparse  # noqa: E402
import json  # noqa: E402
import pathlib  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

import claims as C  # noqa: E402
import jaxdrill as jd  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
KEYS = ("fig5_onset", "fig6_extends", "fig8_free", "fig10_up", "fig14_low", "fig17_wob")
SIZES = {
    # maps: (n_rpm, n_wob) at 5000 m and (n_len, n_wob) at 30 rpm; n_len/n_cont lengths of the
    # reset/continue length sweeps; rpm_step of the up-sweep; run horizon, window, stage (s)
    "smoke": dict(map_rpm=(3, 3), map_len=(4, 3), n_len=5, n_cont=4, rpm_step=35.0, t1=40.0, t_transient=20.0,
                  stage=30.0, s_o=(1e-3, 0.5e-3), c_a=(4e3, 4e4), k_c=(2.5e7, 1e8), n_b=(3.0, 4.0)),
    "default": dict(map_rpm=(24, 24), map_len=(40, 12), n_len=40, n_cont=25, rpm_step=1.0, t1=200.0,
                    t_transient=100.0, stage=150.0, s_o=(1e-3, 0.9e-3, 0.75e-3, 0.5e-3, 0.25e-3),
                    c_a=(4e3, 1e4, 2e4, 4e4, 1e5), k_c=(2.5e7, 1e7, 5e7, 1e8, 1e9), n_b=(3.0, 4.0, 5.0, 6.0),
                    # finer scans for the onset (claim 4: reset sweeps are cheap)
                    onset_s_o=(1e-3, 0.95e-3, 0.9e-3, 0.85e-3, 0.8e-3, 0.75e-3, 0.5e-3, 0.25e-3),
                    onset_k_c=(2.5e7, 2e7, 1.75e7, 1.5e7, 1.25e7, 1e7, 5e7, 1e8, 1e9),
                    continue_k_c=(2.5e7, 5e7, 1e9, 1e10)),  # up to the top of k_c's range (claims 7, 10)
}
# the parameters scanned for each claim (the first value of each scan is the default); the
# continuation sweeps (slow: one run after another) scan every other value
SCANS = {"onset": ("s_o", "c_a", "k_c", "n_b"), "continue": ("s_o", "c_a", "k_c"), "upsweep": ("s_o", "c_a", "k_c"),
         "mitigation": ("s_o", "c_a", "k_c", "n_b")}
UNITS = {"s_o": "m", "c_a": "N s/m", "k_c": "N/m", "n_b": "-"}


def _check_plausible():
    for cfg in SIZES.values():
        for f in UNITS:
            lo, hi = jd.PARAMETER_INFO[f].plausible
            for key in (f, f"onset_{f}", f"continue_{f}"):
                assert all(lo <= v <= hi for v in cfg.get(key, ())), f"{key} scan outside the plausible range of {f}"


_check_plausible()


def linear(p: jd.DrillString, **fields) -> jd.AxialResponse:
    """`jd.axial_response` on the Cartesian product of `fields` (name -> 1-D values)."""
    names = list(fields)
    mesh = np.meshgrid(*(np.asarray(fields[k], float) for k in names), indexing="ij")
    with warnings.catch_warnings():  # the grid's corners warn about ROP or plausibility; W_c uses neither
        warnings.simplefilter("ignore")
        r = jd.axial_response(p.replace(**dict(zip(names, mesh))))
    return jd.AxialResponse(*(np.broadcast_to(np.asarray(v), mesh[0].shape) for v in r))


# ------------------------------------------------------------------------------ (a) maps


def agreement(predicted: np.ndarray, simulated: np.ndarray, ratio: np.ndarray) -> dict:
    """Agreement of the linear flag with the simulated one, and the best factor κ of the
    rule "bounces iff W_ob < κ W_c" (`ratio` = W_ob / W_c)."""
    p, s = predicted.ravel().astype(bool), simulated.ravel().astype(bool)
    q = ratio.ravel()
    kappas = np.unique(np.concatenate([[1.0], q]))
    acc = np.array([np.mean((q < k) == s) for k in kappas])
    best = int(np.argmax(acc))
    return {"points": int(p.size), "agree": float(np.mean(p == s)),
            "both_bounce": int(np.sum(p & s)), "both_quiet": int(np.sum(~p & ~s)),
            "bounce_not_predicted": int(np.sum(~p & s)), "predicted_not_bounce": int(np.sum(p & ~s)),
            "recall_below_wc": float(np.mean(s[p])) if p.any() else float("nan"),
            "kappa": float(kappas[best]), "agree_kappa": float(acc[best]),
            "min_ratio_quiet": float(q[~s].min()) if (~s).any() else float("nan")}


def maps(cfg: dict, out: pathlib.Path) -> dict:
    """The two regime maps (reset, steady start) with the linear boundary; writes the figure."""
    from jaxdrill import plots

    base = jd.presets["normal"].replace(start="steady")
    kw = dict(t1=cfg["t1"], t_transient=cfg["t_transient"], progress=False, start="steady")
    (nr, nw), (nl, nw2) = cfg["map_rpm"], cfg["map_len"]
    specs = {
        "rpm_wob_5000m": (base.replace(l_dp=5000.0), {"rpm": np.linspace(10.0, 80.0, nr),
                                                      "wob": np.linspace(10e3, 100e3, nw)}, "rpm"),
        "length_wob_30rpm": (base.replace(rpm=30.0), {"l_dp": np.linspace(100.0, 10_000.0, nl),
                                                      "wob": np.linspace(10e3, 100e3, nw2)}, "l_dp"),
    }
    from matplotlib.figure import Figure

    fig = Figure(figsize=(15, 5.6), layout="constrained")
    axes = fig.subplots(1, 2)
    result = {}
    for ax, (name, (p, grid, xname)) in zip(axes, specs.items()):
        t0 = time.perf_counter()
        res = jd.sweep(p, grid, **kw)
        sim = np.asarray(res.flags["bit_bounce"]) & ~np.asarray(res.failed)
        lin = linear(p, **grid)
        a = agreement(np.asarray(lin.bounces), sim, np.asarray(grid["wob"])[None, :] / np.asarray(lin.w_critical))
        a.update(grid={k: [float(v.min()), float(v.max()), int(v.size)] for k, v in grid.items()},
                 failed=int(np.sum(res.failed)), seconds=time.perf_counter() - t0)
        result[name] = a
        plots.regime_map(res, x=xname, y="wob", ax=ax, title=f"{name}: reset, steady start")
        xf = np.linspace(grid[xname].min(), grid[xname].max(), 400)
        wc = np.asarray(linear(p, **{xname: xf}).w_critical).ravel()
        lines = ax.plot(xf, wc / 1e3, "k-", lw=2, label="W_c (linear)")
        lines += ax.plot(xf, a["kappa"] * wc / 1e3, "k--", lw=1.2, label=f"{a['kappa']:.2f} W_c (best κ)")
        ax.set_ylim(grid["wob"].min() / 1e3, grid["wob"].max() / 1e3)
        old = ax.get_legend()  # regime_map's legend of the categories, redrawn inside the axes
        if old is not None:
            ax.add_artist(ax.legend(old.legend_handles, [t.get_text() for t in old.get_texts()], loc="upper right",
                                    fontsize=8, title=old.get_title().get_text(), title_fontsize=8))
        ax.legend(handles=lines, loc="lower right", fontsize=8)
        print(f"  map {name}: {res.result.size} points, agree {100 * a['agree']:.0f}%, κ {a['kappa']:.2f} "
              f"({100 * a['agree_kappa']:.0f}%) in {a['seconds']:.0f} s", flush=True)
    fig.savefig(out, dpi=110)
    return result


# ------------------------------------------------------------------------------ (b) claims


def _value(values, ok) -> list:
    """The scanned values other than the default (`values[0]`) that pass."""
    return [float(v) for v, o in zip(values[1:], ok[1:]) if o]


def _few(cfg, field):
    v = cfg[field]
    return np.asarray(v[::2] if len(v) > 3 else v, float)


def onset_claim(cfg: dict) -> dict:
    """Claim 4: the 22.24 kN bounce onset along l_dp (reset), s_o and c_a scans."""
    L = np.linspace(100.0, 10_000.0, cfg["n_len"])
    p = jd.presets["normal"].replace(wob=C.WOB_LOW)
    kw = dict(t1=cfg["t1"], t_transient=cfg["t_transient"], progress=False)
    out = {"start_onsets": {}}
    for start in ("steady", "rest"):
        r = jd.sweep(p, {"l_dp": L}, start=start, **kw)
        out["start_onsets"][start] = C._onset(L, np.asarray(r.flags["bit_bounce"]))
    out["linear_onset"] = C._onset(L, np.asarray(linear(p, l_dp=L).bounces))
    for field in SCANS["onset"]:
        vals = np.asarray(cfg.get(f"onset_{field}", cfg[field]), float)
        r = jd.sweep(p, {field: vals, "l_dp": L}, start="steady", **kw)
        sim = [C._onset(L, np.asarray(r.flags["bit_bounce"])[i]) for i in range(vals.size)]
        lin = [C._onset(L, np.asarray(linear(p.replace(**{field: v}), l_dp=L).bounces)) for v in vals]
        out[field] = {"values": vals.tolist(), "onset": sim, "linear_onset": lin,
                      "explaining": _value(vals, [C._near(s, 1500.0) for s in sim])}
    return out


def _cont_lengths(cfg, field, vals):
    """Continue-mode length sweeps (the paper's "previous state") at both W_ob, steady start."""
    L = np.linspace(100.0, 10_000.0, cfg["n_cont"])
    p = jd.presets["normal"].replace(start="steady")
    r = jd.sweep(p, {field: np.asarray(vals), "wob": [C.WOB_LOW, C.WOB_FIG7], "l_dp": L}, mode="continue",
                 axis="l_dp", t1=cfg["t1"], t_transient=cfg["t_transient"], progress=False)
    crit = C._critical({k: np.asarray(v) for k, v in r.flags.items()})
    return L, crit, np.asarray(r.flags["bit_bounce"])


def continue_claims(cfg: dict) -> dict:
    """Claims 7 and 10: critical-free lengths with the previous state, c_a and s_o scans;
    with the fraction of each range where the quiet state exists at all (W_ob > W_c)."""
    ranges = {"fig6_extends": (0, lambda L: L <= 7000.0), "fig8_free": (1, lambda L: (L >= 1000.0) & (L <= 9000.0))}
    out = {k: {} for k in ranges}
    for field in SCANS["continue"]:
        vals = np.asarray(cfg.get(f"continue_{field}", _few(cfg, field)), float)
        L, crit, _ = _cont_lengths(cfg, field, vals)
        for key, (w, sel) in ranges.items():
            m = sel(L)
            free = [float(1 - crit[i, w][m].mean()) for i in range(vals.size)]
            wob = [C.WOB_LOW, C.WOB_FIG7][w]
            Lf = np.linspace(100.0, 10_000.0, 400)
            exists = [float(np.mean(~np.asarray(linear(jd.presets["normal"].replace(wob=wob, **{field: v}),
                                                        l_dp=Lf).bounces).ravel()[sel(Lf)])) for v in vals]
            out[key][field] = {"values": vals.tolist(), "free": free, "quiet_exists": exists,
                               "explaining": _value(vals, [f >= 0.9 for f in free])}
    return out


def upsweep_claim(cfg: dict) -> dict:
    """Claim 12: the first critical speed of the 5000 m, 22.24 kN up-sweep (continue, steady)."""
    rpms = np.arange(10.0, 80.0 + 1e-9, cfg["rpm_step"])
    p = jd.presets["normal"].replace(l_dp=5000.0, wob=C.WOB_LOW, start="steady")
    out = {"linear_first": C._first_critical(rpms, np.asarray(linear(p, rpm=rpms).bounces).ravel())}
    rf = np.arange(10.0, 80.01, 0.25)
    out["linear_first_fine"] = C._first_critical(rf, np.asarray(linear(p, rpm=rf).bounces).ravel())
    for field in SCANS["upsweep"]:
        vals = _few(cfg, field)
        r = jd.sweep(p, {field: vals, "rpm": rpms}, mode="continue", axis="rpm", t1=cfg["t1"],
                     t_transient=cfg["t_transient"], progress=False)
        f = {k: np.asarray(v) for k, v in r.flags.items()}
        crit, bw = C._critical(f), f["bit_bounce"] | f["whirl"]
        first, dom = [], []
        for i in range(vals.size):
            r_up = C._first_critical(rpms, crit[i])
            above = rpms > r_up
            first.append(r_up)
            dom.append(float(bw[i][above].mean()) if above.any() else 0.0)
        lin = [C._first_critical(rf, np.asarray(linear(p.replace(**{field: v}), rpm=rf).bounces).ravel()) for v in vals]
        out[field] = {"values": vals.tolist(), "first_critical": first, "bounce_whirl_above": dom, "linear_first": lin,
                      "explaining": _value(vals, [C._near(a, 30.0) and d >= 0.5 for a, d in zip(first, dom)])}
    return out


def _replays(strategy: str, field: str, vals, stage: float, start: str) -> list:
    p = jd.presets["mitigation"].replace(start=start)
    s = {"rpm": jd.optimise.paper_strategy_rpm, "rpm_wob": jd.optimise.paper_strategy_rpm_wob}[strategy](stage=stage)
    return [jd.replay_strategy(p.replace(**{field: float(v)}), s, t1=3 * stage + 20.0) for v in vals]


def _stage(r) -> dict:
    """What the claims keep of a replayed `Stage` (plain values, for the JSON record)."""
    return {"bit_bounce": bool(r.regime.bit_bounce), "whirl": bool(r.regime.whirl),
            "off_rock_fraction": float(r.regime.metrics["off_rock_fraction"])}


def ramp_band(p: jd.DrillString, rpm_from: float, rpm_to: float) -> dict:
    """Where on a ramp of the table speed from `rpm_from` to `rpm_to` (at `p.wob`) the quiet
    state does not exist (W_ob < W_c): the band (rpm) and the axial resonance on the rock."""
    r = np.linspace(min(rpm_from, rpm_to), max(rpm_from, rpm_to), 1001)
    wc = np.asarray(linear(p, rpm=r).w_critical).ravel()
    c = jd.derive(p)
    res = float(np.sqrt((float(c.k_a) + float(p.k_c)) / float(c.m_a)) / float(p.n_b) * 30.0 / np.pi)
    inside = wc > float(p.wob)
    return {"ramp": [rpm_from, rpm_to], "band": [float(r[inside].min()), float(r[inside].max())] if inside.any() else None,
            "w_c_max": float(wc.max()), "resonance_rpm": res}


def mitigation_claims(cfg: dict) -> dict:
    """Claims 17 (Fig. 14: stage 2 of the rpm strategy quiet) and 19 (Fig. 17: stage 3 of the
    rpm + W_ob strategy quiet, whirl as in stage 1): the linear margin at the stage's point,
    constant-input runs of that point from the steady start and from rest, and replays of
    the strategy with c_a and s_o scanned, from both starts."""
    base = jd.presets["mitigation"]
    kw = dict(t1=cfg["t1"], t_transient=cfg["t_transient"], progress=False)
    spec = {"fig14_low": ("rpm", 1, dict(rpm=20.0, wob=C.WOB_FIG11), 45.0),
            "fig17_wob": ("rpm_wob", 2, dict(rpm=40.0, wob=C.WOB_HIGH), 20.0)}
    out = {}
    for key, (strategy, k, point, rpm_before) in spec.items():
        p = base.replace(**point)
        lin = jd.axial_response(p)
        o = {"point": point, "w_critical": float(lin.w_critical), "margin": float(lin.margin),
             "ramp": ramp_band(p, rpm_before, point["rpm"]),
             "s_o_boundary": float(p.s_o) * point["wob"] / float(lin.w_critical)}
        lo, hi = jd.PARAMETER_INFO["c_a"].plausible
        cs = np.geomspace(max(lo, 1e2), hi, 400)
        quiet = np.asarray(linear(p, c_a=cs).w_critical).ravel() < point["wob"]  # the quiet state exists
        o["c_a_quiet_range"] = [float(cs[quiet].min()), float(cs[quiet].max())] if quiet.any() else None
        r = jd.sweep(p, {"s_o": np.asarray(cfg["s_o"])}, start="steady", **kw)
        o["constant_steady_s_o"] = {"values": list(cfg["s_o"]), "bounce": np.asarray(r.flags["bit_bounce"]).tolist()}
        for start in ("steady", "rest"):
            r = jd.sweep(p, {"c_a": np.asarray(cfg["c_a"])}, start=start, **kw)
            o[f"constant_{start}_c_a"] = {"values": list(cfg["c_a"]), "bounce": np.asarray(r.flags["bit_bounce"]).tolist(),
                                         "off_rock": np.asarray(r.metrics["off_rock_fraction"]).tolist()}
            for field in SCANS["mitigation"]:
                recs = _replays(strategy, field, cfg[field], cfg["stage"], start)
                ok = [(not rr[k].regime.bit_bounce) and (not rr[k].regime.whirl if key == "fig14_low"
                                                         else rr[k].regime.whirl == rr[0].regime.whirl) for rr in recs]
                o[f"replay_{start}_{field}"] = {"values": list(cfg[field]), "stages": [[_stage(s) for s in rr] for rr in recs],
                                               "pass": ok, "explaining": _value(cfg[field], ok)}
        out[key] = o
    return out


def lateral_claims(cfg: dict) -> dict:
    """The other reading of the lateral stiffness (docs/model.md section 3 item 6,
    `lateral_stiffness="consistent"`), which leaves W_c unchanged (it holds no axial term):
    the claim-4 onset (reset) and the two mitigation replays, from the steady start."""
    L = np.linspace(100.0, 10_000.0, cfg["n_len"])
    p = jd.presets["normal"].replace(wob=C.WOB_LOW, lateral_stiffness="consistent", start="steady")
    r = jd.sweep(p, {"l_dp": L}, t1=cfg["t1"], t_transient=cfg["t_transient"], progress=False)
    out = {"onset": C._onset(L, np.asarray(r.flags["bit_bounce"]))}
    q = jd.presets["mitigation"].replace(lateral_stiffness="consistent", start="steady")
    stage = cfg["stage"]
    for key, strategy, k in (("fig14_low", jd.optimise.paper_strategy_rpm, 1),
                             ("fig17_wob", jd.optimise.paper_strategy_rpm_wob, 2)):
        recs = jd.replay_strategy(q, strategy(stage=stage), t1=3 * stage + 20.0)
        out[key] = [_stage(x) for x in recs]
    return out


# ------------------------------------------------------------------------------ texts


def _list(xs, fmt="{:g}") -> str:
    return ", ".join(fmt.format(x) for x in xs)


def _range(r) -> str:
    return "none" if r is None else f"{r[0]:.3g}-{r[1]:.3g}"


def _scans(d: dict, fields, what: str, key: str, fmt: str, unit: str, linear_key: str | None = None) -> str:
    """"field ∈ {values} unit: what v1, v2, ... (linear ...)" for each scanned field."""
    parts = []
    for f in fields:
        lin = f" (linear {_list(d[f][linear_key], fmt)}{unit})" if linear_key else ""
        parts.append(f"{f} ∈ {{{_list(d[f]['values'])}}} {UNITS[f]}: {what} {_list(d[f][key], fmt)}{unit}{lin}")
    return "; ".join(parts)


def _entry(text: str, found) -> dict:
    par = "; ".join(f"{f} = {_list(v)} {UNITS[f]}" for f, v in found if v) or None
    tail = (f"; the paper's result appears at {par} (within the plausible range; an explanation, not a default)"
            if par else "; no scanned value within the plausible range gives the paper's result")
    return {"explained": par is not None, "parameter": par, "text": text + tail}


def _mitigation_text(g: dict, stage: int) -> str:
    r = g["ramp"]
    band = (f"the ramp {r['ramp'][0]:g} → {r['ramp'][1]:g} rpm crosses the axial resonance on the rock "
            f"({r['resonance_rpm']:.1f} rpm) where the quiet state does not exist over {_range(r['band'])} rpm "
            f"(W_c up to {r['w_c_max'] / 1e3:.0f} kN)") if r["band"] else \
        f"the ramp {r['ramp'][0]:g} → {r['ramp'][1]:g} rpm stays outside the resonance band"
    const = "; ".join(f"constant inputs from {st}, c_a ∈ {{{_list(g[f'constant_{st}_c_a']['values'])}}}: off the rock "
                      + _list([100 * x for x in g[f"constant_{st}_c_a"]["off_rock"]], "{:.1f}") + " %"
                      for st in ("steady", "rest"))
    rep = "; ".join(f"replays from {st}, {f} ∈ {{{_list(g[f'replay_{st}_{f}']['values'])}}}: stage {stage + 1} off the "
                    "rock " + _list([100 * rr[stage]["off_rock_fraction"] for rr in g[f"replay_{st}_{f}"]["stages"]],
                                    "{:.1f}") + " %" for st in ("steady", "rest") for f in SCANS["mitigation"])
    return (f"W_c = {g['w_critical'] / 1e3:.1f} kN at {g['point']['wob'] / 1e3:.2f} kN, {g['point']['rpm']:g} rpm "
            f"(margin {g['margin']:+.2f}; linear boundary at s_o = {1e3 * g['s_o_boundary']:.3f} mm; quiet state "
            f"exists for c_a in {_range(g['c_a_quiet_range'])} N s/m of the plausible range); {band}; {const}; {rep}")


def explanations(m: dict) -> dict:
    """claim key -> {"explained", "text", "parameter"} from the measurements `m` (`main`):
    explained where a scanned value other than the default, within the plausible range,
    gives the paper's result under the claim's criterion (from the start named)."""
    out = {}
    a = m["onset"]
    out["fig5_onset"] = _entry(
        f"linear onset (first W_ob < W_c) {a['linear_onset']:.0f} m; simulated onset (reset) steady "
        f"{a['start_onsets']['steady']:.0f} m, rest {a['start_onsets']['rest']:.0f} m; steady-start scans: "
        + _scans(a, SCANS["onset"], "onset", "onset", "{:.0f}", " m", "linear_onset")
        + f"; lateral_stiffness='consistent' (W_c unchanged): onset {m['lateral']['onset']:.0f} m",
        [(f, a[f]["explaining"]) for f in SCANS["onset"]])
    for key, lim in (("fig6_extends", "≤ 7000 m"), ("fig8_free", "1000-9000 m")):
        c = {f: {**v, "free": [100 * x for x in v["free"]], "quiet_exists": [100 * x for x in v["quiet_exists"]]}
             for f, v in m["continue"][key].items()}
        out[key] = _entry(
            f"continue mode along l_dp from the steady start, lengths {lim}: "
            + _scans(c, SCANS["continue"], "critical-free", "free", "{:.0f}", " %")
            + "; fraction of those lengths where the quiet state exists at all (W_ob > W_c): "
            + "; ".join(f"{f} {_list(c[f]['quiet_exists'], '{:.0f}')} %" for f in SCANS["continue"])
            + "; each continuation step of l_dp changes z_s and the axial mode at once, a kick of a mode with damping "
              "ratio ≈ 1e-3, and the bouncing state it reaches persists",
            [(f, c[f]["explaining"]) for f in SCANS["continue"]])
    u = m["upsweep"]
    out["fig10_up"] = _entry(
        f"linear first bouncing speed {u['linear_first_fine']:g} rpm (W_c rises towards the axial resonance on the rock); "
        "up-sweep in continue mode from the steady start: "
        + _scans(u, SCANS["upsweep"], "first critical", "first_critical", "{:g}", " rpm", "linear_first"),
        [(f, u[f]["explaining"]) for f in SCANS["upsweep"]])
    for key, stage in (("fig14_low", 1), ("fig17_wob", 2)):
        g = m["mitigation"][key]
        lat = m["lateral"][key]
        out[key] = _entry(_mitigation_text(g, stage) + f"; lateral_stiffness='consistent', replay from steady: stage "
                          f"{stage + 1} off the rock {100 * lat[stage]['off_rock_fraction']:.1f} %, whirl "
                          f"{'yes' if lat[stage]['whirl'] else 'no'}; explaining values from the steady-start replays",
                          [(f, g[f"replay_steady_{f}"]["explaining"]) for f in SCANS["mitigation"]])
    return out


def table(m: dict, ex: dict) -> str:
    lines = ["| # | claim | paper | mechanism measured | explaining value (plausible range) |", "|---|---|---|---|---|"]
    number = {k: C.CLAIM_KEYS.index(k) + 1 for k in KEYS}
    for key in KEYS:
        c = C.CLAIMS[number[key] - 1]
        lines.append(f"| {number[key]} | {c.paper} | {c.text} | {ex[key]['text']} | {ex[key]['parameter'] or 'none'} |")
    lines += ["", "| map (reset, steady start) | points | agree | both bounce | both quiet | bounce not predicted | "
              "predicted, no bounce | best κ (agree) | lowest W_ob/W_c of a quiet point |", "|---|" + "---|" * 8]
    for name, a in m["maps"].items():
        lines.append(f"| {name} | {a['points']} | {100 * a['agree']:.1f} % | {a['both_bounce']} | {a['both_quiet']} | "
                     f"{a['bounce_not_predicted']} | {a['predicted_not_bounce']} | {a['kappa']:.2f} "
                     f"({100 * a['agree_kappa']:.1f} %) | {a['min_ratio_quiet']:.2f} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", choices=list(SIZES), default="default")
    ap.add_argument("--out", type=pathlib.Path, default=HERE / "out")
    ap.add_argument("--devices", type=int, default=None, help="CPU devices (read by _common before JAX starts)")
    ap.add_argument("--reuse", action="store_true",
                    help="reuse the measurements of an earlier mechanisms_<size>.json in --out; redo only the texts")
    args = ap.parse_args(argv)
    cfg = SIZES[args.size]
    args.out.mkdir(parents=True, exist_ok=True)
    stem = args.out / f"mechanisms_{args.size}"
    t0 = time.perf_counter()
    m = {"size": args.size, "config": cfg, "version": jd.__version__}
    if args.reuse and stem.with_suffix(".json").exists():
        m = {**json.loads(stem.with_suffix(".json").read_text()), "config": cfg}
    steps = (("maps", lambda: maps(cfg, stem.with_suffix(".png"))), ("onset", lambda: onset_claim(cfg)),
             ("continue", lambda: continue_claims(cfg)), ("upsweep", lambda: upsweep_claim(cfg)),
             ("mitigation", lambda: mitigation_claims(cfg)), ("lateral", lambda: lateral_claims(cfg)))
    for name, step in steps:
        if name in m:
            continue
        t = time.perf_counter()
        m[name] = step()
        print(f"{name}: {time.perf_counter() - t:.0f} s", flush=True)
    ex = explanations(m)
    m["claims"] = ex
    m["seconds"] = m.get("seconds", 0.0) + time.perf_counter() - t0
    md = table(m, ex)
    print(md)
    stem.with_suffix(".json").write_text(json.dumps(m, indent=1, default=float))
    stem.with_suffix(".md").write_text(md + "\n")
    print(f"wrote {stem}.json/.md/.png in {m['seconds']:.0f} s")


if __name__ == "__main__":
    main()
