"""`python -m perception.predict` agrees with `perception.evaluate` on the same images: same detections, same
affordance pixels, same pictures.

    python -m perception.generate --out data/predict_check --train 0 --val 0 --test 20 --seed-base test=5000000
    python benchmarks/predict_agreement.py --data data/predict_check --split test

Seeds 5 000 000-5 000 019 lie outside every range the shipped weights were trained, validated or tested on
(model card). The script

1. runs the command on the split's rgb/ folder in a subprocess, as a user would (`--out` a temporary folder);
2. runs `perception.evaluate.evaluate` (the function behind `python -m perception.evaluate`) on the same split
   with the same weights and precision, keeping every image's `Prediction`;
3. compares per image: the selected detections (class, score within 1e-5, box within 0.01 px; exact equality
   is expected, the tolerances only absorb float printing), each object's affordance pixel counts and the
   image-level map's (exactly), the detection count in evaluate's per-image report, and the overlay PNG
   against `overlay_image` drawn from evaluate's prediction (pixel for pixel).

It also counts the images where the bottle and the ground truth's container were found. Prints a line per
disagreeing image and the figure; writes benchmarks/results/predict_agreement.json; exits 1 if any disagree.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._common import machine, write_json

REPO = Path(__file__).resolve().parents[1]
SCORE_TOL = 1e-5
BOX_TOL_PX = 1e-2
CONTAINERS = ("bowl", "cup", "pan")


class KeepingPredictor:
    """Wraps an `AffordancePredictor` for `evaluate`, keeping each image's `Prediction` (in call order)."""

    def __init__(self, predictor: Any) -> None:
        self.predictor = predictor
        self.model = predictor.model  # evaluate reads the inference fields from here
        self.precision = predictor.precision
        self.predictions: list[Any] = []

    def __call__(self, rgb: np.ndarray, **kwargs: Any) -> Any:
        prediction = self.predictor(rgb, **kwargs)
        self.predictions.append(prediction)
        return prediction


def compare(record: dict[str, Any], prediction: Any, report_row: dict[str, Any], overlay_png: np.ndarray,
            drawn: np.ndarray) -> list[str]:
    """What differs between the command's record and picture and evaluate's prediction (empty: they agree)."""
    from perception.predict import affordance_pixels

    problems = []
    objects, dets = record["objects"], prediction.detections
    if [o["class_name"] for o in objects] != [d.class_name for d in dets]:
        return [f"classes {[o['class_name'] for o in objects]} vs {[d.class_name for d in dets]}"]
    for o, d in zip(objects, dets):
        if abs(o["score"] - d.score) > SCORE_TOL:
            problems.append(f"{d.class_name} score {o['score']} vs {d.score}")
        if np.abs(np.asarray(o["box_xyxy"]) - d.box_xyxy).max() > BOX_TOL_PX:
            problems.append(f"{d.class_name} box {o['box_xyxy']} vs {d.box_xyxy.tolist()}")
        if o["affordance_pixels"] != affordance_pixels(d.affordance_mask):
            problems.append(f"{d.class_name} affordance pixels {o['affordance_pixels']} vs "
                            f"{affordance_pixels(d.affordance_mask)}")
    if record["affordance_map_pixels"] != affordance_pixels(prediction.affordance_map):
        problems.append("image-level affordance map pixels differ")
    if report_row["detections"] != len(objects):
        problems.append(f"evaluate's report counts {report_row['detections']} detections, the JSON {len(objects)}")
    if overlay_png.shape != drawn.shape or not np.array_equal(overlay_png, drawn):
        problems.append("overlay picture differs from the one drawn from evaluate's prediction")
    return problems


