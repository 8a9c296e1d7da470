"""Write a labelled overview picture of a seeded scene: RGB | depth | ground-truth affordance overlay with boxes.

    python -m perception.overview --seed 0 --out docs/overview.png

Like the data generator, this tool renders with the simulator; the drawing itself is `perception.affordance_map`'s.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from perception.affordance_map import affordance_overlay, draw_boxes
from sim.env import Frame, KitchenSim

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


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    parser.add_argument("--target", default=None, help="target container (bowl, cup, pan); default: from the seed")
    parser.add_argument("--camera", default=None, help="camera name (default: the scene camera)")
    parser.add_argument("--out", type=Path, default=Path("docs/overview.png"), help="output PNG path")
    args = parser.parse_args(argv)
    sim = KitchenSim(target=args.target)
    sim.reset(args.seed)
    image = overview_image(sim.render(args.camera))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), image[..., ::-1])
    print(f"wrote {args.out} (seed {args.seed}, target {sim.scene.target})")
    return args.out


if __name__ == "__main__":
    main()
