"""The one `run_demo.py` command that reruns and records a paired episode on either side.

A record names its task, seed, family set, requested target, disturbance, scene file and --set overrides, and its
run identity the closed loop and the resolved precision; the weights appear only by their SHA-256. A side's command
is given where this tree can rebuild its identity: its scene file with its overrides reads to the same effective
configuration here, the package version is this tree's, and (learned modes) a weights file
of that SHA-256 among the shipped weights and the `--weights` files passed to the comparison. What the identity
does not hold (the code itself, between two versions) it cannot check: a command for another commit's run
belongs in a checkout of that commit.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pour.compare.pairing import Pair, Pairing


@dataclass(frozen=True)
class RerunCommands:
    """`candidate`/`base`: the command, or None where this tree cannot rebuild that side's identity, and the
    note saying what differs."""

    candidate: str | None
    base: str | None
    candidate_note: str = ""
    base_note: str = ""


def _this_tree(record: dict[str, Any]) -> dict[str, str]:
    """This tree's identity fields for `record`'s scene: its file (the shipped one unless the record names
    another) with its --set overrides, and the package version."""
    from pour.evaluate.jobs import package_version, scene_sha256
    from strict_config import ConfigError

    try:
        scene = scene_sha256(record.get("config"), record.get("config_overrides") or ())
    except ConfigError as err:  # the file is gone or no longer takes the overrides
        scene = f"unreadable here ({err})"
    return {"scene_sha256": scene, "version": package_version()}


def _weights_by_sha(weights: tuple[str, ...]) -> dict[str, str]:
    from commandline.files import file_sha256
    from perception.shipped import DEFAULT_WEIGHTS

    out = {}
    for path in (*weights, str(DEFAULT_WEIGHTS)):
        if Path(path).is_file():
            out.setdefault(file_sha256(path), path)
    return out


def command_for(record: dict[str, Any], recordings: str, weights_path: str | None) -> str:
    """`python run_demo.py ...` that reruns `record`'s episode as one recorded episode into `recordings`."""
    identity = record.get("identity") or {}
    args = ["python", "run_demo.py", "--perception", str(record["perception"]), "--seed", str(record["seed"]),
            "--objects", str(record.get("objects") or "train")]
    if record.get("task", "pour") != "pour":
        args += ["--task", str(record["task"])]
    if record.get("config"):
        args += ["--config", str(record["config"])]
    for override in record.get("config_overrides") or ():
        args += ["--set", str(override)]
    if record.get("requested_target"):
        args += ["--target", str(record["requested_target"])]
    disturbance = str(identity.get("disturbance", "none"))
    if disturbance != "none":
        kind, strength, *rest = disturbance.split()
        args += ["--disturb", kind, "--disturb-strength", strength]
        if rest[:1] == ["at"]:
            args += ["--disturb-at", rest[1]]
    closed = identity.get("closed_loop", record.get("closed_loop", True))
    args += ["--closed-loop", "on" if closed else "off"]
    if weights_path is not None:
        args += ["--weights", weights_path]
    if identity.get("precision"):
        args += ["--precision", str(identity["precision"])]
    return shlex.join([*args, "--record", "--recordings", recordings])


def _side(record: dict[str, Any], weights: dict[str, str], recordings: str) -> tuple[str | None, str]:
    identity = record.get("identity")
    tree = _this_tree(record)
    if not identity:
        return None, "its record has no run identity (written by an older version)"
    differs = [f"{name} {str(identity.get(name))[:12]} (this tree {value[:12]})" for name, value in tree.items()
               if identity.get(name) != value]
    weights_path = None
    if identity.get("weights_sha256"):
        weights_path = weights.get(identity["weights_sha256"])
        if weights_path is None:
            differs.append(f"weights {identity['weights_sha256'][:12]} (no such file here: pass it with --weights)")
    if differs:
        return None, "this tree differs: " + ", ".join(differs)
    return command_for(record, recordings, weights_path), ""


def rerun_commands(p: Pair, pairing: Pairing, recordings: str, weights: tuple[str, ...] = ()) -> RerunCommands:
    """The rerun commands of both sides of pair `p` (recordings under `recordings`/candidate and /base)."""
    by_sha = _weights_by_sha(weights)
    cand, cand_note = _side(p.candidate, by_sha, f"{recordings}/candidate")
    base, base_note = _side(p.base, by_sha, f"{recordings}/base")
    if cand is None:  # the candidate's command, even where this tree is not its tree: the note says so
        weights_path = by_sha.get((p.candidate.get("identity") or {}).get("weights_sha256") or "", None)
        cand = command_for(p.candidate, f"{recordings}/candidate", weights_path)
    return RerunCommands(cand, base, cand_note, base_note)
