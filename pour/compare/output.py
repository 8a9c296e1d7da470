"""A comparison written out: markdown, JSON, a PNG of success by target class and JUnit XML.

The PNG: per perception mode, each target class's success rate with its 95% Wilson interval, baseline beside
candidate, and the seeds that flipped written under the class (red: the candidate failed where the baseline
succeeded; green: the reverse). The JUnit file: one test case per paired seed and mode, failed where the candidate
failed and the baseline did not, so that a CI system lists the regressions as failed tests.
"""

from __future__ import annotations

import dataclasses
import json
import socket
import xml.etree.ElementTree as ET
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from pour.compare.analysis import Comparison, GroupComparison, ModeComparison
from pour.compare.pairing import Pairing, seed_span
from pour.stats import wilson_interval


def _p(value: float) -> str:
    return f"{value:.3g}" if value >= 1e-3 else f"{value:.1e}"


def _change(g: GroupComparison) -> str:
    c = g.poured_change
    return f"{c.mean:+.3f} [{c.low:+.3f}, {c.high:+.3f}]"


def _group_rows(groups: list[GroupComparison]) -> list[str]:
    return [f"| {g.name} | {g.pairs} | {g.base_successes} | {g.candidate_successes} | {g.mcnemar.worse} | "
            f"{g.mcnemar.better} | {_p(g.mcnemar.p_two_sided)} | {_p(g.mcnemar.p_worse)} | {_change(g)} |"
            for g in groups]


_GROUP_HEADER = ["| {what} | pairs | base ok | candidate ok | worse | better | McNemar p (two-sided) | "
                 "p (candidate worse) | change in mean poured [95% bootstrap] |",
                 "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |"]


def _groups_table(what: str, groups: list[GroupComparison]) -> list[str]:
    return [_GROUP_HEADER[0].format(what=what), _GROUP_HEADER[1], *_group_rows(groups)]


def verdict_line(comparison: Comparison) -> str:
    if comparison.regressed:
        return "REGRESSION: " + "; ".join(f"{m.mode}: {m.why} ({m.overall.mcnemar.worse} seed(s) flipped to failure"
                                           f" in {', '.join(_flip_classes(m)) or 'no class'})"
                                           for m in comparison.modes if m.regressed)
    limit = f" and no fall beyond {comparison.max_drop:g} points" if comparison.max_drop is not None else ""
    return f"no significant drop (alpha {comparison.alpha:g}{limit})"


def _flip_classes(m: ModeComparison) -> list[str]:
    counts: dict[str, int] = {}
    for f in m.flips:
        if f.direction == "worse":
            counts[f.target] = counts.get(f.target, 0) + 1
    return [f"{name} {n}" for name, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))]


def left_out_lines(comparison: Comparison) -> list[str]:
    """The left-out episodes grouped by why, with their seeds as spans."""
    groups: dict[str, list[int]] = {}
    for x in comparison.left_out:
        groups.setdefault(f"{x['mode']} {x['why']}", []).append(x["seed"])
    return [f"{why}: {len(seeds)} seed(s), {seed_span(seeds)}" for why, seeds in groups.items()]


