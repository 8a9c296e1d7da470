"""Image-level affordance maps, in NumPy and OpenCV only (no torch): merging per-object masks by affordance
priority (the network's post-processing, the oracle's recorded map) and drawing maps and boxes over an image in
the paper's palette (the scene overview, the predict command). A process that never runs the network never
loads torch for them."""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from perception.image_size import TRAINING_SIZE_WH, network_input_size
from scenes.iit_aff import AFFORDANCE_COLORS, AFFORDANCE_PRIORITY, AFFORDANCES, OBJECT_CLASSES

if TYPE_CHECKING:
    from perception.affordancenet.predict import Prediction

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


LEGEND_ROW_PX = 22  # height of one legend row under the picture
LEGEND_FONT_SCALE = 0.45


def overlay_image(rgb: np.ndarray, prediction: "Prediction", min_size: int = TRAINING_SIZE_WH[1],
                  max_size: int = TRAINING_SIZE_WH[0]) -> np.ndarray:
    """The picture of a prediction: affordance map blended over the image in the paper's colours, boxes with
    class names and scores, and a legend of the affordances present below it (RGB uint8).

    Drawn at the network's input size (``network_input_size`` with ``min_size``/``max_size``: the model's own
    resize), so text stays legible on large and small inputs alike; a 640x480 image is drawn as it is.
    """
    height, width = rgb.shape[:2]
    net_h, net_w, scale = network_input_size(height, width, min_size, max_size)
    if (net_h, net_w) != (height, width):
        rgb = cv2.resize(rgb, (net_w, net_h), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
        label_map = cv2.resize(prediction.affordance_map, (net_w, net_h), interpolation=cv2.INTER_NEAREST)
    else:
        label_map = prediction.affordance_map
    dets = prediction.detections
    boxes = np.asarray([d.box_xyxy for d in dets], np.float64).reshape(-1, 4) * scale
    picture = draw_boxes(affordance_overlay(rgb, label_map), boxes, np.asarray([d.object_class for d in dets]),
                         np.asarray([d.score for d in dets]))
    present = [int(a) for a in np.unique(label_map) if a > 0]
    return np.vstack([picture, _legend(present, net_w)])


def _legend(affordance_ids: Iterable[int], width: int) -> np.ndarray:
    """Rows of colour swatches and affordance names, wrapped to ``width`` pixels (RGB uint8)."""
    entries = [(AFFORDANCES[a], AFFORDANCE_COLORS[a]) for a in affordance_ids] or [("no affordance found", None)]
    font, swatch, gap = cv2.FONT_HERSHEY_SIMPLEX, 12, 14
    rows: list[list[tuple[int, str, Any]]] = [[]]
    x = gap // 2
    for name, colour in entries:
        item = swatch + 4 + cv2.getTextSize(name, font, LEGEND_FONT_SCALE, 1)[0][0]
        if rows[-1] and x + item > width:
            rows.append([])
            x = gap // 2
        rows[-1].append((x, name, colour))
        x += item + gap
    strip = np.full((LEGEND_ROW_PX * len(rows), width, 3), 40, np.uint8)
    for r, row in enumerate(rows):
        mid = r * LEGEND_ROW_PX + LEGEND_ROW_PX // 2
        for x, name, colour in row:
            if colour is not None:
                cv2.rectangle(strip, (x, mid - swatch // 2), (x + swatch, mid + swatch // 2), colour, -1)
            cv2.putText(strip, name, (x + swatch + 4, mid + 5), font, LEGEND_FONT_SCALE, (255, 255, 255), 1,
                        cv2.LINE_AA)
    return strip
