"""Image-level affordance maps, in NumPy and OpenCV only (no torch): merging per-object masks by affordance
priority (the network's post-processing, the oracle's recorded map) and drawing maps and boxes over an image in
the paper's palette (the scene overview, the predict command). A process that never runs the network never
loads torch for them."""

from __future__ import annotations

import cv2
import numpy as np

from scenes.iit_aff import AFFORDANCE_COLORS, AFFORDANCE_PRIORITY, OBJECT_CLASSES

PALETTE = np.asarray(AFFORDANCE_COLORS, dtype=np.uint8)  # RGB per affordance id


def merge_by_priority(
    masks: np.ndarray, image_hw: tuple[int, int], priority: tuple[int, ...] = AFFORDANCE_PRIORITY
) -> np.ndarray:
    """Image-level (H, W) uint8 affordance map: where objects overlap, the higher-priority affordance wins.

    ``priority`` lists affordance ids from lowest to highest (default ``scenes.iit_aff.AFFORDANCE_PRIORITY``,
    background lowest, contain next), so e.g. a bottle's grasp region in front of a bowl stays grasp.
    """
    H, W = int(image_hw[0]), int(image_hw[1])
    if len(masks) == 0:
        return np.zeros((H, W), dtype=np.uint8)
    masks = np.asarray(masks)
    if masks.dtype != np.uint8:
        raise ValueError(f"merge_by_priority expects uint8 affordance-id masks, got {masks.dtype}; convert with "
                         ".astype(np.uint8) after checking the ids lie in 0..254")
    if len(set(priority)) != len(priority) or not set(priority) <= set(range(255)):
        raise ValueError(f"priority must list distinct affordance ids 0..254, got {priority}")
    # the winner is the pixel's highest rank over the objects: a max over uint8 rank maps (cv2.LUT), then back
    # to ids (an argmax over the object axis and a gather took 8x as long at 640x480 with 4 objects)
    unranked = np.uint8(255)  # ids missing from `priority` rank above all, so one check finds them
    rank = np.full(256, unranked, dtype=np.uint8)
    rank[list(priority)] = np.arange(len(priority), dtype=np.uint8)
    top = cv2.LUT(np.ascontiguousarray(masks[0]), rank)
    for m in masks[1:]:
        np.maximum(top, cv2.LUT(np.ascontiguousarray(m), rank), out=top)
    if int(top.max()) == unranked:
        missing = sorted(set(np.unique(masks).tolist()) - set(priority))
        raise ValueError(f"affordance ids {missing} are missing from the merge priority {priority}; add them")
    return np.asarray(priority, dtype=np.uint8)[top]


def affordance_overlay(rgb: np.ndarray, affordance_map: np.ndarray, alpha: float = 0.6) -> np.ndarray:
    """RGB with each labelled pixel blended towards its affordance colour in the paper's palette."""
    out = rgb.astype(np.float32)
    mask = affordance_map > 0
    out[mask] = (1 - alpha) * out[mask] + alpha * PALETTE[affordance_map[mask]]
    return out.astype(np.uint8)


def draw_boxes(image: np.ndarray, boxes: np.ndarray, classes: np.ndarray,
               scores: np.ndarray | None = None) -> np.ndarray:
    """A copy of `image` with each (x1, y1, x2, y2) pixel box outlined and labelled with its class (and score)."""
    out = np.ascontiguousarray(image.copy())
    for i, (box, cls) in enumerate(zip(boxes.astype(int), classes)):
        x1, y1, x2, y2 = box
        cv2.rectangle(out, (x1, y1), (x2, y2), (255, 255, 255), 1)
        text = OBJECT_CLASSES[int(cls)] + ("" if scores is None else f" {scores[i]:.2f}")
        cv2.putText(out, text, (x1, max(10, y1 - 3)), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1,
                    cv2.LINE_AA)
    return out
