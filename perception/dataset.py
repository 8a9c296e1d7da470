"""IIT-AFF on-disk dataset layout: read and write samples (numpy + cv2 only, no torch).

The same layout holds the real IIT-AFF data (or UMD converted to it) and our synthetic data, so training and
evaluation code reads either::

    ROOT/<split>/rgb/<id>.png | .jpg | .jpeg        RGB image
    ROOT/<split>/affordances_labels/<id>.png       uint8 per-pixel affordance ids 0..9
                                  (or <id>.txt)    the real IIT-AFF form: whitespace-separated integer matrix
    ROOT/<split>/object_labels/<id>.txt            one object per line: ``class x1 y1 x2 y2`` (integers, pixels;
                                                   x2, y2 are the object's last column and row)
    ROOT/<split>/instance_masks/<id>.png           optional uint8; value i+1 = object on line i, 0 = none
    ROOT/<split>/meta.json                         optional generator information

Splits are folders (``train``, ``val``, ``test``). Label ids are IIT-AFF's (``scenes.iit_aff``): object classes
1..10, affordances 0..9.

Boxes: in memory (``Sample.boxes``) every box has exclusive ends, as everywhere in the project (x2 = last
column + 1; pixel i spans [i, i + 1)). The object label files hold the last column and row themselves (the
inclusive integers of the IIT-AFF files), so ``write_sample`` subtracts one pixel and the reader adds it back.

Every problem with a file raises one :class:`DatasetError` naming the file and the fix.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from scenes.iit_aff import NUM_AFFORDANCES, NUM_OBJECT_CLASSES

RGB_DIR = "rgb"
AFFORDANCE_DIR = "affordances_labels"
OBJECT_DIR = "object_labels"
INSTANCE_DIR = "instance_masks"
META_FILE = "meta.json"
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg")
SPLITS = ("train", "val", "test")

MAX_AFFORDANCE_ID = NUM_AFFORDANCES - 1  # 9
MAX_CLASS_ID = NUM_OBJECT_CLASSES - 1  # 10


class DatasetError(ValueError):
    """A dataset folder or file is missing or malformed; the message names the path and what to do."""


@dataclass
class Sample:
    """One annotated image in IIT-AFF conventions."""

    sample_id: str
    image: np.ndarray  # uint8 (H, W, 3), RGB
    boxes: np.ndarray  # float32 (N, 4): x1, y1, x2, y2 in pixels, exclusive ends (x2 = last column + 1)
    labels: np.ndarray  # int64 (N,): IIT-AFF object class ids 1..10
    affordance_map: np.ndarray  # uint8 (H, W): IIT-AFF affordance ids 0..9
    instance_masks: np.ndarray | None = None  # uint8 (H, W): i+1 = object i, 0 = none


def validate_sample(sample: Sample, where: str = "sample") -> None:
    """Raise :class:`DatasetError` unless ``sample`` satisfies the layout's invariants (shapes, dtypes, ids)."""
    sid = sample.sample_id
    if not isinstance(sid, str) or not sid or any(c in sid for c in "/\\") or sid != sid.strip():
        raise DatasetError(f"{where}: sample_id {sid!r} is not usable as a file name; use a non-empty name "
                           "without slashes or surrounding spaces")
    img = np.asarray(sample.image)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise DatasetError(f"{where}: image must be uint8 (H, W, 3) RGB, got {img.dtype} {img.shape}; "
                           "convert it (e.g. np.clip(x, 0, 255).astype(np.uint8)) before writing")
    h, w = img.shape[:2]
    aff = np.asarray(sample.affordance_map)
    if aff.shape != (h, w):
        raise DatasetError(f"{where}: affordance map is {aff.shape} but the image is {(h, w)}; "
                           "labels must have the image's height and width")
    _check_affordance_ids(aff, where)
    boxes = np.asarray(sample.boxes)
    labels = np.asarray(sample.labels)
    if boxes.ndim != 2 or boxes.shape[1] != 4:
        raise DatasetError(f"{where}: boxes must have shape (N, 4), got {boxes.shape}; use np.zeros((0, 4)) "
                           "for an image without objects")
    if labels.shape != (boxes.shape[0],):
        raise DatasetError(f"{where}: {boxes.shape[0]} boxes but labels have shape {labels.shape}; "
                           "give one class id per box")
    if not np.all(np.isfinite(boxes)):
        raise DatasetError(f"{where}: boxes contain NaN or inf; fix the box computation")
    _check_class_ids(labels, where)
    _check_box_order(boxes, where)
    if sample.instance_masks is not None:
        inst = np.asarray(sample.instance_masks)
        if inst.shape != (h, w):
            raise DatasetError(f"{where}: instance mask is {inst.shape} but the image is {(h, w)}; "
                               "masks must have the image's height and width")
        _check_instance_ids(inst, boxes.shape[0], where)


