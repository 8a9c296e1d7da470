"""The simulated kitchen: scene building, stepping, RGB-D + ground-truth rendering, liquid metrics.

Importing `sim` chooses headless EGL rendering when the user has not set `MUJOCO_GL` (MuJoCo reads the variable
when it is first imported, so this must happen before `import mujoco`).
"""

import os
import sys

_GL_CHOSEN_BY_USER = "MUJOCO_GL" in os.environ
_MUJOCO_IMPORTED_FIRST = "mujoco" in sys.modules
os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ["MUJOCO_GL"] == "egl":
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
if _MUJOCO_IMPORTED_FIRST and not _GL_CHOSEN_BY_USER:
    # mujoco was imported before us and picked GLFW, which needs a display; switch its offscreen context to EGL.
    try:
        from mujoco.egl import GLContext as _EGLContext
        from mujoco.rendering.classic import gl_context as _gl_context

        _gl_context.GLContext = _EGLContext
    except ImportError:  # no EGL library: the renderer raises RenderingUnavailable with the fix
        pass

from sim.config import SceneConfigError, TaskConfig  # noqa: E402
from sim.env import (  # noqa: E402
    CameraIntrinsics,
    Frame,
    GroundTruthLabels,
    KitchenSim,
    LiquidMetrics,
    RenderingUnavailable,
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
