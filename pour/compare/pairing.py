"""Reading two evaluations and pairing their episodes seed by seed.

An evaluation is what `run_demo.py --report FILE.json` wrote: the per-episode JSON lines beside the report
(FILE.jsonl), which is what is read; the .jsonl itself may be given. Two episodes pair when they share the
perception mode, seed, object family set, requested target and disturbance: then the scenes are the same and
only what produced the two runs differs.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pour.evaluate.jobs import ERROR
from pour.evaluate.store import ResultsCorrupt, ResultsStore
from commandline.exit_codes import UsageError

# RunIdentity's fields, in the order a difference is reported
IDENTITY_FIELDS = ("weights_sha256", "scene_sha256", "version", "precision", "closed_loop", "disturbance", "objects")


class ComparisonInputError(UsageError):
    """An evaluation that cannot be read or compared; the message is one line naming the file and the fix."""


@dataclass(frozen=True)
class EpisodeKey:
    """What makes two episodes the same scene and task."""

    perception: str
    seed: int
    objects: str
    target: str | None  # the requested target; None: the seed chose it
    disturbance: str  # RunIdentity.disturbance: "none" or "KIND STRENGTH_M[ at MOMENT]"

    def describe(self) -> str:
        parts = [self.perception, f"seed {self.seed}", self.objects]
        if self.target:
            parts.append(f"target {self.target}")
        if self.disturbance != "none":
            parts.append(f"disturbance {self.disturbance}")
        return " ".join(parts)


@dataclass(frozen=True)
class Evaluation:
    """The episode records of one evaluation, read from `path` (a .jsonl results file)."""

    path: Path
    records: tuple[dict[str, Any], ...]

    @property
    def modes(self) -> list[str]:
        return sorted({r["perception"] for r in self.records})

    def identity(self, mode: str) -> dict[str, Any] | None:
        """The RunIdentity (as stored) of `mode`'s episodes; None for records written before identities."""
        return next((r["identity"] for r in self.records if r["perception"] == mode and r.get("identity")), None)

    def scene_source(self, mode: str) -> str | None:
        """`mode`'s scene as its command line named it: the file (the shipped one when none) and its --set
        overrides; None for records written before they were stored."""
        record = next((r for r in self.records if r["perception"] == mode and "config_overrides" in r), None)
        if record is None:
            return None
        return " ".join([str(record.get("config") or "scenes/kitchen_pour.yaml"),
                         *(f"--set {o}" for o in record["config_overrides"])])


def disturbance_of(record: dict[str, Any]) -> str:
    """The record's disturbance as RunIdentity writes it ("none", "shift_container 0.05", "... at lift")."""
    identity = record.get("identity")
    if isinstance(identity, dict) and "disturbance" in identity:
        return str(identity["disturbance"])
    d = record.get("disturbance")
    if not d or not d.get("strength_m"):
        return "none"
    at = d.get("at", "first_look")
    return f"{d['kind']} {float(d['strength_m']):g}" + ("" if at == "first_look" else f" at {at}")


def key_of(record: dict[str, Any]) -> EpisodeKey:
    return EpisodeKey(str(record["perception"]), int(record["seed"]), str(record.get("objects") or "train"),
                      record.get("requested_target"), disturbance_of(record))


def results_path(path: Path, role: str) -> Path:
    """The .jsonl to read for `path` given as `role` ("base", "candidate"); `ComparisonInputError` otherwise."""
    if path.is_dir():
        raise ComparisonInputError(f"{role} {path} is a folder; pass an evaluation report (the .json that "
                                   "run_demo.py --report wrote) or its .jsonl")
    if path.suffix == ".md":
        raise ComparisonInputError(f"{role} {path} is the markdown table of a report; pass {path.with_suffix('.json')} "
                                   "(the report) or its .jsonl")
    if path.suffix not in (".json", ".jsonl"):
        raise ComparisonInputError(f"{role} {path}: pass an evaluation report (.json, written by run_demo.py "
                                   "--report) or its per-episode results (.jsonl)")
    if path.suffix == ".json":
        _check_report(path, role)
        path = path.with_suffix(".jsonl")
        if not path.is_file():
            raise ComparisonInputError(f"{role}: the per-episode results {path} beside the report are missing; the "
                                       "comparison needs them (copy them beside the report, or rerun the evaluation)")
    return path


