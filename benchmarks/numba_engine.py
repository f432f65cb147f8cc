"""A hand-written numba engine for the jaxdrill model: what a user would write instead of
jaxdrill to sweep a grid of operating points, used by `benchmarks/engines.py` as a
competitor.

Model: docs/model.md section 2 (Cartesian lateral coordinates; the state is
x, y, ẋ, ẏ (m, m/s), z, ż (m, m/s), φ, φ̇ (rad, rad/s), φ_rt (rad)), exact switching contact
max(0, p) at the bit and the wall, the friction law of eq. 7/12, eq. 19's lateral stiffness
("paper" form by default), constant rpm and W_ob. Coefficients are derived in plain Python
from a parameter dict of `tests/reference_model.py` (the independent numpy version of the
same equations); only the scalars travel to the jitted kernel.

Solver: Tsit5 with diffrax's tableau (read from `diffrax.Tsit5.tableau` at import), FSAL,
diffrax's RMS error norm, its PID defaults as an I-controller (safety 0.9, factormin 0.2,
factormax 10, exponent 1/5), its Hairer-Nørsett-Wanner initial step and its rule for landing
on t1. Nothing dense is stored: Tsit5's 5th-order interpolant (diffrax's
`_Tsit5Interpolation`, re-implemented) is evaluated at the save times
`linspace(t_transient, t1, n_save)` inside each accepted step, and the per-point summaries of
`jaxdrill.classify` are updated on the fly.

Entry points: `sweep_numba` (all points; one core or `prange` over points), `solve_point`
(one point, also returns the samples for tests), `points_from_grid` (a grid in `jd.sweep`'s
point order). numba is not a jaxdrill dependency: `pip install -e '.[bench]'`.
"""

from __future__ import annotations

import itertools
import math
import pathlib
import sys

import numba
import numpy as np
from numba import njit, prange

ROOT = pathlib.Path(__file__).resolve().parents[1]
if str(ROOT / "tests") not in sys.path:
    sys.path.insert(0, str(ROOT / "tests"))
import reference_model as ref  # noqa: E402

__all__ = ["METRIC_NAMES", "FLAG_NAMES", "PEAK_VARIABLES", "RESULT_NAMES", "TABLEAU", "coefficients",
           "points_from_grid", "sweep_numba", "solve_point", "tsit5_dense_weights"]

# The order of jaxdrill's `METRIC_INFO` (jaxdrill/analysis/regime.py), so that the columns
# map one to one onto `res.metrics[...]` of `jd.sweep`.
METRIC_NAMES = ("off_rock_fraction", "min_z", "z_below_so", "stuck_fraction", "stick_slip_severity",
                "min_phi_dot", "max_phi_dot", "mean_phi_dot", "wall_contact_fraction", "max_r", "whirl_ratio",
                "mean_rop", "mean_rop_on_rock", "mean_torque", "mse")
FLAG_NAMES = ("bit_bounce", "stick_slip", "whirl", "backward_whirl")
PEAK_VARIABLES = ("z", "z_dot", "phi_dot", "r", "r_dot")
RESULT_NAMES = {0: "success", 1: "max_steps reached", 2: "step size underflow / non-finite state"}
STICK_TOL = 0.05  # φ̇ ≤ 0.05 Ω counts as stuck (docs/model.md section 6)


# ------------------------------------------------------------------------------------------
# Tableau (diffrax's numbers, read at import so a diffrax change cannot silently diverge)
# ------------------------------------------------------------------------------------------

def _read_tableau():
    import diffrax

    tab = diffrax.Tsit5.tableau
    # The kernel relies on these structural facts of Tsit5: 7 stages, the last stage's input
    # is the new solution (ssal) and its slope is the next step's first stage (fsal).
    assert tab.fsal and tab.ssal and len(tab.b_sol) == 7 and len(tab.a_lower) == 6
    a = np.zeros((6, 6))  # row i: coefficients of stage i+1 (0-based stages 1..6)
    for i, row in enumerate(tab.a_lower):
        a[i, : len(row)] = np.asarray(row, dtype=np.float64)
    return dict(c=np.asarray(tab.c, dtype=np.float64), a=a, b_sol=np.asarray(tab.b_sol, dtype=np.float64),
                b_error=np.asarray(tab.b_error, dtype=np.float64))


TABLEAU = _read_tableau()

