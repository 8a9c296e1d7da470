"""Learned perception: AffordanceNet's detections turned into the `PerceivedObject` list the pipeline reads.

Only the RGB image goes into the network; depth is used afterwards, by the same geometry code as the oracle.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from perception.affordancenet.predict import AffordancePredictor, Prediction
from perception.geometry import PerceivedObject

DEFAULT_WEIGHTS = Path(__file__).resolve().parent.parent / "perception" / "weights" / "affordancenet_lite.pt"


class AffordanceNetDetector:
    """Callable `Frame -> list[PerceivedObject]`; keeps the last `Prediction` for logging."""

    def __init__(self, weights: Path | str = DEFAULT_WEIGHTS, device: str = "cpu"):
        self.weights = Path(weights)
        self.predictor = AffordancePredictor.from_checkpoint(self.weights, device=device)
        self.last_prediction: Prediction | None = None

    def __call__(self, frame) -> list[PerceivedObject]:
        if frame.rgb is None:
            raise ValueError("AffordanceNetDetector needs the frame's RGB image; render with rgb=True")
        prediction = self.predictor(frame.rgb)
        self.last_prediction = prediction
        objects = []
        for det in prediction.detections:
            mask = det.affordance_mask > 0
            objects.append(PerceivedObject(det.object_class, mask, det.affordance_mask.astype(np.uint8),
                                           float(det.score), f"{det.class_name}_{len(objects)}"))
        return objects
