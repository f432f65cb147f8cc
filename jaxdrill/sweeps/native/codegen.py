"""C++ for the native kernel, generated from the JAX model: the vector field of one lane is
traced to a jaxpr and written out as straight-line code over the kernel's SIMD lane type
(`vmath.h`'s `vd`, `vl`), so the model exists once, in JAX.

`generate(fn, leaves, n_state)` traces `fn(leaves, t, y) -> dy/dt` (`leaves`: the flat
per-lane inputs, a list of arrays; `t` a scalar; `y` of shape (n_state,)) and returns a
`Generated` with the C++ source of two functions the kernel calls:

- `jd_pre(const vd* c, vd* k)`: the lane constants, every value of the field that depends
  on the inputs `c` only (derived coefficients, the cutting arm at a constant speed and
  weight, ...): computed once when a lane takes a point, not at every evaluation (the
  hand-written kernel's precomputed columns, found here by the dependency analysis);
- `jd_rhs(vd t, const vd* y, const vd* c, const vd* k, vd* out)`: dy/dt.

Every array value is scalarised (a list of C++ names, one per element, row-major); nested
`jit`, `custom_jvp_call` and `custom_vjp_call` are inlined. The primitives in `PRIMITIVES`
are supported and any other is refused by name (`UnsupportedPrimitive`), never guessed.
Integers are carried as doubles (exact below 2^53); integer division, remainders and
float-to-integer conversion are refused. Transcendentals are vmath.h's (sin, cos, atan:
own; exp, log1p: libmvec or own), so results equal XLA's to rounding, not bit for bit.
This module emits the statements (common subexpressions once, exact contact forces marked
for zero guards); `layout.py` writes them out (lane constants, reciprocals, guards).
`dense_output()` generates Tsit5's dense-output weights from diffrax's interpolation.
"""

from __future__ import annotations

import dataclasses
import hashlib
from typing import Callable, Sequence

import jax
import jax.extend.core as jax_core
import jax.numpy as jnp
import numpy as np

from . import layout

__all__ = ["Generated", "PRIMITIVES", "UnsupportedPrimitive", "generate"]


class UnsupportedPrimitive(ValueError):
    """The traced model uses a primitive the native code generator does not translate (the
    message names it and says what to do instead)."""

    def __init__(self, message: str):
        hint = "use engine='refill' for this model"
        super().__init__(message if hint in message else f"{message.rstrip('.')}; {hint}.")


@dataclasses.dataclass(frozen=True)
class Generated:
    """The generated model code: `source` (C++, the two functions above and the constants
    `JD_N_STATE`, `JD_N_IN`, `JD_N_PRE`, `JD_ACTIVE`), `n_state`, `n_in` (input columns:
    the leaves' elements), `n_pre` (lane constants), `active` (the column of the lane's
    `active` flag, -1: none), `key` (a hash of `source`), `primitives` (the
    primitives the model uses, with their counts)."""

    source: str
    n_state: int
    n_in: int
    n_pre: int
    active: int
    key: str
    primitives: dict


_UNARY = {"neg": "(-{0})", "sqrt": "vsqrt({0})", "rsqrt": "(1.0 / vsqrt({0}))", "abs": "vabs({0})",
          "sin": "vsin_own({0})", "cos": "vcos_own({0})", "atan": "vatan_own({0})", "exp": "vexp({0})",
          "log1p": "vlog1p({0})", "square": "({0} * {0})", "copy": "{0}", "copy_p": "{0}"}
_BINARY = {"add": "({0} + {1})", "sub": "({0} - {1})", "mul": "({0} * {1})", "div": "({0} / {1})",
           "max": "vmax({0}, {1})", "min": "vmin({0}, {1})"}
_COMPARE = {"gt": ">", "ge": ">=", "lt": "<", "le": "<=", "eq": "==", "ne": "!="}
_LOGIC = {"and": "&", "or": "|"}
_SHAPE = ("broadcast_in_dim", "squeeze", "reshape", "slice", "concatenate", "stack", "expand_dims",
          "convert_element_type", "select_n", "integer_pow", "clamp", "reduce_sum", "reduce_max", "reduce_min",
          "not", "iota", "cumsum", "dot_general")
