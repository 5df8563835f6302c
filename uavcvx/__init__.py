"""uavcvx: joint trajectory, user scheduling and power design for multi-UAV wireless networks.

Two published approaches on the same instances: BCD with successive convex approximation
(Wu, Zeng & Zhang 2018) and the direct non-convex block solves of the K-means + GA paper, plus
their hybrid and the static / circular baselines.
"""
from __future__ import annotations

from . import channel, channels, objectives, units
from .bcd import BACKENDS, METHODS, solve
from .blocks import (BlockResult, QPPowerBlock, QPTrajectoryBlock, SCAJointBlock, SCAPowerBlock,
                     SCATrajectoryBlock, ScheduleBlock, binary_schedule, integer_schedule,
                     optimize_schedule)
from .channel import objective_value, rates, sinr, user_rates
from .channels import CHANNELS, Channel, FreeSpace
from .objectives import OBJECTIVES, Objective
from .check import CheckReport, check
from .errors import OptionsError, ResultFileError, ScenarioError, UavcvxError
from .init import INITS, initial_trajectory
from .records import IterationRecord
from .scenario import Scenario, default_scenario
from .solution import Solution

__version__ = "0.1.0"

__all__ = [
    "Scenario", "default_scenario", "solve", "Solution", "check", "CheckReport",
    "METHODS", "OBJECTIVES", "BACKENDS", "INITS", "initial_trajectory",
    "ScheduleBlock", "optimize_schedule", "integer_schedule", "binary_schedule",
    "SCATrajectoryBlock", "QPTrajectoryBlock", "SCAJointBlock", "SCAPowerBlock", "QPPowerBlock", "BlockResult",
    "rates", "sinr", "user_rates", "objective_value", "channel", "units",
    "objectives", "Objective", "channels", "Channel", "FreeSpace", "CHANNELS",
    "UavcvxError", "ScenarioError", "OptionsError", "ResultFileError", "IterationRecord", "__version__",
]
