"""From per-object masks and metric depth to the 3D task targets of a pick-and-pour.

Shared by the oracle path (masks from the simulator's ground-truth segmentation) and the learned path (masks from
AffordanceNet): only where the masks come from differs. Depends on numpy, OpenCV and the IIT-AFF label tables
(`scenes.iit_aff`) only.

Frames and units: world frame z up, metres, radians. Cameras follow MuJoCo's convention (x right, y up, looking
along -z); depth is the metric distance along the optical axis (`points.backproject`).

By concern: `types` (what goes in and out), `params` (the tuning, from the scene YAML), `points` (depth to
world points), `fitting` (the robust fits), `bottle`, `container`, `obstacles`, `targets` (all of them from one
view) and `depth_change` (has an object moved since a look?).
"""

from perception.geometry.bottle import (estimate_bottle, grasp_from_bottle, grasp_height, on_bottle,
                                        remeasure_bottle, surface_around)
from perception.geometry.container import (best_container, compute_container_targets, container_targets,
                                           estimate_pour)
from perception.geometry.depth_change import DepthChangeParams, RegionChange, region_change
from perception.geometry.fitting import fit_circle_xy, radius_profile, reject_outliers, robust_gauss_newton
from perception.geometry.obstacles import obstacle_from_points, obstacles_by_part, part_clouds
from perception.geometry.params import GeometryParams
from perception.geometry.points import backproject, near_axis_xy
from perception.geometry.targets import compute_task_targets
from perception.geometry.types import (AFF_CONTAIN, AFF_GRASP, AFF_WRAP_GRASP, CLASS_BOTTLE, MIN_POINTS,
                                       BottleEstimate, GeometryError, GraspTarget, Intrinsics, NoGraspTarget,
                                       NoPourTarget, Obstacle, PerceivedObject, PourTarget, TaskTargets)

__all__ = [
    "AFF_CONTAIN", "AFF_GRASP", "AFF_WRAP_GRASP", "CLASS_BOTTLE", "MIN_POINTS", "BottleEstimate",
    "DepthChangeParams", "GeometryError", "GeometryParams", "GraspTarget", "Intrinsics", "NoGraspTarget",
    "NoPourTarget", "Obstacle", "PerceivedObject", "PourTarget", "RegionChange", "TaskTargets", "backproject",
    "best_container", "compute_container_targets", "compute_task_targets", "container_targets", "estimate_bottle",
    "estimate_pour", "fit_circle_xy", "grasp_from_bottle", "grasp_height", "near_axis_xy", "obstacle_from_points",
    "obstacles_by_part", "part_clouds",
    "on_bottle", "radius_profile", "region_change", "reject_outliers", "remeasure_bottle", "robust_gauss_newton",
    "surface_around",
]