_CALLS = ("jit", "pjit", "custom_jvp_call", "custom_vjp_call", "custom_vjp_call_jaxpr", "closed_call")
# Indexing with indices known when generating (x.at[i].add(v), x.at[i].set(v), x[idx]):
_INDEXED = ("scatter", "scatter-add", "gather", "dynamic_slice", "dynamic_update_slice")
PRIMITIVES = tuple(sorted({*_UNARY, *_BINARY, *_COMPARE, *_LOGIC, *_SHAPE, *_CALLS, *_INDEXED}))


def _literal(x) -> str:
    v = float(x)
    if np.isnan(v):
        return "bc(std::numeric_limits<double>::quiet_NaN())"
    if np.isinf(v):
        return f"bc({'-' if v < 0 else ''}std::numeric_limits<double>::infinity())"
    return f"bc({v!r})"


class _Writer:
    """Emits `const vd tN = ...;` lines; tracks which names are lane constants."""

    def __init__(self):
        self.lines: list[tuple[bool, str]] = []  # (lane constant, C++ statement)
        self.const: set[str] = set()  # names that depend on the inputs c only
        self.boolean: set[str] = set()
        self.count = 0
        self.memo: dict[tuple, str] = {}  # (expression, boolean) -> name: common subexpressions once
        self.zeroable: set[str] = set()  # exact positive parts max(x, 0) and their products: often 0
        self.guards: dict[str, tuple[str, str]] = {}  # product -> (its zeroable factor, the other)

    def new(self, expr: str, args: Sequence[str], boolean: bool = False) -> str:
        if (expr, boolean) in self.memo:
            return self.memo[(expr, boolean)]
        name = f"t{self.count}"
        self.count += 1
        is_const = all(a in self.const for a in args)
        self.lines.append((is_const, f"const {'vl' if boolean else 'vd'} {name} = {expr};"))
        if is_const:
            self.const.add(name)
        if boolean:
            self.boolean.add(name)
        self.memo[(expr, boolean)] = name
        return name

    def is_zero(self, name: str) -> bool:
        return self.memo.get(("bc(0.0)", False)) == name

    def lit(self, value, boolean: bool = False) -> str:
        if boolean:
            return self.new("vl{} - 1" if bool(value) else "vl{}", (), boolean=True)
        return self.new(_literal(value), ())


def _as_bool(w: _Writer, name: str) -> str:
    return name if name in w.boolean else w.new(f"({name} != 0.0)", (name,), boolean=True)


def _as_float(w: _Writer, name: str) -> str:
    return w.new(f"sel({name}, bc(1.0), bc(0.0))", (name,)) if name in w.boolean else name


class _Known:
    """A value known when the code is generated (literals, constants and what is computed
    from them alone): folded by evaluating the primitive, written as literals where read."""

    def __init__(self, value):
        self.value = np.asarray(value)
        self.names = None


def _literals(w: _Writer, val: np.ndarray) -> np.ndarray:
    is_bool = val.dtype == np.bool_
    if val.ndim:
        return np.vectorize(lambda v: w.lit(v, is_bool), otypes=[object])(val)
    return np.asarray(w.lit(val.item(), is_bool), dtype=object)


def _read(w: _Writer, env: dict, atom) -> np.ndarray:
    """The element names of a jaxpr atom (a variable or a literal)."""
    if isinstance(atom, jax_core.Literal):
        return _literals(w, np.asarray(atom.val))
    got = env[atom]
    if isinstance(got, _Known):
        if got.names is None:
            got.names = _literals(w, got.value)
        return got.names
    return got


def _value(env: dict, atom):
    """The value of `atom` if it is known when generating, else None."""
    if isinstance(atom, jax_core.Literal):
        return np.asarray(atom.val)
    got = env.get(atom)
    return got.value if isinstance(got, _Known) else None


def _fold(eqn, vals):
    """The outputs of `eqn` evaluated on known inputs (XLA's own arithmetic), or None."""
    try:
        with jax.ensure_compile_time_eval():  # concrete values, also while a sweep is being traced
            out = eqn.primitive.bind(*vals, **eqn.params)
        out = [np.asarray(o) for o in (out if eqn.primitive.multiple_results else [out])]
    except Exception:  # noqa: BLE001 - a primitive that cannot be evaluated here is emitted instead
        return None
    return [_Known(o) for o in out]


def _elementwise(w, names, fmt, boolean=False, to_bool=False):
    parts = np.broadcast_arrays(*names)
    out = np.empty(parts[0].shape, dtype=object)
    for idx in np.ndindex(out.shape):
        args = [p[idx] for p in parts]
        args = [_as_bool(w, a) for a in args] if to_bool else [_as_float(w, a) for a in args]
        out[idx] = w.new(fmt.format(*args), args, boolean=boolean)
    return out


