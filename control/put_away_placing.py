"""Where a held tool goes at the put-away's release, for one set of targets: the heading it is released along,
the poses over the container, at the release and of the retreat, the release's dip, and the carry height over
what the tool sweeps past. Pure geometry of the targets and the motion parameters (no robot, no IK).

World frame z up, metres, radians; tool frame as in `control.put_away`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mink
import numpy as np

from control.motion import signed_yaw
from control.put_away_types import PutAwayMotionParams, PutAwayTargets, segment_distance, top_down_rotation

PITCH_STEPS = 15  # release pitches tried, up to `release_pitch`


def pitched(rotation: mink.SO3, along: np.ndarray, pitch: float) -> mink.SO3:
    """A top-down tool orientation turned about its closing (y) axis so that the held tool's direction `along`
    (horizontal, (2,)) points `pitch` rad below the horizontal."""
    m = rotation.as_matrix()
    d = np.array([*along, 0.0]) / np.linalg.norm(along)
    sign = float(np.sign(np.dot(m[:, 0], d))) or 1.0
    x = sign * (math.cos(pitch) * d + math.sin(pitch) * np.array([0.0, 0.0, -1.0]))
    return mink.SO3.from_matrix(np.column_stack([x, m[:, 1], np.cross(x, m[:, 1])]))


@dataclass(frozen=True)
class Placing:
    """The release geometry of `targets` for a robot whose base stands at `base` (world, m)."""

    targets: PutAwayTargets
    params: PutAwayMotionParams
    base: np.ndarray

    def site_height(self) -> float:
        """Height of the tool site above the handle's top at the grasp: the fingers' lowest pads at the handle's
        mid-height (+ `tip_pad_above_middle`), where a round handle's sides face the pads (gripped higher, the
        squeeze pushes it down out of the fingers), their tips at least `fingertip_clearance` above the counter
        (a thin handle lying on the counter is then gripped a little above its middle)."""
        t, p = self.targets, self.params
        wanted = 0.5 * (t.grasp_centre[2] + t.tool_bottom_z) + p.tip_pad_above_middle
        lowest = t.tool_bottom_z + p.fingertip_clearance + p.tip_pad_radius
        return max(wanted, lowest) + p.tip_pad_depth - t.grasp_centre[2]

    def place_direction(self, yaw: float) -> np.ndarray:
        """Horizontal unit vector along which the tool lies at the release: the robot base -> container
        direction (the held handle on the robot's side) turned by `yaw` (rad)."""
        d = np.asarray(self.targets.opening_centre[:2]) - self.base[:2]
        d = d / np.linalg.norm(d)
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])

    def release_segment(self, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The released tool's footprint as a segment (far end, handle end) for a heading `axis`."""
        t, p = self.targets, self.params
        # the working part's centre over the opening's centre (a hammer's head sinks deepest there; released with
        # its far end at the far wall, a block head lay across a bowl's rim), or further in until the grasp is
        # grasp_inset inside the near rim (a spatula's centre of mass lies 2-3 cm behind the grasp, in its
        # handle: released with its head centred over a small bowl, it tipped out over the near rim), the far
        # end no nearer the far wall than far_end_inset
        centred = t.reach - t.working_along
        grasp_inside = t.reach - (t.opening_radius - p.grasp_inset)
        beyond = min(max(centred, grasp_inside), t.opening_radius - p.far_end_inset)
        far_end = np.asarray(t.opening_centre[:2]) + beyond * axis
        return far_end, far_end - (t.reach + t.tail) * axis

    def clear_of_handle(self, axis: np.ndarray) -> bool:
        """Whether the released tool along `axis` lies clear of every `keep_clear` footprint."""
        a, b = self.release_segment(axis)
        for x, y, radius in self.targets.keep_clear:
            if segment_distance(np.array([x, y]), a, b) < radius + self.params.keep_clear_margin:
                return False
        return True

    def poses(self, closing_sign: float, place_axis: np.ndarray, grasp_z: float
                     ) -> tuple[float, mink.SE3, mink.SE3, mink.SE3]:
        """The carry height and the poses over the container, at the release and of the retreat, for the tool
        gripped with the site at `grasp_z` and released along `place_axis`."""
        t, p = self.targets, self.params
        # carried: the tool's lowest point lift_clearance above the tallest thing it passes over
        tool_depth = grasp_z - t.tool_bottom_z  # site above the tool's lowest point
        rim_z = float(t.opening_centre[2])
        far_end, _ = self.release_segment(place_axis)
        hand_xy = far_end - t.reach * place_axis
        carry_z = max(self.swept_top(hand_xy, place_axis), rim_z) + p.lift_clearance + tool_depth
        # the handle's axis turns from `axis` to `place_axis`: the fingers turn with it
        turn = signed_yaw(np.array([*t.axis, 0.0]), np.array([*place_axis, 0.0]))
        c, s = math.cos(turn), math.sin(turn)
        closing_now = closing_sign * np.array([c * t.closing[0] - s * t.closing[1], s * t.closing[0] + c * t.closing[1]])
        place_rot = top_down_rotation(closing_now)
        release_z = rim_z + p.release_clearance + tool_depth
        pitch = self.release_pitch(float(np.linalg.norm(far_end - np.asarray(t.opening_centre[:2]))))
        over = mink.SE3.from_rotation_and_translation(place_rot, np.array([*hand_xy, carry_z]))
        release = mink.SE3.from_rotation_and_translation(pitched(place_rot, place_axis, pitch),
                                                         np.array([*hand_xy, release_z]))
        retreat = mink.SE3.from_rotation_and_translation(place_rot, np.array([*hand_xy, release_z + p.retreat_lift]))
        return carry_z, over, release, retreat

    def release_pitch(self, far_end_radius: float) -> float:
        """How far (rad, at most `release_pitch`) the held tool's far end dips below the horizontal at the
        release: a heavy head then falls less far (a hammer dropped level from above a pan's rim knocked the pan away); only a
        tool whose targets say `dips` (a compact heavy head: the scene's `put_away.dipping_tools`). The far end
        stays inside the cone from the rim down to the floor's centre (`floor_clearance` above the counter),
        which every bowl and pan contains: a bowl's wall curves in below its rim."""
        t, p = self.targets, self.params
        if not t.dips:
            return 0.0  # a blade or a broad head: level (a spatula's, dipped, slid out of a bowl)
        depth = float(t.opening_centre[2]) - (t.tool_bottom_z + p.floor_clearance)
        best = 0.0
        for k in range(1, PITCH_STEPS + 1):
            pitch = p.release_pitch * k / PITCH_STEPS
            radius = far_end_radius - t.reach * (1.0 - math.cos(pitch))
            below_rim = t.reach * math.sin(pitch) - p.release_clearance
            if below_rim > depth * (1.0 - max(radius, 0.0) / t.opening_radius):
                break
            best = pitch
        return best

    def swept_top(self, hand_xy: np.ndarray, place_axis: np.ndarray) -> float:
        """The top (m) of the highest obstacle the carried tool passes near on the transport from above the
        grasp to the hand at `hand_xy` with the tool along `place_axis` (the hand moving straight, the tool's
        heading turning evenly: `LinearMotion`), or -inf."""
        t, p = self.targets, self.params
        start = np.asarray(t.grasp_centre[:2], dtype=float)
        turn = signed_yaw(np.array([*t.axis, 0.0]), np.array([*place_axis, 0.0]))
        top = -np.inf
        for k in range(p.sweep_samples + 1):
            f = k / p.sweep_samples
            c, s = math.cos(f * turn), math.sin(f * turn)
            axis = np.array([c * t.axis[0] - s * t.axis[1], s * t.axis[0] + c * t.axis[1]])
            hand = start + f * (np.asarray(hand_xy) - start)
            a, b = hand + t.reach * axis, hand - t.tail * axis
            for x, y, radius, obstacle_top in t.passing:
                if segment_distance(np.array([x, y]), a, b) < radius + p.sweep_margin:
                    top = max(top, obstacle_top)
        return top

    def headings(self) -> list[tuple[float, np.ndarray]]:
        """The release headings (yaw, axis) to try, least turn of the held tool first (its far end swings
        through the turn while it is carried), those across the container's handle left out."""
        axes = [(yaw, self.place_direction(yaw)) for yaw in self.params.place_yaws]
        axes.sort(key=lambda ya: abs(signed_yaw(np.array([*self.targets.axis, 0.0]), np.array([*ya[1], 0.0]))))
        return [(yaw, axis) for yaw, axis in axes if self.clear_of_handle(axis)]
