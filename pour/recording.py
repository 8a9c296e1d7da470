"""Rerun recordings of pick-and-pour episodes: one `.rrd` per episode with a default blueprint (pour/blueprint.py),
streamed by an `EpisodeRecorder` (pour/recorder.py) as the episode runs; this module draws the episode's steps.

Entity layout (Rerun's world is z-up, metres; quaternions converted from MuJoCo's w,x,y,z to Rerun's x,y,z,w at
the edge):

    world/scene/robot/link3, world/scene/bottle/body, world/scene/kitchen/counters/...   the model, named from the
                                  MJCF (pour/scene_entities.py): shapes static in their body's frame, each body's
                                  pose static when welded to the world, else logged whenever it moves
    world/liquid                  the liquid particles
    world/camera, world/wrist_camera   the scene and wrist cameras' poses and pinholes (MuJoCo camera axes = RUB)
    world/affordance_points/<body>     back-projected affordance pixels of each perceived object (depth edges
                                  dropped), coloured by affordance class, named after the scene body it is
                                  (`world/scene/<body>`)
    world/targets/...             grasp pose, bottle mouth, pour point, container opening, obstacles/<body>
    world/disturbance/...         a shift's arrow (at the moved object's rim) and the object's old pose (wireframe)
    world/tool_trajectory/segment_N  the tool frame's path, one stretch per flush of the state buffer
    camera/rgb (JPEG), camera/rgb/detections, camera/affordance_pred, camera/affordance_gt, camera/depth (PNG,
    mm), camera/look; wrist/rgb, wrist/depth, wrist/look; legend
    metrics/*, robot/*, control/* time series (each names its unit); log/phases text log; log/outcome
Timeline: `sim_time` (seconds of simulated time).

Each image is stored once, compressed by Rerun's own encoders (RGB as JPEG, depth as 16-bit PNG in mm); the 3D
camera frustums carry no image. Every perception result names its look (pour/recorder.py) and is cleared when a
later look replaces it, when its object moves, or, for the container's points and the pour point, when the tilt
begins. The camera images stay until the next look of their camera: they are what the network saw.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr

from perception.geometry import PerceivedObject, backproject
from pour.blueprint import WorkspaceFraming
from pour.recorded_robot import RecordedRobot
from pour.recorder import EpisodeRecorder, Look, package_versions, xyzw
from pour.scene_entities import body_slug, visual_parts
from scenes.iit_aff import OBJECT_CLASSES, OBJECT_ID

if TYPE_CHECKING:
    from perception.geometry import TaskTargets
    from pour.perception import PerceptionResult
    from sim import Frame

__all__ = ["EpisodeRecorder", "RecordedRobot", "Look", "package_versions", "start_episode_recording",
           "log_perception", "log_targets", "log_wrist_frame", "log_wrist_bottle", "log_pour_target",
           "record_disturbance"]

# Mask pixels whose 3x3 depth neighbourhood spans more than this (m) are dropped from the recorded affordance points
# (object edges would land on the stove behind the bottle and outside the pan rim). The task targets keep every
# pixel: filtering them too moved the pour point 0.4-0.8 mm away from the container's true centre.
EDGE_DEPTH_SPAN = 0.02
JPEG_QUALITY = 90
WRIST_DEPTH_RANGE = (0.05, 1.0)  # m: the wrist camera's depth colour map (the hand to the counter below it)
MM_PER_M = 1000.0  # depth images are stored as 16-bit millimetres
DEPTH_MARGIN = (0.1, 0.15)  # m nearer than the nearest and farther than the farthest object pixel: the depth map
OBSTACLE_COLOR = (255, 140, 0)
POUR_POINT_COLOR = (255, 0, 255)
DISTURBANCE_COLOR = (0, 230, 255)  # the disturbance arrow: no other entity is cyan
GHOST_COLOR = (235, 235, 235, 160)
# Detection boxes: one colour per IIT-AFF object class (index = class id; tab10 and its light shades).
OBJECT_COLORS = ((200, 200, 200), (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
                 (23, 190, 207), (140, 86, 75), (227, 119, 194), (188, 189, 34), (255, 187, 120))


def depth_edges(depth: np.ndarray, max_span: float = EDGE_DEPTH_SPAN) -> np.ndarray:
    """HxW bool: the pixels whose 3x3 neighbourhood's depths (m) span more than `max_span` (m).

    A mask's pixels on a depth discontinuity (a silhouette against the counter behind it, a rim against the floor
    inside) back-project between the two surfaces or onto the far one. Image borders count their inside
    neighbours only.
    """
    d = np.asarray(depth, dtype=np.float32)
    padded = np.pad(d, 1, mode="edge")
    h, w = d.shape
    windows = np.stack([padded[r:r + h, c:c + w] for r in range(3) for c in range(3)])
    return (windows.max(axis=0) - windows.min(axis=0)) > max_span


def affordance_points(frame: Frame, obj: PerceivedObject, on_surface: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, 3, m) of a perceived object's affordance pixels where `on_surface` (HxW bool, off depth
    edges), and their affordance ids (N,)."""
    points, ids = [np.zeros((0, 3))], [np.zeros(0, dtype=np.int64)]
    for aff in np.unique(obj.affordance[obj.mask]):
        if aff == 0:
            continue
        pts = backproject(obj.region(int(aff)) & on_surface, frame.depth, frame.intrinsics, frame.world_from_camera)
        points.append(pts)
        ids.append(np.full(len(pts), aff, dtype=np.int64))
    return np.concatenate(points), np.concatenate(ids)