def _integer_pow(w, x, y):
    def one(a):
        if y == 0:
            return w.lit(1.0)
        acc = a
        for _ in range(abs(y) - 1):
            acc = w.new(f"({acc} * {a})", (acc, a))
        return acc if y > 0 else w.new(f"(1.0 / {acc})", (acc,))
    return np.vectorize(one, otypes=[object])(x)


def _convert(w, x, aval_in, new_dtype):
    new = np.dtype(new_dtype)
    old = np.dtype(aval_in.dtype)
    if new == np.bool_:
        return np.vectorize(lambda a: _as_bool(w, a), otypes=[object])(x)
    if np.issubdtype(new, np.integer) and not (np.issubdtype(old, np.integer) or old == np.bool_):
        raise UnsupportedPrimitive("convert_element_type from a float to an integer (truncation) is not supported "
                                   "by the native code generator.")
    return np.vectorize(lambda a: _as_float(w, a), otypes=[object])(x)


def _reduce(w, x, axes, fmt):
    out = np.moveaxis(x, axes, tuple(range(x.ndim - len(axes), x.ndim)))
    flat = out.reshape(out.shape[: x.ndim - len(axes)] + (-1,))
    res = np.empty(flat.shape[:-1], dtype=object)
    for idx in np.ndindex(res.shape):
        acc = flat[idx][0]
        for b in flat[idx][1:]:
            acc = w.new(fmt.format(acc, b), (acc, b))
        res[idx] = acc
    return res


def _shape_op(w, prim, ins, avals, params):
    x = ins[0] if ins else None
    if prim == "broadcast_in_dim":
        shape, dims = params["shape"], params["broadcast_dimensions"]
        expanded = x.reshape([x.shape[dims.index(i)] if i in dims else 1 for i in range(len(shape))])
        return np.broadcast_to(expanded, shape).copy()
    if prim == "squeeze":
        return np.squeeze(x, axis=tuple(params["dimensions"])) if x.ndim else x
    if prim == "reshape":
        return x.reshape(params["new_sizes"])
    if prim == "expand_dims":
        return np.expand_dims(x, params["dimensions"])
    if prim == "slice":
        strides = params["strides"] or (1,) * x.ndim
        return x[tuple(slice(a, b, s) for a, b, s in zip(params["start_indices"], params["limit_indices"], strides))]
    if prim == "concatenate":
        return np.concatenate(ins, axis=params["dimension"])
    if prim == "stack":
        return np.stack(ins, axis=params["axis"])
    if prim == "convert_element_type":
        return _convert(w, x, avals[0], params["new_dtype"])
    if prim == "integer_pow":
        return _integer_pow(w, x, int(params["y"]))
    if prim == "select_n":
        if np.dtype(avals[0].dtype) != np.bool_ or len(ins) != 3:
            raise UnsupportedPrimitive("select_n with an integer selector (more than two cases) is not supported by "
                                       "the native code generator.")
        return _select(w, ins[0], ins[2], ins[1])
    if prim == "clamp":
        return _elementwise(w, [ins[1], ins[0], ins[2]], "vmin(vmax({0}, {1}), {2})")
    if prim == "not":
        return np.vectorize(lambda a: w.new(f"(~{_as_bool(w, a)})", (a,), boolean=True), otypes=[object])(x)
    if prim in ("reduce_sum", "reduce_max", "reduce_min"):
        fmt = {"reduce_sum": "({0} + {1})", "reduce_max": "vmax({0}, {1})", "reduce_min": "vmin({0}, {1})"}[prim]
        return _reduce(w, x, tuple(params["axes"]), fmt)
    if prim == "cumsum":
        axis = params["axis"]
        out = np.moveaxis(x.copy(), axis, 0)
        rng = range(out.shape[0] - 2, -1, -1) if params.get("reverse") else range(1, out.shape[0])
        for i in rng:
            j = i + 1 if params.get("reverse") else i - 1
            for idx in np.ndindex(out.shape[1:]):
                out[(i,) + idx] = w.new(f"({out[(j,) + idx]} + {out[(i,) + idx]})", (out[(j,) + idx], out[(i,) + idx]))
        return np.moveaxis(out, 0, axis)
    if prim == "dot_general":
        return _dot_general(w, ins[0], ins[1], params["dimension_numbers"])
    if prim == "iota":
        shape, dim = params["shape"], params["dimension"]
        idx = np.indices(shape)[dim]
        return np.vectorize(lambda v: w.lit(float(v)), otypes=[object])(idx)
    raise AssertionError(prim)


