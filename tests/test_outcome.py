"""control.sequencer: how a pick-and-pour ends, on a fake robot.

The robot is the kitchen's MuJoCo model (for the joint and body names the skills look up) behind a fake whose
liquid reading and stability check the test sets; the phases are scripted: each returns the `SkillResult` the
test names. So every failure reason, the spilled / timeout boundary and a dropped bottle are reached in
milliseconds, and a property check over many random endings shows that no episode can end without a reason.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pytest

from control import FAILURE_REASONS, FailureReason, PickAndPour, PlanInfeasible, SkillResult
from control.ik import IKTimer
from control.outcome import PourPlacement
from pour.episode import franka_spec, load_control_params
from sim import KitchenSim, TaskConfig

PHASES = ("approach", "grasp", "verify", "lift", "transport", "tilt", "hold", "untilt", "return", "place", "retreat")
STEP_REASONS = ("ik_infeasible", "grasp_failed", "grasp_slipped", "sim_unstable", "timeout")  # what skills return
PARTICLES = 40
CONTROL = load_control_params(TaskConfig.load())
FRANKA = franka_spec(TaskConfig.load())
PARAMS = CONTROL.sequencer


@dataclass
class Liquid:
    """A liquid reading: fractions of all particles."""

    poured_fraction: float
    spilled_fraction: float
    in_bottle_fraction: float


def liquid(poured: int, spilled: int) -> Liquid:
    """The reading for `poured` and `spilled` of the 40 particles; the rest are in the bottle."""
    return Liquid(poured / PARTICLES, spilled / PARTICLES, (PARTICLES - poured - spilled) / PARTICLES)


class FakeRobot:
    """The kitchen model's names and state, with the liquid reading and the instability set by the test."""

    def __init__(self, sim: KitchenSim):
        self.model, self.data = sim.model, sim.data
        self._q = sim.arm_qpos()
        self.liquid = liquid(PARTICLES, 0)
        self.unstable: str | None = None

    def arm_qpos(self) -> np.ndarray:
        return self._q.copy()

    def liquid_metrics(self) -> Liquid:
        return self.liquid

    def instability(self) -> str | None:
        return self.unstable


class StubIK:
    """What the sequencer's outcome reads of the IK (its timer) and what the skills call at construction."""

    def __init__(self):
        self.timer = IKTimer()

    def reset(self, q: np.ndarray) -> None:
        self.q = np.asarray(q, dtype=float)

    def carried_bottle(self) -> None:
        return None  # not carrying

    def release_bottle(self) -> None:
        pass


@pytest.fixture(scope="module")
def kitchen() -> KitchenSim:
    sim = KitchenSim(target="cup", distractor_count=0)
    sim.reset(0)
    return sim


@dataclass(frozen=True)
class StubPlan:
    """What the pick-up loop reads of a plan when every phase is scripted."""

    approach_pitch: float = 0.0
    approach_yaw: float = 0.0
    grasp_height: float = 0.0  # m above the bottle's base
    pour_placement: PourPlacement = PourPlacement(0.0, 140.0, 0.0)
    may_touch_target_handle: bool = False


@dataclass(frozen=True)
class StubTargets:
    """What the pick-up loop reads of the targets: the grasp's height (m above the bottle's base)."""

    grasp: Any
    obstacles: tuple = ()


class Grasp:
    def __init__(self, height: float):
        self.height = height


class StubLookout:
    """Counts the new looks; before the grasp it gives targets whose grasp height tells the looks apart."""

    def __init__(self, sees_nothing: bool = False):
        self.grasp_looks = 0
        self.pour_looks = 0
        self.sees_nothing = sees_nothing

    def before_grasp(self):
        self.grasp_looks += 1
        return None if self.sees_nothing else StubTargets(Grasp(0.1 + 0.01 * self.grasp_looks))

    def before_pour(self, targets):
        self.pour_looks += 1
        return None


