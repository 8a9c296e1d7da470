"""The put-away's entities in an episode's Rerun recording (the pour's recorder, looks and phase log, `pour.recording`).

    world/targets/handle_points    the tool's `grasp` points the handle grasp came from (affordance colour)
    world/targets/handle_axis      the handle's axis through the grasp centre, towards the working part
    world/targets/grasp_pose       the tool frame at the grasp (x red, y green: the fingers' closing, z blue: down)
    world/targets/container_opening  the opening's rim (replaced by the second look's when it moved)
    world/targets/placement        the tool's footprint at the release (far end -> handle end) and the release pose

Every one is hidden once its object moves, as the pour's targets are; the phase log (`log/phases`) carries the
phases, the looks and the outcome line.
"""

from __future__ import annotations

import mink
import numpy as np
import rerun as rr

from pour.recorder import EpisodeRecorder, Look
from pour.recording import horizontal_ring
from scenes.iit_aff import AFFORDANCE_COLORS, AFFORDANCE_ID

GRASP_COLOR = AFFORDANCE_COLORS[AFFORDANCE_ID["grasp"]]
PLACEMENT_COLOR = (255, 200, 0)
AXES_LENGTH = 0.06  # m: the drawn pose frames


def _frame(path: str, recorder: EpisodeRecorder, look: Look | None, pose: mink.SE3, label: str) -> str:
    rotation = pose.rotation().as_matrix()
    return recorder.log_result(path, look, rr.Arrows3D(
        origins=[pose.translation()] * 3, vectors=(rotation * AXES_LENGTH).T,
        colors=[(255, 0, 0), (0, 255, 0), (0, 0, 255)], labels=[label, "", ""], show_labels=True))


def log_handle(recorder: EpisodeRecorder, handle_points: np.ndarray, grasp, tool_body: str,
               look: Look | None = None) -> None:
    """The handle's points, its axis and the grasp centre (`perception.handle_grasp.HandleGrasp`), hidden once
    the tool moves."""
    centre = np.asarray(grasp.centre, dtype=float)
    axis = np.array([*grasp.axis, 0.0])
    paths = [recorder.log_result("world/targets/handle_points", look, rr.Points3D(
                 np.asarray(handle_points, dtype=np.float32).reshape(-1, 3), radii=0.002, colors=[GRASP_COLOR])),
             recorder.log_result("world/targets/handle_axis", look, rr.Arrows3D(
                 origins=[centre - grasp.tail * axis], vectors=[(grasp.tail + grasp.reach) * axis],
                 colors=[GRASP_COLOR], radii=0.002, labels=[f"handle {1000 * grasp.width:.0f} mm"],
                 show_labels=True))]
    recorder.hide_when_moved(tool_body, paths)
    recorder.log_text(f"{recorder.time:6.2f} s  handle grasp at ({centre[0]:.3f}, {centre[1]:.3f}, "
                      f"{centre[2]:.3f}) m, {1000 * grasp.width:.0f} mm wide, reach {100 * grasp.reach:.1f} cm")


def log_plan(recorder: EpisodeRecorder, plan, targets, container_body: str | None) -> None:
    """The grasp pose, the container's opening and the placement (the tool's footprint and the hand's pose at
    the release) of a `control.put_away.PutAwayPlan` for `targets`."""
    _frame("world/targets/grasp_pose", recorder, None, plan.grasp, "grasp_pose")
    log_opening(recorder, targets, container_body)
    release = plan.release
    hand = release.translation()
    # the hand's x axis lies along the tool (top_down_rotation: x = y x z, the fingers closing across it)
    along = -release.rotation().as_matrix()[:, 0]
    direction = np.array([*along[:2], 0.0]) / max(float(np.linalg.norm(along[:2])), 1e-9)
    direction *= np.sign(np.dot(direction[:2], np.asarray(targets.opening_centre[:2]) - hand[:2])) or 1.0
    z = float(targets.opening_centre[2])
    footprint = [np.array([*hand[:2], z]) + targets.reach * direction, np.array([*hand[:2], z]) - targets.tail * direction]
    paths = [_frame("world/targets/placement/release_pose", recorder, None, release, "release"),
             recorder.log_result("world/targets/placement/footprint", None, rr.LineStrips3D(
                 [footprint], radii=0.003, colors=[PLACEMENT_COLOR], labels=["placement"], show_labels=True))]
    if container_body is not None:
        recorder.hide_when_moved(container_body, paths)
    recorder.log_text(f"{recorder.time:6.2f} s  placement: release at ({hand[0]:.3f}, {hand[1]:.3f}, {hand[2]:.3f}) m")


def log_opening(recorder: EpisodeRecorder, targets, container_body: str | None, look: Look | None = None) -> None:
    """The container's opening (rim ring) of `targets`, replacing the earlier one."""
    ring = recorder.log_result("world/targets/container_opening", look, rr.LineStrips3D(
        [horizontal_ring(np.asarray(targets.opening_centre[:2]), targets.opening_radius,
                         float(targets.opening_centre[2]))], radii=0.002, colors=[(205, 0, 0)]))
    if container_body is not None:
        recorder.hide_when_moved(container_body, [ring])