# diffrax's PIDController defaults (pcoeff = dcoeff = 0: an I-controller) and Tsit5's error
# order 5 (= min(5, 4) + 1, diffrax's `error_order`).
SAFETY, FACTORMIN, FACTORMAX, ERROR_ORDER = 0.9, 0.2, 10.0, 5.0


# ------------------------------------------------------------------------------------------
# Coefficients (plain Python, from a reference_model parameter dict)
# ------------------------------------------------------------------------------------------

# Index of each scalar in the per-point coefficient vector handed to the kernel.
(EPS, TAU, DMU, MU_D, K_C, S_O, N_B, E_O, C_A, WOB, M_L, M_A, J_, K_A, K_T, C_H, C_T, OMEGA, CUT, R_CO, C_W,
 ARM, A0, AT, AF, ROP, AREA) = range(27)
N_COEF = 27


def coefficients(p: dict) -> np.ndarray:
    """The kernel's coefficient vector (N_COEF float64, SI units) of one parameter dict of
    `reference_model.params` (rpm in rev/min there; Ω here in rad/s)."""
    d = ref.derived(p)
    pi = math.pi
    L = float(p["l_bha"])
    EI = float(p["E"]) * d["I"]
    # eq. 19: k_r = a0 − aT T_ob − aF F_ob (the "paper" form as printed, or the
    # dimensionally consistent one, docs/model.md section 3 item 6).
    if p["lateral_stiffness"] == "paper":
        a0, aT = EI * pi**4 / (2 * L**2), pi**3 / (2 * L**3)
    elif p["lateral_stiffness"] == "consistent":
        a0, aT = EI * pi**4 / (2 * L**3), pi**3 / (2 * L**2)
    else:
        raise ValueError(f"lateral_stiffness must be 'paper' or 'consistent', got {p['lateral_stiffness']!r}")
    aF = pi**2 / (2 * L)
    c = np.zeros(N_COEF)
    c[EPS], c[TAU] = p["eps"], p["tau"]
    c[DMU], c[MU_D] = p["mu_e"] - p["mu_d"], p["mu_d"]
    c[K_C], c[S_O], c[N_B], c[E_O] = p["k_c"], p["s_o"], p["n_b"], p["e_o"]
    c[C_A], c[WOB] = p["c_a"], p["wob"]
    c[M_L], c[M_A], c[J_], c[K_A], c[K_T] = d["m_l"], d["m_a"], d["J"], d["k_a"], d["k_t"]
    c[C_H], c[C_T], c[OMEGA], c[CUT] = d["c_h"], d["c_t"], d["omega"], d["cut"]
    c[R_CO], c[C_W], c[ARM] = d["r_co"], d["c_w"], 2.0 / 3.0 * d["r_w"]
    c[A0], c[AT], c[AF] = a0, aT, aF
    c[ROP], c[AREA] = d["rop"], pi * float(p["d_well"]) ** 2 / 4
    return c


def points_from_grid(base: dict, grid: dict) -> list[dict]:
    """Parameter dicts of the Cartesian product of `grid` (name -> values) over `base`, in
    the order of `jd.sweep` (first grid axis slowest, C order)."""
    names = list(grid)
    return [ref.params(**dict(base, **dict(zip(names, vals))))
            for vals in itertools.product(*(np.asarray(grid[k], dtype=float).tolist() for k in names))]


# ------------------------------------------------------------------------------------------
# Kernel
# ------------------------------------------------------------------------------------------

_TWO_OVER_PI = 2.0 / math.pi


@njit(cache=False, fastmath=False)
def _friction(v, eps, tau, dmu, mu_d):
    """f(v) of eq. 7/12 (dimensionless; v in rad/s at the bit, m/s at the wall)."""
    return _TWO_OVER_PI * math.atan(eps * v) * (dmu / (1.0 + tau * abs(v)) + mu_d)


@njit(cache=False, fastmath=False)
def _bit_torque(z, phi, phid, c):
    """T_ob (N m) of eq. 5-6 with exact contact."""
    p_b = z - c[S_O] * math.sin(c[N_B] * phi)
    if p_b > 0.0:
        return c[K_C] * p_b * (c[ARM] * _friction(phid, c[EPS], c[TAU], c[DMU], c[MU_D]) + c[CUT])
    return 0.0


