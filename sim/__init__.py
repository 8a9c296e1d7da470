"""The simulated kitchen: scene building, stepping, RGB-D + ground-truth rendering, liquid metrics.

Importing `sim` chooses headless EGL rendering when the user has not set `MUJOCO_GL` (MuJoCo reads the variable
when it is first imported, so this must happen before `import mujoco`).
"""

from sim.gl import RenderingUnavailable, choose_backend, import_mujoco

choose_backend()
import_mujoco()  # a backend that cannot load fails here with one line naming it

from sim.config import SceneConfigError, TaskConfig  # noqa: E402
from sim.env import (  # noqa: E402
    CameraIntrinsics,
    Frame,
    GroundTruthLabels,
    KitchenSim,
    LiquidMetrics,
)

__all__ = [
    "CameraIntrinsics",
    "Frame",
    "GroundTruthLabels",
    "KitchenSim",
    "LiquidMetrics",
    "RenderingUnavailable",
    "SceneConfigError",
    "TaskConfig",
]
