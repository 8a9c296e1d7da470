"""Session set-up: headless rendering, and torchvision loaded before the first render only when a test needs it.

Loading torchvision into a process that already rendered with Mesa's llvmpipe (EGL) segfaults, so a session that
will use it must load it before any test renders. Test modules that import torch or `pour.learned` at the top
load it while being collected, before anything runs; tests that load it later, inside the test (a recorded
episode logs its detections through `perception.affordancenet`), are marked `needs_torchvision`, and this hook
loads it once for a session that selected any of them. Sessions without either (`pytest tests/test_sim.py`)
skip the ~2 s import. A test that needs torchvision late and lacks the mark fails: with `pour.learned`'s
ImportError naming the fix, or with a segfault where it imports `perception.affordancenet` directly.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

import pour  # noqa: E402


def pytest_collection_finish(session: pytest.Session) -> None:
    if any(item.get_closest_marker("needs_torchvision") for item in session.items):
        pour.prepare_learned_perception()
