"""Task objects imported from LIBERO's object models (`sim.libero`): a family with ``shape: asset`` and
``asset: <group>/<name>`` in `scenes/kitchen_pour.yaml` becomes a bowl, cup, pan or bottle like the generators'.

What an import keeps and what it makes (object frame: origin on the body's axis at its base, z up, metres; every
length scaled by the family's ``scale``, drawn per episode):

- visual: the asset's own meshes and textures, split into one mesh per labelled part by `sim.part_rule` (the
  affordances of the class's ``affordances`` block label the parts, so the rendered segmentation labels them as
  it labels a generated object's); a bottle leaves out its cork;
- collision: an open container keeps the asset's own collision geoms (LIBERO builds its bowls, mugs and pans of
  boxes around the cavity) and gets a hidden floor disc under its measured inner floor, which keeps 5 mm spheres
  from slipping between the floor's boxes; a bottle (a closed solid in LIBERO) collides through a hollow wall
  revolved from the outer profile measured on its mesh (`sim.shapes.wall_pieces`), with the liquid inside;
- the inner volume for the liquid metrics: a container's measured inner wall from its floor to its rim; a
  bottle's revolved wall's inside.

An asset the importer cannot use is refused with one line naming the family's key: no cavity, not upright, a
bottle wider than the gripper.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from scenes.iit_aff import OBJECT_ID
from sim.families import FamilyConfigError
from sim.libero import asset_xml
from sim.objects import (COLLISION_GROUP, Footprint, ObjectGeometry, PartBuilder, circle_chain, sample_range,
                         set_body_inertia)
from sim.part_rule import MeshProfile, PartRuleError, split_bottle, split_container
from sim.shapes import InnerVolume, Profile, ShapeError, wall_pieces

ASSET_CLASSES = ("bowl", "cup", "pan", "bottle")
BOTTOM_BAND = 0.1  # of the height: the band whose footprint gives the axis and the upright check
UPRIGHT_ASPECT = 1.35  # the bottom band's footprint may be this much longer one way than the other
BOTTLE_KNOTS = 24  # knots of a bottle's revolved collision profile
INNER_SIDES = 24  # sides of a container's inner polygon (the liquid metrics)


class AssetImportError(ShapeError):
    """An asset cannot be a task object of its class (the message says why; the caller names the key)."""


@dataclass(frozen=True)
class AssetMaterial:
    """One of the asset's visual materials; ``texture`` is an absolute file path or None."""

    rgba: tuple[float, float, float, float]
    texture: str | None
    specular: float
    shininess: float
    reflectance: float
    texrepeat: tuple[float, float]
    texuniform: bool


@dataclass(frozen=True)
class AssetPart:
    """One visual mesh: the faces of one labelled part drawn with one material (unscaled object frame)."""

    part: str
    material: int
    vertices: np.ndarray  # (V, 3) m
    faces: np.ndarray  # (F, 3)
    texcoords: np.ndarray | None  # (T, 2)
    face_texcoords: np.ndarray | None  # (F, 3) indices into texcoords


@dataclass(frozen=True)
class CollisionPiece:
    """One of the asset's collision geoms (unscaled object frame)."""

    type: int  # mujoco.mjtGeom
    size: np.ndarray
    pos: np.ndarray
    quat: np.ndarray
    mesh_vertices: np.ndarray | None = None  # a collision mesh's vertices (collided as their convex hull)


@dataclass(frozen=True)
class ImportedAsset:
    """An asset read, centred on its axis and split into parts, before scaling."""

    ref: str
    kind: str
    parts: tuple[AssetPart, ...]
    materials: tuple[AssetMaterial, ...]
    collision: tuple[CollisionPiece, ...]
    profile: MeshProfile
    handle_points: np.ndarray  # (N, 3) the handle part's vertices (empty without a handle)


def _pose(data: mujoco.MjData, body: int, geom: int) -> tuple[np.ndarray, np.ndarray]:
    """A geom's rotation and position in ``body``'s frame."""
    rb, pb = data.xmat[body].reshape(3, 3), data.xpos[body]
    rg, pg = data.geom_xmat[geom].reshape(3, 3), data.geom_xpos[geom]
    return rb.T @ rg, rb.T @ (pg - pb)


def _mat_quat(rot: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, rot.ravel())
    return q


