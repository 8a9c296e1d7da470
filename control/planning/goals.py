"""Goal configurations for a tool pose from several seeds of the differential IK."""

from __future__ import annotations

import mink
import numpy as np

from control.ik import DifferentialIK
from control.planning.collision import ArmCollisionChecker
from control.planning.params import PlanningParams


def goal_configurations(ik: DifferentialIK, pose: mink.SE3, nominal: np.ndarray, checker: ArmCollisionChecker,
                        params: PlanningParams, rng: np.random.Generator, rotation_tolerance: float
                        ) -> list[np.ndarray]:
    """Arm configurations (rad) that put the tool at `pose` (world frame) within `params.goal_tolerance` m and
    `rotation_tolerance` rad, each clear by the checker: the IK solved without its collision limit (the
    checker judges the result) from `nominal`, then from `params.goal_seeds - 1` seeds drawn from `rng` within
    `goal_seed_spread` rad of it; distinct ones only (0.05 rad apart), in the order found. The IK's configuration
    is restored afterwards."""
    saved = ik.q
    out: list[np.ndarray] = []
    spread = params.goal_seed_spread
    with checker.applied():
        return _solve(ik, pose, nominal, checker, params, rng, rotation_tolerance, out, saved, spread)


def _solve(ik, pose, nominal, checker, params, rng, rotation_tolerance, out, saved, spread) -> list[np.ndarray]:
    try:
        for k in range(params.goal_seeds):
            seed = np.asarray(nominal, dtype=float) if k == 0 else \
                np.clip(nominal + rng.uniform(-spread, spread, len(nominal)), checker.lower, checker.upper)
            ik.reset(seed)
            rep = ik.solve(pose, collision=False, max_iterations=params.goal_max_iterations)
            if rep.position_error > params.goal_tolerance or rep.rotation_error > rotation_tolerance:
                continue
            if not checker.valid(rep.q) or any(np.linalg.norm(rep.q - q) < 0.05 for q in out):
                continue
            out.append(rep.q)
    finally:
        ik.reset(saved)
    return out
