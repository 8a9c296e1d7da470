"""Smooth, time-parameterised tool motions in SE(3).

Every motion exposes `duration` (s) and `pose(t)` (world pose of the tool site at time t, clamped to [0,
duration]). Durations follow from speed bounds: a minimum-jerk profile peaks at 1.875 x its mean speed, so a
motion of length L under a peak speed v lasts at least 1.875 L / v.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mink
import numpy as np

from control.pour_path import MouthHeights

MIN_JERK_PEAK = 1.875  # peak / mean speed of the quintic minimum-jerk profile


def min_jerk(s: float) -> float:
    """Minimum-jerk time scaling on [0, 1]: 10 s^3 - 15 s^4 + 6 s^5 (zero velocity and acceleration at ends)."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def trapezoid(s: float, ramp: float = 0.2) -> float:
    """Trapezoidal-velocity time scaling on [0, 1] with smooth (cubic) ramps over `ramp` of the time at each end.

    Its peak speed is 1 / (1 - ramp) times the mean, lower than minimum-jerk's 1.875: used for the slow wrist
    rotations of the pour, where the wrist actuators' torque limit bounds the speed.
    """
    s = min(max(s, 0.0), 1.0)
    v = 1.0 / (1.0 - ramp)  # plateau speed
    if s < ramp:
        x = s / ramp
        return v * ramp * (x**3 - 0.5 * x**4)
    if s > 1.0 - ramp:
        return 1.0 - trapezoid(1.0 - s, ramp)
    return v * ramp * 0.5 + v * (s - ramp)


def rotation_about(axis: np.ndarray, angle: float) -> mink.SO3:
    """Rotation by `angle` (rad) about the unit `axis` (world frame)."""
    axis = np.asarray(axis, dtype=float)
    return mink.SO3.exp(axis / np.linalg.norm(axis) * angle)


def min_jerk_duration(distance: float, angle: float, max_speed: float, max_angular_speed: float,
                      min_duration: float) -> float:
    """Shortest minimum-jerk duration (s) whose peak speeds stay within the bounds (m/s, rad/s)."""
    return max(MIN_JERK_PEAK * distance / max_speed, MIN_JERK_PEAK * angle / max_angular_speed, min_duration)


@dataclass
class LinearMotion:
    """Straight line in position and geodesic in rotation, minimum-jerk in time."""

    start: mink.SE3
    goal: mink.SE3
    duration: float

    @staticmethod
    def between(start: mink.SE3, goal: mink.SE3, max_speed: float, max_angular_speed: float,
                min_duration: float) -> "LinearMotion":
        dist = float(np.linalg.norm(goal.translation() - start.translation()))
        ang = float(np.linalg.norm((start.rotation().inverse() @ goal.rotation()).log()))
        return LinearMotion(start, goal, min_jerk_duration(dist, ang, max_speed, max_angular_speed, min_duration))

    def pose(self, t: float) -> mink.SE3:
        s = min_jerk(t / self.duration if self.duration > 0 else 1.0)
        p = (1 - s) * self.start.translation() + s * self.goal.translation()
        r = self.start.rotation() @ mink.SO3.exp(s * (self.start.rotation().inverse() @ self.goal.rotation()).log())
        return mink.SE3.from_rotation_and_translation(r, p)


@dataclass
class PourMotion:
    """Tilt a held bottle about a horizontal world axis through its mouth while the mouth moves down over the
    opening.

    start_tool: tool pose with the bottle upright; mouth_in_tool: the bottle mouth in the tool frame (m);
    axis: horizontal unit tilt axis (world); angle: final tilt (rad, signed about `axis`); mouth_start /
    mouth_end: world mouth positions at tilt 0 and at the final tilt, between which the mouth moves linearly in
    the horizontal plane; mouth_heights: its height along the way (default: linear from start to end).
    Trapezoidal in time.
    """

    start_tool: mink.SE3
    mouth_in_tool: np.ndarray
    axis: np.ndarray
    angle: float
    mouth_start: np.ndarray
    mouth_end: np.ndarray
    duration: float
    reverse: bool = False
    mouth_heights: MouthHeights | None = None

    def mouth_at(self, s: float) -> np.ndarray:
        """World mouth position at path parameter s in [0, 1]."""
        mouth = (1 - s) * np.asarray(self.mouth_start, dtype=float) + s * np.asarray(self.mouth_end, dtype=float)
        if self.mouth_heights is not None:
            mouth[2] = self.mouth_heights.at(s)
        return mouth

    def pose_at(self, s: float) -> mink.SE3:
        """Tool pose at path parameter s in [0, 1] (0 upright, 1 fully tilted)."""
        rot = rotation_about(self.axis, s * self.angle) @ self.start_tool.rotation()
        return mink.SE3.from_rotation_and_translation(rot, self.mouth_at(s) - rot.apply(self.mouth_in_tool))

    def pose(self, t: float) -> mink.SE3:
        s = trapezoid(t / self.duration if self.duration > 0 else 1.0)
        return self.pose_at(1.0 - s if self.reverse else s)

    def reversed(self, duration: float | None = None) -> "PourMotion":
        return replace(self, duration=self.duration if duration is None else duration, reverse=not self.reverse)


@dataclass
class HoldMotion:
    """Stay at one pose for `duration` s."""

    at: mink.SE3
    duration: float

    def pose(self, t: float) -> mink.SE3:
        return self.at


def horizontal(v: np.ndarray) -> np.ndarray:
    """Unit horizontal part of a vector."""
    h = np.array([v[0], v[1], 0.0])
    n = float(np.linalg.norm(h))
    if n < 1e-9:
        raise ValueError("vector has no horizontal component")
    return h / n


def yaw_rotation(angle: float) -> mink.SO3:
    """Rotation about world z by `angle` rad."""
    return mink.SO3.from_z_radians(angle)


def signed_yaw(a: np.ndarray, b: np.ndarray) -> float:
    """Signed angle (rad) about world z from horizontal direction a to horizontal direction b."""
    return math.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])
