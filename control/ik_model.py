"""The reduced kinematic model the differential IK solves on: the simulator's scene with every free body (task
objects, liquid) removed and every joint except the 7 arm joints frozen, so the QP has 7 variables. Perceived
objects come back as static cylinders or boxes, and the carried bottle as a cylinder geom on the hand whose pose
is set once the grasp is known (``DifferentialIK.set_carried_bottle``).
"""

from __future__ import annotations

import copy
from typing import Sequence

import mujoco
import numpy as np

from control.franka import FrankaSpec
from control.targets import ObstacleLike

OBSTACLE_PREFIX = "ik_obstacle/"
CARRIED_GEOM = "ik_carried_bottle"


def _is_free_or_mocap(body: mujoco.MjsBody) -> bool:
    return body.mocap or any(j.type == mujoco.mjtJoint.mjJNT_FREE for j in body.joints)


class IKModelBuilder:
    """Compiles reduced IK models of one scene: the reduction is done once, each episode adds its obstacles.

    The reduction removes free and mocap bodies, equality constraints, keys, actuators, sensors and tendons, and
    freezes every non-arm joint (each finger at half of ``franka.finger_open_width``, i.e. open). It works on a copy; the
    given spec is left untouched. Deleting from an MjSpec costs ~20 ms per element, so reducing the kitchen takes
    ~0.5 s, and compiling the reduced scene ~0.2 s, once per builder; :meth:`build` copies a compiled model.
    """

    def __init__(self, spec: mujoco.MjSpec, franka: FrankaSpec):
        self.franka = franka
        sp = spec.copy()
        for eq in list(sp.equalities):
            sp.delete(eq)
        for body in [b for b in sp.bodies if b.name and _is_free_or_mocap(b)]:
            sp.delete(body)
        for item in [*sp.keys, *sp.actuators, *sp.sensors, *sp.tendons]:
            sp.delete(item)
        keep = set(franka.arm_joints)
        for joint in list(sp.joints):
            if joint.name in franka.finger_joints:
                # Fingers slide along their body's +y (left) / -y (right) axis; freeze them open.
                body = joint.parent
                axis = np.asarray(joint.axis, dtype=float)
                body.pos = list(np.asarray(body.pos) + axis * franka.finger_open_width / 2)
                sp.delete(joint)
            elif joint.name not in keep:
                sp.delete(joint)
        self._reduced = sp
        self._compiled: dict[int, mujoco.MjModel] = {}  # compiled IK models by obstacle count

    def build(self, obstacles: Sequence[ObstacleLike] = ()) -> mujoco.MjModel:
        """The IK model: the reduced scene plus one static cylinder or box per obstacle and a (disabled-until-grasp)
        carried-bottle cylinder on the hand.

        Compiling the reduced kitchen costs ~0.2 s, every episode: instead one model per obstacle count is
        compiled, once, with that many obstacle geoms (``ik_obstacle/i``), and each episode gets a copy (a memory
        copy) whose geom i is shaped as obstacle i. A geom's type, size and bounds are model fields that the IK's
        distance queries read at run time, so the copy is the model a compile of these obstacles makes, geom ids
        included (the IK's collision pairs and their order depend on the ids)."""
        model = self._compiled.get(len(obstacles))
        if model is None:
            model = self._compiled[len(obstacles)] = self._compile(len(obstacles))
        model = copy.copy(model)
        for i, ob in enumerate(obstacles):
            shape_obstacle(model, model.geom(f"{OBSTACLE_PREFIX}{i}").id, ob)
        return model

    def _compile(self, obstacle_count: int) -> mujoco.MjModel:
        sp = self._reduced.copy()
        for i in range(obstacle_count):  # shaped by `build`
            g = sp.worldbody.add_geom()
            g.name = f"{OBSTACLE_PREFIX}{i}"
            g.type = mujoco.mjtGeom.mjGEOM_CYLINDER
            g.size = [0.01, 0.01, 0.0]
            g.contype, g.conaffinity = 0, 1
        hand = sp.body(self.franka.hand_body)
        g = hand.add_geom()
        g.name = CARRIED_GEOM
        g.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        g.size = [0.035, 0.1, 0.0]
        g.contype, g.conaffinity = 1, 0
        g.mass = 0.0
        g.density = 0.0
        model = sp.compile()
        if model.nv != len(self.franka.arm_joints):
            raise RuntimeError(f"IK model has {model.nv} dofs, expected {len(self.franka.arm_joints)}")
        return model


