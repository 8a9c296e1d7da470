"""Two checkpoints on the same test images: F_beta^w differences with paired bootstrap intervals.

    python -m perception.compare_reports BASE.json NEW.json [--resamples 2000] [--markdown FILE]

Both reports are written by `python -m perception.evaluate --out` on the same split (the same image ids). Each
bootstrap resample draws the images with replacement, the same draw for both checkpoints, and recomputes each
affordance's F_beta^w (the mean over the drawn images whose ground truth has it) and their average, exactly as
`perception.evaluate` aggregates them. A difference is `better` or `worse` when its 95% interval excludes zero,
else `equal`. Object AP50 is listed beside it without an interval. Exit 0; 1 when the average is worse; 2 for
reports that cannot be compared.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import numpy as np

from commandline.exit_codes import CommandError, ExitCode, run_command

AVERAGE = "average"


class Verdict(Enum):
    BETTER = "better"
    EQUAL = "equal"
    WORSE = "worse"


@dataclass(frozen=True)
class ScoreDifference:
    """One affordance's (or the average's) F_beta^w, 0..1, for both checkpoints, and the paired difference."""

    name: str
    images: int
    base: float
    new: float
    low: float  # 2.5th percentile of new - base over the resamples
    high: float  # 97.5th percentile

    @property
    def difference(self) -> float:
        return self.new - self.base

    @property
    def verdict(self) -> Verdict:
        if self.low > 0:
            return Verdict.BETTER
        if self.high < 0:
            return Verdict.WORSE
        return Verdict.EQUAL


def score_table(per_image: Sequence[Mapping]) -> tuple[list[str], np.ndarray]:
    """The affordance names and an (images, affordances) array of image-level F_beta^w, NaN where the image's
    ground truth does not have the affordance."""
    names = sorted({a for record in per_image for a in record["fbeta_w"]})
    table = np.full((len(per_image), len(names)), np.nan)
    for i, record in enumerate(per_image):
        for j, name in enumerate(names):
            if name in record["fbeta_w"]:
                table[i, j] = float(record["fbeta_w"][name])
    return names, table


def _aggregate(table: np.ndarray, draws: np.ndarray) -> np.ndarray:
    """Per resample (rows of ``draws``, image indices): each affordance's mean over its images, and the average
    of those means as the last column."""
    picked = table[draws]  # (resamples, images, affordances)
    present = ~np.isnan(picked)
    counts = present.sum(axis=1)
    sums = np.where(present, picked, 0.0).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = sums / counts
    return np.concatenate([means, np.nanmean(means, axis=1, keepdims=True)], axis=1)


def compare(base: Mapping, new: Mapping, resamples: int = 2000, seed: int = 0) -> list[ScoreDifference]:
    """Paired bootstrap of the two reports' F_beta^w, per affordance and their average (last)."""
    if base.get("split") != new.get("split"):
        raise CommandError(f"the reports are of different splits ({base.get('split')} and {new.get('split')}); "
                           "evaluate both checkpoints on the same split")
    base_images = {r["id"]: r for r in base["per_image"]}
    new_images = {r["id"]: r for r in new["per_image"]}
    if set(base_images) != set(new_images):
        only = sorted(set(base_images) ^ set(new_images))
        raise CommandError(f"the reports hold different images ({len(only)} in one only, e.g. {only[0]}); "
                           "evaluate both on the same dataset without --limit")
    ids = sorted(base_images)
    names, base_table = score_table([base_images[i] for i in ids])
    new_names, new_table = score_table([new_images[i] for i in ids])
    if names != new_names or not np.array_equal(np.isnan(base_table), np.isnan(new_table)):
        raise CommandError("the reports' images carry different ground-truth affordances; they were evaluated "
                           "on different renderings: evaluate both on the same dataset")
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(ids), size=(resamples, len(ids)))
    identity = np.arange(len(ids))[None, :]
    base_point, new_point = _aggregate(base_table, identity)[0], _aggregate(new_table, identity)[0]
    deltas = _aggregate(new_table, draws) - _aggregate(base_table, draws)
    low, high = np.nanpercentile(deltas, [2.5, 97.5], axis=0)
    counts = [int((~np.isnan(base_table[:, j])).sum()) for j in range(len(names))] + [len(ids)]
    return [ScoreDifference(name, counts[j], float(base_point[j]), float(new_point[j]), float(low[j]),
                            float(high[j])) for j, name in enumerate([*names, AVERAGE])]


def to_markdown(rows: Sequence[ScoreDifference], base: Mapping, new: Mapping) -> str:
    lines = [f"# `{new.get('checkpoint')}` against `{base.get('checkpoint')}` on `{base.get('split')}`", "",
             "F_beta^w (%) on the same images; the interval is the paired bootstrap's 95% of the difference "
             "(`python -m perception.compare_reports`).", "",
             "| affordance | images | base | new | difference | 95% interval | verdict |",
             "|---|---:|---:|---:|---:|---|---|"]
    for r in rows:
        name = f"**{r.name}**" if r.name == AVERAGE else r.name
        lines.append(f"| {name} | {r.images} | {100 * r.base:.2f} | {100 * r.new:.2f} | {100 * r.difference:+.2f} "
                     f"| {100 * r.low:+.2f} .. {100 * r.high:+.2f} | {r.verdict.value} |")
    classes = sorted(set(base.get("ap50", {})) | set(new.get("ap50", {})))
    if classes:
        lines += ["", "| object AP50 (%) | base | new |", "|---|---:|---:|"]
        for c in classes:
            b, n = base.get("ap50", {}).get(c), new.get("ap50", {}).get(c)
            lines.append(f"| {c} | {'' if b is None else f'{100 * b:.2f}'} | {'' if n is None else f'{100 * n:.2f}'} |")
    return "\n".join(lines) + "\n"


def _read(path: Path) -> dict:
    try:
        report = json.loads(path.read_text())
        report["per_image"], report["split"]  # noqa: B018 - both keys are required
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise CommandError(f"cannot read the report {path} ({type(e).__name__}: {e}); pass a JSON written by "
                           "`python -m perception.evaluate --out`") from None
    return report


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m perception.compare_reports", description=__doc__.split("\n")[0])
    p.add_argument("base", type=Path, help="the reference checkpoint's report")
    p.add_argument("new", type=Path, help="the candidate checkpoint's report, same split")
    p.add_argument("--resamples", type=int, default=2000)
    p.add_argument("--seed", type=int, default=0, help="of the bootstrap draws")
    p.add_argument("--markdown", type=Path, default=None, help="also write the table here")
    args = p.parse_args(argv)

    def body() -> int:
        if args.resamples < 100:
            raise CommandError(f"--resamples {args.resamples} is too few for a 95% interval; pass 100 or more")
        base, new = _read(args.base), _read(args.new)
        rows = compare(base, new, args.resamples, args.seed)
        text = to_markdown(rows, base, new)
        print(text)
        if args.markdown is not None:
            args.markdown.write_text(text)
        return int(ExitCode.REGRESSED if rows[-1].verdict is Verdict.WORSE else ExitCode.OK)

    return run_command(p.prog, body)

if __name__ == "__main__":
    sys.exit(main())
