"""LIBERO's models as task objects (sim/asset_objects.py): the part rule against the generators' own labelled
meshes and the importer's refusals. The liquid in every imported bottle and container (filled, or dropped in,
resting 10 s) is tests/test_families.py's, which runs every family of the YAML."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from scenes.iit_aff import AFFORDANCE_ID
from sim import part_rule
from sim.asset_objects import AssetImportError, import_asset
from sim.config import TaskConfig
from sim.env import KitchenSim
from sim.errors import SceneConfigError
from sim.families import FamilySet
from sim.kitchen import build_object
from sim.libero import AssetNotFoundError, asset_xml

CFG = TaskConfig.load()
VESSELS = ("bottle", "bowl", "cup", "pan")


# ------------------------------------------------------------------------ the generators' meshes as triangles
def _cylinder(radius: float, half: float, n: int = 48) -> tuple[np.ndarray, np.ndarray]:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.column_stack([radius * np.cos(a), radius * np.sin(a)])
    v = np.vstack([np.column_stack([ring, -half * np.ones(n)]), np.column_stack([ring, half * np.ones(n)]),
                   [[0, 0, -half], [0, 0, half]]])
    f = []
    for i in range(n):
        j = (i + 1) % n
        f += [[i, j, n + j], [i, n + j, n + i], [2 * n, j, i], [2 * n + 1, n + i, n + j]]
    return v, np.asarray(f)


def _capsule(radius: float, half: float, n: int = 24, m: int = 8) -> tuple[np.ndarray, np.ndarray]:
    rows = [(radius * math.cos(p), -half + radius * math.sin(p)) for p in np.linspace(-math.pi / 2, 0, m + 1)]
    rows += [(radius * math.cos(p), half + radius * math.sin(p)) for p in np.linspace(0, math.pi / 2, m + 1)]
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    v = np.array([[r * math.cos(t), r * math.sin(t), z] for r, z in rows for t in a])
    f = []
    for k in range(len(rows) - 1):
        for i in range(n):
            j = (i + 1) % n
            f += [[k * n + i, k * n + j, (k + 1) * n + j], [k * n + i, (k + 1) * n + j, (k + 1) * n + i]]
    return v, np.asarray(f)


def _labelled_soup(model: mujoco.MjModel, geom_aff: dict[str, int]) -> tuple[np.ndarray, np.ndarray]:
    """Every labelled visual geom of the model's object as triangles (object frame): vertices, faces."""
    verts, faces, offset = [], [], 0
    for g in range(model.ngeom):
        if model.geom(g).name not in geom_aff:
            continue
        t = model.geom_type[g]
        if t == mujoco.mjtGeom.mjGEOM_MESH:
            mi = model.geom_dataid[g]
            v = model.mesh_vert[model.mesh_vertadr[mi]:model.mesh_vertadr[mi] + model.mesh_vertnum[mi]].astype(float)
            f = model.mesh_face[model.mesh_faceadr[mi]:model.mesh_faceadr[mi] + model.mesh_facenum[mi]]
        elif t == mujoco.mjtGeom.mjGEOM_CYLINDER:
            v, f = _cylinder(*model.geom_size[g][:2])
        elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
            v, f = _capsule(*model.geom_size[g][:2])
        else:
            raise AssertionError(f"no tessellation for geom type {t}")
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[g])
        verts.append(v @ rot.reshape(3, 3).T + model.geom_pos[g])
        faces.append(f + offset)
        offset += len(v)
    return np.vstack(verts), np.vstack(faces)


def _stage(spec: mujoco.MjSpec, height: float) -> None:
    """Three cameras around an object at the origin: from above at 50 and 30 degrees, and level."""
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 320, 240
    for k, (elev, dist) in enumerate(((50, 0.55), (30, 0.5), (5, 0.5))):
        cam = spec.worldbody.add_camera()
        cam.name = f"view{k}"
        e, az = math.radians(elev), math.radians(35 + 100 * k)
        pos = np.array([math.cos(e) * math.cos(az), math.cos(e) * math.sin(az), math.sin(e)]) * dist
        pos[2] += height / 2
        cam.pos = pos.tolist()
        fwd = np.array([0.0, 0.0, height / 2]) - pos
        fwd /= np.linalg.norm(fwd)
        right = np.cross(fwd, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, fwd)
        cam.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
        cam.alt.xyaxes = [*right, *up]


