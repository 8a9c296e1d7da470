"""The put-away's data: its phases, motion parameters, targets, plan and result (`control.put_away` runs it).

World frame z up, metres, seconds, radians; tool frame as everywhere in `control` (z the approach, y the closing).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Annotated

import mink
import numpy as np

from control.outcome import FailureReason
from control.planning import PlannedMotion, TimedPath
from strict_config import Signed

TOOL_OBSTACLE = 0  # the tool is the first of the IK model's obstacles: avoided until the hand is above it

class PutAwayPhase(str, enum.Enum):
    """A phase of the put-away, in the order a run visits them (its value is what records and logs carry)."""

    APPROACH = "approach"
    GRASP = "grasp"  # the fingers close, then straight up off the counter
    LIFT = "lift"
    TRANSPORT = "transport"
    PLACE = "place"  # down to just above the rim
    RELEASE = "release"
    RETREAT = "retreat"

    def __str__(self) -> str:
        return self.value

    @property
    def forms_contacts(self) -> bool:
        """Whether finger contacts form or break in it (the physics then keeps the model's fine timestep)."""
        return self in (PutAwayPhase.GRASP, PutAwayPhase.RELEASE)


PUT_AWAY_PHASES = tuple(PutAwayPhase)


@dataclass(frozen=True)
class PutAwayMotionParams:
    """The put-away's motions (m, m/s, s), read from the scene YAML's `put_away.motion` section."""

    approach_height: float  # of the open fingers' tips above the handle's top before the descent
    approach_high: float  # the joint moves end this far above the grasp; the IK takes the hand down from there
    joint_path_samples: int  # configurations checked for clearance along each joint move before it runs
    via_heights: tuple[float, ...]  # a blocked joint move is tried through the hand this high above the grasp
    tip_pad_depth: float  # the fingers' lowest pad (a capsule across each finger) below the tool site, along z
    tip_pad_radius: float  # that capsule's radius
    tip_pad_above_middle: Annotated[float, Signed]  # the lowest pad's centre this far above the handle's mid-height
    fingertip_clearance: float  # the fingertips never go nearer the counter than this
    grasp_min_distance: float  # the IK's margin to every obstacle (the counter) on the last leg down and back up
    finger_gap_offset: float  # the finger gap reads this much more than a thin handle's width when closed on it
    min_held_gap: float  # while carrying, a finger gap below this is a hand that closed on nothing
    slip_debounce: float  # s: a finger off the tool this long is a slip (a light handle's contacts flicker)
    descend_speed: float  # the last approach leg and the place
    grasp_settle: float  # at the grasp before the fingers close
    lift_clearance: float  # of the held tool's lowest point above the tallest obstacle and the rim
    sweep_margin: float  # an obstacle this near the carried tool's axis anywhere along the transport is passed over
    sweep_samples: int  # poses of the transport checked against the obstacles
    carry_speed: float
    carry_angular_speed: float  # rad/s: the held tool turning to its release heading (its far end swings fast)
    far_end_inset: float  # the tool's far end this far inside the container's far wall at the release
    grasp_inset: float  # the grasp this far inside the near rim at the release, where far_end_inset allows
    release_clearance: float  # of the tool's lowest point above the rim at the release
    release_pitch: float  # rad: the most the held tool's far end dips below the horizontal at the release
    floor_clearance: float  # the dipped far end stays this far above the counter's height
    release_settle: float  # the open hand holds still while the tool falls in
    retreat_lift: float  # the open hand straight up after the release
    # the tool's heading at the release from the base -> container direction (rad)
    place_yaws: Annotated[tuple[float, ...], Signed]
    keep_clear_margin: float  # the released tool lies at least this far from the container's handle
    ready_q: Annotated[tuple[float, ...], Signed]  # the IK's seed for the first pose, turned about joint 1 to the tool
    # the joint move from the start passes here (turned the same way): clear of the hood; the pour's ready posture
    via_q: Annotated[tuple[float, ...], Signed]


@dataclass(frozen=True)
class PutAwayTargets:
    """What the controller needs, from perception only. World frame, m.

    grasp_centre: (3,) on the handle's axis at its top; axis: (2,) along the handle towards the working part;
    closing: (2,) across it; width: the handle's width at the grasp; tool_bottom_z: the counter under the tool;
    reach / tail: from the grasp centre to the tool's far end / back to the handle's end, along the axis;
    working_along: from the grasp centre to the working part's centroid, along the axis;
    opening_centre: (3,) the container's opening at rim height; opening_radius: its inner radius;
    passing: every perceived obstacle but the tool, (x, y, radius, top_z): the carried tool is lifted over those
    near its path; the container's parts first (its body, then the `keep_clear` ones); keep_clear: footprints (the
    container's handle) the released tool must not lie across, or it rests on them instead of falling in.
    """

    grasp_centre: np.ndarray
    axis: np.ndarray
    closing: np.ndarray
    width: float
    tool_bottom_z: float
    reach: float
    tail: float
    opening_centre: np.ndarray
    opening_radius: float
    passing: tuple[tuple[float, float, float, float], ...]
    working_along: float = 0.0  # from the grasp centre along the axis to the working part's centroid
    dips: bool = False  # a compact heavy head (a hammer's): its far end dips into the container at the release
    keep_clear: tuple[tuple[float, float, float], ...] = ()  # (x, y, radius): the container's handle, not under the tool


@dataclass
class PutAwayPlan:
    """The poses (tool site, world) of one put-away, and the arm's configuration at the first."""

    above_high: mink.SE3
    above_grasp: mink.SE3
    grasp: mink.SE3
    lifted: mink.SE3
    over_container: mink.SE3
    release: mink.SE3
    retreat: mink.SE3
    approach_q: np.ndarray
    closing_sign: float
    route: list[np.ndarray] = field(default_factory=list)  # the joint moves' goals from the start to approach_q
    # where every straight route is blocked and a free-space planner is given: the planned, timed joint path from
    # the start to approach_q, run instead of the route (then empty)
    planned_route: TimedPath | None = None


@dataclass
class PutAwayResult:
    """How the controller's run ended (`ok`: the tool was released over the container) and what it did."""

    ok: bool
    reason: FailureReason | None = None
    detail: str = ""
    phase: str = ""
    phase_times: dict[str, float] = field(default_factory=dict)
    tracking: dict[str, float] = field(default_factory=dict)
    closing_sign: float = 1.0
    planned_motions: tuple[PlannedMotion, ...] = ()  # the free-space motions that ran planned, in order


def top_down_rotation(closing_xy: np.ndarray, pitch: float = 0.0) -> mink.SO3:
    """Tool orientation pointing straight down, the fingers closing along the horizontal `closing_xy`."""
    y = np.array([closing_xy[0], closing_xy[1], 0.0])
    y /= np.linalg.norm(y)
    z = np.array([0.0, 0.0, -1.0])
    return mink.SO3.from_matrix(np.column_stack([np.cross(y, z), y, z]))


def segment_distance(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from `point` to the segment a-b (any dimension, m)."""
    ab = np.asarray(b, dtype=float) - a
    u = float(np.clip(np.dot(np.asarray(point) - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(a + u * ab - point))


def quat_z_to(direction: np.ndarray) -> np.ndarray:
    """wxyz quaternion turning +z onto `direction` (MuJoCo's cylinder axis)."""
    d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, d)
    c = float(np.dot(z, d))
    if np.linalg.norm(v) < 1e-9:
        return np.array([1.0, 0.0, 0.0, 0.0]) if c > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    q = np.array([1.0 + c, *v])
    return q / np.linalg.norm(q)
