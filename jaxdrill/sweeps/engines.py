"""The engines that integrate a sweep's points, behind one interface (`AbstractEngine`),
and the choice of one (`choose_engine`).

Three engines integrate the same model and give the same per-point records to solver
tolerance; `ENGINES` lists them in order of preference, each with what it can run
(`Capabilities`, what `jaxdrill info` prints):

- `NativeEngine` ("native"): the compiled CPU kernel of `native/` (reset mode, Tsit5 with
  the I-controller, CPU devices, a C++ compiler);
- `RefillEngine` ("refill"): the pure-JAX lane-refill engine of `refill.py` (any explicit
  Runge-Kutta solver with an error estimate, any device, reset mode);
- `VmapEngine` ("vmap"): `vmap` of diffrax solves (any solver; reset mode, and continue
  mode, which the chunk code scans along the walked axis).

Each engine's `check` raises `ValueError` saying why it cannot run a request; a named
engine (`Execution(engine="native")`, a string: the user-facing name) that cannot run it
raises that error, and `engine=None` takes the first in `ENGINES` that can and records why
the ones before it could not (`EngineChoice.reason`, `res.meta["config"]["engine_reason"]`).

Where the native kernel is passed over it warns in two cases, since the sweep then runs
several times slower than the user may expect (6.6x for the refill engine on one CPU
device, docs/performance.md):

- it cannot run here (no compiler, not Linux, a failed build): a `RuntimeWarning`, once per
  process and reason; only the environment can fix it;
- it has no kernel for the lane count asked for (`lanes=3`, 12, 64): a `UserWarning` naming
  the lane count.
Other reasons (another solver, GPU devices, continue mode) are the user's own choice of
what to compute, and are only recorded.
"""

from __future__ import annotations

import abc
from typing import ClassVar, NamedTuple

import equinox as eqx
import jax

from ..solve.integrate import run_field
from ..solve.settings import SolveSettings
from ..warn import warn
from .config import ChunkConfig
from .native import build as native_build
from .native.engine import NativeLanesUnsupported, NativeUnavailable, check_native, default_group, native_solve
from .plan import default_lanes
from .refill import check_refill_solver, refill_solve

__all__ = ["AbstractEngine", "Capabilities", "ENGINES", "EngineChoice", "NativeEngine", "RefillEngine", "VmapEngine",
           "choose_engine", "engine_named"]

_WARNED: set = set()  # the environment reasons this process has warned about already


class Capabilities(NamedTuple):
    """What an engine runs: sweep `modes`, and in words its `solvers`, `platforms` and
    `lanes` (lanes per device)."""

    modes: tuple[str, ...]
    solvers: str
    platforms: str
    lanes: str

    def text(self) -> str:
        return (f"{' and '.join(self.modes)} mode; solvers: {self.solvers}; devices: {self.platforms}; "
                f"lanes: {self.lanes}")


