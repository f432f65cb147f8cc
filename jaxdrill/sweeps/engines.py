"""Which engine runs a sweep: the one the user named, or the first that applies.

Three engines integrate the same model and give the same per-point records to solver
tolerance: "native" (the compiled CPU kernel of `native/`: reset mode, Tsit5 with the
I-controller, CPU devices, a C++ compiler), "refill" (the pure-JAX lane-refill engine,
any explicit Runge-Kutta solver with an error estimate, any device, reset mode) and "vmap"
(`vmap` of diffrax solves: any solver, and the continue mode). A named engine that cannot
run the request raises `ValueError` saying why; `engine=None` takes the first that
applies and says why the ones before it did not (`EngineChoice.reason`, recorded in
`res.meta["config"]["engine_reason"]`).

Where the native kernel does not apply by the user's own choice (another solver, GPU
devices, continue mode, a lane count it has no kernel for) the reason is only recorded.
Where it would apply but cannot run here (no compiler, not Linux, a failed build) the
sweep also warns, once per process and reason (`RuntimeWarning`): such a sweep runs on a
slower engine than the user may expect, and only the environment can fix it.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

from ..solve.settings import SolveSettings
from .native.engine import NativeUnavailable, check_native
from .refill import check_refill_solver

__all__ = ["ENGINES", "EngineChoice", "check_engine", "choose_engine"]

ENGINES = ("native", "refill", "vmap")
_WARNED: set = set()  # the reasons this process has warned about already


class EngineChoice(NamedTuple):
    """The engine that runs a sweep (`kind`) and, where an automatic choice passed over a
    faster engine, why (`reason`, else None)."""

    kind: str
    reason: str | None = None


def check_engine(engine) -> None:
    """`engine` is one of `ENGINES` or None (automatic); else `ValueError` naming it."""
    if engine is not None and engine not in ENGINES:
        raise ValueError(f"`engine` must be 'native', 'refill', 'vmap' or None (automatic), got {engine!r}.")


def _reset_only(engine: str, mode: str) -> None:
    if mode != "reset":
        raise ValueError(f"engine={engine!r} runs reset-mode sweeps only (mode='continue' walks an axis with "
                         "vmap + scan); pass engine='vmap' or engine=None.")


def _warn_unavailable(reason: str) -> None:
    if reason not in _WARNED:
        _WARNED.add(reason)
        # The caller of jd.sweep: here <- choose_engine <- driver._resources <- sweep <- it.
        warnings.warn(f"{reason}. Sweeps run on the refill engine instead, slower on the CPU; `jaxdrill info` "
                      "shows the native kernel's status, and engine='refill' chooses it without this warning.",
                      RuntimeWarning, stacklevel=5)


def choose_engine(engine: str | None, mode: str, settings: SolveSettings, platform: str = "cpu",
                  lanes: int | None = None) -> EngineChoice:
    """The engine of a sweep in `mode` with `settings` on devices of `platform` and `lanes`
    lanes (None: each engine's default): `engine` itself if it can run it (else
    `ValueError` naming why not), or with `engine=None` the first of native, refill, vmap
    that applies (a `RuntimeWarning` where the native kernel cannot run here)."""
    check_engine(engine)
    if engine == "native":
        _reset_only(engine, mode)
        check_native(settings, platform, lanes)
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
    for kind, check in (("native", lambda: check_native(settings, platform, lanes)),
                        ("refill", lambda: check_refill_solver(settings))):
        try:
            check()
        except ValueError as e:
            reasons.append(str(e).rstrip("."))
            if isinstance(e, NativeUnavailable):
                _warn_unavailable(reasons[-1])
            continue
        return EngineChoice(kind, "; ".join(reasons) or None)
    return EngineChoice("vmap", "; ".join(reasons))