def markdown(comparison: Comparison) -> str:
    c = comparison
    lines = [f"# Comparison: {c.base} (base) against {c.candidate} (candidate)", "",
             f"{c.paired} paired episodes (by perception mode, seed, family set, target and disturbance); "
             f"{len(c.left_out)} left out.", "", f"**{verdict_line(c)}**", ""]
    if c.left_out:
        lines += ["Left out (every one in the JSON):", ""] + [f"- {line}" for line in left_out_lines(c)] + [""]
    if c.identity_differences:
        lines += ["What differs between the two runs' identities:", "", "| mode | field | base | candidate |",
                  "| --- | --- | --- | --- |"]
        lines += [f"| {d['mode']} | {d['field']} | {d['base']} | {d['candidate']} |" for d in c.identity_differences]
    else:
        lines.append("The two runs' identities (weights, scene YAML, version, precision, closed loop, disturbance, "
                     "family set) are the same: what differs is code the identity does not name.")
    lines += ["", "Per perception mode (worse: base succeeded, candidate failed; better: the reverse; change in "
                  "mean poured fraction, candidate - base):", "", *_groups_table("mode", [m.overall for m in c.modes])]
    for m in c.modes:
        lines += ["", f"## {m.mode}" + (f": regression ({m.why})" if m.regressed else ""), "",
                  *_groups_table("target class", m.by_class), "", *_groups_table("class/family", m.by_family)]
        if m.by_reason:
            lines += ["", "| failure reason | base | candidate | newly (base ok) | cleared (candidate ok) |",
                      "| --- | ---: | ---: | ---: | ---: |"]
            lines += [f"| {r.reason} | {r.base} | {r.candidate} | {r.newly} | {r.cleared} |" for r in m.by_reason]
        if m.flips:
            lines += ["", "Flipped seeds:", ""]
            for f in m.flips:
                arrow = "base ok, candidate " + str(f.candidate_reason) if f.direction == "worse" else \
                    f"base {f.base_reason}, candidate ok"
                families = ", ".join(f"{k} {v}" for k, v in f.families.items())
                lines.append(f"- seed {f.seed} ({f.target}; {families}): {arrow}; poured {f.base_poured:.2f} -> "
                             f"{f.candidate_poured:.2f}" + (f" ({f.candidate_detail})" if f.candidate_detail else ""))
                lines.append(f"  - candidate: `{f.rerun.candidate}`"
                             + (f" ({f.rerun.candidate_note})" if f.rerun.candidate_note else ""))
                lines.append(f"  - base: `{f.rerun.base}`" if f.rerun.base else f"  - base: no command here "
                                                                                 f"({f.rerun.base_note})")
    return "\n".join(lines) + "\n"


def to_json(comparison: Comparison) -> dict[str, Any]:
    out = dataclasses.asdict(comparison)
    out["regressed"] = comparison.regressed
    out["verdict"] = verdict_line(comparison)
    for m, raw in zip(comparison.modes, out["modes"]):
        for g, graw in zip([m.overall, *m.by_class, *m.by_family],
                           [raw["overall"], *raw["by_class"], *raw["by_family"]]):
            graw["drop_points"] = round(g.drop_points, 3)
    return out


