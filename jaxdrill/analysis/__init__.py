"""Analysis of runs: critical vibrations (`classify`, the per-point `Regime` record),
smooth differentiable measures of them, parameter sensitivities, amplitude spectra and the
model's natural frequencies, and the axial mode's linear bit-bounce boundary."""

from .regime import DEFAULT_N_PEAKS as DEFAULT_N_PEAKS
from .regime import FLAG_NAMES as FLAG_NAMES
from .regime import METRIC_INFO as METRIC_INFO
from .regime import PEAK_VARIABLES as PEAK_VARIABLES
from .regime import REGIME_NAMES as REGIME_NAMES
from .regime import SEVERITY_CONVENTION as SEVERITY_CONVENTION
from .regime import STICK_TOL as STICK_TOL
from .regime import WALL_PENETRATION_LIMIT as WALL_PENETRATION_LIMIT
from .regime import PenetrationWarning as PenetrationWarning
from .regime import Regime as Regime
from .regime import classify as classify
from .regime import classify_window as classify_window
from .regime import default_t_transient as default_t_transient
from .regime import point_record as point_record
from .measures import ObjectiveWeights as ObjectiveWeights
from .measures import smooth_terms as smooth_terms
from .sensitivity import Sensitivities as Sensitivities
from .sensitivity import sensitivities as sensitivities
from .spectrum import SPECTRUM_VARIABLES as SPECTRUM_VARIABLES
from .spectrum import NaturalFrequencies as NaturalFrequencies
from .spectrum import Spectrum as Spectrum
from .spectrum import natural_frequencies as natural_frequencies
from .spectrum import spectrum as spectrum
from .axial import AxialResponse as AxialResponse
from .axial import axial_response as axial_response
from .sobol import SobolIndices as SobolIndices
from .sobol import sobol_estimate as sobol_estimate
