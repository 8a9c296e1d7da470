"""Where one pick-and-pour episode spends its wall time, and its real-time factor beside the raw physics one.

    python benchmarks/episode_profile.py [--seed 0] [--perception oracle|affordancenet] [--record/--no-record]
                                         [--weights FILE] [--threads 2] [--physics-seconds S] [--profile]

One `pour.episode.run_episode` call with timers wrapped around the library's public callables (in this process
only, nothing in the library is edited), and the sequencer's phases timed by an `EpisodeObserver`
(`TaskPhaseTimer`). Each timed call counts its own time, exclusive of the other timed calls it makes, so the
phases add up to the timed part of the episode and `other` is the rest:

    reset            KitchenSim.reset: building the scene (MjSpec compile), without the settling physics
    rendering        KitchenSim.render (RGB / depth / segmentation through the GL backend)
    perception       pour.episode.perceive: the oracle's masks or the AffordanceNet detector call
    perception_setup AffordanceNetDetector construction (loading the checkpoint)
    targets          pour.episode.targets_from_frame: masks + depth -> grasp and pour targets
    ik_setup         IKModelBuilder (reduction, once per process) + build + DifferentialIK construction
    ik               DifferentialIK.step / DifferentialIK.solve (mink QPs)
    physics          KitchenSim.step (mj_step; the reset's settling steps included)
    control          JointServo.send (feed-forward + actuator command, once per physics step)
    recording        EpisodeRecorder and RecordedRobot methods, pour.recording's start/log_perception/log_targets
    other            the rest: skills and sequencer logic, stability checks, motion profiles, Python glue

Rerun encodes and writes the recording on its own threads; that CPU time is not in `recording` (on a 2-core
machine it slows the other phases instead). The raw physics real-time factor is `mj_step` alone on a fresh
`KitchenSim.reset(seed)` of the same scene (robot holding its home pose, liquid in the bottle), for the episode's
simulated duration after the reset (or `--physics-seconds`), measured in the same process right after the episode.
Timings taken while other processes load the CPUs are marked `under_load`.

By default the timed episode is the second run of the seed in this process (`--warm`): the first, untimed but
for its total wall time (`cold_wall_s`), fills the per-process caches that every episode of an evaluation
worker after its first finds warm (the parsed kitchen, its IK reduction, the loaded weights, torch's kernels).
The two runs simulate the same thing (the simulator is deterministic). `--no-warm` times the cold episode.

Prints a table and ratios and writes JSON to benchmarks/results/episode_profile.json (`--out` to change).
With `--profile` it also profiles the episode (pyinstrument when installed, else cProfile) and writes the report
next to the JSON.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import mujoco  # noqa: E402

from benchmarks._common import RESULTS, PhaseTimer, machine, write_json

PHASES = ("reset", "rendering", "perception", "perception_setup", "targets", "ik_setup", "ik", "physics", "control",
          "recording")


def instrument(timer: PhaseTimer, perception: str) -> None:
    """Wrap the episode's public callables with `timer` (the task phases are timed by `TaskPhaseTimer`)."""
    import pour.episode as episode
    import pour.recording as recording
    from control.ik import DifferentialIK
    from control.ik_model import IKModelBuilder
    from control.servo import JointServo
    from sim import KitchenSim

    timer.patch(KitchenSim, "reset", "reset")
    timer.patch(KitchenSim, "render", "rendering")
    timer.patch(KitchenSim, "step", "physics")
    timer.patch(episode, "perceive", "perception")
    timer.patch(episode, "targets_from_frame", "targets")
    timer.patch(IKModelBuilder, "__init__", "ik_setup")
    timer.patch(IKModelBuilder, "build", "ik_setup")
    timer.patch(DifferentialIK, "__init__", "ik_setup")
    timer.patch(DifferentialIK, "step", "ik")
    timer.patch(DifferentialIK, "solve", "ik")
    timer.patch(JointServo, "send", "control")
    for name in ("start_episode_recording", "log_perception", "log_targets"):
        timer.patch(recording, name, "recording")
    for name, value in list(vars(recording.EpisodeRecorder).items()):
        if callable(value) and not isinstance(value, type):
            timer.patch(recording.EpisodeRecorder, name, "recording")
    for name in ("__init__", "step", "log_now", "on_phase", "on_phase_end"):
        timer.patch(recording.RecordedRobot, name, "recording")
    if perception != "oracle":
        import pour.learned as learned

        timer.patch(learned.AffordanceNetDetector, "__init__", "perception_setup")


class TaskPhaseTimer:
    """An `EpisodeObserver` that times each sequencer phase (approach, grasp, ...): wall seconds and simulated
    seconds from its start to its end, inclusive of everything inside it."""

    def __init__(self, sim) -> None:
        self._sim = sim
        self._started: dict[str, tuple[float, float]] = {}
        self.phases: dict[str, list[float]] = {}

    def on_phase(self, name: str) -> None:
        self._started[name] = (time.perf_counter(), float(self._sim.data.time))

    def on_phase_end(self, name: str) -> None:
        t0, s0 = self._started.pop(name)
        wall, sim = self.phases.get(name, [0.0, 0.0])  # a retried phase adds up
        self.phases[name] = [wall + time.perf_counter() - t0, sim + float(self._sim.data.time) - s0]

    def on_tracking(self, position_error: float, rotation_error: float) -> None:
        pass

    def on_attempt(self, attempt) -> None:
        pass

    def on_pour_placement(self, placement) -> None:
        pass


