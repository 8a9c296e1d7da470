"""The perception seam of an episode: one frame in, the perceived objects and what they were seen as out.

Two implementations: `OraclePerception` (the simulator's ground-truth masks) and the learned
`pour.learned.AffordanceNetDetector`. Everything downstream (geometry, control, the record, the recording) reads
only a `PerceptionResult`, so it cannot tell them apart except by the detections' scores and boxes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np

from perception.affordance_map import merge_by_priority
from perception.geometry import PerceivedObject
from pour.oracle import oracle_objects
from scenes.iit_aff import OBJECT_CLASSES
from sim import Frame


@dataclass(frozen=True)
class Detection:
    """One detected object: IIT-AFF class id, score in [0, 1] and box (x0, y0, x1, y1) in image pixels."""

    class_id: int
    score: float
    box_xyxy: tuple[float, float, float, float]

    @property
    def class_name(self) -> str:
        return OBJECT_CLASSES[self.class_id]

    def to_dict(self) -> dict:
        """The JSON form of episode records: class name, score to 3 decimals, box in whole pixels."""
        return {"class_name": self.class_name, "score": round(float(self.score), 3),
                "box": [int(round(v)) for v in self.box_xyxy]}


@dataclass(frozen=True)
class PerceptionResult:
    """What one frame was perceived as.

    objects: one `PerceivedObject` per detected instance (class, instance mask, affordance labels); detections:
    their classes, scores and boxes; affordance_map: (H, W) uint8 affordance ids of the whole image, overlaps
    merged by affordance priority (what the recording shows); precision: the network's compute precision, None
    for ground truth.
    """

    objects: tuple[PerceivedObject, ...]
    detections: tuple[Detection, ...]
    affordance_map: np.ndarray
    precision: str | None = None


class Perception(Protocol):
    """A source of perceived objects. `name` is the episode record's perception mode; `needs_rgb` and
    `needs_labels`: whether the frame must carry its RGB image (the network's input) and its ground-truth labels
    (the oracle's); an episode renders only what its perception and its recording use."""

    name: str
    needs_rgb: bool
    needs_labels: bool

    def perceive(self, frame: Frame, required_classes: Sequence[int] = ()) -> PerceptionResult:
        """The objects of `frame`; `required_classes` (object ids the task needs) may be kept below the usual
        confidence threshold when nothing of that class passes it."""
        ...


def mask_box(mask: np.ndarray) -> tuple[float, float, float, float]:
    """The pixel bounds (x0, y0, x1, y1) of a boolean mask."""
    rows, cols = np.nonzero(mask)
    return float(cols.min()), float(rows.min()), float(cols.max()), float(rows.max())


class OraclePerception:
    """Ground truth: every visible task object's rendered instance mask and part labels (score 1, no RGB)."""

    name = "oracle"
    needs_rgb = False
    needs_labels = True

    def perceive(self, frame: Frame, required_classes: Sequence[int] = ()) -> PerceptionResult:
        if frame.labels is None:
            raise ValueError("oracle perception needs the frame's ground-truth labels; render with labels=True")
        objects = tuple(oracle_objects(frame.labels))
        detections = tuple(Detection(o.class_id, float(o.score), mask_box(o.mask)) for o in objects)
        stack = np.array([o.affordance for o in objects], dtype=np.uint8).reshape(-1, *frame.depth.shape)
        return PerceptionResult(objects, detections, merge_by_priority(stack, frame.depth.shape))
