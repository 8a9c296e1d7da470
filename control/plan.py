"""The plan of one pick-and-pour: the key tool poses, the pour motion and the bottle in the hand.

Every pose is `world_from_tool`: the pose of the Franka's tool site (between the finger pads) in the world frame;
points named `*_in_tool` are in that tool frame at the grasp. Metres, radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import numpy as np

from control.motion import PourMotion
from control.outcome import PourPlacement
from control.planning.free_space import TimedPath


@dataclass(frozen=True)
class PourPlan:
    """Key poses in the order they are visited, the tilt, and the configuration the approach starts from."""

    pregrasp_high: mink.SE3  # world_from_tool above the approach line
    pregrasp: mink.SE3  # behind and above the grasp, on the approach line
    grasp: mink.SE3  # fingers around the bottle at the grasp height
    lift: mink.SE3  # the bottle lifted straight up to the carry height
    over: mink.SE3  # at the carry height above the pour start, turned to the container
    pour_start: mink.SE3  # upright, mouth above the opening: where the tilt begins
    pour: PourMotion  # the tilt (its reverse is the untilt)
    place: mink.SE3  # the bottle back where it stood, a few mm above the counter
    retreat: mink.SE3  # the open hand backed off and up
    approach_q: np.ndarray  # (7,) joint configuration at pregrasp_high: the approach's target and posture
    grasp_q: np.ndarray  # (7,) joint configuration at the grasp (the hand's shape around the bottle)
    mouth_in_tool: np.ndarray  # (3,) bottle mouth centre in the tool frame
    base_in_tool: np.ndarray  # (3,) bottle base centre in the tool frame
    approach_pitch: float = 0.0  # rad below horizontal, of the candidate this plan was made for
    approach_yaw: float = 0.0  # rad from the radial base -> bottle direction
    grasp_height: float = 0.0  # m above the bottle's base, of the fingers' centre
    grasp_width: float = 0.0  # m, the body's measured diameter at that height (what the fingers close on)
    pour_placement: PourPlacement = PourPlacement(0.0, 0.0, 0.0)  # the side and the tilt `pour` runs
    may_touch_target_handle: bool = False  # planned without the container's handle: no plan avoiding it was found
    lift_q: np.ndarray | None = None  # (7,) joint configuration at `lift` (the planned return's goal)
    approach_path: TimedPath | None = None  # the planned, timed joint path to approach_q (planning on)
    pregrasp_q: np.ndarray | None = None  # (7,) joint configuration at `pregrasp` (the planned descent's goal)
