"""Names and limits of the Franka Emika Panda as modelled in gymnasium-robotics' Franka Kitchen."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FrankaSpec:
    """Joint, actuator, body and site names of the kitchen Franka, and its joint velocity limits (rad/s).

    The tool frame is the `end_effector` site on link7: z is the approach axis (out of the palm), y the finger
    closing axis, x completes the frame. Velocity limits are Franka's datasheet values.
    """

    arm_joints: tuple[str, ...] = tuple(f"robot:panda0_joint{i}" for i in range(1, 8))
    finger_joints: tuple[str, ...] = ("robot:panda0_finger_joint1", "robot:panda0_finger_joint2")
    arm_actuators: tuple[str, ...] = tuple(f"panda0_joint{i}" for i in range(1, 8))
    tool_site: str = "end_effector"
    hand_body: str = "panda0_link7"
    finger_bodies: tuple[str, ...] = ("panda0_leftfinger", "panda0_rightfinger")
    link_prefix: str = "panda0_"
    base_body: str = "panda0_link0"
    velocity_limits: tuple[float, ...] = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
    finger_open_width: float = 0.08  # m between the fingers when open
    # Finger pads (capsules) span about -0.01 .. +0.043 m along the tool z axis; their middle:
    pad_centre_depth: float = 0.025