@njit(cache=False, fastmath=False)
def _rhs(y, c, h, out):
    """out = h · dy/dt (diffrax's stage k = f·dt) for the state y (docs/model.md section 2)."""
    x, yy, xd, yd, z, zd, phi, phid, phi_rt = y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], y[8]
    sphi, cphi = math.sin(phi), math.cos(phi)

    # bit-rock (eq. 5-6): exact switching contact
    p_b = z - c[S_O] * math.sin(c[N_B] * phi)
    if p_b > 0.0:
        F_ob = c[K_C] * p_b
        T_ob = F_ob * (c[ARM] * _friction(phid, c[EPS], c[TAU], c[DMU], c[MU_D]) + c[CUT])
    else:
        F_ob = 0.0
        T_ob = 0.0

    # wall (eq. 10-13); c_w > 0, so r > 0 wherever the wall pushes
    r = math.sqrt(x * x + yy * yy)
    V = math.sqrt(xd * xd + yd * yd)
    e_o = c[E_O]
    if r > c[C_W]:
        F_cr = c[K_C] * (r - c[C_W])
        ux, uy = x / r, yy / r
        F_ct = _friction((x * yd - yy * xd) / r + c[R_CO] * phid, c[EPS], c[TAU], c[DMU], c[MU_D]) * F_cr
        sin_d = ux * sphi - uy * cphi
        cos_d = ux * cphi + uy * sphi
        T_wall = -F_cr * e_o * sin_d - F_ct * (c[R_CO] - e_o * cos_d)
    else:
        F_cr = F_ct = ux = uy = T_wall = 0.0

    # torsion first: the lateral equations contain φ̈
    phidd = (-c[C_T] * phid - c[K_T] * (phi - phi_rt) - T_ob + e_o * c[C_H] * V * (yd * cphi - xd * sphi)
             + T_wall) / c[J_]
    k_r = c[A0] - c[AT] * T_ob - c[AF] * F_ob
    m = c[M_L]
    phid2 = phid * phid
    xdd = (-k_r * x - c[C_H] * V * xd - F_cr * ux + F_ct * uy + m * e_o * (phid2 * cphi + phidd * sphi)) / m
    ydd = (-k_r * yy - c[C_H] * V * yd - F_cr * uy - F_ct * ux + m * e_o * (phid2 * sphi - phidd * cphi)) / m
    zdd = (c[WOB] - F_ob - c[C_A] * zd - c[K_A] * z) / c[M_A]

    out[0] = h * xd
    out[1] = h * yd
    out[2] = h * xdd
    out[3] = h * ydd
    out[4] = h * zd
    out[5] = h * zdd
    out[6] = h * phid
    out[7] = h * phidd
    out[8] = h * c[OMEGA]


@njit(cache=False, fastmath=False)
def _dense_weights(s, w):
    """Tsit5's 5th-order interpolation weights b_1..b_7 at s = (t − t0)/(t1 − t0) in [0, 1]
    (the polynomials of diffrax's `_Tsit5Interpolation`): y(t) = y0 + Σ b_j(s) k_j."""
    s2 = s * s
    w[0] = -1.0530884977290216 * s * (s - 1.3299890189751412) * (s2 - 1.4364028541716351 * s + 0.7139816917074209)
    w[1] = 0.1017 * s2 * (s2 - 2.1966568338249754 * s + 1.2949852507374631)
    w[2] = 2.490627285651252793 * s2 * (s2 - 2.38535645472061657 * s + 1.57803468208092486)
    w[3] = -16.54810288924490272 * (s - 1.21712927295533244) * (s - 0.61620406037800089) * s2
    w[4] = 47.37952196281928122 * (s - 1.203071208372362603) * (s - 0.658047292653547382) * s2
    w[5] = -34.87065786149660974 * (s - 1.2) * (s - 0.666666666666666667) * s2
    w[6] = 2.5 * (s - 1.0) * (s - 0.6) * s2


# Accumulators of the on-the-fly summaries (one small float array per point).
(A_N, A_OFF, A_ZMIN, A_STUCK, A_PMAX, A_PMIN, A_PSUM, A_NC, A_RMAX, A_THDC, A_TSUM) = range(11)
N_ACC = 11


