"""Configuration of AffordanceNet: one dataclass, two named configurations (``paper`` and ``lite``).

Both configurations build the same structure (backbone at stride 16 -> RPN with 15 anchors -> RoIAlign 7x7 ->
two-FC detection branch and conv-deconv affordance branch to 244x244); they differ only in widths, backbone and
input size. Everything is plain data so a checkpoint can store it as a dict.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from scenes.iit_aff import NUM_AFFORDANCES, NUM_OBJECT_CLASSES

# (kernel, stride, padding) of the original's three deconvolutions (``mask_deconv1..3``): 7 -> 30 -> 122 -> 244
ORIGINAL_MASK_DECONVS: tuple[tuple[int, int, int], ...] = ((8, 4, 1), (8, 4, 1), (4, 2, 1))


@dataclass(frozen=True)
class AffordanceNetConfig:
    """All hyper-parameters of the network, its targets, its loss and its inference.

    Sizes are pixels of the network input (after resizing the shorter image side to ``min_size``) unless said
    otherwise; ``box_*``/``rpn_*`` follow the original py-faster-rcnn ``config.py`` of AffordanceNet.
    """

    name: str = "lite"
    # --- classes (IIT-AFF): 10 objects + background, 9 affordances + background
    num_object_classes: int = NUM_OBJECT_CLASSES
    num_affordances: int = NUM_AFFORDANCES
    # --- input: shorter side resized to min_size, longer side capped at max_size (original: 600 / 1000)
    min_size: int = 480
    max_size: int = 640
    image_mean: tuple[float, float, float] = (0.485, 0.456, 0.406)
    image_std: tuple[float, float, float] = (0.229, 0.224, 0.225)
    # --- backbone: "vgg16" (conv1_1..conv5_3, no pool5) or "resnet18_c4" (conv1..layer3); both stride 16
    backbone: str = "resnet18_c4"
    backbone_norm: str = "group"  # resnet18_c4 only: "group" (GroupNorm, batch-size independent) or "batch"
    # --- RPN: 5 scales x 3 ratios = 15 anchors per location (original: base 16, scales 2..32, ratios .5/1/2)
    anchor_sizes: tuple[int, ...] = (32, 64, 128, 256, 512)
    anchor_ratios: tuple[float, ...] = (0.5, 1.0, 2.0)
    rpn_fg_iou: float = 0.7
    rpn_bg_iou: float = 0.3
    rpn_batch_size: int = 256
    rpn_positive_fraction: float = 0.5
    rpn_pre_nms_train: int = 12000
    rpn_post_nms_train: int = 2000
    rpn_pre_nms_test: int = 6000
    rpn_post_nms_test: int = 1000
    rpn_nms: float = 0.7
    # --- RoI sampling (original TRAIN.BATCH_SIZE 32, FG_FRACTION .25, FG_THRESH .5, BBOX stds .1 .1 .2 .2)
    roi_size: int = 7
    roi_sampling_ratio: int = 2  # bilinear samples per bin side (2: four samples per bin)
    # how a bin's samples make its value: "average" (torchvision's RoIAlign) or "max" (the paper: the max of
    # its four samples; RoIAlign at twice the size with one sample per sub-bin, then a 2x2 max pool)
    roi_bin_reduction: str = "average"
    # torchvision's half-cell correction of RoIAlign (`aligned=True`); False, the shipped weights' (and the
    # original code's, which has no such shift): a checkpoint without the field keeps False
    roi_aligned: bool = False
    roi_batch_size: int = 32
    roi_positive_fraction: float = 0.25
    roi_fg_iou: float = 0.5
    roi_bg_iou: float = 0.5
    box_coder_weights: tuple[float, float, float, float] = (10.0, 10.0, 5.0, 5.0)
    # smooth-L1 transition of the detection branch's box loss: torchvision's 1/9 (py-faster-rcnn's RPN, sigma
    # 3), or 1 (the original's Fast R-CNN head, sigma 1); the RPN keeps torchvision's 1/9 in both
    box_loss_beta: float = 1.0 / 9.0
    # --- detection branch: fc6, fc7 (original 4096), then 11-way classifier and 11x4 box regression
    fc_dim: int = 512
    # --- affordance branch (original prototxt): per stage `mask_convs_per_stage` convs + ReLU (the very first
    #     one 1x1 when there are two, as in the prototxt), then a deconvolution; 7 -> 30 -> 122 -> 244
    mask_conv_channels: int = 64  # original 512
    mask_deconv_channels: int = 64  # original 256
    mask_convs_per_stage: int = 1  # original 2
    mask_deconv_groups: int = 1  # original 256 (two input channels per output channel); 1 = dense
    # (kernel, stride, padding) of each stage's deconvolution; out = (in - 1) * stride - 2 * padding + kernel.
    # The original's three give 7 -> 30 -> 122 -> 244; MASK_SIZE_VARIANTS holds the Table III branches
    mask_deconvs: tuple[tuple[int, int, int], ...] = ORIGINAL_MASK_DECONVS
    mask_size: int = 244  # side of the branch's output map: what ``mask_deconvs`` makes of the 7x7 RoI
    mask_roi_context: bool = False  # append the RoI's mean feature to the branch input (heads.py says why)
    mask_class_conditioning: bool = False  # per-class scale/shift after each branch conv (heads.py says why)
    max_mask_rois_per_image: int = 0  # cap on positive RoIs fed to the mask branch in training (0 = all)
    # which positives fill that cap: "per_object" takes one RoI of every matched object before a second of any
    # (small objects keep their share of the mask loss), "random" draws uniformly from all positives
    mask_roi_sampling: str = "per_object"
    # --- robust resize
    robust_alpha: float = 0.005
    ignore_index: int = 255
    mask_outside_gt_ignored: bool = True  # RoI pixels outside the matched gt box: ignore (original) or bg
    # --- loss weights (original train.prototxt: rpn 1, rpn box 1, cls 3, bbox 2, mask 3)
    w_rpn_cls: float = 1.0
    w_rpn_box: float = 1.0
    w_cls: float = 3.0
    w_box: float = 2.0
    w_aff: float = 3.0
    # --- inference (original: class thresh .05, NMS .3, 100 per image; demo keeps score >= .9 else top-1)
    score_thresh: float = 0.05
    nms_thresh: float = 0.3
    detections_per_img: int = 100
    keep_score: float = 0.9
    fallback_min_score: float = 0.001
    paste_uncertain: str = "nearest"  # pasting: ambiguous pixels take the likeliest label, or "background"

    def __post_init__(self) -> None:
        sizes = deconv_output_sizes(self.roi_size, self.mask_deconvs)
        if sizes[-1:] != [self.mask_size]:
            raise ValueError(
                f"mask_deconvs {self.mask_deconvs} turn the {self.roi_size}x{self.roi_size} RoI into {sizes}, not "
                f"mask_size {self.mask_size}; change one to match the other")

    @property
    def feature_stride(self) -> int:
        return 16

    @property
    def num_anchors(self) -> int:
        return len(self.anchor_sizes) * len(self.anchor_ratios)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (lists for tuples) suitable for ``torch.save(..., weights_only=True)``."""
        return {k: _lists(v) for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "AffordanceNetConfig":
        """Inverse of :meth:`to_dict`; unknown keys raise ``TypeError`` naming them."""
        names = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - set(names))
        if unknown:
            raise TypeError(f"unknown AffordanceNetConfig fields: {unknown}")
        return cls(**{k: _tuples(v) for k, v in d.items()})

    def replace(self, **changes: Any) -> "AffordanceNetConfig":
        return dataclasses.replace(self, **changes)


