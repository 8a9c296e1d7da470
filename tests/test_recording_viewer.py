"""What the Rerun viewer relies on in a recorded episode, read back with Rerun's own reader: shaded meshes, solid
boxes, MJCF entity names, the default blueprint's views and origins, the time series and their units, the legend
colours, and perception results hidden in 3D once their object moves. Also the depth-edge filter of the recorded
affordance points."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun.chunk as rc

from pour.blueprint import CAMERA_VIEW, KITCHEN_VIEW, POUR_VIEW, SERIES, WORKSPACE_EYE, WORKSPACE_VIEW
from pour.recording import depth_edges
from scenes.iit_aff import AFFORDANCES

SOLID = 3  # rerun FillMode.Solid


@pytest.fixture(scope="module")
def recording(recorded_oracle_episode) -> Path:
    path, outcome = recorded_oracle_episode
    assert outcome.success
    return path


@pytest.fixture(scope="module")
def entities(recording) -> dict[str, list]:
    """Entity path -> its record batches (static and temporal) in the recording store."""
    out: dict[str, list] = {}
    for chunk in rc.RrdReader(recording).store().stream():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def _column(batches: list, name: str) -> list:
    """Every row's value of component column `name` over `batches` (rows without it skipped)."""
    return [v for b in batches if name in b.schema.names for v in b.column(name).to_pylist() if v is not None]


def _times(batches: list, name: str) -> list[float]:
    """Simulated times (s) of the rows that carry component column `name`."""
    return [t.total_seconds() for b in batches if name in b.schema.names and "sim_time" in b.schema.names
            for t, v in zip(b.column("sim_time").to_pylist(), b.column(name).to_pylist()) if v is not None]


@pytest.mark.slow
def test_every_mesh_has_a_normal_per_vertex(entities):
    meshes = {p: b for p, b in entities.items() if _column(b, "Mesh3D:vertex_positions")}
    assert "/world/scene/robot/link3" in meshes and len(meshes) >= 20
    for path, batches in meshes.items():
        positions, normals = _column(batches, "Mesh3D:vertex_positions"), _column(batches, "Mesh3D:vertex_normals")
        assert len(normals) == len(positions), path
        for p, n in zip(positions, normals):
            assert len(n) == len(p), path
            assert np.allclose(np.linalg.norm(np.asarray(n), axis=1), 1.0, atol=1e-3), path


@pytest.mark.slow
def test_boxes_cylinders_and_capsules_are_solid(entities):
    for kind, size in (("Boxes3D", "half_sizes"), ("Cylinders3D", "lengths"), ("Capsules3D", "lengths")):
        modes = {p: _column(b, f"{kind}:fill_mode") for p, b in entities.items()
                 if p.startswith("/world/scene") and _column(b, f"{kind}:{size}")}
        assert modes, kind
        assert all(m and all(v == [SOLID] or v == SOLID for v in m) for m in modes.values()), (kind, modes)


@pytest.mark.slow
def test_entities_are_named_from_the_mjcf(entities):
    paths = set(entities)
    for expected in ("/world/scene/robot/pedestal", "/world/scene/robot/link0", "/world/scene/robot/link7",
                     "/world/scene/robot/leftfinger", "/world/scene/bottle/body", "/world/scene/bottle/neck",
                     "/world/scene/kitchen/counters"):
        assert expected in paths, expected
    assert not [p for p in paths if re.search(r"/(g\d+|body_\d+)(/|$)", p)]  # no geom or body index names
    assert not [p for p in paths if "mocap" in p]  # no transform without geometry
    # the kitchen's welded parts are static data; the bottle's pose moves over time
    assert all(b.num_rows and "sim_time" not in b.schema.names for b in entities["/world/scene/kitchen/counters"])
    assert len(_times(entities["/world/scene/bottle"], "Transform3D:translation")) > 10


def _latest_blueprint(recording: Path) -> list:
    """Record batches of the blueprint sent last (the viewer's default): the one with the latest log time."""
    reader = rc.RrdReader(recording)
    stores = [[c.to_record_batch() for c in reader.store(store=s).stream()] for s in reader.blueprints()]
    assert len(stores) == 2  # one when the recording starts, one at its end with the pour's window (none per look)

    def sent(batches: list) -> int:
        return max(b.column("log_time").cast(pa.int64()).to_numpy().max() for b in batches
                   if "log_time" in b.schema.names)

    return max(stores, key=sent)


def _property(entities: dict, name: str) -> dict:
    batch = entities[f"/__properties/{name}"][-1]
    return {n: batch.column(n)[0].as_py() for n in batch.schema.names if ":" not in n and n != "rerun.controls.RowId"}


