"""The MuJoCo model as Rerun entities: names from the MJCF, one entity per visual part, shaded solid shapes.

Entity names (under ``world/scene``):

    robot/pedestal, robot/link0 ... robot/link7, robot/leftfinger, robot/rightfinger   the Franka (MJCF `panda0_*`)
    <object>[/<part>]            a task object (`bottle/body`, `bottle/neck`, `pan/handle`, `spatula_2/head`, ...)
    kitchen/<body>[/<material>]  the kitchen (`kitchen/counters/counter_marble`, `kitchen/knob_1`, ...)

A body's geoms are grouped into parts: a task object's by the part its geom names carry (`bottle/body/3` is part
`body`), the kitchen's and the robot's by material (or colour). A body with a single part carries its shapes on
its own entity. Each part is one entity holding a batch per shape kind, in the body's frame: boxes, cylinders,
spheres and capsules as solid Rerun primitives, meshes merged into one Mesh3D with per-vertex normals (MuJoCo's
own, rotated into the body frame). Colours are the geom's, or its material's times the mean of its texture (the
viewer gets no textures). Bodies without a visible geom (the kitchen's grouping bodies, the bottle's mocap body)
get no entity.
"""

from __future__ import annotations

import re
import mujoco
import numpy as np
import rerun as rr

SCENE_ROOT = "world/scene"
VISIBLE_GROUPS = (0, 1, 2)  # MuJoCo's visual groups; 3 holds the kitchen's collision copies
ROBOT_PREFIX = "panda0_"
SOLID = rr.components.FillMode.Solid
WIREFRAME = rr.components.FillMode.MajorWireframe


def _xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo w, x, y, z quaternion(s) (last axis) as Rerun's x, y, z, w."""
    return np.asarray(quat_wxyz)[..., [1, 2, 3, 0]]


def _slug(name: str) -> str:
    """An entity-path part: lower case, runs of anything but letters, digits and _ replaced by one _."""
    return re.sub(r"[^a-z0-9_]+", "_", name.strip().lower()).strip("_") or "unnamed"


def body_slug(name: str) -> str:
    """The entity name of a task object's body (`world/scene/<slug>`): recordings name what they perceived of it
    the same way."""
    return _slug(name)


def _rotation(quat_wxyz: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat_wxyz, dtype=np.float64))
    return mat.reshape(3, 3)


def body_entity_names(model: mujoco.MjModel, skip: set[int]) -> dict[int, str]:
    """Entity path (under SCENE_ROOT) of every body with a visible geom, bodies in `skip` (particles) left out."""
    free_bodies = {int(model.jnt_bodyid[j]) for j in range(model.njnt)
                   if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE}
    names: dict[int, str] = {}
    for body in range(1, model.nbody):
        if body in skip or not visible_geoms(model, body):
            continue
        name = model.body(body).name
        if name.startswith(ROBOT_PREFIX):
            path = f"robot/{_slug(name[len(ROBOT_PREFIX):])}"
        elif not name and _has_robot_child(model, body):
            path = "robot/pedestal"  # the kitchen MJCF leaves the column under panda0_link0 unnamed
        elif body in free_bodies:
            path = body_slug(name)  # a task object: bottle, pan, spatula_2, ...
        else:
            path = f"kitchen/{_slug(name) if name else f'body_{body}'}"
        names[body] = f"{SCENE_ROOT}/{path}"
    return names


def _has_robot_child(model: mujoco.MjModel, body: int) -> bool:
    return any(model.body_parentid[b] == body and model.body(b).name.startswith(ROBOT_PREFIX)
               for b in range(model.nbody))


def visible_geoms(model: mujoco.MjModel, body: int) -> list[int]:
    first, count = model.body_geomadr[body], model.body_geomnum[body]
    return [g for g in range(first, first + count)
            if model.geom_group[g] in VISIBLE_GROUPS and model.geom_rgba[g, 3] > 0
            and model.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE]


