"""AffordanceNet (Do, Nguyen, Reid, ICRA 2018) assembled like torchvision's ``GeneralizedRCNN``.

    images -> GeneralizedRCNNTransform (normalise, resize shorter side to cfg.min_size)
           -> backbone (stride 16) -> RPN (15 anchors) -> AffordanceRoIHeads (RoIAlign 7x7:
              detection branch + affordance branch 7 -> 30 -> 122 -> 244)

Training returns the weighted multi-task loss terms; eval returns, per image, boxes in original-image pixels,
labels, scores and 244x244 affordance id maps per detection (``paste_affordance_masks`` brings them to full
resolution).
"""

from __future__ import annotations

from collections import OrderedDict

import torch
from torch import Tensor, nn
from torchvision.models.detection.transform import GeneralizedRCNNTransform, resize_boxes

from .backbone import build_backbone
from .config import AffordanceNetConfig
from .roi_heads import AffordanceRoIHeads
from .rpn import build_rpn

LOSS_KEYS: tuple[str, ...] = ("loss_rpn_cls", "loss_rpn_box", "loss_cls", "loss_box", "loss_aff")


class AffordanceNet(nn.Module):
    """The whole network.

    ``forward(images, targets=None)``:
      * images: list of (3, H, W) float tensors in [0, 1], RGB;
      * targets (training only): list of dicts with ``boxes`` (G, 4) float xyxy pixels, ``labels`` (G,) int64
        object ids 1..10, ``affordance_map`` (H, W) uint8 affordance ids, optional ``instance_masks`` (H, W)
        uint8 (i + 1 on the pixels of box i).
    Training returns ``{loss_rpn_cls, loss_rpn_box, loss_cls, loss_box, loss_aff, loss}`` where ``loss`` is the
    weighted sum; eval returns per image ``boxes`` (N, 4) original pixels, ``labels`` (N,), ``scores`` (N,),
    ``affordance_labels`` (N, 244, 244) uint8 (argmax of the per-pixel softmax). With
    ``return_all_detections=True`` (eval only) each dict also has ``all_boxes`` (M, 4), ``all_labels`` (M,) and
    ``all_scores`` (M,): every post-NMS detection before the score >= 0.9 / top-1 selection (for box AP).
    """

    def __init__(self, cfg: AffordanceNetConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.transform = GeneralizedRCNNTransform(
            cfg.min_size, cfg.max_size, list(cfg.image_mean), list(cfg.image_std), size_divisible=32
        )
        self.backbone = build_backbone(cfg)
        self.rpn = build_rpn(cfg, self.backbone.out_channels)
        self.roi_heads = AffordanceRoIHeads(cfg, self.backbone.out_channels)

    def weighted_loss(self, losses: dict[str, Tensor]) -> Tensor:
        """L = w_rpn_cls L_rpn_cls + w_rpn_box L_rpn_box + w_cls L_cls + w_box L_loc + w_aff L_aff."""
        c = self.cfg
        weights = dict(zip(LOSS_KEYS, (c.w_rpn_cls, c.w_rpn_box, c.w_cls, c.w_box, c.w_aff)))
        return sum(weights[k] * losses[k] for k in LOSS_KEYS)

    def forward(
        self,
        images: list[Tensor],
        targets: list[dict[str, Tensor]] | None = None,
        return_all_detections: bool = False,
        ensure_classes: tuple[int, ...] = (),
    ) -> dict[str, Tensor] | list[dict[str, Tensor]]:
        if self.training and targets is None:
            raise ValueError("AffordanceNet in training mode needs targets")
        original_sizes = [(int(im.shape[-2]), int(im.shape[-1])) for im in images]
        image_list, targets = self.transform(images, targets)
        features = OrderedDict([("0", self.backbone(image_list.tensors))])
        proposals, rpn_losses = self.rpn(image_list, features, targets)
        detections, roi_losses = self.roi_heads(
            features, proposals, image_list.image_sizes, targets, original_sizes, return_all_detections,
            ensure_classes,
        )
        if self.training:
            losses = {
                "loss_rpn_cls": rpn_losses["loss_objectness"],
                "loss_rpn_box": rpn_losses["loss_rpn_box_reg"],
                **roi_losses,
            }
            losses["loss"] = self.weighted_loss(losses)
            return losses
        out = []
        for det, net_size, orig in zip(detections, image_list.image_sizes, original_sizes):
            logits = det["affordance_logits"]
            o = {
                "boxes": resize_boxes(det["boxes"], net_size, orig),
                "labels": det["labels"],
                "scores": det["scores"],
                "affordance_labels": logits.argmax(1).to(torch.uint8),
            }
            if "all_boxes" in det:
                o.update(
                    all_boxes=resize_boxes(det["all_boxes"], net_size, orig),
                    all_labels=det["all_labels"],
                    all_scores=det["all_scores"],
                )
            out.append(o)
        return out