@njit(cache=False, fastmath=False)
def _sample(ys, c, stick_tol, acc, prev, peaks, counts, keep):
    """Fold one saved state ys (9,) into the window summaries (classify_window's definitions)
    and the peak detector; `keep` samples of ys are stored (tests) when keep is non-empty."""
    x, yy, xd, yd, z, zd, phi, phid = ys[0], ys[1], ys[2], ys[3], ys[4], ys[5], ys[6], ys[7]
    n = int(acc[A_N])
    if n < keep.shape[0]:
        for i in range(9):
            keep[n, i] = ys[i]
    acc[A_N] += 1.0
    if z - c[S_O] * math.sin(c[N_B] * phi) <= 0.0:  # off the rock: p_b ≤ 0
        acc[A_OFF] += 1.0
    acc[A_ZMIN] = min(acc[A_ZMIN], z)
    if phid <= stick_tol * c[OMEGA]:
        acc[A_STUCK] += 1.0
    acc[A_PMAX] = max(acc[A_PMAX], phid)
    acc[A_PMIN] = min(acc[A_PMIN], phid)
    acc[A_PSUM] += phid
    r2 = x * x + yy * yy
    r = math.sqrt(r2)
    acc[A_RMAX] = max(acc[A_RMAX], r)
    if r > c[C_W]:  # wall contact; θ̇ = (x ẏ − y ẋ)/r² (r > c_w > 0 here)
        acc[A_NC] += 1.0
        acc[A_THDC] += (x * yd - yy * xd) / r2
    acc[A_TSUM] += _bit_torque(z, phi, phid, c)

    # Local maxima v[i-1] < v[i] >= v[i+1] of z, ż, φ̇, r, ṙ: sample i is decided when i+1
    # arrives, so the first and last samples of the window are never peaks (as in jaxdrill).
    rdot = (x * xd + yy * yd) / r if r > 0.0 else 0.0
    vals = (z, zd, phid, r, rdot)
    for k in range(5):
        v = vals[k]
        if n >= 2 and prev[1, k] > prev[0, k] and prev[1, k] >= v:
            m = counts[k]
            if m < peaks.shape[1]:
                peaks[k, m] = prev[1, k]
            counts[k] = m + 1
        prev[0, k] = prev[1, k]
        prev[1, k] = v


