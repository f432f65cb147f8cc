"""Independent numpy/scipy reference implementation of the jaxdrill model.

Written from docs/model.md (sections 1-5) only; it deliberately imports
nothing from jaxdrill.  It is a test oracle and the scipy baseline for benchmarks.

State vector (docs/model.md section 1), Cartesian lateral coordinates:

    s = [x, y, xd, yd, z, zd, phi, phid, phi_rt]

Exact (non-smooth) contact only: the piecewise forces are evaluated as written
in the vector field, without event location.

The last sections add the top drive (docs/model.md section 9) and the distributed
drill pipe (docs/model.md section 10: `make_rhs_pipe` and its companions).
"""

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import eigh
from scipy.optimize import brentq

__all__ = [
    "DEFAULTS",
    "PRESETS",
    "params",
    "preset",
    "derived",
    "friction",
    "forces",
    "make_rhs",
    "rhs",
    "initial_state",
    "solve",
    "derived_pipe",
    "make_rhs_pipe",
    "initial_state_pipe",
    "chain_frequencies",
    "continuous_frequencies",
    "pipe_energy",
]

# --------------------------------------------------------------------------
# Parameters (docs/model.md section 4)
# --------------------------------------------------------------------------

DEFAULTS = {
    "E": 210e9,          # Pa
    "G": 78e9,           # Pa
    "rho": 7850.0,       # kg/m^3
    "rho_fl": 1500.0,    # kg/m^3
    "e_o": 0.0127,       # m
    "c1": 1.35e-8,       # m s^-1 N^-1 (rad/s)^-1/2
    "c2": -1.9e-4,       # m/s
    "mu_fl": 0.2,        # N s/m^2
    "mu_e": 0.35,
    "mu_d": 0.30,
    "c_a": 4000.0,       # N s/m
    "c_am": 1.7,
    "c_d": 1.0,
    "zeta": 0.1,
    "k_c": 2.5e7,        # N/m
    "k_w": None,         # N/m, the wall's own stiffness; None: k_c (the paper's one stiffness)
    "s_o": 0.001,        # m
    "n_b": 3.0,
    "l_bha": 300.0,      # m
    "l_dp": 2000.0,      # m
    "d_dp_in": 0.1358,   # m
    "d_dp_out": 0.1683,  # m
    "d_co_in": 0.0762,   # m
    "d_co_out": 0.2286,  # m
    "d_well": 0.3810,    # m
    "wob": 44.763e3,     # N
    "rpm": 30.0,         # rev/min
    "eps": 100.0,        # s/rad at the bit, s/m at the wall
    "tau": 10.0,         # s/rad at the bit, s/m at the wall
    "lateral_stiffness": "paper",
}

PRESETS = {
    "normal": {},
    "bounce_stickslip": {"l_dp": 5000.0, "rpm": 20.0},
    "bounce_whirl": {"l_dp": 5000.0, "rpm": 40.0},
    "mitigation": {"l_dp": 5000.0, "rpm": 45.0, "wob": 66.72e3},
}


def wall_stiffness(p):
    """The wall's contact stiffness: k_w where it is given, else k_c (docs/model.md section 2)."""
    return float(p["k_c"] if p.get("k_w") is None else p["k_w"])


def params(**overrides):
    """DEFAULTS merged with overrides (unknown names are an error)."""
    unknown = set(overrides) - set(DEFAULTS)
    if unknown:
        raise KeyError(f"unknown parameter(s): {sorted(unknown)}")
    p = dict(DEFAULTS)
    p.update(overrides)
    if p["lateral_stiffness"] not in ("paper", "consistent"):
        raise ValueError("lateral_stiffness must be 'paper' or 'consistent'")
    return p


def preset(name, **overrides):
    """Parameters of a named preset, with further overrides."""
    q = dict(PRESETS[name])
    q.update(overrides)
    return params(**q)


# --------------------------------------------------------------------------
# Derived constants (docs/model.md section 2, eq. 14-22)
# --------------------------------------------------------------------------

