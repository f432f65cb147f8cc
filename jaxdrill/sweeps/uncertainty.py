"""Which uncertainty matters at an operating point: Sobol' indices of a regime flag (its
probability's variance split by input) or of a metric with respect to the fields of a
`jd.Uncertainty`, every model evaluation a point of one point-list sweep.

`scipy.stats.sobol_indices` (through `analysis.sobol.sobol_estimate`) draws its own
Saltelli design from the distributions, so the indices need independent inputs; the model
runs n (d + 2) times. A flag (`"bit_bounce"`, `"stick_slip"`, `"whirl"`) is taken as 0/1:
the indices of an indicator are those of the probability's decomposition.
"""

from __future__ import annotations

import numpy as np

from ..analysis.regime import FLAG_NAMES, METRIC_INFO
from ..analysis.sobol import SobolIndices, sobol_estimate
from ..model.params import DrillString
from ..model.uncertainty import Uncertainty, check_uncertainty
from .driver import sweep

__all__ = ["sobol_indices"]


def sobol_indices(p: DrillString, uncertainty: Uncertainty, *, output: str = "bit_bounce", n: int = 256,
                  seed: int = 0, t1: float = 200.0, t_transient: float | None = None, start: str | None = None,
                  n_resamples: int = 200, **sweep_kw) -> SobolIndices:
    """First-order and total Sobol' indices of `output` (a flag of `FLAG_NAMES`, as 0/1, or a
    metric of `METRIC_INFO`) at the operating point `p` (from `start`, default `p.start`)
    with respect to the uncertain fields of `uncertainty` (independent), by n (d + 2) runs
    (`n` a power of 2) of `t1` s, classified over t ≥ `t_transient`; `**sweep_kw` go to
    `sweep` (engine, progress, ...). Defaults: `output` "bit_bounce", `n` 256, `seed` 0,
    `t1` 200 s, `n_resamples` 200 (the bootstrap's). Returns an `analysis.sobol.SobolIndices`
    (`ranking()`, `summary()`; `plots.sobol_bars` draws it). Raises `ValueError` for an
    unknown `output`, and as `sobol_estimate` does (a correlated `uncertainty`, `n` not a
    power of 2)."""
    check_uncertainty(uncertainty)
    if output not in FLAG_NAMES and output not in METRIC_INFO:
        raise ValueError(f"`output` must be a flag {list(FLAG_NAMES)} or a metric {sorted(METRIC_INFO)}, got {output!r}.")
    sweep_kw.setdefault("progress", False)

    def model(values):
        res = sweep(p, points=values, t1=t1, t_transient=t_transient, start=start, **sweep_kw)
        v = res.flags[output] if output in FLAG_NAMES else res.metrics[output]
        out = np.asarray(v, dtype=np.float64)
        return np.where(np.asarray(res.failed), np.nan, out)

    s = sobol_estimate(model, uncertainty, n=n, seed=seed, n_resamples=n_resamples)
    s.output = output
    return s
