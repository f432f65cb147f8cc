"""The native sweep engine (`sweep(..., engine="native")`): the compiled CPU kernel of
`kernel.cc`, called through `jax.ffi.ffi_call`, integrates a group of points; the one JAX
classifier (`analysis.regime.point_record`) then turns each saved window into its record,
exactly as for the other engines.

The kernel's model is generated from the JAX vector field (`models.py`, `codegen.py`): the
field of one lane (`DrillStringField`, the same object the refill engine integrates) is
traced to a jaxpr and written out as C++, so a change of the field reaches the native
engine at its next build, with no C++ edit. The input columns of a lane are the field's
flattened leaves (`models.field_columns`), in `jax.tree_util` order.

Data flow of one chunk on one device: `build_field` under `vmap` (sanitised parameters,
derived coefficients) -> `field_columns`, the (N, K) float64 table of leaves -> groups of
`group` points under `lax.map`, each group: one FFI call (windows (G, n_save, n_state),
final states, result codes, step counts, lane-steps executed) then `point_record` under
`vmap`. Memory holds one group's windows, not the chunk's.

Solver (docs/model.md section 7 for the settings): diffrax's Tsit5, its tableau read here
from `diffrax.Tsit5.tableau` and passed to the kernel, its RMS error norm, its PID
controller's safety, factor limits and exponent read from `diffrax.PIDController`, its
initial step and its rule for landing on t1, and Tsit5's dense output at the save times.
Step sequences follow diffrax's; results agree with `simulate` to solver tolerance (the
transcendentals are vmath.h's and libmvec's, not XLA's).
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ...model.vector_field import DrillStringField
from ...solve.results import RESULTS
from ...solve.settings import SolveSettings
from ..config import ChunkConfig
from . import build, codegen
from .models import default_model, field_columns, lane_model

__all__ = ["NativeLanesUnsupported", "NativeUnavailable", "check_native", "default_group", "native_rhs",
           "native_solve", "solver_scalars", "tableau", "vmath"]

_GROUP_BYTES = 256 * 2**20  # windows of one group (G · n_save · n_state · 8 bytes) kept below this
def solver_scalars(settings: SolveSettings, t1):
    """(rtol, atol, t1, safety, factormin, factormax, exponent) of the kernel, the controller
    constants read from `settings.controller()` (diffrax's PIDController) and Tsit5's error
    order."""
    c = settings.controller()
    order = diffrax.Tsit5().error_order(diffrax.ODETerm(lambda t, y, args: y))
    vals = (settings.rtol, settings.atol, t1, c.safety, c.factormin, c.factormax, c.icoeff / order)
    return jnp.stack([jnp.asarray(v, jnp.float64) for v in vals])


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


class NativeLanesUnsupported(ValueError):
    """`engine="native"` has no kernel for the lane count asked for (`lanes`: not 4, 8, 16
    or 32, or not a multiple of this CPU's vector width)."""


def check_native(settings: SolveSettings, platform: str, lanes: int | None = None) -> None:
    """Raise `ValueError` naming why `engine="native"` cannot run `settings` on `platform`
    with `lanes` (None: one native vector): `NativeUnavailable` where the kernel cannot be
    built or loaded here, `NativeLanesUnsupported` where it has no kernel for `lanes`; a
    plain `ValueError` where the rest of the request rules it out."""
    if platform != "cpu":
        raise ValueError(f"engine='native' runs on the CPU only; the devices are {platform!r} (use engine='refill').")
    if type(settings.solver) is not diffrax.Tsit5:
        raise ValueError(f"engine='native' implements Tsit5 only; got solver {type(settings.solver).__name__} "
                         "(use engine='refill').")
    c = settings.controller()
    if c.pcoeff != 0 or c.dcoeff != 0:
        raise ValueError("engine='native' implements the I-controller (pcoeff = dcoeff = 0) only.")
    try:
        ok, why = build.available(lanes)  # may build it (once)
    except codegen.UnsupportedPrimitive:
        raise
    except ValueError as e:  # `build.kernel_lanes`: a lane count it has no kernel for
        raise NativeLanesUnsupported(str(e)) from None
    if not ok:
        raise NativeUnavailable(f"engine='native' is not available here: {why}")


def default_group(n_save: int, n_points: int, n_state: int = 9) -> int:
    """Points per kernel call: the windows of a group stay below 256 MiB, at most 512
    points, at least 16, never more than the points there are."""
    g = max(16, min(512, _GROUP_BYTES // (n_save * n_state * 8)))
    return int(max(1, min(g, n_points)))


def _kernel_call(cols, y0, ts, scalars, model: codegen.Generated, max_steps: int, lanes: int):
    g, n_save, ns = cols.shape[0], ts.shape[0], model.n_state
    out_types = (jax.ShapeDtypeStruct((g, n_save, ns), jnp.float64), jax.ShapeDtypeStruct((g, ns), jnp.float64),
                 jax.ShapeDtypeStruct((g,), jnp.int32), jax.ShapeDtypeStruct((g,), jnp.int32),
                 jax.ShapeDtypeStruct((1,), jnp.int64))
    fn = jax.ffi.ffi_call(build.target_name("jaxdrill_tsit5", lanes, model), out_types, vmap_method="sequential")
    return fn(cols, y0, ts, scalars, jnp.asarray(tableau()), max_steps=np.int64(max_steps))


def native_solve(fields_all: DrillStringField, y0_all, settings: SolveSettings, cfg: ChunkConfig):
    """Solve and classify every point of the batched `fields_all` (leaves with leading axis
    N, from `build_field` under `vmap`) from `y0_all` (N, n_state) to `cfg.t1` (s), saving
    the window `cfg.ts`, within `settings.steps_for(cfg.t1)` steps, with the kernel of
    `cfg.lanes` SIMD lanes (4, 8, 16, 32; None: one native vector, `build.kernel_lanes`)
    for the model generated from `fields_all` (built at first use).

    Returns `(records, executed)`: the per-point `Regime` records (leading axis N) and the
    lane-steps the kernel executed (int64). Traceable (jit, shard_map); `settings.rtol`,
    `atol` and `delta` are traced (no retrace on new values)."""
    lanes = build.kernel_lanes(cfg.lanes)
    n, ns = y0_all.shape
    model = lane_model(fields_all, ns)
    build.load(lanes, model)
    ts, max_steps = cfg.ts, settings.steps_for(cfg.t1)
    cols = field_columns(fields_all)
    n_groups = -(-n // default_group(cfg.n_save, n, ns))
    g = -(-n // n_groups)  # balanced groups: at most n_groups - 1 padding rows
    pad = n_groups * g - n
    if pad:  # padding rows are inactive (where the model has an `active` flag): the kernel writes them at once
        pad_rows = jnp.broadcast_to(cols[-1:], (pad, cols.shape[1]))
        if model.active >= 0:
            pad_rows = pad_rows.at[:, model.active].set(0.0)
        cols = jnp.concatenate([cols, pad_rows])
        y0_all = jnp.concatenate([y0_all, jnp.broadcast_to(y0_all[-1:], (pad, ns))])
        fields_all = jax.tree_util.tree_map(
            lambda a: jnp.concatenate([a, jnp.broadcast_to(a[-1:], (pad,) + a.shape[1:])]), fields_all)
    scalars = solver_scalars(settings, cfg.t1)

    def one_group(args):
        fld, cl, yy = args
        ys, y_final, code, nst, executed = _kernel_call(cl, yy, ts, scalars, model, max_steps, lanes)
        # As the refill engine: a success whose window is not finite is NONFINITE, an
        # invalid lane INVALID_PARAMS (the kernel says so too), then the one classifier.
        code = jnp.where(jnp.all(jnp.isfinite(ys), axis=(1, 2)) | (code != RESULTS.SUCCESS), code,
                         RESULTS.NONFINITE)
        code = jnp.where(fld.active, code, RESULTS.INVALID_PARAMS)
        rec = jax.vmap(cfg.record)(fld, ys, code, nst)
        rec = eqx.tree_at(lambda r: r.y_final, rec, y_final)  # the integrator's, not the last save
        return rec, executed[0]

    split = jax.tree_util.tree_map(lambda a: a.reshape((n_groups, g) + a.shape[1:]), (fields_all, cols, y0_all))
    rec, executed = jax.lax.map(one_group, split)
    rec = jax.tree_util.tree_map(lambda a: a.reshape((n_groups * g,) + a.shape[2:])[:n], rec)
    return rec, jnp.sum(executed)


def native_rhs(fields, t, y, lanes: int | None = None):
    """The generated right-hand side of the batched `fields` at times `t` (N,) and states
    `y` (N, n_state), through the kernel's FFI entry point (for the pointwise test against
    the JAX field)."""
    lanes = build.kernel_lanes(lanes)
    y = jnp.asarray(y, jnp.float64)
    model = lane_model(fields, y.shape[1])
    build.load(lanes, model)
    out = jax.ShapeDtypeStruct(y.shape, jnp.float64)
    fn = jax.ffi.ffi_call(build.target_name("jaxdrill_rhs", lanes, model), out)
    return fn(field_columns(fields), y, jnp.asarray(t, jnp.float64))


def vmath(x, lanes: int | None = None):
    """The kernel's transcendentals at the float64 array `x` (flattened): a dict of
    sin, cos, atan, exp, log1p, sqrt (those the kernel uses) and exp_own, log1p_own (vmath.h's
    own, used where there is no libmvec), for the accuracy tests."""
    lanes = build.kernel_lanes(lanes)
    build.load(lanes)
    x = jnp.asarray(x, jnp.float64).ravel()
    out_type = jax.ShapeDtypeStruct((8, x.shape[0]), jnp.float64)
    out = jax.ffi.ffi_call(build.target_name("jaxdrill_vmath", lanes, default_model()), out_type)(x)
    return dict(zip(("sin", "cos", "atan", "exp", "log1p", "sqrt", "exp_own", "log1p_own"), np.asarray(out)))