def raw_physics_rtf(seed: int, seconds: float) -> dict:
    """mj_step alone on a fresh reset of the same seed's scene, for `seconds` of simulated time."""
    from sim import KitchenSim

    sim = KitchenSim()
    sim.reset(seed)
    m, d = sim.model, sim.data
    steps = max(1, int(round(seconds / m.opt.timestep)))
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for _ in range(steps):
        step(m, d)
    wall = time.perf_counter() - t0
    out = {"simulated_s": round(steps * m.opt.timestep, 3), "wall_s": round(wall, 3),
           "rtf": round(steps * m.opt.timestep / wall, 2), "steps": steps, "timestep_s": m.opt.timestep,
           "contacts_at_end": int(d.ncon)}
    sim.close()
    return out


def run_profiled(fn, out_stem: Path):
    try:
        from pyinstrument import Profiler
    except ImportError:
        Profiler = None
    if Profiler is not None:
        profiler = Profiler(interval=0.005)
        profiler.start()
        try:
            result = fn()
        finally:
            profiler.stop()
        path = out_stem.with_suffix(".pyinstrument.txt")
        path.write_text(profiler.output_text(unicode=False, color=False, show_all=False))
        profiler.write_html(str(out_stem.with_suffix(".pyinstrument.html")))
        return result, {"tool": "pyinstrument", "report": str(path)}
    import cProfile
    import io
    import pstats

    prof = cProfile.Profile()
    result = prof.runcall(fn)
    stats_path = out_stem.with_suffix(".cprofile.txt")
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("cumulative").print_stats(40)
    buf.write("\n\n--- by own time ---\n")
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(30)
    stats_path.write_text(buf.getvalue())
    return result, {"tool": "cProfile (pyinstrument not installed; cProfile inflates per-call Python overhead)",
                    "report": str(stats_path)}


