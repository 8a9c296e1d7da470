"""Region proposal network: torchvision's RPN on one stride-16 feature map with 15 anchors per location."""

from __future__ import annotations

from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.rpn import RegionProposalNetwork, RPNHead

from .config import AffordanceNetConfig


def build_anchor_generator(cfg: AffordanceNetConfig) -> AnchorGenerator:
    """5 sizes (32..512 px, the original's base 16 x scales 2..32) x 3 ratios on a single feature map."""
    return AnchorGenerator(sizes=(tuple(cfg.anchor_sizes),), aspect_ratios=(tuple(cfg.anchor_ratios),))


def build_rpn(cfg: AffordanceNetConfig, in_channels: int) -> RegionProposalNetwork:
    """RPN with a 3x3 conv of the backbone's width, objectness and 4-d box deltas per anchor."""
    anchors = build_anchor_generator(cfg)
    head = RPNHead(in_channels, anchors.num_anchors_per_location()[0])
    return RegionProposalNetwork(
        anchors,
        head,
        fg_iou_thresh=cfg.rpn_fg_iou,
        bg_iou_thresh=cfg.rpn_bg_iou,
        batch_size_per_image=cfg.rpn_batch_size,
        positive_fraction=cfg.rpn_positive_fraction,
        pre_nms_top_n={"training": cfg.rpn_pre_nms_train, "testing": cfg.rpn_pre_nms_test},
        post_nms_top_n={"training": cfg.rpn_post_nms_train, "testing": cfg.rpn_post_nms_test},
        nms_thresh=cfg.rpn_nms,
    )
