"""`run_demo.py ... --baseline BASE` and `--before REV`: run the candidate on exactly the baseline's episodes.

`BaselinePlan` is what a baseline evaluation fixes: its seeds, perception modes, family set, requested target and
disturbance. The candidate's options may change anything else (weights, precision, closed loop, the code
itself); an option given on the command line that contradicts the plan is refused, since the two runs would no
longer pair. `--before REV` first produces the baseline: REV is checked out into a temporary git worktree and
`run_demo.py` runs there (its own modules, scenes and shipped weights) with the options given here, writing its
report beside the candidate's (a rerun reuses its finished episodes, as any evaluation does).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from commandline.exit_codes import CommandError, ExitCode, UsageError
from pour.compare.pairing import Evaluation, disturbance_of, seed_span

ROOT = Path(__file__).resolve().parents[2]
# run_demo.py's options that only this comparison reads (with how many values each takes): not passed on to the
# baseline's own run_demo.py at --before's revision, which may not know them
COMPARISON_OPTIONS = {"--baseline": 1, "--before": 1, "--junit": 1, "--alpha": 1, "--max-drop": 1, "--report": 1,
                      "--record": 0, "--no-record": 0, "--recordings": 1}


@dataclass(frozen=True)
class BaselinePlan:
    """The episodes a baseline ran: the candidate runs these and nothing else."""

    seeds: tuple[int, ...]
    modes: tuple[str, ...]
    objects: str
    target: str | None
    disturbance: str  # "none" or "KIND STRENGTH_M[ at MOMENT]" (RunIdentity.disturbance)

    @property
    def disturb(self) -> tuple[str, float | None, str]:
        """(--disturb, --disturb-strength, --disturb-at); strength None for no disturbance."""
        if self.disturbance == "none":
            return "none", None, "first_look"
        kind, strength, *rest = self.disturbance.split()
        return kind, float(strength), rest[1] if rest[:1] == ["at"] else "first_look"

    def describe_seeds(self) -> str:
        return seed_span(self.seeds)


def plan_of(evaluation: Evaluation) -> BaselinePlan:
    """The plan of a baseline evaluation; `UsageError` when its episodes do not form one plan."""
    records = evaluation.records

    def one(name: str, values: set) -> object:
        if len(values) != 1:
            raise UsageError(f"--baseline {evaluation.path} mixes {name}s ({', '.join(sorted(map(str, values)))}); "
                             "pass the results of one evaluation")
        return next(iter(values))

    return BaselinePlan(tuple(sorted({int(r["seed"]) for r in records})), tuple(evaluation.modes),
                        str(one("family set", {r.get("objects") or "train" for r in records})),
                        one("requested target", {r.get("requested_target") for r in records}),  # type: ignore[arg-type]
                        str(one("disturbance", {disturbance_of(r) for r in records})))


def check_options(plan: BaselinePlan, given: dict[str, object], source: str) -> None:
    """Refuse options given on the command line (`given`: dest -> value, only those given) that contradict
    `plan`, with one line naming each contradiction and the fix."""
    problems = []
    if "seed" in given or "episodes" in given:
        first, count = int(given.get("seed", plan.seeds[0])), int(given.get("episodes", len(plan.seeds)))
        if tuple(range(first, first + count)) != plan.seeds:
            problems.append(f"--seed/--episodes ask for seeds {first}-{first + count - 1}, the baseline ran "
                            f"{plan.describe_seeds()}")
    if "perception" in given:
        modes = ("affordancenet", "oracle") if given["perception"] == "both" else (str(given["perception"]),)
        if modes != plan.modes:
            problems.append(f"--perception {given['perception']}, the baseline ran {' and '.join(plan.modes)}")
    if "objects" in given and given["objects"] != plan.objects:
        problems.append(f"--objects {given['objects']}, the baseline ran {plan.objects}")
    if "target" in given and given["target"] != plan.target:
        problems.append(f"--target {given['target']}, the baseline's was {plan.target or 'chosen by each seed'}")
    kind, strength, at = plan.disturb
    for dest, flag, theirs in (("disturb", "--disturb", kind), ("disturb_strength", "--disturb-strength", strength),
                               ("disturb_at", "--disturb-at", at)):
        if dest in given and not (theirs is None and dest == "disturb_strength") and given[dest] != theirs:
            problems.append(f"{flag} {given[dest]}, the baseline's was {theirs}")
    if problems:
        raise UsageError(f"{source}: " + "; ".join(problems) + " (leave these options out: the baseline's are run)")


def baseline_report_path(report: Path, commit: str) -> Path:
    """Where --before's baseline report goes: beside the candidate's, named by the commit."""
    return report.with_name(f"{report.stem}.before-{commit[:12]}.json")


def resolve_revision(rev: str) -> str:
    """The full commit hash of `rev` in this checkout; `UsageError` when git cannot name it."""
    try:
        done = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}"],
                              capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise UsageError(f"--before {rev}: git could not be run ({err}); install git or pass --baseline") from None
    if done.returncode != 0 or not done.stdout.strip():
        raise UsageError(f"--before {rev}: not a commit of the git checkout at {ROOT} (git log --oneline lists "
                         "them); pass a commit, branch or tag")
    return done.stdout.strip()


def baseline_argv(argv: list[str], report: Path) -> list[str]:
    """`argv` without the comparison's own options, plus `--report report` (absolute); a --weights path made
    absolute, since the baseline runs in another folder."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        arg = argv[i]
        name = arg.split("=", 1)[0]
        if name in COMPARISON_OPTIONS:
            i += 1 + (COMPARISON_OPTIONS[name] if "=" not in arg else 0)
            continue
        if name == "--weights":
            value = arg.split("=", 1)[1] if "=" in arg else argv[i + 1]
            out += ["--weights", str(Path(value).resolve())]
            i += 1 if "=" in arg else 2
            continue
        out.append(arg)
        i += 1
    return [*out, "--report", str(report.resolve())]


def produce_baseline(rev: str, argv: list[str], report: Path) -> Path:
    """Run the evaluation `argv` asks for at revision `rev` (in a temporary worktree) and return its report.
    The baseline's episode output streams through; `CommandError` when its run fails."""
    commit = resolve_revision(rev)
    base_report = baseline_report_path(report, commit)
    base_report.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="pour-before-") as tmp:
        tree = Path(tmp) / "tree"
        added = subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), commit],
                               capture_output=True, text=True)
        if added.returncode != 0:
            raise CommandError(f"--before {rev}: git worktree add failed ({added.stderr.strip().splitlines()[-1:]}); "
                               "pass --baseline with a report instead", ExitCode.ENVIRONMENT)
        try:
            cmd = [sys.executable, "run_demo.py", *baseline_argv(argv, base_report)]
            print(f"baseline at {commit[:12]} ({rev}): {' '.join(cmd[1:])}", flush=True)
            code = subprocess.run(cmd, cwd=tree, env={**os.environ, "PYTHONPATH": str(tree)}).returncode
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)], capture_output=True)
    if code == ExitCode.INTERRUPTED:
        raise KeyboardInterrupt
    if code not in (ExitCode.OK, ExitCode.TASK_FAILED, ExitCode.EPISODE_ERRORS) or not base_report.is_file():
        raise CommandError(f"--before {rev}: the baseline's run_demo.py at {commit[:12]} exited {code} (its message "
                           "is above; an option given here that the older revision does not know gives 2)",
                           ExitCode(code) if code in ExitCode._value2member_map_ else ExitCode.ENVIRONMENT)
    return base_report
