"""Uncertain parameters: `DrillString` (and top-drive) fields mapped to scipy.stats frozen
distributions, sampled by quasi-Monte Carlo.

Friction coefficients, the rock's irregularity, the contact stiffness and the friction-law
constants ε, τ are known to tens of percent at best. `Uncertainty(mu_e=stats.uniform(0.30,
0.10), s_o=stats.lognorm(0.3, scale=1e-3))` says how: any frozen scipy.stats distribution
(no distribution classes of jaxdrill's own). Samples are the distributions' `ppf` of a
scrambled Sobol' sequence (`sampler="sobol"`, the default) or of a Latin hypercube
(`"lhs"`) from `scipy.stats.qmc`, seeded by `seed`: the same seed gives the same samples, and
the first n of a larger draw are the n of a smaller one (Sobol'), so a sample's values do
not depend on how many are drawn, nor on chunks or parts of a sweep that uses them.

Correlation (optional) is a Gaussian copula: the uniforms u are mapped to z = Φ⁻¹(u), given
the correlation C by z' = L z (C = L Lᵀ, Cholesky), and mapped back u' = Φ(z') before the
`ppf`; C is the correlation of the normal scores (close to the rank correlation for
moderate values), in the order the fields are given.
"""

from __future__ import annotations

import numpy as np

from .fields import cartesian, did_you_mean, rule_holds
from .params import FIELD_INFO

__all__ = ["Uncertainty", "SAMPLERS", "check_uncertainty"]

SAMPLERS = ("sobol", "lhs")
U_MIN = 1e-12  # the uniforms are clipped to [U_MIN, 1 - U_MIN] before the ppf


def _is_distribution(d) -> bool:
    return callable(getattr(d, "ppf", None)) and callable(getattr(d, "rvs", None))


def _check_distribution(name: str, d) -> None:
    """`d` must be a frozen distribution (scipy.stats.norm(2.5e7, 1e6), not the class-like
    scipy.stats.norm, which would sample N(0, 1)) whose mass lies in the field's valid range."""
    from scipy import stats

    info = FIELD_INFO[name]
    if isinstance(d, stats.rv_continuous) or isinstance(d, stats.rv_discrete):
        raise ValueError(f"Uncertainty field `{name}` ({info.description}) got the distribution family "
                         f"scipy.stats.{getattr(d, 'name', type(d).__name__)} itself, which would sample its standard "
                         f"form; freeze it with its parameters in {info.unit}, e.g. "
                         f"scipy.stats.{getattr(d, 'name', 'uniform')}(loc, scale).")
    if not _is_distribution(d):
        raise ValueError(f"Uncertainty field `{name}` needs a frozen scipy.stats distribution "
                         f"(e.g. scipy.stats.uniform(0.3, 0.1)), got {d!r}.")
    bound = {"pos": 0.0, "nonneg": 0.0, "ge1": 1.0}.get(info.rule)
    if bound is None or not callable(getattr(d, "cdf", None)):
        return
    # P(X <= 0) for "> 0"; P(X < bound) for ">= 0" and ">= 1". The sampler's uniforms lie in
    # [U_MIN, 1 - U_MIN], so a draw can fall outside only where this mass exceeds U_MIN.
    outside = float(d.cdf(bound if info.rule == "pos" else np.nextafter(bound, -np.inf)))
    if outside > U_MIN:
        raise ValueError(f"Uncertainty field `{name}` ({info.description}): {_name(d)} puts {100 * outside:.3g} % of "
                         f"its mass outside the valid range ({info.valid} {info.unit}), where a draw would fail; "
                         "choose a distribution whose support lies within it (e.g. scipy.stats.lognorm, "
                         "scipy.stats.truncnorm, scipy.stats.uniform).")


def _name(d) -> str:
    desc = _describe(d)
    args = ", ".join(f"{a:g}" for a in desc["args"]) + "".join(f", {k}={v:g}" for k, v in desc["kwds"].items())
    return f"{desc['distribution']}({args.lstrip(', ')})"


def _describe(d) -> dict:
    """A JSON-able description of a frozen distribution: its name, args and keywords."""
    name = getattr(getattr(d, "dist", None), "name", type(d).__name__)
    return {"distribution": name, "args": [float(a) for a in getattr(d, "args", ())],
            "kwds": {k: float(v) for k, v in getattr(d, "kwds", {}).items()}}


