"""Write a labelled overview picture of a seeded scene: RGB | depth | ground-truth affordance overlay with boxes.

    python -m perception.overview --seed 0 --out docs/overview.png
    python -m perception.overview --families --out docs/families.png   # a grid of train and novel families
    python -m perception.overview --objects assets_novel --seeds 0 1 2 --scale 0.5 --out docs/assets_novel.png
    python -m perception.overview --set camera.fovy_deg=60 --out /tmp/wide.png   # a scene key overridden

Like the data generator, this tool renders with the simulator; the drawing itself is `perception.affordance_map`'s.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from commandline.exit_codes import ExitCode
from perception.affordance_map import affordance_overlay, draw_boxes
from scenes import DEFAULT_TASK_CONFIG
from sim import SceneConfigError, TaskConfig
from sim.env import Frame, KitchenSim
from sim.families import FamilySet
from strict_config import add_config_arguments

def colorize_depth(depth: np.ndarray, near: float | None = None, far: float | None = None) -> np.ndarray:
    """Depth (m) as an RGB uint8 image (turbo colormap, near = red)."""
    near = float(np.percentile(depth, 1)) if near is None else near
    far = float(np.percentile(depth, 99)) if far is None else far
    scaled = np.clip((far - depth) / max(far - near, 1e-6), 0, 1)
    return cv2.applyColorMap((scaled * 255).astype(np.uint8), cv2.COLORMAP_TURBO)[..., ::-1]


def overview_image(frame: Frame) -> np.ndarray:
    """RGB | depth | ground-truth affordance overlay with boxes, side by side (RGB uint8)."""
    labels = frame.labels
    overlay = draw_boxes(affordance_overlay(frame.rgb, labels.affordance_map), labels.boxes, labels.box_classes)
    return np.hstack([frame.rgb, colorize_depth(frame.depth), overlay])


FAMILY_SEEDS = (1, 5, 6, 11, 14)  # two cups, a pan, two bowls, and every bottle family between them


def families_image(sets: list[str], seeds: list[int], scale: float = 0.5,
                   config: TaskConfig | None = None) -> np.ndarray:
    """A grid of scene-camera RGB images, one row per family set and one column per seed, each tile titled
    with its set and the bottle's and the container's families (RGB uint8); `config`: the scene (default the
    shipped one)."""
    rows = []
    for family_set in sets:
        sim = KitchenSim(config, family_set=family_set)
        tiles = []
        for seed in seeds:
            sim.reset(seed)
            rgb = np.ascontiguousarray(sim.render(depth=False, labels=False).rgb)
            rgb = cv2.resize(rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
            target = sim.object(sim.scene.target)
            title = f"{family_set}: bottle {sim.object('bottle').family}, {target.kind} {target.family}"
            cv2.rectangle(rgb, (0, 0), (rgb.shape[1], 22), (0, 0, 0), -1)
            cv2.putText(rgb, title, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
            tiles.append(rgb)
        rows.append(np.hstack(tiles))
    return np.vstack(rows)


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    parser.add_argument("--target", default=None, help="target container (bowl, cup, pan); default: from the seed")
    parser.add_argument("--camera", default=None, help="camera name (default: the scene camera)")
    parser.add_argument("--objects", choices=[s.value for s in FamilySet], default="train",
                        help="object family set (default train)")
    parser.add_argument("--families", action="store_true",
                        help=f"instead: a grid of the train and novel families on seeds {list(FAMILY_SEEDS)}")
    parser.add_argument("--seeds", type=int, nargs="+", default=None,
                        help="with --objects: one overview row per seed (RGB | depth | ground truth)")
    parser.add_argument("--scale", type=float, default=1.0, help="resize the picture by this factor (default 1)")
    parser.add_argument("--out", type=Path, default=Path("docs/overview.png"), help="output PNG path")
    add_config_arguments(parser, DEFAULT_TASK_CONFIG)
    args = parser.parse_args(argv)
    try:  # the scene (and the target asked of it) is checked before anything renders
        config = TaskConfig.load(args.config, args.overrides)
        if args.target is not None:
            config.check_target(args.target)
    except SceneConfigError as err:
        print(f"perception.overview: error: {err}", file=sys.stderr)
        sys.exit(ExitCode.USAGE)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.families:
        cv2.imwrite(str(args.out), families_image(["train", "novel"], list(FAMILY_SEEDS), config=config)[..., ::-1])
        print(f"wrote {args.out}")
        return args.out
    sim = KitchenSim(config, target=args.target, family_set=args.objects)
    rows = []
    for seed in args.seeds or [args.seed]:
        sim.reset(seed)
        rows.append(overview_image(sim.render(args.camera)))
    image = np.vstack(rows)
    if args.scale != 1.0:
        image = cv2.resize(image, None, fx=args.scale, fy=args.scale, interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(args.out), image[..., ::-1])
    print(f"wrote {args.out} (seed {args.seed}, target {sim.scene.target})")
    return args.out


if __name__ == "__main__":
    main()
