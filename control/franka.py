"""Names and limits of the Franka Emika Panda as modelled in gymnasium-robotics' Franka Kitchen."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FrankaSpec:
    """Joint, actuator, body and site names of the kitchen Franka, and its joint velocity limits, as the scene
    YAML's `robot:` section gives them (`pour.episode.franka_spec`).

    The tool frame is the `end_effector` site on link7: z is the approach axis (out of the palm), y the finger
    closing axis, x completes the frame. Velocity limits are Franka's datasheet values.
    """

    arm_joints: tuple[str, ...]
    finger_joints: tuple[str, ...]
    arm_actuators: tuple[str, ...]
    tool_site: str
    hand_body: str
    finger_bodies: tuple[str, ...]
    link_prefix: str  # every arm body's name starts with it
    base_body: str
    velocity_limits: tuple[float, ...]  # rad/s
    finger_open_width: float  # m between the fingers when open
    pad_centre_depth: float  # m along the tool z axis: the middle of the finger pads
