"""Has an object moved since a look? The depth of its pixels then and now, one camera.

A look before the pour asks one question of the container: has it moved since the perception that gave the
targets? When its pixels of that perception (its mask) still measure the same depth, it has not, and its targets
stand without perceiving it again (for the learned perception: without the RGB image and the network's call). A
container that slides or turns changes the depth along its silhouette and its walls; the arm or the bottle
passing in front of it makes some pixels much nearer (hidden), which hides nothing of a move as long as enough of
it is still seen: the verdict asks for `min_same` of the pixels unchanged and at most `max_changed` changed
otherwise (`DepthChangeParams`, from the scene YAML's `geometry.container_unchanged`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np

from strict_config import Between


@dataclass(frozen=True)
class DepthChangeParams:
    """When a region counts as unchanged (m and fractions of the region's pixels that have depth in both
    images)."""

    tolerance: float  # a pixel whose depth moved by at most this is the same
    occluder_gap: float  # a pixel nearer by more than this sees something in front (hidden), not the object
    min_same: Annotated[float, Between(0.0, 1.0)]  # unchanged: at least this fraction the same ...
    max_changed: Annotated[float, Between(0.0, 1.0)]  # ... and at most this fraction neither the same nor hidden


@dataclass(frozen=True)
class RegionChange:
    """How a region's depth changed between two images of one camera: fractions of its `pixels` (those with
    depth in both) that are the same, hidden (something nearer in front) or changed (the rest: farther, or
    nearer by less than an occluder's gap)."""

    pixels: int
    same: float
    hidden: float
    changed: float

    def unchanged(self, params: DepthChangeParams) -> bool:
        """Whether the region shows the same surface as before, by `params`' verdict."""
        return self.pixels > 0 and self.same >= params.min_same and self.changed <= params.max_changed

    def describe(self) -> str:
        return (f"{self.pixels} px: {100 * self.same:.1f}% same depth, {100 * self.hidden:.1f}% hidden, "
                f"{100 * self.changed:.1f}% changed")


def region_change(mask: np.ndarray, before: np.ndarray, after: np.ndarray, params: DepthChangeParams
                  ) -> RegionChange:
    """The change of depth (m, 0 = no depth) from `before` to `after` over the (H, W) boolean `mask`."""
    if mask.shape != before.shape or before.shape != after.shape:
        raise ValueError(f"region_change needs one shape for the mask and both depth images, got {mask.shape}, "
                         f"{before.shape} and {after.shape}")
    valid = mask & (before > 0) & (after > 0)
    n = int(valid.sum())
    if n == 0:
        return RegionChange(0, 0.0, 0.0, 0.0)
    delta = after[valid].astype(np.float64) - before[valid]
    same = int((np.abs(delta) <= params.tolerance).sum())
    hidden = int((delta < -params.occluder_gap).sum())
    return RegionChange(n, same / n, hidden / n, (n - same - hidden) / n)
