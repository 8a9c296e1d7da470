"""What the controller reads about the task, as structural protocols.

`perception.geometry.TaskTargets` satisfies `TargetsLike`; control does not import perception (layering), it only
relies on these attribute names. World frame, metres.
"""

from __future__ import annotations

from typing import Protocol, Sequence

import numpy as np


class BottleLike(Protocol):
    axis_xy: np.ndarray  # (2,)
    bottom_z: float
    top_z: float
    radius: float  # widest body radius
    shoulder_z: float  # top of the body (below it the profile, above it the neck)
    profile_z: np.ndarray  # measured outer radius by height (world z), bottom up; may be empty
    profile_radius: np.ndarray
    neck_radius: float | None  # the neck's outer radius, None when not seen

    @property
    def height(self) -> float: ...


class GraspLike(Protocol):
    position: np.ndarray  # (3,) on the body axis
    approach: np.ndarray  # (3,) horizontal unit vector, robot -> bottle
    closing: np.ndarray  # (3,) horizontal unit vector across the body
    height: float  # above the bottle base
    width: float  # body diameter


class PourLike(Protocol):
    centre: np.ndarray  # (3,) opening centre at rim height
    radius: float
    rim_z: float
    mouth_point: np.ndarray  # (3,)


class ObstacleLike(Protocol):
    centre_xy: np.ndarray
    radius: float  # a cylinder's, or the bound of a box's footprint
    bottom_z: float
    top_z: float
    half_extents_xy: np.ndarray | None  # set: a box of these half extents, turned by yaw about z (rad)
    yaw: float
    of_target: bool  # a part of the container poured into (its body about the opening, or its handle)


def target_handle(obstacles: Sequence[ObstacleLike]) -> list[int]:
    """Indices of the container's parts other than its body: the `of_target` obstacles after the first (the body
    about the opening always comes first, `perception.geometry.container_targets`)."""
    return [i for i, o in enumerate(obstacles) if o.of_target][1:]


class TargetsLike(Protocol):
    bottle: BottleLike
    grasp: GraspLike
    pour: PourLike
    obstacles: Sequence[ObstacleLike]


class Lookout(Protocol):
    """Looks at the scene again for a closed loop (the episode supplies one): fresh targets, or None when the new
    look gives none (the controller then keeps what it had)."""

    def before_grasp(self) -> TargetsLike | None:
        """Everything again, the bottle where it stands now: after a failed grasp, before the next attempt."""
        ...

    def at_pregrasp(self, targets: TargetsLike) -> TargetsLike | None:
        """`targets` with the bottle (and its grasp) where the wrist camera sees it from the approach's first
        pose, the rest kept: before the arm closes in on the bottle."""
        ...

    def before_pour(self, targets: TargetsLike) -> TargetsLike | None:
        """`targets` with the container's opening and its obstacle where they are now (the bottle is in the hand
        and keeps its estimate): after the lift, before the transport."""
        ...
