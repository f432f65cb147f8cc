"""jaxdrill: the four-degree-of-freedom axial-torsional-lateral nonsmooth drill-string model
(Moraes & Savi's extension of Christoforou & Yigit), simulated with diffrax in float64.

The public API (MODEL.md section 7):

```python
import jaxdrill as jd
p = jd.presets["bounce_whirl"]
tr = jd.simulate(p, t1=200.0)
reg = jd.classify(tr, p, t_transient=100.0)
```
"""

import jax as _jax

# The model needs float64: contact penetrations are ~1e-3 m on states of order 1.
_jax.config.update("jax_enable_x64", True)

from ._params import DrillString as DrillString
from ._params import Coefficients as Coefficients
from ._params import derive as derive
from ._params import presets as presets
from ._params import rpm_to_rad_s as rpm_to_rad_s
from ._contact import friction as friction
from ._inputs import AbstractInput as AbstractInput
from ._inputs import ConstantInput as ConstantInput
from ._vector_field import DrillStringField as DrillStringField
from ._vector_field import initial_state as initial_state
from ._simulate import simulate as simulate
from ._simulate import Trajectory as Trajectory
from ._simulate import SimulationError as SimulationError
from ._simulate import RESULT_MESSAGES as RESULT_MESSAGES
from ._classify import classify as classify
from ._classify import Regime as Regime
from ._schedule import Schedule as Schedule
from ._sweep import sweep as sweep
from ._sweep import SweepResult as SweepResult
from ._sweep import SweepInterrupted as SweepInterrupted
from ._sweep import REGIME_NAMES as REGIME_NAMES
from ._optimise import replay_strategy as replay_strategy
from ._optimise import paper_strategy_rpm as paper_strategy_rpm
from ._optimise import paper_strategy_rpm_wob as paper_strategy_rpm_wob
from ._optimise import ObjectiveWeights as ObjectiveWeights
from ._optimise import schedule_params as schedule_params
from ._optimise import schedule_objective as schedule_objective
from ._optimise import evaluate_schedule as evaluate_schedule
from ._optimise import optimise_schedule as optimise_schedule
from ._optimise import OptimiseResult as OptimiseResult
from ._optimise import plot_schedule as plot_schedule
from ._sensitivity import sensitivities as sensitivities
from ._sensitivity import Sensitivities as Sensitivities

__version__ = "0.1.0"
