"""The prisms that bound what the gripper must not hit: a cylinder for a round object, a box for a long one (a
box per labelled part when the parts' boxes are the tighter bound).

World frame z up, metres, radians.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from perception.geometry.fitting import reject_outliers
from perception.geometry.params import GeometryParams
from perception.geometry.types import MIN_POINTS, Obstacle, PerceivedObject


def obstacle_from_points(points: np.ndarray, class_id: int, surface_z: float, params: GeometryParams,
                         surface_margin: float = 0.0) -> Obstacle | None:
    """The tighter of two vertical prisms around an object's points, or None when too few points.

    Points less than ``surface_margin`` above ``surface_z`` are the counter, not the object: a learned mask
    pasted into its box takes counter pixels around a tool (hammer boxes 9.5 cm wide instead of 4.5, across the
    bottle's approach), and an object's own lowest skin adds no footprint that its higher points do not give (a
    knife's 3 mm blade lies below any hand pose).

    A cylinder about the median point (`obstacle_radius_percentile` of the distances as radius) or a box along
    the footprint's principal axes (`extreme_percentile` to 100 minus it along each): the box wins when its
    footprint is the smaller, i.e. for elongated objects (tools); a round one keeps its cylinder. Both reach from
    ``surface_z`` to the highest point (100 minus `extreme_percentile`). The box's extents come from all the
    points, not only those within reach of the median: distance-to-median outlier rejection trims a long tool's
    ends (6% of a spatula's points, up to 1.5 cm beyond the rest), and the percentiles along each axis already
    drop stray pixels.
    """
    points = points[points[:, 2] >= surface_z + surface_margin]
    pts = reject_outliers(points, params.outlier_mads)
    if len(pts) < MIN_POINTS:
        return None
    low, high = params.extreme_percentile, 100.0 - params.extreme_percentile
    xy = pts[:, :2]
    top = float(np.percentile(pts[:, 2], high))
    c = np.median(xy, axis=0)
    r = float(np.percentile(np.linalg.norm(xy - c, axis=1), params.obstacle_radius_percentile))
    _, axes = np.linalg.eigh(np.cov((xy - xy.mean(axis=0)).T))
    major = axes[:, 1]  # eigenvalues ascend: the last vector is the long axis
    yaw = float(np.arctan2(major[1], major[0]))
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])  # box axes as columns
    lo, hi = np.percentile(points[:, :2] @ rot, [low, high], axis=0)
    half = (hi - lo) / 2
    if 4 * half[0] * half[1] < np.pi * r * r:
        centre = rot @ ((lo + hi) / 2)
        bound = float(np.linalg.norm(half))
        return Obstacle(centre, bound, surface_z, top, class_id, half_extents_xy=half, yaw=yaw)
    return Obstacle(c, r, surface_z, top, class_id)


def obstacles_by_part(parts: Sequence[np.ndarray], class_id: int, surface_z: float, params: GeometryParams,
                      surface_margin: float = 0.0) -> list[Obstacle]:
    """An object's obstacles from its points grouped by affordance label: one prism per part for an elongated
    object, else the one prism of `obstacle_from_points` (an empty list when too few points).

    One box around a whole tool is as wide as its widest part and as tall as its tallest along its whole length:
    a mallet's box, 8 cm wide and 4.5 cm high from the head to the end of its 2 cm handle, covered the grasp of a
    flask standing 8 cm beside the handle (every plan "grasp pose unreachable" by 24-28 mm). Each part's own
    prism bounds the same points tighter: the handle thin and low, the head wide and high. A round object keeps
    its one cylinder: only its near side is seen, and a prism per part would shrink towards the camera. Parts
    with fewer than `MIN_POINTS` points (stray labels along a boundary, inside the other parts' prisms to a few
    pixels) get no prism of their own; with fewer than two parts' prisms the whole object's box is kept.
    """
    parts = [np.asarray(p, dtype=float).reshape(-1, 3) for p in parts]
    whole = obstacle_from_points(np.concatenate(parts) if parts else np.zeros((0, 3)), class_id, surface_z,
                                 params, surface_margin)
    if whole is None:
        return []
    if not whole.is_box:
        return [whole]
    pieces = [obstacle_from_points(p, class_id, surface_z, params, surface_margin)
              for p in parts if len(p) >= MIN_POINTS]
    pieces = [p for p in pieces if p is not None]
    return pieces if len(pieces) >= 2 else [whole]


def part_clouds(o: PerceivedObject, mask: np.ndarray, cloud: Callable[[np.ndarray], np.ndarray]
                ) -> list[np.ndarray]:
    """The world points of `mask`'s pixels of object `o`, one array per affordance label found there (label 0,
    where a mask holds unlabelled pixels, is a part too: every pixel is in one array)."""
    return [cloud(mask & (o.affordance == label)) for label in np.unique(o.affordance[mask])]
