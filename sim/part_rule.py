"""The geometric rule that splits a vessel's triangle mesh into its labelled parts, with no hand annotation.

Input: a triangle mesh in the object frame (origin on the axis at the base, z up, metres), its faces wound
counter-clockwise seen from outside (outward normals). The rule measures the body's outer profile on the mesh
itself: per height slice and angular sector the largest radius, the slice's radius the median over the sectors
(so a handle, which fills a few sectors, does not widen it). Then, per face (its centroid and normal):

- open containers (bowl, cup, pan): a face beyond the body's outer profile is the ``handle``; one facing the
  axis is the ``inner`` wall; one facing up inside the body, below the rim's band, is the ``floor``; the rest is
  the ``outer`` wall (the rim's top counts as outer); an outer face below the inner floor's height is ``floor``
  (the generators' floor disc, which carries the floor's label on its side);
- bottles: the ``neck`` is everything above the height at which the outer profile, rising from its widest
  slice, first comes within ``NECK_TOLERANCE`` of its narrowest radius above that slice (the neck's outside,
  inside and lip); below it the ``shoulder``, down to where the body has narrowed a fifth of the way from its
  widest to the neck, and the ``body`` under that.

The measured profile (`MeshProfile`) also gives what the simulator needs of an imported vessel: its outer radius
by height, its inner floor, rim and inner radius by height, the neck's foot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.shapes import ShapeError

SECTORS = 24  # angular sectors of the profile measurement
HANDLE_MARGIN = 0.003  # m beyond the body's outer radius (and HANDLE_RATIO of it) a face is the handle's
HANDLE_RATIO = 1.04
FACING = 0.2  # |radial component| of a face normal above which it faces the axis or away from it
UPWARD = 0.5  # vertical component above which a face faces up
RIM_BAND = 0.12  # of the height: upward faces this close below the rim are the rim's top (outer)
NECK_TOLERANCE = 0.0005
OPENING_RATIO = 0.5  # a container's inner radius at the rim is at least this share of its widest outer radius  # m: the neck is where the outer radius stays this close to the top's


class PartRuleError(ShapeError):
    """The mesh cannot be split: no cavity, not upright, nothing to measure (the message names the quantity)."""


@dataclass(frozen=True)
class MeshProfile:
    """What the rule measured on a vessel's mesh (object frame, metres)."""

    heights: np.ndarray  # (K,) slice centres, increasing
    outer_radii: np.ndarray  # (K,) the body's outer radius per slice (NaN where the slice is empty)
    top: float  # the mesh's highest point on the body
    floor_z: float = 0.0  # open containers: the inner floor's height
    rim_z: float = 0.0  # open containers: the rim's height (median of the sectors' highest points)
    inner_heights: np.ndarray | None = None  # open containers: the inner wall's radius by height
    inner_radii: np.ndarray | None = None
    neck_z: float = 0.0  # bottles: the neck's foot
    widest_z: float = 0.0  # bottles: the widest slice

    def outer_radius_at(self, z: np.ndarray | float) -> np.ndarray:
        ok = np.isfinite(self.outer_radii)
        return np.interp(z, self.heights[ok], self.outer_radii[ok])

    @property
    def max_outer_radius(self) -> float:
        return float(np.nanmax(self.outer_radii))


