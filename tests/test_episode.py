"""pour.episode: seeded oracle episodes succeed, impossible ones fail with a named reason and never raise; what an\nobserver hears of a run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import pour.episode as episode_module
from control.phases import PHASE_SIMULATION, Phase
from pour.episode import EpisodeOptions, run_episode, warm_sim
from scenes import DEFAULT_TASK_CONFIG
from sim import KitchenSim
from sim.families import FamilySet
from scenes.iit_aff import OBJECT_ID


class PhaseLog:
    """An EpisodeObserver that writes down what it is told."""

    def __init__(self, sim: KitchenSim | None = None) -> None:
        self.events: list[tuple[str, str]] = []
        self.tracking = 0
        self.sim = sim
        self.steps: list[tuple[str, float, float, float]] = []  # (phase, timestep, begin, end time) with a sim

    def on_phase(self, name: str) -> None:
        self.events.append(("begin", name))
        if self.sim is not None:
            self.steps.append((name, self.sim.timestep, self.sim.time, float("nan")))

    def on_phase_end(self, name: str) -> None:
        self.events.append(("end", name))
        if self.sim is not None:
            phase, timestep, begin, _ = self.steps[-1]
            assert self.sim.timestep == timestep, f"the timestep changed within {phase}"
            self.steps[-1] = (phase, timestep, begin, self.sim.time)

    def on_tracking(self, position_error: float, rotation_error: float) -> None:
        self.tracking += 1

    def on_attempt(self, attempt) -> None:
        self.events.append(("attempt", str(attempt.number)))

    def on_pour_placement(self, placement) -> None:
        self.events.append(("pour_placement", placement.describe()))


SEED0_LOG = PhaseLog(warm_sim("train"))


@pytest.fixture(scope="module")
def seed0():
    return run_episode(0, perception="oracle", observer=SEED0_LOG)


@pytest.mark.slow
def test_seeded_oracle_episodes_succeed(seed0):
    for outcome in (seed0, run_episode(1, perception="oracle")):
        assert outcome.success, (outcome.failure_reason, outcome.failure_detail)
        assert outcome.failure_reason is None
        assert outcome.poured_fraction >= 0.8
        assert outcome.spilled_fraction + outcome.poured_fraction + outcome.in_bottle_fraction == \
            pytest.approx(1.0)
        assert not outcome.bottle_dropped
        for phase in ("approach", "grasp", "lift", "transport", "tilt", "hold", "untilt", "place", "retreat"):
            assert outcome.phase_times[phase] > 0
        assert outcome.tracking["rest_pos_mean_m"] < 0.005
        assert outcome.ik_time_ms["count"] > 100


@pytest.mark.slow
def test_the_observer_hears_every_phase_begin_and_end_in_order(seed0):
    events = [e for e in SEED0_LOG.events if e[0] not in ("attempt", "pour_placement")]
    assert events[0::2] == [("begin", name) for name in seed0.phase_times]
    assert events[1::2] == [("end", name) for name in seed0.phase_times]
    assert SEED0_LOG.tracking > 100  # and the tracking of the Cartesian steps


@pytest.mark.slow
def test_the_observer_hears_the_attempt_after_its_lift_check_and_before_the_lift(seed0):
    at = SEED0_LOG.events.index(("attempt", "1"))
    assert SEED0_LOG.events[at - 1:at + 2] == [("end", "verify"), ("attempt", "1"), ("begin", "lift")]


@pytest.mark.slow
def test_the_observer_hears_the_results_pour_placement_as_the_tilt_begins(seed0):
    placed = [i for i, e in enumerate(SEED0_LOG.events) if e[0] == "pour_placement"]
    assert len(placed) == 1 and SEED0_LOG.events[placed[0] - 1] == ("begin", "tilt")
    assert SEED0_LOG.events[placed[0]][1] == seed0.result.pour_placement.describe()
    assert abs(seed0.result.pour_placement.tilt_deg) == pytest.approx(140.0)


@pytest.mark.slow
def test_phases_without_moving_liquid_step_at_the_quiet_timestep_and_whole_control_periods(seed0):
    sim = SEED0_LOG.sim
    quiet, model_dt, control_dt = sim.config.physics.quiet_timestep, 0.002, 0.02
    assert quiet == 2 * model_dt and sim.timestep == model_dt  # restored when the episode ended
    for phase, timestep, begin, end in SEED0_LOG.steps:
        assert timestep == (quiet if PHASE_SIMULATION[phase].quiet_timestep else model_dt), phase
        assert (end - begin) / control_dt == pytest.approx(round((end - begin) / control_dt), abs=1e-6), phase
    quiet_phases = {p for p, s in PHASE_SIMULATION.items() if s.quiet_timestep}
    assert {p for p, *_ in SEED0_LOG.steps} >= quiet_phases | {Phase.TILT, Phase.HOLD}


@pytest.mark.slow
def test_same_seed_gives_the_same_outcome(seed0):
    """Again on this thread's warm simulator (which ran seed 1 since), and on a simulator of its own."""
    run_episode(1, perception="oracle")
    again = run_episode(0, perception="oracle")
    assert again.key() == seed0.key()
    own = KitchenSim()
    assert run_episode(0, perception="oracle", sim=own).key() == seed0.key()
    own.close()


