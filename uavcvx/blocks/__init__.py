"""The per-block subproblems: scheduling, trajectory, power (convex SCA and non-convex forms)."""
from __future__ import annotations

from .base import BlockResult
from .joint import SCAJointBlock
from .joint_schedule import SCAFullBlock, SCAStagedBlock
from .power import QPPowerBlock, SCAPowerBlock, power_lower_bound
from .scheduling import (ScheduleBlock, binary_schedule, clean_schedule, integer_schedule,
                         optimize_schedule, subslot_timetable)
from .trajectory import QPTrajectoryBlock, SCATrajectoryBlock, trajectory_lower_bound

__all__ = [
    "BlockResult", "ScheduleBlock", "optimize_schedule", "integer_schedule", "binary_schedule",
    "subslot_timetable", "clean_schedule", "SCATrajectoryBlock", "QPTrajectoryBlock",
    "trajectory_lower_bound", "SCAJointBlock", "SCAFullBlock", "SCAStagedBlock", "SCAPowerBlock",
    "QPPowerBlock", "power_lower_bound",
]
