"""Object families: the YAML's family blocks, the inner volume the liquid metrics use, and every family's bottle
and containers holding their liquid.

Frames: object origin at the base centre, z up; metres.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import yaml

from scenes import DEFAULT_TASK_CONFIG
from sim import KitchenSim, SceneConfigError, TaskConfig
from sim.families import FamilySet
from sim.shapes import (InnerVolume, Profile, blade_outline, nakiri_outline, paddle_outline, rounded_rect_outline,
                        slanted_outline, wall_pieces)

CONFIG = TaskConfig.load()
CONTAINERS = CONFIG.task.targets


def _family_names(cls: str) -> list[str]:
    return [f.name for f in CONFIG.families[cls]]


# ------------------------------------------------------------------------------------------------ tool outlines
# (name, outline, length, width): each head outline is extruded into one mesh that MuJoCo collides as its convex
# hull, so an outline must be convex (the hull is then the drawn shape) and fill the head's length and width.
OUTLINES = [
    ("blade", blade_outline(0.12, 0.03, 0.5), 0.12, 0.03),
    ("sheep's foot", blade_outline(0.12, 0.04, 1.0), 0.12, 0.04),
    ("nakiri", nakiri_outline(0.15, 0.045), 0.15, 0.045),
    ("cleaver", rounded_rect_outline(0.0, 0.11, 0.025, 0.01), 0.11, 0.05),
    ("paddle", paddle_outline(0.08, 0.055, 0.016, 0.25), 0.08, 0.055),
    ("slanted", slanted_outline(0.1, 0.07, 0.016, 0.25), 0.1, 0.07),
]


@pytest.mark.parametrize("name, outline, length, width", OUTLINES, ids=[o[0] for o in OUTLINES])
def test_tool_head_outlines_are_convex_counter_clockwise_and_fill_their_size(name, outline, length, width):
    edges = np.roll(outline, -1, axis=0) - outline
    turns = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    assert (turns >= -1e-12).all(), f"{name}: a clockwise turn (not convex or not counter-clockwise)"
    # (curves are sampled: a rounded end may stop short of its length by under a millimetre)
    assert np.ptp(outline[:, 0]) == pytest.approx(length, abs=1e-3) and outline[:, 0].min() >= -1e-9
    assert np.ptp(outline[:, 1]) == pytest.approx(width, abs=1e-4)
    assert outline[:, 1].max() == pytest.approx(width / 2, abs=1e-4)


def test_the_slanted_head_ends_in_a_slant_and_the_nakiri_in_a_square_edge_corner():
    slanted = slanted_outline(0.1, 0.07, 0.016, 0.25)
    assert slanted[:, 0][slanted[:, 1] < -0.034].max() == pytest.approx(0.075)  # the edge side ends 25% short
    assert slanted[:, 0][slanted[:, 1] > 0.034].max() == pytest.approx(0.1)
    nakiri = nakiri_outline(0.15, 0.045)
    assert [0.15, -0.0225] in nakiri.round(6).tolist()  # the edge's front corner is square
    assert nakiri[:, 0][nakiri[:, 1] > 0.0224].max() < 0.15 - 0.02  # the spine's is rounded (radius 2.25 cm)


# ------------------------------------------------------------------------------------------------ the YAML
def test_every_set_has_a_family_for_every_class_and_novel_families_are_new():
    for cls in (CONFIG.task.source, *CONFIG.task.targets, *CONFIG.task.distractors):
        for family_set in FamilySet:
            assert CONFIG.families_of(cls, family_set), (cls, family_set)
        train = {f.name for f in CONFIG.families_of(cls, "train")}
        novel = {f.name for f in CONFIG.families_of(cls, "novel")}
        assert train and novel and not train & novel
    assert len(CONFIG.families_of("bottle", "train")) + len(CONFIG.families_of("bottle", "novel")) >= 4


def test_a_family_set_draws_only_its_families_and_records_them():
    """The scenes `KitchenSim.reset(seed)` builds (its draws, without the liquid's settling)."""
    from sim.kitchen import build_scene

    seen: dict[str, set[str]] = {s.value: set() for s in FamilySet}
    for family_set in FamilySet:
        # an imported object records its asset's <group>/<name>
        allowed = {(f.object_class, f.params["asset"] if f.shape == "asset" else f.name)
                   for cls in CONFIG.families for f in CONFIG.families_of(cls, family_set)}
        for seed in range(3):
            scene = build_scene(CONFIG, np.random.default_rng(seed), family_set=family_set)
            assert scene.family_set is family_set
            for obj in scene.objects:
                assert (obj.kind, obj.family) in allowed
                seen[family_set.value].add(f"{obj.kind}/{obj.family}")
    assert seen["primitives"] <= {f"{c}/primitive" for c in CONFIG.families}
    # three seeds already show more than one bottle family of the train set
    assert len({k for k in seen["train"] if k.startswith("bottle/")}) >= 2


def _write(tmp_path, raw) -> str:
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(raw))
    return str(path)


