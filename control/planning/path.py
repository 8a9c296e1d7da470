"""A planned joint-space path: straight segments between waypoints, and what planning it cost."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class JointPath:
    """Waypoints (n, 7) of arm configurations (rad), joined by straight joint-space segments, each checked
    collision-free; `planner`: what found it ("direct" when the straight segment start -> goal was already
    clear, else the OMPL planner's name); `planning_time` (s, wall clock) and `checks` (configurations checked)
    spent finding it; `goal_index`: which of the goals offered it reaches."""

    waypoints: np.ndarray
    planner: str
    planning_time: float
    checks: int
    goal_index: int = 0

    @property
    def length(self) -> float:
        """Joint-space length (rad, Euclidean over the 7 joints, summed over the segments)."""
        return float(np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1).sum())

    @property
    def start(self) -> np.ndarray:
        return self.waypoints[0]

    @property
    def goal(self) -> np.ndarray:
        return self.waypoints[-1]
