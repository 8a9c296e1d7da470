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
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import cv2
import numpy as np

from commandline.exit_codes import CommandError, ExitCode, UsageError
from commandline.files import check_writable_folder, file_sha256, write_atomically
from perception.affordance_map import affordance_overlay, draw_boxes
from perception.dataset import IMAGE_EXTENSIONS
from perception.image_size import ImageSizeError, check_image_size, network_input_size
from perception.shipped import DEFAULT_WEIGHTS
from scenes.iit_aff import AFFORDANCE_COLORS, AFFORDANCES

if TYPE_CHECKING:  # torch stays unimported until the arguments, paths and weights file have been checked
    from perception.affordancenet.predict import AffordancePredictor, Prediction

DEFAULT_OUT = Path("predictions")
TRAINING_SIZE_WH = (640, 480)  # every training image is a 640x480 scene-camera render (model card)
FAR_RESIZE_FACTOR = 2.0  # the network resizes by more than this (either way): objects lie far from trained scales
MAX_IMAGE_PIXELS = 50_000_000  # per-object masks are pasted at full resolution: H*W bytes per detection
RECORD_FORMAT = "affordancenet-prediction-v1"
IMAGE_SIGNATURES = {"PNG": b"\x89PNG\r\n\x1a\n", "JPEG": b"\xff\xd8\xff"}  # first bytes of each format


class ImageError(ValueError):
    """One image cannot be used (exit 1 for the run, the other images go on); the message names file and fix."""


# ---------------------------------------------------------------------------------------------- reading images
@dataclass(frozen=True)
class LoadedImage:
    """An image file decoded to what the network takes: ``rgb`` (H, W, 3) uint8, and what reading changed."""

    path: Path
    rgb: np.ndarray
    source_format: str  # as stored: "RGB", "greyscale", "greyscale+alpha", "RGBA", with "16-bit " when so
    notes: tuple[str, ...]  # one sentence per conversion made while reading


def find_images(paths: Sequence[Path]) -> list[Path]:
    """The image files named by ``paths`` (files as given, folders' PNG/JPEG files in name order).

    A folder's files are those ending in .png/.jpg/.jpeg (any case), dangling links included so that they are
    reported as unreadable rather than silently skipped. Raises :class:`UsageError` for a path that does not
    exist or a folder without images.
    """
    images: list[Path] = []
    for path in paths:
        if path.is_dir():
            found = sorted(p for p in path.iterdir()
                           if p.suffix.lower() in IMAGE_EXTENSIONS and (p.is_file() or p.is_symlink()))
            if not found:
                raise UsageError(f"folder {path} holds no {'/'.join(IMAGE_EXTENSIONS)} images; pass a folder of "
                                 "PNG or JPEG files, or the image files themselves")
            images.extend(found)
        elif path.exists() or path.is_symlink():
            images.append(path)
        else:
            raise UsageError(f"{path} does not exist; pass an image file or a folder of images")
    return images


