"""`ChunkConfig`: the static configuration of a sweep's solves, the one type every engine
reads (horizon, classification window, lanes), and the one place a solved window becomes
its record (`ChunkConfig.record`)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ..analysis.regime import point_record

__all__ = ["ChunkConfig"]


class ChunkConfig(eqx.Module):
    """The static part of a sweep's configuration (with the settings' static part and the
    engine, the key of one compiled chunk function).

    - `t1` (s): the horizon; `t_transient` (s): the start of the classification window,
      saved every `save_dt` s (`n_save` times `ts`, t1 included);
    - `stick_tol`, `n_peaks`: the classification's (`jaxdrill.analysis.point_record`);
    - `lanes`: lanes per device of a lane engine: the refill engine's count, or the native
      kernel's SIMD lanes (None: one native vector of the CPU that runs it); None for the
      vmap engine.

    The step budget of a point is its settings' (`SolveSettings.steps_for(t1)`)."""

    t1: float
    t_transient: float
    save_dt: float
    stick_tol: float
    n_peaks: int
    lanes: int | None = None

    @property
    def n_save(self) -> int:
        return max(int(round((self.t1 - self.t_transient) / self.save_dt)) + 1, 2)

    @property
    def ts(self):
        """The window's save times (n_save,), s."""
        return jnp.linspace(self.t_transient, self.t1, self.n_save)

    def record(self, field, ys, code, num_steps):
        """The record of one solved point: its `field`, saved window `ys` (n_save, n_state)
        at `ts`, result code and step count, classified (traceable)."""
        return point_record(field, self.ts, ys, code, num_steps, self.t_transient, self.stick_tol, self.n_peaks)