def _mark_zeroable(w, prim, ins, out):
    """Exact contact's positive parts max(x, 0) are exactly 0 off the rock and off the wall,
    and so is any product with one. A product of a zeroable factor with a costly one (a
    friction law) becomes a guard candidate: the kernel skips the costly factor where the
    zeroable one is 0 in every lane (`_guard_blocks`; the hand-written kernel's trick)."""
    if prim not in ("max", "mul"):
        return
    parts = np.broadcast_arrays(*ins, out)
    for idx in np.ndindex(parts[-1].shape):
        a, b, o = (q[idx] for q in parts)
        if prim == "max":
            if w.is_zero(a) or w.is_zero(b):
                w.zeroable.add(o)
        elif (a in w.zeroable) != (b in w.zeroable):
            w.zeroable.add(o)
            w.guards[o] = (a, b) if a in w.zeroable else (b, a)
        elif a in w.zeroable:
            w.zeroable.add(o)


def _dot_general(w, a, b, dimension_numbers):
    """Contractions without batch dimensions (what diffrax's dense output uses): sums of
    products in the order of the contracted index."""
    (ca, cb), (ba, bb) = dimension_numbers
    if ba or bb:
        raise UnsupportedPrimitive("dot_general with batch dimensions is not supported by the native code generator.")
    fa = [i for i in range(a.ndim) if i not in ca]
    fb = [i for i in range(b.ndim) if i not in cb]
    a2 = np.transpose(a, fa + list(ca)).reshape([a.shape[i] for i in fa] + [-1])
    b2 = np.transpose(b, list(cb) + fb).reshape([-1] + [b.shape[i] for i in fb])
    out = np.empty(a2.shape[:-1] + b2.shape[1:], dtype=object)
    for ia in np.ndindex(a2.shape[:-1]):
        for ib in np.ndindex(b2.shape[1:]):
            acc = None
            for k in range(a2.shape[-1]):
                x, y = _as_float(w, a2[ia + (k,)]), _as_float(w, b2[(k,) + ib])
                term = w.new(f"({x} * {y})", (x, y))
                acc = term if acc is None else w.new(f"({acc} + {term})", (acc, term))
            out[ia + ib] = acc if acc is not None else w.lit(0.0)
    return out


def _select(w, pred, on_true, on_false):
    """`pred ? on_true : on_false` element by element (booleans stay booleans)."""
    parts = np.broadcast_arrays(pred, on_true, on_false)
    out = np.empty(parts[0].shape, dtype=object)
    for idx in np.ndindex(out.shape):
        m, a, b = (p[idx] for p in parts)
        m = _as_bool(w, m)
        if a in w.boolean and b in w.boolean:
            out[idx] = w.new(f"(({m} & {a}) | (~{m} & {b}))", (m, a, b), boolean=True)
        else:
            a, b = _as_float(w, a), _as_float(w, b)
            out[idx] = w.new(f"sel({m}, {a}, {b})", (m, a, b))
    return out


def _unknown_indices(prim: str):
    raise UnsupportedPrimitive(f"{prim} with indices computed from the state or the parameters is not supported by "
                               "the native code generator (indices must be known when the code is generated).")


def _index_tuples(idx: np.ndarray, ndim: int, prim: str):
    if idx is None:
        _unknown_indices(prim)
    idx = np.asarray(idx).astype(np.int64)
    return idx.reshape(-1, idx.shape[-1] if idx.ndim else 1) if ndim else idx.reshape(-1, 0)


