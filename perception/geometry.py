"""From per-object masks and metric depth to the 3D task targets of a pick-and-pour.

Shared by the oracle path (masks from the simulator's ground-truth segmentation) and the learned path (masks from
AffordanceNet): only where the masks come from differs. Depends on numpy and OpenCV only (no project
package).

Frames and units: world frame z up, metres, radians. Cameras follow MuJoCo's convention (x right, y up, looking
along -z); depth is the metric distance along the optical axis, so pixel (u, v) = (column, row) with depth d lies
at camera-frame ((u - cx) / fx * d, -(v - cy) / fy * d, -d).

A single view sees only the near side of each object, so centres are fitted robustly: the bottle axis by a circle
fit to the horizontal projection of its body points, a container's opening by a circle fit to its top band.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable, Protocol, Sequence

import cv2
import numpy as np

# IIT-AFF ids (scenes/iit_aff.py); repeated here so that this module depends on no project package.
AFF_CONTAIN = 1
AFF_GRASP = 5
AFF_WRAP_GRASP = 9
CLASS_BOWL, CLASS_PAN, CLASS_CUP, CLASS_BOTTLE = 1, 3, 6, 10
CONTAINER_CLASSES = (CLASS_BOWL, CLASS_PAN, CLASS_CUP)

MIN_POINTS = 30  # fewer valid points than this on a region means "not seen"


class GeometryError(ValueError):
    """The masks do not support a target (too few valid points, degenerate fit); the message says which."""


class NoGraspTarget(GeometryError):
    """What was perceived of the bottle does not give a grasp (no bottle, too few points, a degenerate fit)."""


class NoPourTarget(GeometryError):
    """What was perceived of the target container does not give a pour point."""


class Intrinsics(Protocol):
    """Pinhole intrinsics in pixels (sim.CameraIntrinsics satisfies this)."""

    fx: float
    fy: float
    cx: float
    cy: float


@dataclass
class PerceivedObject:
    """One detected object: IIT-AFF class, HxW boolean instance mask and HxW uint8 affordance-id map.

    The affordance map holds affordance ids on the object's own pixels (0 elsewhere). The oracle builds these from
    ground truth; a learned detector returns the same structure, so everything downstream is shared.
    """

    class_id: int
    mask: np.ndarray
    affordance: np.ndarray
    score: float = 1.0
    name: str = ""

    def region(self, affordance_id: int) -> np.ndarray:
        """Boolean mask of this object's pixels labelled `affordance_id`."""
        return self.mask & (self.affordance == affordance_id)


# ---------------------------------------------------------------------------------------------------- point clouds
def backproject(mask: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics, world_from_camera: np.ndarray,
                max_depth: float = 10.0) -> np.ndarray:
    """World points (N, 3) in m of the mask's pixels with valid depth (finite, in (0, max_depth) m)."""
    if mask.shape != depth.shape:
        raise GeometryError(f"mask shape {mask.shape} differs from depth shape {depth.shape}")
    rows, cols = np.nonzero(mask)
    d = depth[rows, cols].astype(np.float64)
    ok = np.isfinite(d) & (d > 0.0) & (d < max_depth)
    rows, cols, d = rows[ok], cols[ok], d[ok]
    cam = np.stack([(cols - intrinsics.cx) / intrinsics.fx * d, -(rows - intrinsics.cy) / intrinsics.fy * d, -d],
                   axis=1)
    T = np.asarray(world_from_camera, dtype=np.float64)
    return cam @ T[:3, :3].T + T[:3, 3]


def reject_outliers(points: np.ndarray, k: float = 4.0, min_scale: float = 0.005) -> np.ndarray:
    """Drop points whose distance to the median point exceeds median + k * MAD of those distances (m).

    `min_scale` (m) floors the MAD so that a compact, clean cloud is not trimmed at its edges.
    """
    if len(points) < 3:
        return points
    dist = np.linalg.norm(points - np.median(points, axis=0), axis=1)
    med = float(np.median(dist))
    mad = max(float(np.median(np.abs(dist - med))) * 1.4826, min_scale)
    return points[dist <= med + k * mad]


def _near_axis_xy(points: np.ndarray, axis_xy: np.ndarray, reach: float) -> np.ndarray:
    """Mask of the points whose horizontal distance to a vertical axis through ``axis_xy`` is at most ``reach`` (m)."""
    return np.linalg.norm(points[:, :2] - np.asarray(axis_xy)[:2], axis=1) <= reach