class AbstractEngine(eqx.Module):
    """An engine of sweeps: it solves a group of points and reduces each to its record.

    Subclasses give their `name` (the user-facing string), `capabilities`, `window_knob`
    (the `Execution` field that bounds how many dense windows are held at once) and the
    abstract methods. Engines have no fields: equal instances are one compiled function."""

    name: eqx.AbstractClassVar[str]
    capabilities: eqx.AbstractClassVar[Capabilities]
    window_knob: eqx.AbstractClassVar[str]

    def check(self, settings: SolveSettings, platform: str, lanes: int | None, mode: str) -> None:
        """Raise `ValueError` saying why this engine cannot run a sweep in `mode` with
        `settings` on devices of `platform` with `lanes` lanes (None: its default)."""
        if mode not in self.capabilities.modes:
            raise ValueError(f"engine={self.name!r} runs {' and '.join(self.capabilities.modes)}-mode sweeps only "
                             f"(mode={mode!r} runs on the {_engines_text(_running(mode))}); pass "
                             f"engine={_running(mode)[0].name!r} or engine=None.")
        self._check_request(settings, platform, lanes)

    @abc.abstractmethod
    def _check_request(self, settings: SolveSettings, platform: str, lanes: int | None) -> None:
        """`check`, the mode aside."""

    @abc.abstractmethod
    def check_lanes(self, lanes: int | None) -> None:
        """Raise `ValueError` for a lane count this engine never runs (checked when an
        `Execution` names the engine; the machine's own limits come with `check`)."""

    @abc.abstractmethod
    def config_lanes(self, requested: int | None, chunk_points: int, ndev: int, platform: str) -> int | None:
        """`ChunkConfig.lanes` of a sweep that asked for `requested` lanes, with chunks of
        `chunk_points` points over `ndev` devices of `platform`."""

    @abc.abstractmethod
    def recorded_lanes(self, lanes: int | None) -> int | None:
        """The lanes that run for `ChunkConfig.lanes` = `lanes` (`res.meta["config"]`)."""

    @abc.abstractmethod
    def window_points(self, cfg: ChunkConfig, points_per_device: int) -> int:
        """Dense windows one device holds at once, with `points_per_device` per chunk."""

    @abc.abstractmethod
    def solve(self, fields, y0, settings: SolveSettings, cfg: ChunkConfig):
        """Solve and classify every point of the batched `fields` (leaves with leading
        axis N, from `build_field` under `vmap`) from `y0` (N, n_state). Returns
        `(records, lane_steps)`: the `Regime` records (leading axis N) and the lane-steps
        executed (a scalar; None where the engine does not count them). Traceable."""


class NativeEngine(AbstractEngine):
    """The compiled CPU kernel (`native/engine.py`)."""

    name: ClassVar[str] = "native"
    capabilities: ClassVar[Capabilities] = Capabilities(
        ("reset",), "Tsit5 with the I-controller", "CPU (Linux, a C++ compiler)",
        "4, 8, 16 or 32 SIMD doubles, a multiple of the CPU's vector width (default one native vector)")
    window_knob: ClassVar[str] = "chunk_size"

    def _check_request(self, settings, platform, lanes):
        check_native(settings, platform, lanes)

    def check_lanes(self, lanes):
        native_build.check_lanes(lanes)

    def config_lanes(self, requested, chunk_points, ndev, platform):
        # None stays None: each process (a Dask worker too) runs one vector of its own CPU.
        return requested

    def recorded_lanes(self, lanes):
        return native_build.kernel_lanes(lanes)

    def window_points(self, cfg, points_per_device):
        return default_group(cfg.n_save, points_per_device)

    def solve(self, fields, y0, settings, cfg):
        return native_solve(fields, y0, settings, cfg)


class RefillEngine(AbstractEngine):
    """The pure-JAX lane-refill integrator (`refill.py`)."""

    name: ClassVar[str] = "refill"
    capabilities: ClassVar[Capabilities] = Capabilities(
        ("reset",), "explicit Runge-Kutta with an error estimate (Tsit5, Dopri5, Dopri8, Bosh3, Heun), the "
        "I-controller", "any", "any count (default about half a device's share of a chunk, 8 to 64 on the CPU)")
    window_knob: ClassVar[str] = "lanes"

    def _check_request(self, settings, platform, lanes):
        check_refill_solver(settings)

    def check_lanes(self, lanes):
        pass  # any positive count (`Execution` checks that)

    def config_lanes(self, requested, chunk_points, ndev, platform):
        return default_lanes(chunk_points, ndev, platform) if requested is None else int(requested)

    def recorded_lanes(self, lanes):
        return lanes

    def window_points(self, cfg, points_per_device):
        return int(cfg.lanes)

    def solve(self, fields, y0, settings, cfg):
        return refill_solve(fields, y0, settings, cfg)


