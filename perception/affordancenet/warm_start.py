"""Warm starts: a checkpoint's weights copied into a network of the same or a grown architecture."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from .checkpoint import CheckpointError, read_checkpoint
from .config import AffordanceNetConfig
from .model import AffordanceNet

# The RPN head's per-anchor outputs: objectness (one channel per anchor) and box deltas (four per anchor).
_RPN_OUTPUTS = {"rpn.head.cls_logits": 1, "rpn.head.bbox_pred": 4}


def anchor_index_map(stored_sizes: Sequence[int], stored_ratios: Sequence[float], sizes: Sequence[int],
                     ratios: Sequence[float]) -> list[int]:
    """For each anchor of (``sizes``, ``ratios``), the index of the stored anchor of the same size and the nearest
    ratio (in log ratio). Anchors are numbered as torchvision's ``AnchorGenerator`` lays them out: ratio-major,
    ``index = ratio_index * len(sizes) + size_index``."""
    if list(stored_sizes) != list(sizes):
        raise ValueError(f"anchor sizes {list(sizes)} differ from the checkpoint's {list(stored_sizes)}")
    nearest = [min(range(len(stored_ratios)), key=lambda j: abs(math.log(r / stored_ratios[j]))) for r in ratios]
    return [nearest[r] * len(sizes) + s for r in range(len(ratios)) for s in range(len(sizes))]


def _remap_rpn_anchors(stored: dict[str, torch.Tensor], stored_cfg: dict[str, Any], cfg: AffordanceNetConfig,
                       path: Path) -> list[str]:
    """Rewrite the stored RPN outputs onto ``cfg``'s anchors in place; the keys rewritten (none if alike)."""
    old_sizes = stored_cfg.get("anchor_sizes", list(cfg.anchor_sizes))
    old_ratios = stored_cfg.get("anchor_ratios", list(cfg.anchor_ratios))
    if [float(r) for r in old_ratios] == [float(r) for r in cfg.anchor_ratios] and list(old_sizes) == list(cfg.anchor_sizes):
        return []
    try:
        index = anchor_index_map(old_sizes, old_ratios, cfg.anchor_sizes, cfg.anchor_ratios)
    except ValueError as err:
        raise CheckpointError(path, str(err), "warm-start only across anchor ratios, with the same anchor sizes") from None
    rewritten = []
    for prefix, per_anchor in _RPN_OUTPUTS.items():
        channels = torch.tensor([a * per_anchor + k for a in index for k in range(per_anchor)])
        for suffix in (".weight", ".bias"):
            key = prefix + suffix
            if key in stored:
                stored[key] = stored[key].index_select(0, channels)
                rewritten.append(key)
    return rewritten


def init_weights_from(model: AffordanceNet, path: Path, fresh: Sequence[str] = ()) -> list[str]:
    """Copy a checkpoint's weights into ``model`` (same architecture, inputs widened, or neutral additions).

    Returns the keys that were not copied one to one, each tagged ``(widened)`` or ``(added)``:
      * a weight whose input-channel dimension (dim 1) grew, e.g. the affordance branch's first convolution
        when ``mask_roi_context`` is switched on, gets the stored weights in its first channels and zeros in
        the new ones;
      * a parameter the checkpoint lacks is accepted only if the model initialises it to zeros and zero makes
        it the identity, e.g. the class FiLM of ``mask_class_conditioning`` (``heads.ClassFiLM``).
      * the RPN's objectness and box outputs when ``anchor_ratios`` differ from the checkpoint's (same sizes):
        each anchor starts from the checkpoint's anchor of the same size and the nearest ratio (in log ratio),
        so an anchor the checkpoint had proposes what it proposed, and a new ratio starts from its neighbour's.
    Either way the model starts out computing what the checkpoint computed for every anchor it had. Any other mismatch raises a
    ``CheckpointError`` naming the file and the tensors.

    ``fresh``: parameter-name prefixes (e.g. :data:`AFFORDANCE_BRANCH`) left as the model initialised them, on
    both sides: a branch of another shape can start fresh on a checkpoint's backbone and detection head. Those
    keys come back tagged ``(fresh)``.
    """
    def is_fresh(key: str) -> bool:
        return any(key.startswith(p) for p in fresh)

    payload = read_checkpoint(path)
    stored = {k: v for k, v in payload["state_dict"].items() if not is_fresh(k)}
    remapped = _remap_rpn_anchors(stored, payload.get("config", {}), model.cfg, path)
    kept = [k for k in model.state_dict() if is_fresh(k)]
    own = {k: v for k, v in model.state_dict().items() if not is_fresh(k)}
    missing = sorted(set(own) - set(stored))
    unexpected = sorted(set(stored) - set(own))
    added = [k for k in missing if bool((own[k] == 0).all())]
    missing = [k for k in missing if k not in added]
    widened, bad = [], []
    for key, value in own.items():
        if key not in stored:
            continue
        old = stored[key].to(value.dtype)
        if old.shape == value.shape:
            value.copy_(old)
        elif (old.dim() == value.dim() >= 2 and old.shape[0] == value.shape[0] and old.shape[2:] == value.shape[2:]
              and old.shape[1] < value.shape[1]):
            value.zero_()
            value[:, : old.shape[1]].copy_(old)
            widened.append(key)
        else:
            bad.append(f"{key} {tuple(old.shape)} -> {tuple(value.shape)}")
    if missing or unexpected or bad:
        raise CheckpointError(path, f"weights do not fit this model (missing {missing[:3]}, unexpected "
                                    f"{unexpected[:3]}, shapes {bad[:3]})", "pass --init a checkpoint of the same --config")
    return ([f"{k} (widened)" for k in widened] + [f"{k} (added)" for k in added]
            + [f"{k} (anchors remapped)" for k in remapped]
            + [f"{k} (fresh)" for k in kept])
