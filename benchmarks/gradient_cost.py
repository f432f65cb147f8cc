"""Benchmark: the cost of one gradient of the schedule objective against one forward
evaluation, and (with `--norms`) the gradient norm against the differentiated horizon.

After a warm-up call (compilation excluded), prints the best-of-`--repeats` wall time of
`jd.optimise.schedule_objective` (smooth contact, Dopri5 at rtol 1e-7 by default) and of its
gradient with respect to every schedule parameter (`jax.value_and_grad`, by default through
the objective's own discrete adjoint, `jaxdrill.solve.adjoint`), on the same horizon, and
their ratio (target: at most 5); also the time of `jd.simulate` of the same horizon and
schedule at its defaults. The objective's run starts from the default initial state, so
forward and gradient cover the same `--horizon` seconds.

`--norms`: for each horizon in `--norm-horizons`, the norm of dJ/d(levels) where the
objective is averaged over the last 20 s of a run of `--norm-t1` s and only the last
`horizon` seconds are differentiated (the state before comes from an undifferentiated
warm-up): how the gradient of a chaotic run grows with the differentiated horizon.

Also (`--batches`): the same with several schedules vmapped, as `optimise_schedule` runs its
starts; both sides batched alike.

    python benchmarks/gradient_cost.py [--horizon 50] [--repeats 3] [--checkpoints N] [--batches 4,16] [--norms]
        [--adjoint discrete|checkpoint|backsolve|forward] [--fd] [--no-side-by-side]

The adjoint is chosen by the objective's settings (`SolveSettings.adjoint`): "discrete"
(jaxdrill's, what the default None gives the objective's segments), diffrax's
`RecursiveCheckpointAdjoint(checkpoints=budget)` (one checkpoint per step of the budget,
what `run_field` gives any other differentiated solve; `--checkpoints N` for fewer),
`BacksolveAdjoint()` or `ForwardMode()`. The side-by-side part (on by default) times the
checkpoint and the discrete adjoint alternately with the forward objective in one process
and compares their gradients.
"""

from __future__ import annotations

import argparse
import time

import diffrax
import jax
import numpy as np

import jaxdrill as jd


