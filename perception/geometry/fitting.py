"""Robust fits to partial views: outlier rejection, circles and radius profiles about a vertical axis.

A single view sees only the near side of each object, so centres are fitted robustly. Every fit here is one
Gauss-Newton loop (`robust_gauss_newton`) that drops, between steps, the points whose residual exceeds a number of
robust sigmas (`robust_sigma`: the median absolute deviation scaled to a normal's sigma). World frame, m.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from perception.geometry.params import GeometryParams
from perception.geometry.types import GeometryError

MAD_TO_SIGMA = 1.4826  # a normal distribution's sigma per median absolute deviation
SIGMA_FLOOR = 5e-4  # m: a clean fit's sigma stops here, so that it does not trim its own good points
DISTANCE_FLOOR = 1e-9  # m: a point's distance to the axis, floored before dividing by it
STEP_TOLERANCE = 1e-7  # m: a fit whose step is shorter has converged
PROFILE_STEP_TOLERANCE = 1e-6  # m: likewise for a radius profile's axis

# model(x) -> (residuals (N,), Jacobian (N, P)) of every point at parameters x (P,)
Model = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def robust_sigma(abs_deviations: np.ndarray, floor: float) -> float:
    """A normal's sigma from absolute deviations (m) by their median, at least `floor` (m)."""
    return max(MAD_TO_SIGMA * float(np.median(abs_deviations)), floor)


def robust_gauss_newton(model: Model, x0: np.ndarray, keep: np.ndarray | None = None, *, iterations: int,
                        trim: float = 3.0, tolerance: float = STEP_TOLERANCE, scale_from_kept: bool = True,
                        min_kept: int = 0, too_few: str = "a robust fit kept too few points"
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton on the kept points, re-trimmed after every step: the parameters and every point's residual.

    `keep`: the points of the first step (None: those within `trim` robust sigmas of all points' residuals at
    `x0`). After each step the kept points are those within `trim` sigmas, the sigma measured on the points kept
    before (`scale_from_kept`) or on all; fewer than `min_kept` raises GeometryError(`too_few`). Stops after
    `iterations` steps or a step shorter than `tolerance`.
    """
    x = np.array(x0, dtype=np.float64)
    r, J = model(x)
    if keep is None:
        keep = np.abs(r) <= trim * robust_sigma(np.abs(r), SIGMA_FLOOR)
    for _ in range(iterations):
        step, *_ = np.linalg.lstsq(J[keep], -r[keep], rcond=None)
        x = x + step
        r, J = model(x)
        res = np.abs(r)
        keep = res <= trim * robust_sigma(res[keep] if scale_from_kept else res, SIGMA_FLOOR)
        if keep.sum() < min_kept:
            raise GeometryError(too_few)
        if np.linalg.norm(step) < tolerance:
            break
    return x, r


def reject_outliers(points: np.ndarray, k: float, min_scale: float = 0.005) -> np.ndarray:
    """Drop points whose distance to the median point exceeds median + k robust sigmas of those distances (m).

    `min_scale` (m) floors the sigma so that a compact, clean cloud is not trimmed at its edges.
    """
    if len(points) < 3:
        return points
    dist = np.linalg.norm(points - np.median(points, axis=0), axis=1)
    med = float(np.median(dist))
    return points[dist <= med + k * robust_sigma(np.abs(dist - med), min_scale)]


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

    def model(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # x = (centre x, centre y, radius)
        diff = xy - x[:2]
        dist = np.maximum(np.linalg.norm(diff, axis=1), DISTANCE_FLOOR)
        return dist - x[2], np.column_stack([-diff / dist[:, None], -np.ones(len(dist))])

    x, _ = robust_gauss_newton(model, np.array([centre[0], centre[1], radius]), keep, iterations=iterations,
                               trim=trim, min_kept=3, too_few="circle fit degenerated (fewer than 3 inliers)")
    return x[:2], abs(float(x[2]))


def radius_profile(points: np.ndarray, axis_xy: np.ndarray, bottom: float, top: float, params: GeometryParams,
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
    radii = np.zeros(len(edges))

    def model(centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals to each slice's radius, re-estimated about `centre`; the Jacobian of the axis alone."""
        diff = pts[:, :2] - centre
        dist = np.maximum(np.linalg.norm(diff, axis=1), DISTANCE_FLOOR)
        for k in good:
            radii[k] = float(np.median(dist[slice_of == k]))
        return dist - radii[slice_of], -diff / dist[:, None]

    centre, _ = robust_gauss_newton(model, np.asarray(axis_xy, dtype=np.float64)[:2], iterations=iterations,
                                    tolerance=PROFILE_STEP_TOLERANCE, scale_from_kept=False)
    heights = (edges[:-1] + edges[1:]) / 2
    return centre, heights[good], radii[good]