class VmapEngine(AbstractEngine):
    """`vmap` of diffrax solves (`solve.integrate.run_field`), one per point; in continue
    mode the chunk code scans it along the walked axis."""

    name: ClassVar[str] = "vmap"
    capabilities: ClassVar[Capabilities] = Capabilities(
        ("reset", "continue"), "any diffrax solver", "any", "none (every point of a chunk is a lane of one vmap)")
    window_knob: ClassVar[str] = "chunk_size"

    def _check_request(self, settings, platform, lanes):
        pass  # it runs whatever SolveSettings accepts

    def check_lanes(self, lanes):
        pass  # it has no lanes: `lanes` does not apply

    def config_lanes(self, requested, chunk_points, ndev, platform):
        return None

    def recorded_lanes(self, lanes):
        return None

    def window_points(self, cfg, points_per_device):
        return points_per_device

    def solve(self, fields, y0, settings, cfg):
        def one(field, y):
            # The settings' own delta, as a single solve (`simulate`) has it: the chunk's
            # per-point copy would vectorise the smooth contact law differently, in the last bit.
            field = eqx.tree_at(lambda f: f.delta, field, settings.delta)
            sol = run_field(field, y, cfg.ts, cfg.t1, settings)
            return cfg.record(sol.field, sol.ys, sol.code, sol.stats["num_steps"])

        return jax.vmap(one)(fields, y0), None


ENGINES: tuple[AbstractEngine, ...] = (NativeEngine(), RefillEngine(), VmapEngine())  # in order of preference


def _running(mode: str) -> list[AbstractEngine]:
    return [e for e in ENGINES if mode in e.capabilities.modes]


def _engines_text(engines) -> str:
    names = [e.name for e in engines]
    return f"{' and '.join(names)} engine{'s' if len(names) > 1 else ''}"


def engine_named(name: str) -> AbstractEngine:
    """The engine of the user-facing `name` ("native", "refill", "vmap"); else `ValueError`."""
    for e in ENGINES:
        if e.name == name:
            return e
    names = ", ".join(repr(e.name) for e in ENGINES)
    raise ValueError(f"`engine` must be one of {names} or None (automatic), got {name!r}.")


class EngineChoice(NamedTuple):
    """The engine that runs a sweep and, where an automatic choice passed over a faster
    engine, why (`reason`, else None)."""

    engine: AbstractEngine
    reason: str | None = None

    @property
    def name(self) -> str:
        return self.engine.name


def choose_engine(engine: str | None, mode: str, settings: SolveSettings, platform: str = "cpu",
                  lanes: int | None = None) -> EngineChoice:
    """The engine of a sweep in `mode` with `settings` on devices of `platform` and `lanes`
    lanes (None: each engine's default): the engine named `engine` if it can run it (else
    its `ValueError`), or with `engine=None` the first of `ENGINES` that can (warning where
    the native kernel is passed over for the environment or the lane count)."""
    if engine is not None:
        chosen = engine_named(engine)
        chosen.check(settings, platform, lanes, mode)
        return EngineChoice(chosen)
    able = _running(mode)
    # One reason for the engines the mode rules out, not each one's own message.
    reasons = [] if len(able) == len(ENGINES) else [f"mode={mode!r} runs on the {_engines_text(able)} only"]
    errors = []
    for e in able:
        try:
            e.check(settings, platform, lanes, mode)
        except ValueError as err:
            reasons.append(str(err).rstrip("."))
            errors.append(err)
            continue
        for err in errors:
            _warn_passed_over(err, e, lanes)
        return EngineChoice(e, "; ".join(reasons) or None)
    raise ValueError(f"No engine runs this sweep: {'; '.join(reasons)}.")


def _warn_passed_over(err: ValueError, chosen: AbstractEngine, lanes) -> None:
    """The warning, where there is one, for an engine passed over with `err` (module docstring)."""
    if isinstance(err, NativeLanesUnsupported):
        warn(f"lanes={lanes} passes the native kernel over ({str(err).rstrip('.')}): this sweep runs on the "
             f"{chosen.name} engine, several times slower on the CPU (6.6x measured for the refill engine, "
             f"docs/performance.md). lanes=None runs it on the native kernel; engine={chosen.name!r} chooses the "
             f"{chosen.name} engine without this warning.", UserWarning)
    elif isinstance(err, NativeUnavailable) and str(err) not in _WARNED:
        _WARNED.add(str(err))
        warn(f"{str(err).rstrip('.')}. Sweeps run on the {chosen.name} engine instead, slower on the CPU; "
             f"`jaxdrill info` shows the native kernel's status, and engine={chosen.name!r} chooses it without "
             "this warning.", RuntimeWarning)
