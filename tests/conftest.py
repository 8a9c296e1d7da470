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
