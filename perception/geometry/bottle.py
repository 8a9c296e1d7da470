"""The bottle: its axis, base, mouth and body profile from its points, a second view's axis, and the side grasp.

World frame z up, metres.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable, Sequence

import cv2
import numpy as np

from perception.geometry.fitting import (DISTANCE_FLOOR, fit_circle_xy, radius_profile, reject_outliers,
                                         robust_gauss_newton)
from perception.geometry.params import GeometryParams
from perception.geometry.points import near_axis_xy
from perception.geometry.types import MIN_POINTS, BottleEstimate, GeometryError, GraspTarget


def surface_around(mask: np.ndarray, occupied: np.ndarray, cloud: Callable[[np.ndarray], np.ndarray],
                   ring_px: tuple[int, int], max_spread: float) -> float | None:
    """Height (m, world z) of the surface an object stands on, from the pixels of a ring around its `mask`
    (`ring_px` = inner and outer distance from the mask, in pixels) that no object `occupied`: the median of
    their points, after dropping those more than `max_spread` (m) from it. None when fewer than `MIN_POINTS`
    remain."""
    def grown(px: int) -> np.ndarray:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * px + 1, 2 * px + 1))
        return cv2.dilate(mask.astype(np.uint8), kernel) > 0

    inner, outer = ring_px
    z = cloud(grown(outer) & ~grown(inner) & ~occupied)[:, 2]
    if len(z) < MIN_POINTS:
        return None
    z = z[np.abs(z - np.median(z)) < max_spread]
    return float(np.median(z)) if len(z) >= MIN_POINTS else None


def estimate_bottle(grasp_points: np.ndarray, neck_points: np.ndarray | None,
                    params: GeometryParams, surface_z: float | None = None) -> BottleEstimate:
    """Bottle axis, base, mouth and radius from its wrap-grasp points and (optionally) its neck (contain) points.

    `surface_z` (m), the counter measured around the bottle (`surface_around`), is its base when the lowest
    wrap-grasp points lie within `base_surface_max_gap` of it: a learned mask often stops short of the base
    (by up to 1.5 cm), or takes a few counter pixels below it, and the base sets the grasp height.
    """
    pts = reject_outliers(grasp_points, params.bottle_outlier_mads)
    if len(pts) < MIN_POINTS:
        raise GeometryError(f"bottle wrap-grasp region has {len(pts)} valid points (< {MIN_POINTS})")
    z = pts[:, 2]
    low, high = params.extreme_percentile, 100.0 - params.extreme_percentile
    bottom, shoulder = float(np.percentile(z, low)), float(np.percentile(z, high))
    # Body band: above the base rim, below the shoulder (which narrows towards the neck).
    band = pts[(z > bottom + params.body_band_base_margin) & (z < shoulder - params.body_band_shoulder_margin)]
    if len(band) < MIN_POINTS:
        band = pts
    centre, radius = fit_circle_xy(band)
    # points off the fitted body (a learned mask that spilled onto a tool on the counter) would lower the base:
    # take base and shoulder again from the points on the body
    on_body = near_axis_xy(pts, centre, radius + params.bottle_axis_margin)
    if on_body.sum() >= MIN_POINTS and not on_body.all():
        z = pts[on_body, 2]
        bottom, shoulder = float(np.percentile(z, low)), float(np.percentile(z, high))
    if surface_z is not None and abs(bottom - surface_z) <= params.base_surface_max_gap:
        bottom = surface_z
    centre, profile_z, profile_r = radius_profile(pts[on_body], centre, bottom, shoulder, params)
    if len(profile_r):
        radius = float(profile_r.max())
    top, neck_radius = shoulder + params.neck_height_prior, None
    if neck_points is not None and len(neck_points) >= params.neck_min_points:
        neck = reject_outliers(neck_points, params.bottle_outlier_mads)
        off_axis = np.linalg.norm(neck[:, :2] - centre, axis=1)
        near = off_axis < radius
        if near.sum() >= params.neck_min_points:
            top = float(np.percentile(neck[near, 2], params.neck_top_percentile))
            # the visible half of the neck's outside lies at its radius from the axis (the inside of the lip
            # nearer): its upper percentile
            neck_radius = float(np.percentile(off_axis[near], params.neck_radius_percentile))
    return BottleEstimate(centre, bottom, top, radius, shoulder, profile_z, profile_r, neck_radius)


def remeasure_bottle(points: np.ndarray, bottle: BottleEstimate, params: GeometryParams) -> BottleEstimate:
    """The bottle where a second view sees it now (the wrist camera's depth at the approach): its axis fitted
    again to `points` (world, m; every pixel of that view, no mask), its shape (base, profile, neck) kept from
    `bottle`, since a bottle that slid on the counter is the same bottle.

    The candidate points lie in the body's band (as `estimate_bottle` fits it) within `remeasure_gate` beyond
    the body's radius of the known axis; the axis is the one whose distances to them best match the known
    profile's radius at each point's height (a grid search over the gate, then Gauss-Newton on the axis alone,
    trimmed at 3 robust sigmas). Raises GeometryError when too few points are there or their median residual
    exceeds `remeasure_max_residual` (not the bottle: a neighbour, the hand).
    """
    pts = np.asarray(points, dtype=np.float64)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    low = bottle.bottom_z + params.body_band_base_margin
    high = bottle.shoulder_z - params.body_band_shoulder_margin
    pts = pts[(pts[:, 2] > low) & (pts[:, 2] < max(high, low + params.profile_slice))]
    pts = pts[near_axis_xy(pts, bottle.axis_xy, bottle.radius + params.remeasure_gate)]
    if len(pts) < MIN_POINTS:
        raise GeometryError(f"the second view has {len(pts)} points about the bottle's body (< {MIN_POINTS})")
    if len(bottle.profile_z):
        radii = np.interp(pts[:, 2], bottle.profile_z, bottle.profile_radius)
    else:
        radii = np.full(len(pts), bottle.radius)
    # Start from the best of a grid over the gate (median residual of a subsample): Gauss-Newton from the
    # known axis alone settles on a wrong circle when the bottle slid by more than its radius.
    known = np.asarray(bottle.axis_xy, dtype=np.float64)[:2]
    offsets = np.arange(-params.remeasure_gate, params.remeasure_gate + 1e-9, params.remeasure_grid_step)
    grid = known + np.stack(np.meshgrid(offsets, offsets), axis=-1).reshape(-1, 2)
    sub = np.random.default_rng(0).choice(len(pts), min(len(pts), params.remeasure_grid_sample), replace=False)
    spread = np.abs(np.linalg.norm(pts[sub, None, :2] - grid[None], axis=2) - radii[sub, None])
    start = grid[int(np.argmin(np.median(spread, axis=0)))]

    def model(centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        diff = pts[:, :2] - centre
        dist = np.maximum(np.linalg.norm(diff, axis=1), DISTANCE_FLOOR)
        return dist - radii, -diff / dist[:, None]

    centre, residual = robust_gauss_newton(model, start, np.ones(len(pts), dtype=bool), iterations=20,
                                           min_kept=MIN_POINTS,
                                           too_few="the second view's bottle fit kept too few points")
    residual = np.abs(residual)
    if float(np.median(residual)) > params.remeasure_max_residual:
        raise GeometryError(f"the second view's points fit the bottle's shape to {1000 * np.median(residual):.1f} mm "
                            f"(> {1000 * params.remeasure_max_residual:.1f}): something else")
    return replace(bottle, axis_xy=centre)


def on_bottle(points: np.ndarray, bottle: BottleEstimate, params: GeometryParams) -> np.ndarray:
    """Mask of the points within the fitted bottle's radius + `bottle_axis_margin` of its axis: the bottle's,
    whatever other object's mask they came in."""
    return near_axis_xy(points, bottle.axis_xy, bottle.radius + params.bottle_axis_margin)


def grasp_height(bottle: BottleEstimate, params: GeometryParams) -> float:
    """Height (m above the base) of a side grasp, chosen from the measured body profile.

    Candidates are the profile's slices between the finger clearance above the counter and the margin below the
    wrap-grasp top, narrow enough for the gripper. The fingers go where the wall is straightest over the pads'
    height (a pad pressed on a bulge touches at one point, and the bottle pivots about the two fingers when it
    tilts), and of those slices the nearest the preferred height; without a usable profile, at the preferred
    height.
    """
    body = bottle.shoulder_z - bottle.bottom_z
    preferred = max(params.grasp_height_fraction * body, params.min_grasp_height)
    z, r = bottle.profile_z - bottle.bottom_z, bottle.profile_radius
    usable = (z >= params.min_grasp_height) & (z <= body - params.grasp_top_margin) \
        & (2 * r <= params.gripper_max_width)
    if not usable.any():
        return preferred
    spread = np.array([np.ptp(r[np.abs(z - zi) <= params.finger_pad_half_height]) for zi in z])
    straightest = usable & (spread <= spread[usable].min() + params.grasp_straightness_tolerance)
    idx = np.nonzero(straightest)[0]
    return float(z[idx[np.argmin(np.abs(z[idx] - preferred))]])


def grasp_from_bottle(bottle: BottleEstimate, robot_base_xy: Sequence[float],
                      params: GeometryParams) -> GraspTarget:
    """Side grasp on the body (height from `grasp_height`), approached horizontally from the robot base towards
    the bottle; its width is the measured body width there."""
    d = bottle.axis_xy - np.asarray(robot_base_xy, dtype=np.float64)[:2]
    n = float(np.linalg.norm(d))
    if n < 1e-6:
        raise GeometryError("the bottle axis coincides with the robot base; no approach direction")
    approach = np.array([d[0] / n, d[1] / n, 0.0])
    closing = np.cross([0.0, 0.0, 1.0], approach)
    h = grasp_height(bottle, params)
    width = 2 * bottle.radius
    if len(bottle.profile_z):
        width = 2 * float(np.interp(bottle.bottom_z + h, bottle.profile_z, bottle.profile_radius))
    position = np.array([bottle.axis_xy[0], bottle.axis_xy[1], bottle.bottom_z + h])
    return GraspTarget(position, approach, closing, h, width)