@njit(cache=False, fastmath=False)
def _solve_point(c, y0, t1, t1_floor, ts, rtol, atol, tc, ta, tb_err, stick_tol, max_steps,
                 metrics, flags, y_final, peaks, counts, keep):
    """Integrate one point from y0 at t = 0 to t1 (s) and write its summaries into the
    output rows. Returns (result code, number of steps, accepted steps)."""
    n_save = ts.shape[0]
    K = np.empty((7, 9))  # stage slopes times h (diffrax's k)
    y = y0.copy()
    yi = np.empty(9)
    ys = np.empty(9)
    w = np.empty(7)
    acc = np.zeros(N_ACC)
    acc[A_ZMIN] = np.inf
    acc[A_PMAX] = -np.inf
    acc[A_PMIN] = np.inf
    acc[A_RMAX] = -np.inf
    prev = np.zeros((2, 5))
    for k in range(5):
        counts[k] = 0
    inv9 = 1.0 / 9.0

    # Initial step: diffrax's Hairer-Nørsett-Wanner rule (RMS norms over the 9 components).
    _rhs(y, c, 1.0, K[0])  # f(y0)
    d0 = 0.0
    d1 = 0.0
    for i in range(9):
        sc = atol + abs(y[i]) * rtol
        d0 += (y[i] / sc) ** 2
        d1 += (K[0, i] / sc) ** 2
    d0 = math.sqrt(d0 * inv9)
    d1 = math.sqrt(d1 * inv9)
    if d0 < 1e-5 or d1 < 1e-5:
        h0 = 1e-6
    else:
        h0 = 0.01 * d0 / d1
    for i in range(9):
        yi[i] = y[i] + h0 * K[0, i]
    _rhs(yi, c, 1.0, K[1])  # f(y0 + h0 f(y0))
    d2 = 0.0
    for i in range(9):
        sc = atol + abs(y[i]) * rtol
        d2 += ((K[1, i] - K[0, i]) / sc) ** 2
    d2 = math.sqrt(d2 * inv9) / h0
    max_d = max(d1, d2)
    if max_d <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max_d) ** (1.0 / ERROR_ORDER)
    tprev = 0.0
    tnext = min(100.0 * h0, h1)
    tnext = min(tnext, t1)

    f0 = np.empty(9)  # f at the current accepted state (unscaled); FSAL carries it over
    f1 = np.empty(9)
    for i in range(9):
        f0[i] = K[0, i]
    si = 0
    nsteps = 0
    naccept = 0
    code = 0
    exponent = 1.0 / ERROR_ORDER
    tiny = 1e-12 * max(t1, 1.0)
    while tprev < t1:
        if nsteps >= max_steps:
            code = 1
            break
        h = tnext - tprev
        # The field is autonomous (constant rpm and W_ob), so the nodes tc never enter.
        for i in range(9):
            K[0, i] = h * f0[i]
        # Stages 2..7; after the loop yi is the last stage's input, the new solution (ssal).
        for s in range(1, 7):
            for i in range(9):
                inc = 0.0
                for j in range(s):
                    inc += ta[s - 1, j] * K[j, i]
                yi[i] = y[i] + inc
            if s < 6:
                _rhs(yi, c, h, K[s])
        _rhs(yi, c, 1.0, f1)  # f(y1), unscaled: the next step's first stage (FSAL)
        for i in range(9):
            K[6, i] = h * f1[i]
        nsteps += 1

        # diffrax's error: RMS of y_err / (atol + rtol max(|y0|, |y1|)), y1 -> y0 if NaN.
        finite = True
        for i in range(9):
            if not math.isfinite(yi[i]):
                finite = False
        err = 0.0
        for i in range(9):
            e = 0.0
            for j in range(7):
                e += tb_err[j] * K[j, i]
            scale_y = max(abs(y[i]), abs(yi[i])) if finite else abs(y[i])
            err += (e / (atol + rtol * scale_y)) ** 2
        err = math.sqrt(err * inv9)
        if finite and math.isfinite(err):
            accept = err < 1.0
            # I-controller: safety·err^(-1/5), clipped to [1, 10] after an accepted step
            # (it never shrinks) and to [0.2, 0.9] after a rejected one.
            if err > 0.0:
                factor = SAFETY * (1.0 / err) ** exponent
            else:
                factor = FACTORMAX
            lo = 1.0 if accept else FACTORMIN
            hi = FACTORMAX if accept else SAFETY
            factor = min(max(factor, lo), hi)
        else:
            accept = False
            factor = FACTORMIN

        if accept:
            naccept += 1
            # Dense output at the save times in (tprev, tnext] (t_transient = 0: also tprev).
            while si < n_save and ts[si] <= tnext:
                sfrac = (ts[si] - tprev) / h
                _dense_weights(sfrac, w)
                for i in range(9):
                    v = y[i]
                    for j in range(7):
                        v += w[j] * K[j, i]
                    ys[i] = v
                _sample(ys, c, stick_tol, acc, prev, peaks, counts, keep)
                si += 1
            for i in range(9):
                y[i] = yi[i]
                f0[i] = f1[i]
        # Next step (diffrax's PIDController + _clip_to_end): from t1 of this step if it was
        # accepted, else retried from t0; a step ending within 100 ULP of t1 ends on t1.
        dt = h * factor
        next_t0 = tnext if accept else tprev
        next_t1 = next_t0 + dt
        tprev = min(next_t0, t1)
        if next_t1 > t1_floor:
            next_t1 = t1 if accept else tprev + 0.5 * (t1 - tprev)
        tnext = next_t1
        if not accept and dt < tiny:
            code = 2
            break

    for i in range(9):
        y_final[i] = y[i]
    n = acc[A_N]
    if code != 0 or n == 0.0 or si < n_save:
        if code == 0:
            code = 2
        for k in range(metrics.shape[0]):
            metrics[k] = np.nan
        for k in range(4):
            flags[k] = False
        return code, nsteps, naccept

    omega = c[OMEGA]
    pmean = acc[A_PSUM] / n
    torque = acc[A_TSUM] / n
    nc = acc[A_NC]
    mean_thd_c = acc[A_THDC] / nc if nc > 0 else 0.0
    rop = c[ROP]
    metrics[0] = acc[A_OFF] / n
    metrics[1] = acc[A_ZMIN]
    metrics[2] = 1.0 if acc[A_ZMIN] < -c[S_O] else 0.0
    metrics[3] = acc[A_STUCK] / n
    metrics[4] = (acc[A_PMAX] - acc[A_PMIN]) / (2.0 * (pmean if pmean != 0.0 else 1.0))
    metrics[5] = acc[A_PMIN]
    metrics[6] = acc[A_PMAX]
    metrics[7] = pmean
    metrics[8] = nc / n
    metrics[9] = acc[A_RMAX]
    metrics[10] = mean_thd_c / omega if nc > 0 else 0.0
    metrics[11] = rop
    metrics[12] = rop * (n - acc[A_OFF]) / n
    metrics[13] = torque
    # Teale's MSE; 2π N T with N in rev/s is (mean φ̇)·T.
    metrics[14] = c[WOB] / c[AREA] + pmean * torque / (c[AREA] * rop) if rop > 0.0 else np.inf
    flags[0] = acc[A_OFF] > 0
    flags[1] = acc[A_STUCK] > 0
    flags[2] = nc > 0
    flags[3] = nc > 0 and mean_thd_c < 0.0
    return code, nsteps, naccept