def scene_bodies(frame: Frame, objects: Sequence[PerceivedObject]) -> list[str | None]:
    """The scene body each perceived object is: the ground-truth instance its mask overlaps most (None without
    labels or overlap). Names the recorded results as the scene names the body, and tells when it moves."""
    if frame.labels is None:
        return [None] * len(objects)
    out: list[str | None] = []
    for obj in objects:
        ids = frame.labels.instance_map[obj.mask]
        ids = ids[ids > 0]
        out.append(frame.labels.instance_names[int(np.bincount(ids).argmax()) - 1] if ids.size else None)
    return out


def entity_names(objects: Sequence[PerceivedObject], bodies: Sequence[str | None]) -> list[str]:
    """Entity names of perceived objects: their scene body's (`body_slug`), else the class name, numbered from
    the second object of a name on."""
    out: list[str] = []
    for obj, body in zip(objects, bodies):
        base = body_slug(body) if body else OBJECT_CLASSES[obj.class_id]
        name, k = base, 1
        while name in out:
            name, k = f"{base}_{k}", k + 1
        out.append(name)
    return out


def horizontal_ring(centre_xy: np.ndarray, radius: float, z: float, n: int = 48) -> np.ndarray:
    """(n + 1, 3) world points of a closed horizontal circle of `radius` (m) about `centre_xy` at height `z`."""
    a = np.linspace(0, 2 * np.pi, n + 1)
    return np.stack([centre_xy[0] + radius * np.cos(a), centre_xy[1] + radius * np.sin(a), np.full_like(a, z)], 1)


def jpeg(rgb: np.ndarray) -> rr.EncodedImage:
    """An RGB image as Rerun's own JPEG encoding of it."""
    return rr.Image(rgb).compress(jpeg_quality=JPEG_QUALITY)


def png_depth(depth: np.ndarray, depth_range: tuple[float, float]) -> rr.EncodedDepthImage:
    """A metric depth image (m) as a 16-bit PNG of millimetres (0: no depth), coloured over `depth_range` (m).

    The viewer reads the colour map's range in the image's own units (mm here), not in metres: a range in metres
    clamps every pixel to the far end of the map."""
    from PIL import Image

    mm = np.clip(np.round(np.nan_to_num(np.asarray(depth, dtype=np.float64)) * MM_PER_M), 0, 65535).astype(np.uint16)
    buf = io.BytesIO()
    Image.fromarray(mm).save(buf, format="PNG")
    return rr.EncodedDepthImage(buf.getvalue(), media_type="image/png", meter=MM_PER_M,
                                depth_range=(depth_range[0] * MM_PER_M, depth_range[1] * MM_PER_M))