def deconv_output_sizes(size: int, deconvs: tuple[tuple[int, int, int], ...]) -> list[int]:
    """Spatial sizes after each (kernel, stride, padding) deconvolution, e.g. 7 -> [30, 122, 244]."""
    sizes = []
    for k, s, p in deconvs:
        size = (size - 1) * s - 2 * p + k
        sizes.append(size)
    return sizes


def _lists(v: Any) -> Any:
    return [_lists(x) for x in v] if isinstance(v, (tuple, list)) else v


def _tuples(v: Any) -> Any:
    return tuple(_tuples(x) for x in v) if isinstance(v, (tuple, list)) else v


def paper_config(**changes: Any) -> AffordanceNetConfig:
    """The published network: VGG16 to conv5_3 (512 ch, also the RPN width), 512-wide affordance convs, 256-wide
    grouped deconvs (group 256), fc 4096, the Fast R-CNN head's smooth-L1 at sigma 1, a max over each RoIAlign
    bin's four samples, and ambiguous pixels pasted as background (the original demo)."""
    cfg = AffordanceNetConfig(
        name="paper",
        min_size=600,
        max_size=1000,
        backbone="vgg16",
        fc_dim=4096,
        mask_conv_channels=512,
        mask_deconv_channels=256,
        mask_convs_per_stage=2,
        mask_deconv_groups=256,
        box_loss_beta=1.0,
        roi_bin_reduction="max",
        paste_uncertain="background",
    )
    return cfg.replace(**changes)