@njit(cache=False, fastmath=False)
def _sweep_serial(C, Y0, t1, t1_floor, ts, rtol, atol, tc, ta, tb_err, stick_tol, max_steps,
                  metrics, flags, y_final, peaks, counts, info):
    keep = np.empty((0, 9))
    for p in range(C.shape[0]):
        code, ns, na = _solve_point(C[p], Y0[p], t1, t1_floor, ts, rtol, atol, tc, ta, tb_err, stick_tol,
                                    max_steps, metrics[p], flags[p], y_final[p], peaks[p], counts[p], keep)
        info[p, 0] = code
        info[p, 1] = ns
        info[p, 2] = na


@njit(cache=False, fastmath=False, parallel=True)
def _sweep_parallel(C, Y0, t1, t1_floor, ts, rtol, atol, tc, ta, tb_err, stick_tol, max_steps,
                    metrics, flags, y_final, peaks, counts, info):
    # One point per iteration; each writes only its own output rows.
    for p in prange(C.shape[0]):
        keep = np.empty((0, 9))
        code, ns, na = _solve_point(C[p], Y0[p], t1, t1_floor, ts, rtol, atol, tc, ta, tb_err, stick_tol,
                                    max_steps, metrics[p], flags[p], y_final[p], peaks[p], counts[p], keep)
        info[p, 0] = code
        info[p, 1] = ns
        info[p, 2] = na


# ------------------------------------------------------------------------------------------
# Python wrappers
# ------------------------------------------------------------------------------------------

def save_times(t1: float, t_transient: float, save_dt: float) -> np.ndarray:
    """The window's save grid (s), as `jd.sweep` builds it: linspace(t_transient, t1, n)
    with n = max(round((t1 − t_transient)/save_dt) + 1, 2)."""
    n = max(int(round((t1 - t_transient) / save_dt)) + 1, 2)
    return np.linspace(t_transient, t1, n)


def _t1_floor(t1: float) -> float:
    # diffrax rounds a step that ends within 100 ULP below t1 to t1.
    f = float(t1)
    for _ in range(100):
        f = float(np.nextafter(f, -np.inf))
    return f


def _prepare(points, y0):
    C = np.ascontiguousarray(np.stack([coefficients(q) for q in points]))
    if y0 is None:
        Y0 = np.stack([ref.initial_state(q) for q in points])
    else:
        Y0 = np.broadcast_to(np.asarray(y0, dtype=np.float64), (len(points), 9))
    return C, np.ascontiguousarray(Y0, dtype=np.float64)


