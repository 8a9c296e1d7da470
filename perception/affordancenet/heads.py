"""Affordance branch of AffordanceNet: RoIAlign 7x7 features -> 244x244 per-pixel affordance logits.

Layout from the original ``train.prototxt`` (``pool5_2_conv*`` / ``mask_deconv*``); ``deconvs`` changes the
number of stages and their deconvolutions (``config.MASK_SIZE_VARIANTS``: the paper's mask-size study)::

    7x7  -> [conv + ReLU] x k -> deconv(k=8, s=4, p=1) -> 30x30
    30   -> [conv + ReLU] x k -> deconv(k=8, s=4, p=1) -> 122x122
    122  -> [conv + ReLU] x k -> deconv(k=4, s=2, p=1) -> 244x244 -> conv 1x1 -> num_affordances logits

Convolutions are 3x3 (padding 1) except the very first one when k = 2, which is 1x1 as in the prototxt.
Deconvolutions have no ReLU after them and start as bilinear upsamplers. The original's are grouped
(``group: 256``, 512 -> 256 channels: two input channels per output channel) with Caffe's ``bilinear`` filler,
which sets every weight to the kernel, so each output starts as the sum of its two upsampled inputs; with
``deconv_groups`` = 1 (dense, ``lite``) the same fill would sum all input channels, so a dense deconvolution
starts as their average instead.

``roi_context`` (not in the paper; the ``lite`` default) appends the RoI's mean feature to every cell of the 7x7
input. The branch is class-agnostic and its first layers see only a few cells each: with ``lite``'s narrow
ResNet-18 features it labelled every tool head with the most frequent head affordance (support; p(cut) and
p(pound) stayed at their label frequencies, 0.2), because a knife blade and a spatula head look alike locally.
The RoI-wide mean tells it which tool it is looking at.

``num_classes > 0`` (not in the paper either; the ``lite`` default) conditions the branch on the object class:
after every convolution, a per-class scale and shift of its channels (FiLM, Perez et al. 2018) driven by the
detected class at inference and by the matched ground-truth class in training. With the RoI context alone the
hammer head was still labelled support (pound F_beta^w 0.17 against support 0.81): the mean of ``lite``'s
features separates the tools only weakly, while the detection branch tells them apart (hammer AP50 1.00). The
object class is what decides a tool head's affordance in IIT-AFF, so the branch is told it. The scales and
shifts start at zero, i.e. as the identity, so a checkpoint without them fine-tunes from its own outputs.
"""

from __future__ import annotations

import torch
from torch import nn

from .config import ORIGINAL_MASK_DECONVS


def _bilinear_kernel(k: int) -> torch.Tensor:
    factor = (k + 1) // 2
    center = factor - 1 if k % 2 == 1 else factor - 0.5
    og = torch.arange(k, dtype=torch.float32)
    filt = 1 - (og - center).abs() / factor
    return filt[:, None] * filt[None, :]


class ClassFiLM(nn.Module):
    """Per-class affine map of a feature map's channels, ``x * (1 + gamma[c]) + beta[c]``; identity at init."""

    def __init__(self, num_classes: int, channels: int) -> None:
        super().__init__()
        self.embed = nn.Embedding(num_classes, 2 * channels)
        nn.init.zeros_(self.embed.weight)

    def forward(self, x: torch.Tensor, classes: torch.Tensor) -> torch.Tensor:
        """x (R, C, H, W), classes (R,) int64 object ids -> (R, C, H, W)."""
        gamma, beta = self.embed(classes).chunk(2, dim=1)
        return x * (1 + gamma[:, :, None, None]) + beta[:, :, None, None]


def conv_transpose_cropped(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None,
                           stride: tuple[int, int], padding: tuple[int, int], groups: int = 1) -> torch.Tensor:
    """``conv_transpose2d(x, weight, bias, stride, padding=padding, groups=groups)``, computed without the padding
    and cropped by it: the same map, since a transposed convolution's padding only trims its output.

    oneDNN's CPU deconvolution has no fast kernel for the original's stride 4 with padding 1: the 30 -> 122 stage
    ran 10x slower in bfloat16 than unpadded (55 against 5 ms for 4 RoIs on one AMD EPYC thread) and 2.5x in
    float32; stride 2 with padding 1 is not affected. The results agree to the rounding of the precision.
    """
    out = nn.functional.conv_transpose2d(x, weight, bias, stride=stride, groups=groups)
    ph, pw = padding
    return out[:, :, ph:out.shape[2] - ph, pw:out.shape[3] - pw] if ph or pw else out


class CroppedConvTranspose2d(nn.ConvTranspose2d):
    """``nn.ConvTranspose2d`` (the same parameters and output) computed as ``conv_transpose_cropped`` does."""

    def forward(self, x: torch.Tensor, output_size: list[int] | None = None) -> torch.Tensor:
        if output_size is not None or any(self.output_padding) or self.dilation != (1, 1):
            return super().forward(x, output_size)
        return conv_transpose_cropped(x, self.weight, self.bias, self.stride, self.padding, self.groups)


