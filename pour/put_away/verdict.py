"""Where a put-away ended, judged from the simulator's state: the task layer's verdict, not the controller's.

World frame z up, metres, radians. Success: the tool at rest with its centre of mass inside the container's
inner volume, or, for a tool longer than the container is wide, its centre of mass over the opening and its
working part inside; the container upright and moved at most `container_max_shift`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from control.outcome import FailureReason


@dataclass(frozen=True)
class VerdictParams:
    """The verdict's thresholds (m, m/s, rad), read from the scene YAML's `put_away.verdict` section."""

    container_max_shift: float  # the container may move this far (horizontally) and still count
    container_max_tilt: float  # its axis may lean this far from vertical
    rest_speed: float  # the tool is at rest below this (linear speed of its centre of mass)
    over_rim_height: float  # "over the opening": up to this far above the rim
    wall_tolerance: float  # a point this far outside the inner wall still counts as inside (contact depth)


@dataclass(frozen=True)
class InnerVolume:
    """A container's inside in its own frame: floor and rim heights and the inner radius at each (m)."""

    floor_z: float
    rim_z: float
    floor_radius: float
    rim_radius: float

    def radius_at(self, z: float) -> float:
        return float(np.interp(z, [self.floor_z, self.rim_z], [self.floor_radius, self.rim_radius]))


@dataclass(frozen=True)
class ContainerPose:
    """Where the container stands: origin (3,) and rotation (3, 3) of its frame in the world."""

    origin: np.ndarray
    rotation: np.ndarray

    def local(self, point: np.ndarray) -> np.ndarray:
        return self.rotation.T @ (np.asarray(point, dtype=float) - self.origin)

    @property
    def tilt(self) -> float:
        """Angle (rad) of the container's axis from the world's vertical."""
        return float(np.arccos(np.clip(self.rotation[2, 2], -1.0, 1.0)))


@dataclass(frozen=True)
class ToolState:
    """The tool at the end: centre of mass (3,), centre of its working part (3,), speed of its centre of mass."""

    com: np.ndarray
    working_centre: np.ndarray
    speed: float


@dataclass(frozen=True)
class PutAwayVerdict:
    """The outcome: success, where the tool lies ("inside", "across_rim", "outside"), a failure reason when it
    failed, and the measures behind it."""

    success: bool
    placement: str
    failure_reason: FailureReason | None
    detail: str
    container_shift_m: float
    container_tilt_rad: float


def inside(volume: InnerVolume, pose: ContainerPose, point: np.ndarray, tolerance: float) -> bool:
    """Whether a world point lies in the container's inner volume."""
    x, y, z = pose.local(point)
    if not volume.floor_z - tolerance <= z <= volume.rim_z:
        return False
    return float(np.hypot(x, y)) <= volume.radius_at(z) + tolerance


def over_opening(volume: InnerVolume, pose: ContainerPose, point: np.ndarray, height: float) -> bool:
    """Whether a world point lies above the opening, up to `height` over the rim."""
    x, y, z = pose.local(point)
    return volume.rim_z < z <= volume.rim_z + height and float(np.hypot(x, y)) <= volume.rim_radius


def where(volume: InnerVolume, pose: ContainerPose, point: np.ndarray) -> str:
    """Where a world point lies from the container's opening, in words: how far (cm) beyond the inner wall's
    radius at the rim, or inside it, and how far above or below the rim."""
    x, y, z = pose.local(point)
    radial = float(np.hypot(x, y)) - volume.rim_radius
    side = f"{radial * 100:.1f} cm beyond the rim" if radial > 0 else f"{-radial * 100:.1f} cm inside the rim"
    height = z - volume.rim_z
    return f"{side}, {abs(height) * 100:.1f} cm {'above' if height >= 0 else 'below'} it"


def judge_put_away(tool: ToolState, volume: InnerVolume, start: ContainerPose, end: ContainerPose,
                   params: VerdictParams) -> PutAwayVerdict:
    """The verdict on a finished put-away (the controller's own failures are named before this is asked)."""
    shift = float(np.linalg.norm(end.origin[:2] - start.origin[:2]))
    tilt = end.tilt
    com_in = inside(volume, end, tool.com, params.wall_tolerance)
    across = (not com_in and over_opening(volume, end, tool.com, params.over_rim_height)
              and inside(volume, end, tool.working_centre, params.wall_tolerance))
    placement = "inside" if com_in else "across_rim" if across else "outside"

    def verdict(reason: FailureReason | None, detail: str) -> PutAwayVerdict:
        return PutAwayVerdict(reason is None, placement, reason, detail, shift, tilt)

    if tilt > params.container_max_tilt:
        return verdict(FailureReason.CONTAINER_KNOCKED, f"the container tipped {np.degrees(tilt):.0f} deg")
    if shift > params.container_max_shift:
        return verdict(FailureReason.CONTAINER_KNOCKED, f"the container moved {shift * 100:.1f} cm")
    if placement == "outside":
        return verdict(FailureReason.DROPPED, "the tool came to rest outside the container (its centre of mass "
                                              f"{where(volume, end, tool.com)}; its working part "
                                              f"{where(volume, end, tool.working_centre)})")
    if tool.speed > params.rest_speed:
        return verdict(FailureReason.TIMEOUT, f"the tool still moves at {tool.speed:.2f} m/s")
    return verdict(None, "")
