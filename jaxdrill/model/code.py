"""A cheap fingerprint of the model's code, for caches of compiled functions.

The sweeps keep their compiled chunk functions per configuration; if the JAX model is edited
in a running process (a module-level law replaced, a method of the vector field patched: how
users try a variant of a friction or contact law), a cached function would keep integrating
the old model. `fingerprint()` changes whenever any function or class of the model's modules,
or any method of those classes, is replaced, so a cache keyed by it compiles the new model
(the native engine then also generates new C++: its own cache is keyed by the traced jaxpr).
It costs microseconds: identities, not tracing.
"""

from __future__ import annotations

import sys

__all__ = ["fingerprint"]

_MODULES = ("coefficients", "contact", "fields", "inputs", "params", "schedule", "stiffness", "top_drive", "units",
            "vector_field")


def fingerprint() -> int:
    """A hash of the identities of every function and class of `jaxdrill.model`'s modules
    and of the methods of those classes (replacing one changes it)."""
    parts = []
    for short in _MODULES:
        mod = sys.modules.get(f"{__package__}.{short}")
        if mod is None:
            continue
        for name, obj in vars(mod).items():
            if callable(obj):
                parts.append((short, name, id(obj)))
                if isinstance(obj, type) and obj.__module__ == mod.__name__:
                    parts.extend((short, name, k, id(v)) for k, v in vars(obj).items() if callable(v))
    return hash(tuple(parts))
