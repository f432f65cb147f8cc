"""A lane-refilling batched integrator for sweeps (`sweep(..., engine="refill")`).

Why it exists: `vmap` of `diffrax.diffeqsolve` makes every lane step until the slowest
lane of its batch finishes (bit-bounce points need 2-3x the steps of smooth ones), and on
the CPU the batched solver loop costs ~1 µs of bookkeeping per lane-step. This engine runs
the *same method* as `simulate`'s default (diffrax's Tsit5 tableau and its 5th-order dense
output, an I-controller like diffrax's `PIDController` defaults) on `L` lanes, each lane
with its own time and step size, and hands a lane the next point of the queue as soon as
its current point reaches `t1`. Finished points are classified in groups of `L/4` from
their saved window, exactly as `simulate` + `classify` would.

It agrees with the diffrax path to solver tolerance over horizons where the runs are not
chaotic (tests compare both); over long chaotic horizons only statistics compare, as for
any two integrators.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from diffrax._solver.tsit5 import _Tsit5Interpolation, _tsit5_tableau

from ._classify import classify_window, flat_summary
from ._inputs import ConstantInput
from ._params import DrillString, derive
from ._simulate import MAX_STEPS, NONFINITE, SOLVER_FAILED, SUCCESS, INVALID_PARAMS, _safe_inputs, _safe_params
from ._simulate import trajectory_from_arrays
from ._vector_field import DrillStringField

__all__ = ["refill_solve"]

_A = [np.asarray(a, dtype=np.float64) for a in _tsit5_tableau.a_lower]  # stages 2..7
_C = np.asarray(_tsit5_tableau.c, dtype=np.float64)
_B_ERR = np.asarray(_tsit5_tableau.b_error, dtype=np.float64)
_SAFETY, _FMIN, _FMAX, _EXPONENT = 0.9, 0.2, 10.0, 1.0 / 5.0  # diffrax PIDController defaults, order 4 error
_SAVE_SLOTS = 2  # at most this many save times per step (steps are shortened to fit)


def _take(tree, idx):
    return jax.tree_util.tree_map(lambda a: a[idx], tree)


def _where(mask, a, b):
    def sel(x, y):
        m = mask.reshape(mask.shape + (1,) * (x.ndim - mask.ndim))
        return jnp.where(m, x, y)

    return jax.tree_util.tree_map(sel, a, b)


def refill_solve(p_all: DrillString, y0_all, cfg, lanes: int):
    """Solve every point of the batched `p_all` (leaves of shape (N,)) from `y0_all`
    (N, 9) with `lanes` lanes and lane refill; return the per-point summary dict of
    `jaxdrill._sweep._point` (arrays with leading axis N). Traceable (jit, shard_map)."""
    n = y0_all.shape[0]
    lanes = int(min(lanes, n))
    k_sum = max(1, lanes // 4)  # lanes classified per refill round
    ts = cfg.ts
    n_save = ts.shape[0]
    t1 = jnp.asarray(cfg.t1, jnp.float64)

    p_all, valid_all = _safe_params(p_all)

    def make_field(p, valid):
        # An invalid point (already replaced by defaults) is frozen, as in `solve_arrays`.
        inputs, valid = _safe_inputs(ConstantInput.from_params(p), p, valid)
        return DrillStringField(p=p, coeffs=derive(p), inputs=inputs, delta=jnp.asarray(cfg.delta),
                                contact=cfg.contact, active=valid)

    fields_all = jax.vmap(make_field)(p_all, valid_all)

    # States are kept as (9, lanes) ("structure of arrays"): the vector field then works
    # on contiguous rows, which vectorises far better on the CPU than vmap's (lanes, 9).
    def rhs(field, t, y):
        return field(t, y)

    def classify_lane(p, ys, code):
        tr = trajectory_from_arrays(p, ts, ys, code, {}, ConstantInput.from_params(p), cfg.contact, cfg.delta)
        return flat_summary(classify_window(tr, p, cfg.t_transient, cfg.stick_tol, cfg.n_peaks))

    def scaled_norm(err, y_a, y_b):
        sc = cfg.atol + cfg.rtol * jnp.maximum(jnp.abs(y_a), jnp.abs(y_b))
        return jnp.sqrt(jnp.mean((err / sc) ** 2, axis=0))

    def initial_h(field, y0):
        # Hairer-Wanner's starting step, simplified: 1% of |y|/|f| in the scaled norm.
        f0 = rhs(field, jnp.zeros(y0.shape[1]), y0)
        d0 = scaled_norm(y0, y0, y0)
        d1 = scaled_norm(f0, y0, y0)
        h = jnp.where((d0 > 1e-5) & (d1 > 1e-5), 0.01 * d0 / jnp.where(d1 > 0, d1, 1.0), 1e-6)
        return jnp.clip(h, 1e-8, 1.0), f0

    def _save_limit(h, t, si):
        # At most _SAVE_SLOTS save times may fall in (t, t + h]: end the step on the last
        # of them at the latest (landing on a save time, t1 included, is allowed).
        last = si + _SAVE_SLOTS - 1
        lim = jnp.where(last < n_save, ts[jnp.minimum(last, n_save - 1)] - t, jnp.inf)
        return jnp.minimum(h, jnp.where(lim > 0, lim, h))

    def load(state, mask):
        """Give every lane in `mask` the next queued point (or mark it idle)."""
        rank = jnp.cumsum(mask) - 1
        nxt = state["next"] + rank
        take = mask & (nxt < n)
        pid_new = jnp.where(take, nxt, -1)
        safe = jnp.clip(pid_new, 0, n - 1)
        fld = _take(fields_all, safe)
        y0 = y0_all[safe].T
        y0 = jnp.where(jnp.all(jnp.isfinite(y0), axis=0, keepdims=True), y0, 0.0)
        h0, f0 = initial_h(fld, y0)
        new = dict(
            pid=jnp.where(mask, pid_new, state["pid"]),
            field=_where(mask, fld, state["field"]),
            t=jnp.where(mask, 0.0, state["t"]),
            h=jnp.where(mask, h0, state["h"]),
            y=jnp.where(mask[None], y0, state["y"]),
            f=jnp.where(mask[None], f0, state["f"]),
            si=jnp.where(mask, 0, state["si"]),
            nst=jnp.where(mask, 0, state["nst"]),
            code=jnp.where(mask, SUCCESS, state["code"]),
            active=jnp.where(mask, take, state["active"]),
            done=jnp.where(mask, False, state["done"]),
            buf=state["buf"],
            next=state["next"] + jnp.sum(take),
        )
        # Save times at t = 0 (t_transient = 0): write y0 now.
        first = take & (ts[0] <= 0.0)
        idx = jnp.where(first, 0, n_save)
        new["buf"] = new["buf"].at[jnp.arange(lanes), idx].set(y0.T, mode="drop")
        new["si"] = jnp.where(first, 1, new["si"])
        new["h"] = jnp.where(mask, _save_limit(new["h"], 0.0, new["si"]), new["h"])
        return dict(state, **new)

    def step(state):
        act = state["active"]
        fld, t, h, y, f1 = state["field"], state["t"], state["h"], state["y"], state["f"]
        ks = [f1]
        for i, a in enumerate(_A):
            yi = y + h * sum(a[j] * ks[j] for j in range(len(a)))
            ks.append(rhs(fld, t + _C[i] * h, yi))
        y_new = yi  # FSAL: stage 7 is evaluated at the new solution
        y_err = h * sum(_B_ERR[j] * ks[j] for j in range(7))
        err = scaled_norm(y_err, y, y_new)
        finite = jnp.all(jnp.isfinite(y_new), axis=0) & jnp.isfinite(err)
        accept = act & finite & (err <= 1.0)
        fac = jnp.clip(_SAFETY * jnp.where(err > 0, err, 1e-10) ** (-_EXPONENT), _FMIN, _FMAX)
        fac = jnp.where(finite, fac, _FMIN)
        fac = jnp.where(accept, fac, jnp.minimum(fac, 1.0))
        # Land exactly on t1 (t + (t1 - t) can round below t1 and miss the last save).
        t_new = jnp.where(h >= (t1 - t) * (1 - 1e-12), t1, t + h)

        # Dense output (diffrax's Tsit5 interpolant) for the save times in (t, t + h]:
        # all _SAVE_SLOTS candidates at once, then one scatter.
        k = jnp.stack([(h * kk).T for kk in ks], axis=1)  # (L, 7, 9)
        si0 = state["si"]
        idx = si0[:, None] + jnp.arange(_SAVE_SLOTS)[None, :]  # (L, S)
        tj = ts[jnp.minimum(idx, n_save - 1)]
        ok = accept[:, None] & (idx < n_save) & (tj <= t_new[:, None])
        tq = jnp.clip(tj, t[:, None], t_new[:, None])

        def interp(t0, tt1, y0, kk, tq_row):
            f = _Tsit5Interpolation(t0=t0, t1=tt1, y0=y0, y1=y0, k=kk)
            return jax.vmap(f.evaluate)(tq_row)

        yj = jax.vmap(interp)(t, t_new, y.T, k, tq)  # (L, S, 9)
        rows = jnp.broadcast_to(jnp.arange(lanes)[:, None], idx.shape)
        buf = state["buf"].at[rows, jnp.where(ok, idx, n_save)].set(yj, mode="drop")
        si = si0 + jnp.sum(ok, axis=1).astype(si0.dtype)

        t = jnp.where(accept, t_new, t)
        y = jnp.where(accept[None], y_new, y)
        f = jnp.where(accept[None], ks[-1], f1)
        nst = state["nst"] + act.astype(jnp.int32)
        h_next = jnp.minimum(_save_limit(h * fac, t, si), t1 - t)
        reached = t >= t1 * (1 - 1e-14)
        tiny = (h_next < 1e-12 * jnp.maximum(t1, 1.0)) & ~reached
        over = nst >= cfg.max_steps
        code = state["code"]
        code = jnp.where(act & ~finite & (h * fac < 1e-12 * jnp.maximum(t1, 1.0)), NONFINITE, code)
        code = jnp.where(act & tiny & (code == SUCCESS), SOLVER_FAILED, code)
        code = jnp.where(act & over & ~reached & (code == SUCCESS), MAX_STEPS, code)
        stop = act & (reached | tiny | over | (code != SUCCESS))
        return dict(state, t=t, y=y, f=f, h=jnp.where(stop, state["h"], h_next), buf=buf, si=si, nst=nst,
                    code=code, active=act & ~stop, done=state["done"] | stop)

    def summarise(state, out):
        """Classify up to k_sum done lanes, write their summaries, free those lanes."""
        (sel,) = jnp.nonzero(state["done"], size=k_sum, fill_value=lanes)
        real = sel < lanes
        sel_c = jnp.minimum(sel, lanes - 1)
        pid = jnp.where(real, state["pid"][sel_c], n)  # n: dropped by the scatters
        p_sel = _take(p_all, jnp.clip(pid, 0, n - 1))
        bufs = state["buf"][sel_c]
        codes = state["code"][sel_c]
        codes = jnp.where(jnp.all(jnp.isfinite(bufs), axis=(1, 2)) | (codes != SUCCESS), codes, NONFINITE)
        codes = jnp.where(valid_all[jnp.clip(pid, 0, n - 1)], codes, INVALID_PARAMS)

        vals = jax.vmap(classify_lane)(p_sel, bufs, codes)
        vals["result"] = codes
        vals["num_steps"] = state["nst"][sel_c]
        vals["y_final"] = state["y"][:, sel_c].T
        out = {k: out[k].at[pid].set(v.astype(out[k].dtype), mode="drop") for k, v in vals.items()}
        freed = jnp.zeros(lanes, bool).at[sel].set(True, mode="drop")
        state = dict(state, done=state["done"] & ~freed)
        return state, out, freed

    # Output buffers, shaped by one abstract evaluation of the summary.
    def out_template():
        shapes = jax.eval_shape(classify_lane, _take(p_all, 0), jnp.zeros((n_save, 9)), jnp.asarray(0))

        def empty(sd):  # flags False, counts 0, metrics and peaks NaN
            fill = False if sd.dtype == bool else (0 if jnp.issubdtype(sd.dtype, jnp.integer) else jnp.nan)
            return jnp.full((n,) + sd.shape, fill, sd.dtype)

        o = {k: empty(sd) for k, sd in shapes.items()}
        o["result"] = jnp.full((n,), SOLVER_FAILED, jnp.int32)
        o["num_steps"] = jnp.zeros((n,), jnp.int32)
        o["y_final"] = jnp.full((n, 9), jnp.nan)
        return o

    state = dict(
        pid=jnp.full(lanes, -1), field=_take(fields_all, jnp.zeros(lanes, int)), t=jnp.zeros(lanes),
        h=jnp.full(lanes, 1e-3), y=jnp.zeros((9, lanes)), f=jnp.zeros((9, lanes)), si=jnp.zeros(lanes, jnp.int32),
        nst=jnp.zeros(lanes, jnp.int32), code=jnp.zeros(lanes, jnp.int32), active=jnp.zeros(lanes, bool),
        done=jnp.zeros(lanes, bool), buf=jnp.zeros((lanes, n_save, 9)), next=jnp.asarray(0),
    )
    state = load(state, jnp.ones(lanes, bool))
    out = out_template()
    executed = jnp.asarray(0, jnp.int64)

    def outer_cond(c):
        s, _, _ = c
        return jnp.any(s["active"]) | jnp.any(s["done"])

    def outer_body(c):
        s, o, ex = c

        def inner_cond(ci):
            si_, _ = ci
            return jnp.any(si_["active"]) & (jnp.sum(si_["done"]) < k_sum)

        def inner_body(ci):
            si_, e = ci
            return step(si_), e + lanes

        s, ex = jax.lax.while_loop(inner_cond, inner_body, (s, ex))
        s, o, freed = summarise(s, o)
        s = load(s, freed)
        return s, o, ex

    state, out, executed = jax.lax.while_loop(outer_cond, outer_body, (state, out, executed))
    out["lane_steps_executed"] = jnp.full((n,), executed / n)
    return out

