"""Success rates with Wilson intervals, learned vs oracle side by side, as JSON and markdown.

Episodes that ended in `error` crashed instead of ending: they are counted apart (`errored`) and left out of
every rate, since they say nothing about the task. So are episodes whose disturbance could not be applied
(`disturbance_not_applied`, e.g. no free spot at the asked distance): they ran undisturbed, and a rate "under"
the disturbance must not count them.
"""

from __future__ import annotations

import json
import statistics
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from commandline.files import write_atomically
from pour.evaluate.jobs import ERROR
from pour.stats import wilson_interval


@dataclass
class ModeSummary:
    """Aggregates of one perception mode. `episodes` counts the episodes that ended (success or a named
    failure); `errored` those that crashed, which no rate includes. `identity`: the run that produced them."""

    perception: str
    episodes: int
    successes: int
    success_rate: float
    success_interval: tuple[float, float]
    mean_poured: float
    mean_poured_of_successes: float
    mean_spilled: float
    failure_reasons: dict[str, int] = field(default_factory=dict)
    mean_phase_times: dict[str, float] = field(default_factory=dict)
    mean_wall_time: float = 0.0
    failures: list[dict[str, Any]] = field(default_factory=list)
    errored: int = 0
    identity: dict[str, Any] | None = None
    # "class/family" (the bottle's and the target's) and "target class" -> [successes, episodes]
    by_family: dict[str, list[int]] = field(default_factory=dict)
    by_target_class: dict[str, list[int]] = field(default_factory=dict)
    disturbance_not_applied: int = 0  # episodes whose disturbance could not be applied, in no rate
    disturbance_not_applied_note: str = ""  # why, as the first such record says
    task: str = "pour"  # what the episodes did (records without a task are pours)
    placements: dict[str, int] = field(default_factory=dict)  # put-away: where the tools came to rest


def _tally(records: list[dict[str, Any]], keys_of) -> dict[str, list[int]]:
    """[successes, episodes] per key; `keys_of(record)` names the keys one record counts towards."""
    out: dict[str, list[int]] = {}
    for r in records:
        for key in keys_of(r):
            entry = out.setdefault(key, [0, 0])
            entry[0] += bool(r.get("success"))
            entry[1] += 1
    return dict(sorted(out.items()))


def task_of(record: dict[str, Any]) -> str:
    return str(record.get("task") or "pour")


def held_object(record: dict[str, Any]) -> str:
    """What the robot picks up: the bottle, or the put-away's tool (its class names it in the scene)."""
    return str(record.get("tool") or "bottle") if task_of(record) == "put_away" else "bottle"


def family_keys(record: dict[str, Any]) -> list[str]:
    """The held object's (bottle or tool) and the target's 'class/family' (records written before families
    existed have none)."""
    families = record.get("families") or {}
    target = record.get("target")
    return [f"{name}/{families[name]}" for name in (held_object(record), target) if name in families]


def class_keys(record: dict[str, Any]) -> list[str]:
    """The target's class, and for a put-away the tool's."""
    keys = [record["target"]] if record.get("target") else []
    return keys + ([held_object(record)] if task_of(record) == "put_away" else [])


def not_disturbed(record: dict[str, Any]) -> bool:
    """Whether the record's disturbance came due and could not be applied (the episode ran undisturbed)."""
    disturbance = record.get("disturbance")
    return isinstance(disturbance, dict) and disturbance.get("applied") is False