def test_bad_family_blocks_fail_with_one_line_naming_key_and_file(tmp_path):
    raw = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    raw["objects"]["cup"]["families"]["mug"]["height"] = [0.1, 0.08]
    path = _write(tmp_path, raw)
    with pytest.raises(SceneConfigError, match=r"task\.yaml: objects\.cup\.families\.mug\.height is the range "
                                               r"\[0\.1, 0\.08\], whose low end is above its high end"):
        TaskConfig.load(path)

    raw = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    for name in [n for n, f in raw["objects"]["bowl"]["families"].items() if f["split"] == "novel"]:
        del raw["objects"]["bowl"]["families"][name]
    path = _write(tmp_path, raw)
    with pytest.raises(SceneConfigError, match=r"task\.yaml: objects\.bowl\.families has no family with split "
                                               r"'novel'"):
        TaskConfig.load(path)

    raw = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    raw["objects"]["bottle"]["families"]["wine"]["shape"] = "teapot"
    with pytest.raises(SceneConfigError, match=r"objects\.bottle\.families\.wine\.shape is 'teapot'"):
        TaskConfig.load(_write(tmp_path, raw))

    raw = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    raw["objects"]["bottle"]["families"]["jar"]["body_radius"] = [0.03, 0.04]
    with pytest.raises(SceneConfigError, match=r"objects\.bottle\.families\.jar\.body_radius .*cannot be grasped"):
        TaskConfig.load(_write(tmp_path, raw))

    raw = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    del raw["objects"]["knife"]["families"]["chef"]["head_width"]
    with pytest.raises(SceneConfigError, match=r"objects\.knife\.families\.chef\.head_width is missing; add it \(shape 'tool' needs it\)"):
        TaskConfig.load(_write(tmp_path, raw))

    raw = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    del raw["objects"]["spatula"]["families"]["paddle"]["end_depth"]
    with pytest.raises(SceneConfigError, match=r"objects\.spatula\.families\.paddle\.end_depth is missing; add it"):
        TaskConfig.load(_write(tmp_path, raw))

    with pytest.raises(SceneConfigError, match=r"unknown object family set 'shiny'.*train.*novel.*primitives"):
        KitchenSim(family_set="shiny")
    with pytest.raises(SceneConfigError, match=r"objects\.bottle\.families has no family 'teapot'"):
        KitchenSim(families={"bottle": "teapot"})


# ------------------------------------------------------------------------------------------------ inner volume
def test_inner_volume_is_the_polygon_its_wall_encloses():
    """A hexagon of apothem 4 cm: a point in a corner (4.5 cm out, 4 cm / cos 30 deg = 4.62 cm) is inside, the same
    distance along a face normal is outside; the apothem follows the profile between floor and rim."""
    volume = InnerVolume(np.array([0.004, 0.1]), np.array([0.03, 0.04]), sides=6)
    top = 0.099
    corner = np.array([[0.045 * math.cos(math.pi / 6), 0.045 * math.sin(math.pi / 6), top]])
    face = np.array([[0.045, 0.0, top]])
    assert volume.contains(corner)[0] and not volume.contains(face)[0]
    low = np.array([[0.033, 0.0, 0.01], [0.029, 0.0, 0.01], [0.0, 0.0, 0.101], [0.0, 0.0, 0.002]])
    assert volume.contains(low).tolist() == [False, True, False, False]
    assert volume.contains(np.array([[0.0, 0.0, 0.002]]), below_floor=0.003)[0]


