import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ.get("PYTEST_XDIST_WORKER"):
    # `pytest -n 2` runs a process per core: one thread each for torch (read when torch loads) keeps them from
    # fighting over the cores.
    os.environ.setdefault("OMP_NUM_THREADS", "1")

RECORDED_SEED = 2  # tests/test_recording.py re-renders this seed's first frame


@pytest.fixture(scope="session")
def recorded_oracle_episode(tmp_path_factory):
    """(path, outcome) of one recorded oracle episode (seed 2), shared by the recording tests: ~15 s once."""
    from pour.episode import run_episode

    path = tmp_path_factory.mktemp("recording") / f"episode_seed{RECORDED_SEED}.rrd"
    return path, run_episode(RECORDED_SEED, perception="oracle", record_path=path)


@pytest.fixture(scope="session")
def geometry_scenes():
    """The target-estimation tests' fast scenes (tests/geometry_scenes.py): every container kind once, train and
    novel families; built once per worker."""
    from tests.geometry_scenes import FAST_SCENES, scene

    return [scene(*s) for s in FAST_SCENES]


@pytest.fixture(scope="session")
def fake_robot_kitchen():
    """The kitchen of seed 0 with a cup and no distractors, whose model and state a fake robot
    (`tests.fake_control.FakeRobot`) reads the Franka's names from. Shared: no test moves it."""
    from sim import KitchenSim

    sim = KitchenSim(target="cup", distractor_count=0)
    sim.reset(0)
    yield sim
    sim.close()


@pytest.fixture(scope="session")
def seed1_cup_kitchen():
    """The kitchen of seed 1 with a cup, as reset: for tests that perceive and plan on it. Shared: no test moves
    it (a test that moves the arm or the objects builds its own with `kitchen_scene`)."""
    from sim import KitchenSim

    sim = KitchenSim()
    sim.reset(1, target="cup")
    yield sim
    sim.close()


@pytest.fixture
def kitchen_scene():
    """A factory of simulators of their own, reset to `(seed, target=None, family_set="train")`, which the test
    may move; closed after the test."""
    from sim import KitchenSim

    made = []

    def make(seed: int, target: str | None = None, family_set: str = "train") -> "KitchenSim":
        sim = KitchenSim(family_set=family_set)
        sim.reset(seed, target=target)
        made.append(sim)
        return sim

    yield make
    for sim in made:
        sim.close()
