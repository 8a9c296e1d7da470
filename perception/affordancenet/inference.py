"""Post-processing at full resolution: paste per-object affordance masks (merged by ``perception.affordance_map``)."""

from __future__ import annotations

import numpy as np

from .robust_resize import paste_label_mask


def paste_affordance_masks(
    masks: np.ndarray,
    boxes_xyxy: np.ndarray,
    image_hw: tuple[int, int],
    alpha: float = 0.005,
    uncertain: str = "nearest",
) -> np.ndarray:
    """(N, S, S) uint8 per-RoI affordance ids + (N, 4) boxes -> (N, H, W) uint8 maps, 0 outside each box.

    ``uncertain="nearest"`` gives ambiguous pixels their likeliest label; ``"background"`` sets them to 0 as
    the original demo does (which thins every part by its boundary pixels).
    """
    if uncertain not in ("nearest", "background"):
        raise ValueError(f"uncertain must be 'nearest' or 'background', got {uncertain!r}")
    fill = None if uncertain == "nearest" else 0
    H, W = int(image_hw[0]), int(image_hw[1])
    out = np.zeros((len(masks), H, W), dtype=np.uint8)
    for i, (m, b) in enumerate(zip(masks, boxes_xyxy)):
        out[i] = paste_label_mask(m, b, (H, W), alpha=alpha, uncertain=fill)
    return out
