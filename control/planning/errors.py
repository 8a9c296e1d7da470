"""Why a joint-space motion could not be planned."""

from __future__ import annotations


class PlanningError(Exception):
    """No collision-free joint path (or no trajectory along one) was found; `detail` says why, in words."""

    def __init__(self, detail: str):
        super().__init__(detail)
        self.detail = detail


class StartInCollision(PlanningError):
    """The configuration the motion starts from is closer to an obstacle than the planner's clearance."""


class NoValidGoal(PlanningError):
    """No goal configuration is within the joint limits and clear of the obstacles."""


class NoPathFound(PlanningError):
    """The sampling-based planner used up its budget without connecting the start to a goal."""


class TrajectoryError(PlanningError):
    """The time parameterisation failed (limits that are not positive, or the generator's own error)."""


class OffTheLine(PlanningError):
    """A motion that must keep the tool on a straight line (the approach's descent beside the bottle, which the
    planner's obstacles do not include) would stray from it by more than the tolerance along the joint path."""