def scene_depth_range(frame: Frame) -> tuple[float, float]:
    """The depth colour map's range (m): the task objects' depths with a margin (the kitchen's far walls would
    take most of the colours), or the image's 2nd to 98th percentile without labels."""
    depth = frame.depth
    near = depth[(frame.labels.instance_map > 0) & (depth > 0)] if frame.labels is not None else np.zeros(0)
    if near.size == 0:
        valid = depth[depth > 0]
        return (float(np.percentile(valid, 2)), float(np.percentile(valid, 98))) if valid.size else (0.0, 5.0)
    return max(0.0, float(near.min()) - DEPTH_MARGIN[0]), float(near.max()) + DEPTH_MARGIN[1]


def _look_label(recorder: EpisodeRecorder, path: str, look: Look) -> None:
    """The look's name, written at the top left of its camera's image (the views' titles name no time)."""
    recorder.log_result(path, look, rr.Points2D([[8.0, 12.0]], radii=0.5, colors=[(255, 255, 255)],
                                                labels=[look.describe()], show_labels=True))


# ---------------------------------------------------------------------------------------------- an episode's steps
def start_episode_recording(path, seed: int, perception: str, sim) -> EpisodeRecorder:
    """A recorder streaming to ``path`` with the episode's model, its first state and the blueprint framing its
    bottle and container."""
    recorder = EpisodeRecorder(path, seed, {"perception": perception, "target": sim.scene.target,
                                            "config": sim.config.source_path})
    recorder.set_time(float(sim.data.time))
    particles = [sim.model.body(b).id for b in sim.scene.particle_bodies]
    recorder.log_model(sim.model, sim.data, particles)
    recorder.set_task(sim.object("source").name, sim.object("target").name,
                      {o.name: OBJECT_ID[o.kind] for o in sim.scene.objects})
    points = []
    for role in ("source", "target"):
        body = sim.model.body(sim.object(role).name).id
        points += [sim.data.xpos[body], sim.data.xpos[body] + [0.0, 0.0, body_height(sim.model, body)]]
    recorder.send_layout(WorkspaceFraming.around(np.asarray(points)))
    recorder.log_state(sim.data)
    return recorder


def body_height(model, body: int) -> float:
    """Top of a body's visible geoms above its frame's origin (m, upright body; from the geoms' bounding boxes)."""
    import mujoco

    top = 0.0
    for geoms in visual_parts(model, body).values():
        for g in geoms:
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, model.geom_quat[g])
            corner = np.abs(rot.reshape(3, 3)[2]) @ model.geom_aabb[g, 3:]
            top = max(top, float(model.geom_pos[g, 2] + rot.reshape(3, 3)[2] @ model.geom_aabb[g, :3] + corner))
    return top