def _affordance_images(spec: mujoco.MjSpec, geom_aff: dict[str, int]) -> list[np.ndarray]:
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    table = np.zeros(model.ngeom + 1, dtype=np.int64)
    for name, aff in geom_aff.items():
        table[model.geom(name).id] = aff
    out = []
    with mujoco.Renderer(model, 240, 320) as renderer:
        renderer.enable_segmentation_rendering()
        for k in range(3):
            renderer.update_scene(data, camera=f"view{k}")
            seg = renderer.render()
            ids = np.where((seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (seg[..., 0] >= 0), seg[..., 0],
                           model.ngeom)
            out.append(table[ids])
    return out


def _generated_families():
    return [(cls, f) for cls in VESSELS for f in CFG.families[cls] if f.shape in ("bottle", "vessel")]


@pytest.mark.parametrize("cls,family", _generated_families(), ids=lambda v: getattr(v, "key", v))
def test_the_part_rule_labels_the_generators_meshes_as_their_parts_are_labelled(cls, family):
    """Each generated vessel (two draws of its family), its labelled parts merged into one triangle soup and split
    again by the rule: the same affordance on >= 98% of the object's pixels, from three views."""
    for seed in (0, 1):
        spec = mujoco.MjSpec()
        body = spec.worldbody.add_body()
        body.name = "object"
        g = build_object(spec, body, family, CFG, np.random.default_rng(seed))
        _stage(spec, g.height)
        truth = _affordance_images(spec, g.geom_affordance)
        verts, faces = _labelled_soup(spec.compile(), g.geom_affordance)
        split = part_rule.split_bottle if cls == "bottle" else part_rule.split_container
        parts, _ = split(verts, faces)
        assert len(set(parts)) >= 3  # the rule finds the parts, not one label for everything
        ruled = mujoco.MjSpec()
        rbody = ruled.worldbody.add_body()
        geom_aff = {}
        for part in np.unique(parts):
            sel = parts == part
            used, inverse = np.unique(faces[sel], return_inverse=True)
            mesh = ruled.add_mesh()
            mesh.name = f"mesh/{part}"
            mesh.uservert = verts[used].ravel().tolist()
            mesh.userface = inverse.reshape(-1, 3).astype(np.int32).ravel().tolist()
            mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
            geom = rbody.add_geom()
            geom.name, geom.type, geom.meshname = f"part/{part}", mujoco.mjtGeom.mjGEOM_MESH, mesh.name
            geom.contype = geom.conaffinity = 0
            geom_aff[geom.name] = AFFORDANCE_ID[family.params["affordances"][str(part)]]
        _stage(ruled, g.height)
        for want, got in zip(truth, _affordance_images(ruled, geom_aff)):
            seen = (want > 0) | (got > 0)
            assert seen.sum() > 500
            agree = float((want[seen] == got[seen]).mean())
            assert agree >= 0.98, f"{family.key} seed {seed}: {agree:.3f} of the pixels agree"


# ------------------------------------------------------------------------ the importer
def test_every_listed_asset_imports_with_the_parts_of_its_class():
    for cls in VESSELS:
        for family in CFG.families[cls]:
            if family.shape != "asset":
                continue
            asset = import_asset(family.params["asset"], cls)
            parts = {p.part for p in asset.parts}
            want = {"bottle": {"body", "shoulder", "neck"}, "pan": {"inner", "outer", "floor", "handle"},
                    "bowl": {"inner", "outer", "floor"}, "cup": {"inner", "outer", "floor"}}[cls]
            assert want <= parts, (family.key, parts)
            prof = asset.profile
            if cls == "bottle":
                assert 0.6 * prof.top < prof.neck_z < 0.9 * prof.top  # the neck is the top fifth or so
            else:
                assert 0 < prof.floor_z < 0.3 * prof.rim_z  # a floor low in the body, under a cavity
                assert np.all(prof.inner_radii < prof.outer_radius_at(prof.inner_heights) + 1e-9)
    mug = import_asset("turbosquid_objects/red_coffee_mug", "cup")
    handle = mug.handle_points
    assert len(handle) and np.hypot(handle[:, 0], handle[:, 1]).max() > 1.2 * mug.profile.max_outer_radius


def test_the_importer_refuses_what_it_cannot_use_naming_the_key(tmp_path):
    with pytest.raises(AssetImportError, match="not upright"):
        import_asset("stable_hope_objects/ketchup", "bowl")  # a bottle lying on its side
    with pytest.raises(AssetImportError, match="no open cavity"):
        import_asset("turbosquid_objects/wine_bottle", "bowl")  # hollow glass, but its mouth is a bottle's
    with pytest.raises(AssetNotFoundError, match=r"not found.*choose one of .*white_bowl"):
        asset_xml("stable_scanned_objects/teapot")
    with pytest.raises(AssetNotFoundError, match="<group>/<name>"):
        asset_xml("white_bowl")
    text = CFG.source_path.read_text()
    wide = tmp_path / "wide.yaml"
    wide.write_text(text.replace("scale: [1.35, 1.45]           # 2.2 cm", "scale: [1.35, 1.9]           # 2.2 cm"))
    sim = KitchenSim(wide, families={"bottle": "libero_wine"})
    with pytest.raises(SceneConfigError, match=r"objects\.bottle\.families\.libero_wine\.scale reaches 1\.9.*gripper"):
        sim.reset(0)
    solid = tmp_path / "solid.yaml"
    solid.write_text(text.replace("asset: stable_scanned_objects/black_bowl", "asset: turbosquid_objects/wine_bottle"))
    sim = KitchenSim(solid, families={"bowl": "libero_black"}, target="bowl")
    with pytest.raises(SceneConfigError, match=r"libero_black\.asset 'turbosquid_objects/wine_bottle' cannot be a "
                                               r"bowl: no open cavity"):
        sim.reset(0)


def test_a_missing_asset_package_names_the_install_command(monkeypatch):
    import importlib.util

    from sim import libero

    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    with pytest.raises(AssetNotFoundError, match=r"pip install -e '\.\[assets\]'"):
        libero.asset_xml("stable_scanned_objects/white_bowl")


def test_asset_sets_take_their_tools_from_the_train_families_and_name_their_assets():
    assert [f.name for f in CFG.families_of("knife", FamilySet.ASSETS_NOVEL)] == \
        [f.name for f in CFG.families_of("knife", FamilySet.TRAIN)]
    sim = KitchenSim(family_set="assets_novel")
    seen = set()
    for seed in range(4):
        sim.reset(seed)
        for obj in sim.scene.objects:
            if obj.role in ("source", "target"):
                assert "/" in obj.geometry.family  # <group>/<name>
                seen.add(obj.geometry.family)
    assert "turbosquid_objects/white_bottle" in seen