class Uncertainty:
    """Uncertain fields of a drill string: name -> frozen scipy.stats distribution (in the
    field's model unit, `jd.PARAMETER_INFO[name].unit`; the top drive's fields too).

    - `correlation`: None (independent) or a (d, d) correlation matrix of the fields in the
      order given: a Gaussian copula, C the correlation of the normal scores Φ⁻¹(u) of
      the uniforms before each field's `ppf` (close to the rank correlation);
    - `sampler`: "sobol" (scrambled Sobol', the default) or "lhs" (Latin hypercube).

    `samples(n, seed)` gives name -> (n,) values; a drawn value outside the field's valid
    range raises `ValueError` naming the field and the value.
    """

    def __init__(self, *, correlation=None, sampler: str = "sobol", **fields):
        if not fields:
            raise ValueError("Uncertainty needs at least one field -> distribution, e.g. "
                             "Uncertainty(mu_e=scipy.stats.uniform(0.30, 0.10)).")
        for name, d in fields.items():
            if name not in FIELD_INFO:
                raise ValueError(f"Uncertainty: {name!r} is not a numeric DrillString field{did_you_mean(name, FIELD_INFO)}; "
                                 f"known: {sorted(FIELD_INFO)}.")
            _check_distribution(name, d)
        if sampler not in SAMPLERS:
            raise ValueError(f"`sampler` must be one of {SAMPLERS}, got {sampler!r}.")
        self.fields = dict(fields)
        self.sampler = sampler
        self.correlation = None if correlation is None else self._check_correlation(correlation)

    def _check_correlation(self, c) -> np.ndarray:
        c = np.asarray(c, dtype=np.float64)
        d = len(self.fields)
        if c.shape != (d, d) or not np.allclose(c, c.T) or not np.allclose(np.diag(c), 1.0):
            raise ValueError(f"`correlation` must be a symmetric ({d}, {d}) matrix with unit diagonal "
                             f"(fields {list(self.fields)}), got shape {c.shape}.")
        try:
            np.linalg.cholesky(c)
        except np.linalg.LinAlgError:
            raise ValueError("`correlation` must be positive definite.") from None
        return c

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.fields)

    def unit_samples(self, n: int, seed: int = 0) -> np.ndarray:
        """(n, d) points in the open unit cube, correlated as `correlation` says."""
        from scipy.stats import norm, qmc

        if int(n) != n or n < 1:
            raise ValueError(f"`n` must be a positive integer, got {n!r}.")
        n, d = int(n), len(self.fields)
        if self.sampler == "sobol":
            m = int(np.ceil(np.log2(n)))  # draw a power of two (Sobol's balance), keep the first n
            u = qmc.Sobol(d, scramble=True, seed=int(seed)).random_base2(m)[:n]
        else:
            u = qmc.LatinHypercube(d, seed=int(seed)).random(n)
        u = np.clip(u, U_MIN, 1 - U_MIN)  # the ppf of an unbounded distribution is infinite at 0 and 1
        if self.correlation is not None:
            z = norm.ppf(u) @ np.linalg.cholesky(self.correlation).T
            u = norm.cdf(z)
        return u

    def samples(self, n: int, seed: int = 0) -> dict[str, np.ndarray]:
        """name -> (n,) values in the field's model unit: each distribution's `ppf` of
        `unit_samples(n, seed)`."""
        u = self.unit_samples(n, seed)
        out = {}
        for k, (name, d) in enumerate(self.fields.items()):
            v = np.asarray(d.ppf(u[:, k]), dtype=np.float64)
            info = FIELD_INFO[name]
            bad = ~rule_holds(info.rule, v, xp=np)
            if np.any(bad):
                raise ValueError(f"Uncertainty field `{name}` ({info.description}) drew {float(v[bad][0]):g} "
                                 f"{info.unit}, outside its valid range ({info.valid}): choose a distribution "
                                 "whose support lies within it.")
            out[name] = v
        return out

    def point_values(self, n: int, seed: int = 0, grid: dict | None = None) -> dict[str, np.ndarray]:
        """The `n` samples (`samples(n, seed)`); with `grid` (field -> 1-D values), every
        point of the grid's Cartesian product (C order) times the n samples, point-major
        (row i n + k: point i, sample k, the k-th sample common to every point): field ->
        flat values, a point list for `sweep(points=...)` or `DrillString.stacked`."""
        both = sorted(set(grid or {}) & set(self.names))
        if both:
            raise ValueError(f"{both}: swept by `grid` and drawn by `uncertainty`; a field is one or the other.")
        drawn = self.samples(n, seed)
        if not grid:
            return drawn
        at = cartesian(grid)
        n_pts = next(iter(at.values())).size
        return {**{k: np.repeat(v, n) for k, v in at.items()}, **{k: np.tile(v, n_pts) for k, v in drawn.items()}}

    def drill_strings(self, p, n: int, seed: int = 0, grid: dict | None = None):
        """`p` as a batch (`DrillString.stacked`) of `point_values(n, seed, grid)`: the
        batch `jax.vmap` maps (robust objectives, held-out validation)."""
        return p.stacked(self.point_values(n, seed, grid))

    def to_dict(self) -> dict:
        """A JSON-able description (distributions, correlation, sampler), for files' metadata."""
        return {"fields": {n: _describe(d) for n, d in self.fields.items()}, "sampler": self.sampler,
                "correlation": None if self.correlation is None else self.correlation.tolist()}

    def __repr__(self) -> str:
        parts = [f"{n}={_describe(d)['distribution']}{tuple(_describe(d)['args'])}" for n, d in self.fields.items()]
        return f"Uncertainty({', '.join(parts)}, sampler={self.sampler!r})"


def check_uncertainty(u) -> Uncertainty:
    """`u` if it is an `Uncertainty`, else a `TypeError` saying what was given."""
    if not isinstance(u, Uncertainty):
        raise TypeError(f"`uncertainty` must be a jaxdrill Uncertainty, got {type(u).__name__}.")
    return u
