"""Parameter sensitivities: gradients of smooth bit-bounce, stick-slip and whirl measures
with respect to every `DrillString` field at one operating point.

One reverse-mode pass through the smooth-contact solve gives the derivative of each
measure with respect to all fields at once (`jax.jacrev`, three outputs). The measures are
the window means of `smooth_terms` (the same ones the schedule optimiser minimises), so
they are differentiable counterparts of `classify`'s time fractions, not equal to them.

Gradients of a chaotic run grow with the differentiated horizon (benchmarks/gradient_cost.py
`--norms`), so the default horizon is short (20 s, the first 10 s discarded as the
transient, the measures taken over the last 10 s): the result is a local, finite-horizon
sensitivity. Where the bit stays on the rock the measures are smooth
and the gradient is well conditioned; in a bouncing run, compare signs and orders of
magnitude, not digits.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..model.inputs import ConstantInput
from ..model.params import FIELD_INFO, PARAMETER_INFO, DrillString
from ..solve.results import RESULT_MESSAGES, RESULTS
from ..solve.settings import SMOOTH, SolveSettings, resolve_settings
from ..solve.integrate import build_field, check_t1, check_y0, named_start, run_field, start_as_data
from .measures import ObjectiveWeights, smooth_terms
from .regime import default_t_transient

__all__ = ["sensitivities", "Sensitivities"]

MEASURES = ("bounce", "stick_slip", "whirl")
# n_b (the number of bit lobes) is a count: its derivative exists in the model's formulas
# but grows with the accumulated bit angle (∂ sin(n_b φ)/∂n_b = φ cos(n_b φ)) and would top
# every ranking without meaning. It can still be asked for by name.
DEFAULT_FIELDS = tuple(f for f in PARAMETER_INFO if f != "n_b")  # and a top drive's gains, where p has one

# Below this, a dimensionless measure and its scaled sensitivities are noise, not signal:
# the measures are means of O(1) smooth terms from a solve at rtol 1e-7 (`SMOOTH`), so values
# of 1e-22 (stick-slip where the bit never slows) are round-off and are not ranked.
SENSITIVITY_FLOOR = 1e-8


@dataclasses.dataclass(frozen=True)
class Sensitivities:
    """Result of `sensitivities`.

    - `values`: the three measures at the operating point (dimensionless).
    - `gradient[m][f]`: ∂m/∂f in units of the measure per unit of field `f` (SI; rpm in
      rev/min).
    - `scaled[m][f]`: f · ∂m/∂f, the change of the measure for a 100% change of f to first
      order: comparable across fields of different units.
    - `fields`: the differentiated fields, `params`: the operating point (`to_dict()`).
    - `settings`: the run (`t1`, `t_transient`, `save_dt` in s) and the solve settings.

    Its figure is `jaxdrill.plots.sensitivity_bars`.
    """

    values: dict
    gradient: dict
    scaled: dict
    fields: tuple
    params: dict
    settings: dict

    floor: float = SENSITIVITY_FLOOR

    def negligible(self, measure: str) -> bool:
        """True where the measure and every |f·∂m/∂f| are below `floor`: nothing to rank."""
        if measure not in MEASURES:
            raise ValueError(f"`measure` must be one of {MEASURES}, got {measure!r}.")
        scaled = [abs(v) for v in self.scaled[measure].values()]
        return abs(self.values[measure]) < self.floor and max(scaled, default=0.0) < self.floor

    def ranked(self, measure: str = "bounce") -> list[tuple[str, float]]:
        """Fields sorted by |scaled sensitivity| of `measure`, largest first."""
        if measure not in MEASURES:
            raise ValueError(f"`measure` must be one of {MEASURES}, got {measure!r}.")
        items = self.scaled[measure].items()
        return sorted(items, key=lambda kv: -abs(kv[1]))

    def table(self, measure: str = "bounce", top: int | None = None) -> str:
        """A text table of the ranked scaled sensitivities of `measure` (a measure below
        `floor` is reported as negligible, not ranked)."""
        if self.negligible(measure):
            return (f"{measure} = {self.values[measure]:.3g}: negligible (the measure and every |f·∂m/∂f| are "
                    f"below the floor {self.floor:g}); not ranked")
        rows = self.ranked(measure)[:top]
        lines = [f"{measure} = {self.values[measure]:.4g}; f·∂/∂f, largest first (below {self.floor:g}: noise)",
                 f"{'field':>16s} {'f·∂m/∂f':>12s} {'∂m/∂f':>12s} unit of f"]
        for f, v in rows:
            lines.append(f"{f:>16s} {v:+12.4g} {self.gradient[measure][f]:+12.4g} {FIELD_INFO[f].unit}")
        return "\n".join(lines)


def _check_arguments(p, t1, t_transient, save_dt, fields, y0, settings, shortcuts):
    """The checked arguments of `sensitivities`: (settings, t1, t_transient, fields, y0),
    or `TypeError`/`ValueError` naming the argument and its value."""
    if not isinstance(p, DrillString):
        raise TypeError(f"`p` must be a jaxdrill.DrillString, got {type(p).__name__}.")
    if any(np.ndim(p.get(f)) != 0 for f in p.field_names()):
        raise ValueError("`p` must be a single operating point (scalar fields), not a batch.")
    settings = resolve_settings(settings, SMOOTH, shortcuts)
    if settings.contact != "smooth":
        raise ValueError(f"`contact` must be 'smooth' for sensitivities, got {settings.contact!r}.")
    t1 = check_t1(t1)
    try:
        t_tr = float(default_t_transient(t1, t_transient))
    except (TypeError, ValueError):
        raise ValueError(f"`t_transient` must be a number of seconds, got {t_transient!r}.") from None
    if not (0 <= t_tr < t1):
        raise ValueError(f"`t_transient` must be in [0, t1={t1:g}) s, got {t_transient!r}.")
    if not (np.isfinite(save_dt) and 0 < save_dt <= t1 - t_tr):
        raise ValueError(f"`save_dt` must be in (0, t1 - t_transient = {t1 - t_tr:g}] s, got {save_dt!r}.")
    known = p.field_names()  # with a top drive, its gains too
    fields = (DEFAULT_FIELDS + known[len(PARAMETER_INFO):]) if fields is None else tuple(fields)
    bad = [f for f in fields if f not in known]
    if bad or not fields:
        raise ValueError(f"`fields` must be names among {list(known)}, got {list(fields)}.")
    y0a = check_y0(y0, p)
    return settings, t1, t_tr, fields, None if y0a is None else jnp.asarray(y0a)


def sensitivities(
    p: DrillString,
    *,
    t1: float = 20.0,
    t_transient: float | None = None,
    fields=None,
    weights: ObjectiveWeights = ObjectiveWeights(),
    y0=None,
    save_dt: float = 0.01,
    settings: SolveSettings | None = None,
    **shortcuts,
) -> Sensitivities:
    """Gradients of smooth bounce, stick-slip and whirl measures with respect to the fields
    of `p` (reverse mode through a smooth-contact diffrax solve).

    **Arguments**

    - `p`: the operating point, a scalar `DrillString`.
    - `t1` (s, default 20): the run, from the initial state (which depends on the fields
      too: docs/model.md section 5, so its dependence is part of the derivative unless `y0` is
      given). `t_transient` (s): the discarded start of the run, in [0, t1); the measures
      are means over t_transient ≤ t ≤ t1. Default the package's rule min(100 s, t1/2)
      (`default_t_transient`): 10 s for the default t1.
    - `fields`: names to differentiate (default every numeric field of docs/model.md section 4
      except the lobe count `n_b`, whose derivative grows with the bit angle; name it to
      include it).
    - `weights`: the widths of the measures (`ObjectiveWeights`; only the widths and
      `stick_tol` are used here).
    - `save_dt`: spacing of the measured samples (s).
    - `settings`: the solve (default `SMOOTH`: Dopri5, rtol 1e-7, atol 1e-9, smooth
      contact of width 1e-4 m); its fields also as keyword shortcuts (`delta=`, `rtol=`,
      `solver=`, ...). The contact must be "smooth" (the exact law has no useful
      derivative at the switch).

    Returns a `Sensitivities`. Raises `ValueError` on bad arguments and `RuntimeError`
    (naming the result code) if the solve fails.
    """
    settings, t1, t_tr, fields, y0a = _check_arguments(p, t1, t_transient, save_dt, fields, y0, settings, shortcuts)
    n = int(round((t1 - t_tr) / save_dt)) + 1
    ts = jnp.linspace(t_tr, t1, n)
    # Reverse mode costs the same for one field or all of them, so the compiled function
    # always differentiates every field (one compilation serves any `fields`).
    theta = {f: jnp.asarray(p.get(f), float) for f in p.field_names()}
    # One compiled function gives the values (as aux) and the Jacobian. The settings'
    # numbers (tolerances, delta) are traced: a new one does not recompile. The step
    # budget follows the horizon (`SolveSettings.steps_for`), so a new t1 does.
    max_steps = settings.steps_for(t1, differentiated=True)
    q, start = start_as_data(p)  # without y0: p's named start, as data (one compilation for every start)
    jac, (measures, code) = _jacobian(theta, q, (start, y0a), ts, jnp.asarray(t1), weights, settings, max_steps)
    code = int(code)
    if code != RESULTS.SUCCESS:
        raise RuntimeError(f"sensitivities: the solve failed: {RESULT_MESSAGES.get(code, code)} (code {code}).")
    values = {m: float(measures[m]) for m in MEASURES}
    gradient = {m: {f: float(jac[m][f]) for f in fields} for m in MEASURES}
    scaled = {m: {f: float(theta[f]) * gradient[m][f] for f in fields} for m in MEASURES}
    for m in MEASURES:
        badg = [f for f, v in gradient[m].items() if not np.isfinite(v)]
        if badg:
            raise RuntimeError(f"sensitivities: non-finite gradient of {m} with respect to {badg}.")
    record = dict(t1=t1, t_transient=t_tr, save_dt=save_dt, **settings.to_dict())
    return Sensitivities(values, gradient, scaled, fields, p.to_dict(), record)


def _measures(theta, p, start, ts, t1, w, settings, max_steps):
    q = eqx.tree_at(lambda m: [m.get(f) for f in theta], p, [theta[f] for f in theta])
    inputs = ConstantInput.from_params(q)
    # t1 is traced here, so the step budget comes from the caller (concrete);
    # diffrax's default adjoint checkpoints it.
    settings = settings.replace(max_steps=max_steps)
    field = build_field(q, inputs, settings)
    index, y0 = start  # the named start (it depends on the fields: differentiated too), or a given y0
    sol = run_field(field, named_start(field, index) if y0 is None else y0, ts, t1, settings)
    ys, code = sol.ys, sol.code
    omega = jnp.broadcast_to(inputs(ts[0])[0], ts.shape)
    bounce, stick, whirl = smooth_terms(ys, omega, q, w)
    return {"bounce": jnp.mean(bounce), "stick_slip": jnp.mean(stick), "whirl": jnp.mean(whirl)}, code


@eqx.filter_jit
def _jacobian(theta, p, start, ts, t1, w, settings, max_steps):
    def f(th):
        m, code = _measures(th, p, start, ts, t1, w, settings, max_steps)
        return m, (m, code)

    return jax.jacrev(f, has_aux=True)(theta)
