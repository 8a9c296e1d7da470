"""perception.predict: the command on a rendered scene (bottle and container with their affordances), the JSON
record's round trip, and every bad input with its one-line message and exit code.

The network runs in two module fixtures (one image; a folder of converted, resized and broken files): the tests
that use them are marked slow (each fixture takes 3-10 s on the shared 2-core machine). The others stop before
the network (usage, weights, output folder) or test the readers directly, in well under a second each.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from perception.predict import (
    DEFAULT_WEIGHTS,
    ExitCode,
    ImageError,
    ImageRecord,
    LoadedImage,
    check_network_size,
    find_images,
    load_image,
    main,
    network_input_size,
    output_paths,
)
from scenes.iit_aff import AFFORDANCE_COLORS, AFFORDANCE_ID, OBJECT_CLASSES

SEED = 5_000_100  # outside every seed range of the shipped weights' data (model card)
TARGET = "bowl"
LEGEND_MIN_PX = 22  # one legend row below the picture


def run(argv: list[str]) -> tuple[int, str, str]:
    """``main(argv)`` in this process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    try:
        code = main(argv, stdout=out, stderr=err)
    except SystemExit as e:  # argparse
        code = int(e.code)
    return code, out.getvalue(), err.getvalue()


def error_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("error: ")]


def box_iou(a: np.ndarray, b: np.ndarray) -> float:
    x1, y1 = np.maximum(a[:2], b[:2])
    x2, y2 = np.minimum(a[2:], b[2:])
    inter = max(0.0, x2 - x1) * max(0.0, y2 - y1)
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A rendered scene-camera image (bowl target, one distractor) written as PNG, with its ground truth."""
    from sim import KitchenSim

    sim = KitchenSim(target=TARGET, distractor_count=1)
    sim.reset(SEED)
    frame = sim.render()
    folder = tmp_path_factory.mktemp("scene")
    path = folder / "scene.png"
    cv2.imwrite(str(path), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
    gt = {OBJECT_CLASSES[int(c)]: box for c, box in zip(frame.labels.box_classes, frame.labels.boxes)}
    return {"path": path, "rgb": frame.rgb, "gt_boxes": gt}


@pytest.fixture(scope="module")
def single(scene: dict, tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("single_out")
    code, stdout, stderr = run([str(scene["path"]), "--out", str(out)])
    return {"code": code, "stdout": stdout, "stderr": stderr, "out": out,
            "json": json.loads((out / "scene.json").read_text())}


@pytest.mark.slow
def test_scene_image_finds_bottle_and_container_with_their_affordances(scene: dict, single: dict) -> None:
    assert single["code"] == ExitCode.OK, single["stderr"]
    objects = {o["class_name"]: o for o in single["json"]["objects"]}
    assert {"bottle", TARGET} <= set(objects), objects.keys()
    for name in ("bottle", TARGET):
        assert objects[name]["score"] >= 0.9
        assert box_iou(np.asarray(objects[name]["box_xyxy"]), scene["gt_boxes"][name]) > 0.7
    # bottle: body w-grasp, neck contain; bowl: inside contain, outside w-grasp
    bottle, bowl = objects["bottle"]["affordance_pixels"], objects[TARGET]["affordance_pixels"]
    assert bottle["w-grasp"] > bottle.get("contain", 0) > 0
    assert bowl["contain"] > 0 and bowl.get("w-grasp", 0) > 0
    record = single["json"]
    assert (record["width"], record["height"]) == (640, 480) and record["network_scale"] == 1.0
    assert record["notes"] == [] and record["precision"] in ("bf16", "fp32") and record["score_threshold"] == 0.9
    assert len(record["weights_sha256"]) == 64 and Path(record["weights"]) == DEFAULT_WEIGHTS
    assert 0 < record["seconds"] < 60
    (line,) = single["stdout"].splitlines()  # one summary line, naming the time per image
    assert line.startswith("scene.png 640x480: ") and "bottle" in line and " s/image" in line


@pytest.mark.slow
def test_overlay_draws_the_affordances_in_the_paper_colours_with_a_legend(single: dict) -> None:
    picture = cv2.imread(str(single["out"] / single["json"]["overlay"]))[..., ::-1]
    assert picture.shape[1] == 640 and picture.shape[0] >= 480 + LEGEND_MIN_PX
    legend = picture[480:].reshape(-1, 3)
    present = [AFFORDANCE_ID[name] for name in single["json"]["affordance_map_pixels"]]
    for a in present:  # a swatch in exactly the paper's colour for each affordance present
        assert (legend == AFFORDANCE_COLORS[a]).all(axis=1).any(), a
    # the bottle's pixels are tinted: w-grasp olive has far more red+green than blue
    x1, y1, x2, y2 = (int(v) for v in next(o for o in single["json"]["objects"]
                                           if o["class_name"] == "bottle")["box_xyxy"])
    crop = picture[y1:y2, x1:x2].astype(int)
    assert crop[..., 2].mean() < 0.6 * crop[..., :2].mean()


@pytest.mark.slow
def test_json_round_trips_and_matches_the_predictor(scene: dict, single: dict) -> None:
    from perception.affordancenet import AffordancePredictor

    record = ImageRecord.from_dict(single["json"])
    assert record.to_dict() == single["json"]
    assert json.loads(json.dumps(record.to_dict())) == single["json"]
    prediction = AffordancePredictor.from_checkpoint(DEFAULT_WEIGHTS)(scene["rgb"])  # the Python API
    assert [o.class_name for o in record.objects] == [d.class_name for d in prediction.detections]
    for o, d in zip(record.objects, prediction.detections):
        assert o.score == pytest.approx(d.score, abs=1e-5)
        np.testing.assert_allclose(o.box_xyxy, d.box_xyxy, atol=1e-2)


@pytest.fixture(scope="module")
def folder_run(scene: dict, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The command on a folder of good, converted, resized and broken files."""
    folder = tmp_path_factory.mktemp("mixed")
    bgr = cv2.cvtColor(scene["rgb"], cv2.COLOR_RGB2BGR)
    cv2.imwrite(str(folder / "grey.png"), cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY))
    cv2.imwrite(str(folder / "rgba.png"), cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA))
    cv2.imwrite(str(folder / "large.jpg"), cv2.resize(bgr, (1280, 960)), [cv2.IMWRITE_JPEG_QUALITY, 95])
    cv2.imwrite(str(folder / "small.png"), cv2.resize(bgr, (160, 120), interpolation=cv2.INTER_AREA))
    (folder / "notes.png").write_text("not an image")
    (folder / "truncated.png").write_bytes(scene["path"].read_bytes()[:3000])
    (folder / "empty.jpg").write_bytes(b"")
    os.symlink(folder / "gone.png", folder / "dangling.png")
    (folder / "readme.txt").write_text("not an image file name: skipped")
    out = tmp_path_factory.mktemp("mixed_out")
    code, stdout, stderr = run([str(folder), "--out", str(out), "--no-progress"])
    return {"code": code, "stdout": stdout, "stderr": stderr, "out": out, "folder": folder}