def derived(p):
    """Geometry-derived constants, as plain Python floats."""
    pi = math.pi
    rho, rho_fl = float(p["rho"]), float(p["rho_fl"])
    De, Di = float(p["d_co_out"]), float(p["d_co_in"])
    de, di = float(p["d_dp_out"]), float(p["d_dp_in"])
    L, l_dp = float(p["l_bha"]), float(p["l_dp"])
    Dw = float(p["d_well"])

    m_bha = rho * pi * (De**2 - Di**2) * L / 4.0
    m_ad = rho_fl * pi * (Di**2 + p["c_am"] * De**2) * L / 4.0
    m_a = m_bha + m_ad + rho * pi * (de**2 - di**2) * l_dp / 12.0
    m_l = m_bha + m_ad
    J = rho * pi * (De**4 - Di**4) * L / 32.0 + rho * pi * (de**4 - di**4) * l_dp / 96.0
    k_a = p["E"] * pi * (de**2 - di**2) / (4.0 * l_dp)
    k_t = p["G"] * pi * (de**4 - di**4) / (32.0 * l_dp)
    I = pi * (De**4 - Di**4) / 64.0
    c_h = 2.0 * rho_fl * p["c_d"] * De * L / (3.0 * pi)
    c_t = pi * p["mu_fl"] * L * De**3 / (2.0 * (Dw - De))

    omega = float(p["rpm"]) * 2.0 * pi / 60.0
    rop = p["c1"] * p["wob"] * math.sqrt(omega) + p["c2"]
    if rop <= 0.0:
        rop = 0.0
    delta_c = 2.0 * pi * rop / omega
    cut = p["zeta"] * math.sqrt(Dw * delta_c / 2.0)  # zeta sqrt(D_w delta_c / 2), m

    return {
        "m_bha": float(m_bha),
        "m_ad": float(m_ad),
        "m_a": float(m_a),
        "m_l": float(m_l),
        "J": float(J),
        "k_a": float(k_a),
        "k_t": float(k_t),
        "I": float(I),
        "c_h": float(c_h),
        "c_t": float(c_t),
        "omega": float(omega),
        "rop": float(rop),
        "delta_c": float(delta_c),
        "cut": float(cut),
        "r_co": De / 2.0,
        "r_w": Dw / 2.0,
        "c_w": (Dw - De) / 2.0,
    }


# --------------------------------------------------------------------------
# Friction and contact forces
# --------------------------------------------------------------------------

def friction(v, p):
    """f(v) = (2/pi) atan(eps v) ((mu_e - mu_d)/(1 + tau |v|) + mu_d)  (eq. 7, 12)."""
    v = np.asarray(v, dtype=float)
    out = (2.0 / np.pi) * np.arctan(p["eps"] * v) * (
        (p["mu_e"] - p["mu_d"]) / (1.0 + p["tau"] * np.abs(v)) + p["mu_d"])
    return float(out) if out.ndim == 0 else out


def _k_r_coeffs(p, d):
    """(a0, aT, aF) such that k_r = a0 - aT T_ob - aF F_ob (eq. 19)."""
    pi = math.pi
    L = float(p["l_bha"])
    EI = p["E"] * d["I"]
    if p["lateral_stiffness"] == "paper":
        a0 = EI * pi**4 / (2.0 * L**2)
        aT = pi**3 / (2.0 * L**3)
    elif p["lateral_stiffness"] == "consistent":
        a0 = EI * pi**4 / (2.0 * L**3)
        aT = pi**3 / (2.0 * L**2)
    else:
        raise ValueError("lateral_stiffness must be 'paper' or 'consistent'")
    aF = pi**2 / (2.0 * L)
    return a0, aT, aF


def forces(y, p):
    """Contact forces and k_r for one state y (9 numbers) or an array (9, n)."""
    d = derived(p)
    a0, aT, aF = _k_r_coeffs(p, d)
    y = np.asarray(y, dtype=float)
    x, yy, xd, yd, z, zd, phi, phid, phi_rt = y
    r = np.hypot(x, yy)

    # bit-rock (eq. 5, 6, 8)
    p_b = z - p["s_o"] * np.sin(p["n_b"] * phi)
    F_ob = np.where(p_b > 0.0, p["k_c"] * p_b, 0.0)
    T_ob = F_ob * (2.0 / 3.0 * d["r_w"] * friction(phid, p) + d["cut"])

    # wall (eq. 10-13)
    p_w = r - d["c_w"]
    F_cr = np.where(p_w > 0.0, wall_stiffness(p) * p_w, 0.0)
    safe_r = np.where(r > 0.0, r, 1.0)
    r_theta_dot = np.where(r > 0.0, (x * yd - yy * xd) / safe_r, 0.0)
    V_rel = r_theta_dot + d["r_co"] * phid
    F_ct = friction(V_rel, p) * F_cr

    k_r = a0 - aT * T_ob - aF * F_ob
    out = {
        "F_ob": F_ob, "T_ob": T_ob, "F_cr": F_cr, "F_ct": F_ct, "k_r": k_r,
        "p_b": p_b, "p_w": p_w, "V_rel": V_rel, "r": r,
    }
    if y.ndim == 1:
        out = {k: float(v) for k, v in out.items()}
    return out