@pytest.mark.slow
def test_the_blueprint_names_its_views_and_origins(recording, entities):
    views, eyes, pour_range = {}, [], None
    for batch in _latest_blueprint(recording):
        if "ViewBlueprint:display_name" in batch.schema.names:
            name = batch.column("ViewBlueprint:display_name")[0].as_py()[0]
            views[name] = (batch.column("ViewBlueprint:class_identifier")[0].as_py()[0],
                           batch.column("ViewBlueprint:space_origin")[0].as_py()[0])
        if "EyeControls3D:position" in batch.schema.names:
            eyes.append((batch.column("EyeControls3D:position")[0].as_py()[0],
                         batch.column("EyeControls3D:look_target")[0].as_py()[0]))
        if "TimeAxis:view_range" in batch.schema.names:
            pour_range = batch.column("TimeAxis:view_range")[0].as_py()[0]
    assert views[WORKSPACE_VIEW] == ("3D", "world") and views[KITCHEN_VIEW] == ("3D", "world")
    # only the workspace view has its eye set: aimed at this episode's bottle and container (the view property)
    (eye, look_at), = eyes
    view = _property(entities, "view")
    assert np.allclose(eye, view["eye"], atol=1e-5) and np.allclose(look_at, view["look_at"], atol=1e-5)
    assert not np.allclose(eye, WORKSPACE_EYE, atol=0.05)
    bases = [np.ravel(_column(entities[f"/world/scene/{b}"], "Transform3D:translation")[0])[:3]
             for b in ("bottle", _property(entities, "episode")["target"][0])]
    assert np.min(np.array(bases)[:, :2], 0).tolist() <= list(look_at[:2]) <= np.max(np.array(bases)[:, :2], 0).tolist()
    # no view title names a time (each result names its look in its data)
    assert views[CAMERA_VIEW] == ("2D", "camera") and not [n for n in views if re.search(r"\d s\b|t = ", n)]
    assert views["Predicted affordances"] == ("2D", "camera") == views["Ground-truth affordances"]
    assert views["Affordance colours"] == ("2D", "legend")
    assert views["Phases"] == ("TextLog", "log/phases") and views["Outcome"] == ("TextDocument", "log/outcome")
    plots = {origin for kind, origin in views.values() if kind == "TimeSeries"}
    assert plots == {"metrics", "robot/joints", "robot/gripper_width_mm", "control/tool_position_error_mm",
                     "control/tool_rotation_error_deg"}
    units = {n: re.search(r"\((rad|m|mm|deg|fraction)\)$", n) for n, (k, _) in views.items() if k == "TimeSeries"}
    assert all(units.values()), units  # one unit per plot, in its title
    # the pour plot spans the ticks with liquid in flight, and is seconds wide, not the whole episode
    flying = [t for t, v in zip(_times(entities["/metrics/in_flight_fraction"], "Scalars:scalars"),
                                _column(entities["/metrics/in_flight_fraction"], "Scalars:scalars")) if v[0] >= 0.05]
    assert views[POUR_VIEW] == ("TimeSeries", "metrics") and pour_range is not None
    start, end = pour_range["start"] / 1e9, pour_range["end"] / 1e9
    assert start < min(flying) < max(flying) < end and end - start < 6.0


@pytest.mark.slow
def test_the_time_series_exist_with_their_units(entities):
    for path, (name, _) in SERIES.items():
        batches = entities["/" + path]
        assert len(_column(batches, "Scalars:scalars")) > 100, path
        assert _column(batches, "SeriesLines:names") == [[name]], path
        assert re.search(r"\((fraction|m|mm|deg|rad)\)$", name), name
    in_flight = [v[0] for v in _column(entities["/metrics/in_flight_fraction"], "Scalars:scalars")]
    spilled = [v[0] for v in _column(entities["/metrics/spilled_fraction"], "Scalars:scalars")]
    assert max(in_flight) > 0.05 and max(spilled) < 0.1  # the stream counts as in flight, not as spilled


@pytest.mark.slow
def test_the_legend_tells_every_affordance_apart(entities):
    context = _column(entities["/"], "AnnotationContext:context")[0][0]
    infos = {c["class_id"]: c["class_description"]["info"] for c in context}
    assert infos[0]["color"] & 0xFF == 0  # background transparent: masks only
    colors = {infos[i]["label"]: np.array([(infos[i]["color"] >> s) & 0xFF for s in (24, 16, 8)])
              for i in range(1, len(AFFORDANCES))}
    assert set(colors) == set(AFFORDANCES[1:])
    assert np.abs(colors["support"] - colors["w-grasp"]).sum() > 100  # the paper's two olives, told apart
    legend = _column(entities["/legend/swatches"], "Points2D:class_ids")[0]
    assert sorted(legend) == list(range(1, len(AFFORDANCES)))