def write_sample(root: Path, split: str, sample: Sample) -> None:
    """Write ``sample`` under ``root/split`` as lossless PNGs plus the object-label text file.

    Box coordinates are stored as integers (the IIT-AFF format) and are rounded to the nearest pixel.
    """
    root = Path(root)
    _check_split_name(split)
    validate_sample(sample, where=f"write_sample({sample.sample_id!r})")
    base = root / split
    for sub in (RGB_DIR, AFFORDANCE_DIR, OBJECT_DIR):
        (base / sub).mkdir(parents=True, exist_ok=True)
    sid = sample.sample_id
    # Stale files with other extensions would make the id ambiguous on reading.
    for ext in IMAGE_EXTENSIONS[1:]:
        (base / RGB_DIR / f"{sid}{ext}").unlink(missing_ok=True)
    (base / AFFORDANCE_DIR / f"{sid}.txt").unlink(missing_ok=True)

    _imwrite(base / RGB_DIR / f"{sid}.png", cv2.cvtColor(np.ascontiguousarray(sample.image), cv2.COLOR_RGB2BGR))
    _imwrite(base / AFFORDANCE_DIR / f"{sid}.png", np.ascontiguousarray(sample.affordance_map, dtype=np.uint8))
    boxes = np.rint(np.asarray(sample.boxes, dtype=np.float64)).astype(np.int64)
    boxes[:, 2:] -= 1  # exclusive ends in memory, the last pixel on disk
    labels = np.asarray(sample.labels).astype(np.int64)
    lines = [f"{c} {x1} {y1} {x2} {y2}\n" for c, (x1, y1, x2, y2) in zip(labels.tolist(), boxes.tolist())]
    (base / OBJECT_DIR / f"{sid}.txt").write_text("".join(lines))
    inst_path = base / INSTANCE_DIR / f"{sid}.png"
    if sample.instance_masks is not None:
        inst_path.parent.mkdir(parents=True, exist_ok=True)
        _imwrite(inst_path, np.ascontiguousarray(sample.instance_masks, dtype=np.uint8))
    else:
        inst_path.unlink(missing_ok=True)


def write_meta(root: Path, split: str, meta: dict) -> None:
    """Write the optional ``root/split/meta.json`` (generator information; must be JSON-serialisable)."""
    _check_split_name(split)
    path = Path(root) / split / META_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")