def main() -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--perception", choices=("oracle", "affordancenet"), default="oracle")
    p.add_argument("--record", action=argparse.BooleanOptionalAction, default=False,
                   help="write a Rerun recording (to a temporary file unless --record-path)")
    p.add_argument("--record-path", type=Path, default=None)
    p.add_argument("--weights", type=Path, default=None, help="AffordanceNet checkpoint (default: the shipped one)")
    p.add_argument("--threads", type=int, default=2, help="torch threads for --perception affordancenet")
    p.add_argument("--physics-seconds", type=float, default=None,
                   help="simulated seconds for the raw physics RTF (default: the episode's duration after reset)")
    p.add_argument("--warm", action=argparse.BooleanOptionalAction, default=True,
                   help="time a second run of the seed, after an untimed one filled the per-process caches")
    p.add_argument("--profile", action="store_true", help="also profile the episode (pyinstrument or cProfile)")
    p.add_argument("--out", type=Path, default=RESULTS / "episode_profile.json")
    args = p.parse_args()

    results: dict = {"benchmark": "episode_profile", "machine": machine(), "seed": args.seed,
                     "perception": args.perception, "record": args.record}
    if args.perception != "oracle":
        import torch

        torch.set_num_threads(args.threads)
        results["torch_threads"] = torch.get_num_threads()

    from pour.episode import run_episode
    from sim import KitchenSim

    sim = KitchenSim()
    tmp = tempfile.TemporaryDirectory(prefix="episode_profile_")
    if args.warm:
        print(f"cold episode (untimed phases) seed {args.seed} ...", flush=True)
        t0 = time.perf_counter()
        cold = run_episode(args.seed, perception=args.perception, weights=args.weights, sim=sim,
                           record_path=Path(tmp.name) / "cold.rrd" if args.record else None)
        results["cold_wall_s"] = round(time.perf_counter() - t0, 3)
        results["cold_episode_rtf"] = round(float(sim.data.time) / results["cold_wall_s"], 3)
        results["cold_outcome_success"] = cold.success
    results["warm"] = args.warm
    timer = PhaseTimer()
    instrument(timer, args.perception)
    phase_timer = TaskPhaseTimer(sim)
    record_path = None
    if args.record:
        record_path = args.record_path or Path(tmp.name) / f"episode_seed{args.seed}.rrd"
    settle: dict[str, float] = {}
    original_reset = KitchenSim.reset  # the timed version

    def reset_and_note(self, *a, **k):
        out = original_reset(self, *a, **k)
        settle["sim_time"] = float(self.data.time)
        return out

    KitchenSim.reset = reset_and_note
    print(f"episode seed {args.seed}, perception {args.perception}, record {args.record}, "
          f"load {results['machine']['load_average_start']} on {results['machine']['cores']} CPUs", flush=True)

    def episode():
        return run_episode(args.seed, perception=args.perception, weights=args.weights, record_path=record_path,
                           sim=sim, observer=phase_timer)

    t0 = time.perf_counter()
    try:
        if args.profile:
            outcome, results["profile"] = run_profiled(episode, args.out.with_name(args.out.stem))
        else:
            outcome = episode()
    finally:
        wall = time.perf_counter() - t0
        KitchenSim.reset = original_reset
        timer.restore()
    sim_end = float(sim.data.time)
    sim_after_reset = settle.get("sim_time", 0.0)
    calls = dict(timer.calls)

    phases = {k: timer.exclusive.get(k, 0.0) for k in PHASES}
    phases["other"] = max(0.0, wall - sum(phases.values()))
    setup = timer.inclusive.get("reset", 0.0) + timer.inclusive.get("perception_setup", 0.0)
    results["outcome"] = {"success": outcome.success, "failure_reason": outcome.failure_reason,
                          "poured_fraction": round(outcome.poured_fraction, 3), "target": outcome.target}
    results["wall_s"] = round(wall, 3)
    results["simulated_s"] = round(sim_end, 3)
    results["simulated_after_reset_s"] = round(sim_end - sim_after_reset, 3)
    results["phases_s"] = {k: round(v, 3) for k, v in phases.items()}
    results["phases_fraction"] = {k: round(v / wall, 4) for k, v in phases.items()}
    results["calls"] = calls
    results["per_call_ms"] = {k: round(1000 * phases[k] / calls[k], 3) for k in PHASES if calls.get(k)}
    results["episode_rtf"] = round(sim_end / wall, 3)
    results["episode_rtf_after_setup"] = round((sim_end - sim_after_reset) / max(wall - setup, 1e-9), 3)
    results["physics_rtf_in_episode"] = round(sim_end / max(phases["physics"], 1e-9), 2)
    results["task_phases"] = {k: {"wall_s": round(w, 3), "simulated_s": round(s, 3), "rtf": round(s / max(w, 1e-9), 3)}
                              for k, (w, s) in phase_timer.phases.items()}
    overhead = timer.overhead_per_call_s()
    results["instrumentation_overhead_s"] = round(overhead * sum(calls.values()), 3)
    if record_path is not None and Path(record_path).exists():
        results["recording_mb"] = round(Path(record_path).stat().st_size / 1e6, 2)
    sim.close()

    seconds = args.physics_seconds or max(sim_end - sim_after_reset, 1.0)
    print(f"episode done ({wall:.1f} s wall); raw physics for {seconds:.1f} s simulated ...", flush=True)
    results["raw_physics"] = raw_physics_rtf(args.seed, seconds)
    results["ratio_raw_physics_rtf_over_episode_rtf"] = round(results["raw_physics"]["rtf"] / results["episode_rtf"],
                                                              2)
    results["ratio_raw_physics_rtf_over_in_episode_physics_rtf"] = round(
        results["raw_physics"]["rtf"] / results["physics_rtf_in_episode"], 2)
    tmp.cleanup()

    print(f"\n{'phase':<18}{'wall s':>9}{'share':>8}{'calls':>9}{'ms/call':>10}")
    for k, v in phases.items():
        per = results["per_call_ms"].get(k)
        print(f"{k:<18}{v:>9.2f}{100 * v / wall:>7.1f}%{calls.get(k, 0):>9d}{'' if per is None else f'{per:10.3f}'}")
    print(f"{'total':<18}{wall:>9.2f}{100.0:>7.1f}%")
    if phase_timer.phases:
        print("\ntask phase         wall s   sim s     RTF")
        for k, v in results["task_phases"].items():
            print(f"{k:<18}{v['wall_s']:>7.2f}{v['simulated_s']:>8.2f}{v['rtf']:>8.2f}")
    o = results["outcome"]
    print(f"\noutcome: {'success' if o['success'] else o['failure_reason']} (target {o['target']}, poured "
          f"{o['poured_fraction']})")
    print(f"simulated {sim_end:.2f} s in {wall:.2f} s wall: episode RTF {results['episode_rtf']:.2f} "
          f"({results['episode_rtf_after_setup']:.2f} without reset/model load)")
    if args.warm:
        print(f"cold (first in this process) episode: {results['cold_wall_s']:.2f} s wall, RTF "
              f"{results['cold_episode_rtf']:.2f}")
    print(f"physics RTF inside the episode {results['physics_rtf_in_episode']:.1f}; raw mj_step RTF of the same "
          f"scene {results['raw_physics']['rtf']:.1f} ({results['raw_physics']['simulated_s']} s simulated, "
          f"{results['raw_physics']['contacts_at_end']} contacts at the end)")
    print(f"ratios: raw physics / episode RTF {results['ratio_raw_physics_rtf_over_episode_rtf']}, "
          f"raw / in-episode physics {results['ratio_raw_physics_rtf_over_in_episode_physics_rtf']}; "
          f"instrumentation ~{results['instrumentation_overhead_s']} s")
    if results["machine"]["under_load"]:
        print(f"NOTE: measured under load (load average {results['machine']['load_average_start']})")
    if "profile" in results:
        print(f"profile ({results['profile']['tool']}): {results['profile']['report']}")
    write_json(args.out.name, results, args.out)
    return results


if __name__ == "__main__":
    main()
