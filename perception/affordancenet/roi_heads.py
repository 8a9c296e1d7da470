"""Detection and affordance branches on RoIAlign 7x7 features (torchvision ``RoIHeads`` + what the paper adds).

Reused from torchvision: proposal matching (IoU >= 0.5 positive), balanced RoI sampling, box coding,
``MultiScaleRoIAlign``, ``batched_nms``. Added: the affordance branch and its per-pixel softmax loss on positive
RoIs, robust-resized mask targets, the Fast R-CNN loss with a configurable smooth-L1 transition (torchvision's
``fastrcnn_loss`` fixes it at 1/9), and the paper's detection selection (score >= 0.9, else the single best
detection).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
from torchvision.models.detection.roi_heads import RoIHeads
from torchvision.ops import boxes as box_ops

from .config import AffordanceNetConfig
from .heads import AffordanceHead
from .mask_targets import build_mask_targets
from .poolers import build_roi_pool


MASK_ROI_SAMPLING = ("per_object", "random")


def fastrcnn_loss(class_logits: Tensor, box_regression: Tensor, labels: list[Tensor],
                  regression_targets: list[Tensor], beta: float) -> tuple[Tensor, Tensor]:
    """Softmax cross-entropy over all sampled RoIs, and smooth-L1 (transition ``beta``) of the positives' boxes
    for their ground-truth class, summed and divided by the number of sampled RoIs (as torchvision's and
    py-faster-rcnn's).

    Args:
        class_logits: (N, K) for N sampled RoIs of all images; box_regression: (N, 4K) encoded deltas.
        labels, regression_targets: per image (N_i,) class ids and (N_i, 4) encoded targets.
    """
    labels_all = torch.cat(labels, dim=0)
    targets_all = torch.cat(regression_targets, dim=0)
    loss_cls = F.cross_entropy(class_logits, labels_all)
    pos = torch.where(labels_all > 0)[0]
    deltas = box_regression.reshape(class_logits.shape[0], -1, 4)[pos, labels_all[pos]]
    loss_box = F.smooth_l1_loss(deltas, targets_all[pos], beta=beta, reduction="sum") / labels_all.numel()
    return loss_cls, loss_box


def sample_mask_rois(matched_gt: Tensor, max_rois: int, mode: str = "per_object") -> Tensor:
    """Indices into ``matched_gt`` (the gt object of each positive RoI) of the RoIs that train the mask branch.

    ``max_rois <= 0`` keeps all. ``"random"`` draws ``max_rois`` uniformly. ``"per_object"`` shuffles, then takes
    one RoI of every object before a second of any: a thin knife with 2 positives among a bowl's 10 still gets
    its mask trained in every image, which uniform drawing misses most of the time.
    """
    if mode not in MASK_ROI_SAMPLING:
        raise ValueError(f"mask_roi_sampling must be one of {MASK_ROI_SAMPLING}, got {mode!r}")
    n = int(matched_gt.numel())
    perm = torch.randperm(n, device=matched_gt.device)
    if max_rois <= 0 or n <= max_rois:
        return perm
    if mode == "random":
        return perm[:max_rois]
    shuffled = matched_gt[perm]
    # rank of each RoI among the earlier (shuffled) RoIs of its object: 0 for the first of every object, ...
    rank = torch.zeros(n, dtype=torch.long, device=matched_gt.device)
    for obj in torch.unique(shuffled):
        where = torch.nonzero(shuffled == obj).flatten()
        rank[where] = torch.arange(where.numel(), device=matched_gt.device)
    order = torch.sort(rank, stable=True).indices
    return perm[order[:max_rois]]


class AffordanceRoIHeads(RoIHeads):
    """Two-FC detection branch (11 classes, per-class boxes) and conv-deconv affordance branch.

    ``forward(features, proposals, image_shapes, targets, original_image_sizes)``:
      * features: {"0": (B, C, H/16, W/16)}; proposals: B x (P_i, 4) in network-input pixels;
      * image_shapes: B network-input (h, w); original_image_sizes: B (H, W) of the images before resizing;
      * targets (training): dicts with ``boxes`` (G, 4) network-input px, ``labels`` (G,), and
        ``affordance_map`` (H, W) uint8 / optional ``instance_masks`` (H, W) uint8 at original resolution.
    Returns (detections, losses). In eval each detection dict has ``boxes`` (N, 4) network-input px,
    ``labels`` (N,), ``scores`` (N,), ``affordance_logits`` (N, A, 244, 244); with ``return_all_detections``
    also ``all_boxes`` (M, 4), ``all_scores`` (M,), ``all_labels`` (M,): every post-NMS detection, for AP.
    """

    def __init__(self, cfg: AffordanceNetConfig, in_channels: int) -> None:
        pool = build_roi_pool(cfg)
        box_head = TwoMLPHead(in_channels * cfg.roi_size**2, cfg.fc_dim)
        box_predictor = FastRCNNPredictor(cfg.fc_dim, cfg.num_object_classes)
        super().__init__(
            box_roi_pool=pool,
            box_head=box_head,
            box_predictor=box_predictor,
            fg_iou_thresh=cfg.roi_fg_iou,
            bg_iou_thresh=cfg.roi_bg_iou,
            batch_size_per_image=cfg.roi_batch_size,
            positive_fraction=cfg.roi_positive_fraction,
            bbox_reg_weights=cfg.box_coder_weights,
            score_thresh=cfg.score_thresh,
            nms_thresh=cfg.nms_thresh,
            detections_per_img=cfg.detections_per_img,
        )
        self.cfg = cfg
        # the original uses a second, identical RoIAlign ("roi_pool5_2") on the positive RoIs only
        self.mask_roi_pool = build_roi_pool(cfg)
        self.affordance_head = AffordanceHead(
            in_channels,
            cfg.mask_conv_channels,
            cfg.mask_deconv_channels,
            cfg.mask_convs_per_stage,
            cfg.num_affordances,
            roi_context=cfg.mask_roi_context,
            num_classes=cfg.num_object_classes if cfg.mask_class_conditioning else 0,
            deconv_groups=cfg.mask_deconv_groups,
            deconvs=cfg.mask_deconvs,
        )

    # ------------------------------------------------------------------ training
    def affordance_loss(
        self,
        features: dict[str, Tensor],
        proposals: list[Tensor],
        matched_idxs: list[Tensor],
        labels: list[Tensor],
        image_shapes: list[tuple[int, int]],
        original_image_sizes: list[tuple[int, int]],
        targets: list[dict[str, Tensor]],
    ) -> Tensor:
        """Per-pixel softmax cross-entropy over positive RoIs; pixels marked ignore (255) do not count."""
        cfg = self.cfg
        pos_props, pos_classes, mask_targets = [], [], []
        for props, idx, lab, shape, orig, tgt in zip(
            proposals, matched_idxs, labels, image_shapes, original_image_sizes, targets
        ):
            pos = torch.where(lab > 0)[0]
            pos = pos[sample_mask_rois(idx[pos], cfg.max_mask_rois_per_image, cfg.mask_roi_sampling)]
            pos_props.append(props[pos])
            pos_classes.append(lab[pos])  # the matched gt object's class (teacher forcing for the class FiLM)
            if pos.numel() == 0:
                mask_targets.append(np.empty((0, cfg.mask_size, cfg.mask_size), np.uint8))
                continue
            # RoIs and gt boxes back to the original image frame, where the label maps live
            scale = torch.tensor(
                [orig[1] / shape[1], orig[0] / shape[0]] * 2, dtype=props.dtype, device=props.device
            )
            inst = tgt.get("instance_masks")
            mask_targets.append(
                build_mask_targets(
                    (props[pos].detach() * scale).cpu().numpy(),
                    (tgt["boxes"] * scale).cpu().numpy(),
                    idx[pos].cpu().numpy(),
                    tgt["affordance_map"].cpu().numpy(),
                    None if inst is None else inst.cpu().numpy(),
                    size=cfg.mask_size,
                    alpha=cfg.robust_alpha,
                    ignore_index=cfg.ignore_index,
                    outside_gt_ignored=cfg.mask_outside_gt_ignored,
                )
            )
        roi_feats = self.mask_roi_pool(features, pos_props, image_shapes)
        logits = self.affordance_head(roi_feats, torch.cat(pos_classes))
        target = torch.from_numpy(np.concatenate(mask_targets)).to(logits.device).long()
        if target.numel() == 0 or bool((target == cfg.ignore_index).all()):
            return logits.sum() * 0.0  # no positive RoI / nothing to learn: zero loss, graph kept
        return F.cross_entropy(logits, target, ignore_index=cfg.ignore_index)

    # ------------------------------------------------------------------ inference
    def select_detections(
        self,
        class_logits: Tensor,
        box_regression: Tensor,
        proposals: list[Tensor],
        image_shapes: list[tuple[int, int]],
        ranked: list[tuple[Tensor, Tensor, Tensor]] | None = None,
        ensure_classes: Sequence[int] = (),
    ) -> tuple[list[Tensor], list[Tensor], list[Tensor]]:
        """Per-class decode and NMS (torchvision), then keep score >= keep_score or else the top-1.

        ``ensure_classes`` (not in the paper; empty by default): for each listed class that the selection lacks,
        also keep that class's best post-NMS detection. A robot told which object to use looks for the best
        candidate of that class even when it scores below the 0.9 threshold.

        The fallback takes the best (class, box) over all proposals, so an image with proposals always yields
        one detection unless even that scores below ``fallback_min_score`` (original demo: 0.001).

        If ``ranked`` is a list, it receives per image ``(boxes, scores, labels)`` of every post-NMS detection
        (score >= ``score_thresh``, at most ``detections_per_img``, score-descending) before the 0.9 / top-1
        selection: the ranked list that box AP needs. When that list is empty but the fallback produced a
        detection, the fallback detection is the list, so it always contains the selected detections.
        """
        cfg = self.cfg
        boxes, scores, labels = self.postprocess_detections(class_logits, box_regression, proposals, image_shapes)
        all_dets = list(zip(boxes, scores, labels))
        raw_boxes = self.box_coder.decode(box_regression, proposals)
        raw_scores = F.softmax(class_logits, -1).split([len(p) for p in proposals])
        raw_boxes = raw_boxes.split([len(p) for p in proposals])
        out_b, out_s, out_l = [], [], []
        for b, s, l, rb, rs, shape in zip(boxes, scores, labels, raw_boxes, raw_scores, image_shapes):
            ba, sa, la = b, s, l
            keep = s >= cfg.keep_score
            if bool(keep.any()):
                b, s, l = b[keep], s[keep], l[keep]
            elif s.numel() > 0:
                b, s, l = b[:1], s[:1], l[:1]  # postprocess_detections sorts by score
            elif rs.numel() > 0:
                fg = rs[:, 1:]
                flat = int(fg.argmax())
                i, c = divmod(flat, fg.shape[1])
                b = box_ops.clip_boxes_to_image(rb[i, c + 1][None], shape)
                s, l = fg[i, c][None], torch.tensor([c + 1], device=fg.device)
            for c in ensure_classes:
                if not bool((l == c).any()) and bool((la == c).any()):
                    best = int(torch.nonzero(la == c)[0])  # postprocess_detections sorts by score
                    b, s, l = torch.cat([b, ba[best][None]]), torch.cat([s, sa[best][None]]), torch.cat([l, la[best][None]])
            keep = s >= cfg.fallback_min_score
            out_b.append(b[keep]), out_s.append(s[keep]), out_l.append(l[keep])
        if ranked is not None:
            for (ab, as_, al), b, s, l in zip(all_dets, out_b, out_s, out_l):
                ranked.append((ab, as_, al) if as_.numel() > 0 else (b, s, l))
        return out_b, out_s, out_l

    # ------------------------------------------------------------------ forward
    def forward(  # type: ignore[override]
        self,
        features: dict[str, Tensor],
        proposals: list[Tensor],
        image_shapes: list[tuple[int, int]],
        targets: list[dict[str, Tensor]] | None = None,
        original_image_sizes: list[tuple[int, int]] | None = None,
        return_all_detections: bool = False,
        ensure_classes: Sequence[int] = (),
    ) -> tuple[list[dict[str, Tensor]], dict[str, Tensor]]:
        if self.training:
            if targets is None or original_image_sizes is None:
                raise ValueError("training needs targets and original_image_sizes")
            proposals, matched_idxs, labels, regression_targets = self.select_training_samples(proposals, targets)
        box_feats = self.box_head(self.box_roi_pool(features, proposals, image_shapes))
        class_logits, box_regression = self.box_predictor(box_feats)

        if self.training:
            loss_cls, loss_box = fastrcnn_loss(class_logits, box_regression, labels, regression_targets,
                                               self.cfg.box_loss_beta)
            loss_aff = self.affordance_loss(
                features, proposals, matched_idxs, labels, image_shapes, original_image_sizes, targets
            )
            return [], {"loss_cls": loss_cls, "loss_box": loss_box, "loss_aff": loss_aff}

        ranked: list[tuple[Tensor, Tensor, Tensor]] | None = [] if return_all_detections else None
        boxes, scores, labels = self.select_detections(class_logits, box_regression, proposals, image_shapes, ranked,
                                                       ensure_classes)
        logits = self.affordance_head(self.mask_roi_pool(features, boxes, image_shapes), torch.cat(labels))
        per_image = logits.split([len(b) for b in boxes])
        result = [
            {"boxes": b, "labels": l, "scores": s, "affordance_logits": m}
            for b, l, s, m in zip(boxes, labels, scores, per_image)
        ]
        if ranked is not None:  # boxes/scores/labels only: the affordance branch still runs on the selected ones
            for r, (ab, as_, al) in zip(result, ranked):
                r.update(all_boxes=ab, all_scores=as_, all_labels=al)
        return result, {}
