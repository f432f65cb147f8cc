"""jaxdrill: the four-degree-of-freedom axial-torsional-lateral nonsmooth drill-string model
(Moraes & Savi's extension of Christoforou & Yigit), simulated with diffrax in float64.

```python
import jaxdrill as jd
p = jd.presets["bounce_whirl"]
tr = jd.simulate(p, t1=200.0)
reg = jd.classify(tr, p)          # window t >= min(100 s, t1/2)
jd.PARAMETER_INFO["wob"].unit     # 'N': every field's unit, default, valid range
```

The package reads as the data flows (docs/model.md is the model's reference):
`jaxdrill.model` (parameters → coefficients → contact laws → inputs and schedules →
vector field), `jaxdrill.solve` (settings, simulate, trajectories, result codes),
`jaxdrill.analysis` (classification, smooth measures, sensitivities, spectra), `jaxdrill.sweeps`
(grids, engines, results), `jaxdrill.optimise` (replay, objective, optimiser),
`jaxdrill.plots` and `jaxdrill.cli`. The names below are the public API; everything else
is reachable from its subpackage.
"""

import jax as _jax

# float64 is enabled at import, not left to the user (as diffrax does), because the model
# is wrong without it: contact penetrations of ~1e-5 m ride on states of order 1.
_jax.config.update("jax_enable_x64", True)

from .analysis.regime import Regime as Regime
from .analysis.regime import classify as classify
from .analysis.regime import REGIME_NAMES as REGIME_NAMES
from .analysis.regime import PenetrationWarning as PenetrationWarning
from .analysis.sensitivity import sensitivities as sensitivities
from .analysis.spectrum import natural_frequencies as natural_frequencies
from .analysis.spectrum import spectrum as spectrum
from .analysis.axial import AxialResponse as AxialResponse
from .analysis.axial import axial_response as axial_response
from .model.coefficients import derive as derive
from .model.params import PARAMETER_INFO as PARAMETER_INFO
from .model.params import DrillString as DrillString
from .model.ranges import PlausibilityWarning as PlausibilityWarning
from .model.perturbation import Perturbation as Perturbation
from .model.presets import presets as presets
from .model.schedule import Schedule as Schedule
from .model.top_drive import TopDrive as TopDrive
from .model.uncertainty import Uncertainty as Uncertainty
from .model.vector_field import initial_state as initial_state
from .model.vector_field import state_names as state_names
from .model.layout import StateLayout as StateLayout
from .model.layout import state_layout as state_layout
from .optimise.descent import Descent as Descent
from .optimise.descent import Robust as Robust
from .optimise.descent import Validation as Validation
from .optimise.optimiser import optimise_schedule as optimise_schedule
from .optimise.replay import replay_strategy as replay_strategy
from .optimise.robust import validate_schedules as validate_schedules
from .optimise.top_drive import tune_top_drive as tune_top_drive
from .solve.results import Trajectory as Trajectory
from .solve.settings import SolveSettings as SolveSettings
from .solve.integrate import simulate as simulate
from .sweeps.result import SweepResult as SweepResult
from .sweeps.driver import sweep as sweep
from .sweeps.driver import sweep_estimate as sweep_estimate
from .sweeps.basin import basin_stability as basin_stability
from .sweeps.basin import safe_region as safe_region
from .sweeps.basin import whirl_threshold as whirl_threshold
from .sweeps.uncertainty import sobol_indices as sobol_indices

from .version import __version__ as __version__

# The public API (docs/api/): every name re-exported above, by subpackage in the order data
# flows (model, solve, analysis, sweeps, optimise). The subpackages themselves, `plots` and
# `cli` are imported by name (`from jaxdrill import plots`); `__version__` is not listed.
__all__ = [
    # jaxdrill.model
    "DrillString", "PARAMETER_INFO", "PlausibilityWarning", "presets", "TopDrive", "derive",
    "StateLayout", "state_layout", "state_names", "initial_state", "Schedule", "Perturbation",
    "Uncertainty",
    # jaxdrill.solve
    "SolveSettings", "simulate", "Trajectory",
    # jaxdrill.analysis
    "classify", "Regime", "REGIME_NAMES", "PenetrationWarning", "spectrum", "natural_frequencies",
    "axial_response", "AxialResponse", "sensitivities",
    # jaxdrill.sweeps
    "sweep", "sweep_estimate", "SweepResult", "basin_stability", "whirl_threshold", "safe_region",
    "sobol_indices",
    # jaxdrill.optimise
    "replay_strategy", "optimise_schedule", "Descent", "Robust", "Validation", "tune_top_drive",
    "validate_schedules",
]


def __dir__():
    return sorted(set(globals()) - {"_jax"})