# --------------------------------------------------------------------------
# Vector field (docs/model.md section 2)
# --------------------------------------------------------------------------

def make_rhs(p, overrides=None):
    """Return f(t, s) -> ds/dt with every constant precomputed (scalar math only).

    `overrides`, a dict, replaces entries of derived(p) (e.g. J, m_a, c_t) before the
    constants are taken: a lumped model with other constants (the N = 1 pipe of
    docs/model.md section 10 is one). None (the default) uses derived(p) as it is.
    """
    d = derived(p)
    if overrides:
        unknown = set(overrides) - set(d)
        if unknown:
            raise KeyError(f"unknown derived constant(s): {sorted(unknown)}")
        d = dict(d)
        d.update({k: float(v) for k, v in overrides.items()})
    a0, aT, aF = _k_r_coeffs(p, d)

    sin, cos, atan, hypot = math.sin, math.cos, math.atan, math.hypot
    two_over_pi = 2.0 / math.pi
    eps, tau = float(p["eps"]), float(p["tau"])
    dmu, mu_d = float(p["mu_e"] - p["mu_d"]), float(p["mu_d"])
    k_c, s_o, n_b = float(p["k_c"]), float(p["s_o"]), float(p["n_b"])
    k_w = wall_stiffness(p)
    e_o, c_a, wob = float(p["e_o"]), float(p["c_a"]), float(p["wob"])
    m, m_a, J = d["m_l"], d["m_a"], d["J"]
    k_a, k_t, c_h, c_t = d["k_a"], d["k_t"], d["c_h"], d["c_t"]
    omega, cut = d["omega"], d["cut"]
    r_co, c_w = d["r_co"], d["c_w"]
    two_thirds_rw = 2.0 / 3.0 * d["r_w"]
    inv_m, inv_ma, inv_J = 1.0 / m, 1.0 / m_a, 1.0 / J
    m_eo = m * e_o

    def f(v):
        return two_over_pi * atan(eps * v) * (dmu / (1.0 + tau * abs(v)) + mu_d)

    def rhs_(t, s):
        x, y, xd, yd, z, zd, phi, phid, phi_rt = s
        sphi, cphi = sin(phi), cos(phi)

        # bit-rock contact
        p_b = z - s_o * sin(n_b * phi)
        if p_b > 0.0:
            F_ob = k_c * p_b
            T_ob = F_ob * (two_thirds_rw * f(phid) + cut)
        else:
            F_ob = 0.0
            T_ob = 0.0

        # wall contact
        r = hypot(x, y)
        V = hypot(xd, yd)
        if r > c_w:  # c_w > 0, so r > 0 here
            F_cr = k_w * (r - c_w)
            inv_r = 1.0 / r
            ux, uy = x * inv_r, y * inv_r
            V_rel = (x * yd - y * xd) * inv_r + r_co * phid
            F_ct = f(V_rel) * F_cr
            sin_d = ux * sphi - uy * cphi
            cos_d = ux * cphi + uy * sphi
            T_wall = -F_cr * e_o * sin_d - F_ct * (r_co - e_o * cos_d)
        else:
            F_cr = F_ct = ux = uy = 0.0
            T_wall = 0.0

        # torsion (solved first)
        phidd = inv_J * (-c_t * phid - k_t * (phi - phi_rt) - T_ob
                         + e_o * c_h * V * (yd * cphi - xd * sphi)
                         + T_wall)

        # lateral
        k_r = a0 - aT * T_ob - aF * F_ob
        phid2 = phid * phid
        xdd = inv_m * (-k_r * x - c_h * V * xd - F_cr * ux + F_ct * uy
                       + m_eo * (phid2 * cphi + phidd * sphi))
        ydd = inv_m * (-k_r * y - c_h * V * yd - F_cr * uy - F_ct * ux
                       + m_eo * (phid2 * sphi - phidd * cphi))

        # axial
        zdd = inv_ma * (wob - F_ob - c_a * zd - k_a * z)

        return [xd, yd, xdd, ydd, zd, zdd, phid, phidd, omega]

    return rhs_


_RHS_CACHE = {}


def _cached_rhs(p):
    key = tuple(sorted(p.items()))
    f = _RHS_CACHE.get(key)
    if f is None:
        f = make_rhs(p)
        if len(_RHS_CACHE) > 64:
            _RHS_CACHE.clear()
        _RHS_CACHE[key] = f
    return f


def rhs(t, y, p):
    """ds/dt for the 9-state system (uses a cached make_rhs(p) closure)."""
    return np.asarray(_cached_rhs(p)(t, y), dtype=float)


