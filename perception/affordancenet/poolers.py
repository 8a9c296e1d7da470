"""RoIAlign 7x7 on the stride-16 feature map, with the bin reduction each configuration asks for.

torchvision's ``MultiScaleRoIAlign`` averages ``sampling_ratio`` x ``sampling_ratio`` bilinear samples per bin.
The paper's RoIAlign (Sec. III-B, after Mask R-CNN) takes the maximum of the four samples of each bin instead.
Both sample the same points: RoIAlign at ``sampling_ratio`` times the output size with one sample per sub-bin
puts a sample at each sub-bin's centre, which is where the averaging RoIAlign puts its
``sampling_ratio`` x ``sampling_ratio`` samples of the enclosing bin; a ``sampling_ratio`` x ``sampling_ratio``
max pool then reduces them.
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn
from torchvision.ops import MultiScaleRoIAlign

from .config import AffordanceNetConfig

BIN_REDUCTIONS = ("average", "max")


class MaxSampleRoIAlign(nn.Module):
    """RoIAlign whose bins take the maximum of their ``samples`` x ``samples`` bilinear samples.

    Same call as ``MultiScaleRoIAlign``: ``(features, boxes, image_shapes)`` -> (R, C, output_size, output_size).
    """

    def __init__(self, featmap_names: list[str], output_size: int, samples: int) -> None:
        super().__init__()
        if samples < 1:
            raise ValueError(f"samples per bin side must be >= 1, got {samples}")
        self.samples = samples
        self.align = MultiScaleRoIAlign(featmap_names=featmap_names, output_size=output_size * samples,
                                        sampling_ratio=1)

    def forward(self, features: dict[str, Tensor], boxes: list[Tensor], image_shapes: list[tuple[int, int]]) -> Tensor:
        return F.max_pool2d(self.align(features, boxes, image_shapes), self.samples)


def build_roi_pool(cfg: AffordanceNetConfig) -> nn.Module:
    """The RoI pooler of ``cfg``: ``roi_size`` bins per side, ``roi_sampling_ratio`` samples per bin side."""
    if cfg.roi_bin_reduction == "average":
        return MultiScaleRoIAlign(featmap_names=["0"], output_size=cfg.roi_size, sampling_ratio=cfg.roi_sampling_ratio)
    if cfg.roi_bin_reduction == "max":
        return MaxSampleRoIAlign(["0"], cfg.roi_size, cfg.roi_sampling_ratio)
    raise ValueError(f"roi_bin_reduction must be one of {BIN_REDUCTIONS}, got {cfg.roi_bin_reduction!r}")
