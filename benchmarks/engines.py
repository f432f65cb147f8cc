"""Benchmark: the same grid of operating points through jaxdrill, a hand-written numba
loop and SciPy, side by side (the "engine speed" issue, item 1).

What is measured: points per second (wall clock) for a 16×16 grid, rpm 15–75 × W_ob 15–95 kN
on preset `bounce_whirl` (l_dp = 5000 m), every point from the default steady start to
t1 = 50 s, classified over t ≥ 25 s sampled every 0.01 s, rtol 1e-8, atol 1e-10:

- jaxdrill `jd.sweep` with the native engine (the compiled Tsit5 kernel of
  `jaxdrill/sweeps/native/`, its model generated from the JAX field, called through the XLA
  FFI) on 1 and on 2 CPU devices (`--xla_force_host_platform_device_count=2` is set below,
  before JAX starts), and with the pure-JAX refill engine on 1 device for reference;
- `kernels`: the generated kernel and the hand-written kernel it replaced
  (`benchmarks/hand_kernel/`, jaxdrill 477206d) alone on one device, the same fields and starts,
  one jitted kernel call + the classifier each (no sweep driver): the generator's cost;
- `benchmarks/numba_engine.py`: the same equations, Tsit5 with diffrax's tableau, error
  norm, I-controller and initial step, summaries on the fly at the save times; one `@njit`
  loop on 1 core and a `prange` loop on 2 threads;
- SciPy `solve_ivp` loops, RK45 and LSODA (`tests/reference_model.solve`, saving the window
  only, no classification), on the first `--scipy-points` points (or, `--scipy-spread`, as
  many spread evenly over the grid: the first ones are the cheap lowest-rpm row),
  extrapolated per point.

Every engine is warmed up first (JIT compile time excluded; the warm-up times are printed),
then the engines are timed in turn, round-robin, for `--repeats` rounds, and the best time
of each is kept, so that a passing load on the machine hits all engines alike. Also
printed: the mean step count per point, jaxdrill's lane efficiency, CPU time / wall time
(the cores each engine kept busy), the ratios and the flags' agreement numba vs jaxdrill.

    python benchmarks/engines.py [--n 16] [--t1 50] [--t-transient 25] [--repeats 3]
                                 [--scipy-points 16] [--scipy-spread] [--json OUT]
                                 [--engines native1,native2,refill1,numba1,numba2,scipy]

The large case of the native-engine issue: `--n 64 --t1 200 --t-transient 100 --repeats 1
--scipy-points 4 --scipy-spread` (a few minutes per engine; `--engines` leaves some out).
The process's peak resident memory (`resource.getrusage`) is printed after each engine's
warm-up and at the end (it only grows, so each figure bounds what ran so far).

numba is not a jaxdrill dependency; it is in the `bench` extra: `pip install -e '.[bench]'`.
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import argparse  # noqa: E402
import json  # noqa: E402
import pathlib  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))
import reference_model as ref  # noqa: E402

import jax  # noqa: E402

import jaxdrill as jd  # noqa: E402

import numba  # noqa: E402
import numba_engine as ne  # noqa: E402


class KernelResult:
    """The records of a kernel-only run (`kernel_run`) with the attributes the report reads
    from a `SweepResult`."""

    def __init__(self, rec, executed, lanes):
        self.record = rec
        self.num_steps, self.result = np.asarray(rec.num_steps), np.asarray(rec.result)
        self.flags = {k: np.asarray(getattr(rec, k)) for k in ne.FLAG_NAMES}
        self.metrics = {k: np.asarray(v) for k, v in rec.metrics.items()}
        useful = float(np.sum(self.num_steps))
        self.meta = {"lane_efficiency": useful / max(float(executed), 1.0), "config": {"lanes": lanes}}


def kernel_run(which: str, p, grid: dict, kw: dict, contact: str = "exact"):
    """Kernel-only runs on one device (the grid's fields and starts built once, then one
    jitted kernel call + the JAX classifier, no sweep driver): `which` = "generated" (the
    native engine's kernel, its model generated from JAX) or "hand-written" (the kernel of
    477206d, `benchmarks/hand_kernel/`), with `contact` "exact" or "smooth". The pair that
    measures the generator's cost (also `benchmarks/generated_kernel.py`)."""
    import jax.numpy as jnp

    from hand_kernel.reference import hand_solve
    from jaxdrill.solve import SolveSettings
    from jaxdrill.solve.integrate import build_field, start_state
    from jaxdrill.sweeps.native import build
    from jaxdrill.sweeps.native.engine import native_solve

    R, W = np.meshgrid(grid["rpm"], grid["wob"], indexing="ij")  # jd.sweep's point order
    n = R.size
    ps = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(jnp.asarray(a), (n,) + jnp.shape(a)), p)
    ps = ps.replace(rpm=jnp.asarray(R.ravel()), wob=jnp.asarray(W.ravel()))
    s = SolveSettings(rtol=kw["rtol"], atol=kw["atol"], contact=contact)
    fields = jax.vmap(lambda q: build_field(q, None, s))(ps)
    y0 = jax.vmap(lambda f: start_state(f, None))(fields)
    lanes = build.kernel_lanes()
    n_save = max(int(round((kw["t1"] - kw["t_transient"]) / kw["save_dt"])) + 1, 2)
    ckw = dict(t1=kw["t1"], t_transient=kw["t_transient"], n_save=n_save, stick_tol=0.05, n_peaks=32,
               max_steps=s.steps_for(kw["t1"]), lanes=lanes)
    if which == "generated":  # the sweep's one configuration type (jaxdrill.sweeps.config)
        from jaxdrill.sweeps.config import ChunkConfig

        cfg = ChunkConfig(t1=kw["t1"], t_transient=kw["t_transient"], save_dt=kw["save_dt"], stick_tol=0.05,
                          n_peaks=32, lanes=lanes)
        fn = jax.jit(lambda f, y: native_solve(f, y, s, cfg))
    else:  # the frozen hand-written kernel keeps its own keywords
        fn = jax.jit(lambda f, y: hand_solve(f, y, s, **ckw))

    def run():
        rec, executed = jax.block_until_ready(fn(fields, y0))
        return KernelResult(rec, executed, lanes)
    return run