def log_perception(recorder: EpisodeRecorder, frame: Frame, objects: Sequence[PerceivedObject],
                   seen: PerceptionResult) -> Look:
    """A look of the scene camera: the camera in 3D, its images, the detections and affordance maps, and each
    object's back-projected affordance points (depth edges dropped), hidden in 3D once that object moves; the
    points of an earlier look that this one did not give again are cleared."""
    look = recorder.begin_look("scene camera", float(frame.time))
    k, pose = frame.intrinsics, frame.world_from_camera
    recorder.log_result("world/camera", look, rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]),
                        rr.Pinhole(focal_length=[k.fx, k.fy], principal_point=[k.cx, k.cy], width=k.width,
                                   height=k.height, camera_xyz=rr.ViewCoordinates.RUB, image_plane_distance=0.15))
    if frame.rgb is not None:
        recorder.log_result("camera/rgb", look, jpeg(frame.rgb))
    recorder.log_result("camera/depth", look, png_depth(frame.depth, scene_depth_range(frame)))
    if frame.labels is not None:
        recorder.log_result("camera/affordance_gt", look, rr.SegmentationImage(frame.labels.affordance_map))
    _look_label(recorder, "camera/look", look)
    classes = np.array([d.class_id for d in seen.detections], dtype=int)
    labels = [f"{OBJECT_CLASSES[int(c)]} {d.score:.2f}" for c, d in zip(classes, seen.detections)]
    recorder.log_result("camera/rgb/detections", look, rr.Boxes2D(
        array=np.array([d.box_xyxy for d in seen.detections], dtype=np.float32).reshape(-1, 4),
        array_format=rr.Box2DFormat.XYXY, labels=labels, radii=1.5, show_labels=True,
        colors=[OBJECT_COLORS[c % len(OBJECT_COLORS)] for c in classes]))
    if seen.affordance_map is not None:
        recorder.log_result("camera/affordance_pred", look, rr.SegmentationImage(seen.affordance_map))
    recorder.log_text(f"{frame.time:6.2f} s  look {look.index} (scene camera): "
                      f"{', '.join(OBJECT_CLASSES[int(c)] for c in classes) or 'nothing'}")
    on_surface = ~depth_edges(frame.depth)
    bodies = scene_bodies(frame, objects)
    fresh = []
    for obj, body, name in zip(objects, bodies, entity_names(objects, bodies)):
        points, ids = affordance_points(frame, obj, on_surface)
        if not len(points):
            continue
        path = recorder.log_result(f"world/affordance_points/{name}", look,
                                   rr.Points3D(points, radii=0.003, class_ids=ids))
        fresh.append(path)
        if body is not None:
            recorder.hide_when_moved(body, [path])
            if body == recorder.target_body:
                recorder.clear_at_pour([path])
    recorder.replace("affordance_points", fresh)
    return look


def log_targets(recorder: EpisodeRecorder, targets: TaskTargets, look: Look | None = None) -> None:
    """The task targets computed from `look` (None: the latest); the bottle's (grasp pose, mouth) are hidden once
    the bottle moves, the container's (pour point, opening) once it moves, and the pour point when the tilt begins; the
    obstacles replace those of the earlier targets."""
    g = targets.grasp
    rotation = np.column_stack([g.closing, np.cross(g.approach, g.closing), g.approach])
    bottle = [recorder.log_result("world/targets/grasp_pose", look, rr.Arrows3D(
                  origins=[g.position] * 3, vectors=(rotation * 0.08).T,
                  colors=[(255, 0, 0), (0, 255, 0), (0, 0, 255)], labels=["grasp_pose", "", ""], show_labels=True)),
              recorder.log_result("world/targets/bottle_mouth", look, rr.Points3D(
                  [targets.bottle.mouth], radii=0.006, colors=[POUR_POINT_COLOR], show_labels=False))]
    recorder.hide_when_moved(recorder.source_body, bottle)
    _log_container(recorder, targets.pour, look)
    log_obstacles(recorder, targets.obstacles, look)


def log_pour_target(recorder: EpisodeRecorder, pour, obstacles, look: Look | None = None) -> None:
    """The look before the pour: a phase-log line, the container's opening and pour point from `look` (None: the
    latest; they replace the earlier ones) and the obstacles the IK uses from now on."""
    recorder.log_text(f"{recorder.time:6.2f} s  container opening at ({pour.centre[0]:.3f}, "
                      f"{pour.centre[1]:.3f}) m")
    _log_container(recorder, pour, look)
    log_obstacles(recorder, obstacles, look)


def _log_container(recorder: EpisodeRecorder, pour, look: Look | None) -> None:
    """The pour point (hidden when the tilt begins: it would cover the bottle's mouth) and the opening."""
    point = recorder.log_result("world/targets/pour_point", look, rr.Points3D(
        [pour.mouth_point], radii=0.006, colors=[POUR_POINT_COLOR], labels=["pour_point"], show_labels=False))
    ring = recorder.log_result("world/targets/container_opening", look, rr.LineStrips3D(
        [horizontal_ring(pour.centre[:2], pour.radius, pour.centre[2])], radii=0.002, colors=[(205, 0, 0)]))
    recorder.hide_when_moved(recorder.target_body, [point, ring])
    recorder.clear_at_pour([point])


