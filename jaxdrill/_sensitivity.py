"""Parameter sensitivities: gradients of smooth bit-bounce, stick-slip and whirl measures
with respect to every `DrillString` field at one operating point.

One reverse-mode pass through the smooth-contact solve gives the derivative of each
measure with respect to all fields at once (`jax.jacrev`, three outputs). The measures are
the window means of `smooth_terms` (the same ones the schedule optimiser minimises), so
they are differentiable counterparts of `classify`'s time fractions, not equal to them.

Gradients of a chaotic run grow with the differentiated horizon (benchmarks/gradient_cost.py
`--norms`), so the default horizon is short (20 s, window the last 10 s): the result is a
local, finite-horizon sensitivity. Where the bit stays on the rock the measures are smooth
and the gradient is well conditioned; in a bouncing run, compare signs and orders of
magnitude, not digits.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._inputs import ConstantInput
from ._optimise import ObjectiveWeights, smooth_terms
from ._params import PARAMETER_INFO, DrillString
from ._simulate import DEFAULT_DELTA, RESULT_MESSAGES, SUCCESS, solve_arrays

__all__ = ["sensitivities", "Sensitivities"]

MEASURES = ("bounce", "stick_slip", "whirl")
# n_b (the number of bit lobes) is a count: its derivative exists in the model's formulas
# but grows with the accumulated bit angle (∂ sin(n_b φ)/∂n_b = φ cos(n_b φ)) and would top
# every ranking without meaning. It can still be asked for by name.
DEFAULT_FIELDS = tuple(f for f in PARAMETER_INFO if f != "n_b")


@dataclasses.dataclass(frozen=True)
class Sensitivities:
    """Result of `sensitivities`.

    - `values`: the three measures at the operating point (dimensionless).
    - `gradient[m][f]`: ∂m/∂f in units of the measure per unit of field `f` (SI; rpm in
      rev/min).
    - `scaled[m][f]`: f · ∂m/∂f, the change of the measure for a 100% change of f to first
      order: comparable across fields of different units.
    - `fields`: the differentiated fields, `params`: the operating point (`to_dict()`).
    """

    values: dict
    gradient: dict
    scaled: dict
    fields: tuple
    params: dict
    settings: dict

    def ranked(self, measure: str = "bounce") -> list[tuple[str, float]]:
        """Fields sorted by |scaled sensitivity| of `measure`, largest first."""
        if measure not in MEASURES:
            raise ValueError(f"`measure` must be one of {MEASURES}, got {measure!r}.")
        items = self.scaled[measure].items()
        return sorted(items, key=lambda kv: -abs(kv[1]))

    def table(self, measure: str = "bounce", top: int | None = None) -> str:
        """A text table of the ranked scaled sensitivities of `measure`."""
        rows = self.ranked(measure)[:top]
        lines = [f"{measure} = {self.values[measure]:.4g}; f·∂/∂f, largest first",
                 f"{'field':>16s} {'f·∂m/∂f':>12s} {'∂m/∂f':>12s} unit of f"]
        for f, v in rows:
            lines.append(f"{f:>16s} {v:+12.4g} {self.gradient[measure][f]:+12.4g} {PARAMETER_INFO[f][0]}")
        return "\n".join(lines)

    def plot(self, measures=MEASURES, top: int = 12, ax=None):
        """Ranked horizontal bar charts of the scaled sensitivities, one panel per measure."""
        import matplotlib.pyplot as plt

        measures = tuple(measures)
        if ax is None:
            fig, axes = plt.subplots(1, len(measures), figsize=(4.2 * len(measures), 0.32 * top + 1.4),
                                     squeeze=False, constrained_layout=True)
            axes = axes[0]
        else:
            axes = np.atleast_1d(ax)
            fig = axes[0].figure
        for a, m in zip(axes, measures):
            rows = self.ranked(m)[:top][::-1]
            names = [f for f, _ in rows]
            vals = np.array([v for _, v in rows])
            a.barh(names, vals, color=np.where(vals >= 0, "tab:red", "tab:blue"))
            a.axvline(0.0, color="k", lw=0.6)
            a.set_title(f"{m} = {self.values[m]:.3g}")
            a.set_xlabel("f · ∂measure/∂f")
        return fig


def sensitivities(
    p: DrillString,
    *,
    t1: float = 20.0,
    window: float | None = None,
    fields=None,
    delta: float = DEFAULT_DELTA,
    weights: ObjectiveWeights = ObjectiveWeights(),
    y0=None,
    save_dt: float = 0.01,
    solver: str = "dopri5",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int = 100_000,
) -> Sensitivities:
    """Gradients of smooth bounce, stick-slip and whirl measures with respect to the fields
    of `p` (reverse mode through a smooth-contact diffrax solve).

    **Arguments**
    - `p`: the operating point, a scalar `DrillString`.
    - `t1` (s, default 20): the run, from the initial state (which depends on the fields
      too: MODEL.md section 5, so its dependence is part of the derivative unless `y0` is
      given). `window` (s, default `t1/2`): the measured last part of the run.
    - `fields`: names to differentiate (default every numeric field of MODEL.md section 4
      except the lobe count `n_b`, whose derivative grows with the bit angle; name it to
      include it).
    - `delta` (m): smooth-contact width; `weights`: the widths of the measures
      (`ObjectiveWeights`; only the widths and `stick_tol` are used here).
    - `save_dt`, `solver`, `rtol`, `atol`, `max_steps`: the solve.

    Returns a `Sensitivities`. Raises `ValueError` on bad arguments and `RuntimeError`
    (naming the result code) if the solve fails.
    """
    if not isinstance(p, DrillString):
        raise TypeError(f"`p` must be a jaxdrill.DrillString, got {type(p).__name__}.")
    if any(np.ndim(getattr(p, f)) != 0 for f in PARAMETER_INFO):
        raise ValueError("`p` must be a single operating point (scalar fields), not a batch.")
    t1 = float(t1)
    if not (np.isfinite(t1) and t1 > 0):
        raise ValueError(f"`t1` must be a finite time > 0 s, got {t1!r}.")
    window = 0.5 * t1 if window is None else float(window)
    if not (0 < window <= t1):
        raise ValueError(f"`window` must be in (0, t1={t1:g}] s, got {window!r}.")
    if not (np.isfinite(save_dt) and 0 < save_dt <= window):
        raise ValueError(f"`save_dt` must be in (0, window={window:g}] s, got {save_dt!r}.")
    known = tuple(PARAMETER_INFO)
    fields = DEFAULT_FIELDS if fields is None else tuple(fields)
    bad = [f for f in fields if f not in known]
    if bad or not fields:
        raise ValueError(f"`fields` must be names among {list(known)}, got {list(fields)}.")
    y0a = None if y0 is None else jnp.asarray(y0, float)
    if y0a is not None and (y0a.shape != (9,) or not bool(jnp.all(jnp.isfinite(y0a)))):
        raise ValueError(f"`y0` must be 9 finite numbers (x, y, ẋ, ẏ, z, ż, φ, φ̇, φ_rt), got {y0}.")
    n = int(round(window / save_dt)) + 1
    ts = jnp.linspace(t1 - window, t1, n)
    # Reverse mode costs the same for one field or all of them, so the compiled function
    # always differentiates every field (one compilation serves any `fields`).
    theta = {f: jnp.asarray(getattr(p, f), float) for f in known}
    # One compiled function gives the values (as aux) and the Jacobian; t1 and delta are
    # traced, so a new horizon or width does not recompile.
    jac, (measures, code) = _jacobian(theta, p, y0a, ts, jnp.asarray(t1), jnp.asarray(float(delta)), weights,
                                      solver, rtol, atol, max_steps)
    code = int(code)
    if code != SUCCESS:
        raise RuntimeError(f"sensitivities: the solve failed: {RESULT_MESSAGES.get(code, code)} (code {code}).")
    values = {m: float(measures[m]) for m in MEASURES}
    gradient = {m: {f: float(jac[m][f]) for f in fields} for m in MEASURES}
    scaled = {m: {f: float(theta[f]) * gradient[m][f] for f in fields} for m in MEASURES}
    for m in MEASURES:
        badg = [f for f, v in gradient[m].items() if not np.isfinite(v)]
        if badg:
            raise RuntimeError(f"sensitivities: non-finite gradient of {m} with respect to {badg}.")
    settings = dict(t1=t1, window=window, delta=float(delta), solver=solver, rtol=rtol, atol=atol, save_dt=save_dt)
    return Sensitivities(values, gradient, scaled, fields, p.to_dict(), settings)


def _measures(theta, p, y0, ts, t1, delta, w, solver, rtol, atol, max_steps):
    q = eqx.tree_at(lambda m: [getattr(m, f) for f in theta], p, [theta[f] for f in theta])
    inputs = ConstantInput.from_params(q)
    ys, code, _ = solve_arrays(q, y0, ts, t1, inputs, contact="smooth", delta=delta,
                               solver=solver, rtol=rtol, atol=atol, max_steps=max_steps)
    omega = jnp.broadcast_to(inputs(ts[0])[0], ts.shape)
    bounce, stick, whirl = smooth_terms(ys, omega, q, w)
    return {"bounce": jnp.mean(bounce), "stick_slip": jnp.mean(stick), "whirl": jnp.mean(whirl)}, code


@eqx.filter_jit
def _jacobian(theta, p, y0, ts, t1, delta, w, solver, rtol, atol, max_steps):
    def f(th):
        m, code = _measures(th, p, y0, ts, t1, delta, w, solver, rtol, atol, max_steps)
        return m, (m, code)

    return jax.jacrev(f, has_aux=True)(theta)
