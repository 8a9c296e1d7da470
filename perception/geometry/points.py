"""Depth pixels to world points, and which points stand about a vertical axis.

Cameras follow MuJoCo's convention (x right, y up, looking along -z); depth is the metric distance along the
optical axis, so pixel (u, v) = (column, row) with depth d lies at camera-frame
((u - cx) / fx * d, -(v - cy) / fy * d, -d). World frame z up, metres.
"""

from __future__ import annotations

import numpy as np

from perception.geometry.types import GeometryError, Intrinsics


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


def near_axis_xy(points: np.ndarray, axis_xy: np.ndarray, reach: float) -> np.ndarray:
    """Mask of the points whose horizontal distance to a vertical axis through ``axis_xy`` is at most ``reach`` (m)."""
    return np.linalg.norm(points[:, :2] - np.asarray(axis_xy)[:2], axis=1) <= reach
