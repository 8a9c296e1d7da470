import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pour  # noqa: E402

# The test session renders and runs AffordanceNet in one process: load torchvision before anything renders.
pour.prepare_learned_perception()
