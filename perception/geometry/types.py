"""What target estimation takes and gives: perceived objects, the fitted bottle, the task targets, the errors.

World frame z up, metres, radians.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from scenes.iit_aff import AFFORDANCE_ID, OBJECT_ID

AFF_CONTAIN = AFFORDANCE_ID["contain"]
AFF_GRASP = AFFORDANCE_ID["grasp"]
AFF_WRAP_GRASP = AFFORDANCE_ID["w-grasp"]
CLASS_BOTTLE = OBJECT_ID["bottle"]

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
