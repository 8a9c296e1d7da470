"""Pixel-perfect ground truth from MuJoCo's segmentation render: each pixel's task object, affordance and geom,
and the visible objects' boxes."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import mujoco
import numpy as np

from sim.kitchen import ObjectInstance

MIN_BOX_PIXELS = 30  # an instance with fewer visible pixels gets no box


@dataclass
class GroundTruthLabels:
    """Labels from MuJoCo's segmentation rendering.

    instance_map: int32 HxW, 0 = background (kitchen, robot, liquid), i = task object with instance_id i.
    affordance_map: uint8 HxW IIT-AFF affordance ids. instance_classes: IIT-AFF object class per instance id
    (index 0 is background). geom_id_map: the raw MuJoCo geom per pixel, for checks against the model.
    boxes: float32 (M, 4) x1, y1, x2, y2 in pixels with exclusive ends (x2 = the last column + 1, y2 = the last
    row + 1; pixel i spans [i, i + 1)), the one box convention of the project, of the M visible instances, whose
    ids and classes are box_instance_ids and box_classes.
    """

    instance_map: np.ndarray
    affordance_map: np.ndarray
    instance_classes: np.ndarray
    instance_names: list[str]
    boxes: np.ndarray
    box_instance_ids: np.ndarray
    box_classes: np.ndarray
    geom_id_map: np.ndarray  # int32 HxW MuJoCo geom id per pixel, -1 where no geom (sky)


class LabelTables:
    """Per geom of one built model: the task object (instance id) and the affordance it belongs to, with one
    extra last entry for the background; per instance id, its IIT-AFF class."""

    def __init__(self, model: mujoco.MjModel, objects: Sequence[ObjectInstance]):
        m = model
        self._ngeom = m.ngeom
        self._objects = list(objects)
        self._geom_instance = np.zeros(m.ngeom + 1, dtype=np.int32)
        self._geom_affordance = np.zeros(m.ngeom + 1, dtype=np.uint8)
        for obj in objects:
            for gname, aff in obj.geometry.geom_affordance.items():
                gid = m.geom(gname).id
                self._geom_instance[gid] = obj.instance_id
                self._geom_affordance[gid] = aff
        self._instance_classes = np.zeros(len(objects) + 1, dtype=np.int64)
        for obj in objects:
            self._instance_classes[obj.instance_id] = obj.geometry.class_id

    def labels(self, seg: np.ndarray) -> GroundTruthLabels:
        """The ground truth of a segmentation render (H, W, 2: object id and object type per pixel)."""
        objid, objtype = seg[..., 0], seg[..., 1]
        is_geom = (objtype == int(mujoco.mjtObj.mjOBJ_GEOM)) & (objid >= 0)
        idx = np.where(is_geom, objid, self._ngeom)  # the extra last table entry is background
        instance_map = self._geom_instance[idx]
        affordance_map = self._geom_affordance[idx]
        boxes, ids = [], []
        for obj in self._objects:
            rows, cols = np.nonzero(instance_map == obj.instance_id)
            if rows.size >= MIN_BOX_PIXELS:
                boxes.append([cols.min(), rows.min(), cols.max() + 1, rows.max() + 1])
                ids.append(obj.instance_id)
        ids_arr = np.asarray(ids, dtype=np.int64)
        return GroundTruthLabels(
            instance_map=instance_map.astype(np.int32),
            affordance_map=affordance_map.astype(np.uint8),
            instance_classes=self._instance_classes.copy(),
            instance_names=[o.name for o in self._objects],
            boxes=np.asarray(boxes, dtype=np.float32).reshape(-1, 4),
            box_instance_ids=ids_arr,
            box_classes=self._instance_classes[ids_arr] if ids else np.zeros(0, dtype=np.int64),
            geom_id_map=np.where(is_geom, objid, -1).astype(np.int32),
        )
