"""Evaluation metrics of the AffordanceNet paper: weighted F-beta per affordance, box AP at IoU 0.5, tables.

``weighted_fbeta`` follows the MATLAB reference ``WFb.m`` of Margolin, Zelnik-Manor and Tal, "How to Evaluate
Foreground Maps?" (CVPR 2014) line by line; the MATLAB statements are quoted beside their translation.
numpy + scipy only (no torch).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.ndimage import correlate, distance_transform_edt

from scenes.iit_aff import AFFORDANCES, NUM_AFFORDANCES, OBJECT_CLASSES

EPS = np.spacing(1.0)  # MATLAB's eps = 2.220446049250313e-16


def fspecial_gaussian(size: int = 7, sigma: float = 5.0) -> np.ndarray:
    """MATLAB ``fspecial('gaussian', size, sigma)``: a normalised (size x size) Gaussian kernel."""
    half = (size - 1) / 2.0
    y, x = np.mgrid[-half : half + 1, -half : half + 1]
    h = np.exp(-(x * x + y * y) / (2.0 * sigma * sigma))
    h[h < np.finfo(h.dtype).eps * h.max()] = 0.0
    return h / h.sum()


_KERNEL = fspecial_gaussian(7, 5.0)


def weighted_fbeta(pred: np.ndarray, gt: np.ndarray, beta2: float = 1.0) -> float:
    """Weighted F-beta measure F_beta^w of a foreground map ``pred`` against the binary ``gt``.

    Args:
        pred: (H, W) bool mask or float map with values in [0, 1] (used as is; no min-max normalisation).
        gt: (H, W) bool mask (an integer 0/1 array is accepted too).
        beta2: beta squared (the reference's ``Beta2``; 1 gives F1).

    Returns:
        F_beta^w in [0, 1]. Empty ``gt`` (no foreground pixel) returns 0.0, the convention of
        ``py_sod_metrics.WeightedFmeasure``; the MATLAB reference is undefined there (``bwdist`` of an empty
        image has no nearest pixel and the recall is the mean of an empty set). Callers that average over
        images should skip such images, as :func:`affordance_fbeta_table` does.

    Notes:
        ``imfilter(Et, K)`` in the reference uses MATLAB's default boundary option, zero padding (not
        'replicate'), and correlation; both are reproduced here. Where a background pixel has several equally
        near GT pixels, scipy's ``distance_transform_edt`` may pick a different one than MATLAB's ``bwdist``;
        this only matters when those GT pixels carry different errors.
    """
    pred = np.asarray(pred)
    gt = np.asarray(gt)
    if pred.shape != gt.shape or pred.ndim != 2:
        raise ValueError(f"weighted_fbeta: pred {pred.shape} and gt {gt.shape} must be equal 2-D shapes")
    if gt.dtype != bool:
        if gt.size and not np.all((gt == 0) | (gt == 1)):
            raise ValueError("weighted_fbeta: gt must be a bool mask (or 0/1); threshold it first")
        gt = gt.astype(bool)
    fg = pred.astype(np.float64)
    if fg.size and (not np.all(np.isfinite(fg)) or fg.min() < 0.0 or fg.max() > 1.0):
        raise ValueError("weighted_fbeta: pred must lie in [0, 1] (the reference errors otherwise); "
                         "scale or threshold it first")
    if beta2 <= 0:
        raise ValueError(f"weighted_fbeta: beta2 must be positive, got {beta2}")
    if not gt.any():
        return 0.0

    d_gt = gt.astype(np.float64)  # dGT = double(GT);
    e = np.abs(fg - d_gt)  # E = abs(FG-dGT);
    # [Dst,IDXT] = bwdist(dGT);  distance to, and index of, the nearest foreground (non-zero) GT pixel.
    dst, idxt = distance_transform_edt(~gt, return_indices=True)
    bg = ~gt
    et = e.copy()  # Et = E;
    et[bg] = e[idxt[0][bg], idxt[1][bg]]  # Et(~GT)=Et(IDXT(~GT));
    ea = correlate(et, _KERNEL, mode="constant", cval=0.0)  # EA = imfilter(Et,K);  K = fspecial('gaussian',7,5)
    min_e_ea = e.copy()  # MIN_E_EA = E;
    sel = gt & (ea < e)
    min_e_ea[sel] = ea[sel]  # MIN_E_EA(GT & EA<E) = EA(GT & EA<E);
    b = np.ones_like(e)  # B = ones(size(GT));
    b[bg] = 2.0 - 1.0 * np.exp(np.log(1.0 - 0.5) / 5.0 * dst[bg])  # B(~GT)=2-1*exp(log(1-0.5)/5.*Dst(~GT));
    ew = min_e_ea * b  # Ew = MIN_E_EA.*B;
    tpw = d_gt.sum() - ew[gt].sum()  # TPw = sum(dGT(:)) - sum(sum(Ew(GT)));
    fpw = ew[bg].sum()  # FPw = sum(sum(Ew(~GT)));
    r = 1.0 - ew[gt].mean()  # R = 1- mean2(Ew(GT));
    p = tpw / (EPS + tpw + fpw)  # P = TPw./(eps+TPw+FPw);
    q = (1.0 + beta2) * (r * p) / (EPS + r + beta2 * p)  # Q = (1+Beta2)*(R*P)./(eps+R+(Beta2.*P));
    return float(q)


def affordance_fbeta_table(preds: Sequence[np.ndarray], gts: Sequence[np.ndarray],
                           beta2: float = 1.0) -> dict[int, float]:
    """Per affordance class 1..9: the mean F_beta^w over the images whose GT map contains that class.

    Each image is scored on the binary masks ``pred == k`` vs ``gt == k``. An image whose GT lacks class k does
    not contribute to class k at all (neither a score carried over from an earlier image nor a zero), so a
    prediction of k there is not penalised here. Classes absent from every GT map are left out of the result.
    """
    if len(preds) != len(gts):
        raise ValueError(f"affordance_fbeta_table: {len(preds)} predictions but {len(gts)} ground-truth maps")
    scores: dict[int, list[float]] = {k: [] for k in range(1, NUM_AFFORDANCES)}
    for i, (pred, gt) in enumerate(zip(preds, gts)):
        pred = np.asarray(pred)
        gt = np.asarray(gt)
        if pred.shape != gt.shape:
            raise ValueError(f"affordance_fbeta_table: image {i}: prediction {pred.shape} and ground truth "
                             f"{gt.shape} differ in size; paste predictions back to the image size first")
        for k in np.unique(gt).tolist():
            if 1 <= k < NUM_AFFORDANCES:
                scores[k].append(weighted_fbeta(pred == k, gt == k, beta2))
    return {k: float(np.mean(v)) for k, v in scores.items() if v}


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU matrix (len(a), len(b)) of x1,y1,x2,y2 boxes in continuous coordinates (area = (x2-x1)*(y2-y1))."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    iw = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    ih = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    inter = iw * ih
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def voc_ap(recall: np.ndarray, precision: np.ndarray) -> float:
    """VOC all-point interpolated AP (VOC2010+): area under the monotone precision envelope."""
    mrec = np.concatenate(([0.0], recall, [1.0]))
    mpre = np.concatenate(([0.0], precision, [0.0]))
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    i = np.nonzero(mrec[1:] != mrec[:-1])[0]
    return float(np.sum((mrec[i + 1] - mrec[i]) * mpre[i + 1]))


def box_ap50(detections: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]],
             ground_truth: Sequence[tuple[np.ndarray, np.ndarray]],
             iou_threshold: float = 0.5) -> dict[int, float]:
    """Per-class average precision at IoU >= ``iou_threshold`` (VOC all-point interpolation).

    Args:
        detections: per image ``(boxes (M, 4), scores (M,), labels (M,))``.
        ground_truth: per image ``(boxes (N, 4), labels (N,))``.

    Returns:
        {class id: AP} for every class with at least one GT box (AP 0.0 when it has no detection); classes
        without GT are omitted.

    Matching follows the VOC devkit: detections of a class, over all images, are taken in descending score
    (ties keep input order); each is compared with the GT boxes of its class in its image and assigned the one
    of highest IoU; it is a true positive when that IoU reaches the threshold and that GT is still unmatched,
    otherwise a false positive (duplicates included). Boxes are continuous coordinates (no +1 pixel as in
    py-faster-rcnn's voc_eval), and the threshold is inclusive.
    """
    if len(detections) != len(ground_truth):
        raise ValueError(f"box_ap50: {len(detections)} detection entries but {len(ground_truth)} ground-truth "
                         "entries; give one of each per image")
    gts = []
    for i, (g_boxes, g_labels) in enumerate(ground_truth):
        g_boxes = np.asarray(g_boxes, dtype=np.float64).reshape(-1, 4)
        g_labels = np.asarray(g_labels, dtype=np.int64).reshape(-1)
        if len(g_boxes) != len(g_labels):
            raise ValueError(f"box_ap50: image {i}: {len(g_boxes)} GT boxes but {len(g_labels)} labels")
        gts.append((g_boxes, g_labels))
    dets = []
    for i, (d_boxes, d_scores, d_labels) in enumerate(detections):
        d_boxes = np.asarray(d_boxes, dtype=np.float64).reshape(-1, 4)
        d_scores = np.asarray(d_scores, dtype=np.float64).reshape(-1)
        d_labels = np.asarray(d_labels, dtype=np.int64).reshape(-1)
        if not (len(d_boxes) == len(d_scores) == len(d_labels)):
            raise ValueError(f"box_ap50: image {i}: {len(d_boxes)} boxes, {len(d_scores)} scores and "
                             f"{len(d_labels)} labels; they must have the same length")
        dets.append((d_boxes, d_scores, d_labels))

    classes = sorted({int(c) for _, g_labels in gts for c in g_labels.tolist()})
    result: dict[int, float] = {}
    for c in classes:
        gt_c = [g_boxes[g_labels == c] for g_boxes, g_labels in gts]
        n_pos = sum(len(g) for g in gt_c)
        img_idx, scores, boxes = [], [], []
        for i, (d_boxes, d_scores, d_labels) in enumerate(dets):
            m = d_labels == c
            img_idx.extend([i] * int(m.sum()))
            scores.append(d_scores[m])
            boxes.append(d_boxes[m])
        if not img_idx:
            result[c] = 0.0
            continue
        scores_all = np.concatenate(scores)
        boxes_all = np.concatenate(boxes)
        order = np.argsort(-scores_all, kind="stable")
        matched = [np.zeros(len(g), dtype=bool) for g in gt_c]
        tp = np.zeros(len(order))
        fp = np.zeros(len(order))
        for rank, d in enumerate(order):
            i = img_idx[d]
            if len(gt_c[i]) == 0:
                fp[rank] = 1
                continue
            ious = box_iou(boxes_all[d], gt_c[i])[0]
            j = int(np.argmax(ious))
            if ious[j] >= iou_threshold and not matched[i][j]:
                matched[i][j] = True
                tp[rank] = 1
            else:
                fp[rank] = 1
        ctp = np.cumsum(tp)
        cfp = np.cumsum(fp)
        recall = ctp / n_pos
        precision = ctp / np.maximum(ctp + cfp, np.finfo(np.float64).eps)
        result[c] = voc_ap(recall, precision)
    return result


def format_paper_table(fbeta: dict[int, float], ap50: dict[int, float]) -> str:
    """Markdown tables shaped like AffordanceNet's Table I (F_beta^w per affordance, in %) plus AP50 per object.

    Classes missing from a dict are shown as "n/a" and left out of the average.
    """

    def cell(v: float | None) -> str:
        return "n/a" if v is None else f"{100.0 * v:.2f}"

    def mean(values: list[float]) -> float | None:
        return float(np.mean(values)) if values else None

    lines = ["| Affordance | F_beta^w (%) |", "|---|---:|"]
    for k in range(1, len(AFFORDANCES)):
        lines.append(f"| {AFFORDANCES[k]} | {cell(fbeta.get(k))} |")
    lines.append(f"| **Average** | **{cell(mean([fbeta[k] for k in fbeta if 1 <= k < len(AFFORDANCES)]))}** |")
    lines += ["", "| Object | AP50 (%) |", "|---|---:|"]
    for c in range(1, len(OBJECT_CLASSES)):
        lines.append(f"| {OBJECT_CLASSES[c]} | {cell(ap50.get(c))} |")
    lines.append(f"| **mAP** | **{cell(mean([ap50[c] for c in ap50 if 1 <= c < len(OBJECT_CLASSES)]))}** |")
    return "\n".join(lines) + "\n"
