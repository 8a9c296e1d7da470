"""Joint-space motion planning with OMPL's RRT-Connect against `ArmCollisionChecker`, then path simplification.

OMPL draws every random number from generators seeded, as they are made, from one process-wide seed; each
`plan` call sets that seed and makes its planner, samplers and simplifier afresh, so the same call with the same
seed gives the same path, whatever was planned before in the process. The budget is a number of collision checks
(the same on any machine), the wall-clock limit only a safety stop.
"""

from __future__ import annotations

import threading
import time
from typing import Sequence

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from control.planning.collision import ArmCollisionChecker
from control.planning.errors import NoPathFound, NoValidGoal, StartInCollision
from control.planning.params import PlanningParams
from control.planning.path import JointPath

ou.setLogLevel(ou.LOG_NONE)  # its messages would interleave with the episode's; failures come back as errors
_OMPL_SEED = threading.Lock()  # the seed is process-wide: one planning call at a time


class JointSpacePlanner:
    """Collision-free joint paths for the 7 arm joints: the straight segment when it is clear, else RRT-Connect
    (OMPL) to any of the goal configurations offered, simplified (shortcuts, vertex reduction)."""

    def __init__(self, checker: ArmCollisionChecker, params: PlanningParams):
        self.checker, self.params = checker, params

    def plan(self, start: np.ndarray, goals: Sequence[np.ndarray], seed: int) -> JointPath:
        """A path from `start` to the first reachable of `goals` (arm configurations, rad). Raises
        StartInCollision, NoValidGoal or NoPathFound (each a `PlanningError`) with the reason in words."""
        with self.checker.applied():
            return self._plan(start, goals, seed)

    def _plan(self, start: np.ndarray, goals: Sequence[np.ndarray], seed: int) -> JointPath:
        t0 = time.perf_counter()
        checker, p = self.checker, self.params
        checks0 = checker.checks
        start = np.asarray(start, dtype=float)
        if not checker.valid(start):
            hit = checker.closest_contact(start)
            raise StartInCollision("the start configuration is " + (
                f"closer than the clearance: {hit.describe()}" if hit else "outside the joint limits"))
        valid = [(i, np.asarray(g, dtype=float)) for i, g in enumerate(goals) if checker.valid(g)]
        if not valid:
            hits = [checker.closest_contact(g) for g in goals]
            said = "; ".join(h.describe() for h in hits if h is not None) or "outside the joint limits"
            raise NoValidGoal(f"none of {len(goals)} goal configurations is clear ({said})")
        for i, goal in valid:
            if checker.segment_valid(start, goal, p.check_step):
                return JointPath(np.stack([start, goal]), "direct", time.perf_counter() - t0,
                                 checker.checks - checks0, i)
        with _OMPL_SEED:
            waypoints = self._rrt_connect(start, [g for _, g in valid], seed, checks0)
        reached = int(np.argmin([np.linalg.norm(waypoints[-1] - g) for _, g in valid]))
        for a, b in zip(waypoints[:-1], waypoints[1:]):
            if not checker.segment_valid(a, b, p.check_step):  # OMPL checks at its own resolution: check again
                raise NoPathFound("the simplified path passes closer than the clearance between its waypoints")
        return JointPath(waypoints, "RRTConnect", time.perf_counter() - t0, checker.checks - checks0,
                         valid[reached][0])

    def _rrt_connect(self, start: np.ndarray, goals: list[np.ndarray], seed: int, checks0: int) -> np.ndarray:
        checker, p = self.checker, self.params
        n = checker.nq
        ou.RNG.setSeed(int(seed) + 1)  # OMPL reads a seed of 0 as "pick one"
        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        ends = np.vstack([start, *goals])  # the IK's configurations may lie nearer a limit than the margin
        low, high = np.minimum(checker.lower, ends.min(axis=0)), np.maximum(checker.upper, ends.max(axis=0))
        for j in range(n):
            bounds.setLow(j, float(low[j]))
            bounds.setHigh(j, float(high[j]))
        space.setBounds(bounds)
        setup = og.SimpleSetup(space)
        setup.setStateValidityChecker(lambda s: checker.clear([s[j] for j in range(n)]))
        si = setup.getSpaceInformation()
        si.setStateValidityCheckingResolution(p.check_step / space.getMaximumExtent())
        state = space.allocState()
        for j in range(n):
            state[j] = float(start[j])
        setup.setStartState(state)
        goal = ob.GoalStates(si)
        for g in goals:
            s = space.allocState()
            for j in range(n):
                s[j] = float(g[j])
            goal.addState(s)
        setup.setGoal(goal)
        planner = og.RRTConnect(si)
        planner.setRange(p.range)
        setup.setPlanner(planner)
        budget = ob.PlannerTerminationCondition(lambda: checker.checks - checks0 > p.max_checks)
        status = setup.solve(ob.plannerOrTerminationCondition(budget, ob.timedPlannerTerminationCondition(
            p.time_limit)))
        if not setup.haveExactSolutionPath():
            raise NoPathFound(f"RRT-Connect found no path ({status.asString()}) within {p.max_checks} collision "
                              f"checks and {p.time_limit:.1f} s, to any of {len(goals)} goal configurations")
        path = setup.getSolutionPath()
        og.PathSimplifier(si).simplifyMax(path)
        return np.array([[s[j] for j in range(n)] for s in path.getStates()])
