"""Process set-up: the library works in any order of imports and renders (no segfault when AffordanceNet is loaded
after the first render), oracle processes never load torch, and workers share the cores."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from pour.evaluate import threads_per_worker

ROOT = Path(__file__).resolve().parent.parent


def _fresh_python(script: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("MUJOCO_GL", None)  # the library picks EGL itself
    return subprocess.run([sys.executable, "-c", textwrap.dedent(script)], capture_output=True, text=True, env=env,
                          timeout=timeout, cwd=ROOT)


@pytest.mark.slow
def test_rendering_first_then_affordancenet_works_and_oracle_work_never_loads_torch():
    proc = _fresh_python("""
        import sys
        from sim import KitchenSim
        from pour.oracle import oracle_objects
        from perception.affordance_map import merge_by_priority
        sim = KitchenSim()
        sim.reset(0)
        frame = sim.render(rgb=True, depth=True, labels=True)
        objects = oracle_objects(frame.labels)
        merged = merge_by_priority(__import__("numpy").array([o.affordance for o in objects]), frame.depth.shape)
        assert "torch" not in sys.modules, "oracle perception loaded torch"
        from pour.learned import AffordanceNetDetector   # torchvision, after a render, in the same process
        detector = AffordanceNetDetector(required_classes=(10,))
        found = sorted({o.class_id for o in detector(frame)})
        frame = sim.render(rgb=True, depth=False, labels=False)  # and rendering still works afterwards
        print("FOUND", found, int(merged.max()))
    """)
    assert proc.returncode == 0, proc.stderr[-3000:]  # a segfault is -11
    found = proc.stdout.split("FOUND")[-1]
    assert "10" in found  # the bottle (class 10) was detected


@pytest.mark.slow
def test_the_library_api_records_an_oracle_episode_in_a_fresh_process(tmp_path):
    record = tmp_path / "episode.rrd"
    proc = _fresh_python(f"""
        import sys
        from pour.episode import run_episode
        outcome = run_episode(0, perception="oracle", record_path={str(record)!r})
        print("OUTCOME", outcome.success, outcome.failure_reason, "torchvision" in sys.modules)
    """)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.split("OUTCOME")[-1].split() == ["True", "None", "False"]
    assert record.stat().st_size > 100_000


def test_workers_share_the_cores():
    cores = os.cpu_count() or 1
    assert threads_per_worker(1) == cores
    assert threads_per_worker(cores) == 1 and threads_per_worker(4 * cores) == 1
