"""Shape geometry for the task objects, numpy only: wall profiles, the meshes revolved or extruded from them, and
the inner volume that the liquid metrics test particles against.

A thin-walled vessel (bottle, cup, bowl, pan) is a *mid-wall profile*: a polyline of (radius, height) knots in
the object frame (origin at the base centre, z up, metres), heights strictly increasing from the top of the floor
to the rim, and a wall thickness. Its inner and outer surfaces are the profile offset by half the thickness along
the profile's normal; revolved about z they give the smooth visual meshes. Collision uses one box per profile
segment and angular sector (``WallPiece``), so the wall's inside at any height is a regular polygon whose
apothem is the inner surface's radius: ``InnerVolume`` tests exactly that polygon, which is why a particle lying
in a corner of a six-sided wall is counted inside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class ShapeError(ValueError):
    """A shape's parameters describe an impossible object (the message names the quantity)."""


@dataclass(frozen=True)
class Profile:
    """A vessel wall's mid-surface: knots (radius_m, height_m) bottom to top, and the wall thickness (m)."""

    radius: np.ndarray  # (K,) m, > 0
    height: np.ndarray  # (K,) m, strictly increasing
    thickness: float

    def __post_init__(self) -> None:
        r, z = np.asarray(self.radius, float), np.asarray(self.height, float)
        if r.shape != z.shape or len(r) < 2:
            raise ShapeError("a profile needs at least two (radius, height) knots")
        if np.any(np.diff(z) <= 0):
            raise ShapeError("a profile's heights must increase from the floor to the rim")
        if np.any(r - self.thickness / 2 <= 0):
            raise ShapeError(f"a profile radius ({r.min():.4f} m) is not larger than half the wall thickness")
        object.__setattr__(self, "radius", r)
        object.__setattr__(self, "height", z)

    def offset(self, sign: float) -> tuple[np.ndarray, np.ndarray]:
        """The surface at ``sign * thickness / 2`` along the outward normal (sign +1: outer, -1: inner): knots
        (radius, height). The offset is taken horizontally scaled by 1 / cos(tilt), so that each offset segment is
        the face of that segment's collision box."""
        r, z = self.radius, self.height
        tilt = np.arctan2(np.diff(r), np.diff(z))  # per segment, > 0 leans outward
        # knots take their segments' mean horizontal offset (a bend between segments is a corner of both faces)
        seg = self.thickness / 2 / np.cos(tilt)
        knot = np.concatenate([[seg[0]], (seg[:-1] + seg[1:]) / 2, [seg[-1]]])
        return r + sign * knot, z.copy()

    def inner_radius_at(self, z: np.ndarray) -> np.ndarray:
        """Inner surface radius (m) at heights ``z``, clamped to the floor and rim knots."""
        r_in, z_in = self.offset(-1.0)
        return np.interp(z, z_in, r_in)

    @property
    def max_outer_radius(self) -> float:
        return float(self.offset(+1.0)[0].max())


@dataclass(frozen=True)
class InnerVolume:
    """The inside of a vessel in its object frame: at height z, the regular ``sides``-gon whose face normals point
    along angles 2 pi k / sides and whose apothem is ``apothem(z)`` (linear between knots), from ``floor_z`` to
    ``rim_z``. A point is inside when it lies within that polygon at its height."""

    heights: np.ndarray  # (K,) m, increasing; heights[0] is the floor top, heights[-1] the rim
    apothems: np.ndarray  # (K,) m
    sides: int

    @property
    def floor_z(self) -> float:
        return float(self.heights[0])

    @property
    def rim_z(self) -> float:
        return float(self.heights[-1])

    def apothem(self, z: np.ndarray) -> np.ndarray:
        return np.interp(z, self.heights, self.apothems)

    def polygon_radius(self, xy: np.ndarray) -> np.ndarray:
        """The polygon 'radius' of points (N, 2): the largest projection on a face normal (m). A point is within
        the polygon of apothem a exactly when this is <= a."""
        angles = 2 * np.pi * np.arange(self.sides) / self.sides
        normals = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        return (np.asarray(xy)[:, :2] @ normals.T).max(axis=1)

    def contains(self, local: np.ndarray, below_floor: float = 0.0) -> np.ndarray:
        """(N,) bool for object-frame points (N, 3): inside the polygon at their height, between ``floor_z -
        below_floor`` and ``rim_z``."""
        z = local[:, 2]
        within = self.polygon_radius(local) <= self.apothem(np.clip(z, self.floor_z, self.rim_z))
        return within & (z >= self.floor_z - below_floor) & (z <= self.rim_z)

    @staticmethod
    def of_profile(profile: Profile, sides: int) -> "InnerVolume":
        r_in, z_in = profile.offset(-1.0)
        return InnerVolume(z_in, r_in, sides)


@dataclass(frozen=True)
class WallPiece:
    """One collision box of a revolved wall: centre (3,), MuJoCo quaternion (w, x, y, z) and half sizes (3,)."""

    centre: np.ndarray
    quat: np.ndarray
    half_size: np.ndarray


