"""Oracle perception: per-object class + affordance masks taken from the simulator's ground-truth labels.

It returns the same `PerceivedObject` list that a learned detector returns, so depth projection, targets and
control downstream are the same code for both.
"""

from __future__ import annotations

import numpy as np

from perception.geometry import MIN_POINTS, PerceivedObject


def oracle_objects(labels, min_pixels: int = MIN_POINTS) -> list[PerceivedObject]:
    """One PerceivedObject per visible instance of `labels` (a sim GroundTruthLabels), in instance-id order."""
    out: list[PerceivedObject] = []
    for iid in range(1, len(labels.instance_classes)):
        mask = labels.instance_map == iid
        if int(mask.sum()) < min_pixels:
            continue
        aff = np.where(mask, labels.affordance_map, 0).astype(np.uint8)
        out.append(PerceivedObject(int(labels.instance_classes[iid]), mask, aff, 1.0, labels.instance_names[iid - 1]))
    return out

