"""Mitigation: replay RPM/WOB schedules on the exact model stage by stage
(`replay_strategy`, `Stage` records), and optimise them by gradient descent through the
smooth-contact solver (replay → objective → projection → optimiser); tune the top drive's
gains the same way (`top_drive.tune_top_drive`); both through one descent driver and its
option objects (`descent`: `Descent`, `Robust`, `Validation`); robust designs under
uncertain parameters and their held-out validation (`robust`)."""

from .descent import Descent as Descent
from .descent import Robust as Robust
from .descent import Validation as Validation
from .objective import expected_objective as expected_objective
from .objective import schedule_objective as schedule_objective
from .objective import schedule_params as schedule_params
from .optimiser import Evaluation as Evaluation
from .optimiser import OptimiseResult as OptimiseResult
from .optimiser import ScheduleObjective as ScheduleObjective
from .optimiser import SearchSpace as SearchSpace
from .optimiser import optimise_schedule as optimise_schedule
from .replay import Stage as Stage
from .replay import paper_strategy_rpm as paper_strategy_rpm
from .replay import paper_strategy_rpm_wob as paper_strategy_rpm_wob
from .replay import replay_strategy as replay_strategy
from .robust import final_stage_records as final_stage_records
from .robust import quantile_table as quantile_table
from .robust import validate_schedules as validate_schedules
from .top_drive import TopDriveObjective as TopDriveObjective
from .top_drive import TuneResult as TuneResult
from .top_drive import points_of as points_of
from .top_drive import tune_top_drive as tune_top_drive
from .top_drive import validate_top_drives as validate_top_drives
