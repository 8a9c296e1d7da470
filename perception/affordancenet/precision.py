"""Inference precision: float32 everywhere, or the convolutions and matrix products in bfloat16.

CPUs with bfloat16 in hardware (Intel AMX or AVX-512 BF16; ``lscpu`` lists ``amx_bf16`` / ``avx512_bf16``) run
oneDNN's bfloat16 convolutions several times faster than float32 ones: on this project's Xeon (AMX) the lite
backbone drops from 67 to 28 ms per 640x480 image, and the whole predict call from 129 to 75 ms
(``benchmarks/perception_latency.py``). Elsewhere bfloat16 is emulated and no faster than float32, so
``"auto"`` picks it only where the hardware has it.

Only the modules that are pure tensor maths run in bfloat16 (``BF16_MODULES``: backbone, RPN head, detection
branch, affordance branch), each under ``torch.autocast`` (which casts the convolutions' and linear layers'
inputs to bfloat16; the ops in between take the dtype they are given) and each handing float32 back. Everything that works in pixel coordinates (anchors, box decoding, RoIAlign
sampling positions, NMS, score thresholds) stays float32: in bfloat16 a coordinate near 600 px would be
rounded to a multiple of 4 px.

The backbone's first convolution (and the norm after it) also stays float32, because it reads the image
itself: bfloat16 keeps 8 significant bits, so a normalised pixel value above 2 is rounded to a multiple of
1/64, coarser than one step of the 8-bit image (1/255/0.225 = 0.017). With the whole backbone in bfloat16 the
shipped lite weights moved by -0.7 F_beta^w points on the test scenes and +0.2 on the validation scenes (a few
knives on either side of the 0.9 score rule); with the stem in float32 they score 85.79 / 85.82 against
float32's 85.75 / 85.74 (test / validation; perception/weights/MODEL_CARD.md).
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from perception.precision_choice import PRECISIONS, choose_precision


# dotted paths (from AffordanceNet) of the modules whose forward runs in bfloat16 under "bf16"
BF16_MODULES: tuple[str, ...] = (
    "backbone",
    "rpn.head",
    "roi_heads.box_head",
    "roi_heads.box_predictor",
    "roi_heads.affordance_head",
)


def cpu_has_native_bf16() -> bool:
    """True when this CPU computes bfloat16 in hardware (AMX tiles or AVX-512 BF16)."""
    probes = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")
    return any(bool(getattr(torch.cpu, name, lambda: False)()) for name in probes)


def resolve_precision(precision: str, device: torch.device | str) -> str:
    """``"auto"`` -> ``"bf16"`` on a CPU with native bfloat16, else ``"fp32"``; the others are returned as given.

    Raises ``ValueError`` for an unknown name, and for ``"bf16"`` on a device other than the CPU (the
    autocast policy here is the CPU's).
    """
    return choose_precision(precision, torch.device(device).type, cpu_has_native_bf16)


def _cast_floats(x: Any, dtype: torch.dtype) -> Any:
    if isinstance(x, torch.Tensor):
        return x.to(dtype) if x.is_floating_point() else x
    if isinstance(x, (list, tuple)):
        return type(x)(_cast_floats(v, dtype) for v in x)
    return x


def _autocast_hooks(module: nn.Module, bf16: bool, out_dtype: torch.dtype = torch.float32,
                    ) -> list[torch.utils.hooks.RemovableHandle]:
    """Hooks that run ``module``'s forward with bfloat16 autocast on (``bf16``) or off, returning its floating
    outputs as ``out_dtype``."""

    def enter(mod: nn.Module, args: tuple) -> None:
        ctx = torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16)
        ctx.__enter__()
        mod.__dict__.setdefault("_autocast_stack", []).append(ctx)

    def leave(mod: nn.Module, args: tuple, output: Any) -> Any:
        stack = mod.__dict__.get("_autocast_stack")
        if stack:
            stack.pop().__exit__(None, None, None)
        return _cast_floats(output, out_dtype)

    # always_call: the autocast context is left even when the forward raises
    return [module.register_forward_pre_hook(enter), module.register_forward_hook(leave, always_call=True)]


def enable_bf16_compute(model: nn.Module) -> list[torch.utils.hooks.RemovableHandle]:
    """Run ``BF16_MODULES`` of an AffordanceNet under bfloat16 autocast, float32 in and out, except the
    backbone's first convolution (module docstring); inference only.

    Returns the hook handles (``handle.remove()`` on all of them restores float32). Weights stay float32, so
    the model can still be saved, trained or switched back.
    """
    handles = []
    for path in BF16_MODULES:
        handles += _autocast_hooks(model.get_submodule(path), bf16=True)
    body = list(model.get_submodule("backbone.body").children())
    first = next(i for i, m in enumerate(body) if isinstance(m, nn.Conv2d))
    stem_conv, after_stem = body[first], body[first + 1]  # the first conv and its norm (ResNet) or ReLU (VGG)
    handles += _autocast_hooks(stem_conv, bf16=False)
    # bfloat16 out of the norm: the stream after it stays bfloat16 (a float32 residual stream met every block's
    # bfloat16 output at the addition, was promoted, and every convolution cast it back: 45 ms instead of 27)
    handles += _autocast_hooks(after_stem, bf16=False, out_dtype=torch.bfloat16)
    return handles