def summarise(records: list[dict[str, Any]]) -> dict[str, ModeSummary]:
    """One summary per perception mode found in `records`, modes in alphabetical order."""
    out = {}
    for mode in sorted({r["perception"] for r in records}):
        undisturbed = [r for r in records if r["perception"] == mode and r.get("failure_reason") != ERROR
                       and not_disturbed(r)]
        rs = [r for r in records if r["perception"] == mode and r.get("failure_reason") != ERROR
              and not not_disturbed(r)]
        errored = [r for r in records if r["perception"] == mode and r.get("failure_reason") == ERROR]
        wins = [r for r in rs if r.get("success")]
        phases: dict[str, list[float]] = {}
        for r in rs:
            for k, v in (r.get("phase_times") or {}).items():
                phases.setdefault(k, []).append(float(v))
        out[mode] = ModeSummary(
            perception=mode, episodes=len(rs), successes=len(wins), success_rate=len(wins) / max(len(rs), 1),
            success_interval=wilson_interval(len(wins), len(rs)),
            mean_poured=statistics.fmean([float(r.get("poured_fraction", 0.0)) for r in rs]) if rs else 0.0,
            mean_poured_of_successes=statistics.fmean([float(r.get("poured_fraction", 0.0)) for r in wins])
            if wins else 0.0,
            mean_spilled=statistics.fmean([float(r.get("spilled_fraction", 0.0)) for r in rs]) if rs else 0.0,
            failure_reasons=dict(Counter(r.get("failure_reason") for r in rs if not r.get("success"))),
            mean_phase_times={k: statistics.fmean(v) for k, v in sorted(phases.items())},
            mean_wall_time=statistics.fmean([float(r.get("wall_time", 0.0)) for r in rs]) if rs else 0.0,
            failures=[{"seed": r["seed"], "reason": r.get("failure_reason"),
                       "detail": str(r.get("failure_detail", ""))[:200]} for r in rs + errored if not r.get("success")],
            errored=len(errored),
            identity=next((r["identity"] for r in records if r["perception"] == mode and r.get("identity")), None),
            by_family=_tally(rs, family_keys),
            by_target_class=_tally(rs, class_keys),
            disturbance_not_applied=len(undisturbed),
            disturbance_not_applied_note=str(undisturbed[0]["disturbance"].get("note", "")) if undisturbed else "",
            task=next((task_of(r) for r in rs + errored), "pour"),
            placements=dict(Counter(str(r["placement"]) for r in rs if r.get("placement"))),
        )
    return out


def markdown_report(summaries: dict[str, ModeSummary]) -> str:
    modes = list(summaries)
    rows = [("episodes", lambda s: str(s.episodes)),
            ("success rate", lambda s: f"{100 * s.success_rate:.1f}%"),
            ("95% interval (Wilson)", lambda s: f"{100 * s.success_interval[0]:.1f}-{100 * s.success_interval[1]:.1f}%"),
            *([("mean poured", lambda s: f"{s.mean_poured:.3f}"),
               ("mean poured (successes)", lambda s: f"{s.mean_poured_of_successes:.3f}"),
               ("mean spilled", lambda s: f"{s.mean_spilled:.3f}")]
              if any(s.task == "pour" for s in summaries.values()) else
              [("tool at rest", lambda s: ", ".join(f"{k}: {v}" for k, v in sorted(s.placements.items()))
                or "none")]),
            ("failures", lambda s: ", ".join(f"{k}: {v}" for k, v in sorted(s.failure_reasons.items(),
                                                                           key=lambda kv: str(kv[0]))) or "none"),
            ("errored (not counted; the next run retries them)", lambda s: str(s.errored)),
            ("disturbance not applied (not counted)", lambda s: str(s.disturbance_not_applied)
             + (f" ({s.disturbance_not_applied_note})" if s.disturbance_not_applied_note else "")),
            ("mean wall time / episode (s)", lambda s: f"{s.mean_wall_time:.1f}")]
    phases = sorted({p for s in summaries.values() for p in s.mean_phase_times})
    rows += [(f"phase {p} (s sim)", lambda s, p=p: f"{s.mean_phase_times.get(p, float('nan')):.2f}") for p in phases]
    lines = ["| | " + " | ".join(modes) + " |", "| --- |" + " --- |" * len(modes)]
    lines += [f"| {name} | " + " | ".join(fn(summaries[m]) for m in modes) + " |" for name, fn in rows]
    breakdown = sorted({k for s in summaries.values() for k in (*s.by_target_class, *s.by_family)},
                       key=lambda k: ("/" in k, k))
    if breakdown:
        lines += ["", "Success by class and by family (successes / episodes, Wilson 95% interval):", "",
                  "| class or class/family | " + " | ".join(modes) + " |", "| --- |" + " --- |" * len(modes)]
        for key in breakdown:
            cells = []
            for m in modes:
                s, n = {**summaries[m].by_target_class, **summaries[m].by_family}.get(key, (0, 0))
                lo, hi = wilson_interval(s, n) if n else (0.0, 0.0)
                cells.append(f"{s}/{n} ({100 * lo:.0f}-{100 * hi:.0f}%)" if n else "")
            lines.append(f"| {key} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_report(records: list[dict[str, Any]], json_path: Path | None, markdown_path: Path | None) -> dict:
    """Write the JSON and markdown reports of `records` (either path may be None), each whole or not at all (an
    `OSError` leaves what stood there before); returns the JSON content."""
    summaries = summarise(records)
    report = {mode: s.__dict__ for mode, s in summaries.items()}
    if json_path is not None:
        write_atomically(json_path, json.dumps(report, indent=2, default=str) + "\n")
    md = markdown_report(summaries)
    if markdown_path is not None:
        write_atomically(markdown_path, md)
    return report