def write_png(comparison: Comparison, path: Path) -> None:
    """Success by target class with Wilson intervals, base against candidate, flipped seeds named."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    modes = comparison.modes
    fig, axes = plt.subplots(1, len(modes), figsize=(max(4.5, 2.2 * max(len(m.by_class) for m in modes)) * len(modes),
                                                      4.8), squeeze=False)
    for ax, m in zip(axes[0], modes):
        for offset, side, colour in ((-0.15, "base", "tab:blue"), (0.15, "candidate", "tab:orange")):
            xs, ys, lows, highs = [], [], [], []
            for i, g in enumerate(m.by_class):
                s = g.base_successes if side == "base" else g.candidate_successes
                low, high = wilson_interval(s, g.pairs)
                rate = s / max(g.pairs, 1)
                xs.append(i + offset)
                ys.append(rate)
                lows.append(max(0.0, rate - low))  # >= 0 against rounding at a rate of 0 or 1
                highs.append(max(0.0, high - rate))
            ax.errorbar(xs, ys, yerr=[lows, highs], fmt="o", capsize=4, color=colour, label=side)
        for i, g in enumerate(m.by_class):
            worse = [f.seed for f in m.flips if f.target == g.name and f.direction == "worse"]
            better = [f.seed for f in m.flips if f.target == g.name and f.direction == "better"]
            text = "\n".join([*(f"v {s}" for s in worse[:8]), *(f"^ {s}" for s in better[:4])])
            more = len(worse) - 8 + max(0, len(better) - 4)
            if more > 0:
                text += f"\n+{more} more"
            if text:
                ax.text(i, 0.02, text, ha="center", va="bottom", fontsize=7, family="monospace",
                        color="tab:red" if worse else "tab:green")
        ax.set_xticks(range(len(m.by_class)), [f"{g.name}\n({g.pairs} pairs)" for g in m.by_class])
        ax.set_xlim(-0.6, len(m.by_class) - 0.4)
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("success rate (95% Wilson)")
        title = f"{m.mode}: {m.overall.mcnemar.worse} worse, {m.overall.mcnemar.better} better, " \
                f"p(worse) {_p(m.overall.mcnemar.p_worse)}"
        ax.set_title(title, fontsize=9, color="tab:red" if m.regressed else "black")
        # under the class names: inside the axes it covered the flipped seeds listed at the foot of a class
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, fontsize=8, frameon=False)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle("v: seed the candidate failed and the base did not; ^: the reverse", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def junit_xml(comparison: Comparison, pairing: Pairing) -> ET.ElementTree:
    """One <testsuite> per mode, one <testcase> per paired seed; <failure> where the candidate regressed."""
    flips = {(f.mode, f.seed, f.objects): f for m in comparison.modes for f in m.flips}
    stamp = datetime.now(timezone.utc).replace(microsecond=0, tzinfo=None).isoformat()
    root = ET.Element("testsuites", name="pour.compare")
    total = failed = 0
    for m in comparison.modes:
        pairs = [p for p in pairing.pairs if p.key.perception == m.mode]
        suite_failures = sum(p.worse for p in pairs)
        suite = ET.SubElement(root, "testsuite", name=f"pour.compare.{m.mode}", tests=str(len(pairs)),
                              failures=str(suite_failures), errors="0", skipped="0", time="0", timestamp=stamp,
                              hostname=socket.gethostname() or "localhost")
        props = ET.SubElement(suite, "properties")
        for name, value in (("base", comparison.base), ("candidate", comparison.candidate),
                            ("mcnemar_p_two_sided", f"{m.overall.mcnemar.p_two_sided:.6g}"),
                            ("mcnemar_p_candidate_worse", f"{m.overall.mcnemar.p_worse:.6g}"),
                            ("regressed", str(m.regressed).lower())):
            ET.SubElement(props, "property", name=name, value=value)
        for p in pairs:
            case = ET.SubElement(suite, "testcase", name=p.key.describe(),
                                 classname=f"pour.compare.{m.mode}.{p.target_class}",
                                 time=f"{float(p.candidate.get('wall_time') or 0.0):.3f}")
            if p.worse:
                f = flips[(m.mode, p.key.seed, p.key.objects)]
                failure = ET.SubElement(case, "failure", type=str(f.candidate_reason),
                                        message=f"the baseline succeeded, the candidate failed: {f.candidate_reason}")
                failure.text = "\n".join(x for x in (f.candidate_detail, f"rerun the candidate: {f.rerun.candidate}",
                                                     f"rerun the base: {f.rerun.base}" if f.rerun.base else "") if x)
        total += len(pairs)
        failed += suite_failures
    root.set("tests", str(total))
    root.set("failures", str(failed))
    root.set("errors", "0")
    root.set("time", "0")
    ET.indent(root)
    return ET.ElementTree(root)


def output_paths(out: Path) -> tuple[Path, Path, Path]:
    """(markdown, JSON, PNG) beside `--out` (its suffix, if any, replaced)."""
    stem = out.with_suffix("") if out.suffix in (".md", ".json", ".png") else out
    return stem.with_name(stem.name + ".md"), stem.with_name(stem.name + ".json"), stem.with_name(stem.name + ".png")


def write_all(comparison: Comparison, pairing: Pairing, out: Path | None, junit: Path | None) -> list[Path]:
    """Write what was asked for; returns the paths written."""
    written = []
    if out is not None:
        md, js, png = output_paths(out)
        md.parent.mkdir(parents=True, exist_ok=True)
        md.write_text(markdown(comparison))
        js.write_text(json.dumps(to_json(comparison), indent=2, default=str) + "\n")
        write_png(comparison, png)
        written += [md, js, png]
    if junit is not None:
        junit.parent.mkdir(parents=True, exist_ok=True)
        junit_xml(comparison, pairing).write(junit, encoding="utf-8", xml_declaration=True)
        written.append(junit)
    return written
