"""Metrics: weighted F-beta against py_sod_metrics and hand computations, the per-affordance table, box AP50."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perception.metrics import (
    affordance_fbeta_table,
    box_ap50,
    box_iou,
    format_paper_table,
    fspecial_gaussian,
    weighted_fbeta,
)
from scenes.iit_aff import AFFORDANCE_ID, OBJECT_ID

EPS = np.spacing(1.0)


def reference_wfm(pred: np.ndarray, gt: np.ndarray, beta2: float = 1.0) -> float:
    try:
        import py_sod_metrics as sod
    except ImportError as err:  # in the [test] extra: the reference is required, its absence fails the test
        pytest.fail(f"py_sod_metrics (pysodmetrics) is a test dependency: pip install -e '.[test]' ({err})")
    m = sod.WeightedFmeasure(beta=beta2)  # py_sod_metrics' `beta` is used as beta squared
    m.step(pred.astype(np.float64), gt.astype(bool), normalize=False)
    return float(m.get_results()["wfm"])


# ---------------------------------------------------------------------------------------------------------
# weighted F-beta: agreement with py_sod_metrics


def _structured_cases() -> list[tuple[str, np.ndarray, np.ndarray]]:
    h, w = 48, 64
    yy, xx = np.mgrid[:h, :w]
    disc = (yy - 24) ** 2 + (xx - 30) ** 2 <= 12**2
    shifted = (yy - 27) ** 2 + (xx - 34) ** 2 <= 11**2
    ring = ((yy - 24) ** 2 + (xx - 30) ** 2 <= 15**2) & ~disc
    border = np.zeros((h, w), bool)
    border[:10, :20] = True  # touches two image borders: exercises imfilter's zero padding
    border_pred = np.zeros((h, w), bool)
    border_pred[:12, 3:20] = True
    line = np.zeros((h, w), bool)
    line[20, 5:60] = True
    thick_line = np.zeros((h, w), bool)
    thick_line[19:22, 5:60] = True
    soft = np.clip(1.0 - np.sqrt((yy - 24.0) ** 2 + (xx - 30.0) ** 2) / 20.0, 0.0, 1.0)
    two = disc | ((yy - 10) ** 2 + (xx - 55) ** 2 <= 5**2)
    return [
        ("disc_vs_shifted", shifted, disc),
        ("disc_vs_ring", ring, disc),
        ("border_rect", border_pred, border),
        ("line_vs_thick", thick_line, line),
        ("thick_vs_line", line, thick_line),
        ("soft_cone", soft, disc),
        ("empty_pred", np.zeros((h, w), bool), disc),
        ("full_pred", np.ones((h, w), bool), disc),
        ("one_of_two", disc, two),
        ("full_gt", disc, np.ones((h, w), bool)),
    ]


@pytest.mark.parametrize("name,pred,gt", _structured_cases(), ids=[c[0] for c in _structured_cases()])
def test_weighted_fbeta_matches_py_sod_metrics_structured(name, pred, gt):
    ours = weighted_fbeta(pred, gt)
    ref = reference_wfm(pred, gt)
    assert ours == pytest.approx(ref, abs=1e-12)
    if name not in ("full_gt",):
        assert 0.0 <= ours < 1.0  # none of these predictions is perfect


def test_weighted_fbeta_matches_py_sod_metrics_random():
    rng = np.random.default_rng(1234)
    values = []
    for t in range(40):
        h, w = (int(v) for v in rng.integers(4, 70, size=2))
        gt = rng.random((h, w)) < rng.uniform(0.05, 0.6)
        if not gt.any():
            gt[h // 2, w // 2] = True
        if t % 2:
            pred = rng.random((h, w))  # soft maps in [0, 1]
        else:
            pred = (gt & (rng.random((h, w)) < 0.8)) | (rng.random((h, w)) < 0.2)
        beta2 = 0.3 if t % 5 == 0 else 1.0
        ours = weighted_fbeta(pred, gt, beta2=beta2)
        ref = reference_wfm(pred, gt, beta2=beta2)
        assert ours == pytest.approx(ref, abs=1e-12), (t, h, w)
        values.append(ours)
    assert np.std(values) > 0.05  # the cases are genuinely different, not all 0 or all 1


# ---------------------------------------------------------------------------------------------------------
# weighted F-beta: hand-computed cases


def test_fspecial_gaussian_matches_matlab():
    k = fspecial_gaussian(7, 5.0)
    g = np.exp(-np.arange(-3, 4) ** 2 / 50.0)
    assert k.shape == (7, 7)
    assert k.sum() == pytest.approx(1.0, abs=1e-15)
    assert k[3, 3] == pytest.approx(1.0 / g.sum() ** 2, rel=1e-14)
    assert k[0, 0] == pytest.approx(math.exp(-18 / 50) / g.sum() ** 2, rel=1e-14)


def test_weighted_fbeta_hand_false_positive_pixel():
    # GT: one pixel. Prediction: that pixel plus one background pixel 3 px away.
    # E = 0 on GT, so Et = 0 on background (propagated from the GT pixel) and EA = 0; only the false positive
    # costs, weighted by B = 2 - 0.5^(3/5): TPw = 1, FPw = B, R = 1, P = 1 / (1 + B), Q = 2P / (1 + P).
    gt = np.zeros((15, 15), bool)
    gt[7, 7] = True
    pred = gt.copy()
    pred[7, 10] = True
    b = 2.0 - 0.5 ** (3.0 / 5.0)
    p = 1.0 / (EPS + 1.0 + b)
    expected = 2.0 * p / (EPS + 1.0 + p)
    assert expected == pytest.approx(0.598758, abs=1e-6)
    assert weighted_fbeta(pred, gt) == pytest.approx(expected, abs=1e-12)


def test_weighted_fbeta_hand_error_propagates_from_nearest_gt():
    # GT: one interior pixel, prediction 0.5 there and 0 elsewhere. E = 0.5 on GT, 0 on background; the
    # reference copies the GT error to every background pixel (Et), so the Gaussian average EA = 0.5 and the
    # recall is 0.5; FPw = 0, P = 1. Without the propagation EA would be 0.5 * K(centre) and R ~ 0.99.
    gt = np.zeros((15, 15), bool)
    gt[7, 7] = True
    pred = np.where(gt, 0.5, 0.0)
    r = 0.5
    p = 0.5 / (EPS + 0.5)
    assert weighted_fbeta(pred, gt) == pytest.approx(2 * r * p / (EPS + r + p), abs=1e-12)
    assert weighted_fbeta(pred, gt) == pytest.approx(2.0 / 3.0, abs=1e-12)


def test_weighted_fbeta_hand_zero_padding_at_the_border():
    # Same as above with the GT pixel in the corner: imfilter's default zero padding keeps only the 4x4
    # quadrant of the kernel, EA = 0.5 * (s / S)^2 with s, S the 1-D Gaussian sums over 0..3 and -3..3; it is
    # below E = 0.5 so MIN_E_EA = EA. 'replicate' padding would give EA = 0.5 and Q = 2/3 instead.
    gt = np.zeros((15, 15), bool)
    gt[0, 0] = True
    pred = np.where(gt, 0.5, 0.0)
    g = np.exp(-np.arange(-3, 4) ** 2 / 50.0)
    ea = 0.5 * (g[3:].sum() / g.sum()) ** 2
    r = 1.0 - ea
    p = (1.0 - ea) / (EPS + 1.0 - ea)
    expected = 2 * r * p / (EPS + r + p)
    assert expected == pytest.approx(0.909145, abs=1e-6)
    assert weighted_fbeta(pred, gt) == pytest.approx(expected, abs=1e-12)


def test_weighted_fbeta_beta2_weights_precision():
    # Hand case 1 has R = 1 and P < 1: Q = (1 + b2) P / (b2 P + 1) grows as beta2 grows (recall weighs more).
    gt = np.zeros((15, 15), bool)
    gt[7, 7] = True
    pred = gt.copy()
    pred[7, 10] = True
    p = 1.0 / (EPS + 2.0 + 1.0 - 0.5**0.6)
    for b2 in (0.3, 1.0, 4.0):
        assert weighted_fbeta(pred, gt, beta2=b2) == pytest.approx((1 + b2) * p / (EPS + 1 + b2 * p), abs=1e-12)


def test_weighted_fbeta_perfect_and_empty_gt():
    gt = np.zeros((20, 20), bool)
    gt[5:12, 3:9] = True
    assert weighted_fbeta(gt, gt) == pytest.approx(1.0, abs=1e-12)
    assert weighted_fbeta(gt.astype(np.float32), gt.astype(np.uint8)) == pytest.approx(1.0, abs=1e-12)
    assert weighted_fbeta(~gt, gt) < 0.05
    empty = np.zeros((20, 20), bool)
    assert weighted_fbeta(empty, empty) == 0.0  # documented convention (same as py_sod_metrics)
    assert weighted_fbeta(gt, empty) == 0.0
    assert reference_wfm(empty, empty) == 0.0


def test_weighted_fbeta_rejects_bad_input():
    gt = np.zeros((5, 5), bool)
    gt[2, 2] = True
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        weighted_fbeta(np.full((5, 5), 2.0), gt)
    with pytest.raises(ValueError, match="shape"):
        weighted_fbeta(np.zeros((5, 6)), gt)
    with pytest.raises(ValueError, match="bool"):
        weighted_fbeta(np.zeros((5, 5)), gt.astype(np.uint8) * 255)


# ---------------------------------------------------------------------------------------------------------
# per-affordance table


def test_affordance_table_does_not_carry_scores_between_images():
    contain, cut, grasp = AFFORDANCE_ID["contain"], AFFORDANCE_ID["cut"], AFFORDANCE_ID["grasp"]
    h, w = 30, 40
    # image A: cut three quarters missed; image B: no cut in GT (but cut predicted); image C: cut perfect.
    gt_a = np.zeros((h, w), np.uint8)
    gt_a[5:15, 5:25] = cut
    gt_a[20:28, 5:15] = grasp
    pred_a = np.zeros((h, w), np.uint8)
    pred_a[5:15, 5:10] = cut
    pred_a[20:28, 5:15] = grasp
    gt_b = np.zeros((h, w), np.uint8)
    gt_b[10:20, 10:30] = contain
    pred_b = np.zeros((h, w), np.uint8)
    pred_b[0:5, 0:5] = cut  # a cut false positive where GT has no cut: not scored for cut
    pred_b[10:20, 10:20] = contain
    gt_c = np.zeros((h, w), np.uint8)
    gt_c[2:9, 20:35] = cut
    pred_c = gt_c.copy()

    table = affordance_fbeta_table([pred_a, pred_b, pred_c], [gt_a, gt_b, gt_c])
    s_a = weighted_fbeta(pred_a == cut, gt_a == cut)
    s_c = weighted_fbeta(pred_c == cut, gt_c == cut)
    assert 0.2 < s_a < 0.9 and s_c == pytest.approx(1.0, abs=1e-9)
    assert table[cut] == pytest.approx((s_a + s_c) / 2, abs=1e-12)
    # the two classic script bugs would give these instead:
    assert abs(table[cut] - (s_a + s_a + s_c) / 3) > 0.05  # B inherits A's score
    assert abs(table[cut] - (s_a + 0.0 + s_c) / 3) > 0.05  # B scored 0 for an absent class
    assert table[grasp] == pytest.approx(weighted_fbeta(pred_a == grasp, gt_a == grasp), abs=1e-12)
    assert table[grasp] == pytest.approx(1.0, abs=1e-9)
    assert table[contain] == pytest.approx(weighted_fbeta(pred_b == contain, gt_b == contain), abs=1e-12)
    assert table[contain] < 0.9
    assert set(table) == {contain, cut, grasp}  # classes in no GT map are omitted


def test_affordance_table_size_mismatch_raises():
    with pytest.raises(ValueError, match="differ in size"):
        affordance_fbeta_table([np.zeros((4, 4), np.uint8)], [np.ones((4, 5), np.uint8)])
    with pytest.raises(ValueError, match="1 predictions but 2"):
        affordance_fbeta_table([np.zeros((4, 4), np.uint8)], [np.ones((4, 4), np.uint8)] * 2)


# ---------------------------------------------------------------------------------------------------------
# box AP50

BOTTLE, BOWL, CUP = OBJECT_ID["bottle"], OBJECT_ID["bowl"], OBJECT_ID["cup"]


def _det(boxes, scores, labels):
    return (np.array(boxes, float).reshape(-1, 4), np.array(scores, float), np.array(labels, int))


def _gt(boxes, labels):
    return (np.array(boxes, float).reshape(-1, 4), np.array(labels, int))


def test_box_iou_values():
    iou = box_iou(np.array([[0, 0, 10, 10]]), np.array([[0, 0, 10, 5], [5, 5, 15, 15], [20, 20, 30, 30]]))
    np.testing.assert_allclose(iou, [[0.5, 25 / 175, 0.0]], atol=1e-12)


def test_ap_perfect_detections():
    gt = [_gt([[0, 0, 10, 10], [20, 20, 40, 40]], [BOTTLE, BOWL]), _gt([[5, 5, 50, 60]], [BOTTLE])]
    det = [_det([[0, 0, 10, 10], [20, 20, 40, 40]], [0.9, 0.8], [BOTTLE, BOWL]),
           _det([[5, 5, 50, 60]], [0.7], [BOTTLE])]
    assert box_ap50(det, gt) == {BOTTLE: pytest.approx(1.0), BOWL: pytest.approx(1.0)}


def test_ap_false_positive_ranked_first():
    # FP at 0.9 then TP at 0.8: precision [0, 1/2] at recall [0, 1] -> AP = 0.5.
    gt = [_gt([[0, 0, 10, 10]], [BOTTLE])]
    det = [_det([[50, 50, 60, 60], [0, 0, 10, 10]], [0.9, 0.8], [BOTTLE, BOTTLE])]
    assert box_ap50(det, gt)[BOTTLE] == pytest.approx(0.5, abs=1e-12)
    # ranked last instead, the FP costs nothing under all-point interpolation
    det = [_det([[50, 50, 60, 60], [0, 0, 10, 10]], [0.1, 0.8], [BOTTLE, BOTTLE])]
    assert box_ap50(det, gt)[BOTTLE] == pytest.approx(1.0, abs=1e-12)


def test_ap_duplicate_detection_is_a_false_positive():
    # 2 GT; TP(A) 0.9, duplicate of A 0.8, TP(B) 0.7: recall .5 .5 1, precision 1 .5 2/3
    # -> envelope 1, 2/3, 2/3 -> AP = 0.5 * 1 + 0.5 * 2/3.
    gt = [_gt([[0, 0, 10, 10], [30, 30, 50, 50]], [CUP, CUP])]
    det = [_det([[0, 0, 10, 10], [0, 0, 10, 11], [30, 30, 50, 50]], [0.9, 0.8, 0.7], [CUP, CUP, CUP])]
    assert box_ap50(det, gt)[CUP] == pytest.approx(0.5 + 0.5 * 2 / 3, abs=1e-12)


def test_ap_uses_the_monotone_precision_envelope():
    # 3 GT; ranks TP, FP, TP, TP: recall 1/3 1/3 2/3 1, precision 1 1/2 2/3 3/4. All-point interpolation
    # takes precision 3/4 at recall 2/3 (the best at any higher recall): AP = 1/3 + 1/3 * 3/4 + 1/3 * 3/4.
    gt = [_gt([[0, 0, 10, 10], [20, 0, 30, 10], [40, 0, 50, 10]], [BOWL] * 3)]
    det = [_det([[0, 0, 10, 10], [60, 60, 70, 70], [20, 0, 30, 10], [40, 0, 50, 10]], [0.9, 0.8, 0.7, 0.6],
                [BOWL] * 4)]
    assert box_ap50(det, gt)[BOWL] == pytest.approx(1 / 3 + 2 / 3 * 3 / 4, abs=1e-12)


def test_ap_missed_gt_and_cross_image_matching():
    # 2 GT in different images, one detected; the other image has a detection at the first GT's location
    # (it must not match a GT of another image): TP 0.9, FP 0.8 -> recall .5, AP = 0.5.
    gt = [_gt([[0, 0, 10, 10]], [BOTTLE]), _gt([[100, 100, 120, 130]], [BOTTLE])]
    det = [_det([[0, 0, 10, 10]], [0.9], [BOTTLE]), _det([[0, 0, 10, 10]], [0.8], [BOTTLE])]
    assert box_ap50(det, gt)[BOTTLE] == pytest.approx(0.5, abs=1e-12)
    det = [_det([[0, 0, 10, 10]], [0.9], [BOTTLE]), _det(np.zeros((0, 4)), [], [])]
    assert box_ap50(det, gt)[BOTTLE] == pytest.approx(0.5, abs=1e-12)


def test_ap_iou_threshold_labels_and_omitted_classes():
    gt = [_gt([[0, 0, 10, 10]], [BOTTLE]), _gt([[0, 0, 20, 20]], [BOWL])]
    det = [
        _det([[0, 0, 10, 5], [0, 0, 10, 10]], [0.9, 0.95], [BOTTLE, CUP]),  # IoU exactly 0.5; CUP has no GT
        _det([[0, 0, 20, 9.8]], [0.9], [BOWL]),  # IoU 0.49
    ]
    ap = box_ap50(det, gt)
    assert ap == {BOTTLE: pytest.approx(1.0), BOWL: 0.0}  # CUP omitted; a wrong-class box does not match
    assert box_ap50(det, gt, iou_threshold=0.45)[BOWL] == pytest.approx(1.0)
    # a GT class with no detection at all scores 0
    assert box_ap50([_det(np.zeros((0, 4)), [], [])], [_gt([[0, 0, 5, 5]], [CUP])]) == {CUP: 0.0}


def test_ap_length_mismatch_raises():
    with pytest.raises(ValueError, match="one of each per image"):
        box_ap50([], [_gt([[0, 0, 1, 1]], [BOTTLE])])


# ---------------------------------------------------------------------------------------------------------
# table


def test_format_paper_table():
    text = format_paper_table({AFFORDANCE_ID["contain"]: 0.5, AFFORDANCE_ID["grasp"]: 1.0}, {BOTTLE: 0.75})
    lines = text.splitlines()
    assert "| contain | 50.00 |" in lines
    assert "| grasp | 100.00 |" in lines
    assert "| cut | n/a |" in lines
    assert "| w-grasp | n/a |" in lines
    assert "| **Average** | **75.00** |" in lines
    assert "| bottle | 75.00 |" in lines
    assert "| bowl | n/a |" in lines
    assert "| **mAP** | **75.00** |" in lines
    aff_rows = [ln for ln in lines[: lines.index("")] if ln.startswith("| ") and "Affordance" not in ln]
    assert len(aff_rows) == 10  # 9 affordances + average
    assert lines[0].startswith("| Affordance |")
