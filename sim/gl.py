"""The offscreen OpenGL backend: which one MuJoCo uses, and the process-wide rules around its first context.

Three decisions live here and nowhere else:

- **Headless by default.** When the user has not set ``MUJOCO_GL``, rendering uses EGL (Mesa's llvmpipe on a
  machine without a GPU). MuJoCo reads the variable when it is first imported, so :func:`choose_backend` runs
  before ``import mujoco`` (``sim/__init__.py`` calls it first).
- **LLVM users load in a fixed order.** Triton, which comes with PyTorch and which torchvision imports, bundles its
  own LLVM; loading it into a process in which llvmpipe has already set up its LLVM segfaults. Loading triton's
  library before the first GL context makes the two coexist, so a process may render first and run
  AffordanceNet later (:func:`creating_context`).
- **A backend that failed once is not tried again.** Some backends abort the whole process natively on a second
  attempt (GLX without a display: ``__cxa_guard_acquire detected recursive initialization``), so the first
  failure is remembered and raised again as :class:`RenderingUnavailable` (:func:`creating_context`).
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
import warnings
from contextlib import contextmanager
from typing import Iterator

FIX = ("on a machine without a GPU install Mesa's EGL (apt-get install libegl1 libgl1-mesa-dri) and unset MUJOCO_GL, "
       "or set MUJOCO_GL to a backend this machine has (egl, glfw with a display, osmesa with libosmesa6)")


class RenderingUnavailable(RuntimeError):
    """No OpenGL context can be created for offscreen rendering; the message names the backend and the fix."""


_state = {"context_created": False, "failure": None}


def choose_backend() -> str:
    """Set ``MUJOCO_GL`` (EGL unless the user chose) before MuJoCo is imported; returns the backend's name."""
    chosen_by_user = "MUJOCO_GL" in os.environ
    mujoco_imported_first = "mujoco" in sys.modules
    os.environ.setdefault("MUJOCO_GL", "egl")
    if os.environ["MUJOCO_GL"] == "egl":
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    if mujoco_imported_first and not chosen_by_user:
        # mujoco was imported before us and picked GLFW, which needs a display: give its offscreen context EGL.
        try:
            from mujoco.egl import GLContext as EGLContext
            from mujoco.rendering.classic import gl_context

            gl_context.GLContext = EGLContext
        except ImportError:  # no EGL library: the first render raises RenderingUnavailable with the fix
            pass
    return os.environ["MUJOCO_GL"]


def import_mujoco():
    """``import mujoco``, turning a backend that cannot even load (e.g. ``MUJOCO_GL=osmesa`` without OSMesa,
    which fails inside PyOpenGL) into one :class:`RenderingUnavailable` naming it."""
    try:
        import mujoco
    except Exception as err:  # PyOpenGL raises AttributeError, ImportError or OSError depending on what is missing
        raise RenderingUnavailable(f"MuJoCo cannot load its OpenGL backend MUJOCO_GL={os.environ.get('MUJOCO_GL')} "
                                   f"({type(err).__name__}: {err}); {FIX}") from None
    return mujoco


def _before_first_context() -> None:
    if _state["failure"] is not None:
        raise RenderingUnavailable(_state["failure"])
    if _state["context_created"]:
        return
    _state["context_created"] = True
    if "triton" not in sys.modules and importlib.util.find_spec("triton") is not None:
        try:
            importlib.import_module("triton._C.libtriton")
        except ImportError:  # a triton that cannot load is one torch will not use either
            pass


@contextmanager
def creating_context() -> Iterator[None]:
    """Wrap the creation of an offscreen GL context (``mujoco.Renderer``): raises the remembered failure at
    once, loads LLVM users in the safe order first, and turns a failure into one :class:`RenderingUnavailable`
    that also names what the backend warned about (GLFW says why it could not start, e.g. no DISPLAY)."""
    _before_first_context()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        except Exception as err:  # the GL backends raise several types
            said = "; ".join(dict.fromkeys(str(w.message) for w in caught))
            _state["failure"] = (f"offscreen rendering with MUJOCO_GL={os.environ.get('MUJOCO_GL')} failed "
                                 f"({type(err).__name__}: {str(err).strip()[:200]}"
                                 + (f"; the backend said: {said[:200]}" if said else "") + f"); {FIX}")
            raise RenderingUnavailable(_state["failure"]) from err


def check_rendering() -> None:
    """Render one 8x8 frame of a one-sphere model: raises :class:`RenderingUnavailable` (naming the backend and
    the fix) where offscreen rendering does not work, in a fraction of a second instead of at the first episode."""
    mujoco = import_mujoco()
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>")
    with creating_context():
        renderer = mujoco.Renderer(model, height=8, width=8)
        renderer.update_scene(mujoco.MjData(model))
        renderer.render()
        renderer.close()
