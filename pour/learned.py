"""Learned perception: AffordanceNet's detections turned into the `PerceivedObject` list the pipeline reads.

Only the RGB image goes into the network; depth is used afterwards, by the same geometry code as the oracle.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from perception.affordancenet.predict import AffordancePredictor, Prediction
from perception.geometry import PerceivedObject
from perception.shipped import DEFAULT_WEIGHTS
from pour.perception import Detection, PerceptionResult

# Loaded predictors per (file, modification time, device, precision): an evaluation worker loads its weights
# once, not once per episode. The predictor holds no per-image state, so episodes can share it.
_PREDICTORS: dict[tuple[str, int, str, str], AffordancePredictor] = {}


def load_predictor(weights: Path | str, device: str = "cpu", precision: str = "auto") -> AffordancePredictor:
    """The predictor of a checkpoint, loaded once per process (again if the file changes)."""
    path = Path(weights).resolve()
    key = (str(path), path.stat().st_mtime_ns if path.is_file() else -1, str(device), precision)
    if key not in _PREDICTORS:
        # names the file if unusable, the choices if `precision` is unknown
        _PREDICTORS[key] = AffordancePredictor.from_checkpoint(path, device=device, precision=precision)
    return _PREDICTORS[key]


class AffordanceNetDetector:
    """The learned `Perception` (`perceive`), also a callable `Frame -> list[PerceivedObject]`; keeps the last
    `Prediction`.

    `required_classes`: object ids the task needs (the bottle and the named container) when it is called; their
    best detection is kept even below the paper's 0.9 score threshold when nothing of that class passes it.
    `perceive` takes them per call instead.
    """

    name = "affordancenet"
    needs_rgb = True
    needs_labels = False

    def __init__(self, weights: Path | str = DEFAULT_WEIGHTS, device: str = "cpu",
                 required_classes: tuple[int, ...] = (), precision: str = "auto"):
        self.weights = Path(weights)
        self.predictor = load_predictor(self.weights, device=device, precision=precision)
        self.required_classes = tuple(required_classes)
        self.last_prediction: Prediction | None = None

    def __call__(self, frame) -> list[PerceivedObject]:
        return list(self.perceive(frame, self.required_classes).objects)

    def perceive(self, frame, required_classes: Sequence[int] = ()) -> PerceptionResult:
        if frame.rgb is None:
            raise ValueError("AffordanceNetDetector needs the frame's RGB image; render with rgb=True")
        prediction = self.predictor(frame.rgb, ensure_classes=tuple(required_classes))
        self.last_prediction = prediction
        objects = []
        for det in prediction.detections:
            mask = det.affordance_mask > 0
            objects.append(PerceivedObject(det.object_class, mask, det.affordance_mask.astype(np.uint8),
                                           float(det.score), f"{det.class_name}_{len(objects)}"))
        detections = tuple(Detection(int(d.object_class), float(d.score), tuple(float(v) for v in d.box_xyxy))
                           for d in prediction.detections)
        return PerceptionResult(tuple(objects), detections, prediction.affordance_map, self.predictor.precision)