def test_run_episode_takes_the_options_as_keywords_and_refuses_an_unknown_one():
    with pytest.raises(TypeError, match="closed_lop"):
        run_episode(0, closed_lop=False)
    options = EpisodeOptions(closed_loop=False, target="pan")
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.target = "cup"


def test_episodes_reuse_one_simulator_per_family_set_until_the_yaml_changes(monkeypatch, tmp_path):
    train, novel = warm_sim("train"), warm_sim(FamilySet.NOVEL)
    assert warm_sim(FamilySet.TRAIN) is train and warm_sim("novel") is novel and train is not novel
    assert (train.family_set, novel.family_set) == (FamilySet.TRAIN, FamilySet.NOVEL)
    edited = tmp_path / "kitchen_pour.yaml"
    edited.write_text(DEFAULT_TASK_CONFIG.read_text())
    monkeypatch.setattr(episode_module, "DEFAULT_TASK_CONFIG", edited)
    assert warm_sim("train") is not train


@pytest.mark.slow
def test_unreachable_target_fails_with_ik_infeasible():
    def far_away(targets):
        pour = dataclasses.replace(targets.pour, centre=np.array([0.0, 1.6, targets.pour.rim_z]),
                                   mouth_point=np.array([0.0, 1.6, targets.pour.mouth_point[2]]))
        return dataclasses.replace(targets, pour=pour)

    outcome = run_episode(2, perception="oracle", targets_override=far_away)
    assert not outcome.success
    assert outcome.failure_reason == "ik_infeasible"
    assert outcome.poured_fraction == 0.0


def test_missing_bottle_mask_fails_with_no_grasp_target():
    outcome = run_episode(3, perception="oracle",
                          object_filter=lambda objs: [o for o in objs if o.class_id != OBJECT_ID["bottle"]])
    assert not outcome.success
    assert outcome.failure_reason == "no_grasp_target"
    assert outcome.in_bottle_fraction == pytest.approx(1.0)


@pytest.mark.slow
@pytest.mark.parametrize("seed, bottle, target", [(2014, "wine", "cup"), (2022, "jar", "pan")])
def test_long_necked_and_squat_bottles_pour(seed, bottle, target):
    """Two train-family scenes that failed before the pour's descent followed the bottle's clearance: the wine
    bottle's stream, tipped out high, overshot the cup (poured 0.50, spilled 0.50); the squat jar's full tilt over
    the wide pan brought the wrist onto it (ik_infeasible in the tilt)."""
    outcome = run_episode(seed, perception="oracle", objects="train")
    assert (outcome.families["bottle"], outcome.target) == (bottle, target)
    assert outcome.success, (outcome.failure_reason, outcome.failure_detail)
    assert outcome.spilled_fraction <= 0.1
