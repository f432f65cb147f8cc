"""The hand-written native kernel as it was before its model code was generated (jaxdrill
477206d: `kernel.cc` here, with the physics written by hand in C++), kept as the baseline of
`benchmarks/generated_kernel.py`: the generated kernel must run at least 0.9x its speed.
Not part of the package and not used by it; the same role as `numba_engine.py`, a
hand-written reference to measure against.

`hand_solve(fields, y0, settings, ...)` is the old `native_solve`: the old coefficient
columns (`columns`), the old FFI call (constant inputs, 9 states, exact or smooth contact
as C++ templates) and the same JAX classifier.
"""

from __future__ import annotations

import ctypes
import hashlib
import pathlib
import subprocess

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdrill.analysis.regime import point_record
from jaxdrill.model.contact import cutting
from jaxdrill.solve.results import RESULTS
from jaxdrill.sweeps.native import build
from jaxdrill.sweeps.native.engine import default_group, tableau

HERE = pathlib.Path(__file__).resolve().parent
NATIVE = pathlib.Path(build.__file__).resolve().parent  # vmath.h, shared by both kernels
COLUMNS = ("eps", "tau", "dmu", "mu_d", "k_c", "s_o", "n_b", "e_o", "c_a", "wob", "inv_ml", "inv_ma", "inv_j", "k_a",
           "k_t", "c_h", "c_t", "omega", "cut", "r_co", "c_w", "arm", "a0", "at", "af", "active")
_LOADED: dict = {}


def columns(field):
    """The old kernel's coefficient row of one built field (under `vmap`: one per lane)."""
    p, c = field.p, field.coeffs
    omega, wob = field.inputs.omega, field.inputs.wob
    _, _, cut = cutting(p, omega, wob)
    L, pi = p.l_bha, jnp.pi
    EI = p.E * c.I
    if p.lateral_stiffness == "paper":
        a0, aT = EI * pi**4 / (2 * L**2), pi**3 / (2 * L**3)
    else:
        a0, aT = EI * pi**4 / (2 * L**3), pi**3 / (2 * L**2)
    cols = {"eps": p.eps, "tau": p.tau, "dmu": p.mu_e - p.mu_d, "mu_d": p.mu_d, "k_c": p.k_c, "s_o": p.s_o,
            "n_b": p.n_b, "e_o": p.e_o, "c_a": p.c_a, "wob": wob, "inv_ml": 1.0 / c.m_l, "inv_ma": 1.0 / c.m_a,
            "inv_j": 1.0 / c.J, "k_a": c.k_a, "k_t": c.k_t, "c_h": c.c_h, "c_t": c.c_t, "omega": omega, "cut": cut,
            "r_co": c.r_co, "c_w": c.c_w, "arm": (2.0 / 3.0) * c.r_w, "a0": a0, "at": aT, "af": pi**2 / (2 * L),
            "active": field.active.astype(jnp.float64)}
    return jnp.stack([jnp.asarray(cols[k], jnp.float64) for k in COLUMNS])


def load(lanes: int) -> None:
    """Compile (once, into the cache directory) and register the old kernel for `lanes`."""
    if lanes in _LOADED:
        return
    cxx = build.compiler()
    src = (HERE / "kernel.cc").read_bytes() + (NATIVE / "vmath.h").read_bytes()
    key = hashlib.sha256(src + " ".join(build.FLAGS).encode() + str(lanes).encode()).hexdigest()[:16]
    out = build.cache_dir() / f"jaxdrill_hand_reference_{key}.so"
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        cmd = [cxx, *build.FLAGS, f"-DJD_LANES={lanes}", "-I", str(NATIVE), "-I", jax.ffi.include_dir(),
               str(HERE / "kernel.cc"), "-o", str(out), *build.LIBS]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
    lib = ctypes.CDLL(str(out))
    for contact, sym in (("exact", "JaxdrillTsit5Exact"), ("smooth", "JaxdrillTsit5Smooth")):
        jax.ffi.register_ffi_target(f"jaxdrill_hand_{contact}_w{lanes}", jax.ffi.pycapsule(getattr(lib, sym)),
                                    platform="cpu")
    _LOADED[lanes] = lib


def hand_solve(fields_all, y0_all, settings, *, t1, t_transient, n_save, stick_tol, n_peaks, max_steps, lanes):
    """The old `native_solve` (records and lane-steps executed) with the hand-written kernel."""
    load(lanes)
    n = y0_all.shape[0]
    ts = jnp.linspace(t_transient, t1, n_save)
    cols = jax.vmap(columns)(fields_all)
    g = default_group(n_save, n)
    n_groups = -(-n // g)
    g = -(-n // n_groups)
    pad = n_groups * g - n
    if pad:
        cols = jnp.concatenate([cols, jnp.broadcast_to(cols[-1:], (pad, cols.shape[1])).at[:, -1].set(0.0)])
        y0_all = jnp.concatenate([y0_all, jnp.broadcast_to(y0_all[-1:], (pad, 9))])
        fields_all = jax.tree_util.tree_map(
            lambda a: jnp.concatenate([a, jnp.broadcast_to(a[-1:], (pad,) + a.shape[1:])]), fields_all)
    scalars = jnp.stack([jnp.asarray(v, jnp.float64) for v in (settings.rtol, settings.atol, settings.delta, t1)])
    out_types = (jax.ShapeDtypeStruct((g, n_save, 9), jnp.float64), jax.ShapeDtypeStruct((g, 9), jnp.float64),
                 jax.ShapeDtypeStruct((g,), jnp.int32), jax.ShapeDtypeStruct((g,), jnp.int32),
                 jax.ShapeDtypeStruct((1,), jnp.int64))
    call = jax.ffi.ffi_call(f"jaxdrill_hand_{settings.contact}_w{lanes}", out_types, vmap_method="sequential")

    def one_group(args):
        fld, cl, yy = args
        ys, y_final, code, nst, executed = call(cl, yy, ts, scalars, jnp.asarray(tableau()),
                                                max_steps=np.int64(max_steps))
        code = jnp.where(jnp.all(jnp.isfinite(ys), axis=(1, 2)) | (code != RESULTS.SUCCESS), code,
                         RESULTS.NONFINITE)
        code = jnp.where(fld.active, code, RESULTS.INVALID_PARAMS)
        rec = jax.vmap(lambda f, w, k, s: point_record(f, ts, w, k, s, t_transient, stick_tol, n_peaks))(
            fld, ys, code, nst)
        return eqx.tree_at(lambda r: r.y_final, rec, y_final), executed[0]

    split = jax.tree_util.tree_map(lambda a: a.reshape((n_groups, g) + a.shape[1:]), (fields_all, cols, y0_all))
    rec, executed = jax.lax.map(one_group, split)
    rec = jax.tree_util.tree_map(lambda a: a.reshape((n_groups * g,) + a.shape[2:])[:n], rec)
    return rec, jnp.sum(executed)
