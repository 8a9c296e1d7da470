"""How low the bottle mouth may be at each tilt of the pour, from the bottle's size and the container's rim.

The pour tilts the bottle about a horizontal axis through its mouth, which sits above the opening's centre. The
stream leaves the mouth with the speed the liquid gained sliding down the tilted neck and drifts sideways as it
falls, so the lower the mouth is when the liquid starts to flow, the nearer the opening's centre the stream lands
(a long-necked wine bottle tipped out from 7 cm above a cup's rim put half its liquid past the far wall). The
bottle, though, must not hit the rim or the counter while it swings: this module gives the lowest mouth height
at each tilt that keeps the bottle clear of them.

The bottle is described by its outline: its outer radius r(u) at distance u from the mouth along its axis (the
measured neck, then the measured body profile down to the base), a surface of revolution; points of the hand that
holds it tilt with it. A point over the opening must stay above the rim; over the container's wall (beyond the
opening, less a margin), above `floor_z` (the rim and any object near the container, plus a clearance); beyond
the container's outer radius, when it is given, above `surround_z` (the counter and the objects around). World
frame, metres, radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from control.targets import BottleLike


@dataclass(frozen=True)
class MouthHeights:
    """The mouth's height (world z, m) along the pour: piecewise linear in the tilt fraction s in [0, 1]."""

    s: np.ndarray  # increasing knots from 0 to 1
    z: np.ndarray  # mouth height at each knot, non-increasing

    def at(self, s: float) -> float:
        return float(np.interp(min(max(s, 0.0), 1.0), self.s, self.z))

    @staticmethod
    def linear(z_start: float, z_end: float) -> "MouthHeights":
        return MouthHeights(np.array([0.0, 1.0]), np.array([z_start, z_end]))


@dataclass(frozen=True)
class BottleOutline:
    """The bottle's outer radius (m) by distance from its mouth along its axis (m, increasing from 0 to its
    length)."""

    distance: np.ndarray
    radius: np.ndarray

    def __post_init__(self):
        d, r = np.asarray(self.distance, float), np.asarray(self.radius, float)
        if d.ndim != 1 or d.shape != r.shape or len(d) < 2 or np.any(np.diff(d) < 0) or d[0] != 0.0:
            raise ValueError("a bottle outline needs >= 2 distances from 0 up, increasing, one radius each")
        if np.any(r <= 0):
            raise ValueError("a bottle outline's radii must be positive")

    @property
    def length(self) -> float:
        return float(self.distance[-1])

    @staticmethod
    def cylinder(length: float, radius: float) -> "BottleOutline":
        return BottleOutline(np.array([0.0, length]), np.array([radius, radius]))

    def padded(self, margin: float) -> "BottleOutline":
        return BottleOutline(self.distance, self.radius + margin)


def clear_mouth_heights(angle: float, outline: BottleOutline, floor_z: float, rim_z: float, opening_radius: float,
                        end_z: float, opening_margin: float = 0.01, knots: int = 57,
                        axial_samples: int = 48, around: int = 24,
                        held_points: np.ndarray | None = None, outer_radius: float | None = None,
                        surround_z: float | None = None) -> MouthHeights:
    """Lowest mouth heights along a tilt to `angle` (rad, magnitude used) that keep the bottle clear.

    outline: the bottle's radius by distance from the mouth; floor_z: the height the parts of the bottle beyond
    the opening stay above; rim_z / opening_radius: the container's rim height and inner radius (horizontally
    about the mouth); end_z: the mouth height at full tilt (the pour point), also the lowest the mouth goes at
    any tilt. The heights never rise as the tilt grows, so the mouth only descends while tilting and only rises
    while untilting. held_points: (N, 3) points that tilt with the bottle (the hand holding it), relative to the
    mouth in the pour frame at tilt 0: z up, y the tilt axis oriented so that the base swings towards +x; they
    must clear the rim and the floor as the bottle does. outer_radius / surround_z: when given, points beyond the
    container's outer radius (plus the margin) need only clear `surround_z` (the counter and the objects around
    the container), not `floor_z`.
    """
    s = np.linspace(0.0, 1.0, knots)
    theta = s * abs(angle)
    # The upright bottle's surface relative to the mouth (discs of radius r(u) at depth u under it), then what it
    # holds; the tilt turns them all by -theta about the pour frame's y axis.
    u = np.repeat(np.linspace(0.0, outline.length, axial_samples), around)
    r = np.interp(u, outline.distance, outline.radius)
    phi = np.tile(np.linspace(0.0, 2 * np.pi, around, endpoint=False), axial_samples)
    points = np.column_stack([r * np.cos(phi), r * np.sin(phi), -u])
    if held_points is not None and len(held_points):
        points = np.vstack([points, np.asarray(held_points, dtype=float)])
    cos, sin = np.cos(theta)[:, None], np.sin(theta)[:, None]
    x = points[None, :, 0] * cos - points[None, :, 2] * sin
    dz = points[None, :, 0] * sin + points[None, :, 2] * cos
    distance = np.hypot(x, points[None, :, 1])
    floor = np.where(distance > opening_radius - opening_margin, floor_z, rim_z)
    if outer_radius is not None and surround_z is not None:
        floor = np.where(distance > outer_radius + opening_margin, surround_z, floor)
    need = np.max(floor - dz, axis=1)
    z = np.maximum(need, end_z)
    z = np.maximum.accumulate(z[::-1])[::-1]  # non-increasing: the need at any later tilt holds earlier too
    return MouthHeights(s, z)


def bottle_outline(bottle: BottleLike) -> BottleOutline:
    """The perceived bottle's outline: its neck (mouth down to the body's top) at the neck's measured radius, then
    the measured body profile down to the base; the widest body radius where nothing was measured."""
    length = bottle.top_z - bottle.bottom_z
    neck_length = min(max(bottle.top_z - bottle.shoulder_z, 0.0), length)
    neck_radius = bottle.neck_radius if bottle.neck_radius is not None else bottle.radius
    body_u = bottle.top_z - np.asarray(bottle.profile_z, dtype=float)
    body = sorted((float(u), float(r)) for u, r in zip(body_u, bottle.profile_radius) if neck_length < u < length)
    if not body:  # no profile: the body as a cylinder of its widest radius
        body = [(neck_length, float(bottle.radius))]
    distance = [0.0, neck_length] + [u for u, _ in body] + [length]
    radius = [neck_radius, neck_radius] + [r for _, r in body] + [body[-1][1]]
    return BottleOutline(np.array(distance), np.array(radius))