# --------------------------------------------------------------------------
# Initial state (docs/model.md section 5)
# --------------------------------------------------------------------------

def initial_state(p, start="steady"):
    """A named start of docs/model.md section 5: "steady", "wall" or "rest"."""
    d = derived(p)
    if start == "rest":
        return np.array([0.0, 0.0, 0.0, 0.0, p["wob"] / (d["k_a"] + float(p["k_c"])), 0.0, 0.0, 0.0, 0.0])
    omega, k_a, k_c, k_t = d["omega"], d["k_a"], float(p["k_c"]), d["k_t"]
    s_o, n_b, e_o = float(p["s_o"]), float(p["n_b"]), float(p["e_o"])
    z_s = p["wob"] / (k_a + k_c)
    T0 = k_c * z_s * (2.0 / 3.0 * d["r_w"] * friction(omega, p) + d["cut"])
    phi0 = -T0 / k_t
    A = k_c * s_o / (k_a + k_c - d["m_a"] * (n_b * omega) ** 2)
    A = min(max(A, -10.0 * s_o), 10.0 * s_o)
    z0 = z_s + A * math.sin(n_b * phi0)
    zd0 = A * n_b * omega * math.cos(n_b * phi0)
    if start == "steady":
        x0 = -e_o * math.cos(phi0)
        y0 = -e_o * math.sin(phi0)
        xd0 = -omega * y0
        yd0 = omega * x0
    elif start == "wall":  # polar form of the contract: r = c_w, θ = φ0 + π, θ' = -Ω
        r, th, thd = (float(p["d_well"]) - float(p["d_co_out"])) / 2.0, phi0 + math.pi, -omega
        x0, y0 = r * math.cos(th), r * math.sin(th)
        xd0, yd0 = -r * thd * math.sin(th), r * thd * math.cos(th)
    else:
        raise ValueError(f"unknown start {start!r}")
    return np.array([x0, y0, xd0, yd0, z0, zd0, phi0, omega, 0.0])


# --------------------------------------------------------------------------
# Solve
# --------------------------------------------------------------------------

def solve(p, ts, y0=None, method="DOP853", rtol=1e-12, atol=1e-14, **kw):
    """Integrate from t = 0 to ts[-1] starting at y0 (default initial_state(p)).

    The solution is reported at ts (t_eval; ts must lie in [0, ts[-1]]).
    Returns a dict of arrays.
    """
    ts = np.asarray(ts, dtype=float)
    if y0 is None:
        y0 = initial_state(p)
    y0 = np.asarray(y0, dtype=float)
    f = make_rhs(p)
    sol = solve_ivp(f, (0.0, float(ts[-1])), y0, method=method, t_eval=ts,
                    rtol=rtol, atol=atol, **kw)
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    x, y, xd, yd, z, zd, phi, phid, phi_rt = sol.y
    r = np.hypot(x, y)
    safe_r = np.where(r > 0.0, r, 1.0)
    theta_dot = np.where(r > 0.0, (x * yd - y * xd) / safe_r**2, 0.0)
    r_dot = np.where(r > 0.0, (x * xd + y * yd) / safe_r, 0.0)
    return {
        "t": sol.t, "x": x, "y": y, "xd": xd, "yd": yd, "r": r,
        "theta": np.arctan2(y, x), "theta_dot": theta_dot, "r_dot": r_dot,
        "z": z, "zd": zd, "phi": phi, "phid": phid, "phi_rt": phi_rt,
        "nfev": sol.nfev,
    }


# --------------------------------------------------------------------------
# Top drive (docs/model.md section 9): the table as an inertia under a PI speed loop
# --------------------------------------------------------------------------

def top_drive_gains(p, kind, j_td=2900.0, t_max=60e3):
    """(j_td, k_p, k_i, t_max) of the named tunings "stiff" and "soft_speed" of section 9."""
    d = derived(p)
    Z = math.pi / 32.0 * (p["d_dp_out"] ** 4 - p["d_dp_in"] ** 4) * math.sqrt(p["G"] * p["rho"])
    if kind == "stiff":
        return j_td, 50.0 * Z, 5.0 * j_td, t_max
    if kind == "soft_speed":
        return j_td, Z, j_td * d["k_t"] / d["J"], t_max
    raise ValueError(kind)


def motor_torque(u, t_max, smooth=False, delta=10.0):
    """Saturated PI output T_m of section 9: clip to [0, t_max], or the softplus pair."""
    u = np.asarray(u, dtype=float)
    if not smooth:
        return np.clip(u, 0.0, t_max)
    sp = lambda x: np.logaddexp(x, 0.0)  # noqa: E731
    return delta * sp(u / delta) - delta * sp((u - t_max) / delta)