def load_image(path: str | Path) -> LoadedImage:
    """Read a PNG or JPEG file as 8-bit RGB; greyscale, alpha and 16-bit images are converted, each with a note.

    Raises :class:`ImageError` (naming the file and the fix) for a file that cannot be read, that is not a
    decodable image, or that is larger than ``MAX_IMAGE_PIXELS``.
    """
    path = Path(path)
    if path.is_symlink() and not path.exists():
        raise ImageError(f"{path}: a link to {path.readlink()}, which does not exist; fix or remove the link")
    try:
        data = path.read_bytes()
    except OSError as e:
        raise ImageError(f"{path}: cannot be read ({e.strerror or type(e).__name__}); check that the file exists "
                         "and is readable") from e
    if not data:
        raise ImageError(f"{path}: the file is empty (0 bytes); replace it with the image it should hold")
    kind = next((name for name, magic in IMAGE_SIGNATURES.items() if data.startswith(magic)), None)
    decoded = _decode_quietly(data, exif_orientation=kind == "JPEG")
    if decoded is None:
        if kind is not None:
            raise ImageError(f"{path}: a {kind} file that cannot be decoded (truncated or corrupt, {len(data)} "
                             "bytes); re-export or re-download it")
        raise ImageError(f"{path}: not an image (its bytes are neither PNG nor JPEG); pass PNG or JPEG files")
    notes: list[str] = []
    height, width = decoded.shape[:2]
    if height * width > MAX_IMAGE_PIXELS:
        raise ImageError(f"{path}: {width}x{height} is {height * width / 1e6:.0f} megapixels, above the "
                         f"{MAX_IMAGE_PIXELS / 1e6:.0f} MP this tool pastes masks at; downscale it first "
                         "(the network computes on a downscaled copy anyway)")
    bits = ""
    if decoded.dtype == np.uint16:
        bits = "16-bit "
        decoded = (decoded.astype(np.uint32) * 255 // 65535).astype(np.uint8)
        notes.append("16-bit image scaled to 8 bits per channel")
    elif decoded.dtype != np.uint8:
        raise ImageError(f"{path}: pixel type {decoded.dtype} is not supported; save it as an 8-bit PNG or JPEG")
    channels = 1 if decoded.ndim == 2 else decoded.shape[2]
    if channels == 1:
        rgb = cv2.cvtColor(decoded.reshape(height, width), cv2.COLOR_GRAY2RGB)
        source = "greyscale"
        notes.append("greyscale image converted to RGB (grey copied to R, G and B); the network was trained on "
                     "colour images")
    elif channels == 2:  # grey + alpha, as some PNG writers store it
        rgb = cv2.cvtColor(decoded[..., 0], cv2.COLOR_GRAY2RGB)
        source = "greyscale+alpha"
        notes.append("greyscale+alpha image converted to RGB; the alpha channel was dropped")
    elif channels == 3:
        rgb = cv2.cvtColor(decoded, cv2.COLOR_BGR2RGB)
        source = "RGB"
    elif channels == 4:
        rgb = cv2.cvtColor(decoded, cv2.COLOR_BGRA2RGB)
        source = "RGBA"
        notes.append("RGBA image converted to RGB; the alpha channel was dropped (transparent pixels keep the "
                     "colour stored under them)")
    else:
        raise ImageError(f"{path}: {channels} colour channels; save it as an RGB PNG or JPEG")
    return LoadedImage(path=path, rgb=np.ascontiguousarray(rgb), source_format=bits + source, notes=tuple(notes))


def _decode_quietly(data: bytes, exif_orientation: bool) -> np.ndarray | None:
    """``cv2.imdecode`` keeping what the file holds (1, 2 or 4 channels, 16 bits: each conversion is then stated),
    without OpenCV's own warning lines on a broken file (the caller says it in one line).

    ``exif_orientation``: turn the image upright as its EXIF tag says, as image viewers do (JPEG from cameras).
    ``IMREAD_UNCHANGED`` would ignore the tag; any-colour any-depth keeps grey and 16 bits and applies it, but
    drops alpha, which JPEG does not have.
    """
    flags = cv2.IMREAD_ANYCOLOR | cv2.IMREAD_ANYDEPTH if exif_orientation else cv2.IMREAD_UNCHANGED
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        return cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    finally:
        cv2.utils.logging.setLogLevel(level)


def check_network_size(image: LoadedImage, min_size: int, max_size: int) -> None:
    """:class:`ImageError` (naming the file) for an image the network cannot take: empty, or so elongated that
    its resize leaves the shorter side under one feature cell (``perception.image_size``)."""
    try:
        check_image_size(*image.rgb.shape[:2], min_size, max_size)
    except ImageSizeError as err:
        raise ImageError(f"{image.path}: {err}") from None


def resize_note(height: int, width: int, min_size: int, max_size: int) -> str | None:
    """The sentence that states the network's resize, or None when it computes on the image as given."""
    net_h, net_w, scale = network_input_size(height, width, min_size, max_size)
    if (net_h, net_w) == (height, width):
        return None
    note = (f"resized {width}x{height} -> {net_w}x{net_h} (x{scale:.3g}) inside the network, as its transform "
            f"does (shorter side {min_size}, longer side at most {max_size}); boxes and masks are in the input "
            "image's pixels")
    if not 1 / FAR_RESIZE_FACTOR <= scale <= FAR_RESIZE_FACTOR:
        note += (f"; the training images were {TRAINING_SIZE_WH[0]}x{TRAINING_SIZE_WH[1]}, so objects at this "
                 "scale were never seen in training: expect missed and false detections")
    return note


# ---------------------------------------------------------------------------------------------- the JSON record
@dataclass(frozen=True)
class ObjectRecord:
    """One detected object as written to JSON; box in input-image pixels, affordance areas in pixels."""

    class_name: str
    class_id: int  # IIT-AFF object id 1..10
    score: float  # classifier probability of ``class_name``, 0..1
    box_xyxy: tuple[float, float, float, float]  # x1, y1, x2, y2 pixels
    affordance_pixels: dict[str, int]  # affordance name -> pixels of this object's mask, present ones only


@dataclass(frozen=True)
class ImageRecord:
    """What ``perception.predict`` writes per image (``IMG.json``); ``from_dict(to_dict())`` is the identity."""

    image: str  # the path as given
    width: int  # input image, pixels
    height: int
    source_format: str  # see LoadedImage
    network_width: int  # the image the network computed on, pixels
    network_height: int
    network_scale: float  # network size / input size
    weights: str
    weights_sha256: str
    precision: str  # "bf16" or "fp32", as resolved
    score_threshold: float  # detections at or above it are kept, else the best one (the paper's rule)
    seconds: float  # wall time of the predictor call (network and full-resolution masks), s
    objects: tuple[ObjectRecord, ...]  # score-descending
    affordance_map_pixels: dict[str, int]  # image-level map (objects merged by affordance priority)
    notes: tuple[str, ...]  # conversions while reading, the network's resize
    overlay: str | None = None  # file name of the overlay picture beside the JSON
    format: str = RECORD_FORMAT

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (tuples become lists, as ``json.load`` gives them back)."""
        return _tuples_to_lists(asdict(self))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ImageRecord":
        """Inverse of :meth:`to_dict`, e.g. of ``json.load`` of a written file."""
        if d.get("format") != RECORD_FORMAT:
            raise ValueError(f"not a {RECORD_FORMAT} record (format {d.get('format')!r})")
        objects = tuple(ObjectRecord(**{**o, "box_xyxy": tuple(o["box_xyxy"])}) for o in d["objects"])
        return cls(**{**d, "objects": objects, "notes": tuple(d["notes"])})


def _tuples_to_lists(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _tuples_to_lists(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_tuples_to_lists(v) for v in value]
    return value


def affordance_pixels(label_map: np.ndarray) -> dict[str, int]:
    """Affordance name -> pixel count of each affordance present in an (H, W) id map (background left out)."""
    ids, counts = np.unique(label_map, return_counts=True)
    return {AFFORDANCES[int(a)]: int(n) for a, n in zip(ids, counts) if a > 0}


def image_record(image: LoadedImage, prediction: "Prediction", predictor: "AffordancePredictor", seconds: float,
                 weights: Path, weights_sha256: str) -> ImageRecord:
    """The JSON record of one prediction (``seconds``: the predictor call's wall time)."""
    height, width = image.rgb.shape[:2]
    cfg = predictor.cfg
    net_h, net_w, scale = network_input_size(height, width, cfg.min_size, cfg.max_size)
    resized = resize_note(height, width, cfg.min_size, cfg.max_size)
    objects = tuple(
        ObjectRecord(class_name=d.class_name, class_id=d.object_class, score=d.score,
                     box_xyxy=tuple(float(v) for v in d.box_xyxy),
                     affordance_pixels=affordance_pixels(d.affordance_mask))
        for d in prediction.detections
    )
    return ImageRecord(
        image=str(image.path), width=width, height=height, source_format=image.source_format,
        network_width=net_w, network_height=net_h, network_scale=scale,
        weights=str(weights), weights_sha256=weights_sha256, precision=predictor.precision,
        score_threshold=float(cfg.keep_score), seconds=seconds, objects=objects,
        affordance_map_pixels=affordance_pixels(prediction.affordance_map),
        notes=image.notes + ((resized,) if resized else ()),
    )


# ---------------------------------------------------------------------------------------------- the overlay
LEGEND_ROW_PX = 22  # height of one legend row under the picture
LEGEND_FONT_SCALE = 0.45


def overlay_image(rgb: np.ndarray, prediction: "Prediction", min_size: int = TRAINING_SIZE_WH[1],
                  max_size: int = TRAINING_SIZE_WH[0]) -> np.ndarray:
    """The picture of a prediction: affordance map blended over the image in the paper's colours, boxes with
    class names and scores, and a legend of the affordances present below it (RGB uint8).

    Drawn at the network's input size (``network_input_size`` with ``min_size``/``max_size``: the model's own
    resize), so text stays legible on large and small inputs alike; a 640x480 image is drawn as it is.
    """
    height, width = rgb.shape[:2]
    net_h, net_w, scale = network_input_size(height, width, min_size, max_size)
    if (net_h, net_w) != (height, width):
        rgb = cv2.resize(rgb, (net_w, net_h), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
        label_map = cv2.resize(prediction.affordance_map, (net_w, net_h), interpolation=cv2.INTER_NEAREST)
    else:
        label_map = prediction.affordance_map
    dets = prediction.detections
    boxes = np.asarray([d.box_xyxy for d in dets], np.float64).reshape(-1, 4) * scale
    picture = draw_boxes(affordance_overlay(rgb, label_map), boxes, np.asarray([d.object_class for d in dets]),
                         np.asarray([d.score for d in dets]))
    present = [int(a) for a in np.unique(label_map) if a > 0]
    return np.vstack([picture, _legend(present, net_w)])


def _legend(affordance_ids: Iterable[int], width: int) -> np.ndarray:
    """Rows of colour swatches and affordance names, wrapped to ``width`` pixels (RGB uint8)."""
    entries = [(AFFORDANCES[a], AFFORDANCE_COLORS[a]) for a in affordance_ids] or [("no affordance found", None)]
    font, swatch, gap = cv2.FONT_HERSHEY_SIMPLEX, 12, 14
    rows: list[list[tuple[int, str, Any]]] = [[]]
    x = gap // 2
    for name, colour in entries:
        item = swatch + 4 + cv2.getTextSize(name, font, LEGEND_FONT_SCALE, 1)[0][0]
        if rows[-1] and x + item > width:
            rows.append([])
            x = gap // 2
        rows[-1].append((x, name, colour))
        x += item + gap
    strip = np.full((LEGEND_ROW_PX * len(rows), width, 3), 40, np.uint8)
    for r, row in enumerate(rows):
        mid = r * LEGEND_ROW_PX + LEGEND_ROW_PX // 2
        for x, name, colour in row:
            if colour is not None:
                cv2.rectangle(strip, (x, mid - swatch // 2), (x + swatch, mid + swatch // 2), colour, -1)
            cv2.putText(strip, name, (x + swatch + 4, mid + 5), font, LEGEND_FONT_SCALE, (255, 255, 255), 1,
                        cv2.LINE_AA)
    return strip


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
