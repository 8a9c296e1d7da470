"""Robust resize of label maps (AffordanceNet, Sec. III-C): resize affordance ids without inventing labels.

Plain interpolation of an id map invents ids between neighbours (bilinear between ``contain`` = 1 and
``grasp`` = 5 passes through 2, 3, 4); nearest neighbour aliases thin parts. The original code resizes the map
bilinearly and keeps a pixel's id only where the interpolated value lies within ``alpha`` = 0.005 of an id
present in the input (``_convert_mask_to_original_ids_manual``); other pixels fall back to a default (-1 =
ignore for training targets, 0 = background in the demo).

Here every label present in the input gets its own binary mask, resized bilinearly (``cv2.INTER_LINEAR``,
half-pixel centres, so the whole output grid is covered). The resized masks are interpolation weights that sum
to 1 at each output pixel. A pixel is *certain* for label ``l`` when ``l``'s weight is at least ``1 - alpha``
(all other labels together contribute at most ``alpha``), which is the original criterion
``|v - id| < alpha`` for two neighbouring ids, made independent of how far apart the id values are.
Certain pixels get their label; uncertain ones get ``uncertain`` (e.g. 255 = ignore for loss targets) or,
when ``uncertain is None``, the label with the largest weight. Either way the output only holds labels of the
input (plus ``uncertain``), and the last row and column are filled like every other (the original demo's
loops stop at ``h - 1`` / ``w - 1`` and leave them 0).
"""

from __future__ import annotations

import cv2
import numpy as np


def robust_resize(
    label_map: np.ndarray,
    size_hw: tuple[int, int],
    alpha: float = 0.005,
    uncertain: int | None = None,
) -> np.ndarray:
    """Resize an integer label map to ``size_hw`` = (height, width) without inventing labels.

    Args:
        label_map: (H, W) integer ids (any integer dtype, values 0..255), H, W >= 1.
        size_hw: output (height, width) in pixels, both >= 1.
        alpha: tolerance; a pixel keeps label ``l`` outright when ``l``'s interpolation weight >= 1 - alpha.
        uncertain: value for pixels no label is certain of; ``None`` gives them the highest-weight label
            (ties go to the smaller id).

    Returns:
        (height, width) uint8 map whose values are a subset of ``unique(label_map)`` (plus ``uncertain``).
    """
    label_map = np.asarray(label_map)
    if label_map.ndim != 2 or label_map.shape[0] < 1 or label_map.shape[1] < 1:
        raise ValueError(f"robust_resize expects a non-empty (H, W) label map, got shape {label_map.shape}")
    h, w = int(size_hw[0]), int(size_hw[1])
    if h < 1 or w < 1:
        raise ValueError(f"robust_resize target size must be at least 1x1, got {size_hw}")
    if not 0.0 <= alpha < 1.0:
        raise ValueError(f"alpha must be in [0, 1), got {alpha}")
    labels = np.unique(label_map)
    if labels.min() < 0 or labels.max() > 255:
        raise ValueError(f"label ids must lie in 0..255, got {labels.min()}..{labels.max()}")
    labels = labels.astype(np.uint8)
    if labels.size == 1:
        return np.full((h, w), labels[0], dtype=np.uint8)
    weights = np.empty((labels.size, h, w), dtype=np.float32)
    for i, lab in enumerate(labels):
        binary = (label_map == lab).astype(np.float32)
        weights[i] = cv2.resize(binary, (w, h), interpolation=cv2.INTER_LINEAR).reshape(h, w)
    best = weights.argmax(axis=0)
    out = labels[best]
    if uncertain is not None:
        confidence = np.take_along_axis(weights, best[None], axis=0)[0]
        out[confidence < 1.0 - alpha] = np.uint8(uncertain)
    return out


def box_to_pixel_window(box_xyxy: np.ndarray, image_hw: tuple[int, int]) -> tuple[int, int, int, int]:
    """Integer pixel window ``(x0, y0, x1, y1)`` (x1, y1 exclusive) covered by a continuous box.

    A box (x1, y1, x2, y2) in pixel units (pixel i spans [i, i + 1)) covers pixels floor(x1) .. ceil(x2) - 1;
    the window is clipped to the image and is at least one pixel wide and high. The same window is used to
    crop mask targets and to paste predictions, so the two stay aligned.
    """
    H, W = int(image_hw[0]), int(image_hw[1])
    x1, y1, x2, y2 = (float(v) for v in box_xyxy)
    x0 = int(np.clip(np.floor(x1), 0, W - 1))
    y0 = int(np.clip(np.floor(y1), 0, H - 1))
    xe = int(np.clip(np.ceil(x2), x0 + 1, W))
    ye = int(np.clip(np.ceil(y2), y0 + 1, H))
    return x0, y0, xe, ye


def paste_label_mask(
    mask: np.ndarray,
    box_xyxy: np.ndarray,
    image_hw: tuple[int, int],
    alpha: float = 0.005,
    uncertain: int | None = None,
) -> np.ndarray:
    """Paste a square per-RoI label mask (e.g. 244x244 affordance ids) into its box at full resolution.

    Args:
        mask: (S, S) uint8 affordance ids predicted for the box.
        box_xyxy: (4,) box in image pixels.
        image_hw: (H, W) of the full image.
        alpha, uncertain: see :func:`robust_resize` (``uncertain=0`` is the original demo's behaviour).

    Returns:
        (H, W) uint8 map: the robust-resized mask inside the box window, 0 elsewhere.
    """
    H, W = int(image_hw[0]), int(image_hw[1])
    x0, y0, xe, ye = box_to_pixel_window(box_xyxy, (H, W))
    out = np.zeros((H, W), dtype=np.uint8)
    out[y0:ye, x0:xe] = robust_resize(mask, (ye - y0, xe - x0), alpha=alpha, uncertain=uncertain)
    return out
