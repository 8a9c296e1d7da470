"""Process set-up: oracle-only processes never load torchvision, and loading it after rendering fails clearly."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

from pour.evaluate import threads_per_worker


def test_oracle_process_skips_torchvision_and_a_late_learned_import_fails_with_the_fix():
    script = textwrap.dedent("""
        import sys
        import pour.episode, pour.evaluate
        from sim import KitchenSim
        sim = KitchenSim()
        sim.reset(0)
        sim.render(rgb=True, depth=True, labels=True)
        assert "torchvision" not in sys.modules, "oracle path imported torchvision"
        try:
            import pour.learned
        except ImportError as err:
            print("IMPORT_ERROR:", err)
        else:
            print("NO_ERROR")
    """)
    env = {**os.environ, "MUJOCO_GL": "egl"}
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]  # a segfault would be -11
    assert "IMPORT_ERROR:" in proc.stdout and "prepare_learned_perception()" in proc.stdout


def test_workers_share_the_cores():
    cores = os.cpu_count() or 1
    assert threads_per_worker(1) == cores
    assert threads_per_worker(cores) == 1 and threads_per_worker(4 * cores) == 1