def make_rhs_top_drive(p, td, smooth=False, ztorque=None):
    """f(t, s) for the 11 states [.., phi_rt, omega_td, e_I]: the BHA's equations of
    `make_rhs` with phi_rt driven by the top drive (td = (j_td, k_p, k_i, t_max)). With
    `ztorque` = (z, tau_hp, tau_lp), section 9's Z-Torque: 13 states, the pipe torque's
    low-pass T_f and slow part S after e_I, the set-point lowered by (T_f - S)/z."""
    base = make_rhs(p)
    j_td, k_p, k_i, t_max = (float(v) for v in td)
    omega_ref, k_t = derived(p)["omega"], derived(p)["k_t"]

    def rhs_(t, s):
        ds = base(t, s[:9])
        om_td, e_i = s[9], s[10]
        T_p = k_t * (s[8] - s[6])
        target = omega_ref if ztorque is None else omega_ref - (s[11] - s[12]) / ztorque[0]
        T_m = float(motor_torque(k_p * (target - om_td) + k_i * e_i, t_max, smooth))
        ds[8] = om_td
        out = ds + [(T_m - T_p) / j_td, target - om_td]
        if ztorque is not None:
            out += [(T_p - s[11]) / ztorque[2], (s[11] - s[12]) / ztorque[1]]
        return out

    return rhs_


def initial_state_top_drive(p, td, start="steady"):
    """Section 9's starts: steady/wall with omega_td = Omega, e_I = T0/k_i; rest all zero."""
    y = initial_state(p, start)
    if start == "rest":
        return np.concatenate([y, [0.0, 0.0]])
    T0 = -derived(p)["k_t"] * y[6]  # the steady pipe torque -k_t phi0 (phi_rt = 0)
    return np.concatenate([y, [derived(p)["omega"], T0 / float(td[2])]])


def initial_state_ztorque(p, td, start="steady"):
    """Z-Torque's starts: the top drive's, its two filters settled on T0 (0 at rest)."""
    y = initial_state_top_drive(p, td, start)
    T0 = 0.0 if start == "rest" else -derived(p)["k_t"] * y[6]
    return np.concatenate([y, [T0, T0]])


# --------------------------------------------------------------------------
# Distributed drill pipe (docs/model.md section 10): N segments instead of one spring
# --------------------------------------------------------------------------
#
# State: [x, y, xd, yd, z, zd, phi, phid, phi_rt, (omega_td, e_I with a top drive),
# (torque_lp, torque_slow with Z-Torque), pipe_phi[1..N-1], pipe_phi_dot[1..N-1],
# pipe_u[1..N-1], pipe_u_dot[1..N-1]]: four blocks of N - 1 interior nodes, top node
# first, always the last 4 (N - 1) numbers. Node 0 is the table (phi_0 = phi_rt,
# u_0 = 0), node N the BHA (phi_N = phi, u_N = z).

def _segments(N):
    if int(N) != N or int(N) < 1:
        raise ValueError(f"pipe_segments must be an integer >= 1, got {N!r}")
    return int(N)


def derived_pipe(p, N, c_a_pipe=0.0):
    """The chain's constants for N segments (docs/model.md section 10), as floats.

    h, A_p, J_p, the segment springs k_ae = E A_p/h, k_te = G J_p/h, the node mass and
    inertia m_e = rho A_p h, J_e = rho J_p h, the pipe's damping per metre c_pt (eq. 22's
    Couette formula on the pipe) and c_pa (= c_a_pipe), their per-node values c_pt h,
    c_pa h, and the BHA node's J = J_col + J_e/2, m_a = m_bha + m_ad + m_e/2, m_l (as
    lumped), c_t + c_pt h/2 and c_a + c_pa h/2.
    """
    N = _segments(N)
    pi = math.pi
    rho = float(p["rho"])
    de, di = float(p["d_dp_out"]), float(p["d_dp_in"])
    De, Di = float(p["d_co_out"]), float(p["d_co_in"])
    l_dp, Dw = float(p["l_dp"]), float(p["d_well"])
    d = derived(p)

    h = l_dp / N
    A_p = pi * (de**2 - di**2) / 4.0
    J_p = pi * (de**4 - di**4) / 32.0
    k_ae = float(p["E"]) * A_p / h
    k_te = float(p["G"]) * J_p / h
    m_e = rho * A_p * h
    J_e = rho * J_p * h
    c_pt = pi * float(p["mu_fl"]) * de**3 / (2.0 * (Dw - de))
    c_pa = float(c_a_pipe)
    J_col = rho * pi * (De**4 - Di**4) * float(p["l_bha"]) / 32.0
    return {
        "N": N,
        "h": h,
        "A_p": A_p,
        "J_p": J_p,
        "k_ae": k_ae,
        "k_te": k_te,
        "m_e": m_e,
        "J_e": J_e,
        "c_pt": c_pt,
        "c_pa": c_pa,
        "c_t_node": c_pt * h,
        "c_a_node": c_pa * h,
        "J_col": J_col,
        "J": J_col + J_e / 2.0,
        "m_a": d["m_bha"] + d["m_ad"] + m_e / 2.0,
        "m_l": d["m_l"],
        "c_t": d["c_t"] + c_pt * h / 2.0,
        "c_a": float(p["c_a"]) + c_pa * h / 2.0,
    }