@pytest.mark.slow
def test_perception_is_hidden_in_3d_once_its_object_moves(entities):
    seen = _times(entities["/camera/rgb"], "EncodedImage:blob")
    phases = list(zip(_times(entities["/log/phases"], "TextLog:text"), _column(entities["/log/phases"], "TextLog:text")))
    grasp = next(t for t, text in phases if "phase grasp" in text[0])
    lift = next(t for t, text in phases if "phase lift" in text[0])
    # the images the perception saw: the first look's, and the look before the pour (after the lift)
    assert seen[0] == pytest.approx(0.3) and len(seen) == 2 and seen[1] >= lift
    cleared = _times(entities["/world/targets/grasp_pose"], "Clear:is_recursive")
    assert len(cleared) == 1 and grasp < cleared[0] < seen[1]  # cleared when the bottle leaves, after the grasp
    # the bottle's points: cleared when it leaves, logged again in the hand by the second look, cleared as it moves on
    cleared = _times(entities["/world/affordance_points/bottle"], "Clear:is_recursive")
    assert len(cleared) == 2 and grasp < cleared[0] < seen[1] < cleared[1]
    # the pan stays put: its pour point and points go when the tilt begins (they would cover the stream), its
    # opening stays
    tilt = [t for t, text in zip(_times(entities["/log/phases"], "TextLog:text"),
                                 _column(entities["/log/phases"], "TextLog:text")) if "phase tilt" in text[0]]
    assert _times(entities["/world/targets/pour_point"], "Clear:is_recursive") == tilt
    assert _times(entities["/world/affordance_points/pan"], "Clear:is_recursive") == tilt
    assert not _times(entities["/world/targets/container_opening"], "Clear:is_recursive")


def test_depth_edges_drop_a_mask_that_spills_onto_the_background():
    depth = np.full((20, 20), 1.5, dtype=np.float32)  # the counter
    depth[5:15, 5:10] = 1.2  # an object 30 cm in front of it
    edges = depth_edges(depth, max_span=0.02)
    assert edges[5:15, 4].all() and edges[5:15, 5].all() and edges[5:15, 9].all() and edges[5:15, 10].all()
    assert not edges[7:13, 6:9].any() and not edges[:, 14:].any()  # flat surfaces keep every pixel
    too_wide = np.zeros_like(edges)
    too_wide[5:15, 4:11] = True  # a mask one pixel too wide on each side
    kept = too_wide & ~edges
    assert kept.any() and np.all(depth[kept] == pytest.approx(1.2))  # nothing left on the counter


def test_every_geom_kind_becomes_a_solid_shape_in_its_body_frame():
    import mujoco

    from pour.scene_entities import SceneShapes, visual_parts

    model = mujoco.MjModel.from_xml_string("""
    <mujoco><asset><mesh name="tet" vertex="0 0 0  1 0 0  0 1 0  0 0 1"/></asset><worldbody><body name="thing">
      <geom name="thing/a/0" type="sphere" size="0.1" pos="1 0 0"/>
      <geom name="thing/a/1" type="ellipsoid" size="0.1 0.2 0.3"/>
      <geom name="thing/b/2" type="capsule" size="0.05 0.2" pos="0 0 1"/>
      <geom name="thing/b/3" type="mesh" mesh="tet" pos="0 2 0" euler="0 0 90"/>
    </body></worldbody></mujoco>""")
    body = model.body("thing").id
    parts = visual_parts(model, body)
    assert set(parts) == {"a", "b"}
    shapes = SceneShapes(model)
    sphere_and_ellipsoid = shapes.part_archetypes(parts["a"])
    assert [type(a).__name__ for a in sphere_and_ellipsoid] == ["Ellipsoids3D"]
    half = sphere_and_ellipsoid[0].half_sizes.as_arrow_array().to_pylist()
    assert np.allclose(half, [[0.1, 0.1, 0.1], [0.1, 0.2, 0.3]])
    capsule, mesh = shapes.part_archetypes(parts["b"])
    assert np.allclose(capsule.translations.as_arrow_array().to_pylist(), [[0.0, 0.0, 0.8]])  # its -z end
    positions = np.asarray(mesh.vertex_positions.as_arrow_array().to_pylist())
    normals = np.asarray(mesh.vertex_normals.as_arrow_array().to_pylist())
    assert positions.shape == normals.shape and np.allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-5)
    assert positions[:, 1].min() >= 2.0 - 1e-6  # moved into the body frame by the geom's pose
