"""Backbones at stride 16, trained from scratch (no pretrained weights anywhere)."""

from __future__ import annotations

import torch
from torch import nn
from torchvision.models import resnet18, vgg16

from .config import AffordanceNetConfig


class Backbone(nn.Module):
    """Wraps a feature extractor: (B, 3, H, W) normalised image -> (B, C, ceil(H/16), ceil(W/16)) features.

    ``out_channels`` is C (torchvision's detection heads read it).
    """

    def __init__(self, body: nn.Module, out_channels: int) -> None:
        super().__init__()
        self.body = body
        self.out_channels = out_channels

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.body(x)


def _group_norm(num_channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(min(32, num_channels), num_channels)


def build_backbone(cfg: AffordanceNetConfig) -> Backbone:
    """``vgg16``: conv1_1 .. conv5_3 + ReLU (pool5 dropped), 512 ch, as in the paper.
    ``resnet18_c4``: conv1 .. layer3 (C4), 256 ch; GroupNorm by default so batches of 1-2 images train well.
    """
    if cfg.backbone == "vgg16":
        features = vgg16(weights=None).features
        return Backbone(features[:30], 512)  # index 29 = relu5_3, index 30 = pool5
    if cfg.backbone == "resnet18_c4":
        if cfg.backbone_norm not in ("group", "batch"):
            raise ValueError(f"backbone_norm must be 'group' or 'batch', got {cfg.backbone_norm!r}")
        norm = _group_norm if cfg.backbone_norm == "group" else nn.BatchNorm2d
        r = resnet18(weights=None, norm_layer=norm)
        body = nn.Sequential(r.conv1, r.bn1, r.relu, r.maxpool, r.layer1, r.layer2, r.layer3)
        return Backbone(body, 256)
    raise ValueError(f"unknown backbone {cfg.backbone!r}; choose 'vgg16' or 'resnet18_c4'")