BROKEN = {  # file -> what its one line says
    "notes.png": "not an image (its bytes are neither PNG nor JPEG); pass PNG or JPEG files",
    "truncated.png": "a PNG file that cannot be decoded (truncated or corrupt",
    "empty.jpg": "the file is empty (0 bytes)",
    "dangling.png": "gone.png, which does not exist; fix or remove the link",
}


@pytest.mark.slow
def test_folder_reports_each_broken_file_in_one_line_and_processes_the_others(folder_run: dict) -> None:
    assert folder_run["code"] == ExitCode.INPUTS_FAILED
    lines = error_lines(folder_run["stderr"])
    assert len(lines) == len(BROKEN) + 1  # one per broken file, then the list
    for name, message in BROKEN.items():
        assert any(f"{folder_run['folder'] / name}: " in ln and message in ln for ln in lines), name
    assert lines[-1].startswith(f"error: {len(BROKEN)} of 8 images could not be used")
    written = sorted(p.name for p in folder_run["out"].glob("*.json"))
    assert written == ["grey.json", "large.json", "rgba.json", "small.json"]
    summaries = [ln for ln in folder_run["stdout"].splitlines() if ln.endswith(".json")]
    assert len(summaries) == 4 and "4 of 8 images" in folder_run["stdout"].splitlines()[-1]


@pytest.mark.slow
def test_greyscale_and_rgba_are_converted_with_a_note(folder_run: dict, single: dict) -> None:
    grey = json.loads((folder_run["out"] / "grey.json").read_text())
    rgba = json.loads((folder_run["out"] / "rgba.json").read_text())
    good = single["json"]
    assert grey["source_format"] == "greyscale" and "greyscale image converted to RGB" in grey["notes"][0]
    assert rgba["source_format"] == "RGBA" and "alpha channel was dropped" in rgba["notes"][0]
    # RGBA with opaque alpha is the same picture: the same detections as the RGB file
    assert rgba["objects"] == good["objects"]


