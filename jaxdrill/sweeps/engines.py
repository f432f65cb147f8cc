"""Which engine runs a sweep: the one the user named, or the first that applies.

Three engines integrate the same model and give the same per-point records to solver
tolerance: "native" (the compiled CPU kernel of `native/`: reset mode, Tsit5 with the
I-controller, CPU devices, a C++ compiler), "refill" (the pure-JAX lane-refill engine,
any explicit Runge-Kutta solver with an error estimate, any device, reset mode) and "vmap"
(`vmap` of diffrax solves: any solver, and the continue mode). A named engine that cannot
run the request raises `ValueError` saying why; `engine=None` takes the first that
applies and says why the ones before it did not.
"""

from __future__ import annotations

from typing import NamedTuple

from ..solve.settings import SolveSettings
from .native.engine import check_native
from .refill import check_refill_solver

__all__ = ["ENGINES", "EngineChoice", "choose_engine"]

ENGINES = ("native", "refill", "vmap")


class EngineChoice(NamedTuple):
    """The engine that runs a sweep (`kind`) and, where an automatic choice passed over a
    faster engine, why (`reason`, else None)."""

    kind: str
    reason: str | None = None


def _reset_only(engine: str, mode: str) -> None:
    if mode != "reset":
        raise ValueError(f"engine={engine!r} runs reset-mode sweeps only (mode='continue' walks an axis with "
                         "vmap + scan); pass engine='vmap' or engine=None.")


def choose_engine(engine: str | None, mode: str, settings: SolveSettings, platform: str = "cpu") -> EngineChoice:
    """The engine of a sweep in `mode` with `settings` on devices of `platform`: `engine`
    itself if it can run it (else `ValueError` naming why not), or with `engine=None` the
    first of native, refill, vmap that applies."""
    if engine is not None and engine not in ENGINES:
        raise ValueError(f"`engine` must be 'native', 'refill', 'vmap' or None (automatic), got {engine!r}.")
    if engine == "native":
        _reset_only(engine, mode)
        check_native(settings, platform)
        return EngineChoice("native")
    if engine == "refill":
        _reset_only(engine, mode)
        check_refill_solver(settings)
        return EngineChoice("refill")
    if engine == "vmap":
        return EngineChoice("vmap")
    if mode != "reset":
        return EngineChoice("vmap", "continue mode walks an axis: only the vmap engine runs it")
    reasons = []
    for kind, check in (("native", lambda: check_native(settings, platform)),
                        ("refill", lambda: check_refill_solver(settings))):
        try:
            check()
        except ValueError as e:
            reasons.append(str(e))
            continue
        return EngineChoice(kind, "; ".join(reasons) or None)
    return EngineChoice("vmap", "; ".join(reasons))
