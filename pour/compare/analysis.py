"""The comparison of paired episodes: per perception mode the successes of each side, the seeds that flipped, the
exact McNemar test on them and the paired bootstrap change in the poured fraction; the same per target class,
per family and per failure reason; and the verdict.

Only the mode-level test decides: the breakdowns describe where the flips fall, and testing each of them as well
would raise the chance of a false alarm with every class added.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

from pour.compare.pairing import Pair, Pairing
from pour.compare.rerun import RerunCommands, rerun_commands
from pour.evaluate.report import family_keys
from pour.stats import SIGNIFICANCE, McNemar, PairedChange, mcnemar_exact, paired_bootstrap


@dataclass(frozen=True)
class GroupComparison:
    """Paired episodes of one group (a mode, a target class, a class/family)."""

    name: str
    pairs: int
    base_successes: int
    candidate_successes: int
    mcnemar: McNemar
    poured_change: PairedChange

    @property
    def drop_points(self) -> float:
        """The fall in success rate from base to candidate, in percentage points (negative: a rise)."""
        return 100.0 * (self.base_successes - self.candidate_successes) / max(self.pairs, 1)


@dataclass(frozen=True)
class ReasonChange:
    """How often a failure reason ended the paired episodes on each side; `newly`: candidate failures with
    this reason where the baseline succeeded, `cleared`: baseline failures with it the candidate turned into
    successes."""

    reason: str
    base: int
    candidate: int
    newly: int
    cleared: int


@dataclass(frozen=True)
class Flip:
    """A seed whose outcome differs between the two sides."""

    mode: str
    seed: int
    objects: str
    target: str
    families: dict[str, str]
    direction: str  # "worse" (the baseline succeeded, the candidate failed) or "better"
    base_reason: str | None
    candidate_reason: str | None
    candidate_detail: str
    base_poured: float
    candidate_poured: float
    rerun: RerunCommands


@dataclass(frozen=True)
class ModeComparison:
    mode: str
    overall: GroupComparison
    by_class: list[GroupComparison]
    by_family: list[GroupComparison]
    by_reason: list[ReasonChange]
    flips: list[Flip]
    regressed: bool
    why: str  # why it counts as a regression ("" when it does not)


@dataclass
class Comparison:
    base: str
    candidate: str
    paired: int
    alpha: float
    max_drop: float | None
    modes: list[ModeComparison]
    left_out: list[dict[str, Any]] = field(default_factory=list)
    identity_differences: list[dict[str, Any]] = field(default_factory=list)
    bootstrap: dict[str, int] = field(default_factory=dict)

    @property
    def regressed(self) -> bool:
        return any(m.regressed for m in self.modes)


def _poured(record: dict[str, Any]) -> float:
    return float(record.get("poured_fraction") or 0.0)


def _group(name: str, pairs: list[Pair], resamples: int, seed: int) -> GroupComparison:
    return GroupComparison(
        name, len(pairs), sum(bool(p.base.get("success")) for p in pairs),
        sum(bool(p.candidate.get("success")) for p in pairs),
        mcnemar_exact(sum(p.worse for p in pairs), sum(p.better for p in pairs)),
        paired_bootstrap([_poured(p.base) for p in pairs], [_poured(p.candidate) for p in pairs], resamples, seed))


def _groups(pairs: list[Pair], keys_of: Callable[[Pair], list[str]], resamples: int,
            seed: int) -> list[GroupComparison]:
    members: dict[str, list[Pair]] = {}
    for p in pairs:
        for key in keys_of(p):
            members.setdefault(key, []).append(p)
    return [_group(key, ps, resamples, seed) for key, ps in sorted(members.items())]


def _reasons(pairs: list[Pair]) -> list[ReasonChange]:
    def reason(r: dict[str, Any]) -> str | None:
        return None if r.get("success") else str(r.get("failure_reason"))

    names = sorted({x for p in pairs for x in (reason(p.base), reason(p.candidate)) if x is not None})
    return [ReasonChange(name, sum(reason(p.base) == name for p in pairs),
                         sum(reason(p.candidate) == name for p in pairs),
                         sum(p.worse and reason(p.candidate) == name for p in pairs),
                         sum(p.better and reason(p.base) == name for p in pairs)) for name in names]


def _flip(p: Pair, commands: RerunCommands) -> Flip:
    return Flip(p.key.perception, p.key.seed, p.key.objects, p.target_class, dict(p.base.get("families") or {}),
                "worse" if p.worse else "better",
                None if p.base.get("success") else p.base.get("failure_reason"),
                None if p.candidate.get("success") else p.candidate.get("failure_reason"),
                str(p.candidate.get("failure_detail") or "")[:200], _poured(p.base), _poured(p.candidate), commands)


def _pair_family_keys(p: Pair) -> list[str]:
    return family_keys(p.base)


def compare(pairing: Pairing, alpha: float = SIGNIFICANCE, max_drop: float | None = None, resamples: int = 10000,
            bootstrap_seed: int = 0, recordings: str = "recordings/compare",
            weights: tuple[str, ...] = ()) -> Comparison:
    """Compare the paired episodes mode by mode. A mode regressed when the one-sided McNemar p-value that the
    candidate is worse is below `alpha`, or when its success rate fell by more than `max_drop` percentage
    points (None: no such limit)."""
    modes = []
    for mode in pairing.modes:
        pairs = [p for p in pairing.pairs if p.key.perception == mode]
        overall = _group(mode, pairs, resamples, bootstrap_seed)
        why = []
        if overall.mcnemar.p_worse < alpha:
            why.append(f"McNemar one-sided p {overall.mcnemar.p_worse:.4g} < alpha {alpha:g}")
        if max_drop is not None and overall.drop_points > max_drop:
            why.append(f"success fell {overall.drop_points:.1f} points > --max-drop {max_drop:g}")
        flips = [_flip(p, rerun_commands(p, pairing, recordings, weights)) for p in pairs if p.worse or p.better]
        modes.append(ModeComparison(mode, overall, _groups(pairs, lambda p: [p.target_class], resamples,
                                                           bootstrap_seed),
                                    _groups(pairs, _pair_family_keys, resamples, bootstrap_seed), _reasons(pairs),
                                    flips, bool(why), "; ".join(why)))
    return Comparison(str(pairing.base.path), str(pairing.candidate.path), len(pairing.pairs), alpha, max_drop, modes,
                      [{"side": x.side, "mode": x.key.perception, "seed": x.key.seed, "key": x.key.describe(),
                       "why": x.why} for x in pairing.left_out],
                      [d.__dict__ for d in pairing.identity_differences],
                      {"resamples": resamples, "seed": bootstrap_seed})