def lite_config(**changes: Any) -> AffordanceNetConfig:
    """CPU default: ResNet-18 to C4 (stride 16, 256 ch, also the RPN width), 32-wide affordance branch, fc 512.

    Fewer RPN proposals (train 2000 -> 600; test 1000 -> 150, as torchvision's mobile detectors: the shipped
    weights lose nothing against 300 on the test scenes, 100 lost knife AP) and at most 4 positive RoIs per
    image through the affordance branch in training, one per object first: the 244x244 branch dominates
    training time on a CPU (its last deconvolution and the score layer run at 244x244 per RoI), so its width
    and RoI count set the budget, and 4 covers every object of a kitchen scene (bottle, container, 0-2 tools).
    The narrow branch also gets the RoI's mean feature and the object class (``mask_roi_context``,
    ``mask_class_conditioning``; ``heads.py`` says why), which the paper's class-agnostic branch does without.
    """
    cfg = AffordanceNetConfig(
        name="lite",
        min_size=480,
        max_size=640,
        backbone="resnet18_c4",
        fc_dim=512,
        mask_conv_channels=32,
        mask_deconv_channels=32,
        mask_convs_per_stage=1,
        max_mask_rois_per_image=4,
        mask_roi_context=True,
        mask_class_conditioning=True,
        rpn_pre_nms_train=2000,
        rpn_post_nms_train=600,
        rpn_pre_nms_test=1000,
        rpn_post_nms_test=150,
    )
    return cfg.replace(**changes)


CONFIGS = {"paper": paper_config, "lite": lite_config}

# The affordance branches of the paper's mask-size study (Table III), as changes to a configuration. Each size is
# reached with the original's two deconvolution shapes (x4: kernel 8, stride 4; x2: kernel 4, stride 2) in as
# few stages as give it exactly, one conv stage before each deconvolution as in the original:
#   14 = 7 x2; 28 = 7 x4; 56 = 7 x4 x2; 112 = 7 x4 x4; 244 = 7 x4 -> 30 x4 -> 122 x2 (the original).
# 14_6conv is the 14x14 branch with six convolutions before its deconvolution: depth without resolution.
MASK_SIZE_VARIANTS: dict[str, dict[str, Any]] = {
    "14": dict(mask_size=14, mask_deconvs=((4, 2, 1),)),
    "28": dict(mask_size=28, mask_deconvs=((8, 4, 2),)),
    "56": dict(mask_size=56, mask_deconvs=((8, 4, 2), (4, 2, 1))),
    "112": dict(mask_size=112, mask_deconvs=((8, 4, 2), (8, 4, 2))),
    "244": dict(mask_size=244, mask_deconvs=ORIGINAL_MASK_DECONVS),
    "14_6conv": dict(mask_size=14, mask_deconvs=((4, 2, 1),), mask_convs_per_stage=6),
}

# Fields that change only what inference does with the trained weights (how many proposals it scores, which
# detections it keeps): a checkpoint can be evaluated or exported with other values without retraining.
INFERENCE_FIELDS: frozenset[str] = frozenset({
    "rpn_pre_nms_test", "rpn_post_nms_test", "score_thresh", "nms_thresh", "detections_per_img", "keep_score",
    "fallback_min_score", "paste_uncertain",
})


def get_config(name: str, **changes: Any) -> AffordanceNetConfig:
    """Named configuration (``"paper"`` or ``"lite"``) with optional field overrides."""
    try:
        return CONFIGS[name](**changes)
    except KeyError:
        raise ValueError(f"unknown AffordanceNet configuration {name!r}; choose one of {sorted(CONFIGS)}") from None
