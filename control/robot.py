"""The small robot interface the controller drives (the simulator satisfies it; a real robot driver could)."""

from __future__ import annotations

from typing import Protocol

import mujoco
import numpy as np


class LiquidReading(Protocol):
    """Where the liquid is (fractions of all particles)."""

    poured_fraction: float
    spilled_fraction: float
    in_bottle_fraction: float


class RobotInterface(Protocol):
    """Position-controlled arm + gripper stepping a MuJoCo model.

    `model` / `data` expose the physical state (joint positions, contacts, bias forces); the controller reads them
    but writes only through `set_control`.
    """

    model: mujoco.MjModel
    data: mujoco.MjData

    def set_control(self, arm_targets: np.ndarray, gripper_width: float) -> None:
        """Joint position targets for the 7 arm actuators (rad) and the finger gap target (m)."""

    def step(self, n_steps: int = 1) -> None:
        """Advance physics by n_steps timesteps."""

    def arm_qpos(self) -> np.ndarray:
        """Measured arm joint angles (7,) in rad."""

    def gripper_width(self) -> float:
        """Measured finger gap (m)."""

    def instability(self) -> str | None:
        """Why the simulation is unstable, or None."""

    def liquid_metrics(self) -> LiquidReading:
        """Current liquid fractions (poured into the target, spilled, still in the bottle)."""