def scripted(kitchen: KitchenSim, results: dict[str, SkillResult | list[SkillResult]] | None = None,
             plan_error: str | None = None, plans: int = 5, params=PARAMS,
             lookout: StubLookout | None = None) -> tuple[PickAndPour, FakeRobot, list[str]]:
    """A sequencer whose candidate plans (`plans` of them for each set of targets) are feasible, or whose planning
    raises `plan_error` at once, and whose phases return `results` (default ok; a list is used up one result per
    run of that phase, its last one repeating); the list it returns fills with the phases as they run."""
    robot = FakeRobot(kitchen)
    seq = PickAndPour(robot, StubIK(), targets=StubTargets(Grasp(0.1)), robot_base=np.zeros(3), params=params,
                      skill_params=CONTROL.skills, franka=FRANKA, lookout=lookout)
    ran: list[str] = []
    runs: dict[str, int] = {}

    def candidate_plans():
        if plan_error is not None:
            raise PlanInfeasible(plan_error)
        for k in range(plans):
            yield StubPlan(approach_yaw=0.1 * k, grasp_height=seq.targets.grasp.height)
        raise PlanInfeasible("no other approach is feasible")

    def phase(name: str, _fn) -> SkillResult:
        ran.append(name)
        scripted_result = (results or {}).get(name, SkillResult.success())
        if isinstance(scripted_result, list):
            k = runs.get(name, 0)
            runs[name] = k + 1
            return scripted_result[min(k, len(scripted_result) - 1)]
        return scripted_result

    seq.plans, seq._phase = candidate_plans, phase
    return seq, robot, ran


ONE_ATTEMPT = replace(PARAMS, grasp_attempts=1)


def test_a_full_pour_succeeds_without_a_reason(kitchen):
    seq, robot, ran = scripted(kitchen)
    robot.liquid = liquid(38, 1)
    out = seq.run()
    assert ran == list(PHASES)
    assert out.success and out.failure_reason is None and not out.bottle_dropped
    assert (out.poured_fraction, out.spilled_fraction, out.in_bottle_fraction) == (38 / 40, 1 / 40, 1 / 40)


@pytest.mark.parametrize("phase, reason", [("approach", "ik_infeasible"), ("grasp", "grasp_failed"),
                                           ("tilt", "sim_unstable"), ("hold", "timeout"),
                                           ("place", "ik_infeasible")])
def test_a_failing_phase_ends_the_episode_with_its_reason(kitchen, phase, reason):
    seq, robot, ran = scripted(kitchen, {phase: SkillResult.failure(reason, "what went wrong")}, params=ONE_ATTEMPT)
    robot.liquid = liquid(36, 0)  # even with the liquid poured: the first failure is the outcome
    out = seq.run()
    assert ran == list(PHASES[:PHASES.index(phase) + 1])  # nothing runs after the failing phase
    assert not out.success and out.failure_reason == reason
    assert out.failure_detail == f"{phase}: what went wrong" and not out.bottle_dropped


def test_an_infeasible_plan_fails_before_moving(kitchen):
    seq, robot, ran = scripted(kitchen, plan_error="grasp pose unreachable (40 mm, 3 deg)")
    robot.liquid = liquid(0, 0)
    out = seq.run()
    assert ran == [] and not out.success
    assert (out.failure_reason, out.failure_detail) == ("ik_infeasible", "grasp pose unreachable (40 mm, 3 deg)")
    assert out.in_bottle_fraction == 1.0


def test_a_grasp_that_slips_in_transport_drops_the_bottle(kitchen):
    seq, robot, ran = scripted(kitchen, {"transport": SkillResult.failure("grasp_slipped", "finger gap 2 mm")})
    robot.liquid = liquid(0, 40)
    out = seq.run()
    assert ran[-1] == "transport" and not out.success
    assert out.failure_reason == "grasp_slipped" and out.bottle_dropped


def test_a_dropped_bottle_is_a_failure_even_when_the_liquid_landed_in_the_container(kitchen):
    seq, robot, _ = scripted(kitchen)
    robot.liquid = liquid(40, 0)
    out = seq._outcome(None, "", 0.0, dropped=True)
    assert not out.success and out.bottle_dropped
    assert out.failure_reason == "grasp_slipped" and "left the hand" in out.failure_detail


def test_a_retreat_the_ik_cannot_finish_is_a_warning_not_a_failure(kitchen):
    seq, robot, ran = scripted(kitchen, {"retreat": SkillResult.failure("ik_infeasible", "IK residual 12 mm")})
    robot.liquid = liquid(35, 2)
    out = seq.run()
    assert ran == list(PHASES) and out.success and out.failure_reason is None
    assert out.failure_detail == "retreat: IK residual 12 mm"