def _shown(path: Path) -> str:
    """A path as the results file shows it: relative to the repository when inside it (no machine's folders)."""
    path = path.resolve()
    return str(path.relative_to(REPO)) if path.is_relative_to(REPO) else str(path)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", type=Path, default=Path("data/predict_check"), help="dataset root (IIT-AFF layout)")
    p.add_argument("--split", default="test")
    p.add_argument("--weights", type=Path, default=REPO / "perception/weights/affordancenet_lite.pt")
    p.add_argument("--precision", default="auto", choices=("auto", "fp32", "bf16"))
    args = p.parse_args(argv)

    import cv2

    from perception.affordancenet import AffordancePredictor
    from perception.dataset import AffordanceDataset
    from perception.evaluate import evaluate
    from perception.predict import overlay_image
    from scenes.iit_aff import OBJECT_CLASSES

    dataset = AffordanceDataset(args.data, args.split)
    with tempfile.TemporaryDirectory(prefix="predict_agreement_") as tmp:
        out = Path(tmp)
        command = [sys.executable, "-m", "perception.predict", str(dataset.split_dir / "rgb"), "--out", str(out),
                   "--weights", str(args.weights), "--precision", args.precision, "--no-progress"]
        done = subprocess.run(command, cwd=REPO, capture_output=True, text=True)
        print(done.stdout, end="")
        if done.returncode != 0:
            print(f"perception.predict exited {done.returncode}: {done.stderr.strip()}", file=sys.stderr)
            return 1
        records = {sid: json.loads((out / f"{sid}.json").read_text()) for sid in dataset.ids}
        overlays = {sid: cv2.imread(str(out / f"{sid}_overlay.png"))[..., ::-1] for sid in dataset.ids}

    predictor = AffordancePredictor.from_checkpoint(args.weights, precision=args.precision)
    keeping = KeepingPredictor(predictor)
    report = evaluate(keeping, dataset, progress=False, checkpoint=str(args.weights))
    print(report.summary())

    agree, found_both, rows = 0, 0, []
    max_score_diff = max_box_diff = 0.0
    for i, sid in enumerate(dataset.ids):
        prediction = keeping.predictions[i]
        drawn = overlay_image(dataset[i].image, prediction, predictor.cfg.min_size, predictor.cfg.max_size)
        problems = compare(records[sid], prediction, report.per_image[i], overlays[sid], drawn)
        agree += not problems
        if not problems:  # the same objects in the same order: how close the numbers came
            for o, d in zip(records[sid]["objects"], prediction.detections):
                max_score_diff = max(max_score_diff, abs(o["score"] - d.score))
                max_box_diff = max(max_box_diff, float(np.abs(np.asarray(o["box_xyxy"]) - d.box_xyxy).max()))
        gt = {OBJECT_CLASSES[int(c)] for c in dataset[i].labels}
        wanted = {"bottle"} | (gt & set(CONTAINERS))
        found = {o["class_name"] for o in records[sid]["objects"]}
        found_both += wanted <= found
        rows.append({"id": sid, "agree": not problems, "problems": problems, "ground_truth": sorted(gt),
                     "found": sorted(found), "seconds_predict_cli": records[sid]["seconds"]})
        for problem in problems:
            print(f"{sid}: {problem}")
    n = len(dataset)
    print(f"agreement: {agree}/{n} images have the same detections (class, score, box), affordance pixels and "
          f"overlay picture in perception.predict and perception.evaluate ({predictor.precision}); "
          f"bottle and container found in {found_both}/{n}; largest differences: score {max_score_diff:.1e}, "
          f"box {max_box_diff:.1e} px")
    write_json("predict_agreement.json", {
        "machine": machine(), "data": str(args.data), "split": args.split, "weights": _shown(args.weights),
        "precision": predictor.precision, "images": n, "agree": agree, "bottle_and_container_found": found_both,
        "max_score_difference": max_score_diff, "max_box_difference_px": max_box_diff,
        "evaluate_summary": report.summary(), "per_image": rows,
    })
    return 0 if agree == n else 1


if __name__ == "__main__":
    sys.exit(main())
