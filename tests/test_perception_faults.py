"""Inputs AffordanceNet cannot take are refused with one line, and no input changes the results of a later one."""

from __future__ import annotations

import io
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from commandline.exit_codes import ExitCode
from perception.affordancenet import AffordanceNet, AffordancePredictor, CheckpointError, get_config, save_checkpoint
from perception.affordancenet.checkpoint import load_checkpoint
from perception.affordancenet.poolers import build_roi_pool
from perception.image_size import ImageSizeError

torch.set_num_threads(min(2, torch.get_num_threads()))


@pytest.fixture(scope="module")
def lite_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Random (seeded) lite weights: the network's behaviour, not its accuracy, is under test."""
    torch.manual_seed(0)
    return save_checkpoint(tmp_path_factory.mktemp("weights") / "model.pt", AffordanceNet(get_config("lite")))


@pytest.mark.parametrize("reduction", ["average", "max"])
def test_a_thin_first_image_does_not_change_how_later_rois_are_pooled(reduction: str) -> None:
    cfg = get_config("lite").replace(roi_bin_reduction=reduction)
    torch.manual_seed(1)
    normal = {"0": torch.randn(1, 8, 30, 40)}  # a 480x640 input at stride 16
    boxes = [torch.tensor([[40.0, 60.0, 300.0, 260.0], [320.0, 100.0, 600.0, 420.0]])]
    alone = build_roi_pool(cfg)(normal, boxes, [(480, 640)])
    pool = build_roi_pool(cfg)
    pool({"0": torch.randn(1, 8, 2, 40)}, [torch.tensor([[0.0, 0.0, 100.0, 18.0]])], [(19, 640)])  # a 640x19 strip
    assert torch.equal(pool(normal, boxes, [(480, 640)]), alone)


@pytest.mark.parametrize("shape", [(0, 0), (10, 10000), (10000, 10), (3, 3000), (0, 640)])
def test_the_python_api_refuses_images_the_network_cannot_take(lite_checkpoint: Path, shape) -> None:
    predictor = AffordancePredictor.from_checkpoint(lite_checkpoint, precision="fp32")
    with pytest.raises(ImageSizeError) as err:
        predictor(np.zeros((*shape, 3), np.uint8))
    message = str(err.value)
    assert "\n" not in message and f"{shape[1]}x{shape[0]}" in message
    assert ("empty" in message) if 0 in shape else ("too elongated" in message and "crop it" in message)


def _with_weight(src: Path, dst: Path, value: float) -> Path:
    payload = torch.load(src, weights_only=True)
    name = next(k for k, v in payload["state_dict"].items() if v.is_floating_point() and v.numel() > 1)
    payload["state_dict"][name].view(-1)[3] = value
    torch.save(payload, dst)
    return dst


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_weights_with_nan_or_inf_are_refused_naming_the_tensor(lite_checkpoint: Path, tmp_path: Path, value) -> None:
    bad = _with_weight(lite_checkpoint, tmp_path / "diverged.pt", value)
    with pytest.raises(CheckpointError, match=r"hold NaN or Inf values \(first: backbone\."):
        load_checkpoint(bad)
    load_checkpoint(lite_checkpoint)  # the same weights, finite, load


def test_run_demo_refuses_nan_weights_with_exit_4(lite_checkpoint: Path, tmp_path: Path, capsys) -> None:
    import run_demo

    bad = _with_weight(lite_checkpoint, tmp_path / "diverged.pt", float("nan"))
    code = run_demo.main(["--weights", str(bad), "--no-record"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == ExitCode.CHECKPOINT and len(err) == 1 and "NaN or Inf" in err[0] and str(bad) in err[0]


def _predict(argv: list[str]) -> tuple[int, str, str]:
    from perception.predict import main

    out, err = io.StringIO(), io.StringIO()
    return main(argv, stdout=out, stderr=err), out.getvalue(), err.getvalue()


def test_predict_refuses_nan_weights_with_exit_4(lite_checkpoint: Path, tmp_path: Path) -> None:
    bad = _with_weight(lite_checkpoint, tmp_path / "diverged.pt", float("inf"))
    image = tmp_path / "a.png"
    cv2.imwrite(str(image), np.zeros((48, 64, 3), np.uint8))
    code, _, err = _predict([str(image), "--weights", str(bad), "--out", str(tmp_path / "o"), "--no-progress"])
    assert code == ExitCode.CHECKPOINT and "NaN or Inf" in err and err.count("\n") == 1


@pytest.mark.slow
def test_a_folder_whose_first_image_is_a_thin_strip_gives_the_others_their_results_alone(
        lite_checkpoint: Path, tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    folder = tmp_path / "images"
    folder.mkdir()
    cv2.imwrite(str(folder / "a_strip.png"), rng.integers(0, 255, (30, 1000, 3), dtype=np.uint8))  # net 640x19
    for name in ("b.png", "c.png"):
        picture = np.full((480, 640, 3), 90, np.uint8)
        cv2.rectangle(picture, tuple(int(v) for v in rng.integers(0, 300, 2)), (500, 400),
                      tuple(int(v) for v in rng.integers(0, 255, 3)), -1)
        cv2.imwrite(str(folder / name), picture)
    weights = ["--weights", str(lite_checkpoint), "--precision", "fp32", "--no-progress"]
    code, _, err = _predict([str(folder), "--out", str(tmp_path / "together"), *weights])
    assert code == ExitCode.OK, err
    for name in ("b", "c"):
        code, _, err = _predict([str(folder / f"{name}.png"), "--out", str(tmp_path / name), *weights])
        assert code == ExitCode.OK, err
        together = json.loads((tmp_path / "together" / f"{name}.json").read_text())
        alone = json.loads((tmp_path / name / f"{name}.json").read_text())
        assert together["objects"] and together["objects"] == alone["objects"]