def _n_controller_states(td, ztorque):
    if ztorque is not None and td is None:
        raise ValueError("Z-Torque (ztorque) needs a top drive (td)")
    return 0 if td is None else (2 if ztorque is None else 4)


def make_rhs_pipe(p, N, c_a_pipe=0.0, td=None, ztorque=None, smooth=False):
    """f(t, s) -> ds/dt (an ndarray) for the distributed pipe of docs/model.md section 10.

    The BHA's equations of section 2 (exact contact, written again here) with the pipe
    spring to the last interior node, k_te (phi - phi_{N-1}) and k_ae (z - u_{N-1}), and
    the BHA node's J, m_a, c_t, c_a of `derived_pipe`; the N - 1 interior nodes vectorised.
    td = (j_td, k_p, k_i, t_max): section 9's top drive with the pipe torque
    T_p = k_te (phi_rt - phi_1) as its reaction; ztorque = (z, tau_hp, tau_lp): Z-Torque,
    measuring the same T_p. `smooth` selects the motor's softplus saturation (the contact
    stays exact).
    """
    N = _segments(N)
    n_ctl = _n_controller_states(td, ztorque)
    d = derived(p)
    q = derived_pipe(p, N, c_a_pipe)
    a0, aT, aF = _k_r_coeffs(p, d)

    sin, cos, atan, hypot = math.sin, math.cos, math.atan, math.hypot
    two_over_pi = 2.0 / math.pi
    eps, tau = float(p["eps"]), float(p["tau"])
    dmu, mu_d = float(p["mu_e"] - p["mu_d"]), float(p["mu_d"])
    k_c, s_o, n_b = float(p["k_c"]), float(p["s_o"]), float(p["n_b"])
    k_w = wall_stiffness(p)
    e_o, wob = float(p["e_o"]), float(p["wob"])
    c_h, omega, cut = d["c_h"], d["omega"], d["cut"]
    r_co, c_w = d["r_co"], d["c_w"]
    two_thirds_rw = 2.0 / 3.0 * d["r_w"]
    m_l = q["m_l"]
    inv_m, inv_ma, inv_J = 1.0 / m_l, 1.0 / q["m_a"], 1.0 / q["J"]
    m_eo = m_l * e_o
    c_tb, c_ab = q["c_t"], q["c_a"]
    k_te, k_ae = q["k_te"], q["k_ae"]
    inv_Je, inv_me = 1.0 / q["J_e"], 1.0 / q["m_e"]
    c_tn, c_an = q["c_t_node"], q["c_a_node"]

    M = N - 1
    i0 = 9 + n_ctl
    i_phi, i_phid, i_u, i_ud = i0, i0 + M, i0 + 2 * M, i0 + 3 * M
    n_state = i0 + 4 * M
    if td is not None:
        j_td, k_p, k_i, t_max = (float(v) for v in td)

    def f(v):
        return two_over_pi * atan(eps * v) * (dmu / (1.0 + tau * abs(v)) + mu_d)

    def rhs_(t, s):
        s = np.asarray(s, dtype=float)
        if s.shape != (n_state,):
            raise ValueError(f"state of shape {s.shape}, expected ({n_state},)")
        x, y, xd, yd, z, zd, phi, phid, phi_rt = s[:9].tolist()
        ds = np.empty(n_state)

        # the chain (interior nodes 1..N-1)
        if M:
            ph, phd = s[i_phi:i_phid], s[i_phid:i_u]
            u, ud = s[i_u:i_ud], s[i_ud:]
            phi_up, u_up = float(ph[-1]), float(u[-1])
            phi_top = float(ph[0])
            ph_ext = np.concatenate(((phi_rt,), ph, (phi,)))
            u_ext = np.concatenate(((0.0,), u, (z,)))
            ds[i_phi:i_phid] = phd
            ds[i_phid:i_u] = inv_Je * (k_te * (ph_ext[:-2] - 2.0 * ph + ph_ext[2:]) - c_tn * phd)
            ds[i_u:i_ud] = ud
            ds[i_ud:] = inv_me * (k_ae * (u_ext[:-2] - 2.0 * u + u_ext[2:]) - c_an * ud)
        else:
            phi_up, u_up, phi_top = phi_rt, 0.0, phi

        # the BHA: bit-rock contact
        sphi, cphi = sin(phi), cos(phi)
        p_b = z - s_o * sin(n_b * phi)
        if p_b > 0.0:
            F_ob = k_c * p_b
            T_ob = F_ob * (two_thirds_rw * f(phid) + cut)
        else:
            F_ob = T_ob = 0.0

        # wall contact
        r = hypot(x, y)
        V = hypot(xd, yd)
        if r > c_w:
            F_cr = k_w * (r - c_w)
            ux, uy = x / r, y / r
            F_ct = f((x * yd - y * xd) / r + r_co * phid) * F_cr
            sin_d = ux * sphi - uy * cphi
            cos_d = ux * cphi + uy * sphi
            T_wall = -F_cr * e_o * sin_d - F_ct * (r_co - e_o * cos_d)
        else:
            F_cr = F_ct = ux = uy = T_wall = 0.0

        # torsion (first: the lateral equations need phidd)
        phidd = inv_J * (-c_tb * phid - k_te * (phi - phi_up) - T_ob
                         + e_o * c_h * V * (yd * cphi - xd * sphi) + T_wall)
        # lateral
        k_r = a0 - aT * T_ob - aF * F_ob
        xdd = inv_m * (-k_r * x - c_h * V * xd - F_cr * ux + F_ct * uy
                       + m_eo * (phid * phid * cphi + phidd * sphi))
        ydd = inv_m * (-k_r * y - c_h * V * yd - F_cr * uy - F_ct * ux
                       + m_eo * (phid * phid * sphi - phidd * cphi))
        # axial
        zdd = inv_ma * (wob - F_ob - c_ab * zd - k_ae * (z - u_up))

        ds[:8] = (xd, yd, xdd, ydd, zd, zdd, phid, phidd)
        if td is None:
            ds[8] = omega
        else:
            om_td, e_i = s[9], s[10]
            T_p = k_te * (phi_rt - phi_top)
            target = omega if ztorque is None else omega - (s[11] - s[12]) / ztorque[0]
            T_m = float(motor_torque(k_p * (target - om_td) + k_i * e_i, t_max, smooth))
            ds[8] = om_td
            ds[9] = (T_m - T_p) / j_td
            ds[10] = target - om_td
            if ztorque is not None:
                ds[11] = (T_p - s[11]) / ztorque[2]
                ds[12] = (s[11] - s[12]) / ztorque[1]
        return ds

    return rhs_