def _indexed(w, prim, ins, vals, params):
    """Scatter, scatter-add, gather and dynamic slices whose indices are known: each index
    addresses single elements (the forms `x.at[i].add(v)`, `x.at[i].set(v)`, `x[idx]` and
    constant-start dynamic slices take); other forms are refused."""
    x = ins[0]
    if prim in ("dynamic_slice", "dynamic_update_slice"):
        k = 1 if prim == "dynamic_slice" else 2
        if any(v is None for v in vals[k:]):
            _unknown_indices(prim)
        start = [int(np.clip(int(v), 0, x.shape[d] - (params["slice_sizes"][d] if k == 1 else ins[1].shape[d])))
                 for d, v in enumerate(vals[k:])]
        if k == 1:
            return x[tuple(slice(a, a + n) for a, n in zip(start, params["slice_sizes"]))]
        out = x.copy()
        out[tuple(slice(a, a + n) for a, n in zip(start, ins[1].shape))] = ins[1]
        return out
    dn = params["dimension_numbers"]
    if prim == "gather":
        if dn.offset_dims or tuple(dn.collapsed_slice_dims) != tuple(range(x.ndim)) or \
                tuple(dn.start_index_map) != tuple(range(x.ndim)):
            raise UnsupportedPrimitive("gather other than picking single elements is not supported by the native "
                                       "code generator.")
        idx = _index_tuples(vals[1], x.ndim, prim)
        if np.any(idx < 0) or np.any(idx >= np.asarray(x.shape)):
            raise UnsupportedPrimitive("gather with an index out of bounds is not supported by the native code generator.")
        picked = [x[tuple(i)] for i in idx]
        return np.asarray(picked, dtype=object).reshape(np.shape(vals[1])[:-1])
    if dn.update_window_dims or tuple(dn.inserted_window_dims) != tuple(range(x.ndim)) or \
            tuple(dn.scatter_dims_to_operand_dims) != tuple(range(x.ndim)):
        raise UnsupportedPrimitive(f"{prim} other than on single elements is not supported by the native code generator.")
    idx = _index_tuples(vals[1], x.ndim, prim)
    upd = np.broadcast_to(ins[2], np.shape(vals[1])[:-1]).reshape(-1)
    out = x.copy()
    for i, u in zip(idx, upd):
        if np.any(i < 0) or np.any(i >= np.asarray(x.shape)):
            continue  # FILL_OR_DROP: an update out of bounds is dropped
        cur = out[tuple(i)]
        out[tuple(i)] = u if prim == "scatter" else w.new(f"({_as_float(w, cur)} + {_as_float(w, u)})", (cur, u))
    return out


def _inner(eqn):
    """The closed jaxpr of a call-like equation (jit, custom_jvp_call, ...)."""
    for key in ("jaxpr", "call_jaxpr", "fun_jaxpr"):
        if key in eqn.params:
            return eqn.params[key]
    raise UnsupportedPrimitive(f"the call primitive {eqn.primitive.name!r} has no inner jaxpr the generator knows.")


def _emit(w: _Writer, jaxpr, consts, args, counts: dict) -> list:
    env = {}
    for v, c in zip(jaxpr.constvars, consts):
        env[v] = _Known(c)
    for v, a in zip(jaxpr.invars, args):
        env[v] = a
    for eqn in jaxpr.eqns:
        prim = eqn.primitive.name
        counts[prim] = counts.get(prim, 0) + 1
        vals = [_value(env, a) for a in eqn.invars]
        folded = _fold(eqn, vals) if all(v is not None for v in vals) else None
        if folded is not None:
            for v, o in zip(eqn.outvars, folded):
                env[v] = o
            continue
        if prim in _INDEXED:
            outs = [_indexed(w, prim, [_read(w, env, a) for a in eqn.invars], vals, eqn.params)]
            for v, o in zip(eqn.outvars, outs):
                env[v] = np.asarray(o, dtype=object)
            continue
        ins = [_read(w, env, a) for a in eqn.invars]
        avals = [a.aval for a in eqn.invars]
        if prim in _CALLS:
            inner = _inner(eqn)
            outs = _emit(w, inner.jaxpr, inner.consts, ins[len(ins) - len(inner.jaxpr.invars):], counts)
        elif prim in _UNARY:
            outs = [_elementwise(w, ins, _UNARY[prim])]
        elif prim in _BINARY:
            if prim == "div" and np.issubdtype(np.dtype(avals[0].dtype), np.integer):
                raise UnsupportedPrimitive("integer division is not supported by the native code generator.")
            outs = [_elementwise(w, ins, _BINARY[prim])]
            _mark_zeroable(w, prim, ins, outs[0])
        elif prim in _COMPARE:
            outs = [_elementwise(w, ins, "({0} " + _COMPARE[prim] + " {1})", boolean=True)]
        elif prim in _LOGIC:
            if np.dtype(avals[0].dtype) != np.bool_:
                raise UnsupportedPrimitive(f"bitwise {prim!r} on integers is not supported by the native code generator.")
            outs = [_elementwise(w, ins, "({0} " + _LOGIC[prim] + " {1})", boolean=True, to_bool=True)]
        elif prim in _SHAPE:
            outs = [_shape_op(w, prim, ins, avals, eqn.params)]
        else:
            raise UnsupportedPrimitive(
                f"the model uses the primitive {prim!r}, which the native code generator does not translate "
                f"(supported: {', '.join(PRIMITIVES)}); use engine='refill' for this model.")
        for v, o in zip(eqn.outvars, outs):
            env[v] = np.asarray(o, dtype=object)
    return [_read(w, env, a) for a in jaxpr.outvars]


