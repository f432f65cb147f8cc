"""The model: parameters → derived coefficients → contact laws → inputs → vector field
(docs/model.md sections 1-5)."""

from .coefficients import Coefficients as Coefficients
from .coefficients import PipeChain as PipeChain
from .coefficients import derive as derive
from .contact import cutting as cutting
from .contact import friction as friction
from .contact import penetration_force as penetration_force
from .inputs import AbstractInput as AbstractInput
from .layout import StateLayout as StateLayout
from .layout import state_layout as state_layout
from .inputs import ConstantInput as ConstantInput
from .params import FIELD_INFO as FIELD_INFO
from .params import PARAMETER_INFO as PARAMETER_INFO
from .params import START_STATES as START_STATES
from .params import DrillString as DrillString
from .params import ParameterInfo as ParameterInfo
from .params import implausible_fields as implausible_fields
from .params import static_lateral_stiffness as static_lateral_stiffness
from .ranges import PLAUSIBLE as PLAUSIBLE
from .ranges import PlausibilityWarning as PlausibilityWarning
from .perturbation import Perturbation as Perturbation
from .perturbation import perturb_states as perturb_states
from .params import rpm_to_rad_s as rpm_to_rad_s
from .presets import presets as presets
from .schedule import Schedule as Schedule
from .top_drive import TOP_DRIVE_INFO as TOP_DRIVE_INFO
from .top_drive import TopDrive as TopDrive
from .uncertainty import Uncertainty as Uncertainty
from .units import parse_quantity as parse_quantity
from .vector_field import STATE_NAMES as STATE_NAMES
from .vector_field import DrillStringField as DrillStringField
from .vector_field import Forces as Forces
from .vector_field import initial_state as initial_state
from .vector_field import state_names as state_names
