"""Sweeps over grids of operating points: planning, the chunks and their engines (vmap of
diffrax solves, the lane-refilling integrator, the compiled native kernel), where they run
(`Execution`: locally, on a Dask cluster, in parts), resumable chunk files, the
`SweepResult` pytree of per-point records, basin stability, whirl thresholds and the safe
region under uncertainty, Sobol' indices of a regime or metric under uncertain parameters."""

from .plan import default_lanes as default_lanes
from .result import SweepResult as SweepResult
from .execution import Execution as Execution
from .driver import SweepInterrupted as SweepInterrupted
from .driver import sweep as sweep
from .driver import sweep_estimate as sweep_estimate
from .estimate import SweepEstimate as SweepEstimate
from .basin import BasinResult as BasinResult
from .basin import WhirlThreshold as WhirlThreshold
from .basin import basin_stability as basin_stability
from .basin import SafeRegion as SafeRegion
from .basin import safe_region as safe_region
from .basin import whirl_threshold as whirl_threshold
from .uncertainty import sobol_indices as sobol_indices
