"""The native kernel's model: the JAX vector field of one lane traced and generated as C++
(`codegen.generate`), once per traced jaxpr and process, and the kernel's input table.

`lane_model(fields)` keys its cache by the one-lane field's jaxpr, so an edit of the JAX model
in a running process (a new law, an extra term) gives a new model, hence a new library
(`build.py` keys libraries by the generated source). `field_columns(fields)` flattens every
leaf of the batched fields to the kernel's float64 input columns, in `jax.tree_util` order:
the generated code reads them in the same order.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ...model.layout import state_layout
from ...model.params import DrillString
from ...model.vector_field import DrillStringField
from ...solve.integrate import build_field
from ...solve.settings import SolveSettings
from . import codegen

__all__ = ["default_model", "field_columns", "generated_model", "lane_model"]

_MODELS: dict = {}  # the one-lane field's jaxpr (text) and leaf layout -> codegen.Generated, per process


def _lane_fn(treedef):
    def rhs(leaves, t, y):  # one lane's dy/dt, exactly the field the refill engine integrates
        return jax.tree_util.tree_unflatten(treedef, leaves)(t, y, None)
    return rhs


def _active_leaf(field: DrillStringField) -> int | None:
    paths = [path for path, _ in jax.tree_util.tree_flatten_with_path(field)[0]]
    hits = [i for i, path in enumerate(paths) if len(path) == 1 and getattr(path[0], "name", None) == "active"]
    return hits[0] if hits else None


def lane_model(fields, n_state: int, batched: bool = True) -> codegen.Generated:
    """The generated C++ model of `fields` (leaves with a leading batch axis where
    `batched`) on states of size `n_state` (a `DrillStringField`'s `layout.size`). Keyed by the one-lane field's jaxpr, so an edit of the JAX model in a
    running process (a new law, an extra term) gives a new model, hence a new library."""
    leaves, treedef = jax.tree_util.tree_flatten(fields)
    avals = [jax.ShapeDtypeStruct(np.shape(x)[1:] if batched else np.shape(x), x.dtype) for x in leaves]
    fn = _lane_fn(treedef)
    jaxpr = codegen.trace(fn, avals, n_state)  # traced once: the cache key and, on a miss, the code
    key = (str(jaxpr), tuple(str(np.asarray(c).tolist()) for c in jaxpr.consts), n_state, _active_leaf(fields))
    if key not in _MODELS:
        _MODELS[key] = codegen.generate(fn, avals, n_state, active=key[3], jaxpr=jaxpr)
    return _MODELS[key]


def generated_model(p: DrillString, settings: SolveSettings) -> codegen.Generated:
    """The generated model of `p`'s field under `settings` (contact law, stiffness form)."""
    return lane_model(build_field(p, None, settings), state_layout(p).size, batched=False)


def field_columns(fields: DrillStringField):
    """The kernel's input table (N, n_in) of the batched `fields` (leading axis N): every
    leaf flattened per point and cast to float64, in `jax.tree_util` order (the generated
    model's columns). Traceable."""
    leaves = jax.tree_util.tree_leaves(fields)
    n = leaves[0].shape[0]
    return jnp.concatenate([jnp.reshape(x, (n, -1)).astype(jnp.float64) for x in leaves], axis=1)


def default_model() -> codegen.Generated:
    """The generated model of the paper's field with exact contact (`DrillString()`'s
    defaults): what `build.available()` builds to say whether the kernel can run here."""
    return generated_model(DrillString(), SolveSettings())
