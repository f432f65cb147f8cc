"""Basin stability and whirl thresholds (docs/model.md section 5b): the model is
multistable, so a driller's question is not only "what does this operating point do" but
"how likely is it to end in bit-bounce or whirl after a disturbance, and how large a
disturbance does it take".

- `basin_stability`: every grid point started `n` times from kicked copies of a start
  state (`Perturbation`), all as one `sweep` over the grid plus an index axis `"sample"`
  (chunked, resumable with `out=`, sharded like any sweep); per point the probability of
  each regime with a Wilson score interval.
- `whirl_threshold`: per grid point, the smallest radial lateral velocity kick of the
  start that ends in whirl, by a bisection vectorised over the grid (one sweep per
  halving), beside the linear estimate ω_n (c_w − e_o).
- `safe_region`: a nominal map (`sweep`) beside a basin-stability run on the same grid
  (under an `Uncertainty`): which cells are safe nominally, which have P(normal) >= a level,
  and the share of the nominal safe region that stays safe (`SafeRegion`).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..analysis.regime import default_t_transient
from ..model.layout import state_layout
from ..model.params import DrillString
from ..model.perturbation import Perturbation, perturb_states
from ..model.vector_field import check_start, initial_state
from ..solve.integrate import build_field
from ..solve.settings import EXACT
from ..model.uncertainty import Uncertainty, check_uncertainty
from .plan import INDEX_AXES, batched_params, check_grid, grid_values, point_grid
from .result import SweepResult
from .driver import sweep

__all__ = ["BasinResult", "basin_stability", "WhirlThreshold", "whirl_threshold", "grid_starts", "wilson_interval",
           "SafeRegion", "safe_region"]

# The regimes whose probabilities are reported: the four flags and "normal" (none of them).
BASIN_REGIMES = ("bit_bounce", "stick_slip", "whirl", "backward_whirl", "normal")


def wilson_interval(k, n, level: float = 0.95):
    """Wilson score interval (lo, hi) of a binomial proportion k/n (arrays broadcast);
    NaN where n = 0."""
    z = _normal_quantile(0.5 + level / 2)
    k, n = np.asarray(k, float), np.asarray(n, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        ph = k / n
        den = 1 + z**2 / n
        mid = (ph + z**2 / (2 * n)) / den
        half = z * np.sqrt(ph * (1 - ph) / n + z**2 / (4 * n**2)) / den
    return np.clip(mid - half, 0.0, 1.0), np.clip(mid + half, 0.0, 1.0)


def _normal_quantile(q: float) -> float:
    # Bisection on erf: exact to double precision, no SciPy needed for one number.
    lo, hi = -10.0, 10.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if 0.5 * (1 + math.erf(mid / math.sqrt(2))) < q:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def grid_starts(p: DrillString, grid: dict, start: str | None = None) -> np.ndarray:
    """The named start (default `p.start`) of every grid point, shape grid shape + (n_state,)
    (`state_layout(p)`'s order)."""
    grid = check_grid(p, grid)
    start = check_start(p.start if start is None else start)
    shape = tuple(len(v) for v in grid.values())
    pb = batched_params(p, grid, np.arange(int(np.prod(shape))))
    y0 = jax.jit(jax.vmap(lambda q: initial_state(q, None, None, start)))(pb)
    return np.asarray(y0).reshape(shape + (-1,))


@dataclasses.dataclass
class BasinResult:
    """Regime probabilities of a basin-stability run. `sweep` is the raw `SweepResult`
    over the grid plus a last axis `"sample"`; everything else is computed from it."""

    sweep: SweepResult

    @property
    def dims(self) -> tuple:
        return self.sweep.dims[:-1]

    @property
    def coords(self) -> dict:
        return {d: v for d, v in self.sweep.coords.items() if d != "sample"}

    @property
    def config(self) -> dict:
        return self.sweep.meta["basin"]

    def counts(self) -> tuple[dict, np.ndarray]:
        """({regime: number of samples ending in it}, number of successful samples)."""
        ok = ~self.sweep.failed & self.sweep.computed
        f = self.sweep.flags
        none = ~(f["bit_bounce"] | f["stick_slip"] | f["whirl"])
        flags = {**{k: f[k] for k in BASIN_REGIMES[:-1]}, "normal": none}
        return {k: np.sum(v & ok, axis=-1) for k, v in flags.items()}, np.sum(ok, axis=-1)

    def probability(self, regime: str) -> np.ndarray:
        """Fraction of the successful samples of each grid point that end in `regime`
        (one of `BASIN_REGIMES`; NaN where none succeeded)."""
        if regime not in BASIN_REGIMES:
            raise ValueError(f"`regime` must be one of {BASIN_REGIMES}, got {regime!r}.")
        k, n = self.counts()
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(n > 0, k[regime] / np.maximum(n, 1), np.nan)

    def interval(self, regime: str, level: float = 0.95):
        """Wilson score interval (lo, hi) of `probability(regime)` at confidence `level`."""
        self.probability(regime)  # validates the name
        k, n = self.counts()
        return wilson_interval(k[regime], n, level)

    def what(self) -> str:
        """What the n runs of a point are, in words: kicked copies of the start, samples of
        the uncertain parameters, or both."""
        c = self.config
        kicked = c.get("perturbation") is not None
        if not c.get("uncertainty"):
            return f"kicked copies of the {c['start']} start"
        return f"parameter samples from the {c['start']} start" + (", kicked" if kicked else " (no kicks)")

    def summary(self) -> str:
        """A text table: the run, and each regime's probability over the grid (min, mean, max)."""
        c = self.config
        lines = [f"basin stability: {int(np.prod([len(v) for v in self.coords.values()]))} points x n = {c['n']} "
                 f"{self.what()} (seed {c['seed']}); perturbation {c['perturbation']}"]
        if c.get("uncertainty"):
            lines.append(f"  uncertain fields: {', '.join(c['uncertainty']['fields'])} ({c['uncertainty']['sampler']})")
        for r in BASIN_REGIMES:
            pr = self.probability(r)
            lines.append(f"  P({r}): min {np.nanmin(pr):.2f}, mean {np.nanmean(pr):.2f}, max {np.nanmax(pr):.2f}")
        return "\n".join(lines)

    def save(self, path):
        """Write the raw sweep (with the basin configuration in its metadata)."""
        return self.sweep.save(path)

    @classmethod
    def load(cls, path) -> BasinResult:
        """The basin-stability result saved at `path` (`save`); a sweep file that is not one
        raises `ValueError`."""
        res = SweepResult.load(path)
        if "basin" not in res.meta or res.dims[-1:] != ("sample",):
            raise ValueError(f"{path} is a sweep file but not a basin-stability result.")
        return cls(res)


def basin_stability(
    p: DrillString,
    grid: dict,
    *,
    n: int = 32,
    perturbation: Perturbation | None = Perturbation(),
    uncertainty: Uncertainty | None = None,
    seed: int = 0,
    start: str | None = None,
    t1: float = 200.0,
    t_transient: float | None = None,
    **sweep_kw,
) -> BasinResult:
    """Probability of each regime at every point of `grid` when its start state (named
    `start`, default `p.start`) is disturbed by random kicks (`perturbation`).

    Every point is run `n` times, from `perturb_states(y0, perturbation, n, seed, i)` (i:
    the point's flat index in C order), as one `sweep` over `grid` plus an index axis
    `"sample"`; `**sweep_kw` go to `sweep` (`out=` to resume, `progress`, `devices`,
    `settings`, ...). `t_transient` defaults to min(100 s, t1/2), as for `sweep`. Returns a `BasinResult`
    (`probability`, `interval`, `save`/`load`).

    `uncertainty` (a `jd.Uncertainty`): sample k also draws the uncertain fields (the k-th
    of `uncertainty.samples(n, seed)`, the same at every grid point: common random numbers,
    so the map's differences come from the operating point, not the draw), and starts from
    its own named start plus the same kick as without it; `perturbation=None`: no kicks
    (uncertain parameters alone). Run as one point-list sweep of grid points × samples.

    Defaults: `n` = 32 samples, kicks of the lateral velocity up to 0.05 m/s
    (`Perturbation()`), `seed` 0, `t1` 200 s. Raises `ValueError` for `n` < 1, neither a
    perturbation nor an uncertainty, or a `grid` with a "sample" axis, and `TypeError` for a
    `perturbation` that is not a `Perturbation`; `sweep`'s own checks apply.
    """
    n = int(n)
    if n < 1:
        raise ValueError(f"`n` must be a positive integer, got {n}.")
    if perturbation is None and uncertainty is None:
        raise ValueError("Give a `perturbation` (kicked starts), an `uncertainty` (sampled parameters), or both.")
    if perturbation is not None and not isinstance(perturbation, Perturbation):
        raise TypeError(f"`perturbation` must be a jaxdrill Perturbation, got {type(perturbation).__name__}.")
    if "sample" in grid:
        raise ValueError("`grid` must not have a 'sample' axis: basin_stability adds it.")
    if uncertainty is not None:
        return _uncertain_basin(p, grid, n, perturbation, uncertainty, seed, start, t1, t_transient, sweep_kw)
    y0 = grid_starts(p, grid, start)
    shape = y0.shape[:-1]
    flat = y0.reshape(-1, y0.shape[-1])
    lay = state_layout(p)
    kicked = np.stack([perturb_states(flat[i], perturbation, n, seed, i, lay) for i in range(flat.shape[0])])
    full = dict(grid, sample=np.arange(n))
    res = sweep(p, full, t1=t1, t_transient=t_transient, y0=kicked.reshape(shape + (n, y0.shape[-1])), **sweep_kw)
    res.meta["basin"] = dict(n=n, seed=int(seed), start=check_start(p.start if start is None else start),
                             perturbation=perturbation.to_dict())
    return BasinResult(res)


def _uncertain_basin(p, grid, n, perturbation, uncertainty, seed, start, t1, t_transient, sweep_kw) -> BasinResult:
    """`basin_stability` with sampled parameters: grid points × samples as one point list,
    the record reshaped to the grid's shape + (n,) under the axes of `grid` and `"sample"`."""
    check_uncertainty(uncertainty)
    grid_c = check_grid(p, grid)
    shape = tuple(len(v) for v in grid_c.values())
    n_pts = int(np.prod(shape))
    points = uncertainty.point_values(n, seed, grid_c)  # point i, sample k -> row i n + k
    q, pgrid = point_grid(p, None, points)
    y0 = grid_starts(q, pgrid, start)  # each sample's own named start (it depends on the fields)
    if perturbation is not None:  # the kicks of point i, as without uncertainty (perturb_states only adds)
        zero = np.zeros(y0.shape[-1])
        kicks = np.concatenate([perturb_states(zero, perturbation, n, seed, i, state_layout(p)) for i in range(n_pts)])
        y0 = y0 + kicks
    res = sweep(q, points=points, t1=t1, t_transient=t_transient, y0=y0, **sweep_kw)
    rec = jax.tree_util.tree_map(lambda a: np.asarray(a).reshape(shape + (n,) + np.shape(a)[1:]), res.record)
    meta = dict(res.meta, basin=dict(n=n, seed=int(seed), start=check_start(p.start if start is None else start),
                                     perturbation=None if perturbation is None else perturbation.to_dict(),
                                     uncertainty=uncertainty.to_dict()))
    out = SweepResult(dims=tuple(grid_c) + ("sample",), axes=tuple(grid_c.values()) + (np.arange(n),), record=rec,
                      meta=meta)
    return BasinResult(out)


@dataclasses.dataclass
class WhirlThreshold:
    """Per grid point, the bracket [lo, hi] (m/s) of the smallest radial lateral velocity
    kick that ends in whirl (hi = NaN: no whirl up to `v_max`; lo = hi = 0: whirls unkicked),
    and `linear` = ω_n (c_w − e_o), the estimate of an undamped linear lateral mode of
    natural frequency ω_n = sqrt(k_r/m_l) (k_r at the start's bit load)."""

    coords: dict
    lo: np.ndarray
    hi: np.ndarray
    linear: np.ndarray
    start: str
    v_max: float
    points_run: int = 0  # points simulated: both ends on the whole grid, halvings on the bracketed only
    points_grid: int = 0  # what whole-grid halvings would have simulated, (2 + iterations) x points

    @property
    def estimate(self) -> np.ndarray:
        return 0.5 * (self.lo + self.hi)


def _linear_threshold(p, grid, y0):
    shape = y0.shape[:-1]
    pb = batched_params(p, grid, np.arange(int(np.prod(shape))))

    def one(q, y):
        field = build_field(q, None, EXACT)
        f = field.forces(jnp.asarray(0.0), y)
        c = field.coeffs
        return jnp.sqrt(jnp.maximum(f.k_r, 0.0) / c.m_l) * (c.c_w - q.e_o)

    return np.asarray(jax.jit(jax.vmap(one))(pb, jnp.asarray(y0.reshape(-1, y0.shape[-1])))).reshape(shape)


def whirl_threshold(
    p: DrillString,
    grid: dict,
    *,
    v_max: float = 0.1,
    iterations: int = 8,
    start: str | None = None,
    t1: float = 100.0,
    t_transient: float | None = None,
    **sweep_kw,
) -> WhirlThreshold:
    """The smallest radial velocity kick (m/s; outward, along the collars' offset from the
    well axis) added to the start (default `p.start`) that makes the run whirl, at every
    point of `grid`, bracketed by `iterations` bisection sweeps in [0, `v_max`] (after one
    sweep at 0 and one at `v_max`). A point counts as whirling when `Regime.whirl` holds in
    the window t >= t_transient (default min(100 s, t1/2)) of a run of `t1` s. Defaults:
    `v_max` 0.1 m/s, `iterations` 8, `t1` 100 s; `**sweep_kw` go to `sweep`. Returns a
    `WhirlThreshold`. Raises `ValueError` for `v_max` not a finite speed > 0, `iterations`
    < 1 or an unknown `start`."""
    if not (v_max > 0 and np.isfinite(v_max)):
        raise ValueError(f"`v_max` must be a speed > 0 m/s, got {v_max!r}.")
    if int(iterations) < 1:
        raise ValueError(f"`iterations` must be >= 1, got {iterations!r}.")
    start = check_start(p.start if start is None else start)
    grid_c = check_grid(p, grid)
    y0 = grid_starts(p, grid_c, start)
    lay = state_layout(p)
    r = np.hypot(y0[..., lay.x], y0[..., lay.y])
    ux = np.where(r > 0, y0[..., lay.x] / np.where(r > 0, r, 1.0), 1.0)
    uy = np.where(r > 0, y0[..., lay.y] / np.where(r > 0, r, 1.0), 0.0)
    t_tr = default_t_transient(t1, t_transient)
    if "progress" not in sweep_kw and getattr(sweep_kw.get("execution"), "progress", None) is None:
        sweep_kw["progress"] = False  # one sweep per halving: a bar each would be noise

    shape = y0.shape[:-1]
    flat_y0 = y0.reshape(-1, y0.shape[-1])
    runs = []  # points simulated per sweep (`WhirlThreshold.points_run`)

    def whirls(idx, v):
        """Whether the points `idx` (flat indices) whirl with the kick `v` (per point): one
        point-list sweep of just those points (the bracketed ones, after the first two)."""
        out = np.zeros(shape, bool)
        if idx.size == 0:
            return out
        y = flat_y0[idx].copy()
        y[:, lay.x_dot] += v * ux.ravel()[idx]
        y[:, lay.y_dot] += v * uy.ravel()[idx]
        pts = {k: v for k, v in grid_values(grid_c, idx).items() if k not in INDEX_AXES}
        res = sweep(p, points=pts, t1=t1, t_transient=t_tr, y0=y, **sweep_kw)
        out.reshape(-1)[idx] = np.asarray(res.flags["whirl"]) & ~np.asarray(res.failed)
        runs.append(int(idx.size))
        return out

    every = np.arange(flat_y0.shape[0])
    at0, atmax = whirls(every, 0.0), whirls(every, float(v_max))
    lo, hi = np.zeros(shape), np.full(shape, float(v_max))
    active = ~at0 & atmax
    bracketed = np.flatnonzero(active.ravel())
    for _ in range(int(iterations)):
        mid = 0.5 * (lo + hi)
        w = whirls(bracketed, mid.ravel()[bracketed])
        hi = np.where(active & w, mid, hi)
        lo = np.where(active & ~w, mid, lo)
    hi = np.where(at0, 0.0, np.where(atmax, hi, np.nan))
    lo = np.where(at0, 0.0, np.where(atmax, lo, float(v_max)))
    return WhirlThreshold(coords={k: np.asarray(v) for k, v in grid_c.items()}, lo=lo, hi=hi,
                          linear=_linear_threshold(p, grid_c, y0), start=start, v_max=float(v_max),
                          points_run=sum(runs), points_grid=(2 + int(iterations)) * flat_y0.shape[0])


@dataclasses.dataclass
class SafeRegion:
    """Which operating points of a grid are safe at the nominal parameters, which stay safe
    under an uncertainty, and how much of the first survives the second (`safe_region`).

    Every mask has the grid's shape (`dims`, `coords`: the axes, in model units, e.g. rpm in
    rev/min, wob in N). "Safe" means none of bit-bounce (bit off the rock), stick-slip and
    whirl (any wall contact, forward or backward) in the classification window, as for the
    "normal" probability of `BasinResult`.

    - `nominal_safe`: the nominal run succeeded and is safe.
    - `p_normal`: P(normal), the fraction of the successful samples ending safe (0 to 1; NaN
      where none succeeded); `p_normal_lower`: the lower end of its two-sided Wilson 95 %
      interval; `n`: samples per point.
    - `robust_safe`: p_normal >= `level`; `robust_safe_lower`: p_normal_lower >= `level`
      (the stricter reading: safe with 95 % confidence despite the finite sample; with all n
      samples safe it holds only for n >= level z² / (1 − level), z = 1.96: n >= 35 at 0.9).
    - `stays_safe`, `stays_safe_lower`: nominal_safe and the respective robust reading.

    Counts are `n_*` properties; `fraction` (`fraction_lower`) is the share of the nominal
    safe cells that stay safe (NaN when no cell is nominally safe).
    """

    dims: tuple
    coords: dict
    level: float
    n: int
    nominal_safe: np.ndarray
    p_normal: np.ndarray
    p_normal_lower: np.ndarray

    @property
    def robust_safe(self) -> np.ndarray:
        return np.nan_to_num(self.p_normal, nan=-1.0) >= self.level

    @property
    def robust_safe_lower(self) -> np.ndarray:
        return np.nan_to_num(self.p_normal_lower, nan=-1.0) >= self.level

    @property
    def stays_safe(self) -> np.ndarray:
        return self.nominal_safe & self.robust_safe

    @property
    def stays_safe_lower(self) -> np.ndarray:
        return self.nominal_safe & self.robust_safe_lower

    n_cells = property(lambda s: int(s.nominal_safe.size))
    n_nominal_safe = property(lambda s: int(np.sum(s.nominal_safe)))
    n_robust_safe = property(lambda s: int(np.sum(s.robust_safe)))
    n_robust_safe_lower = property(lambda s: int(np.sum(s.robust_safe_lower)))
    n_stays_safe = property(lambda s: int(np.sum(s.stays_safe)))
    n_stays_safe_lower = property(lambda s: int(np.sum(s.stays_safe_lower)))

    @property
    def fraction(self) -> float:
        return self.n_stays_safe / self.n_nominal_safe if self.n_nominal_safe else float("nan")

    @property
    def fraction_lower(self) -> float:
        return self.n_stays_safe_lower / self.n_nominal_safe if self.n_nominal_safe else float("nan")

    def to_dict(self) -> dict:
        """The counts and fractions (JSON-able)."""
        keys = ("n_cells", "n_nominal_safe", "n_robust_safe", "n_robust_safe_lower", "n_stays_safe",
                "n_stays_safe_lower", "fraction", "fraction_lower")
        return dict(level=self.level, n=self.n, **{k: getattr(self, k) for k in keys})

    def summary(self) -> str:
        lines = [f"safe region over {' x '.join(f'{d}[{len(v)}]' for d, v in self.coords.items())} = "
                 f"{self.n_cells} cells, level {self.level:g}, n = {self.n} samples per cell",
                 f"  nominally safe (no bit-bounce, stick-slip, whirl): {self.n_nominal_safe}",
                 f"  P(normal) >= {self.level:g}: {self.n_robust_safe}; Wilson 95 % lower bound >= "
                 f"{self.level:g}: {self.n_robust_safe_lower}",
                 f"  nominally safe and staying safe: {self.n_stays_safe} ({_percent(self.fraction)} of the nominal "
                 f"safe region); by the lower bound: {self.n_stays_safe_lower} ({_percent(self.fraction_lower)})"]
        if self.n < self.level * _normal_quantile(0.975) ** 2 / (1 - self.level):
            lines.append(f"  (n = {self.n} is too few for the lower-bound reading to hold anywhere at {self.level:g})")
        return "\n".join(lines)


def _percent(f: float) -> str:
    return "n/a" if not np.isfinite(f) else f"{100 * f:.0f} %"


def safe_region(nominal: SweepResult, basin: BasinResult, level: float = 0.9) -> SafeRegion:
    """The nominal safe region of a grid and the part of it that stays safe under the
    uncertainty (or kicks) of a basin-stability run on the same grid.

    **Arguments**

    - `nominal`: a `SweepResult` at the nominal parameters (`jd.sweep(p, grid, ...)`).
    - `basin`: a `BasinResult` (`jd.basin_stability(p, grid, uncertainty=..., ...)`) over
      the same axes, in the same order, with the same values (to 1e-9 relative).
    - `level`: the probability P(normal) a cell needs to count as robustly safe, in (0, 1).

    A cell is nominally safe when its nominal run succeeded and shows none of bit-bounce,
    stick-slip and whirl; robustly safe when P(normal) >= `level` (and, stricter, when the
    lower end of the Wilson 95 % interval is). Whether both runs share the base parameters
    (and start) is not checked: that is the caller's choice. Returns a `SafeRegion`.
    Raises `TypeError` for arguments of the wrong kind and `ValueError` for a `level`
    outside (0, 1) or grids that differ (axes, their order or values).
    """
    if not isinstance(nominal, SweepResult):
        raise TypeError(f"`nominal` must be a SweepResult (jd.sweep), got {type(nominal).__name__}.")
    if not isinstance(basin, BasinResult):
        raise TypeError(f"`basin` must be a BasinResult (jd.basin_stability), got {type(basin).__name__}.")
    level = float(level)
    if not 0.0 < level < 1.0:
        raise ValueError(f"`level` must be a probability in (0, 1), got {level!r}.")
    if tuple(nominal.dims) != tuple(basin.dims):
        raise ValueError(f"`nominal` and `basin` must share the grid: axes {list(nominal.dims)} vs "
                         f"{list(basin.dims)}.")
    for d in basin.dims:
        a, b = np.asarray(nominal.coords[d], float), np.asarray(basin.coords[d], float)
        if a.shape != b.shape or not np.allclose(a, b, rtol=1e-9, atol=0.0):
            raise ValueError(f"`nominal` and `basin` must share the grid: axis {d!r} is {a.tolist()} vs {b.tolist()}.")
    f = nominal.flags
    ok = nominal.computed & ~nominal.failed
    safe = ok & ~(np.asarray(f["bit_bounce"]) | np.asarray(f["stick_slip"]) | np.asarray(f["whirl"]))
    lo, _ = basin.interval("normal")
    return SafeRegion(dims=tuple(basin.dims), coords={d: np.asarray(v) for d, v in basin.coords.items()},
                      level=level, n=int(basin.config["n"]), nominal_safe=np.asarray(safe, bool),
                      p_normal=np.asarray(basin.probability("normal"), float), p_normal_lower=np.asarray(lo, float))
