"""The put-away task: the handle grasp from rendered tools, the verdict on placed tools, a dropped tool."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from perception.geometry import backproject
from perception.handle_grasp import NoHandleGrasp, handle_grasp
from pour.perception import OraclePerception
from pour.put_away.episode import WORKING_AFFORDANCE, PutAwayConfig, run_put_away_episode
from pour.put_away.verdict import ContainerPose, InnerVolume, ToolState, VerdictParams, judge_put_away
from scenes.iit_aff import AFFORDANCE_ID
from sim import KitchenSim, TaskConfig

VERDICT = VerdictParams(container_max_shift=0.02, container_max_tilt=0.35, rest_speed=0.02, over_rim_height=0.05,
                        wall_tolerance=0.005)
BOWL = InnerVolume(floor_z=0.005, rim_z=0.06, floor_radius=0.04, rim_radius=0.07)
UPRIGHT = ContainerPose(np.array([0.1, 0.5, 1.618]), np.eye(3))


def _tool(com, working, speed=0.0) -> ToolState:
    return ToolState(np.asarray(com, float), np.asarray(working, float), speed)


def test_a_tool_resting_inside_the_bowl_succeeds():
    v = judge_put_away(_tool([0.12, 0.5, 1.65], [0.1, 0.5, 1.63]), BOWL, UPRIGHT, UPRIGHT, VERDICT)
    assert v.success and v.placement == "inside" and v.failure_reason is None


def test_a_long_tool_across_the_rim_with_its_working_part_inside_succeeds():
    # centre of mass 1 cm above the rim, over the opening; the blade inside
    v = judge_put_away(_tool([0.15, 0.5, 1.688], [0.1, 0.5, 1.64]), BOWL, UPRIGHT, UPRIGHT, VERDICT)
    assert v.success and v.placement == "across_rim"


def test_a_tool_across_the_rim_with_its_working_part_outside_is_dropped():
    v = judge_put_away(_tool([0.15, 0.5, 1.688], [0.25, 0.5, 1.688]), BOWL, UPRIGHT, UPRIGHT, VERDICT)
    assert not v.success and v.placement == "outside" and v.failure_reason.value == "dropped"


def test_a_tool_on_the_counter_beside_the_bowl_is_dropped():
    v = judge_put_away(_tool([0.3, 0.5, 1.625], [0.33, 0.5, 1.62]), BOWL, UPRIGHT, UPRIGHT, VERDICT)
    assert not v.success and v.failure_reason.value == "dropped"
    # the detail says where each part lies from the opening: 20 - 7 cm beyond the rim, 1.618 + 0.06 - 1.625 below
    assert v.detail == ("the tool came to rest outside the container (its centre of mass 13.0 cm beyond the rim, "
                        "5.3 cm below it; its working part 16.0 cm beyond the rim, 5.8 cm below it)")


def test_a_knocked_over_or_pushed_container_fails_whatever_the_tool():
    tilt = 0.6
    tipped = ContainerPose(UPRIGHT.origin, np.array([[1, 0, 0], [0, math.cos(tilt), -math.sin(tilt)],
                                                     [0, math.sin(tilt), math.cos(tilt)]]))
    inside = _tool([0.1, 0.5, 1.65], [0.1, 0.5, 1.63])
    v = judge_put_away(inside, BOWL, UPRIGHT, tipped, VERDICT)
    assert not v.success and v.failure_reason.value == "container_knocked" and v.container_tilt_rad == pytest.approx(tilt)
    pushed = ContainerPose(UPRIGHT.origin + [0.03, 0.0, 0.0], np.eye(3))
    v = judge_put_away(_tool([0.13, 0.5, 1.65], [0.13, 0.5, 1.63]), BOWL, UPRIGHT, pushed, VERDICT)
    assert not v.success and v.failure_reason.value == "container_knocked" and v.container_shift_m == pytest.approx(0.03)


def test_a_tool_still_moving_is_not_a_success_yet():
    v = judge_put_away(_tool([0.1, 0.5, 1.65], [0.1, 0.5, 1.63], speed=0.3), BOWL, UPRIGHT, UPRIGHT, VERDICT)
    assert not v.success and v.failure_reason.value == "timeout"


def _tool_families() -> list[tuple[str, str]]:
    cfg = TaskConfig.load()
    return [(cls, f.name) for cls in WORKING_AFFORDANCE for f in cfg.families[cls]]


# Known shortfall: the grasp lands 3.3 mm (fish) and 3.9 mm (round) nearer the head than
# the handle's end minus `working_end_offset`: those heads' first points start a few mm past the handle's end.
SHORT_OF_3_MM = {("spatula", "round"), ("spatula", "fish")}


def _tool_family_cases() -> list:
    return [pytest.param(cls, family, marks=pytest.mark.xfail(strict=True, reason="3.3-3.9 mm along the handle"))
            if (cls, family) in SHORT_OF_3_MM else (cls, family) for cls, family in _tool_families()]


@pytest.mark.slow
@pytest.mark.parametrize("cls,family", _tool_family_cases())
def test_the_handle_grasp_of_every_tool_family_finds_its_axis_and_grasp_point(cls, family):
    """Rendered from the scene camera with ground-truth masks: the handle's axis within 3 deg of the tool's
    and the grasp point within 3 mm of the handle's axis, `working_end_offset` from the handle's end at the
    working part (at most its middle)."""
    sim = KitchenSim(families={cls: family})
    params = PutAwayConfig.from_task_config(sim.config).handle
    sim.reset(3, distractor_count=0, tool=cls)
    frame = sim.render(rgb=False, depth=True, labels=True)
    seen = {o.name: o for o in OraclePerception().perceive(frame, ()).objects}
    tool = seen[cls]

    def cloud(mask):
        return backproject(mask, frame.depth, frame.intrinsics, frame.world_from_camera)

    grasp = handle_grasp(cloud(tool.region(AFFORDANCE_ID["grasp"])),
                         cloud(tool.region(AFFORDANCE_ID[WORKING_AFFORDANCE[cls]])), params)
    body = sim.model.body(cls).id
    x_axis = sim.data.xmat[body].reshape(3, 3)[:2, 0]
    x_axis = x_axis / np.linalg.norm(x_axis)
    angle = math.degrees(math.acos(np.clip(float(np.dot(grasp.axis, x_axis)), -1.0, 1.0)))
    assert angle < 3.0
    handle = sim.model.geom(f"{cls}/handle/0").id
    handle_xy = sim.data.geom_xpos[handle][:2]
    closing = np.array([-x_axis[1], x_axis[0]])
    across = float(np.dot(grasp.centre[:2] - handle_xy, closing))
    # the handle's end at the working part: the farthest bounding-box corner along the tool's axis of every geom
    # labelled `grasp` (a neck or a ferrule is part of the handle)
    ends = []
    for name, affordance in sim.object(cls).geometry.geom_affordance.items():
        if affordance != AFFORDANCE_ID["grasp"]:
            continue
        g = sim.model.geom(name).id
        centre, half = sim.model.geom_aabb[g][:3], sim.model.geom_aabb[g][3:]
        corners = centre + half * np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
        world = corners @ sim.data.geom_xmat[g].reshape(3, 3).T + sim.data.geom_xpos[g]
        ends.append(float(np.max((world[:, :2] - sim.data.xpos[body][:2]) @ x_axis)))
    handle_end = max(ends)
    along = float(np.dot(grasp.centre[:2] - sim.data.xpos[body][:2], x_axis))
    expected_along = max(handle_end - params.working_end_offset,
                         float(np.dot(handle_xy - sim.data.xpos[body][:2], x_axis)))
    assert abs(across) < 0.003
    assert abs(along - expected_along) < 0.003


def test_a_handle_with_no_working_part_in_view_gives_no_grasp():
    rng = np.random.default_rng(0)
    handle = np.column_stack([rng.uniform(-0.05, 0.05, 200), rng.uniform(-0.009, 0.009, 200), np.full(200, 1.63)])
    with pytest.raises(NoHandleGrasp, match="working part"):
        handle_grasp(handle, handle[:3], PutAwayConfig.from_task_config(TaskConfig.load()).handle)


@pytest.mark.slow
def test_an_episode_whose_fingers_open_after_the_lift_ends_dropped():
    record = run_put_away_episode(4, perception="oracle", release_after="lift")
    assert not record.success and record.failure_reason == "dropped" and record.placement == "outside"


@pytest.mark.slow
def test_a_handle_that_no_straight_joint_route_reaches_is_reached_along_a_planned_path():
    # seed 73018: a bread knife into a pan, every straight joint route to above its handle passes the counter's
    # clutter closer than the IK's margin
    unplanned = run_put_away_episode(73018, perception="oracle", config_overrides=["planning.enabled=false"])
    assert not unplanned.success and unplanned.failure_reason == "ik_infeasible"
    assert "no joint move to above the handle" in unplanned.failure_detail
    assert not unplanned.to_dict().get("planned_motions")
    planned = run_put_away_episode(73018, perception="oracle")
    assert planned.success, planned.failure_detail
    (motion,) = planned.to_dict()["planned_motions"]
    assert motion["motion"] == "approach" and motion["planner"] == "RRTConnect" and motion["duration_s"] > 0


def test_the_carried_tool_is_lifted_over_the_obstacles_its_sweep_passes_near_and_no_other():
    from control.put_away import PutAwayTargets
    from control.put_away_placing import Placing

    motion = PutAwayConfig.from_task_config(TaskConfig.load()).motion
    near = (0.2, 0.05, 0.03, 1.90)  # 5 cm beside the straight path of the hand
    far = (0.2, 0.30, 0.03, 2.00)  # 30 cm beside it: the 10 cm tool never comes near
    aside = (0.2, -0.14, 0.03, 1.95)  # 14 cm beside the path: reached only by a tool turning across it
    targets = PutAwayTargets(grasp_centre=np.array([0.0, 0.0, 1.63]), axis=np.array([1.0, 0.0]),
                             closing=np.array([0.0, 1.0]), width=0.02, tool_bottom_z=1.618, reach=0.1, tail=0.1,
                             opening_centre=np.array([0.5, 0.0, 1.68]), opening_radius=0.08,
                             passing=(near, far, aside))
    base = np.zeros(3)
    placing = Placing(targets, motion, base)
    assert placing.swept_top(np.array([0.4, 0.0]), np.array([1.0, 0.0])) == pytest.approx(1.90)
    # turned a half turn on the way, the tool lies across the path half way and reaches the obstacle aside
    assert placing.swept_top(np.array([0.4, 0.0]), np.array([-1.0, 0.0])) == pytest.approx(1.95)
    targets_clear = PutAwayTargets(**{**targets.__dict__, "passing": (far,)})
    assert Placing(targets_clear, motion, base).swept_top(np.array([0.4, 0.0]), np.array([1.0, 0.0])) == -np.inf


def test_the_release_puts_the_grasp_inside_the_near_rim_as_far_as_the_far_wall_allows():
    """The released tool's footprint along +x over an opening of radius 7.7 cm at the origin: a spatula (head
    centre 5.5 cm ahead of the grasp, far end 10 cm) is moved in from its head-centred place until its grasp is
    `grasp_inset` inside the near rim; a long knife stays at the far-wall bound; a hammer whose centred place
    already has its grasp inside keeps that place."""
    from control.put_away import PutAwayTargets
    from control.put_away_placing import Placing

    motion = PutAwayConfig.from_task_config(TaskConfig.load()).motion
    axis = np.array([1.0, 0.0])

    def grasp_x(reach: float, working_along: float) -> float:
        targets = PutAwayTargets(grasp_centre=np.array([0.0, -0.3, 1.63]), axis=axis, closing=np.array([0.0, 1.0]),
                                 width=0.02, tool_bottom_z=1.618, reach=reach, tail=0.15,
                                 opening_centre=np.array([0.0, 0.0, 1.68]), opening_radius=0.077,
                                 passing=(), working_along=working_along)
        far_end, _ = Placing(targets, motion, np.zeros(3)).release_segment(axis)
        assert far_end[0] <= 0.077 - motion.far_end_inset + 1e-9  # never nearer the far wall
        return float(far_end[0] - reach)

    assert motion.grasp_inset == pytest.approx(0.035)
    assert grasp_x(0.10, 0.055) == pytest.approx(-(0.077 - 0.035))  # head-centred it would be at -5.5 cm
    assert grasp_x(0.20, 0.10) == pytest.approx(0.077 - 0.015 - 0.20)  # the far-wall bound wins
    assert grasp_x(0.06, 0.03) == pytest.approx(-0.03)  # centred, the grasp 4.7 cm inside already


@pytest.mark.parametrize("closing", [(0.0, 1.0), (0.0, -1.0), (0.6, -0.8)])
def test_the_release_pitch_dips_the_tools_far_end_and_keeps_the_fingers_closing_axis(closing):
    from control.put_away import top_down_rotation
    from control.put_away_placing import pitched

    closing = np.asarray(closing)
    along = np.array([-closing[1], closing[0]])  # the tool lies across the fingers' closing axis
    level = top_down_rotation(closing).as_matrix()
    turned = pitched(top_down_rotation(closing), along, 0.4).as_matrix()
    assert np.allclose(turned.T @ turned, np.eye(3)) and np.linalg.det(turned) == pytest.approx(1.0)
    assert np.allclose(turned[:, 1], level[:, 1])  # the closing axis stays
    # the hand-frame direction that pointed along the tool now points 0.4 rad below the horizontal, same heading
    far = turned @ (level.T @ np.array([*along, 0.0]))
    assert far[2] == pytest.approx(-math.sin(0.4)) and np.allclose(far[:2], math.cos(0.4) * along)