def quat_z_then_y(yaw: float, tilt: float) -> np.ndarray:
    """Rotation Rz(yaw) * Ry(tilt) as a (w, x, y, z) quaternion."""
    cz, sz, cy, sy = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(tilt / 2), math.sin(tilt / 2)
    return np.array([cz * cy, -sz * sy, cz * sy, sz * cy])


def wall_pieces(profile: Profile, sides: int, overlap: float | None = None) -> list[WallPiece]:
    """Boxes covering the revolved wall: one per profile segment and angular sector.

    Neighbouring sectors overlap at their outer corners, and segments that meet at a bend are lengthened by
    ``overlap`` (default half the thickness) at the shared knot, so the wedge a bend opens on its convex side is
    filled: no 5 mm particle finds a gap. The lowest segment reaches as far into the floor below its first knot.
    """
    t = profile.thickness
    overlap = t / 2 if overlap is None else overlap
    pieces = []
    r, z = profile.radius, profile.height
    n_seg = len(r) - 1
    for j in range(n_seg):
        dr, dz = r[j + 1] - r[j], z[j + 1] - z[j]
        length = math.hypot(dr, dz)
        tilt = math.atan2(dr, dz)
        ext_lo = overlap
        ext_hi = overlap if j < n_seg - 1 else 0.0
        u = np.array([dr, dz]) / length
        mid = np.array([(r[j] + r[j + 1]) / 2, (z[j] + z[j + 1]) / 2]) + u * (ext_hi - ext_lo) / 2
        half_len = (length + ext_lo + ext_hi) / 2
        outer = max(r[j], r[j + 1]) + t / 2 + overlap
        half_width = outer * math.tan(math.pi / sides) * 1.05
        for k in range(sides):
            yaw = 2 * math.pi * k / sides
            centre = np.array([mid[0] * math.cos(yaw), mid[0] * math.sin(yaw), mid[1]])
            pieces.append(WallPiece(centre, quat_z_then_y(yaw, tilt), np.array([t / 2, half_width, half_len])))
    return pieces


# ---------------------------------------------------------------------------------------------------- meshes
@dataclass(frozen=True)
class TriangleMesh:
    """Vertices (V, 3) in m and triangles (F, 3) of vertex indices, counter-clockwise seen from outside."""

    vertices: np.ndarray
    faces: np.ndarray


def refine(radius: np.ndarray, height: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """The polyline with extra knots so that no segment is longer than ``step`` (m)."""
    rs, zs = [radius[0]], [height[0]]
    for j in range(len(radius) - 1):
        n = max(1, math.ceil(math.hypot(radius[j + 1] - radius[j], height[j + 1] - height[j]) / step))
        for i in range(1, n + 1):
            rs.append(radius[j] + (radius[j + 1] - radius[j]) * i / n)
            zs.append(height[j] + (height[j + 1] - height[j]) * i / n)
    return np.asarray(rs), np.asarray(zs)


def revolve(radius: np.ndarray, height: np.ndarray, segments: int = 48, facing: float = 1.0) -> TriangleMesh:
    """The surface swept by the polyline (radius, height) about z. ``facing`` +1 puts the front faces outward
    (away from the axis), -1 inward (an inner wall seen from inside)."""
    radius, height = np.asarray(radius, float), np.asarray(height, float)
    k = len(radius)
    angles = 2 * np.pi * np.arange(segments) / segments
    verts = np.stack([radius[:, None] * np.cos(angles)[None, :], radius[:, None] * np.sin(angles)[None, :],
                      np.repeat(height[:, None], segments, axis=1)], axis=2).reshape(-1, 3)
    faces = []
    for i in range(k - 1):
        for s in range(segments):
            a, b = i * segments + s, i * segments + (s + 1) % segments
            c, d = a + segments, b + segments
            faces += [(a, b, d), (a, d, c)] if facing > 0 else [(a, d, b), (a, c, d)]
    return TriangleMesh(verts, np.asarray(faces, dtype=np.int32))


def annulus(r_inner: float, r_outer: float, z: float, segments: int = 48, up: bool = True) -> TriangleMesh:
    """A flat ring at height z (a disc when ``r_inner`` is 0), front faces up or down."""
    if r_inner <= 0:
        angles = 2 * np.pi * np.arange(segments) / segments
        verts = np.vstack([[0.0, 0.0, z], np.stack([r_outer * np.cos(angles), r_outer * np.sin(angles),
                                                    np.full(segments, z)], axis=1)])
        faces = [(0, 1 + s, 1 + (s + 1) % segments) for s in range(segments)]
        faces = faces if up else [(a, c, b) for a, b, c in faces]
        return TriangleMesh(verts, np.asarray(faces, dtype=np.int32))
    mesh = revolve(np.array([r_inner, r_outer]), np.array([z, z + 1e-9]), segments)
    if up:  # revolve's outward faces of a flat ring point down
        mesh = TriangleMesh(mesh.vertices, mesh.faces[:, ::-1].copy())
    return mesh


def extrude(outline_xy: np.ndarray, z0: float, z1: float) -> TriangleMesh:
    """A prism: the convex polygon ``outline_xy`` (N, 2), counter-clockwise, from height z0 to z1 (m)."""
    xy = np.asarray(outline_xy, float)
    n = len(xy)
    verts = np.vstack([np.column_stack([xy, np.full(n, z0)]), np.column_stack([xy, np.full(n, z1)])])
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, n + j), (i, n + j, n + i)]
    for i in range(1, n - 1):
        faces += [(0, i + 1, i), (n, n + i, n + i + 1)]
    return TriangleMesh(verts, np.asarray(faces, dtype=np.int32))