def _obstacle_body(recorder: EpisodeRecorder, obstacle) -> str | None:
    """The scene body an obstacle bounds: the nearest (horizontally) task object of its class."""
    best, best_d = None, np.inf
    for name, class_id in recorder.instances.items():
        body = recorder.body_named(name)
        if class_id != int(obstacle.class_id) or body is None:
            continue
        d = float(np.linalg.norm(recorder.body_position(body)[:2] - np.asarray(obstacle.centre_xy)))
        if d < best_d:
            best, best_d = name, d
    return best


def log_obstacles(recorder: EpisodeRecorder, obstacles, look: Look) -> None:
    """The IK's obstacles (``perception.geometry.Obstacle``), one wireframe box or cylinder per entity named
    after the body it bounds (`world/targets/obstacles/<body>[_k]`), hidden once that body moves; those of the
    earlier targets not logged again are cleared. Labels show on hover only (they would cover the targets')."""
    fresh = []
    for o in obstacles:
        body = _obstacle_body(recorder, o)
        base = f"world/targets/obstacles/{body_slug(body) if body else OBJECT_CLASSES[int(o.class_id)]}"
        path, k = base, 1
        while path in fresh:
            path, k = f"{base}_{k}", k + 1
        label = f"obstacle: {OBJECT_CLASSES[int(o.class_id)]}{' (the target)' if o.of_target else ''}"
        centre = [float(o.centre_xy[0]), float(o.centre_xy[1]), (o.bottom_z + o.top_z) / 2]
        if o.half_extents_xy is not None:
            half = [*map(float, o.half_extents_xy), (o.top_z - o.bottom_z) / 2]
            shape = rr.Boxes3D(centers=[centre], half_sizes=[half],
                               rotation_axis_angles=[rr.RotationAxisAngle(axis=[0, 0, 1], radians=float(o.yaw))],
                               colors=[OBSTACLE_COLOR], labels=[label], show_labels=False,
                               fill_mode=rr.components.FillMode.MajorWireframe, radii=0.0015)
        else:
            shape = rr.Cylinders3D(centers=[centre], radii=[float(o.radius)], lengths=[o.top_z - o.bottom_z],
                                   colors=[OBSTACLE_COLOR], labels=[label], show_labels=False,
                                   fill_mode=rr.components.FillMode.MajorWireframe, line_radii=0.0015)
        fresh.append(recorder.log_result(path, look, shape))
        if body is not None:
            recorder.hide_when_moved(body, [path])
    recorder.replace("obstacles", fresh)


def log_wrist_frame(recorder: EpisodeRecorder, frame: Frame) -> Look:
    """A look of the wrist camera: its pose and pinhole in 3D (hidden once the hand moves on), its images in 2D."""
    look = recorder.begin_look("wrist camera", float(frame.time))
    k, pose = frame.intrinsics, frame.world_from_camera
    path = recorder.log_result(
        "world/wrist_camera", look, rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]),
        rr.Pinhole(focal_length=[k.fx, k.fy], principal_point=[k.cx, k.cy], width=k.width, height=k.height,
                   camera_xyz=rr.ViewCoordinates.RUB, image_plane_distance=0.05))
    hand = recorder.camera_body(frame.camera)
    if hand is not None:
        recorder.hide_when_moved(hand, [path], label="hand")
    if frame.rgb is not None:
        recorder.log_result("wrist/rgb", look, jpeg(frame.rgb))
    # the hand's surroundings, not the kitchen's far walls, span the colour map
    recorder.log_result("wrist/depth", look, png_depth(frame.depth, WRIST_DEPTH_RANGE))
    _look_label(recorder, "wrist/look", look)
    return look


