"""AffordanceNet (Do, Nguyen, Reid, ICRA 2018) in PyTorch: object detection + per-object affordance masks."""

from .checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from .config import AffordanceNetConfig, get_config, lite_config, paper_config
from .model import AffordanceNet
from .predict import AffordancePredictor, Detection, Prediction, RankedDetections
from .robust_resize import robust_resize

__all__ = [
    "AffordanceNet",
    "AffordanceNetConfig",
    "AffordancePredictor",
    "CheckpointError",
    "Detection",
    "Prediction",
    "RankedDetections",
    "get_config",
    "lite_config",
    "load_checkpoint",
    "paper_config",
    "robust_resize",
    "save_checkpoint",
]