@pytest.mark.slow
def test_large_and_small_images_are_resized_like_the_network_and_say_so(folder_run: dict, single: dict) -> None:
    good = {o["class_name"]: np.asarray(o["box_xyxy"]) for o in single["json"]["objects"]}
    for name, factor in (("large", 2.0), ("small", 0.25)):
        record = json.loads((folder_run["out"] / f"{name}.json").read_text())
        w, h = int(640 * factor), int(480 * factor)
        assert (record["width"], record["height"]) == (w, h)
        assert (record["network_width"], record["network_height"]) == (640, 480)
        assert record["network_scale"] == pytest.approx(1 / factor)
        (note,) = record["notes"]
        assert note.startswith(f"resized {w}x{h} -> 640x480") and "boxes and masks are in the input" in note
        assert ("never seen in training" in note) == (factor < 0.5)  # 4x up is far from training size, 2x not
        boxes = {o["class_name"]: np.asarray(o["box_xyxy"]) for o in record["objects"]}
        # boxes come back in the input's pixels: the bottle's box scales with the image
        np.testing.assert_allclose(boxes["bottle"] / factor, good["bottle"], atol=4.0)


@pytest.mark.parametrize("size_hw", [(480, 640), (960, 1280), (120, 160), (6, 8), (100, 1000), (1000, 300)])
def test_network_input_size_is_the_models_transform(size_hw: tuple[int, int]) -> None:
    from torchvision.models.detection.transform import GeneralizedRCNNTransform

    transform = GeneralizedRCNNTransform(480, 640, [0.5] * 3, [0.25] * 3).eval()
    resized = transform.resize(torch.zeros(3, *size_hw))[0]
    assert network_input_size(*size_hw, 480, 640)[:2] == tuple(resized.shape[-2:])


def test_unreadable_file_names_the_reason(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "locked.png"
    path.write_bytes(b"\x89PNG\r\n\x1a\n")

    def refuse(self: Path) -> bytes:  # chmod does not stop root, who runs the tests in CI
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "read_bytes", refuse)
    with pytest.raises(ImageError, match=r"locked.png: cannot be read \(Permission denied\); check that"):
        load_image(path)


def test_sixteen_bit_and_grey_alpha_are_read_as_8_bit_rgb(tmp_path: Path) -> None:
    rgb16 = np.full((4, 5, 3), 65535, np.uint16)
    rgb16[..., 0] = 0
    cv2.imwrite(str(tmp_path / "deep.png"), rgb16)
    deep = load_image(tmp_path / "deep.png")
    assert deep.rgb.dtype == np.uint8 and deep.rgb[0, 0].tolist() == [255, 255, 0]  # BGR file -> RGB
    assert deep.source_format == "16-bit RGB" and deep.notes == ("16-bit image scaled to 8 bits per channel",)
    grey = load_image(_write(tmp_path / "g.png", np.full((3, 3), 7, np.uint8)))
    assert grey.rgb.shape == (3, 3, 3) and (grey.rgb == 7).all()


def test_jpeg_is_turned_upright_as_its_exif_says(tmp_path: Path) -> None:
    from PIL import Image

    left_white = np.zeros((20, 40, 3), np.uint8)
    left_white[:, :20] = 255
    exif = Image.Exif()
    exif[0x0112] = 6  # orientation: the camera was turned 90 degrees clockwise
    Image.fromarray(left_white).save(tmp_path / "phone.jpg", exif=exif.tobytes(), quality=95)
    upright = load_image(tmp_path / "phone.jpg").rgb
    assert upright.shape == (40, 20, 3)  # as viewers show it: the white half on top
    assert upright[:16].mean() > 240 and upright[24:].mean() < 15


@pytest.mark.parametrize("size_hw, refused", [((3, 3000), True), ((20, 640), False), ((8, 8), False)])
def test_too_elongated_images_are_refused(size_hw: tuple[int, int], refused: bool) -> None:
    image = LoadedImage(Path("thin.png"), np.zeros((*size_hw, 3), np.uint8), "RGB", ())
    if refused:  # 3x3000 would be computed on at 640x0
        with pytest.raises(ImageError, match=r"thin.png: 3000x3 is too elongated: the network would compute on "
                                             r"640x0 .*; crop it closer to the 4:3"):
            check_network_size(image, 480, 640)
    else:
        check_network_size(image, 480, 640)


def _write(path: Path, array: np.ndarray) -> Path:
    cv2.imwrite(str(path), array)
    return path