def initial_state_pipe(p, N, start="steady", td=None, ztorque=None):
    """docs/model.md section 10's starts for N segments, in make_rhs_pipe's state order.

    steady/wall: the BHA as `initial_state` (phi = -T0/k_t, z_s = W_ob/(k_a + k_c) with the
    lumped k_a) but the axial amplitude A taken with the BHA node's m_a; the pipe twisted by
    the steady torque, phi_i = -i T0/k_te, every node turning at Omega, and stretched
    statically, u_i = i z_s/N (rates 0). rest: the BHA at section 5b's rest start, every
    node at rest, u_i = i z_s/N. With td/ztorque, section 9's controller states (steady:
    omega_td = Omega, e_I = T0/k_i, both filters at T0; rest: all 0).
    """
    N = _segments(N)
    n_ctl = _n_controller_states(td, ztorque)
    d = derived(p)
    q = derived_pipe(p, N)
    y = initial_state(p, start)
    z_s = float(p["wob"]) / (d["k_a"] + float(p["k_c"]))
    i = np.arange(1, N, dtype=float)
    if start == "rest":
        T0 = 0.0
        ctl = [0.0] * n_ctl
        ph, phd = np.zeros(N - 1), np.zeros(N - 1)
    else:
        T0 = -d["k_t"] * y[6]  # the steady pipe torque (phi_rt = 0)
        omega, n_b, s_o = d["omega"], float(p["n_b"]), float(p["s_o"])
        A = float(p["k_c"]) * s_o / (d["k_a"] + float(p["k_c"]) - q["m_a"] * (n_b * omega) ** 2)
        A = min(max(A, -10.0 * s_o), 10.0 * s_o)
        y[4] = z_s + A * math.sin(n_b * y[6])
        y[5] = A * n_b * omega * math.cos(n_b * y[6])
        ctl = [] if td is None else [omega, T0 / float(td[2])]
        if ztorque is not None:
            ctl += [T0, T0]
        ph, phd = -i * T0 / q["k_te"], np.full(N - 1, d["omega"])
    u = i * z_s / N
    return np.concatenate([y, ctl, ph, phd, u, np.zeros(N - 1)])


