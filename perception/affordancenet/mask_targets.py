"""Affordance-mask targets for positive RoIs (the original ``proposal_target_layer``, MASK part).

For a positive RoI matched to ground-truth object k:
  1. the target lives in the RoI's pixel window (the network predicts a mask for the RoI, not for the gt box);
  2. inside the overlap of that window with gt box k it holds the ground-truth affordance ids - restricted to
     object k's own pixels when per-instance masks are given (others -> background), else the full map, as
     the original did with its per-object mask files;
  3. RoI pixels outside gt box k are ``ignore`` (the original's -1) or background
     (``outside_gt_ignored=False``);
  4. the window is robust-resized to ``size`` x ``size``; pixels whose label is ambiguous become ``ignore``.
The original dropped the window's last row and column (``gt_mask[y1o:y2o, x1o:x2o]`` with inclusive
corners); here windows are half-open and complete on both sides (``box_to_pixel_window``).
"""

from __future__ import annotations

import numpy as np

from .robust_resize import box_to_pixel_window, robust_resize

MIN_WINDOW = 4  # windows of 3 pixels or less in either direction give an all-ignore target (original)


def instance_affordance_map(
    affordance_map: np.ndarray, instance_masks: np.ndarray | None, instance_index: int
) -> np.ndarray:
    """Affordance ids of object ``instance_index`` (0-based, box order): others' pixels -> 0.

    ``instance_masks`` holds ``i + 1`` at the pixels of box i; ``None`` returns the full map unchanged.
    """
    if instance_masks is None:
        return affordance_map
    return np.where(instance_masks == instance_index + 1, affordance_map, 0).astype(np.uint8)


def build_mask_target(
    roi_xyxy: np.ndarray,
    gt_xyxy: np.ndarray,
    source: np.ndarray,
    size: int = 244,
    alpha: float = 0.005,
    ignore_index: int = 255,
    outside_gt_ignored: bool = True,
) -> np.ndarray:
    """One (size, size) uint8 target for a RoI; boxes in the pixel frame of ``source`` (H, W) affordance ids."""
    hw = source.shape[:2]
    rx0, ry0, rx1, ry1 = box_to_pixel_window(roi_xyxy, hw)
    gx0, gy0, gx1, gy1 = box_to_pixel_window(gt_xyxy, hw)
    if rx1 - rx0 < MIN_WINDOW or ry1 - ry0 < MIN_WINDOW:
        return np.full((size, size), ignore_index, dtype=np.uint8)
    fill = ignore_index if outside_gt_ignored else 0
    window = np.full((ry1 - ry0, rx1 - rx0), fill, dtype=np.uint8)
    ox0, oy0, ox1, oy1 = max(rx0, gx0), max(ry0, gy0), min(rx1, gx1), min(ry1, gy1)
    if ox1 > ox0 and oy1 > oy0:
        window[oy0 - ry0 : oy1 - ry0, ox0 - rx0 : ox1 - rx0] = source[oy0:oy1, ox0:ox1]
    return robust_resize(window, (size, size), alpha=alpha, uncertain=ignore_index)


def build_mask_targets(
    rois_xyxy: np.ndarray,
    gt_boxes_xyxy: np.ndarray,
    matched_gt: np.ndarray,
    affordance_map: np.ndarray,
    instance_masks: np.ndarray | None,
    size: int = 244,
    alpha: float = 0.005,
    ignore_index: int = 255,
    outside_gt_ignored: bool = True,
) -> np.ndarray:
    """Targets for R positive RoIs.

    Args:
        rois_xyxy: (R, 4) RoIs in the pixel frame of ``affordance_map``.
        gt_boxes_xyxy: (G, 4) ground-truth boxes, same frame.
        matched_gt: (R,) index into ``gt_boxes_xyxy`` of each RoI's matched object.
        affordance_map: (H, W) uint8 affordance ids of the whole image.
        instance_masks: (H, W) uint8 with i + 1 on object i's pixels, or ``None``.

    Returns:
        (R, size, size) uint8 affordance ids, ``ignore_index`` where the loss must not look.
    """
    out = np.empty((len(rois_xyxy), size, size), dtype=np.uint8)
    cache: dict[int, np.ndarray] = {}
    for r, (roi, k) in enumerate(zip(rois_xyxy, matched_gt)):
        k = int(k)
        if k not in cache:
            cache[k] = instance_affordance_map(affordance_map, instance_masks, k)
        out[r] = build_mask_target(
            roi, gt_boxes_xyxy[k], cache[k], size, alpha, ignore_index, outside_gt_ignored
        )
    return out
