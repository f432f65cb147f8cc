"""Solving the model: one settings object, the diffrax solve of one run (`simulate`), its
`Trajectory` and result codes, and the lane-refilling batched engine of sweeps."""

from .results import RESULT_MESSAGES as RESULT_MESSAGES
from .results import RESULTS as RESULTS
from .results import SimulationError as SimulationError
from .results import Trajectory as Trajectory
from .settings import EXACT as EXACT
from .settings import SMOOTH as SMOOTH
from .settings import SolveSettings as SolveSettings
from .integrate import simulate as simulate
from .integrate import solve_arrays as solve_arrays
