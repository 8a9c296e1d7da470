"""Run AffordanceNet on image files: an overlay picture and a JSON record per image, one summary line each.

    python -m perception.predict PATH... [--weights FILE] [--out DIR] [--precision auto|fp32|bf16]
                                 [--score-threshold 0.9] [--no-progress]

PATH is a PNG or JPEG file or a folder of them (not searched recursively). For every image ``IMG.png`` the command
writes ``DIR/IMG_overlay.png`` (boxes, class names and scores, the affordance map blended over the objects in the
paper's colours, a legend) and ``DIR/IMG.json`` (an :class:`ImageRecord`: objects with class, score, box and the
pixels of each affordance; input size, the network's input size, weights file and its SHA-256, precision,
seconds, and notes on any conversion or resizing). Greyscale, grey+alpha, RGBA and 16-bit images are converted to
8-bit RGB with a note. Images of any size are resized inside the network exactly as its transform does (shorter
side to 480, longer side at most 640 for ``lite``), so boxes and masks are in the input image's pixels; the
record states the resize. The shipped weights were trained on synthetic kitchen scenes only (model card).

Exit codes (``commandline.ExitCode``): 0 every image processed; 1 some images could not be read (each named on stderr,
the others written); 2 usage (bad arguments, no such path, a folder without images); 3 environment (the output
folder is not writable, or a write failed); 4 checkpoint (weights file missing, corrupt or not AffordanceNet's).

Python API: :func:`load_image` (file -> :class:`LoadedImage`, RGB + notes), ``AffordancePredictor`` (RGB ->
``Prediction``, the dataclasses the episode uses), :func:`image_record` (-> :class:`ImageRecord`, the JSON),
:func:`overlay_image` (-> the overlay picture).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TextIO

import cv2
import numpy as np

from commandline.exit_codes import CommandError, ExitCode, UsageError
from commandline.files import check_writable_folder, file_sha256, write_atomically
from perception.affordance_map import overlay_image
from perception.image_files import ImageError, LoadedImage, check_network_size, find_images, load_image
from perception.image_size import network_input_size
from perception.prediction_record import ImageRecord, ObjectRecord, affordance_pixels, image_record
from perception.shipped import DEFAULT_WEIGHTS

__all__ = [  # the Python API (module docstring); the pieces live in image_files, prediction_record, affordance_map
    "DEFAULT_WEIGHTS", "ExitCode", "ImageError", "ImageRecord", "LoadedImage", "ObjectRecord", "affordance_pixels",
    "check_network_size", "find_images", "image_record", "load_image", "main", "network_input_size",
    "output_paths", "overlay_image",
]

DEFAULT_OUT = Path("predictions")


# ---------------------------------------------------------------------------------------------- the command
@dataclass(frozen=True)
class OutputPaths:
    """Where one image's results go."""

    json: Path
    overlay: Path


def output_paths(images: Sequence[Path], out: Path) -> list[OutputPaths]:
    """``out/STEM.json`` and ``out/STEM_overlay.png`` per image; a repeated stem (``a/x.png`` and ``b/x.jpg``)
    gets ``-2``, ``-3``, ... so that no image overwrites another's results."""
    used: set[str] = set()
    paths = []
    for image in images:
        stem, n = image.stem, 1
        while stem.lower() in used:
            n += 1
            stem = f"{image.stem}-{n}"
        used.add(stem.lower())
        paths.append(OutputPaths(json=out / f"{stem}.json", overlay=out / f"{stem}_overlay.png"))
    return paths


def write_results(record: ImageRecord, picture: np.ndarray, paths: OutputPaths) -> ImageRecord:
    """Write the overlay PNG and the JSON (the record names the overlay), each whole or not at all; ``OSError``
    naming the file if the disk refuses."""
    # compression 6: a quarter smaller than OpenCV's default for ~20 ms more per picture
    encoded, png = cv2.imencode(".png", cv2.cvtColor(picture, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 6])
    if not encoded:
        raise OSError(f"cannot encode the overlay for {paths.overlay}")
    record = replace(record, overlay=paths.overlay.name)
    for path, data in ((paths.overlay, png.tobytes()), (paths.json, json.dumps(record.to_dict(), indent=2) + "\n")):
        try:
            write_atomically(path, data)
        except OSError as e:
            raise OSError(f"cannot write {path} ({e.strerror or e}); check that the output folder is writable and "
                          "has space") from e
    return record


