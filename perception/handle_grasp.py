"""A top-down grasp across a tool's handle, from the 3D points of its `grasp` region and of its working part.

Shared by the oracle and the learned perception (only where the masks come from differs), like the bottle's
grasp. World frame z up, metres, radians. A tool lies on the counter: its handle's axis is the principal axis of
the handle points' horizontal footprint, oriented towards the working part (blade, head); the grasp closes the
fingers across that axis at the handle's middle, or nearer the working part where the handle's end is too thin,
and is approached from above. It closes near the working part's end of the handle rather than its middle:
the tool's centre of mass lies beyond the handle, and the nearer the grasp, the smaller the torque that turns
the tool in the fingers while it is carried.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.geometry import MIN_POINTS, GeometryError, reject_outliers


MIN_SLICE_POINTS = 5  # points a slice of the handle needs to give a width


class NoHandleGrasp(GeometryError):
    """What was perceived of the tool does not give a handle grasp (too few points, no working part, too wide)."""


@dataclass(frozen=True)
class HandleGraspParams:
    """Tuning of the handle grasp (m), read from the scene YAML's `put_away.handle` section."""

    edge_percentile: float  # a handle's ends and sides: this percentile and 100 minus it (stray pixels)
    slice_length: float  # along-axis slices in which the handle's width is measured
    min_width: float  # slices narrower than this are the handle's thin end or a stray pixel row
    max_width: float  # widest handle the open fingers close across with clearance to spare
    end_margin: float  # the grasp stays this far from the handle's ends (along the axis)
    working_end_offset: float  # the preferred grasp: this far along the handle from its working-part end
    outlier_mads: float  # points farther from the median than this many robust sigmas are stray pixels


@dataclass(frozen=True)
class HandleGrasp:
    """A grasp across a tool's handle, approached from above. World frame, m.

    centre: (3,) point on the handle's axis the fingers close around, at the handle's top height; axis: (2,)
    horizontal unit vector along the handle, pointing from the handle towards the working part; closing: (2,)
    horizontal unit vector across the handle (the fingers' motion), z x axis; width: the handle's width across
    the axis at the grasp; top_z: the handle's highest point; handle_length: the handle's extent along the axis;
    working_centre: (3,) centroid of the working part's points; reach: from the grasp centre to the tool's far end
    (along the axis, m); tail: from the grasp centre back to the handle's end (m).
    """

    centre: np.ndarray
    axis: np.ndarray
    closing: np.ndarray
    width: float
    top_z: float
    handle_length: float
    working_centre: np.ndarray
    reach: float
    tail: float

    @property
    def yaw(self) -> float:
        """Heading of the handle's axis about world z (rad, from the x axis)."""
        return float(np.arctan2(self.axis[1], self.axis[0]))


def handle_axis(handle_xy: np.ndarray, towards_xy: np.ndarray) -> np.ndarray:
    """Unit principal axis (2,) of a horizontal footprint, the sign chosen to point towards `towards_xy`."""
    centred = handle_xy - handle_xy.mean(axis=0)
    _, vectors = np.linalg.eigh(np.cov(centred.T))
    axis = vectors[:, 1]  # eigenvalues ascend: the last vector is the long axis
    if float(np.dot(np.asarray(towards_xy) - handle_xy.mean(axis=0), axis)) < 0.0:
        axis = -axis
    return axis / np.linalg.norm(axis)


def handle_grasp(grasp_points: np.ndarray, working_points: np.ndarray, params: HandleGraspParams) -> HandleGrasp:
    """The grasp across the handle whose `grasp` points (N, 3) and working-part points (M, 3) are given.

    Raises NoHandleGrasp naming what is missing. The grasp point's height is the handle's top: how deep the
    fingers go is the controller's (it knows its finger pads and the counter).
    """
    if len(grasp_points) < MIN_POINTS:
        raise NoHandleGrasp(f"the tool's grasp region has {len(grasp_points)} valid points (< {MIN_POINTS})")
    if len(working_points) < MIN_POINTS:
        raise NoHandleGrasp(f"the tool's working part has {len(working_points)} valid points (< {MIN_POINTS}): "
                            "without it the handle's direction is unknown")
    handle = reject_outliers(grasp_points, k=params.outlier_mads)
    working = reject_outliers(working_points, k=params.outlier_mads)
    working_centre = np.median(working, axis=0)
    axis = handle_axis(handle[:, :2], working_centre[:2])
    closing = np.array([-axis[1], axis[0]])
    origin = np.median(handle[:, :2], axis=0)
    along = (handle[:, :2] - origin) @ axis
    across = (handle[:, :2] - origin) @ closing
    lo, hi = np.percentile(along, [params.edge_percentile, 100.0 - params.edge_percentile])
    # the handle's width along its length: the grasp goes `working_end_offset` from the working part's end of
    # the handle (at most to its middle), or as near there as a slice wide enough to hold lies
    # where the handle meets the working part: its own last points, or the working part's first where the head
    # hides the handle's end from the camera (a hammer's block head hid 6 mm of it)
    working_along = (working[:, :2] - origin) @ axis
    handle_top = float(np.percentile(handle[:, 2], 100.0 - params.edge_percentile))
    junction = max(float(hi), float(np.percentile(working_along, params.edge_percentile)))
    preferred = max(junction - params.working_end_offset, 0.5 * (lo + junction))
    step = 0.5 * params.slice_length
    reach_back = max(preferred - (lo + params.end_margin), 0.0)
    reach_on = max((junction - params.end_margin) - preferred, 0.0)
    offsets = [0.0] + [o for k in range(1, int(max(reach_back, reach_on) / step) + 1)
                       for o in (-k * step, k * step) if -reach_back <= o <= reach_on]
    chosen: tuple[float, float, float] | None = None  # (along, width, across centre)
    widths_seen: list[float] = []
    for offset in offsets:
        centre_along = preferred + offset
        sel = np.abs(along - centre_along) <= step
        if np.count_nonzero(sel) < MIN_SLICE_POINTS:
            continue
        w_lo, w_hi = np.percentile(across[sel], [params.edge_percentile, 100.0 - params.edge_percentile])
        width = float(w_hi - w_lo)
        widths_seen.append(width)
        if params.min_width <= width <= params.max_width:
            chosen = (centre_along, width, 0.5 * (w_lo + w_hi))
            break
    if chosen is None:
        seen = f"{min(widths_seen) * 1000:.0f}-{max(widths_seen) * 1000:.0f} mm" if widths_seen else "no slice"
        raise NoHandleGrasp(f"no part of the handle is between {params.min_width * 1000:.0f} and "
                            f"{params.max_width * 1000:.0f} mm wide (measured: {seen})")
    centre_along, width, centre_across = chosen
    centre_xy = origin + centre_along * axis + centre_across * closing
    top_z = handle_top
    far_end = float(np.percentile(working_along, 100.0 - params.edge_percentile))
    return HandleGrasp(centre=np.array([centre_xy[0], centre_xy[1], top_z]), axis=axis, closing=closing,
                       width=width, top_z=top_z, handle_length=float(hi - lo), working_centre=working_centre,
                       reach=far_end - centre_along, tail=centre_along - float(lo))