def trace(fn: Callable, leaves: Sequence, n_state: int):
    """The closed jaxpr of `fn(leaves, t, y)` for one lane (`leaves` arrays or
    `jax.ShapeDtypeStruct`s, `t` scalar, `y` (n_state,)): what `generate` translates."""
    avals = [jax.ShapeDtypeStruct(np.shape(x), x.dtype) for x in leaves]
    return jax.make_jaxpr(fn)(avals, jax.ShapeDtypeStruct((), jnp.float64),
                              jax.ShapeDtypeStruct((n_state,), jnp.float64))


def generate(fn: Callable, leaves: Sequence, n_state: int, active: int | None = None,
             prefix: str = "jd", jaxpr=None) -> Generated:
    """Trace `fn(leaves, t, y)` (one lane, as `trace`; or take its closed `jaxpr` where
    the caller has it already) and write its C++ (module docstring). `active`: the index of
    the leaf holding the lane's boolean `active` flag (the kernel parks a lane whose flag is
    False without integrating it), or None. `prefix`: of the C++ names (`jd_pre`, `jd_rhs`,
    `JD_N_STATE`, ...). Raises `UnsupportedPrimitive` naming a primitive it cannot
    translate."""
    avals = [jax.ShapeDtypeStruct(np.shape(x), x.dtype) for x in leaves]
    closed = trace(fn, avals, n_state) if jaxpr is None else jaxpr
    w = _Writer()
    args, col, active_col = [], 0, -1
    for i, a in enumerate(avals):
        if i == active:
            if a.shape != ():
                raise ValueError(f"the `active` leaf must be a scalar, got shape {a.shape}.")
            active_col = col
        size = int(np.prod(a.shape, dtype=int))
        names = []
        for _ in range(size):
            is_bool = np.dtype(a.dtype) == np.bool_
            names.append(w.new(f"(c[{col}] != 0.0)" if is_bool else f"c[{col}]", (), boolean=is_bool))
            col += 1
        args.append(np.asarray(names, dtype=object).reshape(a.shape))
    n_in = col
    t_name = "t"
    y_names = np.asarray([f"y[{i}]" for i in range(n_state)], dtype=object)
    counts: dict = {}
    outs = _emit(w, closed.jaxpr, closed.consts, [*args, np.asarray(t_name, dtype=object), y_names], counts)
    (dy,) = outs
    if dy.shape != (n_state,):
        raise ValueError(f"the traced field returns shape {dy.shape}, expected ({n_state},).")
    dy = [_as_float(w, d) for d in dy]
    source, n_pre = layout.write(w, dy, n_state, n_in, active_col, prefix)
    return Generated(source=source, n_state=n_state, n_in=n_in, n_pre=n_pre, active=active_col,
                     key=hashlib.sha256(source.encode()).hexdigest()[:16], primitives=dict(sorted(counts.items())))


def dense_output() -> Generated:
    """Tsit5's dense-output weights b_1(s) ... b_7(s) (y(t0 + s h) = y0 + h Σ b_j(s) f_j),
    generated from diffrax's own interpolation (`diffrax.Tsit5.interpolation_cls`, evaluated
    with k = the unit vectors): the C++ function `jd_dense_rhs(s, ...)` writes the seven
    weights, the same arithmetic as diffrax's; `jd_dense_pre` holds its constants (the
    rescaling's 1/(t1 - t0) = 1), which the kernel computes before each use."""
    import diffrax

    interp = diffrax.Tsit5.interpolation_cls
    eye = np.eye(7)

    def weights(leaves, s, y):
        del leaves, y
        return jnp.stack([interp(t0=0.0, t1=1.0, y0=jnp.zeros(()), y1=jnp.zeros(()), k=jnp.asarray(eye[j]))
                          .evaluate(s) for j in range(7)])

    return generate(weights, [], 7, prefix="jd_dense")
