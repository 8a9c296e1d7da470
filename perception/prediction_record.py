"""The JSON record of one prediction on one image file (what ``perception.predict`` writes as ``IMG.json``)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from perception.image_files import LoadedImage, resize_note
from perception.image_size import network_input_size
from scenes.iit_aff import AFFORDANCES

if TYPE_CHECKING:  # torch stays unimported until a prediction is made
    from perception.affordancenet.predict import AffordancePredictor, Prediction

RECORD_FORMAT = "affordancenet-prediction-v1"


@dataclass(frozen=True)
class ObjectRecord:
    """One detected object as written to JSON; box in input-image pixels, affordance areas in pixels."""

    class_name: str
    class_id: int  # IIT-AFF object id 1..10
    score: float  # classifier probability of ``class_name``, 0..1
    box_xyxy: tuple[float, float, float, float]  # x1, y1, x2, y2 pixels
    affordance_pixels: dict[str, int]  # affordance name -> pixels of this object's mask, present ones only


@dataclass(frozen=True)
class ImageRecord:
    """What ``perception.predict`` writes per image (``IMG.json``); ``from_dict(to_dict())`` is the identity."""

    image: str  # the path as given
    width: int  # input image, pixels
    height: int
    source_format: str  # see LoadedImage
    network_width: int  # the image the network computed on, pixels
    network_height: int
    network_scale: float  # network size / input size
    weights: str
    weights_sha256: str
    precision: str  # "bf16" or "fp32", as resolved
    score_threshold: float  # detections at or above it are kept, else the best one (the paper's rule)
    seconds: float  # wall time of the predictor call (network and full-resolution masks), s
    objects: tuple[ObjectRecord, ...]  # score-descending
    affordance_map_pixels: dict[str, int]  # image-level map (objects merged by affordance priority)
    notes: tuple[str, ...]  # conversions while reading, the network's resize
    overlay: str | None = None  # file name of the overlay picture beside the JSON
    format: str = RECORD_FORMAT

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (tuples become lists, as ``json.load`` gives them back)."""
        return _tuples_to_lists(asdict(self))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ImageRecord":
        """Inverse of :meth:`to_dict`, e.g. of ``json.load`` of a written file."""
        if d.get("format") != RECORD_FORMAT:
            raise ValueError(f"not a {RECORD_FORMAT} record (format {d.get('format')!r})")
        objects = tuple(ObjectRecord(**{**o, "box_xyxy": tuple(o["box_xyxy"])}) for o in d["objects"])
        return cls(**{**d, "objects": objects, "notes": tuple(d["notes"])})


def _tuples_to_lists(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _tuples_to_lists(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_tuples_to_lists(v) for v in value]
    return value


def affordance_pixels(label_map: np.ndarray) -> dict[str, int]:
    """Affordance name -> pixel count of each affordance present in an (H, W) id map (background left out)."""
    ids, counts = np.unique(label_map, return_counts=True)
    return {AFFORDANCES[int(a)]: int(n) for a, n in zip(ids, counts) if a > 0}


def image_record(image: LoadedImage, prediction: "Prediction", predictor: "AffordancePredictor", seconds: float,
                 weights: Path, weights_sha256: str) -> ImageRecord:
    """The JSON record of one prediction (``seconds``: the predictor call's wall time)."""
    height, width = image.rgb.shape[:2]
    cfg = predictor.cfg
    net_h, net_w, scale = network_input_size(height, width, cfg.min_size, cfg.max_size)
    resized = resize_note(height, width, cfg.min_size, cfg.max_size)
    objects = tuple(
        ObjectRecord(class_name=d.class_name, class_id=d.object_class, score=d.score,
                     box_xyxy=tuple(float(v) for v in d.box_xyxy),
                     affordance_pixels=affordance_pixels(d.affordance_mask))
        for d in prediction.detections
    )
    return ImageRecord(
        image=str(image.path), width=width, height=height, source_format=image.source_format,
        network_width=net_w, network_height=net_h, network_scale=scale,
        weights=str(weights), weights_sha256=weights_sha256, precision=predictor.precision,
        score_threshold=float(cfg.keep_score), seconds=seconds, objects=objects,
        affordance_map_pixels=affordance_pixels(prediction.affordance_map),
        notes=image.notes + ((resized,) if resized else ()),
    )