def _check_report(path: Path, role: str) -> None:
    try:
        report = json.loads(path.read_text())
    except OSError as err:
        raise ComparisonInputError(f"{role} {path}: cannot read it ({err.strerror or err}); pass a readable "
                                   "evaluation report") from None
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise ComparisonInputError(f"{role} {path} is not JSON; pass the .json that run_demo.py --report wrote, "
                                   "or its .jsonl") from None
    if not (isinstance(report, dict) and report
            and all(isinstance(s, dict) and "perception" in s and "episodes" in s for s in report.values())):
        raise ComparisonInputError(f"{role} {path} is not an evaluation report (run_demo.py --report writes one: "
                                   "a summary per perception mode); pass such a report or its .jsonl")


def load_evaluation(path: Path | str, role: str) -> Evaluation:
    """The records of the evaluation at `path`, refusing what a comparison cannot trust: an unreadable or
    empty file, a line that is not a record, a torn last line (the run was stopped mid-write)."""
    jsonl = results_path(Path(path), role)
    store = ResultsStore(jsonl)
    try:
        records, torn = store.read()
    except OSError as err:
        raise ComparisonInputError(f"{role} {jsonl}: cannot read it ({err.strerror or err}); pass a readable "
                                   "results file") from None
    except UnicodeDecodeError:
        raise ComparisonInputError(f"{role} {jsonl} is not a text file of JSON lines; pass the .jsonl that "
                                   "run_demo.py --report wrote") from None
    except ResultsCorrupt as err:
        raise ComparisonInputError(f"{role}: {err}") from None
    if torn:
        raise ComparisonInputError(f"{role} {jsonl} ends in a torn line (its evaluation was stopped mid-write); "
                                   "rerun that evaluation's command to finish it, then compare")
    if not records:
        raise ComparisonInputError(f"{role} {jsonl} holds no episodes; pass the results of a finished evaluation")
    for number, record in enumerate(records, start=1):
        if not isinstance(record, dict) or "seed" not in record or "perception" not in record:
            raise ComparisonInputError(f"{role} {jsonl} record {number} is not an episode result (no seed or "
                                       "perception); pass the .jsonl that run_demo.py --report wrote")
    return Evaluation(jsonl, tuple(records))


@dataclass(frozen=True)
class Pair:
    """One episode of each side on the same `key`."""

    key: EpisodeKey
    base: dict[str, Any]
    candidate: dict[str, Any]

    @property
    def target_class(self) -> str:
        """The container poured into (the baseline's: the same scene chose it on both sides)."""
        return str(self.base.get("target") or self.candidate.get("target") or "unknown")

    @property
    def worse(self) -> bool:
        return bool(self.base.get("success")) and not self.candidate.get("success")

    @property
    def better(self) -> bool:
        return not self.base.get("success") and bool(self.candidate.get("success"))


@dataclass(frozen=True)
class LeftOut:
    """An episode of one side that is in no pair, and why."""

    side: str  # "base" or "candidate"
    key: EpisodeKey
    why: str  # "only in base", "only in candidate", "crashed (error) in base", ...


@dataclass(frozen=True)
class IdentityDifference:
    mode: str
    field: str
    base: Any
    candidate: Any


@dataclass
class Pairing:
    base: Evaluation
    candidate: Evaluation
    pairs: list[Pair]
    left_out: list[LeftOut] = field(default_factory=list)
    identity_differences: list[IdentityDifference] = field(default_factory=list)

    @property
    def modes(self) -> list[str]:
        return sorted({p.key.perception for p in self.pairs})


def _by_key(evaluation: Evaluation) -> dict[EpisodeKey, dict[str, Any]]:
    out: dict[EpisodeKey, dict[str, Any]] = {}
    for r in evaluation.records:
        out[key_of(r)] = r  # a results file holds one line per episode; a retried error is followed by its result
    return out