def test_the_collision_wall_of_a_profile_leaves_no_gap_a_particle_fits_through():
    """The boxes of a bent profile (a bowl's arc) cover every point of its mid-surface, at every angle and
    height: sample the revolved mid-surface densely and check each sample lies within some box."""
    profile = Profile(np.array([0.03, 0.05, 0.07, 0.08, 0.085]), np.array([0.005, 0.015, 0.03, 0.045, 0.06]),
                      0.005)
    pieces = wall_pieces(profile, sides=16)
    s = np.linspace(0, 1, 200)
    r = np.interp(s * (len(profile.radius) - 1), np.arange(len(profile.radius)), profile.radius)
    z = np.interp(s * (len(profile.height) - 1), np.arange(len(profile.height)), profile.height)
    angles = np.linspace(0, 2 * np.pi, 97)
    pts = np.array([[ri * math.cos(a), ri * math.sin(a), zi] for ri, zi in zip(r, z) for a in angles])
    covered = np.zeros(len(pts), dtype=bool)
    for piece in pieces:
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, piece.quat)
        local = (pts - piece.centre) @ rot.reshape(3, 3)
        covered |= np.all(np.abs(local) <= piece.half_size + 1e-7, axis=1)
    assert covered.all(), f"{(~covered).sum()} points of the wall's mid-surface lie in no box"


# ------------------------------------------------------------------------------------------------ no leaks
def _rest(sim: KitchenSim, seconds: float) -> None:
    sim.step(int(round(seconds / sim.model.opt.timestep)))


@pytest.mark.slow
@pytest.mark.parametrize("family", _family_names("bottle"))
def test_a_filled_bottle_of_every_family_keeps_its_liquid_for_10_s(family):
    sim = KitchenSim(families={"bottle": family}, distractor_count=0)
    sim.reset(11)
    family_block = CONFIG.family("bottle", family)
    assert sim.object("bottle").family == family_block.params.get("asset", family)  # an asset names itself
    _rest(sim, 10.0)
    m = sim.liquid_metrics()
    assert m.in_bottle_fraction == 1.0 and m.unstable is None and m.bottle_upright