def _ransac_circle_xy(xy: np.ndarray, tol: float, trials: int = 200, seed: int = 0
                      ) -> tuple[np.ndarray, float, np.ndarray] | None:
    """Best circle through 3 sampled points by inlier count (|distance - radius| <= tol, m), or None if every
    sample was degenerate. Vectorised over the trials; seeded, so a fit is reproducible."""
    rng = np.random.default_rng(seed)
    idx = np.array([rng.choice(len(xy), 3, replace=False) for _ in range(trials)])
    p1, p2, p3 = xy[idx[:, 0]], xy[idx[:, 1]], xy[idx[:, 2]]
    # circumcentre of each triple: solve 2 (p2 - p1) . c = |p2|^2 - |p1|^2, likewise for p3
    a, b = 2 * (p2 - p1), 2 * (p3 - p1)
    det = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    ok = np.abs(det) > 1e-12
    if not ok.any():
        return None
    ra = (p2**2).sum(1) - (p1**2).sum(1)
    rb = (p3**2).sum(1) - (p1**2).sum(1)
    cx = (ra * b[:, 1] - rb * a[:, 1]) / np.where(ok, det, 1.0)
    cy = (a[:, 0] * rb - b[:, 0] * ra) / np.where(ok, det, 1.0)
    centres = np.column_stack([cx, cy])[ok]
    radii = np.linalg.norm(centres - p1[ok], axis=1)
    dist = np.linalg.norm(xy[None, :, :] - centres[:, None, :], axis=2)
    inliers = np.abs(dist - radii[:, None]) <= tol
    best = int(inliers.sum(axis=1).argmax())
    return centres[best], float(radii[best]), inliers[best]


def fit_circle_xy(points: np.ndarray, iterations: int = 10, trim: float = 3.0,
                  ransac_tol: float = 0.003) -> tuple[np.ndarray, float]:
    """Robust circle fit to the xy projection of `points`: centre (2,) and radius, both in m.

    RANSAC over 3-point circles (inliers within `ransac_tol` m) picks the starting circle and its inliers, so a
    cluster of foreign points (a learned mask's pixels on a neighbouring tool) cannot drag the start; then a
    Gauss-Newton geometric fit, dropping points whose residual exceeds `trim` robust sigmas between iterations.
    Works on partial arcs (a single view sees about half of a cylinder).
    """
    xy = np.asarray(points, dtype=np.float64)[:, :2]
    if len(xy) < 3:
        raise GeometryError(f"a circle fit needs at least 3 points, got {len(xy)}")
    start = _ransac_circle_xy(xy, ransac_tol)
    if start is None:
        raise GeometryError(f"the {len(xy)} points of a circle fit are collinear or coincide")
    centre, radius, keep = start
    for _ in range(iterations):
        diff = xy[keep] - centre
        dist = np.maximum(np.linalg.norm(diff, axis=1), 1e-9)
        J = np.column_stack([-diff / dist[:, None], -np.ones(len(dist))])
        r = dist - radius
        step, *_ = np.linalg.lstsq(J, -r, rcond=None)
        centre = centre + step[:2]
        radius = float(radius + step[2])
        res = np.abs(np.linalg.norm(xy - centre, axis=1) - radius)
        sigma = max(1.4826 * float(np.median(res[keep])), 5e-4)
        keep = res <= trim * sigma
        if keep.sum() < 3:
            raise GeometryError("circle fit degenerated (fewer than 3 inliers)")
        if np.linalg.norm(step) < 1e-7:
            break
    return centre, abs(radius)


# ---------------------------------------------------------------------------------------------------- targets
@dataclass(frozen=True)
class BottleEstimate:
    """The bottle as seen: a vertical cylinder standing on the counter. World frame, m."""

    axis_xy: np.ndarray  # (2,) body axis in the horizontal plane
    bottom_z: float  # base of the bottle (the supporting surface)
    top_z: float  # mouth height (top of the neck)
    radius: float  # outer body radius at its widest
    shoulder_z: float  # top of the wrap-grasp region (body + shoulder)
    # The measured outer radius along the body: slice heights (world z) and radii, bottom up (m). Empty when the
    # body was seen too sparsely to slice.
    profile_z: np.ndarray = field(default_factory=lambda: np.zeros(0))
    profile_radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    neck_radius: float | None = None  # outer radius of the neck (contain region) when it was seen, m

    @property
    def height(self) -> float:
        return self.top_z - self.bottom_z

    @property
    def mouth(self) -> np.ndarray:
        """Centre of the opening (3,)."""
        return np.array([self.axis_xy[0], self.axis_xy[1], self.top_z])