def chain_frequencies(p, N, kind="torsional"):
    """Natural frequencies (Hz, ascending) of the undamped linearised chain, top fixed
    (phi_0 = u_0 = 0), bit free (no rock, no bit torque, no lateral coupling): the
    generalised eigenproblem K v = w^2 M v of nodes 1..N, the BHA node N carrying
    J_col + J_e/2 (torsion) or m_bha + m_ad + m_e/2 (axial). docs/model.md section 10.
    """
    N = _segments(N)
    q = derived_pipe(p, N)
    if kind == "torsional":
        k, m, m_end = q["k_te"], q["J_e"], q["J"]
    elif kind == "axial":
        k, m, m_end = q["k_ae"], q["m_e"], q["m_a"]
    else:
        raise ValueError("kind must be 'torsional' or 'axial'")
    K = np.zeros((N, N))
    idx = np.arange(N)
    K[idx, idx] = 2.0 * k
    K[idx[:-1], idx[1:]] = K[idx[1:], idx[:-1]] = -k
    K[-1, -1] = k  # the free end: one spring only
    Mass = np.full(N, m)
    Mass[-1] = m_end
    w2 = eigh(K, np.diag(Mass), eigvals_only=True)
    return np.sqrt(np.clip(np.sort(w2), 0.0, None)) / (2.0 * math.pi)


def continuous_frequencies(p, n=3, kind="torsional"):
    """The first n natural frequencies (Hz) of the continuous pipe, fixed at the top, with
    the BHA a lumped inertia (J_col) or mass (m_bha + m_ad) at the free bottom: the roots of
    (kL) tan(kL) = pipe/BHA, f = c k/(2 pi), c = sqrt(G/rho) or sqrt(E/rho). docs/model.md
    section 10.
    """
    d, q = derived(p), derived_pipe(p, 1)
    rho, L = float(p["rho"]), float(p["l_dp"])
    if kind == "torsional":
        ratio = rho * q["J_p"] * L / q["J_col"]
        c = math.sqrt(float(p["G"]) / rho)
    elif kind == "axial":
        ratio = rho * q["A_p"] * L / (d["m_bha"] + d["m_ad"])
        c = math.sqrt(float(p["E"]) / rho)
    else:
        raise ValueError("kind must be 'torsional' or 'axial'")
    g = lambda x: x * math.sin(x) - ratio * math.cos(x)  # noqa: E731  (x tan x - ratio, times cos x)
    out = []
    for j in range(int(n)):
        a, b = j * math.pi, (j + 0.5) * math.pi
        out.append(brentq(g, a, b, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200))
    return np.array(out) * c / (2.0 * math.pi * L)


def pipe_energy(p, N, s):
    """Mechanical energy of the chain and the BHA's torsion and axial motion for a state s
    of make_rhs_pipe (or an array of states, (n_state, ...)): the nodes' and the BHA node's
    kinetic energy and every segment's spring energy, the table held at phi_rt (u_0 = 0).
    The lateral motion, the top drive's inertia and any rock contact are not counted, so it
    is conserved only without damping, contact or lateral motion. docs/model.md section 10.
    """
    N = _segments(N)
    q = derived_pipe(p, N)
    s = np.asarray(s, dtype=float)
    M = N - 1
    z, zd, phi, phid, phi_rt = s[4], s[5], s[6], s[7], s[8]
    if M:
        tail = s[s.shape[0] - 4 * M:]
        ph, phd, u, ud = tail[:M], tail[M:2 * M], tail[2 * M:3 * M], tail[3 * M:]
    else:
        ph = phd = u = ud = np.zeros((0,) + s.shape[1:])
    ph_all = np.concatenate([phi_rt[None], ph, phi[None]])
    u_all = np.concatenate([np.zeros_like(z)[None], u, z[None]])
    kinetic = 0.5 * (q["J_e"] * np.sum(phd**2, axis=0) + q["m_e"] * np.sum(ud**2, axis=0)
                     + q["J"] * phid**2 + q["m_a"] * zd**2)
    springs = 0.5 * (q["k_te"] * np.sum(np.diff(ph_all, axis=0) ** 2, axis=0)
                     + q["k_ae"] * np.sum(np.diff(u_all, axis=0) ** 2, axis=0))
    return kinetic + springs
