"""Score AffordanceNet on a test split: F_beta^w per affordance and box AP at IoU 0.5 per object (paper Table I).

    python -m perception.evaluate --data data/kitchen_aff --split test --checkpoint runs/lite/model.pt \\
        [--limit N] [--out report.json] [--markdown report.md]

The predictor sees only each test image's RGB. For every image the predicted image-level affordance map
(objects merged by affordance priority, as the paper's demo does) is compared with the ground-truth affordance map:
F_beta^w (beta^2 = 1) of ``pred == k`` vs ``gt == k`` for every affordance k present in the ground truth, then
averaged per class over the images that contain it (images without k do not count for k). Box AP50 ranks every
post-NMS detection the network returns (``return_all_detections=True``), not only the score >= 0.9 / top-1
selection that produces the masks: AP needs a ranked list, and the selection would cut its tail.

Function API: ``evaluate(predictor, dataset, limit=None) -> EvaluationReport``, where ``predictor(rgb,
return_all_detections=True)`` returns a ``perception.affordancenet.Prediction`` (or anything with
``detections``, ``affordance_map`` and optional ``ranked``), and ``dataset`` is a sequence of
``perception.dataset.Sample``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from commandline.exit_codes import ExitCode
from perception.metrics import affordance_fbeta_table, box_ap50, format_paper_table
from scenes.iit_aff import AFFORDANCES, OBJECT_CLASSES

AP_SOURCES = ("ranked", "selected")


@dataclass
class EvaluationReport:
    """Scores of one evaluation run; dict keys are IIT-AFF ids (affordances 1..9, objects 1..10)."""

    fbeta: dict[int, float]  # per affordance: mean F_beta^w over the images whose GT contains it
    ap50: dict[int, float]  # per object class with at least one GT box
    mean_fbeta: float | None  # mean of ``fbeta`` over the affordances present (None if none)
    map50: float | None  # mean of ``ap50`` (None if no GT box)
    num_images: int
    seconds_per_image: float  # mean predictor wall time (median in ``seconds_per_image_median``)
    seconds_per_image_median: float
    images_per_affordance: dict[int, int]  # how many images contributed to each ``fbeta`` entry
    gt_boxes_per_class: dict[int, int]
    detections_per_class: dict[int, int]  # detections ranked for AP, per predicted class
    ap_detections: str  # "ranked" (all post-NMS detections) or "selected" (the 0.9 / top-1 selection)
    checkpoint: str | None = None
    inference: dict[str, Any] = field(default_factory=dict)  # the model's inference-only config fields, if known
    data: str | None = None
    split: str | None = None
    per_image: list[dict[str, Any]] = field(default_factory=list)

    def table(self) -> str:
        """Markdown tables shaped like the paper's Table I (F_beta^w per affordance, AP50 per object), in %."""
        return format_paper_table(self.fbeta, self.ap50)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict, classes keyed by name."""
        d = asdict(self)
        d["fbeta_w"] = {AFFORDANCES[k]: v for k, v in sorted(self.fbeta.items())}
        d["ap50"] = {OBJECT_CLASSES[c]: v for c, v in sorted(self.ap50.items())}
        d["mean_fbeta_w"] = d.pop("mean_fbeta")
        d.pop("fbeta")
        d["images_per_affordance"] = {AFFORDANCES[k]: v for k, v in sorted(self.images_per_affordance.items())}
        d["gt_boxes_per_class"] = {OBJECT_CLASSES[c]: v for c, v in sorted(self.gt_boxes_per_class.items())}
        d["detections_per_class"] = {OBJECT_CLASSES[c]: v for c, v in sorted(self.detections_per_class.items())}
        for rec in d["per_image"]:
            rec["fbeta_w"] = {AFFORDANCES[k]: v for k, v in sorted(rec["fbeta_w"].items())}
        return d

    def summary(self) -> str:
        f = "n/a" if self.mean_fbeta is None else f"{100 * self.mean_fbeta:.2f}%"
        m = "n/a" if self.map50 is None else f"{100 * self.map50:.2f}%"
        return (f"{self.num_images} images: mean F_beta^w {f} over {len(self.fbeta)} affordances, "
                f"mAP50 {m} over {len(self.ap50)} object classes ({self.ap_detections} detections), "
                f"{self.seconds_per_image:.3f} s/image")

    def to_markdown(self) -> str:
        head = [
            "# AffordanceNet evaluation",
            "",
            f"- checkpoint: `{self.checkpoint}`" if self.checkpoint else "- checkpoint: (in-memory predictor)",
            f"- data: `{self.data}` split `{self.split}`, {self.num_images} images",
            *([f"- inference: " + ", ".join(f"{k} {v}" for k, v in sorted(self.inference.items()))]
              if self.inference else []),
            f"- box AP from {self.ap_detections} detections; F_beta^w per affordance averaged over the images "
            "whose ground truth contains it",
            f"- {self.seconds_per_image:.3f} s/image mean, {self.seconds_per_image_median:.3f} s median",
            "",
        ]
        return "\n".join(head) + self.table()


def _inference_fields(predictor: Any) -> dict[str, Any]:
    """The predictor's model's inference-only config fields (proposals, thresholds) and its compute precision,
    or {} if it has none."""
    cfg = getattr(getattr(predictor, "model", None), "cfg", None)
    if cfg is None:
        return {}
    from perception.affordancenet.config import INFERENCE_FIELDS  # here: the CLI's error paths stay torch-free

    fields = {f: getattr(cfg, f) for f in sorted(INFERENCE_FIELDS)}
    if getattr(predictor, "precision", None) is not None:
        fields["precision"] = predictor.precision
    return fields


def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if len(values) else None


def evaluate(
    predictor: Any,
    dataset: Sequence[Any],
    limit: int | None = None,
    *,
    ap_detections: str = "ranked",
    progress: bool = True,
    checkpoint: str | None = None,
) -> EvaluationReport:
    """Run ``predictor`` on the RGB of each sample (the first ``limit`` ones) and score it.

    ``ap_detections="ranked"`` ranks every post-NMS detection for box AP (``Prediction.ranked``; a predictor
    that returns none there is scored on its ``detections`` and the report says "selected"); ``"selected"``
    uses only ``Prediction.detections`` (score >= 0.9, else the top-1).
    """
    if ap_detections not in AP_SOURCES:
        raise ValueError(f"ap_detections must be one of {AP_SOURCES}, got {ap_detections!r}")
    if limit is not None and limit < 1:
        raise ValueError(f"limit must be a positive number of images, got {limit}")
    n = len(dataset) if limit is None else min(limit, len(dataset))
    if n == 0:
        raise ValueError("the dataset is empty: nothing to evaluate")
    want_ranked = ap_detections == "ranked"

    per_class_f: dict[int, list[float]] = {}
    dets_for_ap: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    gts_for_ap: list[tuple[np.ndarray, np.ndarray]] = []
    per_image: list[dict[str, Any]] = []
    times: list[float] = []
    all_ranked = want_ranked
    indices: Any = range(n)
    if progress:
        from tqdm import tqdm

        indices = tqdm(indices, total=n, desc="evaluate", unit="img", dynamic_ncols=True)
    for i in indices:
        sample = dataset[i]
        rgb = np.ascontiguousarray(sample.image)
        t0 = time.perf_counter()
        pred = predictor(rgb, return_all_detections=True) if want_ranked else predictor(rgb)
        times.append(time.perf_counter() - t0)

        gt_map = np.asarray(sample.affordance_map)
        pred_map = np.asarray(pred.affordance_map)
        if pred_map.shape != gt_map.shape:
            raise ValueError(f"sample {sample.sample_id!r}: predicted affordance map {pred_map.shape} but ground "
                             f"truth {gt_map.shape}; the predictor must return maps at the input image size")
        scores = affordance_fbeta_table([pred_map], [gt_map])
        for k, v in scores.items():
            per_class_f.setdefault(k, []).append(v)

        ranked = getattr(pred, "ranked", None) if want_ranked else None
        if ranked is not None:
            boxes = np.asarray(ranked.boxes_xyxy, np.float64).reshape(-1, 4)
            det_scores = np.asarray(ranked.scores, np.float64).reshape(-1)
            labels = np.asarray(ranked.labels, np.int64).reshape(-1)
        else:
            all_ranked = False
            dl = list(pred.detections)
            boxes = np.asarray([d.box_xyxy for d in dl], np.float64).reshape(-1, 4)
            det_scores = np.asarray([d.score for d in dl], np.float64)
            labels = np.asarray([d.object_class for d in dl], np.int64)
        dets_for_ap.append((boxes, det_scores, labels))
        gts_for_ap.append((np.asarray(sample.boxes, np.float64).reshape(-1, 4),
                           np.asarray(sample.labels, np.int64).reshape(-1)))
        per_image.append({
            "id": sample.sample_id,
            "seconds": round(times[-1], 4),
            "detections": len(pred.detections),
            "ranked_detections": len(labels),
            "fbeta_w": {int(k): float(v) for k, v in scores.items()},
        })

    fbeta = {k: float(np.mean(v)) for k, v in sorted(per_class_f.items())}
    ap50 = {int(c): float(v) for c, v in sorted(box_ap50(dets_for_ap, gts_for_ap).items())}
    gt_counts: dict[int, int] = {}
    for _, g_labels in gts_for_ap:
        for c in g_labels.tolist():
            gt_counts[int(c)] = gt_counts.get(int(c), 0) + 1
    det_counts: dict[int, int] = {}
    for _, _, d_labels in dets_for_ap:
        for c in d_labels.tolist():
            det_counts[int(c)] = det_counts.get(int(c), 0) + 1
    root = getattr(dataset, "root", None)
    return EvaluationReport(
        fbeta=fbeta,
        ap50=ap50,
        mean_fbeta=_mean(list(fbeta.values())),
        map50=_mean(list(ap50.values())),
        num_images=n,
        seconds_per_image=float(np.mean(times)),
        seconds_per_image_median=float(statistics.median(times)),
        images_per_affordance={k: len(v) for k, v in sorted(per_class_f.items())},
        gt_boxes_per_class=dict(sorted(gt_counts.items())),
        detections_per_class=dict(sorted(det_counts.items())),
        ap_detections="ranked" if all_ranked else "selected",
        checkpoint=checkpoint,
        inference=_inference_fields(predictor),
        data=None if root is None else str(root),
        split=getattr(dataset, "split", None),
        per_image=per_image,
    )


# ---------------------------------------------------------------------------------------------- CLI
def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m perception.evaluate", description=__doc__.split("\n")[0])
    p.add_argument("--data", type=Path, required=True, help="dataset root (IIT-AFF layout)")
    p.add_argument("--split", default="test")
    p.add_argument("--checkpoint", type=Path, required=True, help="model.pt written by perception.train")
    p.add_argument("--limit", type=int, default=None, help="evaluate only the first N images (sorted ids)")
    p.add_argument("--out", type=Path, default=None, help="write the report as JSON here")
    p.add_argument("--markdown", type=Path, default=None, help="write the table as markdown here")
    p.add_argument("--ap-detections", choices=AP_SOURCES, default="ranked",
                   help="rank every post-NMS detection for AP (default) or only the 0.9 / top-1 selection")
    p.add_argument("--test-proposals", type=int, default=None,
                   help="RPN proposals scored per image (default: the checkpoint's rpn_post_nms_test)")
    p.add_argument("--paste", choices=("nearest", "background"), default=None,
                   help="ambiguous pixels when pasting masks back: the likeliest label, or background as the "
                        "original demo (default: the checkpoint's paste_uncertain)")
    p.add_argument("--precision", default="auto",
                   help="auto (bf16 convolutions where the CPU has bfloat16 in hardware, else fp32), fp32 or bf16; "
                        "perception/affordancenet/precision.py says what runs in which")
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=0, help="torch threads (0 = torch default)")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    if args.limit is not None and args.limit < 1:
        p.error(f"--limit must be a positive number of images, got {args.limit}")
    if args.test_proposals is not None and args.test_proposals < 1:
        p.error(f"--test-proposals must be a positive number of proposals, got {args.test_proposals}")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point; returns a ``commandline.ExitCode`` (one message on stderr for each problem)."""
    args = parse_args(argv)
    from perception.dataset import AffordanceDataset, DatasetError

    def fail(msg: str, code: ExitCode = ExitCode.USAGE) -> int:
        print(f"error: {msg}", file=sys.stderr)
        return int(code)

    try:
        dataset = AffordanceDataset(args.data, args.split)
    except DatasetError as e:
        return fail(str(e))
    if not args.checkpoint.is_file():  # before importing torch: the common mistake gets a fast answer
        return fail(f"checkpoint {args.checkpoint} not found; pass the model.pt written by "
                    "`python -m perception.train ... --out runs/NAME` (runs/NAME/model.pt)", ExitCode.CHECKPOINT)

    import torch

    from perception.affordancenet import AffordancePredictor, CheckpointError
    from perception.affordancenet.checkpoint import proposals_override

    if args.threads > 0:
        torch.set_num_threads(args.threads)
    try:
        predictor = AffordancePredictor.from_checkpoint(args.checkpoint, device=args.device,
                                                        inference_overrides={
                                                            **proposals_override(args.test_proposals),
                                                            **({} if args.paste is None
                                                               else {"paste_uncertain": args.paste})},
                                                        precision=args.precision)
    except CheckpointError as e:
        return fail(str(e), ExitCode.CHECKPOINT)
    except ValueError as e:  # an unknown --precision, or bf16 where it is not implemented
        return fail(str(e))
    try:
        report = evaluate(predictor, dataset, args.limit, ap_detections=args.ap_detections,
                          progress=not args.no_progress, checkpoint=str(args.checkpoint))
    except CheckpointError as e:
        return fail(str(e), ExitCode.CHECKPOINT)
    except DatasetError as e:
        return fail(str(e))
    print(report.table())
    print(report.summary())
    try:
        if args.out is not None:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(report.to_dict(), indent=2) + "\n")
            print(f"wrote {args.out}")
        if args.markdown is not None:
            args.markdown.parent.mkdir(parents=True, exist_ok=True)
            args.markdown.write_text(report.to_markdown())
            print(f"wrote {args.markdown}")
    except OSError as e:
        return fail(f"cannot write the report ({e}); choose a writable --out/--markdown path", ExitCode.ENVIRONMENT)
    return int(ExitCode.OK)


if __name__ == "__main__":
    sys.exit(main())
