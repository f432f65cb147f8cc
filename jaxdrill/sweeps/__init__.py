"""Sweeps over grids of operating points: planning, the two batched engines (vmap of
diffrax solves, and the lane-refilling integrator), resumable chunk files, and the
`SweepResult` pytree of per-point records."""

from .plan import default_lanes as default_lanes
from .result import REGIME_NAMES as REGIME_NAMES
from .result import SweepResult as SweepResult
from .driver import SweepInterrupted as SweepInterrupted
from .driver import sweep as sweep
from .basin import BasinResult as BasinResult
from .basin import WhirlThreshold as WhirlThreshold
from .basin import basin_stability as basin_stability
from .basin import whirl_threshold as whirl_threshold
