"""perception.geometry.points: depth pixels to world points, against a synthetic camera and the renderer."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from perception.geometry import backproject
from sim import KitchenSim


@dataclass
class _K:
    fx: float = 500.0
    fy: float = 500.0
    cx: float = 31.5
    cy: float = 23.5


def _downward_view() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(depth with one NaN and one zero pixel, all-true mask, world_from_camera) of a camera at (0.2, -0.1, 1.0)
    looking straight down (-z_cam = -z_world): camera x = world x, y = world y."""
    depth = np.random.default_rng(0).uniform(0.5, 0.9, (48, 64)).astype(np.float32)
    depth[0, 0] = np.nan
    depth[0, 1] = 0.0
    T = np.eye(4)
    T[:3, 3] = [0.2, -0.1, 1.0]
    return depth, np.ones(depth.shape, dtype=bool), T


def test_backproject_drops_pixels_without_valid_depth():
    depth, mask, T = _downward_view()
    assert len(backproject(mask, depth, _K(), T)) == mask.size - 2


def test_backproject_puts_a_pixel_where_the_pinhole_model_sees_it():
    depth, mask, T = _downward_view()
    k, (v, u) = _K(), (10, 20)
    d = float(depth[v, u])
    expected = np.array([0.2 + (u - k.cx) / k.fx * d, -0.1 - (v - k.cy) / k.fy * d, 1.0 - d])
    assert np.min(np.linalg.norm(backproject(mask, depth, k, T) - expected, axis=1)) < 1e-6


def test_a_known_sphere_renders_where_backprojection_puts_it():
    """One liquid sphere (5 mm) put in front of the scene camera at four places (on the optical axis, off it by
    a fraction of a pixel, and towards two corners): the silhouette predicted from `backproject`'s pinhole model
    (rays through pixel centres, principal point ((w-1)/2, (h-1)/2), the frame's world_from_camera) matches the
    rendered one. Their centroids agree within 0.15 px (measured: 0.05 px at most); a principal point at
    (w/2, h/2), half a pixel off, moves them 0.5 px apart."""
    sim = KitchenSim(distractor_count=0)
    sim.reset(0)
    m, d = sim.model, sim.data
    body = m.body(sim.scene.particle_bodies[0]).id
    geom = int(m.body_geomadr[body])
    radius, adr = float(m.geom_size[geom, 0]), int(m.jnt_qposadr[m.body_jntadr[body]])
    k, pose = sim.camera_intrinsics(sim.config.camera.name), sim.camera_pose(sim.config.camera.name)
    for (du, dv), distance in (((0.0, 0.0), 0.12), ((0.3, 0.7), 0.10), ((200.0, 150.0), 0.15),
                               ((-250.0, -180.0), 0.20)):
        # the sphere's centre, `distance` m along the optical axis, seen at pixel (cx + du, cy + dv)
        centre_camera = np.array([du / k.fx * distance, -dv / k.fy * distance, -distance])
        centre = pose[:3, :3] @ centre_camera + pose[:3, 3]
        d.qpos[adr:adr + 7] = [*centre, 1.0, 0.0, 0.0, 0.0]
        mujoco.mj_forward(m, d)
        rendered = sim.render(rgb=False, depth=False).labels.geom_id_map == geom
        # predicted: the pixels near it whose ray (through the pixel centre, unit depth) passes within `radius`
        window = np.zeros_like(rendered)
        u, v = int(round(k.cx + du)), int(round(k.cy + dv))
        window[v - 60:v + 61, u - 60:u + 61] = True
        rays = backproject(window, np.ones(window.shape), k, pose) - pose[:3, 3]
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        to_centre = centre - pose[:3, 3]
        miss = np.linalg.norm(to_centre - (rays @ to_centre)[:, None] * rays, axis=1)
        rows_p, cols_p = (idx[miss < radius] for idx in np.nonzero(window))
        rows_r, cols_r = np.nonzero(rendered)
        assert not (rendered & ~window).any()  # the whole silhouette lies in the window
        assert len(rows_p) > 500 and abs(len(rows_r) / len(rows_p) - 1) < 0.03  # the same size: fx, fy
        offset = (cols_r.mean() - cols_p.mean(), rows_r.mean() - rows_p.mean())
        assert np.all(np.abs(offset) < 0.15), (du, dv, offset)