def sweep_numba(grid_points, t1: float, t_transient: float, save_dt: float = 0.01, rtol: float = 1e-8,
                atol: float = 1e-10, parallel: bool = False, *, y0=None, stick_tol: float = STICK_TOL,
                n_peaks: int = 32, max_steps: int = 1_000_000, threads: int | None = None) -> dict:
    """Solve and summarise every point of `grid_points` (a list of `reference_model`
    parameter dicts, e.g. from `points_from_grid`) from t = 0 to `t1` (s), classifying the
    window t ≥ `t_transient` (s) sampled every `save_dt` (s).

    `parallel=False`: one `@njit` loop on one core; `parallel=True`: `prange` over points on
    `threads` threads (default: numba's thread count, the number of cores), dynamically
    scheduled one point at a time (points differ by ~3x in cost). `y0`: one 9-state for
    every point (default: docs/model.md section 5's steady start of each point).

    Returns a dict of numpy arrays with a leading axis of len(grid_points): `metrics` (name
    -> values, `METRIC_NAMES`, SI units; NaN where a point failed), `flags` (name -> bool),
    `num_steps` (accepted + rejected), `num_accepted_steps`, `result` (0 = success,
    `RESULT_NAMES`), `y_final` (N, 9), `peaks` (variable -> (N, n_peaks), NaN-padded) and
    `peak_counts` (variable -> (N,)).
    """
    points = list(grid_points)
    C, Y0 = _prepare(points, y0)
    ts = save_times(t1, t_transient, save_dt)
    N = C.shape[0]
    metrics = np.empty((N, len(METRIC_NAMES)))
    flags = np.zeros((N, 4), dtype=np.bool_)
    y_final = np.empty((N, 9))
    peaks = np.full((N, 5, n_peaks), np.nan)
    counts = np.zeros((N, 5), dtype=np.int64)
    info = np.zeros((N, 3), dtype=np.int64)
    tab = TABLEAU
    args = (C, Y0, float(t1), _t1_floor(t1), ts, float(rtol), float(atol), tab["c"], tab["a"], tab["b_error"],
            float(stick_tol), int(max_steps), metrics, flags, y_final, peaks, counts, info)
    if parallel:
        old = numba.get_num_threads()
        numba.set_num_threads(int(threads) if threads is not None else numba.config.NUMBA_NUM_THREADS)
        try:
            # Chunks of one point handed out as threads free up (numba's default prange
            # schedule splits the range into equal static blocks: one thread would get the
            # slow bouncing corner of the grid).
            with numba.parallel_chunksize(1):
                _sweep_parallel(*args)
        finally:
            numba.set_num_threads(old)
    else:
        _sweep_serial(*args)
    return dict(
        metrics={k: metrics[:, i] for i, k in enumerate(METRIC_NAMES)},
        flags={k: flags[:, i] for i, k in enumerate(FLAG_NAMES)},
        result=info[:, 0], num_steps=info[:, 1], num_accepted_steps=info[:, 2], y_final=y_final,
        peaks={k: peaks[:, i] for i, k in enumerate(PEAK_VARIABLES)},
        peak_counts={k: counts[:, i] for i, k in enumerate(PEAK_VARIABLES)},
        ts=ts,
    )


def solve_point(p: dict, t1: float, t_transient: float, save_dt: float = 0.01, rtol: float = 1e-8,
                atol: float = 1e-10, *, y0=None, stick_tol: float = STICK_TOL, n_peaks: int = 32,
                max_steps: int = 1_000_000) -> dict:
    """One point (parameter dict `p`), like `sweep_numba`, with scalars instead of arrays
    and the saved window states `ys` (n_save, 9) at `ts` (s) as well (for tests)."""
    C, Y0 = _prepare([p], y0)
    ts = save_times(t1, t_transient, save_dt)
    metrics = np.empty(len(METRIC_NAMES))
    flags = np.zeros(4, dtype=np.bool_)
    y_final = np.empty(9)
    peaks = np.full((5, n_peaks), np.nan)
    counts = np.zeros(5, dtype=np.int64)
    keep = np.full((ts.size, 9), np.nan)
    tab = TABLEAU
    code, ns, na = _solve_point(C[0], Y0[0], float(t1), _t1_floor(t1), ts, float(rtol), float(atol), tab["c"],
                                tab["a"], tab["b_error"], float(stick_tol), int(max_steps), metrics, flags, y_final,
                                peaks, counts, keep)
    return dict(
        metrics={k: float(metrics[i]) for i, k in enumerate(METRIC_NAMES)},
        flags={k: bool(flags[i]) for i, k in enumerate(FLAG_NAMES)},
        result=int(code), num_steps=int(ns), num_accepted_steps=int(na), y_final=y_final,
        peaks={k: peaks[i] for i, k in enumerate(PEAK_VARIABLES)},
        peak_counts={k: int(counts[i]) for i, k in enumerate(PEAK_VARIABLES)},
        ts=ts, ys=keep,
    )


def tsit5_dense_weights(s: float) -> np.ndarray:
    """The 7 interpolation weights b_j(s) at s in [0, 1] (for tests)."""
    w = np.empty(7)
    _dense_weights(float(s), w)
    return w
