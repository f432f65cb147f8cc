"""A lane-refilling batched integrator for sweeps (`sweep(..., engine="refill")`).

Why it exists: `vmap` of `diffrax.diffeqsolve` makes every lane step until the slowest
lane of its batch finishes (bit-bounce points need 2-3x the steps of smooth ones), and on
the CPU the batched solver loop costs ~1 µs of bookkeeping per lane-step. This engine runs
`lanes` lanes, each with its own time and step size, and hands a lane the next point of
the queue as soon as its current point reaches `t1`. Finished points are summarised in
groups of `lanes/4` from their saved window by `point_record`, as the vmap engine does.

It runs the method the user chose, read from diffrax's public surface: the Butcher
tableau (`type(solver).tableau`) and dense-output class (`type(solver).interpolation_cls`)
of any explicit Runge-Kutta solver with an embedded error estimate (Tsit5, Dopri5, Dopri8,
Bosh3, Heun, ...), the error order from `solver.error_order`, and the I-controller's
constants (`safety`, `factormin`, `factormax`, `icoeff`) from the `PIDController` of the
`SolveSettings`, with diffrax's accept/reject and step-size rules and its initial step.
One difference: a step is shortened so that at most `_SAVE_SLOTS` save times fall inside it,
so step sequences (not results beyond solver tolerance) differ from `diffeqsolve`. Over
long chaotic horizons only statistics compare, as for any two integrators.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..model.vector_field import DrillStringField
from ..solve.results import RESULTS
from ..solve.settings import SolveSettings
from .config import ChunkConfig

__all__ = ["refill_solve", "check_refill_solver"]

_SAVE_SLOTS = 2  # at most this many save times per step (steps are shortened to fit)


def check_refill_solver(settings: SolveSettings) -> None:
    """Raise `ValueError` unless the refill engine can run `settings` exactly: an explicit
    Runge-Kutta solver with an embedded error estimate and an I-controller."""
    solver = settings.solver
    tab = getattr(type(solver), "tableau", None)
    if not isinstance(solver, diffrax.AbstractERK) or tab is None or tab.b_error is None:
        raise ValueError(
            f"engine='refill' runs explicit Runge-Kutta solvers with an error estimate (Tsit5, Dopri5, Dopri8, "
            f"Bosh3, Heun); got {type(solver).__name__}. Use engine='vmap' for it.")
    if getattr(type(solver), "interpolation_cls", None) is None:
        raise ValueError(f"engine='refill' needs the solver's dense output; {type(solver).__name__} has none.")
    c = settings.controller()
    if c.pcoeff != 0 or c.dcoeff != 0:
        raise ValueError("engine='refill' implements the I-controller (pcoeff = dcoeff = 0) only.")


def _take(tree, idx):
    return jax.tree_util.tree_map(lambda a: a[idx], tree)


def _where(mask, a, b):
    def sel(x, y):
        m = mask.reshape(mask.shape + (1,) * (x.ndim - mask.ndim))
        return jnp.where(m, x, y)

    return jax.tree_util.tree_map(sel, a, b)


class _Method(NamedTuple):
    """What every function of one refill solve reads: the method (tableau, dense output,
    error order, the I-controller's constants and tolerances, from the user's
    `SolveSettings`), the window's save grid and the lane counts."""

    tab: Any
    interp_cls: Any
    a_rows: list
    c_nodes: np.ndarray
    b_sol: np.ndarray
    b_err: np.ndarray
    ctrl: Any  # the PIDController (rtol, atol, icoeff, safety, factormin, factormax)
    order: int
    cfg: ChunkConfig
    max_steps: int  # per point
    ts: Any  # (n_save,) save times of the window, s
    t1: Any
    n: int  # points
    n_state: int  # state size (9; 11 with a top drive)
    lanes: int
    k_sum: int  # lanes summarised per refill round

    @property
    def rtol(self):
        return self.ctrl.rtol

    @property
    def atol(self):
        return self.ctrl.atol

    @property
    def exponent(self) -> float:  # of the I-controller's factor
        return self.ctrl.icoeff / self.order

    @property
    def n_stages(self) -> int:
        return len(self.b_sol)

    @property
    def n_save(self) -> int:
        return self.cfg.n_save