def merge(*meshes: TriangleMesh) -> TriangleMesh:
    verts, faces, base = [], [], 0
    for m in meshes:
        verts.append(m.vertices)
        faces.append(m.faces + base)
        base += len(m.vertices)
    return TriangleMesh(np.vstack(verts), np.vstack(faces))


# ---------------------------------------------------------------------------------------------------- outlines
def ellipse_outline(half_x: float, half_y: float, centre_x: float = 0.0, n: int = 24) -> np.ndarray:
    t = 2 * np.pi * np.arange(n) / n
    return np.column_stack([centre_x + half_x * np.cos(t), half_y * np.sin(t)])


def rounded_rect_outline(x0: float, x1: float, half_y: float, corner: float, n_corner: int = 5) -> np.ndarray:
    """Counter-clockwise outline of the rectangle [x0, x1] x [-half_y, half_y] with rounded corners (m)."""
    c = min(corner, (x1 - x0) / 2, half_y) * 0.999
    pts = []
    for cx, cy, a0 in ((x1 - c, -half_y + c, -np.pi / 2), (x1 - c, half_y - c, 0.0),
                       (x0 + c, half_y - c, np.pi / 2), (x0 + c, -half_y + c, np.pi)):
        for a in a0 + np.linspace(0, np.pi / 2, n_corner):
            pts.append((cx + c * math.cos(a), cy + c * math.sin(a)))
    return np.asarray(pts)


def paddle_outline(length: float, width: float, neck_width: float, end_depth: float, n: int = 12) -> np.ndarray:
    """A spatula head along +x from the handle (x = 0): it widens from ``neck_width`` to ``width`` over the first
    fifth of its length, runs straight, and ends in a half-ellipse ``end_depth`` (fraction of the length) deep.
    Convex, counter-clockwise (m)."""
    half = width / 2
    depth = end_depth * length
    x_end = length - depth
    pts = [(0.0, -neck_width / 2), (0.2 * length, -half)]
    for a in np.linspace(-np.pi / 2, np.pi / 2, n):
        pts.append((x_end + depth * math.cos(a), half * math.sin(a)))
    pts += [(0.2 * length, half), (0.0, neck_width / 2)]
    return np.asarray(pts)


def nakiri_outline(length: float, width: float, n: int = 8) -> np.ndarray:
    """A nakiri's rectangular blade along +x from the bolster (x = 0): a straight edge at y = -width / 2 that ends
    in a square corner at the front, a straight spine at y = +width / 2 whose front corner is rounded with a radius
    of half the width. Convex, counter-clockwise (m)."""
    half = width / 2
    r = half
    pts = [(0.0, -half), (length, -half)]
    for a in np.linspace(0.0, np.pi / 2, n):
        pts.append((length - r + r * math.cos(a), half - r + r * math.sin(a)))
    pts.append((0.0, half))
    return np.asarray(pts)


def slanted_outline(length: float, width: float, neck_width: float, slant: float) -> np.ndarray:
    """A fish spatula's head along +x from the handle (x = 0): it widens from ``neck_width`` to ``width`` over the
    first fifth of its length and ends in a straight cut whose one corner sits ``slant`` (fraction of the length)
    behind the other. Convex, counter-clockwise (m)."""
    half = width / 2
    return np.asarray([(0.0, -neck_width / 2), (0.2 * length, -half), ((1.0 - slant) * length, -half),
                       (length, half), (0.2 * length, half), (0.0, neck_width / 2)])


def blade_outline(length: float, width: float, tip_drop: float, n: int = 16) -> np.ndarray:
    """A knife blade along +x from the bolster (x = 0): straight spine at y = +width / 2, an edge that runs
    straight from y = -width / 2 and curves up to the tip, which sits ``tip_drop`` (fraction of width) below the
    spine. Convex, counter-clockwise."""
    half = width / 2
    tip_y = half - tip_drop * width
    pts = [(0.0, -half)]
    # the edge: flat for 55% of the length, then a quarter-ellipse up to the tip
    x_curve = 0.55 * length
    for a in np.linspace(0, np.pi / 2, n):
        pts.append((x_curve + (length - x_curve) * math.sin(a), tip_y - (tip_y + half) * math.cos(a)))
    if tip_drop > 0:
        pts.append((length * (1.0 - 0.3 * tip_drop), half))  # the spine bends down to the tip near its end
    pts.append((0.0, half))
    return np.asarray(pts)
