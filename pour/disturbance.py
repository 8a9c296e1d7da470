"""Disturbances for testing how much the episode survives, applied after its first perception or later.

    run_demo.py --disturb container_shift --disturb-strength 0.05     # the container moves 5 cm after the first look
    run_demo.py --disturb bottle_shift --disturb-strength 0.03 --disturb-at approach   # as the arm sets off

Each is seeded from the episode's seed (its own stream, so the scene and everything else stay the same), named
in the episode record and drawn in the recording:

    container_shift  the target container slides `strength` m across the counter (a free spot, random direction)
    bottle_shift     the bottle (with its liquid) slides `strength` m
    depth_noise      every depth image the perception sees gets Gaussian noise of `strength` m per pixel
    camera_offset    the scene camera's pose the perception believes is off by `strength` m (a random direction):
                     a calibration error, which looking again with that camera does not remove (the wrist
                     camera, placed by the arm's own kinematics, does not share it)

When (`DisturbanceMoment`, the shifts only; noise and offsets act on every look): `first_look` right after the
first perception (a look before the grasp sees it), `approach` as the arm sets off towards the bottle (after
every scene-camera look before the grasp: the wrist camera's look at the approach, or a failed grasp and a new
look, recover), `lift` as the held bottle is lifted
(the container moves: only the look before the pour recovers).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the CLI reads the kinds before anything loads MuJoCo
    from sim import Frame, KitchenSim

SETTLE_TIME = 0.2  # s of physics after a shift, so that the moved object stands at rest before the next look


class DisturbanceKind(str, enum.Enum):
    NONE = "none"
    CONTAINER_SHIFT = "container_shift"
    BOTTLE_SHIFT = "bottle_shift"
    DEPTH_NOISE = "depth_noise"
    CAMERA_OFFSET = "camera_offset"

    def __str__(self) -> str:
        return self.value


class DisturbanceMoment(str, enum.Enum):
    """When a shift happens: after the first look, or as the sequencer phase of that name begins."""

    FIRST_LOOK = "first_look"
    APPROACH = "approach"
    LIFT = "lift"

    def __str__(self) -> str:
        return self.value


SHIFTS = (DisturbanceKind.CONTAINER_SHIFT, DisturbanceKind.BOTTLE_SHIFT)


@dataclass(frozen=True)
class Disturbance:
    """A disturbance of one kind and strength (m), drawn for one episode, happening `at` a moment."""

    kind: DisturbanceKind = DisturbanceKind.NONE
    strength: float = 0.0  # m: the shift's distance, the noise's standard deviation, the camera's offset
    at: DisturbanceMoment = DisturbanceMoment.FIRST_LOOK

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", DisturbanceKind(self.kind))
        object.__setattr__(self, "at", DisturbanceMoment(self.at))
        if self.at is not DisturbanceMoment.FIRST_LOOK and self.kind not in SHIFTS:
            raise ValueError(f"{self.kind.value} acts on every look; a moment (--disturb-at {self.at.value}) is for "
                             f"the shifts ({', '.join(k.value for k in SHIFTS)}) only")
        if not np.isfinite(self.strength) or self.strength < 0:
            raise ValueError(f"disturbance strength must be a distance >= 0 m, got {self.strength!r}")

    @property
    def active(self) -> bool:
        return self.kind is not DisturbanceKind.NONE and self.strength > 0

    def rng(self, seed: int) -> np.random.Generator:
        """The episode's own stream for this disturbance (the scene's draws are untouched)."""
        return np.random.default_rng([seed, 0xD157, list(DisturbanceKind).index(self.kind)])


@dataclass(frozen=True)
class AppliedDisturbance:
    """What a disturbance did in one episode (for the record and the recording)."""

    kind: DisturbanceKind
    strength: float
    moved_object: str | None = None  # the scene object that was shifted
    offset_m: tuple[float, ...] | None = None  # the shift (world dx, dy) or the camera's believed offset (xyz)
    note: str = ""
    origin_m: tuple[float, ...] | None = None  # where the offset starts: the object's old base, the true camera
    at: DisturbanceMoment = DisturbanceMoment.FIRST_LOOK
    time_s: float | None = None  # simulated time the shift happened at (None: not yet, or not a shift)
    applied: bool = True  # False: it came due and could not be applied (no free spot): the episode ran undisturbed

    def to_dict(self) -> dict:
        return {"kind": self.kind.value, "strength_m": self.strength, "applied": self.applied,
                "moved_object": self.moved_object,
                "offset_m": None if self.offset_m is None else [round(v, 4) for v in self.offset_m],
                "note": self.note, "at": self.at.value,
                "time_s": None if self.time_s is None else round(self.time_s, 3)}


class DisturbanceRun:
    """One episode's disturbance: `disturb_scene` once at its moment (`due` says when), `perceived` on every
    frame the perception is given."""

    def __init__(self, disturbance: Disturbance, seed: int) -> None:
        self.disturbance = disturbance
        self._rng = disturbance.rng(seed)
        kind = disturbance.kind
        self._camera_offset = None
        self._done = False
        if disturbance.active and kind is DisturbanceKind.CAMERA_OFFSET:
            direction = self._rng.normal(size=3)
            self._camera_offset = disturbance.strength * direction / np.linalg.norm(direction)
        self.applied = AppliedDisturbance(kind, disturbance.strength,
                                          offset_m=None if self._camera_offset is None
                                          else tuple(float(v) for v in self._camera_offset), at=disturbance.at)

    def due(self, moment: DisturbanceMoment | str) -> bool:
        """Whether the scene is to be disturbed at `moment` (a moment's or a phase's name): the first time it
        comes only (a retried approach is not disturbed again)."""
        return self.disturbance.active and not self._done and self.disturbance.at.value == str(moment)

    def disturb_scene(self, sim: KitchenSim) -> AppliedDisturbance:
        """Shift the container or the bottle (the shifts; other kinds change only what is perceived)."""
        d = self.disturbance
        self._done = True
        if d.active and d.kind is DisturbanceKind.CAMERA_OFFSET:
            origin = sim.camera_pose(sim.config.camera.name)[:3, 3]
            self.applied = replace(self.applied, origin_m=tuple(float(v) for v in origin))
        if not d.active or d.kind not in SHIFTS:
            return self.applied
        role = "target" if d.kind is DisturbanceKind.CONTAINER_SHIFT else "source"
        name = sim.object(role).name
        self.applied = replace(self.applied, origin_m=tuple(float(v) for v in sim.object_pose(role)[0]),
                               time_s=float(sim.data.time))
        offset = sim.shift_object(role, d.strength, self._rng)
        if offset is None:
            self.applied = replace(self.applied, moved_object=name, applied=False,
                                   note="no free spot at that distance: not moved")
            return self.applied
        sim.step(int(round(SETTLE_TIME / sim.model.opt.timestep)))
        self.applied = replace(self.applied, moved_object=name, offset_m=tuple(float(v) for v in offset))
        return self.applied

    def perceived(self, frame: Frame, hand_camera: bool = False) -> Frame:
        """The frame as the perception gets it: noisy depth, or the camera pose it believes (the scene camera's
        only: a `hand_camera` frame gets the noise but keeps its pose)."""
        d = self.disturbance
        if not d.active:
            return frame
        if d.kind is DisturbanceKind.DEPTH_NOISE and frame.depth is not None:
            noise = self._rng.normal(0.0, d.strength, size=frame.depth.shape).astype(np.float32)
            return replace(frame, depth=np.where(frame.depth > 0, frame.depth + noise, frame.depth))
        if d.kind is DisturbanceKind.CAMERA_OFFSET and not hand_camera:
            pose = frame.world_from_camera.copy()
            pose[:3, 3] += self._camera_offset
            return replace(frame, world_from_camera=pose)
        return frame
