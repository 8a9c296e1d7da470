"""perception.evaluate: F_beta^w / AP50 aggregation with fake predictors on a tiny on-disk dataset, the CLI's errors,
and the predictor's ranked (all post-NMS) detections that AP uses."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from commandline.exit_codes import ExitCode
from perception.affordancenet.predict import Detection, Prediction, RankedDetections
from perception.dataset import AffordanceDataset, Sample, write_sample
from perception.evaluate import evaluate, main
from scenes.iit_aff import AFFORDANCE_ID, OBJECT_ID

REPO = Path(__file__).resolve().parents[1]
H, W = 64, 80
BOTTLE, BOWL, KNIFE = OBJECT_ID["bottle"], OBJECT_ID["bowl"], OBJECT_ID["knife"]
CONTAIN, CUT, GRASP, WGRASP = (AFFORDANCE_ID[k] for k in ("contain", "cut", "grasp", "w-grasp"))


def _object(aff: np.ndarray, cls: int, box: tuple[int, int, int, int]) -> None:
    """Paint an object's affordances into ``aff`` (all regions >= 3 px from the image border)."""
    x1, y1, x2, y2 = box
    if cls == BOTTLE:  # neck contain on top, body w-grasp
        aff[y1:y2, x1:x2] = WGRASP
        aff[y1 : y1 + (y2 - y1) // 4, x1:x2] = CONTAIN
    elif cls == BOWL:  # inside contain on top, outside w-grasp
        aff[y1:y2, x1:x2] = WGRASP
        aff[y1 : (y1 + y2) // 2, x1:x2] = CONTAIN
    elif cls == KNIFE:  # blade cut, handle grasp
        aff[y1:y2, x1:x2] = GRASP
        aff[y1:y2, x1 : (x1 + x2) // 2] = CUT


SCENES = {  # id -> [(class, box)]; bottle, bowl and knife twice each; cut and grasp only in a and b
    "a": [(BOTTLE, (10, 8, 30, 56)), (KNIFE, (40, 20, 72, 30))],
    "b": [(BOWL, (20, 12, 60, 44)), (KNIFE, (6, 50, 40, 58))],
    "c": [(BOTTLE, (8, 10, 24, 54)), (BOWL, (34, 20, 74, 52))],
}


def _samples() -> list[Sample]:
    out = []
    for i, (sid, objs) in enumerate(SCENES.items()):
        img = np.random.default_rng(i).integers(0, 255, size=(H, W, 3), dtype=np.uint8)
        aff = np.zeros((H, W), np.uint8)
        for cls, box in objs:
            _object(aff, cls, box)
        out.append(Sample(sample_id=sid, image=img, boxes=np.array([b for _, b in objs], np.float32),
                          labels=np.array([c for c, _ in objs], np.int64), affordance_map=aff))
    return out


@pytest.fixture
def data_root(tmp_path: Path) -> Path:
    root = tmp_path / "data"
    for s in _samples():
        write_sample(root, "test", s)
    return root


@pytest.fixture
def dataset(data_root: Path) -> AffordanceDataset:
    return AffordanceDataset(data_root, "test")


class FakePredictor:
    """Returns a prepared Prediction per input image (looked up by the RGB bytes, so only the RGB reaches it)."""

    def __init__(self, by_id: dict[str, Prediction]):
        self.table = {s.image.tobytes(): by_id[s.sample_id] for s in _samples()}
        self.calls: list[bool] = []

    def __call__(self, rgb: np.ndarray, return_all_detections: bool = False) -> Prediction:
        assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8
        self.calls.append(return_all_detections)
        pred = self.table[rgb.tobytes()]  # KeyError if the evaluator passed anything but the image itself
        if not return_all_detections:
            return Prediction(pred.detections, pred.affordance_map)
        return pred


def _prediction(sample: Sample, drop: int | None = None, *, selected_top1: bool = False,
                score0: float = 0.95) -> Prediction:
    """GT boxes as detections (score-descending), GT map as the affordance map; ``drop`` removes a class."""
    dets = []
    for k, (box, cls) in enumerate(zip(sample.boxes, sample.labels.tolist())):
        if cls == drop:
            continue
        dets.append(Detection(object_class=cls, class_name="", score=score0 - 0.1 * k, box_xyxy=box.copy(),
                              affordance_mask=np.zeros((H, W), np.uint8)))
    ranked = RankedDetections(boxes_xyxy=np.array([d.box_xyxy for d in dets], np.float32).reshape(-1, 4),
                              scores=np.array([d.score for d in dets], np.float32),
                              labels=np.array([d.object_class for d in dets], np.int64))
    return Prediction(detections=dets[:1] if selected_top1 else dets,
                      affordance_map=sample.affordance_map.copy(), ranked=ranked)


def test_perfect_predictions_give_one_for_present_classes(dataset):
    pred = FakePredictor({s.sample_id: _prediction(s) for s in _samples()})
    rep = evaluate(pred, dataset, progress=False)
    assert pred.calls == [True, True, True]
    assert rep.num_images == 3
    assert set(rep.fbeta) == {CONTAIN, CUT, GRASP, WGRASP}  # absent affordances are left out, not scored 0
    assert all(v == pytest.approx(1.0, abs=1e-9) for v in rep.fbeta.values())
    assert rep.images_per_affordance == {CONTAIN: 3, CUT: 2, GRASP: 2, WGRASP: 3}
    assert rep.ap50 == {BOWL: 1.0, KNIFE: 1.0, BOTTLE: 1.0}
    assert rep.mean_fbeta == pytest.approx(1.0) and rep.map50 == pytest.approx(1.0)
    assert rep.gt_boxes_per_class == {BOWL: 2, KNIFE: 2, BOTTLE: 2}
    assert rep.ap_detections == "ranked"
    assert "| **mAP** | **100.00** |" in rep.table() and "| display | n/a |" in rep.table()


def test_missing_class_gets_ap_zero_and_others_stay_one(dataset):
    pred = FakePredictor({s.sample_id: _prediction(s, drop=KNIFE) for s in _samples()})
    rep = evaluate(pred, dataset, progress=False)
    assert rep.ap50 == {BOWL: 1.0, KNIFE: 0.0, BOTTLE: 1.0}
    assert rep.map50 == pytest.approx(2.0 / 3.0)
    assert KNIFE not in rep.detections_per_class


def test_fbeta_averages_over_images_containing_the_class(dataset):
    """cut right in a, missed in b, spurious in c (whose GT has no cut): (1 + 0) / 2, not 1/3 or 2/3."""
    by_id = {s.sample_id: _prediction(s) for s in _samples()}
    m_b = by_id["b"].affordance_map
    m_b[m_b == CUT] = 0
    by_id["c"].affordance_map[56:60, 30:70] = CUT  # background of c
    rep = evaluate(FakePredictor(by_id), dataset, progress=False)
    assert rep.fbeta[CUT] == pytest.approx(0.5, abs=1e-9)
    assert rep.images_per_affordance[CUT] == 2
    for k in (CONTAIN, GRASP, WGRASP):
        assert rep.fbeta[k] == pytest.approx(1.0, abs=1e-9)
    assert rep.mean_fbeta == pytest.approx(3.5 / 4)
    per = {r["id"]: r["fbeta_w"] for r in rep.per_image}
    assert per["b"][CUT] == pytest.approx(0.0, abs=1e-9) and CUT not in per["c"]


def test_ap_ranks_all_detections_not_only_the_selection(dataset):
    """Selected = top-1 only (bottle or bowl); the ranked list holds every object with lower scores."""
    by_id = {s.sample_id: _prediction(s, selected_top1=True, score0=0.5) for s in _samples()}
    ranked = evaluate(FakePredictor(by_id), dataset, progress=False)
    assert ranked.ap50 == {BOWL: 1.0, KNIFE: 1.0, BOTTLE: 1.0}
    pred = FakePredictor(by_id)
    selected = evaluate(pred, dataset, ap_detections="selected", progress=False)
    assert pred.calls == [False, False, False]
    # selection keeps a's bottle, b's bowl, c's bottle: bowl has 1 of 2 GT boxes found, knife none
    assert selected.ap50 == {BOWL: 0.5, KNIFE: 0.0, BOTTLE: 1.0}
    assert selected.ap_detections == "selected"


def test_predictor_without_ranked_list_falls_back_and_says_so(dataset):
    by_id = {s.sample_id: _prediction(s) for s in _samples()}
    for p in by_id.values():
        p.ranked = None
    rep = evaluate(FakePredictor(by_id), dataset, progress=False)
    assert rep.ap_detections == "selected" and rep.ap50[KNIFE] == 1.0


def test_limit_evaluates_the_first_images(dataset):
    pred = FakePredictor({s.sample_id: _prediction(s, drop=BOWL) for s in _samples()})
    rep = evaluate(pred, dataset, limit=1, progress=False)
    assert rep.num_images == 1 and len(pred.calls) == 1
    assert rep.ap50 == {KNIFE: 1.0, BOTTLE: 1.0}  # image a has no bowl
    assert rep.images_per_affordance == {CONTAIN: 1, CUT: 1, GRASP: 1, WGRASP: 1}
    with pytest.raises(ValueError, match="limit"):
        evaluate(pred, dataset, limit=0, progress=False)


# ---------------------------------------------------------------------------------------------- CLI
def test_cli_missing_checkpoint_exits_4_naming_the_file(data_root, tmp_path, capsys):
    missing = tmp_path / "runs" / "nothing_here.pt"
    rc = main(["--data", str(data_root), "--split", "test", "--checkpoint", str(missing), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == ExitCode.CHECKPOINT
    assert str(missing) in err and "not found" in err and err.count("\n") == 1


def test_cli_bad_input_as_a_process_has_no_traceback(data_root, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    base = [sys.executable, "-m", "perception.evaluate", "--data", str(data_root)]
    r = subprocess.run(base + ["--checkpoint", str(tmp_path / "gone.pt")], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == ExitCode.CHECKPOINT and "gone.pt" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run(base + ["--split", "val", "--checkpoint", str(tmp_path / "gone.pt")], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == ExitCode.USAGE and str(data_root / "val") in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_cli_end_to_end_with_a_random_lite_checkpoint(data_root, tmp_path, capsys):
    import torch  # a required dependency: its absence is an error, not a skip
    from perception.affordancenet import AffordanceNet, get_config, save_checkpoint

    torch.manual_seed(0)
    ckpt = save_checkpoint(tmp_path / "model.pt", AffordanceNet(get_config("lite", min_size=64, max_size=80)))
    out, md = tmp_path / "r" / "report.json", tmp_path / "r" / "report.md"
    rc = main(["--data", str(data_root), "--split", "test", "--checkpoint", str(ckpt), "--out", str(out),
               "--markdown", str(md), "--no-progress"])
    assert rc == 0
    rep = json.loads(out.read_text())
    assert rep["num_images"] == 3 and rep["checkpoint"] == str(ckpt) and rep["split"] == "test"
    assert set(rep["fbeta_w"]) == {"contain", "cut", "grasp", "w-grasp"}
    assert set(rep["ap50"]) == {"bowl", "knife", "bottle"}
    assert rep["ap_detections"] == "ranked" and rep["seconds_per_image"] > 0
    assert all(0.0 <= v <= 1.0 for v in [*rep["fbeta_w"].values(), *rep["ap50"].values()])
    assert rep["map50"] == pytest.approx(np.mean(list(rep["ap50"].values())))
    # random weights: the ranked list is much longer than the 0.9 / top-1 selection
    assert all(r["ranked_detections"] >= r["detections"] >= 1 for r in rep["per_image"])
    assert any(r["ranked_detections"] > r["detections"] for r in rep["per_image"])
    assert "| Affordance | F_beta^w (%) |" in md.read_text() and str(ckpt) in md.read_text()
    assert "mAP50" in capsys.readouterr().out
    assert rep["inference"]["paste_uncertain"] == "nearest"
    rc = main(["--data", str(data_root), "--split", "test", "--checkpoint", str(ckpt), "--out", str(out),
               "--paste", "background", "--limit", "1", "--no-progress"])
    assert rc == 0 and json.loads(out.read_text())["inference"]["paste_uncertain"] == "background"


# ---------------------------------------------------------------------------------------------- predictor option
def test_predictor_ranked_detections_are_a_superset_and_default_is_unchanged():
    import torch  # a required dependency: its absence is an error, not a skip
    from perception.affordancenet import AffordanceNet, AffordancePredictor, get_config

    torch.manual_seed(0)
    predictor = AffordancePredictor(AffordanceNet(get_config("lite", min_size=96, max_size=128)))
    rgb = np.random.default_rng(3).integers(0, 255, size=(96, 128, 3), dtype=np.uint8)
    plain = predictor(rgb)
    full = predictor(rgb, return_all_detections=True)
    assert plain.ranked is None
    np.testing.assert_array_equal(plain.affordance_map, full.affordance_map)
    assert [(d.object_class, d.score) for d in plain.detections] == [(d.object_class, d.score) for d in full.detections]
    r = full.ranked
    assert len(r.scores) > len(full.detections) >= 1  # random weights: top-1 fallback vs ~100 ranked
    assert r.boxes_xyxy.shape == (len(r.scores), 4) and np.all(np.diff(r.scores) <= 0)
    assert np.all(r.scores >= predictor.cfg.score_thresh) and len(r.scores) <= predictor.cfg.detections_per_img
    for d in full.detections:  # every selected detection is in the ranked list
        hit = (r.labels == d.object_class) & np.isclose(r.scores, d.score)
        assert hit.any() and np.allclose(r.boxes_xyxy[hit][0], d.box_xyxy, atol=1e-4)


def test_family_scores_average_each_familys_own_affordances_over_the_images_that_show_it():
    from perception.family_scores import family_scores, to_markdown

    per_image = [{"id": "a", "fbeta_w": {"cut": 0.4, "grasp": 0.8, "contain": 0.9}},
                 {"id": "b", "fbeta_w": {"cut": 0.6, "grasp": 0.6, "support": 0.5, "contain": 0.7}},
                 {"id": "c", "fbeta_w": {"support": 0.9, "contain": 1.0}}]
    families_of = {"a": [("bottle", "flask"), ("knife", "cleaver"), ("knife", "cleaver")],
                   "b": [("bottle", "flask"), ("knife", "paring"), ("spatula", "fish")],
                   "c": [("bottle", "flask"), ("spatula", "fish")]}
    rows = {(r.object_class, r.family): r for r in family_scores(
        per_image, families_of, {"knife": ["cut", "grasp"], "spatula": ["support", "grasp"], "bottle": ["contain"]})}
    assert rows[("knife", "cleaver")].images == 1  # two cleavers in one image: one image
    assert rows[("knife", "cleaver")].fbeta_w == {"cut": 0.4, "grasp": 0.8}
    assert rows[("bottle", "flask")].images == 3 and rows[("bottle", "flask")].fbeta_w["contain"] == pytest.approx(2.6 / 3)
    # image c has no grasp in its ground truth: the fish's grasp is image b's alone
    assert rows[("spatula", "fish")].fbeta_w == {"grasp": 0.6, "support": pytest.approx(0.7)}
    assert "| knife | paring | 1 |  | 60.0 | 60.0 |" in to_markdown(list(rows.values()), "made up")