def _materials(spec: mujoco.MjSpec, model: mujoco.MjModel, xml: Path) -> list[AssetMaterial]:
    textures = {t.name: t for t in spec.textures}
    out = []
    for i in range(model.nmat):
        mat = spec.material(model.material(i).name)
        tex_name = mat.textures[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] if mat is not None else ""
        tex = textures.get(tex_name)
        texture = None
        if tex is not None and tex.file:
            path = (xml.parent / spec.compiler.texturedir / tex.file) if spec.compiler.texturedir else xml.parent / tex.file
            texture = str(path.resolve())
        out.append(AssetMaterial(tuple(float(v) for v in model.mat_rgba[i]), texture, float(model.mat_specular[i]),
                                 float(model.mat_shininess[i]), float(model.mat_reflectance[i]),
                                 tuple(float(v) for v in model.mat_texrepeat[i]), bool(model.mat_texuniform[i])))
    return out


@functools.lru_cache(maxsize=32)
def import_asset(ref: str, kind: str) -> ImportedAsset:
    """Read asset ``ref`` as an object of class ``kind``, centre it and split its surface into labelled parts;
    raises AssetImportError (why it cannot be used) or sim.libero.AssetNotFoundError."""
    if kind not in ASSET_CLASSES:
        raise AssetImportError(f"an asset can be a {'/'.join(ASSET_CLASSES)}, not a {kind}")
    xml = asset_xml(ref)
    spec = mujoco.MjSpec.from_file(str(xml))
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    obj = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    if obj < 0:
        raise AssetImportError("its MJCF has no body named 'object'")
    inside = {obj}
    for b in range(model.nbody):  # the object's body and every body below it
        if model.body_parentid[b] in inside and b not in inside:
            inside.add(b)
    materials = _materials(spec, model, xml)
    visual, collision = [], []
    for g in range(model.ngeom):
        if int(model.geom_bodyid[g]) not in inside:
            continue
        rot, pos = _pose(data, obj, g)
        gtype = int(model.geom_type[g])
        is_visual = model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0
        if is_visual:
            if gtype != mujoco.mjtGeom.mjGEOM_MESH:
                continue
            mesh = model.mesh(int(model.geom_dataid[g]))
            if kind == "bottle" and "cork" in mesh.name.lower():
                continue  # the opening stays open
            m = int(model.geom_dataid[g])
            v0, nv = model.mesh_vertadr[m], model.mesh_vertnum[m]
            f0, nf = model.mesh_faceadr[m], model.mesh_facenum[m]
            t0, nt = model.mesh_texcoordadr[m], model.mesh_texcoordnum[m]
            verts = model.mesh_vert[v0:v0 + nv].astype(np.float64) @ rot.T + pos
            faces = model.mesh_face[f0:f0 + nf].astype(np.int64)
            tc = model.mesh_texcoord[t0:t0 + nt].astype(np.float64) if nt > 0 else None
            ftc = model.mesh_facetexcoord[f0:f0 + nf].astype(np.int64) if nt > 0 else None
            visual.append((verts, faces, tc, ftc, int(model.geom_matid[g])))
        else:
            verts = None
            if gtype == mujoco.mjtGeom.mjGEOM_MESH:
                m = int(model.geom_dataid[g])
                v0, nv = model.mesh_vertadr[m], model.mesh_vertnum[m]
                verts = model.mesh_vert[v0:v0 + nv].astype(np.float64)
            collision.append(CollisionPiece(gtype, model.geom_size[g].copy(), pos, _mat_quat(rot), verts))
    if not visual:
        raise AssetImportError("it has no visual mesh")
    all_v = np.vstack([v[0] for v in visual])
    z0, z1 = float(all_v[:, 2].min()), float(all_v[:, 2].max())
    band = all_v[all_v[:, 2] < z0 + BOTTOM_BAND * (z1 - z0)]
    lo, hi = band[:, :2].min(axis=0), band[:, :2].max(axis=0)
    extent = hi - lo
    if extent.min() <= 0 or extent.max() / extent.min() > UPRIGHT_ASPECT:
        raise AssetImportError(f"it is not upright (its lowest {BOTTOM_BAND:.0%} is {extent[0]:.3f} x "
                               f"{extent[1]:.3f} m, not round)")
    shift = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, z0])
    visual = [(v - shift, f, tc, ftc, mat) for v, f, tc, ftc, mat in visual]
    collision = [CollisionPiece(c.type, c.size, c.pos - shift, c.quat, c.mesh_vertices) for c in collision]
    # one mesh of every visual geom's faces, to split by the rule
    offsets = np.cumsum([0] + [len(v[0]) for v in visual])
    verts = np.vstack([v[0] for v in visual])
    faces = np.vstack([v[1] + o for v, o in zip(visual, offsets[:-1])])
    try:
        labels, profile = (split_bottle if kind == "bottle" else split_container)(verts, faces)
    except PartRuleError as err:
        raise AssetImportError(str(err)) from None
    parts = []
    face_start = 0
    for (v, f, tc, ftc, mat) in visual:
        own = labels[face_start:face_start + len(f)]
        face_start += len(f)
        for part in np.unique(own):
            sel = own == part
            used, inverse = np.unique(f[sel], return_inverse=True)
            sub_faces = inverse.reshape(-1, 3)
            sub_tc = sub_ftc = None
            if tc is not None and ftc is not None:
                tc_used, tc_inverse = np.unique(ftc[sel], return_inverse=True)
                sub_tc, sub_ftc = tc[tc_used], tc_inverse.reshape(-1, 3)
            parts.append(AssetPart(str(part), mat, v[used], sub_faces, sub_tc, sub_ftc))
    handle_points = np.vstack([p.vertices for p in parts if p.part == "handle"] or [np.zeros((0, 3))])
    return ImportedAsset(ref, kind, tuple(parts), tuple(materials), tuple(collision), profile, handle_points)