@dataclass(frozen=True)
class GraspTarget:
    """A side grasp of the bottle body. World frame, m.

    position: point on the body axis the fingers close around; approach: horizontal unit vector from the robot's
    side into the bottle (the gripper's approach axis); closing: horizontal unit vector across the body (the finger
    motion axis), closing = z x approach; height: position height above the bottle's base; width: body diameter.
    """

    position: np.ndarray
    approach: np.ndarray
    closing: np.ndarray
    height: float
    width: float


@dataclass(frozen=True)
class PourTarget:
    """The container opening and where the bottle mouth goes while pouring. World frame, m."""

    centre: np.ndarray  # (3,) centre of the opening at rim height
    radius: float  # inner radius of the opening
    rim_z: float
    mouth_point: np.ndarray  # (3,) where the bottle mouth sits while pouring (above the centre)
    class_id: int


@dataclass(frozen=True)
class Obstacle:
    """A vertical prism bounding a perceived object the gripper must not hit. World frame, m, rad.

    A cylinder of ``radius`` about ``centre_xy``, or, when ``half_extents_xy`` is set, a box of those half
    extents rotated by ``yaw`` (about z, from the world x axis to the box's first axis): a tool lying on the
    counter is long and thin, and its bounding cylinder would reach far beyond it (a 30 cm hammer's covered a
    bottle 10 cm from its centre). ``radius`` always bounds the footprint.

    ``of_target``: a part of the container poured into (its body, about the opening, or its handle), which moves
    with the opening when the container moves and is not one of the neighbours the tilting bottle clears.
    """

    centre_xy: np.ndarray
    radius: float
    bottom_z: float
    top_z: float
    class_id: int
    half_extents_xy: np.ndarray | None = None
    yaw: float = 0.0
    of_target: bool = False

    @property
    def is_box(self) -> bool:
        return self.half_extents_xy is not None


@dataclass(frozen=True)
class TaskTargets:
    """Everything the controller needs about the scene, from perception only (no simulator ground truth)."""

    bottle: BottleEstimate
    grasp: GraspTarget
    pour: PourTarget
    obstacles: tuple[Obstacle, ...] = field(default_factory=tuple)
    surface_z: float = 0.0


# -------------------------------------------------------------------------------- has an object moved since a look?
# A look before the pour asks one question of the container: has it moved since the perception that gave the
# targets? When its pixels of that perception (its mask) still measure the same depth, it has not, and its targets
# stand without perceiving it again (for the learned perception: without the RGB image and the network's call). A
# container that slides or turns changes the depth along its silhouette and its walls; the arm or the bottle
# passing in front of it makes some pixels much nearer (hidden), which hides nothing of a move as long as enough of
# it is still seen: the verdict asks for `min_same` of the pixels unchanged and at most `max_changed` changed
# otherwise (`DepthChangeParams`, from the scene YAML's `geometry.container_unchanged`).


@dataclass(frozen=True)
class DepthChangeParams:
    """When a region counts as unchanged (m and fractions of the region's pixels that have depth in both
    images)."""

    tolerance: float  # a pixel whose depth moved by at most this is the same
    occluder_gap: float  # a pixel nearer by more than this sees something in front (hidden), not the object
    min_same: float  # unchanged: at least this fraction the same ...
    max_changed: float  # ... and at most this fraction neither the same nor hidden


@dataclass(frozen=True)
class RegionChange:
    """How a region's depth changed between two images of one camera: fractions of its `pixels` (those with
    depth in both) that are the same, hidden (something nearer in front) or changed (the rest: farther, or
    nearer by less than an occluder's gap)."""

    pixels: int
    same: float
    hidden: float
    changed: float

    def unchanged(self, params: DepthChangeParams) -> bool:
        """Whether the region shows the same surface as before, by `params`' verdict."""
        return self.pixels > 0 and self.same >= params.min_same and self.changed <= params.max_changed

    def describe(self) -> str:
        return (f"{self.pixels} px: {100 * self.same:.1f}% same depth, {100 * self.hidden:.1f}% hidden, "
                f"{100 * self.changed:.1f}% changed")


