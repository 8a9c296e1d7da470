"""RoIAlign 7x7 on the stride-16 feature map, with the bin reduction each configuration asks for.

torchvision's ``MultiScaleRoIAlign`` averages ``sampling_ratio`` x ``sampling_ratio`` bilinear samples per bin.
The paper's RoIAlign (Sec. III-B, after Mask R-CNN) takes the maximum of the four samples of each bin instead.
Both sample the same points: RoIAlign at ``sampling_ratio`` times the output size with one sample per sub-bin
puts a sample at each sub-bin's centre, which is where the averaging RoIAlign puts its
``sampling_ratio`` x ``sampling_ratio`` samples of the enclosing bin; a ``sampling_ratio`` x ``sampling_ratio``
max pool then reduces them.

Both pool at the backbone's fixed stride. torchvision's ``MultiScaleRoIAlign`` instead infers the feature
map's scale from the first batch it sees (rounding feature size / image size to a power of two) and keeps it:
a first image resized to a thin strip (640x19: a 2-cell feature map) made it pool every later image at 1/8
instead of 1/16, so one input changed the results of all that followed.
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn
from torchvision.ops import roi_align

from .config import AffordanceNetConfig

BIN_REDUCTIONS = ("average", "max")


class FixedScaleRoIAlign(nn.Module):
    """RoIAlign on one feature map at a fixed ``spatial_scale`` (1 / the backbone's stride), averaging
    ``sampling_ratio`` x ``sampling_ratio`` bilinear samples per bin.

    Same call as ``MultiScaleRoIAlign``: ``(features, boxes, image_shapes)`` -> (R, C, output_size, output_size),
    boxes in pixels of the network's input; ``image_shapes`` is not needed (the scale does not depend on it).
    ``aligned``: torchvision's half-cell correction (continuous box corners shifted by half a feature cell
    before sampling, so that a box samples the cells it covers); off, the samples sit half a cell (8 px at
    stride 16) off a pixel-exact box.
    """

    def __init__(self, featmap_name: str, output_size: int, sampling_ratio: int, spatial_scale: float,
                 aligned: bool = False) -> None:
        super().__init__()
        self.aligned = aligned
        self.featmap_name = featmap_name
        self.output_size = (output_size, output_size)
        self.sampling_ratio = sampling_ratio
        self.spatial_scale = spatial_scale

    def forward(self, features: dict[str, Tensor], boxes: list[Tensor], image_shapes: list[tuple[int, int]]) -> Tensor:
        x = features[self.featmap_name]
        return roi_align(x, boxes, self.output_size, spatial_scale=self.spatial_scale,
                         sampling_ratio=self.sampling_ratio, aligned=self.aligned)


class MaxSampleRoIAlign(nn.Module):
    """RoIAlign whose bins take the maximum of their ``samples`` x ``samples`` bilinear samples.

    Same call as ``MultiScaleRoIAlign``: ``(features, boxes, image_shapes)`` -> (R, C, output_size, output_size).
    """

    def __init__(self, featmap_name: str, output_size: int, samples: int, spatial_scale: float,
                 aligned: bool = False) -> None:
        super().__init__()
        if samples < 1:
            raise ValueError(f"samples per bin side must be >= 1, got {samples}")
        self.samples = samples
        self.align = FixedScaleRoIAlign(featmap_name, output_size * samples, 1, spatial_scale, aligned)

    def forward(self, features: dict[str, Tensor], boxes: list[Tensor], image_shapes: list[tuple[int, int]]) -> Tensor:
        return F.max_pool2d(self.align(features, boxes, image_shapes), self.samples)


def build_roi_pool(cfg: AffordanceNetConfig) -> nn.Module:
    """The RoI pooler of ``cfg``: ``roi_size`` bins per side, ``roi_sampling_ratio`` samples per bin side, on the
    backbone's feature map at 1 / ``cfg.feature_stride``."""
    scale = 1.0 / cfg.feature_stride
    if cfg.roi_bin_reduction == "average":
        return FixedScaleRoIAlign("0", cfg.roi_size, cfg.roi_sampling_ratio, scale, cfg.roi_aligned)
    if cfg.roi_bin_reduction == "max":
        return MaxSampleRoIAlign("0", cfg.roi_size, cfg.roi_sampling_ratio, scale, cfg.roi_aligned)
    raise ValueError(f"roi_bin_reduction must be one of {BIN_REDUCTIONS}, got {cfg.roi_bin_reduction!r}")