def shape_obstacle(model: mujoco.MjModel, geom: int, ob: ObstacleLike) -> None:
    """Make world geom `geom` of an IK model the static prism of `ob` (a vertical cylinder, or a box turned by its
    yaw about z), set as compiling it would: type, size, pose, bounding sphere and box, and contacts on."""
    half = max((ob.top_z - ob.bottom_z) / 2, 0.005)
    if ob.half_extents_xy is not None:
        size = [float(ob.half_extents_xy[0]), float(ob.half_extents_xy[1]), half]
        model.geom_type[geom] = mujoco.mjtGeom.mjGEOM_BOX
        model.geom_quat[geom] = [np.cos(ob.yaw / 2), 0.0, 0.0, np.sin(ob.yaw / 2)]
        model.geom_rbound[geom] = np.linalg.norm(size)
        model.geom_aabb[geom] = [0.0, 0.0, 0.0, *size]
    else:
        size = [float(ob.radius), half, 0.0]
        model.geom_type[geom] = mujoco.mjtGeom.mjGEOM_CYLINDER
        model.geom_quat[geom] = [1.0, 0.0, 0.0, 0.0]
        model.geom_rbound[geom] = np.hypot(size[0], size[1])
        model.geom_aabb[geom] = [0.0, 0.0, 0.0, size[0], size[0], size[1]]
    model.geom_size[geom] = size
    model.geom_pos[geom] = [float(ob.centre_xy[0]), float(ob.centre_xy[1]), float(ob.bottom_z + half)]
    # How the kinematics places the geom. The copied geom was compiled at the world's origin, and a compile marks
    # a geom at its body's frame so that its position is never read again: mark it as a compile of this pose does
    # (off the body's frame; turned, or only shifted).
    turned = bool(np.any(model.geom_quat[geom, 1:]))
    frame = mujoco.mjtSameFrame
    model.geom_sameframe[geom] = frame.mjSAMEFRAME_NONE if turned else frame.mjSAMEFRAME_BODYROT
    model.geom_contype[geom], model.geom_conaffinity[geom] = 0, 1


def move_obstacle(model: mujoco.MjModel, index: int, centre_xy: np.ndarray) -> None:
    """Move obstacle `index` of an IK model built by `IKModelBuilder.build` to `centre_xy` (world m), in place:
    a part of the container that moved after the model was built (`shape_obstacle` made the geom one whose
    position the kinematics reads)."""
    g = model.geom(f"{OBSTACLE_PREFIX}{index}").id
    model.geom_pos[g, :2] = np.asarray(centre_xy, dtype=float)[:2]


# Builders per (spec object, franka, finger width). The entry keeps its spec alive, so the id cannot be reused.
_BUILDERS: dict[tuple[int, FrankaSpec, float], tuple[mujoco.MjSpec, IKModelBuilder]] = {}


def ik_model_builder(spec: mujoco.MjSpec, franka: FrankaSpec) -> IKModelBuilder:
    """The cached builder of a spec that is not modified afterwards (e.g. ``sim.scene.robot_spec``, shared by
    every reset in a process); a new spec object gets a new builder."""
    key = (id(spec), franka)
    entry = _BUILDERS.get(key)
    if entry is None or entry[0] is not spec:
        entry = (spec, IKModelBuilder(spec, franka))
        _BUILDERS[key] = entry
    return entry[1]


def build_ik_model(spec: mujoco.MjSpec, franka: FrankaSpec,
                   obstacles: Sequence[ObstacleLike] = ()) -> mujoco.MjModel:
    """Compile the reduced IK model from a copy of ``spec`` (uncached; see :class:`IKModelBuilder`)."""
    return IKModelBuilder(spec, franka).build(obstacles)