def region_change(mask: np.ndarray, before: np.ndarray, after: np.ndarray, params: DepthChangeParams
                  ) -> RegionChange:
    """The change of depth (m, 0 = no depth) from `before` to `after` over the (H, W) boolean `mask`."""
    if mask.shape != before.shape or before.shape != after.shape:
        raise ValueError(f"region_change needs one shape for the mask and both depth images, got {mask.shape}, "
                         f"{before.shape} and {after.shape}")
    valid = mask & (before > 0) & (after > 0)
    n = int(valid.sum())
    if n == 0:
        return RegionChange(0, 0.0, 0.0, 0.0)
    delta = after[valid].astype(np.float64) - before[valid]
    same = int((np.abs(delta) <= params.tolerance).sum())
    hidden = int((delta < -params.occluder_gap).sum())
    return RegionChange(n, same / n, hidden / n, (n - same - hidden) / n)


@dataclass(frozen=True)
class GeometryParams:
    """Tunable constants of target estimation (m unless said), read from the scene YAML's `geometry:` section
    (`pour.episode.load_geometry_params`), where each one's reason is written."""

    grasp_height_fraction: float  # preferred grasp height, of the body (bottom to shoulder top)
    min_grasp_height: float  # the fingers' lowest height above the counter
    grasp_top_margin: float  # the fingers stay this far below the top of the wrap-grasp region
    gripper_max_width: float  # widest body the open fingers close on with clearance to spare
    profile_slice: float  # height of one slice of the measured body profile
    profile_min_points: int  # points a slice needs to give a radius
    finger_pad_half_height: float  # the finger pads touch this far above and below the grasp height
    grasp_straightness_tolerance: float  # radius spread over the pads within this of the best counts
    neck_height_prior: float  # mouth above the wrap-grasp top when the neck is not seen
    pour_mouth_clearance: float  # the mouth's height above the rim at full tilt (the pour point)
    wall_thickness_prior: float  # container wall: fitted mid-wall radius minus half of it
    rim_band: float  # top band of a container used for the opening fit
    rim_profile_band: float  # top of the rim band whose radius profile gives the opening's axis and radius
    rim_slice: float  # height of one slice of that profile
    bottle_axis_margin: float  # points farther than radius + this from the bottle's axis are not the bottle's
    container_axis_margin: float  # a neighbour's points within outer radius + this of the container's axis are its
    extreme_percentile: float  # a region's lowest / highest point: this percentile / 100 minus it (stray pixels)
    body_band_base_margin: float  # the body's circle is fitted above the base by this
    body_band_shoulder_margin: float  # and below the shoulder (where the body narrows to the neck) by this
    surface_ring_px: tuple[int, int]  # the counter around the bottle: pixels this many from its mask (inner, outer)
    base_surface_max_gap: float  # the counter there is the bottle's base when within this of its lowest points
    obstacle_surface_margin: float  # a neighbour's points less than this above the counter are the counter's
    remeasure_gate: float  # a second view's points farther than radius + this from the known axis are not the bottle's
    remeasure_max_residual: float  # a second view's fit whose median residual exceeds this saw something else
    container_unchanged: DepthChangeParams  # when the container's depth at a look before the pour is as it was


def surface_around(mask: np.ndarray, occupied: np.ndarray, cloud: Callable[[np.ndarray], np.ndarray],
                   ring_px: tuple[int, int]) -> float | None:
    """Height (m, world z) of the surface an object stands on, from the pixels of a ring around its `mask`
    (`ring_px` = inner and outer distance from the mask, in pixels) that no object `occupied`: the median of
    their points, after dropping those more than 1 cm from it. None when fewer than `MIN_POINTS` remain."""
    def grown(px: int) -> np.ndarray:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * px + 1, 2 * px + 1))
        return cv2.dilate(mask.astype(np.uint8), kernel) > 0

    inner, outer = ring_px
    z = cloud(grown(outer) & ~grown(inner) & ~occupied)[:, 2]
    if len(z) < MIN_POINTS:
        return None
    z = z[np.abs(z - np.median(z)) < 0.01]
    return float(np.median(z)) if len(z) >= MIN_POINTS else None


