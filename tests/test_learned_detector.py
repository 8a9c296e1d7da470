"""pour.learned.AffordanceNetDetector on a stub predictor: what the network returns becomes the `PerceivedObject`
list the pipeline reads, the task's required classes reach the predictor, and a frame without RGB is refused.

The detector is built by its own constructor; only `load_predictor` (which would load real weights) is replaced.
"""

from __future__ import annotations

import numpy as np
import pytest

import pour.learned
from perception.affordancenet.predict import Detection, Prediction
from pour.episode import run_episode
from pour.learned import AffordanceNetDetector
from scenes.iit_aff import AFFORDANCE_ID, OBJECT_CLASSES, OBJECT_ID
from sim import CameraIntrinsics, Frame

H, W = 48, 64
BOTTLE, CUP, KNIFE = OBJECT_ID["bottle"], OBJECT_ID["cup"], OBJECT_ID["knife"]
CONTAIN, WGRASP, CUT, GRASP = (AFFORDANCE_ID[k] for k in ("contain", "w-grasp", "cut", "grasp"))


def _detection(cls: int, score: float, box: tuple[int, int, int, int], parts: dict[int, slice]) -> Detection:
    """A detection whose mask fills `box` (x1, y1, x2, y2, exclusive ends) with affordance ids by rows."""
    x1, y1, x2, y2 = box
    mask = np.zeros((H, W), np.uint8)
    for aff, rows in parts.items():
        mask[rows, x1:x2] = aff
    mask[:y1], mask[y2:], mask[:, :x1], mask[:, x2:] = 0, 0, 0, 0
    return Detection(cls, OBJECT_CLASSES[cls], score, np.array(box, np.float32), mask)


class StubPredictor:
    """Returns a fixed prediction and remembers what it was called with."""

    precision = "fp32"

    def __init__(self, detections: list[Detection]):
        self.prediction = Prediction(detections, np.zeros((H, W), np.uint8))
        self.calls: list[tuple[np.ndarray, tuple[int, ...]]] = []

    def __call__(self, rgb: np.ndarray, return_all_detections: bool = False,
                 ensure_classes: tuple[int, ...] = ()) -> Prediction:
        self.calls.append((rgb, tuple(ensure_classes)))
        return self.prediction


@pytest.fixture
def stubbed(monkeypatch, tmp_path):
    """A detector over a stub predictor: (detector, stub, the arguments load_predictor was called with)."""
    stub = StubPredictor([
        _detection(BOTTLE, 0.97, (5, 4, 20, 44), {CONTAIN: slice(4, 12), WGRASP: slice(12, 44)}),
        _detection(CUP, 0.55, (30, 20, 50, 40), {CONTAIN: slice(20, 26), WGRASP: slice(26, 40)}),
        _detection(KNIFE, 0.93, (22, 42, 60, 47), {CUT: slice(42, 47)}),
    ])
    loaded: list[tuple] = []

    def load(weights, device="cpu", precision="auto"):
        loaded.append((weights, device, precision))
        return stub

    monkeypatch.setattr(pour.learned, "load_predictor", load)
    weights = tmp_path / "weights.pt"
    detector = AffordanceNetDetector(weights, device="cpu", required_classes=(BOTTLE, CUP), precision="bf16")
    return detector, stub, loaded


def _frame(rgb: np.ndarray | None) -> Frame:
    return Frame("scene_camera", 0.0, CameraIntrinsics(50.0, 50.0, (W - 1) / 2, (H - 1) / 2, W, H), np.eye(4), rgb)


def test_detections_become_perceived_objects_with_their_masks_affordances_and_scores(stubbed, tmp_path):
    detector, stub, loaded = stubbed
    assert loaded == [(tmp_path / "weights.pt", "cpu", "bf16")]  # the constructor's weights and settings
    rgb = np.random.default_rng(0).integers(0, 255, (H, W, 3), dtype=np.uint8)
    objects = detector(_frame(rgb))
    assert len(stub.calls) == 1 and stub.calls[0][0] is rgb  # the RGB image itself goes to the network
    assert detector.last_prediction is stub.prediction  # kept for logging
    assert [o.class_id for o in objects] == [BOTTLE, CUP, KNIFE]
    assert [o.name for o in objects] == ["bottle_0", "cup_1", "knife_2"]
    assert [o.score for o in objects] == [pytest.approx(0.97), pytest.approx(0.55), pytest.approx(0.93)]
    for obj, det in zip(objects, stub.prediction.detections):
        assert obj.mask.dtype == bool and np.array_equal(obj.mask, det.affordance_mask > 0)
        assert obj.affordance.dtype == np.uint8 and np.array_equal(obj.affordance, det.affordance_mask)
    bottle = objects[0]
    assert bottle.region(CONTAIN).sum() == 8 * 15 and bottle.region(WGRASP).sum() == 32 * 15
    assert bottle.mask.sum() == 40 * 15 and not bottle.mask[:, 20:].any()


def test_required_classes_reach_the_predictor(stubbed):
    detector, stub, _ = stubbed
    rgb = np.zeros((H, W, 3), np.uint8)
    detector(_frame(rgb))
    detector.required_classes = (BOTTLE, OBJECT_ID["pan"])  # what the episode sets for a pan task
    detector(_frame(rgb))
    assert [classes for _, classes in stub.calls] == [(BOTTLE, CUP), (BOTTLE, OBJECT_ID["pan"])]


def test_a_frame_without_rgb_is_refused(stubbed):
    detector, stub, _ = stubbed
    with pytest.raises(ValueError, match="needs the frame's RGB image; render with rgb=True"):
        detector(_frame(None))
    assert stub.calls == [] and detector.last_prediction is None


def test_the_episode_names_the_bottle_and_its_container_and_fails_without_a_bottle(monkeypatch, tmp_path):
    """run_episode with the learned detector: the predictor sees the rendered RGB and the task's classes; a
    prediction without a bottle ends the episode with no_grasp_target and the network's detections recorded."""
    stub = StubPredictor([_detection(CUP, 0.99, (30, 20, 50, 40), {CONTAIN: slice(20, 40)})])
    monkeypatch.setattr(pour.learned, "load_predictor", lambda *a, **k: stub)
    detector = AffordanceNetDetector(tmp_path / "weights.pt")
    out = run_episode(3, perception="affordancenet", detector=detector, target="pan")
    (rgb, classes), = stub.calls
    assert rgb.shape == (480, 640, 3) and rgb.dtype == np.uint8
    assert classes == (BOTTLE, OBJECT_ID["pan"])
    assert not out.success and out.failure_reason == "no_grasp_target"
    assert list(out.detections) == [{"class_name": "cup", "score": 0.99, "box": [30, 20, 50, 40]}]
    assert out.perception_precision == "fp32"