def _material_colors(model: mujoco.MjModel) -> np.ndarray:
    """(nmat, 4) uint8: each material's rgba times the mean colour of its texture, if it has one."""
    out = np.clip(model.mat_rgba, 0, 1).copy()
    for mat in range(model.nmat):
        tex = int(model.mat_texid[mat].max())
        if tex < 0 or model.tex_type[tex] == mujoco.mjtTexture.mjTEXTURE_SKYBOX:
            continue
        n, c = model.tex_width[tex] * model.tex_height[tex], model.tex_nchannel[tex]
        texels = model.tex_data[model.tex_adr[tex]:model.tex_adr[tex] + n * c].reshape(-1, c)
        out[mat, :3] *= texels[:, :3].mean(axis=0) / 255.0
    return (out * 255).round().astype(np.uint8)


def _part_name(model: mujoco.MjModel, geom: int, body_name: str) -> str:
    name = model.geom(geom).name
    if body_name and name.startswith(body_name + "/"):  # task objects: <object>/<part>/<index>
        return _slug(name.split("/")[1])
    if model.geom_matid[geom] >= 0:
        return _slug(model.material(model.geom_matid[geom]).name)
    return "visual"


def visual_parts(model: mujoco.MjModel, body: int) -> dict[str, list[int]]:
    """Part name -> the body's visible geoms in it (see the module docstring)."""
    parts: dict[str, list[int]] = {}
    for g in visible_geoms(model, body):
        parts.setdefault(_part_name(model, g, model.body(body).name), []).append(g)
    return parts


# MuJoCo geom type -> the Rerun shape batch it joins (an ellipsoid is drawn like a sphere, with its own radii)
_KIND = {int(mujoco.mjtGeom.mjGEOM_BOX): "boxes", int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinders",
         int(mujoco.mjtGeom.mjGEOM_SPHERE): "spheres", int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsules",
         int(mujoco.mjtGeom.mjGEOM_MESH): "meshes", int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "spheres"}