def _add_material(spec: mujoco.MjSpec, name: str, mat: AssetMaterial) -> str:
    material = spec.add_material()
    material.name = name
    material.rgba = list(mat.rgba)
    material.specular, material.shininess, material.reflectance = mat.specular, mat.shininess, mat.reflectance
    material.texrepeat, material.texuniform = list(mat.texrepeat), mat.texuniform
    if mat.texture is not None:
        texture = spec.add_texture()
        texture.name, texture.file, texture.type = f"{name}/tex", mat.texture, mujoco.mjtTexture.mjTEXTURE_2D
        textures = list(material.textures)
        textures[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] = texture.name
        material.textures = textures
    return name


def _handle_footprint(points: np.ndarray) -> list[tuple[float, float, float]]:
    """Circles along the handle, from its nearest to its farthest point from the axis."""
    if len(points) == 0:
        return []
    angle = math.atan2(float(points[:, 1].mean()), float(points[:, 0].mean()))
    c, s = math.cos(angle), math.sin(angle)
    along = points[:, 0] * c + points[:, 1] * s
    across = -points[:, 0] * s + points[:, 1] * c
    half_width = max(float(np.abs(across).max()), 0.005)
    return [(x * c, x * s, r) for x, _, r in circle_chain(float(along.min()), float(along.max()), half_width)]


def build_asset_object(spec: mujoco.MjSpec, body: mujoco.MjsBody, prefix: str, p: dict,
                       rng: np.random.Generator) -> ObjectGeometry:
    """Add the family's asset, scaled by a draw of ``scale``, to ``body``; returns its geometry record."""
    kind = p["class"]
    asset = import_asset(str(p["asset"]), kind)
    scale = sample_range(rng, p["scale"])
    prof = asset.profile
    aff = p["affordances"]
    g = ObjectGeometry(kind, OBJECT_ID[kind], Footprint([(0.0, 0.0, prof.max_outer_radius * scale)]),
                       prof.top * scale)
    parts = PartBuilder(body, prefix, p, g, spec)
    material_names = [_add_material(spec, f"{prefix}/material{i}", m) for i, m in enumerate(asset.materials)]
    for part in asset.parts:
        mesh = spec.add_mesh()
        mesh.name = f"{prefix}/{part.part}/asset{len(g.geom_affordance)}"
        mesh.uservert = part.vertices.ravel().tolist()
        mesh.userface = part.faces.astype(np.int32).ravel().tolist()
        if part.texcoords is not None:
            mesh.usertexcoord = part.texcoords.ravel().tolist()
            mesh.userfacetexcoord = part.face_texcoords.astype(np.int32).ravel().tolist()
        mesh.scale = [scale] * 3
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        geom = parts.add(part.part, aff[part.part], mujoco.mjtGeom.mjGEOM_MESH, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0],
                         collide=False)
        geom.meshname = mesh.name
        geom.material = material_names[part.material] if part.material >= 0 else ""
        geom.rgba = list(asset.materials[part.material].rgba) if part.material >= 0 else [0.7, 0.7, 0.7, 1.0]
    ok = np.isfinite(prof.outer_radii)
    g.outer_heights, g.outer_radii = prof.heights[ok] * scale, prof.outer_radii[ok] * scale
    g.outer_radius = prof.max_outer_radius * scale
    if kind == "bottle":
        _bottle_collision(parts, g, prof, p, scale)
        extent = (2 * g.outer_radius, 2 * g.outer_radius, g.height)
        com_z = 0.4 * g.height
    else:
        _container_collision(parts, asset, prof, scale)
        g.inner = InnerVolume(prof.inner_heights * scale, prof.inner_radii * scale, int(p.get("sides", INNER_SIDES)))
        g.footprint.circles += _handle_footprint(asset.handle_points * scale)
        extent = (2 * g.outer_radius, 2 * g.outer_radius, g.height)
        com_z = 0.35 * g.height
    g.mass = sample_range(rng, p["mass"])
    set_body_inertia(body, g.mass, (0.0, 0.0, com_z), extent)
    return g