def test_empty_folder_and_missing_path_are_usage_errors(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("no images here")
    code, _, err = run([str(tmp_path / "empty"), "--out", str(tmp_path / "o")])
    assert code == ExitCode.USAGE
    assert error_lines(err) == [f"error: folder {tmp_path / 'empty'} holds no .png/.jpg/.jpeg images; pass a "
                                "folder of PNG or JPEG files, or the image files themselves"]
    code, _, err = run([str(tmp_path / "nope.png")])
    assert code == ExitCode.USAGE
    assert error_lines(err) == [f"error: {tmp_path / 'nope.png'} does not exist; pass an image file or a folder "
                                "of images"]
    assert not (tmp_path / "o").exists()  # nothing was created before the inputs were checked


@pytest.mark.parametrize("argv, message", [
    (["--score-threshold", "1.5"], "--score-threshold must lie in 0..1"),
    (["--precision", "fp16"], "invalid choice: 'fp16'"),
])
def test_bad_arguments_exit_2(argv: list[str], message: str, tmp_path: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:
    code, _, _ = run(["x.png", *argv])
    assert code == ExitCode.USAGE and message in capsys.readouterr().err


class NotAWeight:
    """A pickled object of a class that ``weights_only=True`` must refuse to construct."""


@pytest.mark.parametrize("content, message", [
    (None, "not found; pass --weights FILE"),
    (b"\x00garbage" * 100, "cannot be read safely"),
    ({"format": "affordancenet-v1", "state_dict": {}, "config": NotAWeight()}, "cannot be read safely"),
    ({"some": "dict"}, "not an AffordanceNet checkpoint"),
])
def test_missing_or_corrupt_weights_exit_4(content: object, message: str, tmp_path: Path) -> None:
    weights = tmp_path / "model.pt"
    if isinstance(content, bytes):
        weights.write_bytes(content)
    elif content is not None:
        torch.save(content, weights)
    image = _write(tmp_path / "image.png", np.zeros((48, 64, 3), np.uint8))  # never reached: weights come first
    code, out, err = run([str(image), "--weights", str(weights), "--out", str(tmp_path / "o")])
    assert code == ExitCode.CHECKPOINT and out == ""
    (line,) = error_lines(err)
    assert str(weights) in line and message in line


def test_an_output_folder_under_a_file_is_a_usage_error(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("a file where the output folder should go")
    image = _write(tmp_path / "image.png", np.zeros((48, 64, 3), np.uint8))
    code, _, err = run([str(image), "--out", str(tmp_path / "file" / "out")])
    assert code == ExitCode.USAGE
    (line,) = error_lines(err)
    assert line.startswith(f"error: --out {tmp_path / 'file' / 'out'}: {tmp_path / 'file'} is a file, not a folder")


def test_repeated_names_do_not_overwrite_each_other(tmp_path: Path) -> None:
    for sub, name in (("a", "x.png"), ("b", "x.jpg"), ("b", "y.png")):
        (tmp_path / sub).mkdir(exist_ok=True)
        (tmp_path / sub / name).write_bytes(b"")
    images = find_images([tmp_path / "a", tmp_path / "b"])
    assert [p.name for p in images] == ["x.png", "x.jpg", "y.png"]
    paths = output_paths(images, tmp_path / "out")
    assert [p.json.name for p in paths] == ["x.json", "x-2.json", "y.json"]
    assert [p.overlay.name for p in paths] == ["x_overlay.png", "x-2_overlay.png", "y_overlay.png"]


class FailsOnBrightImages:
    """Stands in for the predictor: nothing detected on dark images, a RuntimeError on bright ones."""

    def __init__(self) -> None:
        from perception.affordancenet import lite_config

        self.cfg, self.precision = lite_config(), "fp32"

    def __call__(self, rgb: np.ndarray):
        from perception.affordancenet import Prediction

        if rgb.mean() > 128:
            raise RuntimeError("something inside the network\nsecond line")
        return Prediction(detections=[], affordance_map=np.zeros(rgb.shape[:2], np.uint8))


def test_an_image_the_network_fails_on_is_reported_and_the_rest_go_on(tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    from perception.affordancenet import AffordancePredictor

    monkeypatch.setattr(AffordancePredictor, "from_checkpoint", classmethod(lambda cls, *a, **k: FailsOnBrightImages()))
    _write(tmp_path / "bright.png", np.full((48, 64, 3), 250, np.uint8))
    _write(tmp_path / "dark.png", np.zeros((48, 64, 3), np.uint8))
    code, out, err = run([str(tmp_path), "--out", str(tmp_path / "out"), "--no-progress"])
    assert code == ExitCode.INPUTS_FAILED
    assert error_lines(err)[0] == (f"error: {tmp_path / 'bright.png'}: the network failed on it (RuntimeError: "
                                   "something inside the network); report it with the image attached")
    record = json.loads((tmp_path / "out" / "dark.json").read_text())
    assert record["objects"] == [] and record["affordance_map_pixels"] == {}
    assert "dark.png 64x48: nothing detected; " in out and not (tmp_path / "out" / "bright.json").exists()