def _method(settings: SolveSettings, cfg: ChunkConfig, n: int, n_state: int) -> _Method:
    solver = settings.solver
    tab = type(solver).tableau
    ctrl = settings.controller()
    order = solver.error_order(diffrax.ODETerm(lambda t, y, a: y))
    lanes = int(min(cfg.lanes, n))
    return _Method(
        tab=tab, interp_cls=type(solver).interpolation_cls, a_rows=[np.asarray(a, dtype=np.float64) for a in tab.a_lower],
        c_nodes=np.asarray(tab.c, dtype=np.float64), b_sol=np.asarray(tab.b_sol, dtype=np.float64),
        b_err=np.asarray(tab.b_error, dtype=np.float64), ctrl=ctrl, order=order, cfg=cfg,
        max_steps=settings.steps_for(cfg.t1), ts=cfg.ts,
        t1=jnp.asarray(cfg.t1, jnp.float64), n=n, n_state=n_state, lanes=lanes, k_sum=max(1, lanes // 4))


# States are kept as (n_state, lanes) ("structure of arrays"): the vector field then works
# on contiguous rows, which vectorises far better on the CPU than vmap's (lanes, n_state).

def _rms(x):  # diffrax's default norm, per lane
    return jnp.sqrt(jnp.mean(x**2, axis=0))


def _initial_h(m: _Method, field, y0):
    """diffrax's starting step (Hairer-Norsett-Wanner), per lane; and f(0, y0)."""
    t0 = jnp.zeros(y0.shape[1])
    f0 = field(t0, y0)
    scale = m.atol + jnp.abs(y0) * m.rtol
    d0, d1 = _rms(y0 / scale), _rms(f0 / scale)
    small = (d0 < 1e-5) | (d1 < 1e-5)
    h0 = jnp.where(small, 1e-6, 0.01 * d0 / jnp.where(small, 1.0, d1))
    f1 = field(t0 + h0, y0 + h0 * f0)
    d2 = _rms((f1 - f0) / scale) / h0
    max_d = jnp.maximum(d1, d2)
    h1 = jnp.where(max_d <= 1e-15, jnp.maximum(1e-6, h0 * 1e-3),
                   (0.01 / jnp.where(max_d <= 1e-15, 1.0, max_d)) ** (1.0 / m.order))
    return jnp.minimum(100 * h0, h1), f0


def _save_limit(m: _Method, h, t, si):
    # At most _SAVE_SLOTS save times may fall in (t, t + h]: end the step on the last of
    # them at the latest (landing on a save time, t1 included, is allowed).
    last = si + _SAVE_SLOTS - 1
    lim = jnp.where(last < m.n_save, m.ts[jnp.minimum(last, m.n_save - 1)] - t, jnp.inf)
    return jnp.minimum(h, jnp.where(lim > 0, lim, h))


def _load(m: _Method, fields_all, y0_all, state, mask):
    """Give every lane in `mask` the next queued point (or mark it idle)."""
    rank = jnp.cumsum(mask) - 1
    nxt = state["next"] + rank
    take = mask & (nxt < m.n)
    pid_new = jnp.where(take, nxt, -1)
    safe = jnp.clip(pid_new, 0, m.n - 1)
    fld = _take(fields_all, safe)
    y0 = y0_all[safe].T
    y0 = jnp.where(jnp.all(jnp.isfinite(y0), axis=0, keepdims=True), y0, 0.0)
    h0, f0 = _initial_h(m, fld, y0)
    new = dict(
        pid=jnp.where(mask, pid_new, state["pid"]),
        field=_where(mask, fld, state["field"]),
        t=jnp.where(mask, 0.0, state["t"]),
        h=jnp.where(mask, h0, state["h"]),
        y=jnp.where(mask[None], y0, state["y"]),
        f=jnp.where(mask[None], f0, state["f"]),
        si=jnp.where(mask, 0, state["si"]),
        nst=jnp.where(mask, 0, state["nst"]),
        code=jnp.where(mask, RESULTS.SUCCESS, state["code"]),
        active=jnp.where(mask, take, state["active"]),
        done=jnp.where(mask, False, state["done"]),
        buf=state["buf"],
        next=state["next"] + jnp.sum(take),
    )
    # Save times at t = 0 (t_transient = 0): write y0 now.
    first = take & (m.ts[0] <= 0.0)
    idx = jnp.where(first, 0, m.n_save)
    new["buf"] = new["buf"].at[jnp.arange(m.lanes), idx].set(y0.T, mode="drop")
    new["si"] = jnp.where(first, 1, new["si"])
    new["h"] = jnp.where(mask, _save_limit(m, new["h"], 0.0, new["si"]), new["h"])
    return dict(state, **new)


def _stages(m: _Method, fld, t, h, y, f0):
    """One Runge-Kutta step of every lane: the stage derivatives `ks`, the new solution
    (the last stage's input where the tableau says so (ssal), else the weighted sum) and
    the embedded error estimate."""
    ks = [f0]
    yi = y
    for i, a in enumerate(m.a_rows):
        yi = y + h * sum(a[j] * ks[j] for j in range(len(a)) if a[j] != 0)
        ks.append(fld(t + m.c_nodes[i] * h, yi))
    y_new = yi if m.tab.ssal else y + h * sum(m.b_sol[j] * ks[j] for j in range(m.n_stages) if m.b_sol[j] != 0)
    y_err = h * sum(m.b_err[j] * ks[j] for j in range(m.n_stages) if m.b_err[j] != 0)
    return ks, y_new, y_err


def _control(m: _Method, act, y, y_new, y_err):
    """diffrax's I-controller on the RMS error: (accept, finite, step factor). An accepted
    step never shrinks the next one, a rejected step shrinks by at least `safety`."""
    finite_y = jnp.all(jnp.isfinite(y_new), axis=0)
    y_scale = jnp.maximum(jnp.abs(y), jnp.abs(jnp.where(finite_y[None], y_new, y)))
    err = _rms(y_err / (m.atol + y_scale * m.rtol))
    finite = finite_y & jnp.isfinite(err)
    accept = act & finite & (err < 1.0)
    inv = 1.0 / jnp.where(finite, err, 1.0)
    fac = jnp.clip(m.ctrl.safety * inv**m.exponent, jnp.where(accept, 1.0, m.ctrl.factormin),
                   jnp.where(accept, m.ctrl.factormax, m.ctrl.safety))
    return accept, finite, jnp.where(finite, fac, m.ctrl.factormin)


def _dense_saves(m: _Method, state, accept, t, t_new, h, y, y_new, ks):
    """The solver's own interpolant at the save times in (t, t + h]: all _SAVE_SLOTS
    candidates at once, then one scatter into the lanes' window buffers. Returns the
    buffers and the lanes' next save indices."""
    k = jnp.stack([(h * kk).T for kk in ks], axis=1)  # (L, stages, n_state): diffrax's k = f·dt
    si0 = state["si"]
    idx = si0[:, None] + jnp.arange(_SAVE_SLOTS)[None, :]  # (L, S)
    tj = m.ts[jnp.minimum(idx, m.n_save - 1)]
    ok = accept[:, None] & (idx < m.n_save) & (tj <= t_new[:, None])
    tq = jnp.clip(tj, t[:, None], t_new[:, None])

    def interp(t0, tt1, y0, y1, kk, tq_row):
        f = m.interp_cls(t0=t0, t1=tt1, y0=y0, y1=y1, k=kk)
        return jax.vmap(f.evaluate)(tq_row)

    yj = jax.vmap(interp)(t, t_new, y.T, y_new.T, k, tq)  # (L, S, n_state)
    rows = jnp.broadcast_to(jnp.arange(m.lanes)[:, None], idx.shape)
    buf = state["buf"].at[rows, jnp.where(ok, idx, m.n_save)].set(yj, mode="drop")
    return buf, si0 + jnp.sum(ok, axis=1).astype(si0.dtype)


def _step(m: _Method, state):
    """One step of every active lane: stages, error control, dense saves, and the end of a
    lane's point (t1 reached, step size collapsed, `max_steps`, non-finite state)."""
    act = state["active"]
    fld, t, h, y, f0 = state["field"], state["t"], state["h"], state["y"], state["f"]
    ks, y_new, y_err = _stages(m, fld, t, h, y, f0)
    accept, finite, fac = _control(m, act, y, y_new, y_err)
    # Land exactly on t1 (t + (t1 - t) can round below t1 and miss the last save).
    t1 = m.t1
    t_new = jnp.where(h >= (t1 - t) * (1 - 1e-12), t1, t + h)
    f_new = ks[-1] if m.tab.fsal else fld(t_new, y_new)
    buf, si = _dense_saves(m, state, accept, t, t_new, h, y, y_new, ks)

    t = jnp.where(accept, t_new, t)
    y = jnp.where(accept[None], y_new, y)
    f = jnp.where(accept[None], f_new, f0)
    nst = state["nst"] + act.astype(jnp.int32)
    h_next = jnp.minimum(_save_limit(m, h * fac, t, si), t1 - t)
    reached = t >= t1 * (1 - 1e-14)
    tiny = (h_next < 1e-12 * jnp.maximum(t1, 1.0)) & ~reached
    over = nst >= m.max_steps
    code = state["code"]
    code = jnp.where(act & ~finite & (h * fac < 1e-12 * jnp.maximum(t1, 1.0)), RESULTS.NONFINITE, code)
    code = jnp.where(act & tiny & (code == RESULTS.SUCCESS), RESULTS.SOLVER_FAILED, code)
    code = jnp.where(act & over & ~reached & (code == RESULTS.SUCCESS), RESULTS.MAX_STEPS, code)
    stop = act & (reached | tiny | over | (code != RESULTS.SUCCESS))
    return dict(state, t=t, y=y, f=f, h=jnp.where(stop, state["h"], h_next), buf=buf, si=si, nst=nst,
                code=code, active=act & ~stop, done=state["done"] | stop)


def _summarise(m: _Method, fields_all, state, out):
    """Summarise up to k_sum done lanes, write their records, free those lanes."""
    (sel,) = jnp.nonzero(state["done"], size=m.k_sum, fill_value=m.lanes)
    real = sel < m.lanes
    sel_c = jnp.minimum(sel, m.lanes - 1)
    pid = jnp.where(real, state["pid"][sel_c], m.n)  # n: dropped by the scatters
    fld = _take(fields_all, jnp.clip(pid, 0, m.n - 1))
    bufs = state["buf"][sel_c]
    codes = state["code"][sel_c]
    codes = jnp.where(jnp.all(jnp.isfinite(bufs), axis=(1, 2)) | (codes != RESULTS.SUCCESS), codes,
                      RESULTS.NONFINITE)
    codes = jnp.where(fld.active, codes, RESULTS.INVALID_PARAMS)
    rec = jax.vmap(m.cfg.record)(fld, bufs, codes, state["nst"][sel_c])
    # The final state is the integrator's, not the interpolated last save.
    rec = eqx.tree_at(lambda r: r.y_final, rec, state["y"][:, sel_c].T)
    out = jax.tree_util.tree_map(lambda o, v: o.at[pid].set(v.astype(o.dtype), mode="drop"), out, rec)
    freed = jnp.zeros(m.lanes, bool).at[sel].set(True, mode="drop")
    return dict(state, done=state["done"] & ~freed), out, freed


def _out_template(m: _Method, fields_all):
    """Records of every point before any is solved, shaped by one abstract evaluation of
    the record: flags False, counts 0, metrics NaN, result SOLVER_FAILED."""
    shapes = jax.eval_shape(m.cfg.record, _take(fields_all, 0),
                            jnp.zeros((m.n_save, m.n_state)), jnp.asarray(0), jnp.asarray(0, jnp.int32))

    def empty(sd):
        fill = False if sd.dtype == bool else (0 if jnp.issubdtype(sd.dtype, jnp.integer) else jnp.nan)
        return jnp.full((m.n,) + sd.shape, fill, sd.dtype)

    rec = jax.tree_util.tree_map(empty, shapes)
    return eqx.tree_at(lambda r: r.result, rec, jnp.full((m.n,), RESULTS.SOLVER_FAILED, rec.result.dtype))


def _empty_lanes(m: _Method, fields_all):
    L = m.lanes
    return dict(
        pid=jnp.full(L, -1), field=_take(fields_all, jnp.zeros(L, int)), t=jnp.zeros(L), h=jnp.full(L, 1e-3),
        y=jnp.zeros((m.n_state, L)), f=jnp.zeros((m.n_state, L)), si=jnp.zeros(L, jnp.int32), nst=jnp.zeros(L, jnp.int32),
        code=jnp.zeros(L, jnp.int32), active=jnp.zeros(L, bool), done=jnp.zeros(L, bool),
        buf=jnp.zeros((L, m.n_save, m.n_state)), next=jnp.asarray(0),
    )


def _round(m: _Method, fields_all, y0_all, carry):
    """One refill round: step the lanes until k_sum of them are done (or none is
    active), summarise those, refill them with the next points."""
    s, o, ex = carry

    def inner_cond(ci):
        si_, _ = ci
        return jnp.any(si_["active"]) & (jnp.sum(si_["done"]) < m.k_sum)

    def inner_body(ci):
        si_, e = ci
        return _step(m, si_), e + m.lanes

    s, ex = jax.lax.while_loop(inner_cond, inner_body, (s, ex))
    s, o, freed = _summarise(m, fields_all, s, o)
    return _load(m, fields_all, y0_all, s, freed), o, ex


def refill_solve(fields_all: DrillStringField, y0_all, settings: SolveSettings, cfg: ChunkConfig):
    """Solve every point of the batched `fields_all` (leaves with leading axis N, from
    `build_field` under vmap) from `y0_all` (N, n_state) with `cfg.lanes` lanes and lane
    refill, to `cfg.t1` within `settings.steps_for(cfg.t1)` steps per point.

    Returns `(records, executed)`: the per-point `Regime` records (leading axis N) and the
    number of lane-steps executed. Traceable (jit, shard_map)."""
    m = _method(settings, cfg, y0_all.shape[0], y0_all.shape[1])
    state = _load(m, fields_all, y0_all, _empty_lanes(m, fields_all), jnp.ones(m.lanes, bool))
    carry = (state, _out_template(m, fields_all), jnp.asarray(0, jnp.int64))

    def busy(c):
        return jnp.any(c[0]["active"]) | jnp.any(c[0]["done"])

    _, out, executed = jax.lax.while_loop(busy, lambda c: _round(m, fields_all, y0_all, c), carry)
    return out, executed