def identity_differences(base: Evaluation, candidate: Evaluation, modes: list[str]) -> list[IdentityDifference]:
    out = []
    for mode in modes:
        b, c = base.identity(mode) or {}, candidate.identity(mode) or {}
        for name in IDENTITY_FIELDS:
            if b.get(name) != c.get(name):
                out.append(IdentityDifference(mode, name, b.get(name), c.get(name)))
        sources = base.scene_source(mode), candidate.scene_source(mode)
        if b.get("scene_sha256") != c.get("scene_sha256") and sources[0] != sources[1]:
            out.append(IdentityDifference(mode, "scene", *sources))  # the hash says that they differ, this how
    return out


def seed_span(values) -> str:
    """Seeds (or other values) for a one-line message: "300000-300029" when consecutive, else the first few."""
    values = sorted(set(values), key=lambda v: (not isinstance(v, int), str(v) if not isinstance(v, int) else v))
    if not values:
        return "none"
    if all(isinstance(v, int) for v in values) and len(values) > 2 and values[-1] - values[0] == len(values) - 1:
        return f"{values[0]}-{values[-1]}"
    shown = ", ".join(str(v) for v in values[:6])
    return shown + (f", ... ({len(values)})" if len(values) > 6 else "")


def _why_unpaired(base: dict[EpisodeKey, Any], candidate: dict[EpisodeKey, Any]) -> str:
    """Which part of the key keeps the two sides apart, for the one-line refusal."""
    for name, what, fix in (("perception", "perception modes", "run the candidate with the baseline's --perception"),
                            ("objects", "family sets", "run the candidate with the baseline's --objects"),
                            ("seed", "seeds", "run the candidate on the baseline's seeds (run_demo.py --baseline "
                                              "BASE does)"),
                            ("target", "targets", "run the candidate with the baseline's --target"),
                            ("disturbance", "disturbances", "run the candidate with the baseline's --disturb "
                                                            "options")):
        b = {getattr(k, name) for k in base}
        c = {getattr(k, name) for k in candidate}
        if not b & c:
            return f"their {what} differ (base {seed_span(b)}, candidate {seed_span(c)}); {fix}"
    return "no episode of one matches an episode of the other in mode, seed, family set, target and disturbance " \
           "together; run the candidate with run_demo.py --baseline BASE"


def pair(base: Evaluation, candidate: Evaluation) -> Pairing:
    """The pairs of `base` and `candidate`, what was left out and the identity differences per mode.
    `ComparisonInputError` when nothing pairs."""
    b, c = _by_key(base), _by_key(candidate)
    pairs, left_out = [], []
    for key in sorted(b.keys() | c.keys(), key=lambda k: (k.perception, k.objects, str(k.target), k.disturbance,
                                                          k.seed)):
        rb, rc = b.get(key), c.get(key)
        if rb is None or rc is None:
            side = "base" if rc is None else "candidate"
            left_out.append(LeftOut(side, key, f"only in {side}"))
        elif rb.get("failure_reason") == ERROR or rc.get("failure_reason") == ERROR:
            sides = [s for s, r in (("base", rb), ("candidate", rc)) if r.get("failure_reason") == ERROR]
            for side in sides:
                left_out.append(LeftOut(side, key, f"crashed (error) in {side}; rerunning its evaluation retries it"))
        else:
            pairs.append(Pair(key, rb, rc))
    if not pairs:
        ended = {k: r for k, r in b.items() if r.get("failure_reason") != ERROR}
        ended_c = {k: r for k, r in c.items() if r.get("failure_reason") != ERROR}
        why = _why_unpaired(ended, ended_c) if ended and ended_c else "every shared episode crashed (error) on a side"
        raise ComparisonInputError(f"{base.path} and {candidate.path} have no episodes in common: {why}")
    modes = sorted({p.key.perception for p in pairs})
    return Pairing(base, candidate, pairs, left_out, identity_differences(base, candidate, modes))