def _drop_into(sim: KitchenSim, name: str) -> None:
    """Every particle on a grid inside the container's inner volume, its lowest layer 2 cm above the floor (so
    the liquid falls in and splashes against the walls)."""
    obj = sim.object(name)
    inner, r_p = obj.geometry.inner, sim.config.liquid.particle_radius
    body = sim.model.body(obj.name).id
    pitch = 2 * r_p + 0.002
    count = len(sim.scene.particle_bodies)
    points: list[tuple[float, float, float]] = []
    z = inner.floor_z + 0.02
    while len(points) < count:  # layer by layer, each as wide as the inside below it allows
        radius = float(inner.apothem(np.array([z - r_p]))[0]) - r_p - 0.003
        n = int(max(radius, 0.0) // pitch)
        points += [(i * pitch, j * pitch, z) for i in range(-n, n + 1) for j in range(-n, n + 1)
                   if math.hypot(i * pitch, j * pitch) <= radius]
        z += pitch
    local = np.array(points[:count])
    assert local[:, 2].max() < inner.rim_z, f"the {obj.family} {name} cannot take the liquid below its rim"
    world = local @ sim.data.xmat[body].reshape(3, 3).T + sim.data.xpos[body]
    for pname, p in zip(sim.scene.particle_bodies, world):
        adr = sim.model.jnt_qposadr[sim.model.body_jntadr[sim.model.body(pname).id]]
        sim.data.qpos[adr:adr + 7] = [*p, 1, 0, 0, 0]
        dof = sim.model.jnt_dofadr[sim.model.body_jntadr[sim.model.body(pname).id]]
        sim.data.qvel[dof:dof + 6] = 0
    mujoco.mj_forward(sim.model, sim.data)


CONTAINER_FAMILIES = [(cls, name) for cls in CONTAINERS for name in _family_names(cls)]


@pytest.mark.slow
@pytest.mark.parametrize("cls,family", CONTAINER_FAMILIES, ids=[f"{c}-{f}" for c, f in CONTAINER_FAMILIES])
def test_liquid_dropped_into_every_container_family_stays_inside_for_10_s(cls, family):
    sim = KitchenSim(target=cls, families={cls: family}, distractor_count=0)
    sim.reset(12)
    _drop_into(sim, cls)
    assert sim.liquid_metrics().poured_fraction == 1.0
    _rest(sim, 10.0)
    m = sim.liquid_metrics()
    assert m.poured_fraction == 1.0 and m.unstable is None, (cls, family, m)


@pytest.mark.slow
@pytest.mark.parametrize("cls,sides", [("cup", 6), ("pan", 8)])
def test_few_sided_primitive_containers_keep_and_count_all_their_liquid(tmp_path, cls, sides):
    """A 6-sided cup and an 8-sided pan: none of the liquid leaves through a corner, and all of it counts as
    inside; in the cup, particles rest in the wall's corners, beyond the inscribed circle (up to 15% for six
    sides), where a round-container rule lost them."""
    raw = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    raw["objects"][cls]["families"]["primitive"]["sides"] = sides
    # awake, the frictionless spheres slide on into the corners (asleep they stop where they first slow down):
    # the corners are where a round rule would miscount them
    raw["physics"]["sleep_tolerance"] = None
    path = tmp_path / "few_sides.yaml"
    path.write_text(yaml.safe_dump(raw))
    sim = KitchenSim(path, target=cls, distractor_count=0, family_set="primitives")
    sim.reset(13)
    _drop_into(sim, cls)
    _rest(sim, 10.0)
    points = sim.particle_positions()
    obj = sim.object(cls)
    body = sim.model.body(obj.name).id
    local = (points - sim.data.xpos[body]) @ sim.data.xmat[body].reshape(3, 3)
    inner = obj.geometry.inner
    # every particle rests within the wall's outer corners (nothing leaked) and is counted as poured
    assert np.all(np.hypot(local[:, 0], local[:, 1]) < obj.geometry.outer_radius / math.cos(math.pi / sides))
    assert np.all(local[:, 2] < inner.rim_z)
    assert sim.liquid_metrics().poured_fraction == 1.0
    beyond = np.hypot(local[:, 0], local[:, 1]) > inner.apothem(local[:, 2])
    assert beyond.any() or cls == "pan"  # 40 particles cover only the middle of a pan's floor


@pytest.mark.slow
def test_the_generator_renders_each_split_from_its_family_set(tmp_path):
    """train shows train families, test_novel only novel ones: each written image is exactly the render of its
    seed in that split's set (and no other), and each split's meta names its set."""
    import json

    import cv2

    from perception.generate import SPLIT_SEED_BASE, generate

    generate(tmp_path, {"train": 1, "test_novel": 1})
    for split, family_set in (("train", "train"), ("test_novel", "novel")):
        seed = SPLIT_SEED_BASE[split]
        meta = json.loads((tmp_path / split / "meta.json").read_text())
        assert meta["object_families"] == family_set
        written = cv2.imread(str(tmp_path / split / "rgb" / f"{seed:08d}.png"))[..., ::-1]
        renders = {}
        for other in ("train", "novel"):
            sim = KitchenSim(family_set=other)
            sim.reset(seed)
            renders[other] = sim.render(depth=False, labels=False).rgb
            families = {f.name for cls in CONFIG.families for f in CONFIG.families_of(cls, other)}
            assert {o.family for o in sim.scene.objects} <= families
        assert np.array_equal(written, renders[family_set])
        assert not np.array_equal(written, renders["novel" if family_set == "train" else "train"])
