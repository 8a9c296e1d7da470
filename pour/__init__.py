"""Orchestration above sim, perception and control: episodes, recording, evaluation, the demo CLI."""

# Loading torchvision into a process that already holds an EGL context of Mesa's llvmpipe segfaults; every entry
# point here may render first and load AffordanceNet later, so load torchvision before any rendering can happen.
import torchvision  # noqa: F401  (import order matters, see above)