def _peak_mib() -> float:
    """Peak resident memory of this process so far (MiB; Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _timed(fn):
    """(result, wall s, CPU s of this process) of fn()."""
    c0, t0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=16, help="grid is n × n (rpm × W_ob)")
    ap.add_argument("--t1", type=float, default=50.0, help="horizon (s)")
    ap.add_argument("--t-transient", type=float, default=25.0, help="start of the classified window (s)")
    ap.add_argument("--save-dt", type=float, default=0.01, help="spacing of the window's samples (s)")
    ap.add_argument("--rtol", type=float, default=1e-8)
    ap.add_argument("--atol", type=float, default=1e-10)
    ap.add_argument("--repeats", type=int, default=3, help="round-robin rounds; the best time of each engine is kept")
    ap.add_argument("--scipy-points", type=int, default=16, help="SciPy loops run the first K points only")
    ap.add_argument("--scipy-spread", action="store_true",
                    help="SciPy loops run K points spread evenly over the grid instead of the first K")
    ap.add_argument("--threads", type=int, default=2, help="numba threads of the parallel loop (default 2)")
    ap.add_argument("--numba-serial-points", type=int, default=None,
                    help="the 1-core numba loop runs K points spread over the grid (default all), extrapolated")
    ap.add_argument("--lanes", type=int, default=None,
                    help="lanes per device of the refill engine (jd.sweep lanes=; default: its own)")
    ap.add_argument("--native-lanes", type=int, default=None,
                    help="SIMD lanes of the native kernel, 4, 8, 16 or 32 (jd.sweep lanes=; default one native "
                    "vector; each lane count is compiled once)")
    ap.add_argument("--chunk-size", type=int, default=None, help="jd.sweep points per call (default: its own)")
    ap.add_argument("--json", type=str, default=None, help="also write the figures to this JSON file")
    ap.add_argument("--engines", type=str, default="native1,native2,refill1,numba1,numba2,scipy,kernels",
                    help="comma-separated subset of native1, native2, refill1, numba1, numba2, scipy, kernels (the "
                         "generated and the hand-written kernel alone, one device)")
    args = ap.parse_args(argv)

    n, t1, tt = args.n, args.t1, args.t_transient
    grid = {"rpm": np.linspace(15.0, 75.0, n), "wob": np.linspace(15e3, 95e3, n)}
    npts = n * n
    p = jd.presets["bounce_whirl"].replace(start="steady")  # the numba engine starts from the steady state
    points = ne.points_from_grid(ref.preset("bounce_whirl"), grid)  # jd.sweep's point order
    k_sp = min(args.scipy_points, npts)
    sp_idx = (np.linspace(0, npts - 1, k_sp).round().astype(int) if args.scipy_spread else np.arange(k_sp))
    ts = ne.save_times(t1, tt, args.save_dt)
    devs = jax.devices()
    threads = min(args.threads, numba.config.NUMBA_NUM_THREADS)
    numba.set_num_threads(threads)
    kw = dict(t1=t1, t_transient=tt, save_dt=args.save_dt, rtol=args.rtol, atol=args.atol)
    jkw = {} if args.chunk_size is None else {"chunk_size": args.chunk_size}
    lanes = {"native": args.native_lanes, "refill": args.lanes}
    k_nb = npts if args.numba_serial_points is None else min(args.numba_serial_points, npts)
    nb_idx = np.linspace(0, npts - 1, k_nb).round().astype(int)

    print(time.strftime("started %Y-%m-%d %H:%M:%S %Z"), f"load average {os.getloadavg()[0]:.2f} "
          f"on {os.cpu_count()} CPUs (the machine is shared: others' work may slow any engine)")
    print(f"grid {n}x{n} = {npts} points (rpm 15..75, W_ob 15..95 kN, preset bounce_whirl, l_dp 5000 m), "
          f"t1 = {t1} s, window t >= {tt} s every {args.save_dt} s ({ts.size} samples), "
          f"rtol {args.rtol}, atol {args.atol}")
    print(f"versions: jax {jax.__version__}, jaxdrill {jd.__version__}, numba {numba.__version__}; "
          f"{len(devs)} JAX {devs[0].platform} devices ({devs[0].device_kind}), numba threads {threads}")

    def jd_run(nd, engine, warm=False):
        # The warm-up compiles the timed configuration on the first rows of the grid only:
        # at least one whole chunk (1024 points by default), so the chunk shape is the same.
        g = grid
        if warm:
            rows = min(n, -(-int(args.chunk_size or 1024) // n))
            g = {"rpm": grid["rpm"][:rows], "wob": grid["wob"]}
        return lambda: jd.sweep(p, g, progress=False, devices=devs[:nd], engine=engine, lanes=lanes[engine], **kw,
                                **jkw)

    def nb_run(parallel):
        pts = points if parallel else [points[i] for i in nb_idx]
        return lambda: ne.sweep_numba(pts, parallel=parallel, threads=threads, **kw)

    def sp_run(method):
        def run():
            nfev = []
            for i in sp_idx:
                q = points[i]
                nfev.append(ref.solve(q, ts, method=method, rtol=args.rtol, atol=args.atol)["nfev"])
            return np.asarray(nfev)
        return run

    # name -> (run, points it covers, warm-up)
    want = set(args.engines.split(","))
    unknown = want - {"native1", "native2", "refill1", "numba1", "numba2", "scipy", "kernels"}
    if unknown:
        raise SystemExit(f"--engines: unknown {sorted(unknown)}")
    engines = {}
    if "native1" in want:
        engines["jaxdrill native 1 device"] = (jd_run(1, "native"), npts, jd_run(1, "native", True))
    if "kernels" in want:  # kernel only: the generated kernel against the hand-written one it replaced
        for which in ("generated", "hand-written"):
            r = kernel_run(which, p, grid, kw)
            engines[f"jaxdrill kernel {which}"] = (r, npts, r)
    if "native2" in want and len(devs) > 1:
        engines["jaxdrill native 2 devices"] = (jd_run(2, "native"), npts, jd_run(2, "native", True))
    if "refill1" in want:
        engines["jaxdrill refill 1 device"] = (jd_run(1, "refill"), npts, jd_run(1, "refill", True))
    if "numba1" in want:
        engines["numba 1 core"] = (nb_run(False), k_nb,
                                   lambda: ne.sweep_numba(points[:2], parallel=False, **dict(kw, t1=1.0, t_transient=0.5)))
    # numba's parallel loop also gives the whole grid's numba results for the agreement check
    engines[f"numba {threads} cores"] = (nb_run(True), npts,
                                         lambda: ne.sweep_numba(points[:2], parallel=True, threads=threads,
                                                                **dict(kw, t1=1.0, t_transient=0.5)))
    if "scipy" in want:
        for method in ("RK45", "LSODA"):
            engines[f"SciPy {method}"] = (sp_run(method), k_sp,
                                          lambda m=method: ref.solve(points[0], np.linspace(0.0, 1.0, 11), method=m,
                                                                     rtol=args.rtol, atol=args.atol))

    # Warm-up: compiles (jaxdrill: the very configuration timed below, so the timed calls
    # hit the compiled chunk; numba: a short run compiles the kernels, whose types do not
    # depend on t1 or the grid).
    warm, peak = {}, {}
    for name, (_, _, w) in engines.items():
        _, dt, _ = _timed(w)
        warm[name] = dt
        peak[name] = _peak_mib()
    print("warm-up (compile + first run, excluded from the timings): "
          + ", ".join(f"{k} {v:.1f} s" for k, v in warm.items()) + f"; numba threading layer {numba.threading_layer()}")
    print("peak RSS of the process after each warm-up (cumulative): "
          + ", ".join(f"{k} {v:.0f} MiB" for k, v in peak.items()))

    best = {k: np.inf for k in engines}
    cpu = {}
    last = {}
    for r in range(args.repeats):
        for name, (run, _, _) in engines.items():
            out, dt, dc = _timed(run)
            if dt < best[name]:
                best[name], cpu[name] = dt, dc
            last[name] = out
        print(f"  round {r + 1}/{args.repeats}: " + ", ".join(f"{k} {best[k]:.2f} s" for k in engines), flush=True)

    rate = {k: engines[k][1] / best[k] for k in engines}
    jd_names = [k for k in engines if k.startswith("jaxdrill")]
    res1 = last[jd_names[0]] if jd_names else None
    # the whole grid's numba results (the parallel loop gives the serial one's bit for bit)
    nb1 = last[f"numba {threads} cores"]
    steps = {k: float(np.mean(np.asarray(last[k].num_steps))) for k in engines if k.startswith("jaxdrill")}
    steps.update({k: float(np.mean(last[k]["num_steps"])) for k in engines if k.startswith("numba")})
    print()
    print(f"{'engine':22s} {'points':>6s} {'best s':>8s} {'points/s':>9s} {'CPU/wall':>8s}  steps per point (mean)")
    for k in engines:
        if k in steps:
            extra = f"{steps[k]:.0f}"
            if k.startswith("jaxdrill"):
                extra += (f"   lane efficiency {last[k].meta['lane_efficiency']:.2f}, "
                          f"{last[k].meta['config']['lanes']} lanes")
        else:
            nfev = float(np.mean(last[k]))
            extra = f"nfev {nfev:.0f}" + (f" (~{(nfev - 2) / 6:.0f} steps)" if k.endswith("RK45") else "")
        print(f"{k:22s} {engines[k][1]:6d} {best[k]:8.2f} {rate[k]:9.1f} {cpu[k] / best[k]:8.2f}  {extra}")
    fails = {k: int(np.sum(np.asarray(last[k].result) != 0)) for k in jd_names}
    fails.update({k: int(np.sum(last[k]["result"] != 0)) for k in engines if k.startswith("numba")})
    print("failed points: " + ", ".join(f"{k} {v}" for k, v in fails.items()))
    which = "points spread over the grid" if args.scipy_spread else "points"
    print(f"(SciPy rates from {'' if args.scipy_spread else 'the first '}{k_sp} {which}, extrapolated per point; "
          f"SciPy solves only, no classification; numba and jaxdrill include the summaries)")
    # The first K points are one edge of the grid (lowest rpm), whose cost need not be the
    # grid's average: the numba steps there against the grid's mean show the bias.
    sub = float(np.mean(nb1["num_steps"][sp_idx]))
    print(f"(numba steps per point on those {k_sp} points: {sub:.0f}, on the whole grid: "
          f"{float(np.mean(nb1['num_steps'])):.0f}, ratio {sub / float(np.mean(nb1['num_steps'])):.2f})")

    print()
    ratios = {}
    pairs = [("jaxdrill native 1 device", "numba 1 core"), ("jaxdrill native 2 devices", f"numba {threads} cores"),
             ("jaxdrill refill 1 device", "numba 1 core"), ("jaxdrill native 1 device", "jaxdrill refill 1 device"),
             ("jaxdrill kernel generated", "jaxdrill kernel hand-written"), ("jaxdrill kernel generated", "numba 1 core")]
    for m in ("RK45", "LSODA"):
        pairs += [("jaxdrill native 1 device", f"SciPy {m}"), ("numba 1 core", f"SciPy {m}")]
    for a, b in pairs:
        if a in rate and b in rate:
            ratios[f"{a} / {b}"] = rate[a] / rate[b]
    for k, v in ratios.items():
        print(f"ratio {k:52s} {v:8.2f}x")

    # Regime agreement: the four flags of every point, numba vs the first jaxdrill engine.
    if res1 is None:
        print(time.strftime("finished %H:%M:%S"), f"peak RSS {_peak_mib():.0f} MiB")
        return
    print(f"(agreement below: numba vs {jd_names[0]})")
    jf = {k: np.asarray(res1.flags[k]).ravel() for k in ne.FLAG_NAMES}
    same = np.all([jf[k] == nb1["flags"][k] for k in ne.FLAG_NAMES], axis=0)
    calm = ~jf["bit_bounce"] & ~nb1["flags"]["bit_bounce"]
    print(f"regime agreement numba vs jaxdrill: {100 * same.mean():.1f}% of points have equal flags "
          f"({100 * same[calm].mean() if calm.any() else float('nan'):.1f}% of the {calm.sum()} points where neither "
          f"bounces; chaotic bouncing points may differ); bit-bounce at {jf['bit_bounce'].sum()} (jaxdrill) / "
          f"{nb1['flags']['bit_bounce'].sum()} (numba) points")
    mp_j = np.asarray(res1.metrics["mean_phi_dot"]).ravel()
    rel = np.abs(nb1["metrics"]["mean_phi_dot"] - mp_j) / np.abs(mp_j)
    sj = np.asarray(res1.num_steps).ravel()
    print(f"mean bit speed, numba vs jaxdrill: median relative difference {np.median(rel):.1e} "
          f"({np.median(rel[calm]) if calm.any() else float('nan'):.1e} where neither bounces); "
          f"step counts: identical at {np.sum(nb1['num_steps'] == sj)} of {npts} points, "
          f"mean numba/jaxdrill {np.mean(nb1['num_steps'] / sj):.3f}")
    print(time.strftime("finished %H:%M:%S"), f"load average {os.getloadavg()[0]:.2f}, peak RSS {_peak_mib():.0f} MiB")

    if args.json:
        out = dict(config=dict(vars(args), points=npts), time=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                   points_per_s=rate, best_s=best, cpu_over_wall={k: cpu[k] / best[k] for k in engines},
                   warmup_s=warm, steps_mean=steps, scipy_subset_steps_over_grid=sub / float(np.mean(nb1["num_steps"])),
                   ratios=ratios, flags_agreement=float(same.mean()),
                   flags_agreement_not_bouncing=float(same[calm].mean()) if calm.any() else None,
                   lane_efficiency={k: last[k].meta["lane_efficiency"] for k in jd_names},
                   peak_rss_mib_after_warmup=peak, peak_rss_mib=_peak_mib())
        pathlib.Path(args.json).write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