def estimate_bottle(grasp_points: np.ndarray, neck_points: np.ndarray | None,
                    params: GeometryParams, surface_z: float | None = None) -> BottleEstimate:
    """Bottle axis, base, mouth and radius from its wrap-grasp points and (optionally) its neck (contain) points.

    `surface_z` (m), the counter measured around the bottle (`surface_around`), is its base when the lowest
    wrap-grasp points lie within `base_surface_max_gap` of it: a learned mask often stops short of the base
    (seed 7071: 1.5 cm), or takes a few counter pixels below it, and the base sets the grasp height.
    """
    pts = reject_outliers(grasp_points)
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
    on_body = _near_axis_xy(pts, centre, radius + params.bottle_axis_margin)
    if on_body.sum() >= MIN_POINTS and not on_body.all():
        z = pts[on_body, 2]
        bottom, shoulder = float(np.percentile(z, low)), float(np.percentile(z, high))
    if surface_z is not None and abs(bottom - surface_z) <= params.base_surface_max_gap:
        bottom = surface_z
    centre, profile_z, profile_r = _radius_profile(pts[on_body], centre, bottom, shoulder, params)
    if len(profile_r):
        radius = float(profile_r.max())
    top, neck_radius = shoulder + params.neck_height_prior, None
    if neck_points is not None and len(neck_points) >= 10:
        neck = reject_outliers(neck_points)
        off_axis = np.linalg.norm(neck[:, :2] - centre, axis=1)
        near = off_axis < radius
        if near.sum() >= 10:
            top = float(np.percentile(neck[near, 2], 99.0))
            # the visible half of the neck's outside lies at its radius from the axis (the inside of the lip
            # nearer): its upper percentile
            neck_radius = float(np.percentile(off_axis[near], 90.0))
    return BottleEstimate(centre, bottom, top, radius, shoulder, profile_z, profile_r, neck_radius)


def remeasure_bottle(points: np.ndarray, bottle: BottleEstimate, params: GeometryParams) -> BottleEstimate:
    """The bottle where a second view sees it now (the wrist camera's depth at the approach): its axis fitted
    again to `points` (world, m; every pixel of that view, no mask), its shape (base, profile, neck) kept from
    `bottle`, since a bottle that slid on the counter is the same bottle.

    The candidate points lie in the body's band (as `estimate_bottle` fits it) within `remeasure_gate` beyond
    the body's radius of the known axis; the axis is the one whose distances to them best match the known
    profile's radius at each point's height (a grid search over the gate, then Gauss-Newton on the axis alone,
    trimmed at 3 robust sigmas). Raises GeometryError when too few points are there or their median residual exceeds
    `remeasure_max_residual` (not the bottle: a neighbour, the hand).
    """
    pts = np.asarray(points, dtype=np.float64)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    low = bottle.bottom_z + params.body_band_base_margin
    high = bottle.shoulder_z - params.body_band_shoulder_margin
    pts = pts[(pts[:, 2] > low) & (pts[:, 2] < max(high, low + params.profile_slice))]
    pts = pts[_near_axis_xy(pts, bottle.axis_xy, bottle.radius + params.remeasure_gate)]
    if len(pts) < MIN_POINTS:
        raise GeometryError(f"the second view has {len(pts)} points about the bottle's body (< {MIN_POINTS})")
    if len(bottle.profile_z):
        radii = np.interp(pts[:, 2], bottle.profile_z, bottle.profile_radius)
    else:
        radii = np.full(len(pts), bottle.radius)
    # Start from the best of a 5 mm grid over the gate (median residual of a subsample): Gauss-Newton from the
    # known axis alone settles on a wrong circle when the bottle slid by more than its radius.
    known = np.asarray(bottle.axis_xy, dtype=np.float64)[:2]
    offsets = np.arange(-params.remeasure_gate, params.remeasure_gate + 1e-9, 0.005)
    grid = known + np.stack(np.meshgrid(offsets, offsets), axis=-1).reshape(-1, 2)
    sub = np.random.default_rng(0).choice(len(pts), min(len(pts), 1500), replace=False)
    spread = np.abs(np.linalg.norm(pts[sub, None, :2] - grid[None], axis=2) - radii[sub, None])
    centre = grid[int(np.argmin(np.median(spread, axis=0)))].copy()
    keep = np.ones(len(pts), dtype=bool)
    for _ in range(20):
        diff = pts[keep, :2] - centre
        dist = np.maximum(np.linalg.norm(diff, axis=1), 1e-9)
        step, *_ = np.linalg.lstsq(-diff / dist[:, None], -(dist - radii[keep]), rcond=None)
        centre += step
        residual = np.abs(np.linalg.norm(pts[:, :2] - centre, axis=1) - radii)
        sigma = max(1.4826 * float(np.median(residual[keep])), 5e-4)
        keep = residual <= 3 * sigma
        if keep.sum() < MIN_POINTS:
            raise GeometryError("the second view's bottle fit kept too few points")
        if np.linalg.norm(step) < 1e-7:
            break
    residual = np.abs(np.linalg.norm(pts[:, :2] - centre, axis=1) - radii)
    if float(np.median(residual)) > params.remeasure_max_residual:
        raise GeometryError(f"the second view's points fit the bottle's shape to {1000 * np.median(residual):.1f} mm "
                            f"(> {1000 * params.remeasure_max_residual:.1f}): something else")
    return replace(bottle, axis_xy=centre)


