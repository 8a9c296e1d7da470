"""mink's collision-avoidance limit with a tighter cull for pairs in which one geom is a box, and only the rows
that constrain anything.

mink skips a geom pair before its narrow phase (`mujoco.mj_geomDistance`) when the two bounding spheres are
farther apart than the detection distance. The kitchen's obstacles are mostly boxes (the counter, the cabinets,
the containers' wall boxes) whose bounding spheres are far larger than they are thin: of the ~80 pairs that pass
mink's sphere test in a typical step, about 5 are within the detection distance. Here a pair that holds a box
is also skipped when the other geom's bounding sphere is farther than the detection distance from the box
itself. That distance never exceeds the geoms' true distance, so only pairs that would give no constraint are
skipped. mink also gives every one of the ~750 pairs a row, `G = 0, h = inf` for those out of range; here the QP
gets the others only, in mink's order: the same feasible set, the same solution.

The cull's survivors are also reused from one step to the next: culled with the detection distance enlarged by
`REUSE_SLACK`, they hold every pair within the detection distance for as long as no point of a moving geom has
moved farther than the slack since (the obstacles stand still), and the narrow phase picks the rows from them.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np
from mink.limits.collision_avoidance_limit import compute_contact_normal_jacobian


# m a moving geom's points may travel before the cull's survivors are made again (a tool moving at 0.25 m/s
# covers 5 mm a control step; each extra survivor costs one narrow phase)
REUSE_SLACK = 0.02


class BoxCulledCollisionLimit(mink.CollisionAvoidanceLimit):
    """`mink.CollisionAvoidanceLimit` whose broadphase also tests bounding spheres against boxes."""

    def _init_broadphase(self, model: mujoco.MjModel) -> None:
        super()._init_broadphase(model)
        pairs = np.array(self.geom_id_pairs, dtype=int).reshape(-1, 2)
        in_pairs = np.unique(pairs)
        self._moving = in_pairs[model.body_weldid[model.geom_bodyid[in_pairs]] != 0]  # not welded to the world
        self._moving_rbound = model.geom_rbound[self._moving].copy()
        self._reusable: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # moving xpos, xmat; survivors
        self.culls = 0  # how many times the survivors were made (the rest of the steps reused them)
        is_box = model.geom_type == mujoco.mjtGeom.mjGEOM_BOX
        g1, g2 = pairs[:, 0], pairs[:, 1]
        # The box side of each pair (the larger one when both are boxes), -1 where neither is one.
        first = is_box[g1] & (~is_box[g2] | (model.geom_rbound[g1] >= model.geom_rbound[g2]))
        box = np.where(first, g1, np.where(is_box[g2], g2, -1))
        other = np.where(first, g2, g1)
        bounded = model.geom_rbound[other] > 0.0  # a plane or height field (rbound 0) is never culled here
        self._box_pair = (box >= 0) & bounded
        self._box_geom = box
        self._box_other = other
        self._box_half = model.geom_size[np.maximum(box, 0)].copy()  # half extents (m) in the box's frame
        self._box_other_radius = model.geom_rbound[other].copy()

    def _broadphase_survivors(self, data: mujoco.MjData) -> np.ndarray:
        survivors = super()._broadphase_survivors(data)
        boxed_at = np.flatnonzero(self._box_pair[survivors])
        if not boxed_at.size:
            return survivors
        boxed = survivors[boxed_at]
        box, other = self._box_geom[boxed], self._box_other[boxed]
        offset = data.geom_xpos[other] - data.geom_xpos[box]  # world frame
        local = (offset[:, None, :] @ data.geom_xmat[box].reshape(-1, 3, 3))[:, 0]  # the box's frame
        outside = np.maximum(np.abs(local) - self._box_half[boxed], 0.0)
        reach = self._box_other_radius[boxed] + self.collision_detection_distance
        far = (outside * outside).sum(axis=1) > reach * reach
        if not far.any():
            return survivors
        keep = np.ones(len(survivors), dtype=bool)
        keep[boxed_at[far]] = False
        return survivors[keep]

    def _reused_survivors(self, data: mujoco.MjData) -> np.ndarray:
        """Sorted pair indices holding every pair within the detection distance now: the survivors culled at the
        detection distance plus `REUSE_SLACK`, made again once a moving geom's point may have moved farther (its
        centre's displacement plus its bounding radius times the Frobenius norm of its rotation's change bounds
        the displacement of each of its points)."""
        xpos, xmat = data.geom_xpos[self._moving], data.geom_xmat[self._moving]
        if self._reusable is not None:
            xpos0, xmat0, survivors = self._reusable
            moved = np.sqrt(((xpos - xpos0) ** 2).sum(axis=1)) + self._moving_rbound * np.sqrt(
                ((xmat - xmat0) ** 2).sum(axis=1))
            if moved.max(initial=0.0) <= REUSE_SLACK:
                return survivors
        detection = self.collision_detection_distance
        self.collision_detection_distance = detection + REUSE_SLACK  # both culls read it as their margin
        try:
            survivors = np.sort(self._broadphase_survivors(data))
        finally:
            self.collision_detection_distance = detection
        self._reusable = (xpos.copy(), xmat.copy(), survivors)
        self.culls += 1
        return survivors

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> mink.Constraint:
        """mink's rows (G dq <= h, the velocity damper on each pair's gap) for the pairs within the detection
        distance, in the order of `geom_id_pairs`; inactive when there are none."""
        model, data = self.model, configuration.data
        if self.broadphase and self.max_num_contacts >= self.broadphase_min_pairs:
            candidates = self._reused_survivors(data)
        else:
            candidates = range(self.max_num_contacts)
        distmax, min_dist = self.collision_detection_distance, self.minimum_distance_from_collisions
        rows, bounds = [], []
        for idx in candidates:
            geom1, geom2 = self.geom_id_pairs[idx]
            dist = mujoco.mj_geomDistance(model, data, geom1, geom2, distmax, self._fromto)
            if abs(dist - distmax) < 1e-12:  # out of range: mink's row would be 0 <= inf
                continue
            row = compute_contact_normal_jacobian(model, data, geom1, geom2, self._fromto, self._normal,
                                                  self._jac1, self._jac2)
            gap = self.gain * (dist - min_dist) / dt if dist > min_dist else 0.0
            bounds.append(gap + self.bound_relaxation)
            rows.append(-row if dist >= 0 else row)
        if not rows:
            return mink.Constraint()
        return mink.Constraint(G=np.array(rows), h=np.array(bounds))
