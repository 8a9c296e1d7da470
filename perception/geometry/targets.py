"""From perceived objects and one depth image to the task targets: the grasp, the pour point, the obstacles.

World frame z up, metres.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from perception.geometry.bottle import estimate_bottle, grasp_from_bottle, on_bottle, surface_around
from perception.geometry.container import best_container, container_targets
from perception.geometry.obstacles import obstacles_by_part, part_clouds
from perception.geometry.params import GeometryParams
from perception.geometry.points import backproject, near_axis_xy
from perception.geometry.types import (AFF_CONTAIN, AFF_WRAP_GRASP, CLASS_BOTTLE, MIN_POINTS, GeometryError,
                                       Intrinsics, NoGraspTarget, PerceivedObject, TaskTargets)


def compute_task_targets(objects: Sequence[PerceivedObject], depth: np.ndarray, intrinsics: Intrinsics,
                         world_from_camera: np.ndarray, target_class: int, robot_base_xy: Sequence[float],
                         params: GeometryParams) -> TaskTargets:
    """TaskTargets from perceived objects: the best-scoring bottle and container of `target_class`.

    Raises NoGraspTarget or NoPourTarget (GeometryErrors) naming what is missing (no bottle, no target, too few
    points, a degenerate fit), so that the episode can report `no_grasp_target` / `no_pour_target`.
    """
    def cloud(mask: np.ndarray) -> np.ndarray:
        return backproject(mask, depth, intrinsics, world_from_camera)

    bottles = sorted((o for o in objects if o.class_id == CLASS_BOTTLE), key=lambda o: -o.score)
    if not bottles:
        raise NoGraspTarget("no bottle among the perceived objects")
    b, c = bottles[0], best_container(objects, target_class)
    try:
        grasp_pts = cloud(b.region(AFF_WRAP_GRASP))
        if len(grasp_pts) < MIN_POINTS:
            raise NoGraspTarget(f"bottle wrap-grasp region has {len(grasp_pts)} valid points (< {MIN_POINTS})")
        occupied = np.logical_or.reduce([o.mask for o in objects])
        surface = surface_around(b.mask, occupied, cloud, params.surface_ring_px, params.surface_max_spread)
        bottle = estimate_bottle(grasp_pts, cloud(b.region(AFF_CONTAIN)), params, surface)
        grasp = grasp_from_bottle(bottle, robot_base_xy, params)
    except NoGraspTarget:
        raise
    except GeometryError as err:
        raise NoGraspTarget(f"bottle: {err}") from err
    pour, container = container_targets(c, cloud, bottle.bottom_z, params, bottle=(b, bottle))
    obstacles = list(container)
    # a pixel belongs to one object: the bottle and the target claim theirs first, so a neighbour's mask that
    # bleeds onto the bottle (learned masks are pasted into overlapping boxes) does not wall the bottle in; the
    # pixels of the bottle or the container that their own masks missed are caught in 3D, inside the fitted
    # bodies (a spatula's mask that took 28 pixels of a cup's rim would raise its obstacle to the rim's height,
    # across the path to the bottle). The neighbours then claim theirs in order of score: two overlapping tool
    # boxes paste one tool's pixels into the other's mask too (a hammer's box doubled in width over the other
    # hammer and blocked the approach); the contested pixels stay in the surer detection's obstacle.
    claimed = b.mask | c.mask
    container_reach = obstacles[0].radius + params.container_axis_margin
    for o in sorted((o for o in objects if o is not b and o is not c), key=lambda o: -o.score):
        parts = [pts[~(on_bottle(pts, bottle, params) | near_axis_xy(pts, pour.centre, container_reach))]
                 for pts in part_clouds(o, o.mask & ~claimed, cloud)]
        claimed = claimed | o.mask
        obstacles.extend(obstacles_by_part(parts, o.class_id, bottle.bottom_z, params, params.obstacle_surface_margin))
    return TaskTargets(bottle, grasp, pour, tuple(obstacles), bottle.bottom_z)