def log_wrist_bottle(recorder: EpisodeRecorder, planned, seen, look: Look | None = None) -> None:
    """The bottle as the plan had it and as the wrist camera sees it (`BottleEstimate`s): a phase-log line and, in
    3D, a ring around each body (5 mm outside it, at the base and the shoulder), grey where the plan had it and
    yellow where the wrist camera sees it."""
    shift = float(np.linalg.norm(np.asarray(seen.axis_xy) - np.asarray(planned.axis_xy)))
    recorder.log_text(f"{recorder.time:6.2f} s  wrist camera: bottle {100 * shift:.1f} cm from the plan's")
    rings, colors = [], []
    for b, color in ((planned, (150, 150, 150)), (seen, (255, 200, 0))):
        for z in (b.bottom_z + 0.01, b.shoulder_z):
            rings.append(horizontal_ring(b.axis_xy, b.radius + 0.005, z))
            colors.append(color)
    path = recorder.log_result("world/targets/wrist_look", look, rr.LineStrips3D(rings, colors=colors, radii=0.002))
    recorder.hide_when_moved(recorder.source_body, [path])


def record_disturbance(recorder: EpisodeRecorder, run, sim):
    """Apply the episode's disturbance (`pour.disturbance.DisturbanceRun`) with its settling recorded, and draw
    it: a phase-log line at its time, and for a shift the moved object's old pose (a wireframe ghost) and an
    arrow at its rim from the old place to the new, cleared when the pour begins. Returns what it did."""
    before = {b: (sim.data.xpos[b].copy(), sim.data.xquat[b].copy()) for b in recorder.body_paths}
    t0 = float(sim.data.time)
    applied = run.disturb_scene(RecordedRobot(sim, recorder, sim.config.robot.tool_site))
    recorder.flush_state()
    now = float(sim.data.time)
    recorder.set_time(applied.time_s if applied.time_s is not None else t0)
    what = f" ({applied.moved_object})" if applied.moved_object else ""
    recorder.log_text(f"{recorder.time:6.2f} s  disturbance: {applied.kind.value} {100 * applied.strength:.1f} cm"
                      f"{what}" + (f"; {applied.note}" if applied.note else "")
                      + (f", settled by {now:.2f} s" if now > recorder.time else ""), level="WARN")
    if applied.offset_m is None or applied.origin_m is None:
        recorder.set_time(now)
        return applied
    offset = np.zeros(3)
    offset[:len(applied.offset_m)] = applied.offset_m
    origin = np.asarray(applied.origin_m, dtype=float)
    body = recorder.body_named(applied.moved_object) if applied.moved_object else None
    drawn = []
    if body is not None and body in before:
        position, quat = before[body]
        drawn.append(_ghost(recorder, body, position, quat))
        origin = origin + [0.0, 0.0, body_height(sim.model, body) + 0.01]
    arrow = "world/disturbance/arrow"
    recorder.rec.log(arrow, rr.Arrows3D(origins=[origin], vectors=[offset], colors=[DISTURBANCE_COLOR], radii=0.006,
                                        labels=[f"{applied.moved_object or applied.kind.value} moved "
                                                f"{100 * np.linalg.norm(offset):.1f} cm"], show_labels=True))
    recorder.clear_at_pour(drawn + [arrow])
    recorder.set_time(now)
    return applied


def _ghost(recorder: EpisodeRecorder, body: int, position: np.ndarray, quat_wxyz: np.ndarray) -> str:
    """The body's visual parts at a pose it left, as light wireframes (meshes translucent); returns the path."""
    path = "world/disturbance/old_pose"
    recorder.rec.log(path, rr.Transform3D(translation=position, quaternion=xyzw(quat_wxyz)))
    for part, geoms in visual_parts(recorder.model, body).items():
        recorder.rec.log(f"{path}/{part}", *recorder.shapes.part_archetypes(geoms, ghost=GHOST_COLOR))
    return path
