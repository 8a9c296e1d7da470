"""F_beta^w by object family: which shapes an evaluation's affordance scores come from.

    python -m perception.family_scores runs/lite/eval_test_novel.json [--markdown FILE] [--out FILE]

Reads a report written by `python -m perception.evaluate --out`, rebuilds each image's scene from its sample id
(the generator's seed; no physics is stepped) with the family set its split was rendered from (the split's
`meta.json`), and for every (class, family) averages the image-level F_beta^w of that class's own affordances
(`objects.<class>.affordances` in the task YAML: a knife's cut and grasp) over the images that show the
family. An image-level score mixes every object carrying the affordance: an image with a cleaver and a paring
knife counts its cut score for both, and the handles' grasp is shared by every tool in it. The table says where
a split's average is lost, not an exact per-object score.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from commandline.exit_codes import ExitCode
from scenes import DEFAULT_TASK_CONFIG
from strict_config import add_config_arguments


@dataclass(frozen=True)
class FamilyScore:
    """Mean image-level F_beta^w (0..1) of one family's own affordances over the images that show it."""

    object_class: str
    family: str
    images: int
    fbeta_w: dict[str, float]  # affordance name -> mean over those images of the images that contain it


def scene_families(seed: int, family_set: str, config=None) -> list[tuple[str, str]]:
    """(class, family) of every object in the scene the dataset generator rendered for `seed`."""
    from sim.config import TaskConfig
    from sim.kitchen import build_scene

    cfg = config or TaskConfig.load()
    scene = build_scene(cfg, np.random.default_rng(seed), family_set=family_set)
    return [(o.kind, o.geometry.family) for o in scene.objects]


def family_scores(per_image: Sequence[Mapping], families_of: Mapping[str, Sequence[tuple[str, str]]],
                  class_affordances: Mapping[str, Sequence[str]]) -> list[FamilyScore]:
    """Per (class, family): the mean of each of the class's affordances over the images that show the family
    and whose ground truth has that affordance. `per_image`: the report's records (`id`, `fbeta_w` by name);
    `families_of`: image id -> its objects' (class, family)."""
    images: dict[tuple[str, str], int] = defaultdict(int)
    scores: dict[tuple[str, str], dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for record in per_image:
        for key in dict.fromkeys(families_of[record["id"]]):  # a family shown twice counts its image once
            images[key] += 1
            for affordance in class_affordances.get(key[0], ()):
                if affordance in record["fbeta_w"]:
                    scores[key][affordance].append(float(record["fbeta_w"][affordance]))
    return [FamilyScore(cls, fam, images[(cls, fam)],
                        {a: float(np.mean(v)) for a, v in sorted(scores[(cls, fam)].items())})
            for cls, fam in sorted(images)]


def to_markdown(rows: Sequence[FamilyScore], title: str) -> str:
    affordances = sorted({a for r in rows for a in r.fbeta_w})
    lines = [f"# F_beta^w by family: {title}", "",
             "Image-level scores of each class's own affordances, averaged over the images showing the family "
             "(`python -m perception.family_scores`; an image's score is shared by every object carrying the "
             "affordance in it).", "",
             "| class | family | images | " + " | ".join(affordances) + " |",
             "|---|---|---:|" + "---:|" * len(affordances)]
    for r in rows:
        cells = [f"{100 * r.fbeta_w[a]:.1f}" if a in r.fbeta_w else "" for a in affordances]
        lines.append(f"| {r.object_class} | {r.family} | {r.images} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m perception.family_scores", description=__doc__.split("\n")[0])
    p.add_argument("report", type=Path, help="JSON written by `python -m perception.evaluate --out`")
    p.add_argument("--markdown", type=Path, default=None)
    p.add_argument("--out", type=Path, default=None, help="the table as JSON")
    add_config_arguments(p, DEFAULT_TASK_CONFIG)  # the scene file the dataset was generated from
    args = p.parse_args(argv)

    def fail(msg: str, code: ExitCode = ExitCode.USAGE) -> int:
        print(f"error: {msg}", file=sys.stderr)
        return int(code)

    from perception.dataset import AffordanceDataset, DatasetError

    try:
        report = json.loads(args.report.read_text())
        meta = AffordanceDataset(Path(report["data"]), report["split"]).meta or {}
        family_set = meta["object_families"]
    except (OSError, ValueError, KeyError, TypeError, DatasetError) as e:
        return fail(f"cannot read the report {args.report} and its split's meta.json ({e}); pass a JSON written "
                    "by `python -m perception.evaluate --out` whose dataset (rendered by perception.generate) is "
                    "still there")
    from tqdm import tqdm

    from sim import SceneConfigError, TaskConfig

    try:
        cfg = TaskConfig.load(args.config, args.overrides)
    except SceneConfigError as e:
        return fail(str(e))
    families_of = {r["id"]: scene_families(int(r["id"]), family_set, cfg)
                   for r in tqdm(report["per_image"], desc="scenes", unit="img", dynamic_ncols=True)}
    class_affordances = {cls: list(dict.fromkeys(block.get("affordances", {}).values()))
                         for cls, block in cfg.objects.items()}
    rows = family_scores(report["per_image"], families_of, class_affordances)
    text = to_markdown(rows, f"`{report.get('checkpoint')}` on `{report['split']}`")
    print(text)
    if args.markdown is not None:
        args.markdown.write_text(text)
    if args.out is not None:
        args.out.write_text(json.dumps([r.__dict__ for r in rows], indent=2) + "\n")
    return int(ExitCode.OK)


if __name__ == "__main__":
    sys.exit(main())
