"""The container poured into: its opening (centre, radius, rim) and the obstacles of its body and handle.

World frame z up, metres.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable, Sequence

import numpy as np

from perception.geometry.bottle import on_bottle
from perception.geometry.fitting import fit_circle_xy, radius_profile, reject_outliers
from perception.geometry.obstacles import obstacle_from_points
from perception.geometry.params import GeometryParams
from perception.geometry.points import backproject, near_axis_xy
from perception.geometry.types import (AFF_CONTAIN, AFF_GRASP, MIN_POINTS, BottleEstimate, GeometryError,
                                       Intrinsics, NoPourTarget, Obstacle, PerceivedObject, PourTarget)


def estimate_pour(contain_points: np.ndarray, object_points: np.ndarray | None, class_id: int,
                  params: GeometryParams) -> PourTarget:
    """Opening centre, radius and rim height of a container from its contain region (+ its other points)."""
    pts = reject_outliers(contain_points, params.outlier_mads)
    if len(pts) < MIN_POINTS:
        raise GeometryError(f"container contain region has {len(pts)} valid points (< {MIN_POINTS})")
    rim = float(np.percentile(pts[:, 2], 100.0 - params.extreme_percentile))
    band_pts = pts
    if object_points is not None and len(object_points):
        band_pts = np.vstack([pts, reject_outliers(object_points, params.outlier_mads)])
    band = band_pts[band_pts[:, 2] > rim - params.rim_band]
    if len(band) < MIN_POINTS:
        raise GeometryError(f"container rim band has {len(band)} points (< {MIN_POINTS})")
    centre_xy, r_mid = fit_circle_xy(band)
    # The band's lower part shows one face of the wall on each side (the inside of the far side, the outside of
    # the near one), whose circle sits half a wall towards the camera; the top of the rim shows the wall's mid
    # all round, and a sloped wall (a conical bowl) spans several radii: so the axis and the radius come from a
    # thin top band, its radius measured by height and taken at the rim.
    axis, heights, radii = radius_profile(band, centre_xy, rim - params.rim_profile_band, rim, params,
                                          slice_height=params.rim_slice)
    if len(heights) >= 2:
        slope, intercept = np.polyfit(heights, radii, 1)
        r_mid = float(slope * rim + intercept)
        centre_xy = axis
    radius = r_mid - params.wall_thickness_prior / 2
    off = float(np.linalg.norm(np.asarray(centre_xy) - np.median(band[:, :2], axis=0)))
    if not (0.0 < radius <= params.max_opening_radius and off <= params.max_opening_radius):
        raise GeometryError(f"container opening fit degenerate: radius {radius:.3g} m, centre {off:.3g} m from its "
                            f"rim points (each at most {params.max_opening_radius} m)")
    centre = np.array([centre_xy[0], centre_xy[1], rim])
    mouth = centre + np.array([0.0, 0.0, params.pour_mouth_clearance])
    return PourTarget(centre, radius, rim, mouth, class_id)


def best_container(objects: Sequence[PerceivedObject], target_class: int) -> PerceivedObject:
    """The best-scoring perceived object of `target_class`; raises NoPourTarget when there is none."""
    containers = sorted((o for o in objects if o.class_id == target_class), key=lambda o: -o.score)
    if not containers:
        raise NoPourTarget(f"no container of class {target_class} among the perceived objects")
    return containers[0]


def container_targets(c: PerceivedObject, cloud: Callable[[np.ndarray], np.ndarray], surface_z: float,
                      params: GeometryParams, bottle: tuple[PerceivedObject, BottleEstimate] | None = None
                      ) -> tuple[PourTarget, tuple[Obstacle, ...]]:
    """The pour target of container `c` and its obstacles (standing on `surface_z`): the body about the opening,
    then the rest of the container (its handle) when its points reach beyond the body, both `of_target`; raises
    NoPourTarget. `cloud`: a mask's world points. `bottle`: the bottle's detection and fitted body, whose pixels
    and points are not the container's (a learned container mask pasted into a box over the bottle takes some of
    it, and a pan's "opening" was once fitted to the bottle's mouth, the highest of its contain points).

    The body's cylinder bounds the wall only: a mug's handle or a pan's reaches 3-16 cm beyond it, and without an
    obstacle of its own the arm swept through it (the wrist knocked a mug 3.8 cm in the approach). The handle is
    what lies beyond the wall whatever its label: the network labels a mug's handle `w-grasp` as often as `grasp`
    (some mugs have no `grasp` pixel at all)."""
    if bottle is not None:
        seen, body_fit = bottle
        mask = c.mask & ~seen.mask

        def own(region: np.ndarray) -> np.ndarray:
            pts = cloud(region & mask)
            return pts[~on_bottle(pts, body_fit, params)]
    else:
        mask, own = c.mask, cloud
    try:
        contain_pts = own(c.region(AFF_CONTAIN))
        if len(contain_pts) < MIN_POINTS:
            raise NoPourTarget(f"container contain region has {len(contain_pts)} valid points (< {MIN_POINTS})")
        pour = estimate_pour(contain_pts, own(c.mask & (c.affordance != AFF_GRASP)), c.class_id, params)
    except NoPourTarget:
        raise
    except GeometryError as err:
        raise NoPourTarget(f"container: {err}") from err
    body = Obstacle(pour.centre[:2].copy(), pour.radius + params.wall_thickness_prior, surface_z, pour.rim_z,
                    c.class_id, of_target=True)
    pts = own(mask)
    beyond = pts[~near_axis_xy(pts, pour.centre, body.radius + params.container_axis_margin)]
    beyond = beyond[beyond[:, 2] >= surface_z + params.obstacle_surface_margin]
    handle = obstacle_from_points(beyond, c.class_id, surface_z, params)
    if handle is None:
        return pour, (body,)
    # a handle leaves the counter free below it: a pan's 4-6 cm up, where the fingers of a grasp on a bottle
    # beside its end pass (1 cm from the bottle; a handle obstacle from the counter up refused every grasp)
    bottom = float(np.percentile(beyond[:, 2], params.extreme_percentile))
    return pour, (body, replace(handle, bottom_z=min(bottom, handle.top_z), of_target=True))


def compute_container_targets(objects: Sequence[PerceivedObject], depth: np.ndarray, intrinsics: Intrinsics,
                              world_from_camera: np.ndarray, target_class: int, surface_z: float,
                              params: GeometryParams) -> tuple[PourTarget, tuple[Obstacle, ...]]:
    """The pour target and the obstacles (`container_targets`) of the best-scoring container of `target_class`
    alone (the bottle may be in the hand): what a look before the pour updates. Raises NoPourTarget."""
    return container_targets(best_container(objects, target_class),
                             lambda mask: backproject(mask, depth, intrinsics, world_from_camera), surface_z, params)