class SceneShapes:
    """Rerun archetypes of the model's visual parts; `part_archetypes(geoms)` converts one part."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self._material_rgba = _material_colors(model)

    def color(self, geom: int) -> np.ndarray:
        """RGBA uint8 of a geom as MuJoCo draws it (material over geom colour)."""
        mat = self.model.geom_matid[geom]
        if mat >= 0:
            return self._material_rgba[mat]
        return (np.clip(self.model.geom_rgba[geom], 0, 1) * 255).round().astype(np.uint8)

    def part_archetypes(self, geoms: list[int], ghost: tuple[int, int, int, int] | None = None) -> list[object]:
        """One archetype per shape kind present in `geoms` (other kinds, height fields, are not drawn); `ghost`
        (RGBA) draws them all in that colour, primitives as wireframes (a pose the body has left)."""
        by_kind: dict[str, list[int]] = {}
        for g in geoms:
            kind = _KIND.get(int(self.model.geom_type[g]))
            if kind is not None:
                by_kind.setdefault(kind, []).append(g)
        out: list[object] = []
        m = self.model
        fill = SOLID if ghost is None else WIREFRAME

        def colors(gs: list[int]) -> list:
            return [self.color(g) if ghost is None else ghost for g in gs]

        if "boxes" in by_kind:
            b = by_kind["boxes"]
            out.append(rr.Boxes3D(centers=m.geom_pos[b], half_sizes=m.geom_size[b], quaternions=_xyzw(m.geom_quat[b]),
                                  colors=colors(b), fill_mode=fill))
        if "cylinders" in by_kind:
            c = by_kind["cylinders"]
            out.append(rr.Cylinders3D(centers=m.geom_pos[c], radii=m.geom_size[c, 0], lengths=2 * m.geom_size[c, 1],
                                      quaternions=_xyzw(m.geom_quat[c]), colors=colors(c), fill_mode=fill))
        if "spheres" in by_kind:
            s = by_kind["spheres"]
            is_sphere = m.geom_type[s, None] == int(mujoco.mjtGeom.mjGEOM_SPHERE)
            half = np.where(is_sphere, m.geom_size[s, :1], m.geom_size[s])
            out.append(rr.Ellipsoids3D(centers=m.geom_pos[s], half_sizes=half, quaternions=_xyzw(m.geom_quat[s]),
                                       colors=colors(s), fill_mode=fill))
        if "capsules" in by_kind:
            out.append(self._capsules(by_kind["capsules"], colors(by_kind["capsules"]), fill))
        if "meshes" in by_kind:
            out.append(self._merged_mesh(by_kind["meshes"], ghost))
        return out

    def _capsules(self, geoms: list[int], colors: list, fill) -> rr.Capsules3D:
        """Rerun's capsule starts at its translation and runs `length` along its z: start at MuJoCo's -z end."""
        m = self.model
        starts = [m.geom_pos[g] - _rotation(m.geom_quat[g])[:, 2] * m.geom_size[g, 1] for g in geoms]
        return rr.Capsules3D(translations=starts, lengths=2 * m.geom_size[geoms, 1], radii=m.geom_size[geoms, 0],
                             quaternions=_xyzw(m.geom_quat[geoms]), colors=colors, fill_mode=fill)

    def _merged_mesh(self, geoms: list[int], ghost: tuple[int, int, int, int] | None = None) -> rr.Mesh3D:
        """The part's meshes in the body frame as one Mesh3D with vertex normals; per-vertex colours only when its
        meshes differ in colour; all in `ghost` (RGBA) when given."""
        m = self.model
        positions, normals, triangles, colors = [], [], [], []
        offset = 0
        for g in geoms:
            mesh = m.geom_dataid[g]
            v0, nv = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
            f0, nf = m.mesh_faceadr[mesh], m.mesh_facenum[mesh]
            rot = _rotation(m.geom_quat[g])
            positions.append(m.mesh_vert[v0:v0 + nv] @ rot.T + m.geom_pos[g])
            normals.append(self._vertex_normals(mesh) @ rot.T)
            triangles.append(m.mesh_face[f0:f0 + nf] + offset)
            colors.append(np.tile(self.color(g) if ghost is None else np.asarray(ghost, dtype=np.uint8), (nv, 1)))
            offset += nv
        uniform = all(np.array_equal(c[0], colors[0][0]) for c in colors)
        return rr.Mesh3D(vertex_positions=np.concatenate(positions).astype(np.float32),
                         vertex_normals=np.concatenate(normals).astype(np.float32),
                         triangle_indices=np.concatenate(triangles).astype(np.uint32),
                         albedo_factor=colors[0][0] if uniform else None,
                         vertex_colors=None if uniform else np.concatenate(colors))

    def _vertex_normals(self, mesh: int) -> np.ndarray:
        """(nv, 3) unit normals of a mesh's vertices.

        MuJoCo stores a normal per face corner (mesh_facenormal indexes mesh_normal); where each vertex has one
        (the kitchen's and the Franka's meshes) they are used as they are, otherwise area-weighted face normals
        are averaged per vertex."""
        m = self.model
        v0, nv = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
        f0, nf = m.mesh_faceadr[mesh], m.mesh_facenum[mesh]
        n0, nn = m.mesh_normaladr[mesh], m.mesh_normalnum[mesh]
        faces, corner_normals = m.mesh_face[f0:f0 + nf], m.mesh_facenormal[f0:f0 + nf]
        if nn == nv and np.array_equal(faces, corner_normals):
            return m.mesh_normal[n0:n0 + nn]
        verts = m.mesh_vert[v0:v0 + nv]
        face_n = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
        out = np.zeros((nv, 3))
        for corner in range(3):
            np.add.at(out, faces[:, corner], face_n)
        return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-12)