def summary_line(record: ImageRecord, paths: OutputPaths) -> str:
    """One line per image: file, size, detections with scores, the time, what was written."""
    found = ", ".join(f"{o.class_name} {o.score:.2f}" for o in record.objects) or "nothing detected"
    notes = f" [{len(record.notes)} note{'s' * (len(record.notes) > 1)} in the JSON]" if record.notes else ""
    return (f"{Path(record.image).name} {record.width}x{record.height}: {found}; {record.seconds:.3f} s/image "
            f"({record.precision}){notes} -> {paths.overlay}, {paths.json.name}")


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m perception.predict",
                                description="Run AffordanceNet on images: an overlay picture and a JSON file per "
                                            "image. The shipped weights were trained on synthetic kitchen scenes "
                                            "only; do not expect them to work on photos.",
                                epilog="exit codes: 0 all processed, 1 some images failed (others written), "
                                       "2 usage, 3 environment (output folder not writable, a write failed), "
                                       "4 checkpoint (missing or corrupt weights)")
    p.add_argument("paths", nargs="+", type=Path, metavar="PATH", help="PNG/JPEG image or folder of images")
    p.add_argument("--weights", type=Path, default=DEFAULT_WEIGHTS,
                   help="checkpoint (default: the shipped lite weights, perception/weights/affordancenet_lite.pt)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default: ./{DEFAULT_OUT})")
    p.add_argument("--precision", choices=("auto", "fp32", "bf16"), default="auto",
                   help="auto: bf16 convolutions where the CPU has bfloat16 in hardware, else fp32")
    p.add_argument("--score-threshold", type=float, default=None, metavar="S",
                   help="keep detections scoring at least S, else the best one (default: the checkpoint's, 0.9 "
                        "as in the paper)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar for folders")
    args = p.parse_args(argv)
    if args.score_threshold is not None and not 0.0 <= args.score_threshold <= 1.0:
        p.error(f"--score-threshold must lie in 0..1 (a class probability), got {args.score_threshold}")
    return args


def main(argv: Sequence[str] | None = None, stdout: TextIO | None = None, stderr: TextIO | None = None) -> int:
    """CLI entry point; returns a ``commandline.ExitCode`` (argparse exits with 2 itself on bad arguments)."""
    stdout, stderr = stdout or sys.stdout, stderr or sys.stderr
    args = parse_args(argv)

    def fail(code: ExitCode, message: str) -> int:
        print(f"error: {message}", file=stderr)
        return int(code)

    try:
        images = find_images(args.paths)
    except UsageError as e:
        return fail(ExitCode.USAGE, str(e))
    if not args.weights.is_file():  # before importing torch: the common mistake gets a fast answer
        return fail(ExitCode.CHECKPOINT, f"weights file {args.weights} not found; pass --weights FILE (a "
                    f"model.pt written by perception.train), or leave it out for the shipped {DEFAULT_WEIGHTS.name}")
    try:
        check_writable_folder(args.out, "--out")
    except CommandError as e:
        return fail(e.exit_code, str(e))

    from perception.affordancenet import AffordancePredictor, CheckpointError

    overrides = {} if args.score_threshold is None else {"keep_score": args.score_threshold}
    try:
        predictor = AffordancePredictor.from_checkpoint(args.weights, inference_overrides=overrides,
                                                        precision=args.precision)
    except CheckpointError as e:
        return fail(ExitCode.CHECKPOINT, str(e))
    weights_sha256 = file_sha256(args.weights)

    from tqdm import tqdm

    show_bar = not args.no_progress and (len(images) > 1 or any(p.is_dir() for p in args.paths))
    bar = tqdm(images, desc="predict", unit="img", disable=not show_bar, file=stderr, dynamic_ncols=True)
    failures: list[str] = []
    times: list[float] = []
    for image_path, paths in zip(bar, output_paths(images, args.out)):
        try:
            image = load_image(image_path)
            check_network_size(image, predictor.cfg.min_size, predictor.cfg.max_size)
        except ImageError as e:
            failures.append(str(image_path))
            tqdm.write(f"error: {e}", file=stderr)
            continue
        start = time.perf_counter()
        try:
            prediction = predictor(image.rgb)
        except (RuntimeError, ValueError) as e:  # one image the network cannot take must not end the batch
            failures.append(str(image_path))
            tqdm.write(f"error: {image_path}: the network failed on it ({type(e).__name__}: "
                       f"{str(e).splitlines()[0][:200]}); report it with the image attached", file=stderr)
            continue
        seconds = time.perf_counter() - start
        times.append(seconds)
        record = image_record(image, prediction, predictor, seconds, args.weights, weights_sha256)
        picture = overlay_image(image.rgb, prediction, predictor.cfg.min_size, predictor.cfg.max_size)
        try:
            record = write_results(record, picture, paths)
        except OSError as e:
            bar.close()
            return fail(ExitCode.ENVIRONMENT, str(e))
        tqdm.write(summary_line(record, paths), file=stdout)
    bar.close()
    if len(images) > 1 and times:
        print(f"{len(times)} of {len(images)} images in {sum(times):.1f} s of prediction, "
              f"{statistics.median(times):.3f} s/image median ({predictor.precision}); results in {args.out}",
              file=stdout)
    if failures:
        return fail(ExitCode.INPUTS_FAILED, f"{len(failures)} of {len(images)} images could not be used "
                    f"(messages above): {', '.join(failures)}")
    return int(ExitCode.OK)


if __name__ == "__main__":
    sys.exit(main())