def test_an_unstable_simulation_at_the_end_fails_even_with_the_liquid_poured(kitchen):
    seq, robot, _ = scripted(kitchen)
    robot.liquid, robot.unstable = liquid(40, 0), "non-finite state (NaN or inf in qpos/qvel)"
    out = seq.run()
    assert not out.success and out.failure_reason == "sim_unstable"
    assert out.failure_detail == "non-finite state (NaN or inf in qpos/qvel)"


@pytest.mark.parametrize("poured, spilled, reason", [
    (32, 0, None),  # exactly success_poured_fraction (0.8) poured: success
    (31, 9, "spilled"), (31, 5, "spilled"),  # spilled at least as much as is left in the bottle
    (30, 5, "spilled"),  # spilled == left in the bottle: spilled
    (30, 4, "timeout"),  # less spilled than left in the bottle: the pour did not finish
    (4, 9, "spilled"),  # more than spill_fraction_limit (0.2) spilled, though more is left in the bottle
    (4, 8, "timeout"),  # exactly spill_fraction_limit spilled, more left in the bottle
    (0, 0, "timeout"),  # nothing left the bottle
])
def test_the_final_liquid_decides_between_success_spilled_and_timeout(kitchen, poured, spilled, reason):
    assert PARAMS.success_poured_fraction == 0.8 and PARAMS.spill_fraction_limit == 0.2  # the cases' premise
    seq, robot, _ = scripted(kitchen)
    robot.liquid = liquid(poured, spilled)
    out = seq.run()
    assert out.failure_reason == reason and out.success == (reason is None)
    if reason is not None:
        assert out.failure_detail == (f"poured {poured / 40:.2f}, spilled {spilled / 40:.2f}, "
                                      f"left in bottle {(40 - poured - spilled) / 40:.2f}")


def test_no_random_ending_is_a_failure_without_a_reason_or_a_success_with_one(kitchen):
    """Property over 3000 random endings (seeded): random liquid fractions, stability, a dropped bottle or not,
    and a random step failure (or none) handed to the outcome; then 300 random scripted runs."""
    rng = np.random.default_rng(20)
    seq, robot, _ = scripted(kitchen)
    for _ in range(3000):
        poured, spilled, in_bottle = rng.dirichlet(rng.uniform(0.2, 3.0, 3))
        robot.liquid = Liquid(float(poured), float(spilled), float(in_bottle))
        robot.unstable = "exploded" if rng.random() < 0.2 else None
        dropped = bool(rng.random() < 0.2)
        given = None if rng.random() < 0.5 else str(rng.choice(STEP_REASONS))
        out = seq._outcome(given, "", 0.0, dropped)
        assert out.success == (out.failure_reason is None)
        assert out.success or out.failure_reason in set(FAILURE_REASONS) - {"error"}, out.failure_reason
        if given is not None:
            assert out.failure_reason == given  # the first cause is the one reported
        if out.success:
            assert poured >= PARAMS.success_poured_fraction and robot.unstable is None and not dropped
        else:
            assert given is not None or dropped or robot.unstable is not None or \
                poured < PARAMS.success_poured_fraction
    for _ in range(300):
        phase = str(rng.choice(PHASES))
        results = {phase: SkillResult.failure(str(rng.choice(STEP_REASONS)), "x")} if rng.random() < 0.7 else {}
        seq, robot, _ = scripted(kitchen, results)
        poured = int(rng.integers(0, PARTICLES + 1))
        robot.liquid = liquid(poured, int(rng.integers(0, PARTICLES - poured + 1)))
        out = seq.run()
        assert out.success == (out.failure_reason is None)
        assert out.success or out.failure_reason in set(FAILURE_REASONS) - {"error"}
        if out.success:  # only a retreat the IK could not finish may fail without failing the episode
            assert poured >= 32 and (not results or (phase, results[phase].reason) == ("retreat", "ik_infeasible"))


