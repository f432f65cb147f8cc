"""The native sweep engine (`sweep(..., engine="native")`): the compiled CPU kernel of
`kernel.cc`, called through `jax.ffi.ffi_call`, integrates a group of points; the one JAX
classifier (`analysis.regime.point_record`) then turns each saved window into its record,
exactly as for the other engines.

Data flow of one chunk on one device: `build_field` under `vmap` (sanitised parameters,
derived coefficients) -> `field_columns`, the (N, K) float64 coefficient table below ->
groups of `group` points under `lax.map`, each group: one FFI call (windows (G, n_save, 9),
final states, result codes, step counts, lane-steps executed) then `point_record` under
`vmap`. Memory holds one group's windows, not the chunk's.

Solver (docs/model.md section 2 with exact or smooth contact, section 7 for the settings):
diffrax's Tsit5, its tableau read here from `diffrax.Tsit5.tableau` and passed to the
kernel, its RMS error norm, its PID defaults as an I-controller, its initial step and its
rule for landing on t1, and Tsit5's dense output at the save times, as
`benchmarks/numba_engine.py`. Step sequences follow diffrax's; results agree with
`simulate` to solver tolerance (the transcendentals are libmvec's, not XLA's).
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ...analysis.regime import point_record
from ...model.contact import cutting
from ...model.vector_field import DrillStringField
from ...solve.results import RESULTS
from ...solve.settings import SolveSettings
from . import build

__all__ = ["COLUMNS", "NativeUnavailable", "check_native", "default_group", "field_columns", "native_solve", "tableau",
           "vmath"]

# The kernel's per-point coefficient columns, in order (kernel.cc's `enum Col` must match;
# tests/test_native_engine.py checks it). SI units; eq. numbers of the paper.
COLUMNS = (
    "eps",       # ε of eq. 7/12, s/rad (bit) or s/m (wall)
    "tau",       # τ of eq. 7/12, same units
    "dmu",       # μ_e − μ_d
    "mu_d",      # μ_d
    "k_c",       # N/m, contact stiffness (eq. 5, 10)
    "s_o",       # m, rock undulation amplitude (eq. 5)
    "n_b",       # number of bit blades (eq. 5)
    "e_o",       # m, eccentricity
    "c_a",       # N s/m, axial damping (eq. 3)
    "wob",       # N, weight on bit (constant)
    "inv_ml",    # 1/kg, inverse lateral mass (eq. 15)
    "inv_ma",    # 1/kg, inverse axial mass (eq. 14)
    "inv_j",     # 1/(kg m²), inverse torsional inertia (eq. 16)
    "k_a",       # N/m (eq. 17)
    "k_t",       # N m/rad (eq. 18)
    "c_h",       # kg/m, drag (eq. 21)
    "c_t",       # N m s, torsional damping (eq. 22)
    "omega",     # rad/s, table speed (constant)
    "cut",       # m, cutting arm ζ sqrt(D_w δ_c/2) at Ω, W_ob (eq. 6, 8, 9)
    "r_co",      # m, collar radius
    "c_w",       # m, radial clearance
    "arm",       # m, friction lever ⅔ r_w (eq. 6)
    "a0",        # N/m, eq. 19: k_r = a0 − at T_ob − af F_ob ("paper" or "consistent" form)
    "at",        # 1/m² ("paper": π³/(2L³); "consistent": π³/(2L²))
    "af",        # 1/m (π²/(2L))
    "active",    # 1.0, or 0.0 for a lane with invalid parameters (not integrated)
)
_GROUP_BYTES = 256 * 2**20  # windows of one group (G · n_save · 9 · 8 bytes) kept below this
_TARGET = {"exact": "jaxdrill_tsit5_exact", "smooth": "jaxdrill_tsit5_smooth"}


def field_columns(field: DrillStringField):
    """The kernel's coefficient row (len(COLUMNS),) of one built field (under `vmap`: one
    row per lane). Traceable; the inputs must be constant (a sweep's)."""
    p, c = field.p, field.coeffs
    omega, wob = field.inputs.omega, field.inputs.wob
    _, _, cut = cutting(p, omega, wob)
    L, pi = p.l_bha, jnp.pi
    EI = p.E * c.I
    if p.lateral_stiffness == "paper":
        a0, aT = EI * pi**4 / (2 * L**2), pi**3 / (2 * L**3)
    else:
        a0, aT = EI * pi**4 / (2 * L**3), pi**3 / (2 * L**2)
    aF = pi**2 / (2 * L)
    active = jnp.asarray(True) if field.active is None else field.active
    cols = {"eps": p.eps, "tau": p.tau, "dmu": p.mu_e - p.mu_d, "mu_d": p.mu_d, "k_c": p.k_c, "s_o": p.s_o,
            "n_b": p.n_b, "e_o": p.e_o, "c_a": p.c_a, "wob": wob, "inv_ml": 1.0 / c.m_l, "inv_ma": 1.0 / c.m_a,
            "inv_j": 1.0 / c.J, "k_a": c.k_a, "k_t": c.k_t, "c_h": c.c_h, "c_t": c.c_t, "omega": omega, "cut": cut,
            "r_co": c.r_co, "c_w": c.c_w, "arm": (2.0 / 3.0) * c.r_w, "a0": a0, "at": aT, "af": aF,
            "active": active.astype(jnp.float64)}
    return jnp.stack([jnp.asarray(cols[k], jnp.float64) for k in COLUMNS])


def tableau() -> np.ndarray:
    """diffrax's Tsit5 tableau as the kernel reads it (56 float64): a (6×6, row s−1 = stage
    s, zero-padded), b_sol (7), b_error (7), c (6)."""
    tab = diffrax.Tsit5.tableau
    if not (tab.fsal and tab.ssal and len(tab.b_sol) == 7 and len(tab.a_lower) == 6):
        raise RuntimeError("diffrax's Tsit5 tableau is no longer 7-stage fsal/ssal; the native kernel needs it so.")
    a = np.zeros((6, 6))
    for i, row in enumerate(tab.a_lower):
        a[i, : len(row)] = np.asarray(row, dtype=np.float64)
    return np.concatenate([a.ravel(), np.asarray(tab.b_sol, np.float64), np.asarray(tab.b_error, np.float64),
                           np.asarray(tab.c, np.float64)])


class NativeUnavailable(ValueError):
    """`engine="native"` cannot run here because of the environment (no compiler, not Linux,
    a failed build), not because of what the sweep asks for."""


def check_native(settings: SolveSettings, platform: str, lanes: int | None = None) -> None:
    """Raise `ValueError` naming why `engine="native"` cannot run `settings` on `platform`
    with `lanes` (None: one native vector): `NativeUnavailable` where the kernel cannot be
    built or loaded here; a plain `ValueError` where the request itself rules it out."""
    if platform != "cpu":
        raise ValueError(f"engine='native' runs on the CPU only; the devices are {platform!r} (use engine='refill').")
    if type(settings.solver) is not diffrax.Tsit5:
        raise ValueError(f"engine='native' implements Tsit5 only; got solver {type(settings.solver).__name__} "
                         "(use engine='refill').")
    c = settings.controller()
    if c.pcoeff != 0 or c.dcoeff != 0:
        raise ValueError("engine='native' implements the I-controller (pcoeff = dcoeff = 0) only.")
    ok, why = build.available(lanes)  # may build it (once); ValueError for a lane count it has no kernel for
    if not ok:
        raise NativeUnavailable(f"engine='native' is not available here: {why}")


def default_group(n_save: int, n_points: int) -> int:
    """Points per kernel call: the windows of a group stay below 256 MiB, at most 512
    points, at least 16, never more than the points there are."""
    g = max(16, min(512, _GROUP_BYTES // (n_save * 9 * 8)))
    return int(max(1, min(g, n_points)))


def _kernel_call(cols, y0, ts, scalars, contact: str, max_steps: int, lanes: int):
    g, n_save = cols.shape[0], ts.shape[0]
    out_types = (jax.ShapeDtypeStruct((g, n_save, 9), jnp.float64), jax.ShapeDtypeStruct((g, 9), jnp.float64),
                 jax.ShapeDtypeStruct((g,), jnp.int32), jax.ShapeDtypeStruct((g,), jnp.int32),
                 jax.ShapeDtypeStruct((1,), jnp.int64))
    fn = jax.ffi.ffi_call(build.target_name(_TARGET[contact], lanes), out_types, vmap_method="sequential")
    return fn(cols, y0, ts, scalars, jnp.asarray(tableau()), max_steps=np.int64(max_steps))


def native_solve(fields_all: DrillStringField, y0_all, settings: SolveSettings, *, t1: float, t_transient: float,
                 n_save: int, stick_tol: float, n_peaks: int, max_steps: int, group: int | None = None,
                 lanes: int | None = None):
    """Solve and classify every point of the batched `fields_all` (leaves with leading axis
    N, from `build_field` under `vmap`) from `y0_all` (N, 9) to `t1` (s), saving the window
    `linspace(t_transient, t1, n_save)`, with the kernel of `lanes` SIMD lanes (4, 8, 16,
    32; None: one native vector, `build.kernel_lanes`).

    Returns `(records, executed)`: the per-point `Regime` records (leading axis N) and the
    lane-steps the kernel executed (int64). Traceable (jit, shard_map); `settings.rtol`,
    `atol` and `delta` are traced (no retrace on new values)."""
    lanes = build.kernel_lanes(lanes)
    build.load(lanes)
    n = y0_all.shape[0]
    ts = jnp.linspace(t_transient, t1, n_save)
    cols = jax.vmap(field_columns)(fields_all)
    g = default_group(n_save, n) if group is None else int(min(group, n))
    n_groups = -(-n // g)
    g = -(-n // n_groups)  # balanced groups: at most n_groups - 1 padding rows
    pad = n_groups * g - n
    if pad:  # padding rows are inactive: the kernel writes them at once
        cols = jnp.concatenate([cols, jnp.broadcast_to(cols[-1:], (pad, cols.shape[1])).at[:, -1].set(0.0)])
        y0_all = jnp.concatenate([y0_all, jnp.broadcast_to(y0_all[-1:], (pad, 9))])
        fields_all = jax.tree_util.tree_map(
            lambda a: jnp.concatenate([a, jnp.broadcast_to(a[-1:], (pad,) + a.shape[1:])]), fields_all)
    scalars = jnp.stack([jnp.asarray(v, jnp.float64) for v in (settings.rtol, settings.atol, settings.delta, t1)])

    def one_group(args):
        fld, cl, yy = args
        ys, y_final, code, nst, executed = _kernel_call(cl, yy, ts, scalars, settings.contact, max_steps, lanes)
        # As the refill engine: a success whose window is not finite is NONFINITE, an
        # invalid lane INVALID_PARAMS (the kernel says so too), then the one classifier.
        code = jnp.where(jnp.all(jnp.isfinite(ys), axis=(1, 2)) | (code != RESULTS.SUCCESS), code,
                         RESULTS.NONFINITE)
        code = jnp.where(fld.active, code, RESULTS.INVALID_PARAMS)
        rec = jax.vmap(lambda f, w, k, s: point_record(f, ts, w, k, s, t_transient, stick_tol, n_peaks))(
            fld, ys, code, nst)
        rec = eqx.tree_at(lambda r: r.y_final, rec, y_final)  # the integrator's, not the last save
        return rec, executed[0]

    split = jax.tree_util.tree_map(lambda a: a.reshape((n_groups, g) + a.shape[1:]), (fields_all, cols, y0_all))
    rec, executed = jax.lax.map(one_group, split)
    rec = jax.tree_util.tree_map(lambda a: a.reshape((n_groups * g,) + a.shape[2:])[:n], rec)
    return rec, jnp.sum(executed)


def vmath(x, lanes: int | None = None):
    """The kernel's transcendentals at the float64 array `x` (flattened): a dict of
    sin, cos, atan, exp, log1p, sqrt (for the accuracy tests)."""
    lanes = build.kernel_lanes(lanes)
    build.load(lanes)
    x = jnp.asarray(x, jnp.float64).ravel()
    out_type = jax.ShapeDtypeStruct((6, x.shape[0]), jnp.float64)
    out = jax.ffi.ffi_call(build.target_name("jaxdrill_vmath", lanes), out_type)(x)
    return dict(zip(("sin", "cos", "atan", "exp", "log1p", "sqrt"), np.asarray(out)))
