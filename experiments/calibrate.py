"""Calibrate the paper's unpublished friction constants ε and τ (docs/model.md section 3, item 7)
against the paper's qualitative claims (`claims.py`), touching no published equation or value.

1. Coarse search: every (ε, τ) of a grid at once, as two extra axes of the claims' reset
   sweeps and replays (point claims, length sweeps, 26-inch well, mitigation strategies).
2. The `--top` best pairs of step 1 (and the current defaults) get the continuation sweeps
   too (previous-state length sweeps, RPM up/down sweeps), so all claims are scored.
3. Gradients at the best pair: `jd.sensitivities` of the smooth bit-bounce and stick-slip
   measures with respect to ε and τ at the point claims, i.e. which way each claim would move.

The scores are those of the `--size` resolution (default "calib": 34 lengths, 2-rpm steps,
200 s runs); rescore the winner at `claims.py --size default` before changing defaults.

    python experiments/calibrate.py                  # ~15-25 min on 2 cores
    python experiments/calibrate.py --eps 10,100,1000 --tau 1,3,10 --top 3

Writes `calibration_<size>.json` and `calibration_<size>.png` (the coarse score map) to `--out`.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import time

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxdrill as jd  # noqa: E402

import claims as C  # noqa: E402  (experiments/ is the script's folder)

HERE = pathlib.Path(__file__).resolve().parent
RESET_FAMILIES = ["normal", "bounce_stickslip", "bounce_whirl", "length_reset", "well26_reset", "mitigation"]
CONTINUE_FAMILIES = ["length_prev", "rpm_up", "rpm_down"]


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v.strip()]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--eps", default="10,30,100,300,1000", help="ε values, s/rad (comma-separated)")
    ap.add_argument("--tau", default="0.3,1,2,3,5,10,30", help="τ values, s/rad (comma-separated)")
    ap.add_argument("--top", type=int, default=5, help="pairs that get the continuation sweeps")
    ap.add_argument("--size", choices=list(C.SIZES), default="calib")
    ap.add_argument("--out", type=pathlib.Path, default=HERE / "out")
    args = ap.parse_args(argv)
    eps, tau = np.array(_floats(args.eps)), np.array(_floats(args.tau))
    if eps.size == 0 or tau.size == 0 or np.any(eps <= 0) or np.any(tau < 0):
        raise SystemExit(f"calibrate: need ε > 0 and τ ≥ 0, got eps={args.eps!r}, tau={args.tau!r}")
    d_eps, d_tau = float(jd.DrillString().eps), float(jd.DrillString().tau)
    args.out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()

    print(f"step 1: {eps.size} x {tau.size} (ε, τ) pairs, reset sweeps and replays ({args.size})", flush=True)
    coarse = C.run_sweeps(eps, tau, size=args.size, out=args.out, families=RESET_FAMILIES)
    sc1 = C.score(coarse, args.size)
    reset_keys = [k for k in C.CLAIM_KEYS if sc1[k]["value"][0][0] != "not evaluated"]
    s1 = C.totals(sc1)
    print(f"  reset-only claims scored: {len(reset_keys)}; score map (rows ε, columns τ):")
    print("  " + " ".join(f"{t:>6g}" for t in tau))
    for i, e in enumerate(eps):
        print(f"{e:>6g} " + " ".join(f"{int(v):6d}" for v in s1[i]))

    # Step 2: the best pairs (ties: closest to the defaults in log distance) plus the defaults.
    def dist(e, t):
        return abs(np.log(e / d_eps)) + abs(np.log((t + 1e-3) / (d_tau + 1e-3)))

    pairs = sorted(np.ndindex(s1.shape), key=lambda ij: (-s1[ij], dist(eps[ij[0]], tau[ij[1]])))[: args.top]
    chosen = [(float(eps[i]), float(tau[j])) for i, j in pairs]
    if (d_eps, d_tau) not in chosen:
        chosen.append((d_eps, d_tau))
    print(f"step 2: all claims for {chosen}", flush=True)
    full = []
    for e, t in chosen:
        res = C.run_sweeps([e], [t], size=args.size, out=args.out)
        sc = C.score(res, args.size)
        full.append({"eps": e, "tau": t, "score": int(C.totals(sc)[0, 0]),
                     "claims": {k: {"pass": bool(v["pass"][0, 0]), "value": v["value"][0][0]} for k, v in sc.items()}})
        print(f"  ε = {e:g}, τ = {t:g}: {full[-1]['score']} of {len(C.CLAIMS)}", flush=True)
    best = max(full, key=lambda r: (r["score"], -dist(r["eps"], r["tau"])))
    default = next(r for r in full if (r["eps"], r["tau"]) == (d_eps, d_tau))
    print(f"best: ε = {best['eps']:g}, τ = {best['tau']:g} with {best['score']} of {len(C.CLAIMS)} "
          f"(defaults ε = {d_eps:g}, τ = {d_tau:g}: {default['score']})")

    # Step 3: local gradients of the smooth measures w.r.t. ε and τ at the point claims.
    grads = {}
    for name in ("normal", "bounce_stickslip", "bounce_whirl"):
        p = jd.presets[name].replace(eps=best["eps"], tau=best["tau"])
        try:
            # from the state after a 200 s exact run, so the 20 s measured are past the transient
            y_settled = np.asarray(jd.simulate(p, t1=200.0, ts=np.array([200.0])).ys[-1])
            s = jd.sensitivities(p, t1=20.0, fields=("eps", "tau"), y0=y_settled)
            grads[name] = {"values": s.values, "scaled": s.scaled}
            print(f"  {name}: bounce {s.values['bounce']:.3g} (ε∂/∂ε {s.scaled['bounce']['eps']:+.3g}, "
                  f"τ∂/∂τ {s.scaled['bounce']['tau']:+.3g}); stick {s.values['stick_slip']:.3g} "
                  f"(ε∂/∂ε {s.scaled['stick_slip']['eps']:+.3g}, τ∂/∂τ {s.scaled['stick_slip']['tau']:+.3g})")
        except RuntimeError as err:  # a failed solve is reported, the calibration stands
            grads[name] = {"error": str(err)}

    fig, ax = plt.subplots(figsize=(1.0 + 0.8 * tau.size, 1.2 + 0.6 * eps.size), constrained_layout=True)
    im = ax.imshow(s1, origin="lower", cmap="viridis", aspect="auto")
    ax.set_xticks(range(tau.size), [f"{t:g}" for t in tau])
    ax.set_yticks(range(eps.size), [f"{e:g}" for e in eps])
    for (i, j), v in np.ndenumerate(s1):
        ax.text(j, i, str(int(v)), ha="center", va="center", color="w" if v < s1.max() else "k")
    ax.set_xlabel("τ (s/rad at the bit, s/m at the wall)")
    ax.set_ylabel("ε (s/rad, s/m)")
    ax.set_title(f"claims reproduced (reset-mode claims only, of {len(reset_keys)})")
    fig.colorbar(im, ax=ax)
    fig.savefig(args.out / f"calibration_{args.size}.png", dpi=120)
    summary = {
        "size": args.size, "eps": eps.tolist(), "tau": tau.tolist(), "reset_claims": reset_keys,
        "reset_score": s1.tolist(), "full": full, "best": best, "defaults": default, "gradients": grads,
        "wall_s": time.perf_counter() - t_start, "version": jd.__version__,
    }
    (args.out / f"calibration_{args.size}.json").write_text(json.dumps(summary, indent=1))
    print(f"wrote {args.out / f'calibration_{args.size}.json'} in {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
