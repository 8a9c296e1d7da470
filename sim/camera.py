"""What a camera sees: its pinhole intrinsics and one frame of images with its pose.

Cameras follow MuJoCo's convention: x right, y up, looking along -z (Rerun's RUB); depth is metric distance along
the optical axis. Pixel (u, v) = (column, row), pixel centres at integer coordinates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.labels import GroundTruthLabels


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels for a width x height image (square pixels, principal point at the centre)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @staticmethod
    def from_fovy(fovy_deg: float, width: int, height: int) -> "CameraIntrinsics":
        fy = 0.5 * height / math.tan(math.radians(fovy_deg) / 2)
        return CameraIntrinsics(fy, fy, (width - 1) / 2, (height - 1) / 2, width, height)

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass
class Frame:
    """What one camera saw at one instant; `world_from_camera` is a 4x4 pose in MuJoCo camera axes."""

    camera: str
    time: float
    intrinsics: CameraIntrinsics
    world_from_camera: np.ndarray
    rgb: np.ndarray | None = None  # uint8 HxWx3
    depth: np.ndarray | None = None  # float32 HxW, metres along the optical axis
    labels: GroundTruthLabels | None = None
