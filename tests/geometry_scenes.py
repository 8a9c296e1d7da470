"""Scenes for the target-estimation tests: oracle masks of a rendered scene and the simulator's ground truth.

Tolerances (m) of targets from a single oracle view against the simulator's ground truth, each a little above the
largest error measured on the four scenes of `SCENES` per family set and on seeds 10-12 of every container kind
(mm): bottle axis 0.06, mouth 0.01, base -1.2 on all twelve (the counter measured around the bottle, which lies
that far below the resting bottle body's origin; the lowest body pixels alone sat 1.3-5.2 above), body radius
0.26, grasp width 0.52; opening centre 1.5-2.6, rim 0.5, opening radius -0.7..-1.0 for cups and pans and
-2.5..-2.8 for bowls (the top band of a sloped wall reaches inside the rim).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.geometry import PerceivedObject, TaskTargets, compute_task_targets
from pour.scene import load_geometry_params
from pour.oracle import oracle_objects
from scenes.iit_aff import OBJECT_ID
from sim import KitchenSim, TaskConfig

GEOMETRY = load_geometry_params(TaskConfig.load())
AXIS_TOL = 0.001
MOUTH_TOL = 0.001
BASE_TOL = 0.002
BOTTLE_RADIUS_TOL = 0.001
GRASP_WIDTH_TOL = 0.0015
CONTAINER_CENTRE_TOL = 0.0035
RIM_TOL = 0.0015
RADIUS_TOL = {"bowl": 0.0035, "cup": 0.002, "pan": 0.002}
# (family set, seed, target): every family set, each container kind at least once per set. The fast loop checks
# three (every container kind once, the train and the novel families), the slow run the other nine.
SCENES = tuple((family_set, seed, target) for family_set in ("train", "novel", "primitives")
               for seed, target in ((0, "bowl"), (1, "cup"), (2, "pan"), (3, "cup")))
FAST_SCENES = (SCENES[0], SCENES[1], SCENES[6])  # train bowl, train cup, novel pan
CUP_SCENE = 1  # of FAST_SCENES: a cup scene with a spatula beside the bottle


@dataclass(frozen=True)
class Scene:
    """One rendered scene: the targets from its oracle masks, and what they are compared with."""

    targets: TaskTargets
    bottle: object  # sim ObjectGeometry of the bottle
    bottle_pos: np.ndarray  # world position of the bottle's body (its base), m
    container: object  # sim ObjectGeometry of the target container
    container_pos: np.ndarray
    frame: object  # sim Frame of the scene camera
    objects: list[PerceivedObject]
    sim: KitchenSim

    def targets_with(self, objects: list[PerceivedObject], target: int | None = None,
                     depth: np.ndarray | None = None) -> TaskTargets:
        """The targets of other perceived objects (and depth) in this scene, for its container or `target`."""
        f = self.frame
        return compute_task_targets(objects, f.depth if depth is None else depth, f.intrinsics,
                                    f.world_from_camera, self.container.class_id if target is None else target,
                                    self.sim.config.robot.base_position[:2], GEOMETRY)

    def detection(self, class_id: int) -> PerceivedObject:
        return next(o for o in self.objects if o.class_id == class_id)

    def tool(self) -> PerceivedObject:
        """The perceived neighbour that is neither the bottle nor the container."""
        return next(o for o in self.objects if o.class_id not in (OBJECT_ID["bottle"], self.container.class_id))


def scene(family_set: str, seed: int, target: str) -> Scene:
    sim = KitchenSim(family_set=family_set)
    sim.reset(seed, target=target)
    frame = sim.render(rgb=False)
    objs = oracle_objects(frame.labels)
    tt = compute_task_targets(objs, frame.depth, frame.intrinsics, frame.world_from_camera, OBJECT_ID[target],
                              sim.config.robot.base_position[:2], GEOMETRY)
    bpos, _ = sim.object_pose("bottle")
    cpos, _ = sim.object_pose(target)
    return Scene(tt, sim.object("bottle").geometry, bpos, sim.object(target).geometry, cpos, frame, objs, sim)


def obstacle_of(targets: TaskTargets, class_id: int):
    return next(ob for ob in targets.obstacles if ob.class_id == class_id)


def bottle_errors(s: Scene) -> dict[str, float]:
    """Each bottle and grasp estimate's error against ground truth (m), beside its tolerance's name."""
    tt, bg, bpos = s.targets, s.bottle, s.bottle_pos
    g = tt.grasp
    return {"axis": float(np.linalg.norm(tt.bottle.axis_xy - bpos[:2])),
            "mouth": abs(tt.bottle.top_z - (bpos[2] + bg.height)),
            "base": abs(tt.bottle.bottom_z - bpos[2]),
            "radius": abs(tt.bottle.radius - bg.outer_radius),
            "grasp_axis": float(np.linalg.norm(g.position[:2] - bpos[:2])),
            "grasp_width": abs(g.width - 2 * bg.outer_radius_at(g.position[2] - bpos[2]))}


def container_errors(s: Scene) -> dict[str, float]:
    tt, cg, cpos = s.targets, s.container, s.container_pos
    return {"centre": float(np.linalg.norm(tt.pour.centre[:2] - cpos[:2])),
            "rim": abs(tt.pour.rim_z - (cpos[2] + cg.rim_height)),
            "radius": abs(tt.pour.radius - cg.inner_rim_radius)}


BOTTLE_TOL = {"axis": AXIS_TOL, "mouth": MOUTH_TOL, "base": BASE_TOL, "radius": BOTTLE_RADIUS_TOL,
              "grasp_axis": AXIS_TOL, "grasp_width": GRASP_WIDTH_TOL}


def container_tol(kind: str) -> dict[str, float]:
    return {"centre": CONTAINER_CENTRE_TOL, "rim": RIM_TOL, "radius": RADIUS_TOL[kind]}