def face_frames(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per face: centroid (F, 3), unit normal (F, 3) and area (F,)."""
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(cross, axis=1)
    normals = cross / np.maximum(norm, 1e-15)[:, None]
    return tri.mean(axis=1), normals, norm / 2


def _sector_max(values: np.ndarray, points: np.ndarray, heights: np.ndarray, step: float,
                min_sectors: int = SECTORS // 2) -> np.ndarray:
    """Per height slice, the median over the angular sectors of each sector's largest ``values``; NaN in a slice
    that fewer than ``min_sectors`` sectors reach."""
    angle = np.arctan2(points[:, 1], points[:, 0])
    sector = np.minimum(((angle + np.pi) / (2 * np.pi) * SECTORS).astype(int), SECTORS - 1)
    slice_ = np.clip(((points[:, 2] - heights[0]) / step + 0.5).astype(int), 0, len(heights) - 1)
    table = np.full((len(heights), SECTORS), np.nan)
    order = np.argsort(values)  # later writes (larger values) win
    table[slice_[order], sector[order]] = values[order]
    filled = np.isfinite(table).sum(axis=1)
    out = np.full(len(heights), np.nan)
    body = filled >= min_sectors  # a slice that only a handle reaches is not the body's
    if body.any():
        out[body] = np.nanmedian(table[body], axis=1)
    return out


def measure_outer(vertices: np.ndarray, slices: int = 60) -> MeshProfile:
    """The body's outer radius by height (median over sectors of the sectors' largest radius)."""
    z = vertices[:, 2]
    top = float(z.max())
    if top <= 0:
        raise PartRuleError("the mesh has no height")
    step = top / slices
    heights = (np.arange(slices) + 0.5) * step
    radius = np.hypot(vertices[:, 0], vertices[:, 1])
    # a slice's points include those of the faces crossing it: sample the mesh densely enough by its vertices
    outer = _sector_max(radius, vertices, heights, step)
    return MeshProfile(heights, outer, top)


def _densify(vertices: np.ndarray, faces: np.ndarray, max_edge: float) -> np.ndarray:
    """Vertices plus points along long faces (centroids and edge midpoints), so that slices see coarse faces."""
    tri = vertices[faces]
    pts = [vertices, tri.mean(axis=1), (tri[:, 0] + tri[:, 1]) / 2, (tri[:, 1] + tri[:, 2]) / 2,
           (tri[:, 2] + tri[:, 0]) / 2]
    edge = np.linalg.norm(tri[:, 1] - tri[:, 0], axis=1)
    long = edge > max_edge
    if long.any():
        for s in np.linspace(0.1, 0.9, 9):
            pts.append(tri[long, 0] * (1 - s) + tri[long, 1] * s)
            pts.append(tri[long, 1] * (1 - s) + tri[long, 2] * s)
            pts.append(tri[long, 2] * (1 - s) + tri[long, 0] * s)
    return np.vstack(pts)


def split_container(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, MeshProfile]:
    """Per face one of ``inner``, ``outer``, ``floor``, ``handle``, and the measured profile; raises PartRuleError
    when the mesh has no cavity."""
    points = _densify(vertices, faces, 0.004)
    prof = measure_outer(points)
    centre, normal, area = face_frames(vertices, faces)
    r = np.hypot(centre[:, 0], centre[:, 1])
    radial = np.where(r[:, None] > 1e-9, centre[:, :2] / np.maximum(r, 1e-9)[:, None], 0.0)
    n_r = (normal[:, :2] * radial).sum(axis=1)
    n_z = normal[:, 2]
    body_r = prof.outer_radius_at(centre[:, 2])
    handle = r > body_r * HANDLE_RATIO + HANDLE_MARGIN
    body_pts = points[np.hypot(points[:, 0], points[:, 1]) <= prof.outer_radius_at(points[:, 2]) * HANDLE_RATIO
                      + HANDLE_MARGIN]
    # the rim: median over the sectors of each sector's highest body point
    rim_table = _sector_max(body_pts[:, 2], np.column_stack([body_pts[:, :2], np.zeros(len(body_pts))]),
                            np.array([0.0]), 1.0)
    rim_z = float(rim_table[0])
    facing_in = (n_r < -FACING) & ~handle
    up = (n_z > UPWARD) & ~handle
    floor_faces = up & (centre[:, 2] < rim_z - RIM_BAND * rim_z)
    if floor_faces.sum() == 0 or facing_in.sum() == 0:
        raise PartRuleError("no cavity found (no upward-facing floor inside the body, or no wall facing the axis)")
    # the floor's height: the lowest fifth (by area) of the upward faces inside (a round bowl's lower wall faces
    # up too)
    order = np.argsort(centre[floor_faces, 2])
    cum = np.cumsum(area[floor_faces][order])
    floor_z = float(centre[floor_faces, 2][order][np.searchsorted(cum, 0.2 * cum[-1])])
    if floor_z > 0.7 * rim_z:
        raise PartRuleError(f"no cavity found (the inside's floor at {floor_z:.3f} m is near the top, "
                            f"{rim_z:.3f} m)")
    labels = np.full(len(faces), "outer", dtype=object)
    inside_up = up & (centre[:, 2] < rim_z - RIM_BAND * rim_z) & (centre[:, 2] >= floor_z - 0.25 * (floor_z + 1e-3))
    labels[facing_in] = "inner"
    labels[inside_up & ~facing_in] = "floor"
    labels[(labels == "outer") & (centre[:, 2] < floor_z) & ~handle] = "floor"
    labels[handle] = "handle"
    # inner wall radius by height: per slice, the median over sectors of the inner faces' radii
    inner_idx = np.flatnonzero(facing_in | (labels == "floor") & (centre[:, 2] >= floor_z))
    step = (rim_z - floor_z) / 20
    inner_h = floor_z + (np.arange(21)) * step
    inner_r = _sector_max(r[inner_idx], centre[inner_idx], inner_h, step)
    ok = np.isfinite(inner_r)
    if ok.sum() < 2:
        raise PartRuleError("no cavity found (the inner wall could not be measured)")
    inner_r = np.interp(inner_h, inner_h[ok], inner_r[ok])
    opening = float(inner_r[-7:].min())  # the narrowest of the inside's top third
    inner_r = np.maximum.accumulate(np.minimum(inner_r, prof.outer_radius_at(inner_h)))
    if opening < OPENING_RATIO * prof.max_outer_radius:
        raise PartRuleError(f"no open cavity found (the opening's radius {opening:.3f} m is under "
                            f"{OPENING_RATIO:.0%} of the body's {prof.max_outer_radius:.3f} m: a bottle, not a "
                            "container)")
    profile = MeshProfile(prof.heights, prof.outer_radii, prof.top, floor_z, rim_z, inner_h, inner_r)
    return labels.astype(str), profile


def split_bottle(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, MeshProfile]:
    """Per face one of ``body``, ``shoulder``, ``neck``, and the measured profile (with the neck's foot)."""
    points = _densify(vertices, faces, 0.004)
    prof = measure_outer(points, slices=240)
    ok = np.isfinite(prof.outer_radii)
    h, r = prof.heights[ok], prof.outer_radii[ok]
    widest = int(np.argmax(r))
    neck_r = float(r[widest:].min())  # the neck's narrowest (a lip above it may be wider)
    if neck_r > 0.85 * r[widest]:
        raise PartRuleError(f"no neck found (the narrowest radius above the body, {neck_r:.3f} m, is near the "
                            f"body's {r[widest]:.3f} m)")
    limit = neck_r + NECK_TOLERANCE
    # going up from the widest slice, the neck starts where the profile first comes within the tolerance of it
    first = int(np.flatnonzero(r[widest:] <= limit)[0]) + widest
    if first > widest:
        t = (r[first - 1] - limit) / max(r[first - 1] - r[first], 1e-9)
        neck_z = float(h[first - 1] + t * (h[first] - h[first - 1]))
    else:
        neck_z = float(h[first])
    neck_i = first
    top_r = neck_r
    # the shoulder starts where the body has narrowed from its widest by a fifth of the way to the neck
    narrowed = np.flatnonzero(r[widest:neck_i] < r[widest] - 0.2 * (r[widest] - top_r)) + widest
    widest_z = float(h[narrowed[0]]) if narrowed.size else float(h[widest])
    centre, _, _ = face_frames(vertices, faces)
    labels = np.where(centre[:, 2] >= neck_z, "neck", np.where(centre[:, 2] >= widest_z, "shoulder", "body"))
    profile = MeshProfile(prof.heights, prof.outer_radii, prof.top, neck_z=neck_z, widest_z=widest_z)
    return labels.astype(str), profile
