"""Orchestration above sim, perception and control: episodes, recording, evaluation, the demo CLI."""

import sys


def prepare_learned_perception() -> None:
    """Load AffordanceNet's libraries (torch, torchvision) now, before this process renders anything.

    Loading torchvision into a process that already holds an EGL context of Mesa's llvmpipe segfaults. Every
    entry point that may render first and run the learned detector later (the demo CLI, evaluation workers, a
    test session) calls this first; oracle-only processes skip it and save ~2 s of imports.
    """
    import pour.learned  # noqa: F401  (imports torchvision through perception.affordancenet)


def learned_perception_loadable() -> bool:
    """False when loading torchvision now would crash this process (it rendered before importing it)."""
    from sim.env import gl_context_created

    return "torchvision" in sys.modules or not gl_context_created()
