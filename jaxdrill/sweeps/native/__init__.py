"""The native CPU sweep engine: a compiled Tsit5 kernel (`kernel.cc`, XLA FFI) with lane
refill over SIMD lanes, its model C++ generated from the JAX vector field (`codegen.py`),
built lazily at first use, one library per lane count and model (`build.py`); `engine.py`
calls it from JAX and classifies its windows with the one JAX classifier."""

from .build import available as available
from .engine import NativeUnavailable as NativeUnavailable
from .engine import check_native as check_native
from .engine import native_solve as native_solve

__all__ = ["NativeUnavailable", "available", "check_native", "native_solve"]