class AffordanceDataset:
    """The samples of one split of an IIT-AFF-layout dataset, in sorted id order.

    Construction checks the folders and that every image has its label files; each ``__getitem__`` reads and
    validates one sample.
    """

    def __init__(self, root: Path, split: str):
        self.root = Path(root)
        self.split = split
        _check_split_name(split)
        if not self.root.is_dir():
            raise DatasetError(f"dataset root {self.root} does not exist or is not a folder; generate the "
                               "dataset (python -m perception.generate) or pass the folder that holds "
                               f"{'/'.join(SPLITS)}")
        self.split_dir = self.root / split
        if not self.split_dir.is_dir():
            present = sorted(p.name for p in self.root.iterdir() if p.is_dir())
            raise DatasetError(f"split folder {self.split_dir} does not exist (found {present or 'no folders'}); "
                               f"use one of the present splits or create {split}/ with the IIT-AFF layout")
        for sub in (RGB_DIR, AFFORDANCE_DIR, OBJECT_DIR):
            if not (self.split_dir / sub).is_dir():
                raise DatasetError(f"folder {self.split_dir / sub} is missing; an IIT-AFF split needs "
                                   f"{RGB_DIR}/, {AFFORDANCE_DIR}/ and {OBJECT_DIR}/")

        images: dict[str, Path] = {}
        for p in sorted((self.split_dir / RGB_DIR).iterdir()):
            if not p.is_file() or p.suffix.lower() not in IMAGE_EXTENSIONS:
                continue
            if p.stem in images:
                raise DatasetError(f"two images for id {p.stem!r}: {images[p.stem].name} and {p.name} in "
                                   f"{p.parent}; keep only one")
            images[p.stem] = p
        if not images:
            raise DatasetError(f"no images ({', '.join(IMAGE_EXTENSIONS)}) in {self.split_dir / RGB_DIR}; "
                               "the split is empty: generate or copy the data first")
        self.ids: list[str] = sorted(images)
        self._images = images
        self._affordances: dict[str, Path] = {}
        for sid in self.ids:
            png = self.split_dir / AFFORDANCE_DIR / f"{sid}.png"
            txt = self.split_dir / AFFORDANCE_DIR / f"{sid}.txt"
            if png.is_file() and txt.is_file():
                raise DatasetError(f"both {png} and {txt} exist for id {sid!r}; keep only one affordance label")
            if not (png.is_file() or txt.is_file()):
                raise DatasetError(f"affordance label for {images[sid]} is missing: expected {png} or {txt}")
            self._affordances[sid] = png if png.is_file() else txt
            obj = self.split_dir / OBJECT_DIR / f"{sid}.txt"
            if not obj.is_file():
                raise DatasetError(f"object label file {obj} for {images[sid]} is missing; write one line "
                                   "'class x1 y1 x2 y2' per object (an empty file for none)")

    @property
    def meta(self) -> dict | None:
        """The split's ``meta.json`` contents, or None when the split has none."""
        path = self.split_dir / META_FILE
        if not path.is_file():
            return None
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise DatasetError(f"{path} is not valid JSON ({exc}); fix or delete it") from exc

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, index: int) -> Sample:
        if isinstance(index, (np.integer,)):
            index = int(index)
        if not isinstance(index, int):
            raise TypeError(f"AffordanceDataset index must be an int, got {type(index).__name__}")
        sid = self.ids[index]  # IndexError for out-of-range indices, as a sequence should
        return self.load(sid)

    def load(self, sample_id: str) -> Sample:
        """Read and validate the sample with id ``sample_id``."""
        if sample_id not in self._images:
            raise KeyError(f"no sample {sample_id!r} in {self.split_dir}")
        img_path = self._images[sample_id]
        bgr = cv2.imread(str(img_path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise DatasetError(f"cannot read image {img_path}; the file is corrupt or not an image: replace it")
        image = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        h, w = image.shape[:2]

        aff_path = self._affordances[sample_id]
        aff = _read_affordance(aff_path)
        if aff.shape != (h, w):
            raise DatasetError(f"affordance label {aff_path} is {aff.shape[0]}x{aff.shape[1]} but image "
                               f"{img_path} is {h}x{w}; the label must match the image size (regenerate it or "
                               "pair it with the right image)")

        obj_path = self.split_dir / OBJECT_DIR / f"{sample_id}.txt"
        boxes, labels = _read_object_labels(obj_path)

        instance = None
        inst_path = self.split_dir / INSTANCE_DIR / f"{sample_id}.png"
        if inst_path.is_file():
            instance = _read_label_png(inst_path, "instance mask")
            if instance.shape != (h, w):
                raise DatasetError(f"instance mask {inst_path} is {instance.shape[0]}x{instance.shape[1]} but "
                                   f"image {img_path} is {h}x{w}; the mask must match the image size")
            _check_instance_ids(instance, len(labels), str(inst_path))
        return Sample(sample_id=sample_id, image=image, boxes=boxes, labels=labels, affordance_map=aff,
                      instance_masks=instance)


# ----------------------------------------------------------------------------------------------------------
# helpers


def _check_split_name(split: str) -> None:
    if not isinstance(split, str) or not split or any(c in split for c in "/\\") or split in (".", ".."):
        raise DatasetError(f"split {split!r} is not a folder name; use one of {', '.join(SPLITS)}")


def _check_affordance_ids(aff: np.ndarray, where: str) -> None:
    if not np.issubdtype(aff.dtype, np.integer):
        raise DatasetError(f"{where}: affordance map must hold integer ids, got dtype {aff.dtype}; "
                           "convert with .astype(np.uint8)")
    if aff.size and (aff.min() < 0 or aff.max() > MAX_AFFORDANCE_ID):
        bad = np.unique(aff[(aff < 0) | (aff > MAX_AFFORDANCE_ID)])[:5].tolist()
        raise DatasetError(f"{where}: affordance ids {bad} outside 0..{MAX_AFFORDANCE_ID}; labels must use "
                           "IIT-AFF affordance ids (scenes.iit_aff.AFFORDANCES), not colours or other numbering")


def _check_class_ids(labels: np.ndarray, where: str) -> None:
    if labels.size == 0:
        return
    if not np.issubdtype(labels.dtype, np.integer):
        if not np.all(np.equal(np.mod(labels, 1), 0)):
            raise DatasetError(f"{where}: class ids must be integers, got {labels[:5].tolist()}")
    if labels.min() < 1 or labels.max() > MAX_CLASS_ID:
        bad = np.unique(labels[(labels < 1) | (labels > MAX_CLASS_ID)])[:5].tolist()
        raise DatasetError(f"{where}: object class ids {bad} outside 1..{MAX_CLASS_ID}; use IIT-AFF class ids "
                           "(scenes.iit_aff.OBJECT_CLASSES; 0 is background and never a box)")


def _check_box_order(boxes: np.ndarray, where: str) -> None:
    bad = np.nonzero((boxes[:, 2] < boxes[:, 0]) | (boxes[:, 3] < boxes[:, 1]))[0]
    if bad.size:
        raise DatasetError(f"{where}: box {int(bad[0])} {boxes[bad[0]].tolist()} has x2 < x1 or y2 < y1; boxes "
                           "are x1 y1 x2 y2 (top-left, bottom-right)")


def _check_instance_ids(inst: np.ndarray, n_objects: int, where: str) -> None:
    if inst.size and int(inst.max()) > n_objects:
        raise DatasetError(f"{where}: instance id {int(inst.max())} but only {n_objects} objects are labelled; "
                           "instance i+1 must be line i of the object labels (0 = none)")


def _imwrite(path: Path, array: np.ndarray) -> None:
    if not cv2.imwrite(str(path), array, [cv2.IMWRITE_PNG_COMPRESSION, 3]):
        raise DatasetError(f"cannot write {path}; check that the folder is writable and the disk has space")


def _read_label_png(path: Path, what: str) -> np.ndarray:
    arr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if arr is None:
        raise DatasetError(f"cannot read {what} {path}; the file is corrupt or not a PNG: replace it")
    if arr.ndim == 3:
        if arr.shape[2] >= 3 and np.array_equal(arr[..., 0], arr[..., 1]) and np.array_equal(arr[..., 0],
                                                                                          arr[..., 2]):
            arr = arr[..., 0]
        else:
            raise DatasetError(f"{what} {path} has {arr.shape[2]} different colour channels; it looks like a "
                               "colour visualisation: store single-channel uint8 label ids instead")
    if arr.dtype != np.uint8:
        if not np.issubdtype(arr.dtype, np.integer) or arr.max() > 255:
            raise DatasetError(f"{what} {path} has dtype {arr.dtype}; store label ids as uint8 PNG")
        arr = arr.astype(np.uint8)
    return arr


def _read_affordance(path: Path) -> np.ndarray:
    if path.suffix == ".png":
        aff = _read_label_png(path, "affordance label")
    else:
        try:
            raw = np.loadtxt(path, dtype=np.float64, ndmin=2)
        except ValueError as exc:
            raise DatasetError(f"affordance label {path} is not a whitespace-separated integer matrix ({exc}); "
                               "fix the file or store it as a uint8 PNG") from exc
        if raw.size == 0:
            raise DatasetError(f"affordance label {path} is empty; it must hold one row of integers per image row")
        if not np.all(np.equal(np.mod(raw, 1), 0)):
            raise DatasetError(f"affordance label {path} holds non-integer values; it must hold affordance ids")
        aff = raw.astype(np.int64)
        _check_affordance_ids(aff, f"affordance label {path}")
        return aff.astype(np.uint8)
    _check_affordance_ids(aff, f"affordance label {path}")
    return aff


def _read_object_labels(path: Path) -> tuple[np.ndarray, np.ndarray]:
    rows: list[list[int]] = []
    for lineno, line in enumerate(path.read_text().splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        try:
            values = [int(float(f)) if float(f).is_integer() else None for f in fields]
        except ValueError:
            values = [None]
        if len(fields) != 5 or any(v is None for v in values):
            raise DatasetError(f"{path} line {lineno}: {line.strip()!r} is not 'class x1 y1 x2 y2' with five "
                               "integers; fix the line")
        rows.append(values)  # type: ignore[arg-type]
    arr = np.asarray(rows, dtype=np.int64).reshape(-1, 5)
    labels = arr[:, 0].copy()
    boxes = arr[:, 1:].astype(np.float32)
    _check_class_ids(labels, str(path))
    _check_box_order(boxes, str(path))
    boxes[:, 2:] += 1  # the file's last column and row -> exclusive ends
    return boxes, labels
