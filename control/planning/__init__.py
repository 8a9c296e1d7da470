"""Joint-space motion planning for the free-space motions: a whole-arm collision checker on the IK's reduced
model, OMPL's RRT-Connect with path simplification, goal configurations from the IK, and jerk-limited time
parameterisation (ruckig) sampled at the control period for the joint servo. The contact-rich motions (the last
approach to the grasp, the tilt about the mouth) stay with the differential IK.
"""

from control.planning.collision import ArmCollisionChecker, ArmGeoms, Contact, Upright, arm_geoms, ik_arm_geoms
from control.planning.free_space import FreeSpacePlanner, PlannedMotion, TimedPath
from control.planning.errors import (NoPathFound, NoValidGoal, OffTheLine, PlanningError, StartInCollision,
                                     TrajectoryError)
from control.planning.goals import goal_configurations
from control.planning.params import PlanningParams
from control.planning.path import JointPath
from control.planning.planner import JointSpacePlanner
from control.planning.trajectory import JointLimits, JointTrajectory, time_parameterise

__all__ = [
    "ArmCollisionChecker",
    "ArmGeoms",
    "Contact",
    "FreeSpacePlanner",
    "JointLimits",
    "JointPath",
    "JointSpacePlanner",
    "JointTrajectory",
    "NoPathFound",
    "NoValidGoal",
    "OffTheLine",
    "PlanningError",
    "PlannedMotion",
    "PlanningParams",
    "StartInCollision",
    "TimedPath",
    "TrajectoryError",
    "Upright",
    "arm_geoms",
    "goal_configurations",
    "ik_arm_geoms",
    "time_parameterise",
]
