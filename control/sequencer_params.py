"""The pick-and-pour's tuning, grouped by the stage of the task it tunes: distances (m), speeds (m/s), times (s)
and angles (rad, written in degrees in the YAML where marked `Degrees`: the reader converts them once). Its one
owner is the scene YAML's `sequencer:` section, one sub-section per group (each value explained there), read by
`control.config.ControlParams`; every number is >= 0 unless marked `Signed`. The two grasp margins it shares
with target estimation are read where they are written once: `geometry.grasp_top_margin` and
`robot.finger_pad_half_height`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from strict_config import Between, Degrees, Positive, Signed

# written in degrees, held in rad
Angles = Annotated[tuple[float, ...], Degrees, Signed, Between(-180.0, 180.0)]
Pitches = Annotated[tuple[float, ...], Degrees, Signed, Between(-90.0, 90.0)]


@dataclass(frozen=True)
class ApproachParams:
    """From the ready posture to the pregrasp: the candidate approaches and the approach line."""

    # rad; the posture target and IK seed before the approach (rotated about joint 1)
    ready_q: Annotated[tuple[float, ...], Signed]
    pregrasp_distance: float  # behind the grasp along the approach
    pregrasp_lift: float  # above the grasp height
    pregrasp_high_lift: float  # the first approach pose, above the pregrasp
    speed: float  # pregrasp_high -> pregrasp
    pitches: Pitches  # tool axis below horizontal, tried in order
    yaws: Angles  # offsets from the radial base -> bottle direction, tried for each pitch


@dataclass(frozen=True)
class GraspParams:
    """Closing in, the grasp heights tried, and the attempts at picking up (closed loop)."""

    speed: float  # pregrasp -> grasp
    settle: float  # at the grasp before the fingers close
    raises: tuple[float, ...]  # above perception's grasp height, tried once none lower is feasible
    top_margin: float  # of the fingers' centre below the top of the body (geometry.grasp_top_margin)
    raise_max_narrowing: float  # of the body's radius over the pads' height, for a raised grasp
    pad_half_height: float  # of the finger pads (robot.finger_pad_half_height)
    attempts: Annotated[int, Positive]  # tries at picking the bottle up
    verify_lift: float  # the check that the bottle follows the hand; 0: no check


@dataclass(frozen=True)
class CarryParams:
    """The lift and the carry to the pour start."""

    lift_clearance: float  # of the bottle's bottom above the tallest obstacle while carrying
    lift_speed: float
    pour_start_clearance: float  # between the bottle's bottom and the rim when the tilt begins
    pour_start_speed: float
    pour_start_settle: float


@dataclass(frozen=True)
class PourParams:
    """The tilt about the mouth and its return upright (`control.pour_planning`)."""

    angle: Annotated[float, Degrees, Between(90.0, 180.0)]  # the full tilt (the mouth points down past 90)
    tilt_clearance: float  # of the tilting bottle and hand above the rim and the objects near the container
    rim_margin: float  # within it of the opening's edge (horizontally) counts as beyond it
    radius_margin: float  # padding of the bottle's measured radii
    raise_steps: tuple[float, ...]  # raises of the pour point tried when the full tilt is not reachable
    yaws: Angles  # the hand's yaw at the pour start from the radial direction, tried in order
    tilt_time: float
    tilt_settle: float  # at full tilt before the hold
    untilt_time: float
    untilt_settle: float


@dataclass(frozen=True)
class HoldParams:
    """At full tilt until the flow stops."""

    flow_quiet_time: float  # without any particle leaving the bottle ends the hold
    max_time: float
    min_time: float


@dataclass(frozen=True)
class PlaceParams:
    """The bottle back on the counter, the release and the retreat."""

    height: float  # of the bottle's base above the counter when released
    speed: float
    settle: float
    release_lift: float  # the open hand straight up off the released bottle
    release_speed: float
    retreat_distance: float  # back (horizontally), then
    retreat_lift: float  # up


@dataclass(frozen=True)
class LookParams:
    """The closed loop's new looks: when what they see is planned for again."""

    grasp_replan_distance: float  # the wrist camera's bottle this far from the plan's: plan again
    pour_replan_distance: float  # the container's opening moved this far: plan the pour again
    pour_gate: float  # an opening seen farther than this from where it was is another object
    pour_size_gate: float  # so is one whose radius or rim height changed by more than this


@dataclass(frozen=True)
class SequencerParams:
    """The pick-and-pour's whole tuning, one group per stage."""

    approach: ApproachParams
    grasp: GraspParams
    carry: CarryParams
    pour: PourParams
    hold: HoldParams
    place: PlaceParams
    looks: LookParams
    episode_time_limit: float  # of simulated time
