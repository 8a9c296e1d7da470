"""Predict API: RGB image in, objects with full-resolution affordance masks and a merged map out.

    predictor = AffordancePredictor.from_checkpoint("runs/lite/model.pt")
    pred = predictor(rgb)              # rgb: (H, W, 3) uint8
    pred.detections[0].affordance_mask # (H, W) uint8 affordance ids, 0 outside the object
    pred.affordance_map                # (H, W) uint8, overlapping objects merged by affordance priority
    predictor(rgb, return_all_detections=True).ranked  # every post-NMS detection (for box AP), no masks
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from perception.affordance_map import merge_by_priority
from perception.image_size import check_image_size
from scenes.iit_aff import OBJECT_CLASSES

from .checkpoint import load_checkpoint
from .config import AffordanceNetConfig
from .inference import paste_affordance_masks
from .model import AffordanceNet
from .precision import enable_bf16_compute, resolve_precision


@dataclass
class Detection:
    """One detected object; pixel coordinates of the input image."""

    object_class: int  # IIT-AFF object id 1..10
    class_name: str
    score: float
    box_xyxy: np.ndarray  # float32 (4,) x1, y1, x2, y2 pixels
    affordance_mask: np.ndarray  # uint8 (H, W) affordance ids, 0 outside the object


@dataclass
class RankedDetections:
    """Every post-NMS detection of one image (score >= cfg.score_thresh, score-descending), without masks.

    A superset of ``Prediction.detections`` (which keeps only score >= 0.9, else the top-1): the ranked list
    that box AP needs.
    """

    boxes_xyxy: np.ndarray  # float32 (M, 4) pixels of the input image
    scores: np.ndarray  # float32 (M,)
    labels: np.ndarray  # int64 (M,) IIT-AFF object ids 1..10


@dataclass
class Prediction:
    """All detections of one image (score-descending) and the image-level affordance map (H, W) uint8.

    ``ranked`` is filled only when the predictor is called with ``return_all_detections=True``.
    """

    detections: list[Detection]
    affordance_map: np.ndarray
    ranked: RankedDetections | None = None


class AffordancePredictor:
    """Wraps an :class:`AffordanceNet` in eval mode; ``__call__(rgb_uint8_HxWx3) -> Prediction``."""

    def __init__(self, model: AffordanceNet, device: str | torch.device = "cpu",
                 channels_last: bool = True, precision: str = "auto") -> None:
        """``precision``: ``"fp32"``, ``"bf16"`` (convolutions and matrix products in bfloat16, CPU only) or
        ``"auto"`` (bf16 where the CPU has it in hardware); ``precision.py`` says what runs in which.
        """
        self.device = torch.device(device)
        self.precision = resolve_precision(precision, self.device)
        # channels-last weights make every convolution run on oneDNN's NHWC kernels: on the CPU the stem's
        # max-pool, the 122 -> 244 deconvolution and the per-pixel argmax were each 3-6x slower in NCHW
        # (lite: 0.39 -> 0.26 s per 640x480 image on 1 thread; benchmarks/perception_latency.py)
        self.model = model.to(self.device, memory_format=torch.channels_last if channels_last else
                              torch.contiguous_format).eval()
        self.cfg: AffordanceNetConfig = model.cfg
        if self.precision == "bf16":
            enable_bf16_compute(self.model)

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str | torch.device = "cpu",
                        inference_overrides: dict[str, Any] | None = None,
                        precision: str = "auto") -> "AffordancePredictor":
        """Load a checkpoint written by ``perception.train``; raises ``CheckpointError`` if unusable.

        ``inference_overrides``: inference-only config fields to change (``checkpoint.load_checkpoint``);
        ``precision``: as for the constructor.
        """
        resolve_precision(precision, device)  # a bad name fails before the checkpoint is read
        model, _ = load_checkpoint(path, device=device, inference_overrides=inference_overrides)
        return cls(model, device, precision=precision)

    @torch.inference_mode()
    def __call__(self, rgb: np.ndarray, return_all_detections: bool = False,
                 ensure_classes: tuple[int, ...] = ()) -> Prediction:
        """Detect objects and their affordances in one RGB image.

        ``ensure_classes``: object ids whose best detection is kept (with its mask) even below the paper's 0.9
        threshold, when the selection has none of that class (default: none, the paper's behaviour).

        ``return_all_detections=True`` also fills ``Prediction.ranked`` with every post-NMS detection; the
        selected detections, their masks and the affordance map are the same either way.

        Raises ``perception.image_size.ImageSizeError`` (a ``ValueError``) for an image the network cannot take:
        empty, or so elongated that its shorter side would be resized under one feature cell.
        """
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"AffordancePredictor expects an (H, W, 3) uint8 RGB image, got {rgb.shape} {rgb.dtype}")
        H, W = rgb.shape[:2]
        check_image_size(H, W, self.cfg.min_size, self.cfg.max_size)
        image = torch.from_numpy(np.ascontiguousarray(rgb)).to(self.device).permute(2, 0, 1).float() / 255.0
        out = self.model([image], return_all_detections=return_all_detections,
                         ensure_classes=tuple(int(c) for c in ensure_classes))[0]
        boxes = out["boxes"].cpu().numpy().astype(np.float32)
        masks = paste_affordance_masks(
            out["affordance_labels"].cpu().numpy(),
            boxes,
            (H, W),
            alpha=self.cfg.robust_alpha,
            uncertain=self.cfg.paste_uncertain,
        )
        dets = [
            Detection(
                object_class=int(c),
                class_name=OBJECT_CLASSES[int(c)],
                score=float(s),
                box_xyxy=b,
                affordance_mask=m,
            )
            for c, s, b, m in zip(out["labels"].tolist(), out["scores"].tolist(), boxes, masks)
        ]
        ranked = None
        if return_all_detections:
            ranked = RankedDetections(
                boxes_xyxy=out["all_boxes"].cpu().numpy().astype(np.float32).reshape(-1, 4),
                scores=out["all_scores"].cpu().numpy().astype(np.float32).reshape(-1),
                labels=out["all_labels"].cpu().numpy().astype(np.int64).reshape(-1),
            )
        return Prediction(detections=dets, affordance_map=merge_by_priority(masks, (H, W)), ranked=ranked)
