"""Image-level affordance maps from per-object masks, in NumPy only (no torch): the oracle, the recorder and the
network's post-processing share it, and a process that never runs the network never loads torch for it."""

from __future__ import annotations

import cv2
import numpy as np

from scenes.iit_aff import AFFORDANCE_PRIORITY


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