def _container_collision(parts: PartBuilder, asset: ImportedAsset, prof: MeshProfile, scale: float) -> None:
    """The asset's own collision geoms, scaled, and a floor disc under the measured inner floor."""
    spec = parts.spec
    for piece in asset.collision:
        size = piece.size * scale
        if piece.type == mujoco.mjtGeom.mjGEOM_MESH:
            mesh = spec.add_mesh()
            mesh.name = f"{parts.prefix}/collision/mesh{parts._count}"
            mesh.uservert = piece.mesh_vertices.ravel().tolist()
            mesh.scale = [scale] * 3
            geom = parts.add("wall", None, mujoco.mjtGeom.mjGEOM_MESH, [0.0, 0.0, 0.0], piece.pos * scale,
                             piece.quat, visible=False)
            geom.meshname = mesh.name
            continue
        parts.add("wall", None, mujoco.mjtGeom(piece.type), list(size), piece.pos * scale, piece.quat,
                  visible=False)
    floor_r = float(prof.inner_radii[0]) * scale
    floor_top = float(prof.floor_z) * scale
    parts.add("floor", None, mujoco.mjtGeom.mjGEOM_CYLINDER, [floor_r, floor_top / 2], [0.0, 0.0, floor_top / 2],
              visible=False)


def _bottle_collision(parts: PartBuilder, g: ObjectGeometry, prof: MeshProfile, p: dict, scale: float) -> None:
    """A hollow wall revolved from the measured outer profile (mid-wall half a thickness inside it), its floor,
    and the geometry record's inner volume, opening and neck."""
    t = float(p["wall_thickness"])
    heights = np.linspace(t, prof.top * scale, BOTTLE_KNOTS)
    outer = prof.outer_radius_at(heights / scale) * scale
    profile = Profile(outer - t / 2, heights, t)
    sides = int(p["sides"])
    for piece in wall_pieces(profile, sides):
        parts.add("wall", None, mujoco.mjtGeom.mjGEOM_BOX, list(piece.half_size), piece.centre, piece.quat,
                  visible=False)
    radius = float(profile.offset(+1.0)[0][0])
    parts.add("floor", None, mujoco.mjtGeom.mjGEOM_CYLINDER, [radius, t / 2], [0.0, 0.0, t / 2], visible=False)
    g.inner = InnerVolume.of_profile(profile, sides)
    g.opening_radius = float(profile.offset(-1.0)[0][-1])
    g.wrap_grasp_top = prof.neck_z * scale


def check_asset_family(p: dict, where: str, gripper_width: float) -> None:
    """What the importer refuses, as one line naming the family's key: raises sim.errors.SceneConfigError."""
    try:
        asset = import_asset(str(p["asset"]), p["class"])
    except AssetImportError as err:
        raise FamilyConfigError(f"{where}.asset '{p['asset']}' cannot be a {p['class']}: {err}") from None
    if p["class"] == "bottle":
        widest = 2 * asset.profile.max_outer_radius * _high(p["scale"])
        if widest > gripper_width - 0.01:
            raise FamilyConfigError(f"{where}.scale reaches {_high(p['scale'])}: asset '{p['asset']}' is then "
                                    f"{widest:.3f} m wide, wider than the open gripper ({gripper_width} m) less "
                                    "1 cm; lower it")


def _high(value) -> float:
    return float(value[1]) if isinstance(value, (list, tuple)) else float(value)
