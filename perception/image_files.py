"""Image files as the network takes them: finding PNG/JPEG files, decoding them to 8-bit RGB with a note per
conversion, refusing what the network cannot take, and the sentence that states its resize."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from commandline.exit_codes import UsageError
from perception.dataset import IMAGE_EXTENSIONS
from perception.image_size import TRAINING_SIZE_WH, ImageSizeError, check_image_size, network_input_size

FAR_RESIZE_FACTOR = 2.0  # the network resizes by more than this (either way): objects lie far from trained scales
MAX_IMAGE_PIXELS = 50_000_000  # per-object masks are pasted at full resolution: H*W bytes per detection
IMAGE_SIGNATURES = {"PNG": b"\x89PNG\r\n\x1a\n", "JPEG": b"\xff\xd8\xff"}  # first bytes of each format


class ImageError(ValueError):
    """One image cannot be used (exit 1 for the run, the other images go on); the message names file and fix."""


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