def _radius_profile(points: np.ndarray, axis_xy: np.ndarray, bottom: float, top: float, params: GeometryParams,
                    slice_height: float | None = None, iterations: int = 8
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The body's axis and outer radius by height, fitted together: (axis_xy, slice heights, radii), m.

    One view sees the near half of the body, and every visible point of a height slice lies at that slice's
    radius from the axis, whatever the profile's shape. A single circle fitted to a bulging body is pulled
    towards the camera (it averages several radii); alternating between the slices' radii (median distances)
    and a Gauss-Newton step of the axis on all slices' residuals removes that bias.
    """
    step = slice_height or params.profile_slice
    edges = np.arange(bottom, top + step, step)
    which = np.digitize(points[:, 2], edges) - 1
    # points below `bottom` (which -1) or above the last slice count in no slice
    inside = (which >= 0) & (which < len(edges) - 1)
    counts = np.bincount(which[inside], minlength=len(edges) - 1)
    good = [k for k in range(len(edges) - 1) if counts[k] >= params.profile_min_points]
    if not good:
        return np.asarray(axis_xy, float), np.zeros(0), np.zeros(0)
    keep = np.isin(which, good)
    pts, slice_of = points[keep], which[keep]
    centre = np.asarray(axis_xy, dtype=np.float64)[:2].copy()
    radii = np.zeros(len(edges))
    for _ in range(iterations):
        diff = pts[:, :2] - centre
        dist = np.maximum(np.linalg.norm(diff, axis=1), 1e-9)
        for k in good:
            radii[k] = float(np.median(dist[slice_of == k]))
        residual = dist - radii[slice_of]
        sigma = max(1.4826 * float(np.median(np.abs(residual))), 5e-4)
        inlier = np.abs(residual) <= 3 * sigma
        J = -diff[inlier] / dist[inlier, None]  # d residual / d centre (the radii are re-estimated above)
        step, *_ = np.linalg.lstsq(J, -residual[inlier], rcond=None)
        centre += step
        if np.linalg.norm(step) < 1e-6:
            break
    dist = np.linalg.norm(pts[:, :2] - centre, axis=1)
    for k in good:
        radii[k] = float(np.median(dist[slice_of == k]))
    heights = (edges[:-1] + edges[1:]) / 2
    return centre, heights[good], radii[good]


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


def estimate_pour(contain_points: np.ndarray, object_points: np.ndarray | None, class_id: int,
                  params: GeometryParams) -> PourTarget:
    """Opening centre, radius and rim height of a container from its contain region (+ its other points)."""
    pts = reject_outliers(contain_points, k=5.0)
    if len(pts) < MIN_POINTS:
        raise GeometryError(f"container contain region has {len(pts)} valid points (< {MIN_POINTS})")
    rim = float(np.percentile(pts[:, 2], 100.0 - params.extreme_percentile))
    band_pts = pts
    if object_points is not None and len(object_points):
        band_pts = np.vstack([pts, reject_outliers(object_points, k=5.0)])
    band = band_pts[band_pts[:, 2] > rim - params.rim_band]
    if len(band) < MIN_POINTS:
        raise GeometryError(f"container rim band has {len(band)} points (< {MIN_POINTS})")
    centre_xy, r_mid = fit_circle_xy(band)
    # The band's lower part shows one face of the wall on each side (the inside of the far side, the outside of
    # the near one), whose circle sits half a wall towards the camera; the top of the rim shows the wall's mid
    # all round, and a sloped wall (a conical bowl) spans several radii: so the axis and the radius come from a
    # thin top band, its radius measured by height and taken at the rim.
    axis, heights, radii = _radius_profile(band, centre_xy, rim - params.rim_profile_band, rim, params,
                                           slice_height=params.rim_slice)
    if len(heights) >= 2:
        slope, intercept = np.polyfit(heights, radii, 1)
        r_mid = float(slope * rim + intercept)
        centre_xy = axis
    radius = r_mid - params.wall_thickness_prior / 2
    centre = np.array([centre_xy[0], centre_xy[1], rim])
    mouth = centre + np.array([0.0, 0.0, params.pour_mouth_clearance])
    return PourTarget(centre, radius, rim, mouth, class_id)


def obstacle_from_points(points: np.ndarray, class_id: int, surface_z: float,
                         surface_margin: float = 0.0) -> Obstacle | None:
    """The tighter of two vertical prisms around an object's points, or None when too few points.

    Points less than ``surface_margin`` above ``surface_z`` are the counter, not the object: a learned mask
    pasted into its box takes counter pixels around a tool (learned seeds 8039 and 8068: hammer boxes 9.5 cm
    wide instead of 4.5, across the bottle's approach), and an object's own lowest skin adds no footprint that
    its higher points do not give (a knife's 3 mm blade lies below any hand pose).

    A cylinder about the median point (99th percentile radius) or a box along the footprint's principal axes
    (0.5 to 99.5 percentile along each): the box wins when its footprint is the smaller, i.e. for elongated
    objects (tools); a round one keeps its cylinder. Both reach from ``surface_z`` to the 99.5th percentile height.
    The box's extents come from all the points, not only those within reach of the median: distance-to-median
    outlier rejection trims a long tool's ends (6% of a spatula's points, up to 1.5 cm beyond the rest), and the
    percentiles along each axis already drop stray pixels.
    """
    points = points[points[:, 2] >= surface_z + surface_margin]
    pts = reject_outliers(points, k=5.0)
    if len(pts) < MIN_POINTS:
        return None
    xy = pts[:, :2]
    top = float(np.percentile(pts[:, 2], 99.5))
    c = np.median(xy, axis=0)
    r = float(np.percentile(np.linalg.norm(xy - c, axis=1), 99.0))
    _, axes = np.linalg.eigh(np.cov((xy - xy.mean(axis=0)).T))
    major = axes[:, 1]  # eigenvalues ascend: the last vector is the long axis
    yaw = float(np.arctan2(major[1], major[0]))
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])  # box axes as columns
    lo, hi = np.percentile(points[:, :2] @ rot, [0.5, 99.5], axis=0)
    half = (hi - lo) / 2
    if 4 * half[0] * half[1] < np.pi * r * r:
        centre = rot @ ((lo + hi) / 2)
        bound = float(np.linalg.norm(half))
        return Obstacle(centre, bound, surface_z, top, class_id, half_extents_xy=half, yaw=yaw)
    return Obstacle(c, r, surface_z, top, class_id)


def _on_bottle(points: np.ndarray, bottle: BottleEstimate, params: GeometryParams) -> np.ndarray:
    """Mask of the points within the fitted bottle's radius + `bottle_axis_margin` of its axis: the bottle's, whatever
    other object's mask they came in."""
    return _near_axis_xy(points, bottle.axis_xy, bottle.radius + params.bottle_axis_margin)


def best_container(objects: Sequence[PerceivedObject], target_class: int) -> PerceivedObject:
    """The best-scoring perceived object of `target_class`; raises NoPourTarget when there is none."""
    containers = sorted((o for o in objects if o.class_id == target_class), key=lambda o: -o.score)
    if not containers:
        raise NoPourTarget(f"no container of class {target_class} among the perceived objects")
    return containers[0]


def _container(c: PerceivedObject, cloud: Callable[[np.ndarray], np.ndarray], surface_z: float,
               params: GeometryParams, bottle: tuple[PerceivedObject, BottleEstimate] | None = None
               ) -> tuple[PourTarget, tuple[Obstacle, ...]]:
    """The pour target of container `c` and its obstacles (standing on `surface_z`): the body about the opening,
    then the rest of the container (its handle) when its points reach beyond the body, both `of_target`; raises
    NoPourTarget. `bottle`: the bottle's detection and fitted body, whose pixels and points are not the
    container's (a learned container mask pasted into a box over the bottle takes some of it: learned seed 9318,
    a pan's "opening" fitted to the bottle's mouth, the highest of its contain points).

    The body's cylinder bounds the wall only: a mug's handle or a pan's reaches 3-16 cm beyond it, and without an
    obstacle of its own the arm swept through it (learned seed 9048: the wrist knocked a mug 3.8 cm in the
    approach). The handle is what lies beyond the wall whatever its label: the network labels a mug's handle
    `w-grasp` as often as `grasp` (9048: no `grasp` pixel at all)."""
    if bottle is not None:
        seen, body_fit = bottle
        mask = c.mask & ~seen.mask

        def own(region: np.ndarray) -> np.ndarray:
            pts = cloud(region & mask)
            return pts[~_on_bottle(pts, body_fit, params)]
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
    beyond = pts[~_near_axis_xy(pts, pour.centre, body.radius + params.container_axis_margin)]
    beyond = beyond[beyond[:, 2] >= surface_z + params.obstacle_surface_margin]
    handle = obstacle_from_points(beyond, c.class_id, surface_z)
    if handle is None:
        return pour, (body,)
    # a handle leaves the counter free below it: a pan's 4-6 cm up, where the fingers of a grasp on a bottle
    # beside its end pass (seed 89: 1 cm from the bottle; from the counter up it refused every grasp)
    bottom = float(np.percentile(beyond[:, 2], params.extreme_percentile))
    return pour, (body, replace(handle, bottom_z=min(bottom, handle.top_z), of_target=True))


def compute_container_targets(objects: Sequence[PerceivedObject], depth: np.ndarray, intrinsics: Intrinsics,
                              world_from_camera: np.ndarray, target_class: int, surface_z: float,
                              params: GeometryParams) -> tuple[PourTarget, tuple[Obstacle, ...]]:
    """The pour target and the obstacles (`_container`) of the best-scoring container of `target_class` alone
    (the bottle may be in the hand): what a look before the pour updates. Raises NoPourTarget."""
    return _container(best_container(objects, target_class),
                      lambda mask: backproject(mask, depth, intrinsics, world_from_camera), surface_z, params)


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
        surface = surface_around(b.mask, occupied, cloud, params.surface_ring_px)
        bottle = estimate_bottle(grasp_pts, cloud(b.region(AFF_CONTAIN)), params, surface)
        grasp = grasp_from_bottle(bottle, robot_base_xy, params)
    except NoGraspTarget:
        raise
    except GeometryError as err:
        raise NoGraspTarget(f"bottle: {err}") from err
    pour, container = _container(c, cloud, bottle.bottom_z, params, bottle=(b, bottle))
    obstacles = list(container)
    # a pixel belongs to one object: the bottle and the target claim theirs first, so a neighbour's mask that
    # bleeds onto the bottle (learned masks are pasted into overlapping boxes) does not wall the bottle in; the
    # pixels of the bottle or the container that their own masks missed are caught in 3D, inside the fitted
    # bodies (learned seed 140: a spatula's mask took 28 pixels of the cup's rim and its obstacle grew to the
    # rim's height, across the path to the bottle). The neighbours then claim theirs in order of score: two
    # overlapping tool boxes paste one tool's pixels into the other's mask too (learned seed 8068: a hammer's box
    # doubled in width over the other hammer and blocked the approach); the contested pixels stay in the surer
    # detection's obstacle.
    claimed = b.mask | c.mask
    container_reach = obstacles[0].radius + params.container_axis_margin
    for o in sorted((o for o in objects if o is not b and o is not c), key=lambda o: -o.score):
        pts = cloud(o.mask & ~claimed)
        claimed = claimed | o.mask
        on_bottle = _on_bottle(pts, bottle, params)
        on_container = _near_axis_xy(pts, pour.centre, container_reach)
        obs = obstacle_from_points(pts[~(on_bottle | on_container)], o.class_id, bottle.bottom_z,
                                   params.obstacle_surface_margin)
        if obs is not None:
            obstacles.append(obs)
    return TaskTargets(bottle, grasp, pour, tuple(obstacles), bottle.bottom_z)