class AffordanceHead(nn.Module):
    """Conv-deconv affordance branch.

    Input (R, C_in, 7, 7) RoI features (and, with ``num_classes > 0``, the (R,) object id of every RoI);
    output (R, num_affordances, S, S) logits (before softmax), S = 244 with the original ``deconvs``.
    """

    def __init__(
        self,
        in_channels: int,
        conv_channels: int,
        deconv_channels: int,
        convs_per_stage: int,
        num_affordances: int,
        roi_context: bool = False,
        num_classes: int = 0,
        deconv_groups: int = 1,
        deconvs: tuple[tuple[int, int, int], ...] = ORIGINAL_MASK_DECONVS,
    ) -> None:
        super().__init__()
        if not deconvs:
            raise ValueError("the affordance branch needs at least one deconvolution stage")
        if convs_per_stage < 1:
            raise ValueError("convs_per_stage must be >= 1")
        if conv_channels % deconv_groups or deconv_channels % deconv_groups:
            raise ValueError(f"deconv_groups {deconv_groups} must divide conv_channels {conv_channels} and "
                             f"deconv_channels {deconv_channels}")
        self.roi_context = roi_context
        layers: list[nn.Module] = []
        c = 2 * in_channels if roi_context else in_channels
        for stage, (k, s, p) in enumerate(deconvs):
            for j in range(convs_per_stage):
                ksize = 1 if (stage == 0 and j == 0 and convs_per_stage == 2) else 3
                layers += [nn.Conv2d(c, conv_channels, ksize, padding=ksize // 2), nn.ReLU(inplace=True)]
                c = conv_channels
            layers.append(CroppedConvTranspose2d(c, deconv_channels, k, stride=s, padding=p, groups=deconv_groups))
            c = deconv_channels
        self.body = nn.Sequential(*layers)
        n_convs = sum(isinstance(m, nn.Conv2d) for m in layers)
        self.class_film = nn.ModuleList(
            [ClassFiLM(num_classes, conv_channels) for _ in range(n_convs)] if num_classes > 0 else []
        )
        self.score = nn.Conv2d(c, num_affordances, 1)
        self._init_weights()

    def _init_weights(self) -> None:
        for m in self.body.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
                nn.init.zeros_(m.bias)
            elif isinstance(m, nn.ConvTranspose2d):
                c_in, c_out_per_group, k, _ = m.weight.shape
                scale = 1.0 if m.groups > 1 else 1.0 / c_in  # Caffe's filler where grouped, else the average
                with torch.no_grad():
                    m.weight.copy_(_bilinear_kernel(k).expand(c_in, c_out_per_group, k, k) * scale)
                nn.init.zeros_(m.bias)
        nn.init.normal_(self.score.weight, std=0.01)
        nn.init.zeros_(self.score.bias)

    @property
    def class_conditioned(self) -> bool:
        return len(self.class_film) > 0

    def scored_last_deconv(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Weight and bias of the last deconvolution followed by the 1x1 score layer, as one deconvolution.

        Nothing non-linear lies between the two, so ``score(deconv(x))`` is the deconvolution whose weight is
        the score layer applied to the deconvolution's output channels: (C_in, A, k, k) instead of
        (C_in, C_deconv, k, k). It produces the A logits at 244x244 directly, without the C_deconv-channel map
        in between, which was the branch's largest tensor and most of its time (inference and training). A
        grouped deconvolution fuses into a dense one: input channel i reaches only its group's outputs.
        """
        deconv = self.body[-1]
        score_w = self.score.weight[:, :, 0, 0]  # (A, C_deconv)
        c_in, per_group = deconv.weight.shape[:2]
        group_of_input = torch.arange(c_in, device=score_w.device) // (c_in // deconv.groups)
        score_by_input = score_w.reshape(-1, deconv.groups, per_group)[:, group_of_input]  # (A, C_in, per group)
        weight = torch.einsum("ijhw,aij->iahw", deconv.weight, score_by_input)
        bias = score_w @ deconv.bias + self.score.bias
        return weight, bias

    def forward(self, x: torch.Tensor, classes: torch.Tensor | None = None) -> torch.Tensor:
        if self.roi_context:
            x = torch.cat([x, x.mean(dim=(2, 3), keepdim=True).expand_as(x)], dim=1)
        if self.class_conditioned and (classes is None or classes.shape != (x.shape[0],)):
            raise ValueError(f"a class-conditioned affordance head needs one object id per RoI: {x.shape[0]} RoIs, "
                             f"classes {None if classes is None else tuple(classes.shape)}")
        films = iter(self.class_film)
        *layers, deconv = self.body
        for layer in layers:
            x = layer(x)
            if self.class_conditioned and isinstance(layer, nn.Conv2d):
                x = next(films)(x, classes)
        weight, bias = self.scored_last_deconv()
        return conv_transpose_cropped(x, weight, bias, deconv.stride, deconv.padding)
