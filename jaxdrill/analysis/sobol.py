"""Which uncertainty matters: first-order and total Sobol' indices through
`scipy.stats.sobol_indices`.

scipy's implementation (Saltelli 2010 sampling with the Jansen / Saltelli estimators, and a
bootstrap for confidence intervals) is used rather than SALib: scipy is already installed
with JAX, takes the same frozen distributions as `jd.Uncertainty`, and is well kept; SALib
would add a dependency for the same two numbers. The indices assume independent inputs, so
an `Uncertainty` with a correlation is refused. `func` is any model of the inputs (a regime
probability, a metric); `tests/test_uncertainty.py` checks the estimates on the Ishigami
function against its analytic indices.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..model.uncertainty import Uncertainty

__all__ = ["SobolIndices", "sobol_estimate"]


@dataclasses.dataclass
class SobolIndices:
    """First-order (`first`) and total (`total`) Sobol' indices per input (`names`), shape
    (n_outputs, d) (one row per output of `func`), with 95 % bootstrap intervals
    `first_ci`, `total_ci` (low, high: each (n_outputs, d)); `n` base samples, `n_evaluations`
    model evaluations (n (d + 2))."""

    names: tuple
    first: np.ndarray
    total: np.ndarray
    first_ci: tuple
    total_ci: tuple
    n: int
    n_evaluations: int
    output: str = ""  # what was decomposed (a flag or a metric), where known

    def ranking(self, output: int = 0) -> list[str]:
        """The inputs by total index, largest first."""
        return [self.names[i] for i in np.argsort(-self.total[output], kind="stable")]

    def summary(self, output: int = 0) -> str:
        lines = [f"{'input':>12s} {'first':>8s} {'95 % interval':>19s} {'total':>8s} {'95 % interval':>19s}"]
        for i in np.argsort(-self.total[output], kind="stable"):
            lines.append(f"{self.names[i]:>12s} {self.first[output, i]:8.3f} [{self.first_ci[0][output, i]:7.3f}, "
                         f"{self.first_ci[1][output, i]:7.3f}] {self.total[output, i]:8.3f} "
                         f"[{self.total_ci[0][output, i]:7.3f}, {self.total_ci[1][output, i]:7.3f}]")
        return "\n".join(lines)


def sobol_estimate(func, inputs, *, n: int = 1024, seed: int = 0, n_resamples: int = 200) -> SobolIndices:
    """Sobol' indices of `func` with respect to `inputs` (an `Uncertainty` without
    correlation, or a dict name -> frozen scipy.stats distribution).

    `func(values)` takes name -> (m,) arrays of input values and returns (m,) or (s, m)
    outputs (s outputs per evaluation). `n` (a power of 2, default 1024): base samples; the
    model runs n (d + 2) times. `seed` (default 0): the sampling's and the bootstrap's seed;
    `n_resamples` (default 200): the bootstrap's. Returns a `SobolIndices`. Raises
    `ValueError` for an `Uncertainty` with a correlation (the indices assume independent
    inputs), empty `inputs`, or an `n` that is not a power of 2."""
    from scipy.stats import sobol_indices as scipy_sobol

    if isinstance(inputs, Uncertainty):
        if inputs.correlation is not None:
            raise ValueError("Sobol' indices assume independent inputs: this Uncertainty has a correlation.")
        inputs = inputs.fields
    if not isinstance(inputs, dict) or not inputs:
        raise ValueError(f"`inputs` must be an Uncertainty or a dict name -> distribution, got {inputs!r}.")
    if int(n) != n or n < 2 or int(n) & (int(n) - 1):
        raise ValueError(f"`n` must be a power of 2 (Sobol' sampling), got {n!r}.")
    names = tuple(inputs)

    def f(x):  # scipy passes (d, m), wants (s, m)
        return np.atleast_2d(np.asarray(func({k: x[i] for i, k in enumerate(names)}), dtype=np.float64))

    rng = np.random.default_rng(seed)
    res = scipy_sobol(func=f, n=int(n), dists=list(inputs.values()), random_state=rng)
    boot = res.bootstrap(confidence_level=0.95, n_resamples=int(n_resamples))
    first_ci = (np.atleast_2d(boot.first_order.confidence_interval.low),
                np.atleast_2d(boot.first_order.confidence_interval.high))
    total_ci = (np.atleast_2d(boot.total_order.confidence_interval.low),
                np.atleast_2d(boot.total_order.confidence_interval.high))
    return SobolIndices(names=names, first=np.atleast_2d(res.first_order), total=np.atleast_2d(res.total_order),
                        first_ci=first_ci, total_ci=total_ci, n=int(n), n_evaluations=int(n) * (len(names) + 2))