def test_failure_reasons_are_one_enum_and_records_carry_their_strings():
    from pour.evaluate.jobs import ERROR

    assert ERROR == FailureReason.ERROR.value  # the runner's crash records use the enum's value
    assert FAILURE_REASONS == tuple(r.value for r in FailureReason) and "error" in FAILURE_REASONS
    assert f"{FailureReason.SPILLED}" == str(FailureReason.SPILLED) == "spilled"
    assert SkillResult.failure("grasp_failed").reason is FailureReason.GRASP_FAILED
    with pytest.raises(ValueError):
        SkillResult.failure("grasp_faild")  # a misspelt reason is an error, not a new reason
    from control import PourResult

    record = PourResult(False, failure_reason=FailureReason.IK_INFEASIBLE).to_dict()
    assert type(record["failure_reason"]) is str and record["failure_reason"] == "ik_infeasible"
    assert PourResult(False, failure_reason="spilled").failure_reason is FailureReason.SPILLED
    with pytest.raises(ValueError, match="a success exactly when it names no failure reason"):
        PourResult(True, failure_reason=FailureReason.SPILLED)
    with pytest.raises(ValueError, match="a success exactly when it names no failure reason"):
        PourResult(False)


def test_an_episode_record_is_frozen_and_flattens_its_result():
    import dataclasses

    from control import PourResult
    from pour.record import EpisodeRecord

    result = PourResult(False, 0.5, 0.4, 0.1, FailureReason.SPILLED, "poured 0.50", {"tilt": 3.5}, wall_time=2.0)
    record = EpisodeRecord(7, "cup", "oracle", "train", result, {"bottle": "wine"}, wall_time=9.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        record.seed = 8
    assert (record.success, record.failure_reason, record.poured_fraction) == (False, FailureReason.SPILLED, 0.5)
    for name in ("in_bottle_fraction", "failure_detail", "phase_times", "tracking", "ik_time_ms", "bottle_dropped"):
        assert getattr(record, name) == getattr(result, name), name  # every result field reads through
    flat = record.to_dict()
    assert flat["failure_reason"] == "spilled" and flat["seed"] == 7 and flat["families"] == {"bottle": "wine"}
    assert flat["wall_time"] == 9.0  # the whole episode's, not the controller's
    assert set(flat) >= {"phase_times", "tracking", "ik_time_ms", "detections", "targets", "objects"}
    assert flat["pour_placement"] is None  # no pour planned
    placed = replace(result, pour_placement=PourPlacement(-30.0, 140.0, 0.02)).to_dict()["pour_placement"]
    assert placed == {"yaw_deg": -30.0, "tilt_deg": 140.0, "raise_m": 0.02}


# ------------------------------------------------------------------ picking up: attempts, retries, new looks
def fail(reason: str, detail: str = "what went wrong") -> SkillResult:
    return SkillResult.failure(reason, detail)


def test_a_grasp_that_misses_is_retried_after_backing_off_and_looking_again(kitchen):
    lookout = StubLookout()
    seq, robot, ran = scripted(kitchen, {"grasp": [fail("grasp_failed", "finger gap 2 mm"), SkillResult.success()]},
                               lookout=lookout)
    robot.liquid = liquid(38, 0)
    out = seq.run()
    assert out.success
    assert ran[:6] == ["approach", "grasp", "back_off", "approach", "grasp", "verify"]
    assert ran[6:] == ["lift", "look", *PHASES[4:]]  # a closed loop looks at the container before the transport
    assert lookout.grasp_looks == 1
    first, second = out.attempts
    assert (first.number, first.phase, first.failure_reason, first.looked_again) == (1, "grasp", "grasp_failed", False)
    assert first.detail == "finger gap 2 mm" and first.grasp_height_m == pytest.approx(0.1)
    # the second attempt plans from the new look's targets: the first plan of the new targets, its grasp height
    assert (second.number, second.failure_reason, second.looked_again) == (2, None, True)
    assert second.grasp_height_m == pytest.approx(0.11) and second.approach_yaw_deg == 0.0
    assert out.to_dict()["attempts"][0]["failure_reason"] == "grasp_failed"  # JSON-ready strings


def test_a_bottle_that_does_not_follow_the_lift_check_is_retried(kitchen):
    seq, robot, ran = scripted(kitchen, {"verify": [fail("grasp_failed", "the bottle did not follow the hand"),
                                                    SkillResult.success()]}, lookout=StubLookout())
    robot.liquid = liquid(38, 0)
    out = seq.run()
    assert out.success and [a.phase for a in out.attempts] == ["verify", "verify"]
    assert ran.count("back_off") == 1 and ran.count("verify") == 2


def test_attempts_are_bounded_and_the_last_failure_is_the_outcome(kitchen):
    assert PARAMS.grasp_attempts == 3  # the YAML's bound, the premise of the counts below
    lookout = StubLookout()
    seq, robot, ran = scripted(kitchen, {"grasp": fail("grasp_failed", "finger gap 1 mm")}, lookout=lookout)
    robot.liquid = liquid(0, 0)
    out = seq.run()
    assert not out.success and out.failure_reason == "grasp_failed"
    assert len(out.attempts) == 3 and ran.count("approach") == 3 and ran.count("back_off") == 2
    assert lookout.grasp_looks == 2 and "lift" not in ran  # no look after the last attempt: nothing follows it
    assert out.failure_detail == "attempt 3 of 3: grasp: finger gap 1 mm"


def test_an_approach_the_arm_cannot_follow_takes_the_next_plan_without_looking(kitchen):
    lookout = StubLookout()
    seq, robot, ran = scripted(kitchen, {"approach": [fail("ik_infeasible", "IK residual 14 mm"),
                                                      SkillResult.success()]}, lookout=lookout)
    robot.liquid = liquid(38, 0)
    out = seq.run()
    assert out.success and lookout.grasp_looks == 0  # the scene did not change: the same targets, the next plan
    assert [a.approach_yaw_deg for a in out.attempts] == pytest.approx([0.0, np.degrees(0.1)])


def test_when_the_plans_run_out_the_failure_names_both(kitchen):
    seq, robot, ran = scripted(kitchen, {"approach": fail("ik_infeasible", "IK residual 14 mm")}, plans=1)
    robot.liquid = liquid(0, 0)
    out = seq.run()
    assert not out.success and out.failure_reason == "ik_infeasible" and len(out.attempts) == 1
    assert out.failure_detail == "approach: IK residual 14 mm; then no other approach is feasible"


@pytest.mark.parametrize("reason", ["sim_unstable", "timeout"])
def test_failures_another_attempt_cannot_mend_end_the_episode_at_once(kitchen, reason):
    seq, robot, ran = scripted(kitchen, {"grasp": fail(reason)}, lookout=StubLookout())
    robot.liquid = liquid(0, 0)
    out = seq.run()
    assert out.failure_reason == reason and ran == ["approach", "grasp"] and len(out.attempts) == 1


def test_a_new_look_that_finds_no_bottle_ends_the_attempts(kitchen):
    lookout = StubLookout(sees_nothing=True)
    seq, robot, ran = scripted(kitchen, {"grasp": [fail("grasp_failed", "finger gap 1 mm"), SkillResult.success()]},
                               lookout=lookout)
    robot.liquid = liquid(0, 5)
    out = seq.run()
    assert not out.success and out.failure_reason == "grasp_failed" and lookout.grasp_looks == 1
    assert len(out.attempts) == 1 and ran == ["approach", "grasp", "back_off"]  # no blind second try
    assert out.failure_detail == "grasp: finger gap 1 mm; then the new look found no graspable bottle"


def test_the_open_loop_makes_one_attempt_and_no_lift_check(kitchen):
    open_loop = replace(PARAMS, grasp_attempts=1, verify_lift=0.0)  # what `run_episode(closed_loop=False)` runs
    seq, robot, ran = scripted(kitchen, {"grasp": fail("grasp_failed")}, params=open_loop)
    robot.liquid = liquid(0, 0)
    out = seq.run()
    assert ran == ["approach", "grasp"] and out.failure_detail == "grasp: what went wrong"
    seq, robot, ran = scripted(kitchen, params=open_loop)
    robot.liquid = liquid(38, 0)
    assert seq.run().success and "verify" not in ran and "look" not in ran


class Pour:
    def __init__(self, centre_xy, radius=0.05, rim_z=0.8):
        self.centre = np.array([*centre_xy, rim_z])
        self.radius, self.rim_z = radius, rim_z


class Container:
    """An obstacle of the target (its body, or its handle) or, `of_target` false, a neighbour's."""

    def __init__(self, centre_xy, of_target=True):
        self.centre_xy = np.asarray(centre_xy, dtype=float)
        self.of_target = of_target


@dataclass(frozen=True)
class PourTargets:
    pour: Any
    obstacles: tuple


class PourLookout:
    def __init__(self, centre_xy, radius=0.05, rim_z=0.8):
        self.centre_xy, self.radius, self.rim_z = centre_xy, radius, rim_z

    def before_grasp(self):
        return None

    def before_pour(self, targets):
        # the body at the new opening, its handle 6 cm to one side of it, and a neighbour that stayed
        handle = np.asarray(self.centre_xy) + [0.06, 0.0]
        return PourTargets(Pour(self.centre_xy, self.radius, self.rim_z),
                           (Container(self.centre_xy), Container(handle), Container((0.4, 0.4), of_target=False)))


class PostureIK(StubIK):
    class Posture:
        target_q = None

    posture_task = Posture()


# (shift m, radius m, rim height m, replanned): 4 mm is scatter, 3 cm a move, 30 cm another object; so is an
# opening 3 cm narrower, or 16 cm above the rim (undisturbed learned seed 8167: a 1 cm "pan" over the counter)
@pytest.mark.parametrize("shift, radius, rim_z, replanned", [(0.004, 0.05, 0.8, False), (0.03, 0.05, 0.8, True),
                                                             (0.03, 0.06, 0.81, True), (0.3, 0.05, 0.8, False),
                                                             (0.03, 0.02, 0.8, False), (0.03, 0.05, 0.96, False)])
def test_the_look_before_the_pour_plans_it_again_only_when_the_opening_moved(kitchen, monkeypatch, shift, radius,
                                                                             rim_z, replanned):
    import control.sequencer as sequencer

    assert (PARAMS.pour_replan_distance, PARAMS.pour_look_gate, PARAMS.pour_look_size_gate) == (0.01, 0.15, 0.015)
    moved_to, planned = [], []
    monkeypatch.setattr(sequencer, "move_obstacle", lambda model, index, xy: moved_to.append((index, tuple(xy))))
    seq = PickAndPour(FakeRobot(kitchen), PostureIK(), targets=PourTargets(Pour((0.1, 0.5)), (Container((0.1, 0.5)),)),
                      robot_base=np.zeros(3), params=PARAMS, skill_params=CONTROL.skills, franka=FRANKA,
                      lookout=PourLookout((0.1, 0.5 + shift), radius, rim_z))
    seq.ik.q = np.zeros(7)
    seq.ik.model = None

    def plan_pour(grasp, lift, mouth, q_grasp, q_lift, pour_yaw):
        planned.append(seq.targets.pour.centre[:2].tolist())  # planned over the new look's opening
        return "over", "start", "tilt", PourPlacement(np.degrees(pour_yaw), 140.0, 0.0)

    seq._plan_pour = plan_pour
    plan = sequencer.PourPlan(*(["old"] * 9), approach_q=None, grasp_q=None, mouth_in_tool=None, base_in_tool=None)
    seq._pour_plan = plan
    assert seq._look_before_pour(plan).ok
    assert seq.pour_target_shift == pytest.approx(shift) and seq.pour_replanned is replanned
    if replanned:
        # the target's body and its handle move in the IK model, the neighbour does not
        assert planned == [pytest.approx([0.1, 0.5 + shift])]
        assert moved_to == [(0, pytest.approx((0.1, 0.5 + shift))), (1, pytest.approx((0.16, 0.5 + shift)))]
        assert (seq._pour_plan.over, seq._pour_plan.pour_start, seq._pour_plan.pour) == ("over", "start", "tilt")
        assert seq._pour_plan.grasp == "old"  # the held bottle's grasp and the place stay
    else:
        assert planned == [] and moved_to == [] and seq._pour_plan is plan


@pytest.mark.parametrize("feasible_yaws_deg, placed_deg", [((-30.0, 0.0, 30.0), -30.0), ((0.0, 45.0), 0.0),
                                                             ((45.0,), 45.0), ((), None)])
def test_a_pour_planned_again_keeps_its_side_and_turns_only_when_that_side_is_blocked(kitchen, monkeypatch,
                                                                                      feasible_yaws_deg, placed_deg):
    """The plan poured from -30 deg; planned again after the container moved 3 cm, the pour keeps -30 when it
    can, otherwise takes the first feasible of `pour_yaws`; with none feasible the episode fails ik_infeasible
    naming every yaw tried."""
    import control.sequencer as sequencer
    from control.outcome import PourInfeasible

    monkeypatch.setattr(sequencer, "move_obstacle", lambda model, index, xy: None)
    params = replace(PARAMS, pour_yaws=tuple(np.radians([0.0, 30.0, -30.0, -60.0, 45.0, -90.0])))
    seq = PickAndPour(FakeRobot(kitchen), PostureIK(), targets=PourTargets(Pour((0.1, 0.5)), (Container((0.1, 0.5)),)),
                      robot_base=np.zeros(3), params=params, skill_params=CONTROL.skills, franka=FRANKA,
                      lookout=PourLookout((0.1, 0.53), 0.05, 0.8))
    seq.ik.q, seq.ik.model = np.zeros(7), None
    tried = []

    def plan_pour(grasp, lift, mouth, q_grasp, q_lift, pour_yaw):
        tried.append(round(float(np.degrees(pour_yaw)), 6))
        if tried[-1] not in feasible_yaws_deg:
            raise PourInfeasible("blocked")
        return "over", "start", "tilt", PourPlacement(tried[-1], 140.0, 0.0)

    seq._plan_pour = plan_pour
    plan = sequencer.PourPlan(*(["old"] * 9), approach_q=None, grasp_q=None, mouth_in_tool=None, base_in_tool=None,
                              pour_placement=PourPlacement(-30.0, -140.0, 0.0))
    seq._pour_plan = plan
    res = seq._look_before_pour(plan)
    every = [-30.0] + [round(float(np.degrees(y)), 6) for y in params.pour_yaws if not np.isclose(np.degrees(y), -30)]
    if placed_deg is None:
        assert not res.ok and res.reason is FailureReason.IK_INFEASIBLE and tried == every
        assert all(f"pour yaw {y:.0f} deg" in res.detail for y in every)
    else:
        assert res.ok and seq._pour_plan.pour_placement.yaw_deg == placed_deg
        assert tried == every[:every.index(placed_deg) + 1]


# ------------------------------------------------------------------ grasp heights as plan candidates
@dataclass(frozen=True)
class ProfiledBottle:
    """A bottle standing on z = 0 whose measured radius narrows from 3.3 cm at its foot to 2.8 cm at 12 cm."""

    bottom_z: float = 0.0
    shoulder_z: float = 0.12
    profile_z: tuple[float, ...] = (0.0, 0.12)
    profile_radius: tuple[float, ...] = (0.033, 0.028)


@dataclass(frozen=True)
class RaisedGrasp:
    height: float = 0.07
    width: float = 2 * (0.033 - 0.005 * 0.07 / 0.12)  # the profile's diameter at 7 cm
    position: tuple[float, ...] = (0.3, 0.5, 0.07)


@dataclass(frozen=True)
class BottleTargets:
    bottle: Any = ProfiledBottle()
    grasp: Any = RaisedGrasp()
    obstacles: tuple = ()


def test_grasp_heights_go_up_the_body_from_perceptions_choice_and_stop_below_the_shoulder(kitchen):
    assert PARAMS.grasp_raises == (0.0, 0.025, 0.05) and PARAMS.grasp_top_clearance == 0.02
    seq = PickAndPour(FakeRobot(kitchen), StubIK(), targets=BottleTargets(), robot_base=np.zeros(3), params=PARAMS,
                      skill_params=CONTROL.skills, franka=FRANKA)
    # 7 cm, 9.5 cm; 12 cm would put the fingers on the shoulder (top of the body 12 cm, less 2 cm)
    assert seq.grasp_heights() == pytest.approx([0.07, 0.095])
    assert seq._grasp_width(0.07) == pytest.approx(RaisedGrasp.width)  # the targets' own width at their height
    assert seq._grasp_width(0.095) == pytest.approx(2 * (0.033 - 0.005 * 0.095 / 0.12))  # narrower up the body


@dataclass(frozen=True)
class RoundBottle:
    """A round flask's measured body on z = 0: 3.2 cm radius up to 8 cm, narrowing 2.5 mm per cm above it."""

    bottom_z: float = 0.0
    shoulder_z: float = 0.16
    profile_z: tuple[float, ...] = (0.0, 0.08, 0.16)
    profile_radius: tuple[float, ...] = (0.032, 0.032, 0.012)


def test_a_raise_onto_a_body_that_narrows_above_the_fingers_is_not_tried(kitchen):
    """Novel seeds 9044 and 9066: a flask grasped 2.5 cm above its chosen height, where the body narrows by ~5 mm
    over the pads, slid down the fingers and knocked the cup over. Raises go only where it narrows by at most
    `grasp_raise_max_narrowing` (2 mm) over the pads (+-1 cm): here 7 cm (perception's choice) and 7.5 cm stay
    (0 and 1.25 mm), 10.5 and 13 cm do not (5 mm)."""
    assert (PARAMS.grasp_raise_max_narrowing, PARAMS.grasp_pad_half_height) == (0.002, 0.01)
    params = replace(PARAMS, grasp_raises=(0.0, 0.005, 0.035, 0.06))
    seq = PickAndPour(FakeRobot(kitchen), StubIK(), targets=BottleTargets(RoundBottle()), robot_base=np.zeros(3),
                      params=params, skill_params=CONTROL.skills, franka=FRANKA)
    assert seq.grasp_heights() == pytest.approx([0.07, 0.075])
    assert seq._narrowing(0.105) == pytest.approx(0.005) and seq._narrowing(0.06) == pytest.approx(0.0)


def test_a_blocked_grasp_height_gives_way_to_a_higher_one_only_when_no_approach_is_feasible(kitchen):
    seq = PickAndPour(FakeRobot(kitchen), StubIK(), targets=BottleTargets(), robot_base=np.zeros(3), params=PARAMS,
                      skill_params=CONTROL.skills, franka=FRANKA)
    tried = []

    def plan(pitch, yaw, height, pour_yaw):
        tried.append((pitch, yaw, round(height, 4)))
        if height < 0.08 or yaw != 0.0:  # a hammer's head beside the bottle blocks every approach at 7 cm
            raise PlanInfeasible("grasp pose unreachable (13 mm, 0 deg)")
        return StubPlan(pitch, yaw, height)

    seq._plan = plan
    first = next(seq.plans())
    per_height = len(PARAMS.approach_pitches) * len(PARAMS.approach_yaws)
    assert len(tried) == per_height + 1  # every pitch and yaw at 7 cm first, then the first one at 9.5 cm
    assert {h for _, _, h in tried[:per_height]} == {0.07} and first.grasp_height == pytest.approx(0.095)
    with pytest.raises(PlanInfeasible, match=r"at 7\.0 cm: grasp pose unreachable"):
        seq._plan = lambda pitch, yaw, height, pour_yaw: (_ for _ in ()).throw(PlanInfeasible("grasp pose unreachable"))
        next(seq.plans())


class HandleIK(StubIK):
    """Plans are feasible only once the container's handle is no longer avoided (a bottle against its end)."""

    def __init__(self):
        super().__init__()
        self.dropped: list[int] = []

    def drop_obstacles(self, indices):
        self.dropped.extend(indices)


def test_plans_touch_the_containers_handle_only_when_no_plan_clear_of_it_is_feasible(kitchen):
    """Learned seed 89: a jar 1 cm from a pan handle's end, reachable only with the hand over the handle. Every
    candidate is tried clear of the handle first; then the handle (the target's obstacle after its body, and not a
    neighbour's) is dropped from the IK's obstacles, once, and the plans made so say so; clear plans are taken
    as before."""
    body, handle, knife = Container((0.1, 0.5)), Container((0.16, 0.5)), Container((0.4, 0.4), of_target=False)
    targets = replace(BottleTargets(), obstacles=(body, knife, handle))
    per_height = len(PARAMS.approach_pitches) * len(PARAMS.approach_yaws)
    for handle_blocks in (True, False):
        ik = HandleIK()
        seq = PickAndPour(FakeRobot(kitchen), ik, targets=targets, robot_base=np.zeros(3), params=PARAMS,
                          skill_params=CONTROL.skills, franka=FRANKA)
        tried = []

        def plan(pitch, yaw, height, pour_yaw):
            tried.append(bool(ik.dropped))
            if handle_blocks and not ik.dropped:
                raise PlanInfeasible("grasp pose unreachable (28 mm, 1 deg)")
            return StubPlan(pitch, yaw, height)

        seq._plan = plan
        plans = seq.plans()
        first = next(plans)
        if handle_blocks:
            assert tried == [False] * (per_height * len(seq.grasp_heights())) + [True]
            assert ik.dropped == [2] and first.may_touch_target_handle
            assert next(plans).may_touch_target_handle and ik.dropped == [2]  # dropped once
        else:
            assert tried == [False] and ik.dropped == [] and not first.may_touch_target_handle