def best_of(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return min(times)


def start_schedule(rpm, wob, t_switch, ramp):
    # Ramps scale with the horizon; rate limits loose enough for short horizons (5 s: 0.5 s ramps).
    return jd.Schedule(rpm=rpm, wob=wob, t_switch=t_switch, ramp=ramp, rpm_bounds=(10.0, 80.0),
                       max_rpm_rate=1e3, max_wob_rate=1e6)


def _flat(g):
    return np.concatenate([np.ravel(np.asarray(g[k])) for k in ("rpm", "wob", "t_switch")])


def check_gradient(g, prm, fwd, objective, reference, kw, adjoint):
    """Relative error of the gradient `g` against central differences of the forward
    objective (steps 1e-3 rev/min, 1 N, 1e-4 s, each parameter in turn), and, for another
    adjoint, against the checkpoint adjoint's gradient of the same objective."""
    steps = {"rpm": 1e-3, "wob": 1.0, "t_switch": 1e-4}
    fd = {k: np.zeros(np.shape(v)) for k, v in prm.items()}
    for k, v in prm.items():
        for i in range(np.size(v)):
            e = np.zeros(np.shape(v))
            e.flat[i] = steps[k]
            hi = {**prm, k: v + e}
            lo = {**prm, k: v - e}
            fd[k].flat[i] = (float(fwd(hi)) - float(fwd(lo))) / (2 * steps[k])
    ga, gf = _flat(g), _flat(fd)
    scale = np.maximum(np.abs(gf), 1e-12)
    print(f"  vs central differences: max relative error {np.max(np.abs(ga - gf) / scale):.2e} "
          f"(per parameter {np.round(np.abs(ga - gf) / scale, 6).tolist()})")
    if adjoint != "checkpoint":
        gr = jax.jit(jax.grad(lambda q: objective(q, dict(kw, settings=reference))))(prm)
        gc = _flat(gr)
        print(f"  vs the checkpoint adjoint's gradient: max relative error "
              f"{np.max(np.abs(ga - gc) / np.maximum(np.abs(gc), 1e-12)):.2e}")


def side_by_side(objective, prm, kw, reference, repeats):
    """The checkpoint adjoint (the settings `reference`) and the discrete adjoint
    (`reference.replace(adjoint="discrete")`) timed alternately with the forward objective
    in one process (best of `repeats` rounds; a loaded machine slows all alike), and the two
    gradients compared."""
    settings = {"checkpoint": reference, "discrete": reference.replace(adjoint="discrete")}
    fwd = jax.jit(lambda q: objective(q, dict(kw, settings=reference)))
    grads = {a: jax.jit(jax.value_and_grad(lambda q, st=st: objective(q, dict(kw, settings=st))))
             for a, st in settings.items()}
    jax.block_until_ready(fwd(prm))
    for gr in grads.values():
        jax.block_until_ready(gr(prm))
    t_f, t_g = [], {a: [] for a in grads}
    for _ in range(repeats):
        for a, gr in grads.items():
            t_f.append(best_of(lambda: fwd(prm), 1))
            t_g[a].append(best_of(lambda gr=gr: gr(prm), 1))
    res = {a: gr(prm) for a, gr in grads.items()}
    gc, gd = _flat(res["checkpoint"][1]), _flat(res["discrete"][1])
    print(f"side by side (best of {repeats}, alternating): forward {min(t_f):.4f} s")
    for a, name in (("checkpoint", "checkpoint adjoint"), ("discrete", "discrete adjoint  ")):
        print(f"  {name} gradient {min(t_g[a]):.4f} s, ratio {min(t_g[a]) / min(t_f):5.2f}")
    print(f"  discrete vs checkpoint gradient: max relative error "
          f"{np.max(np.abs(gd - gc) / np.maximum(np.abs(gc), 1e-12)):.2e}; "
          f"J equal: {float(res['checkpoint'][0]) == float(res['discrete'][0])}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizon", type=float, default=50.0, help="simulated (and differentiated) seconds")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rpm", type=float, default=40.0, help="starting level, rev/min (default 40: bounces)")
    ap.add_argument("--wob", type=float, default=44.76e3, help="starting level, N")
    ap.add_argument("--checkpoints", type=int, default=None,
                    help="RecursiveCheckpointAdjoint checkpoints (default: the step budget, no recomputation)")
    ap.add_argument("--adjoint", choices=("discrete", "checkpoint", "backsolve", "forward"), default="discrete",
                    help="how the gradient is computed (SolveSettings.adjoint): the discrete adjoint "
                    "(jaxdrill.solve.adjoint, schedule_objective's default), reverse mode through diffrax's "
                    "stored steps (RecursiveCheckpointAdjoint), the continuous adjoint solved backwards in time "
                    "(BacksolveAdjoint), or forward mode (ForwardMode + jax.jacfwd over the parameters)")
    ap.add_argument("--no-side-by-side", dest="side_by_side", action="store_false",
                    help="skip the side-by-side timing of the checkpoint and the discrete adjoint")
    ap.add_argument("--fd", action="store_true",
                    help="also compare the gradient with central differences of the same objective (and, for "
                    "another --adjoint, with the checkpoint adjoint's gradient)")
    ap.add_argument("--delta", type=float, default=1e-4, help="smooth-contact width, m")
    ap.add_argument("--solver", default=None, help="objective's solver (default: schedule_objective's)")
    ap.add_argument("--norms", action="store_true", help="also measure the gradient norm against the horizon")
    ap.add_argument("--batches", type=lambda v: [int(x) for x in v.split(",") if x], default=[4, 16],
                    help="also time vmapped batches of these sizes (comma-separated; empty: none)")
    ap.add_argument("--norm-t1", type=float, default=220.0)
    ap.add_argument("--norm-horizons", default="20,50,100,200")
    args = ap.parse_args(argv)

    p = jd.presets["mitigation"]
    h = args.horizon
    # A schedule with both ramps inside the horizon, so every parameter has a gradient.
    s = start_schedule([args.rpm, 50.0, 55.0], [args.wob, 70e3, 80e3], [0.2 * h, 0.5 * h], 0.1 * h)
    prm = jd.optimise.schedule_params(s)
    # The objective's solve: its documented gradient settings (SMOOTH) with this run's width
    # and solver, and the adjoint asked for.
    base = jd.solve.SMOOTH.replace(delta=args.delta)
    if args.solver:
        base = base.replace(solver=args.solver)
    # The reference, diffrax's checkpoint adjoint (the exact derivative of the discretised
    # solve): one checkpoint per step of the segment's budget, as `run_field` chooses for
    # differentiated solves, unless --checkpoints asks for fewer (recomputation).
    checkpoints = args.checkpoints or base.steps_for(h, differentiated=True)
    reference = base.replace(adjoint=diffrax.RecursiveCheckpointAdjoint(checkpoints=checkpoints))
    settings = {"discrete": base.replace(adjoint="discrete"), "checkpoint": reference,
                "backsolve": base.replace(adjoint=diffrax.BacksolveAdjoint()),
                "forward": base.replace(adjoint=diffrax.ForwardMode())}[args.adjoint]
    kw = dict(t1=h, horizon=h, t_transient=0.5 * h, settings=settings)

    def objective(q, kw=kw):
        return jd.optimise.schedule_objective(q, p, s, **kw)[0]

    fwd = jax.jit(objective)
    if args.adjoint == "forward":  # one tangent per parameter (8 for this schedule)
        grad = jax.jit(lambda q: (objective(q), jax.jacfwd(objective)(q)))
    else:
        grad = jax.jit(jax.value_and_grad(objective))
    t0 = time.perf_counter()
    jax.block_until_ready(fwd(prm))
    c_f = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(grad(prm))
    c_g = time.perf_counter() - t0
    t_f = best_of(lambda: fwd(prm), args.repeats)
    t_g = best_of(lambda: grad(prm), args.repeats)
    # The other reading of "one forward simulation": `jd.simulate` of the same
    # horizon and schedule at its defaults (exact contact, Tsit5 at rtol 1e-8, every 0.01 s).
    sim = lambda: jd.simulate(p, t1=h, schedule=s).ys  # noqa: E731
    jax.block_until_ready(sim())
    t_s = best_of(sim, args.repeats)
    J, g = grad(prm)
    print(f"jaxdrill {jd.__version__}, {jax.devices()[0].platform} x{len(jax.devices())}; preset mitigation, "
          f"schedule rpm {np.asarray(s.rpm).tolist()}, wob {np.asarray(s.wob).tolist()} N, "
          f"t_switch {np.asarray(s.t_switch).tolist()} s, ramp {0.1 * h:g} s")
    print(f"horizon {h:g} s, smooth contact delta {args.delta:g} m, {args.solver or 'dopri5'} rtol 1e-7 atol 1e-9, "
          f"adjoint {args.adjoint}, checkpoints {'= step budget' if args.checkpoints is None else args.checkpoints}; best of {args.repeats}")
    print(f"  forward  (J)          {t_f:8.3f} s   (first call incl. compile {c_f:.1f} s)")
    print(f"  gradient (J, dJ/dθ)   {t_g:8.3f} s   (first call incl. compile {c_g:.1f} s)")
    print(f"  ratio gradient/forward {t_g / t_f:6.2f}   (target <= 5; like for like: the same objective)")
    print(f"  jd.simulate, same horizon and schedule, defaults: {t_s:.3f} s; gradient / that = {t_g / t_s:.2f}")
    print(f"  J = {float(J):+.5f}; dJ/d rpm = {np.asarray(g['rpm']).round(5).tolist()} per rev/min, "
          f"dJ/d wob = {np.asarray(g['wob']).round(9).tolist()} per N, dJ/d t_switch = "
          f"{np.asarray(g['t_switch']).round(5).tolist()} per s")
    if args.fd:
        check_gradient(g, prm, fwd, objective, reference, kw, args.adjoint)
    if args.side_by_side:
        side_by_side(objective, prm, kw, reference, args.repeats)

    # The optimiser's form: several starts batched with vmap (both sides batched alike).
    for b in args.batches:
        qb = jax.tree_util.tree_map(lambda a: jax.numpy.stack([a * (1 + 1e-3 * i) for i in range(b)]), prm)
        fwd_b = jax.jit(jax.vmap(lambda q: jd.optimise.schedule_objective(q, p, s, **kw)[0]))
        grad_b = jax.jit(jax.vmap(jax.value_and_grad(lambda q: jd.optimise.schedule_objective(q, p, s, **kw)[0])))
        jax.block_until_ready(fwd_b(qb))
        jax.block_until_ready(grad_b(qb))
        tfb = best_of(lambda: fwd_b(qb), args.repeats)
        tgb = best_of(lambda: grad_b(qb), args.repeats)
        print(f"  vmapped over {b:2d} schedules: forward {tfb:.3f} s, gradient {tgb:.3f} s, ratio {tgb / tfb:.2f}; "
              f"per schedule: gradient {tgb / b:.3f} s = {tgb / b / t_f:.2f}x one unbatched forward")

    if args.norms:
        horizons = [float(v) for v in args.norm_horizons.split(",")]
        t1 = args.norm_t1
        s1 = jd.Schedule(rpm=[args.rpm], wob=[args.wob], t_switch=[], rpm_bounds=(10.0, 80.0))
        prm1 = jd.optimise.schedule_params(s1)
        print(f"\ngradient norm vs differentiated horizon: constant {args.rpm:g} rpm, {args.wob / 1e3:g} kN, "
              f"run of {t1:g} s, objective over the last 20 s, delta {args.delta:g} m")
        print(f"  {'horizon s':>9s} {'J':>9s} {'|dJ/d rpm| (1/rpm)':>19s} {'|dJ/d wob| (1/kN)':>18s} {'grad s':>7s}")
        for hz in horizons:
            kwn = dict(t1=t1, horizon=min(hz, t1), t_transient=min(hz, t1) - 20.0, delta=args.delta)
            gf = jax.jit(jax.value_and_grad(lambda q: jd.optimise.schedule_objective(q, p, s1, **kwn)[0]))
            jax.block_until_ready(gf(prm1))
            t0 = time.perf_counter()
            Jh, gh = jax.block_until_ready(gf(prm1))
            dt = time.perf_counter() - t0
            print(f"  {hz:9g} {float(Jh):+9.4f} {abs(float(gh['rpm'][0])):19.4g} "
                  f"{1e3 * abs(float(gh['wob'][0])):18.4g} {dt:7.2f}")


if __name__ == "__main__":
    main()
