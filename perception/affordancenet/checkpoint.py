"""Checkpoints: ``{"format", "config", "state_dict", "metadata"}`` (+ optional training state), all plain data.

They load with ``torch.load(path, weights_only=True)``; any problem (missing file, not a checkpoint, a config
that does not build, weights that do not fit the config, NaN or Inf weights) raises one :class:`CheckpointError` naming the file
and what to do.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from .config import INFERENCE_FIELDS, AffordanceNetConfig
from .model import AffordanceNet

FORMAT = "affordancenet-v1"
FIX = "retrain with `python -m perception.train --config lite --data DIR --out runs/NAME` or pass the checkpoint that matches --config"


class CheckpointError(RuntimeError):
    """A checkpoint cannot be used; the message names the file, the reason and the fix."""

    def __init__(self, path: str | Path, reason: str, fix: str = FIX) -> None:
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"AffordanceNet checkpoint {self.path}: {reason}; {fix}")


def save_checkpoint(
    path: str | Path,
    model: AffordanceNet,
    metadata: dict[str, Any] | None = None,
    training_state: dict[str, Any] | None = None,
) -> Path:
    """Write the model's config and weights (atomically: temp file then rename). Returns the path.

    ``metadata`` and ``training_state`` (optimizer/scheduler state dicts, iteration) must be plain
    Python/tensor data so that ``weights_only=True`` can read them back.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload: dict[str, Any] = {
        "format": FORMAT,
        "config": model.cfg.to_dict(),
        "state_dict": model.state_dict(),
        "metadata": dict(metadata or {}),
    }
    if training_state is not None:
        payload["training_state"] = training_state
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)
    return path


def read_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> dict[str, Any]:
    """The raw checkpoint dict (validated), loaded with ``weights_only=True``."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(path, "file not found")
    if path.stat().st_size == 0:
        raise CheckpointError(path, "file is empty (0 bytes)")
    try:
        payload = torch.load(path, map_location=device, weights_only=True)
    except Exception as e:  # corrupt file, pickle with arbitrary objects, ...
        first_sentence = (str(e).strip().splitlines() or ["no message"])[0].split(". ")[0][:200]
        raise CheckpointError(path, f"cannot be read safely ({type(e).__name__}: {first_sentence})") from e
    if not isinstance(payload, dict) or payload.get("format") != FORMAT or "state_dict" not in payload:
        raise CheckpointError(path, f"not an AffordanceNet checkpoint (expected format {FORMAT!r})")
    return payload


def load_checkpoint(
    path: str | Path,
    device: str | torch.device = "cpu",
    config: AffordanceNetConfig | None = None,
    inference_overrides: dict[str, Any] | None = None,
) -> tuple[AffordanceNet, dict[str, Any]]:
    """Build the model from the stored config (or ``config`` if given) and load its weights strictly.

    ``inference_overrides`` replaces fields of ``config.INFERENCE_FIELDS`` (e.g. ``{"rpn_post_nms_test": 100}``);
    any other field raises ``ValueError``, since the weights were trained for the stored one.
    Returns ``(model in eval mode on device, metadata)``.
    """
    payload = read_checkpoint(path, device)
    check_finite(path, payload["state_dict"])
    if config is None:
        try:
            config = AffordanceNetConfig.from_dict(payload["config"])
        except Exception as e:
            raise CheckpointError(path, f"stored config is invalid ({e})") from e
    if inference_overrides:
        config = config.replace(**check_inference_overrides(inference_overrides))
    try:
        model = AffordanceNet(config)
    except Exception as e:
        raise CheckpointError(path, f"config does not build a model ({e})") from e
    try:
        model.load_state_dict(payload["state_dict"], strict=True)
    except RuntimeError as e:
        first = [ln.strip() for ln in str(e).splitlines() if ln.strip()][1:3]
        raise CheckpointError(
            path, f"weights do not match config {config.name!r} ({' '.join(first)[:300]})"
        ) from e
    model.to(device).eval()
    return model, dict(payload.get("metadata", {}))


def check_finite(path: str | Path, state_dict: dict[str, Any]) -> None:
    """`CheckpointError` when a floating-point tensor holds NaN or Inf: weights of a training run that diverged
    would otherwise be scored as a policy that fails every episode."""
    bad = [name for name, value in state_dict.items()
           if isinstance(value, torch.Tensor) and value.is_floating_point() and not torch.isfinite(value).all()]
    if bad:
        raise CheckpointError(path, f"{len(bad)} weight tensors hold NaN or Inf values (first: {bad[0]}), as a "
                                    "diverged training run leaves them",
                              "retrain (a lower learning rate), or pass an earlier checkpoint of the run")


def check_inference_overrides(overrides: dict[str, Any]) -> dict[str, Any]:
    """``overrides`` unchanged if every key is an inference-only field, else one ``ValueError`` naming them."""
    bad = sorted(set(overrides) - INFERENCE_FIELDS)
    if bad:
        raise ValueError(f"{bad} change the trained network, not only its inference; only these can be overridden "
                         f"on a checkpoint: {sorted(INFERENCE_FIELDS)} (retrain to change the others)")
    return dict(overrides)


def proposals_override(test_proposals: int | None) -> dict[str, Any]:
    """The inference override behind the CLIs' ``--test-proposals N`` ({} when not given)."""
    return {} if test_proposals is None else {"rpn_post_nms_test": test_proposals}


def export_weights(src: str | Path, dst: str | Path, metadata: dict[str, Any] | None = None,
                   half: bool = True, inference_overrides: dict[str, Any] | None = None) -> Path:
    """Write a shippable copy of a checkpoint: config + weights (+ metadata), no optimizer state.

    With ``half`` the floating-point tensors are stored as float16 (half the file size); loading converts them
    back to the model's float32 parameters, so a shipped file behaves like its source to ~1e-3 relative.
    ``inference_overrides`` (inference-only fields, see :func:`load_checkpoint`) are written into the config.
    """
    payload = read_checkpoint(src)
    config = {**payload["config"], **check_inference_overrides(inference_overrides or {})}
    state = {k: (v.half() if half and v.is_floating_point() else v) for k, v in payload["state_dict"].items()}
    out = {"format": FORMAT, "config": config, "state_dict": state,
           "metadata": {**payload.get("metadata", {}), **(metadata or {})}}
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(dst.name + ".tmp")
    torch.save(out, tmp)
    tmp.replace(dst)
    return dst


def main(argv: list[str] | None = None) -> None:
    """python -m perception.affordancenet.checkpoint export SRC DST [--full-precision]"""
    import argparse

    parser = argparse.ArgumentParser(description="Export a training checkpoint as shippable weights.")
    sub = parser.add_subparsers(dest="command", required=True)
    exp = sub.add_parser("export", help="config + weights only, float16 by default")
    exp.add_argument("src", type=Path)
    exp.add_argument("dst", type=Path)
    exp.add_argument("--full-precision", action="store_true", help="keep float32 tensors")
    exp.add_argument("--test-proposals", type=int, default=None,
                     help="RPN proposals scored per image at inference (stored config's rpn_post_nms_test otherwise)")
    args = parser.parse_args(argv)
    try:
        path = export_weights(args.src, args.dst, half=not args.full_precision,
                              inference_overrides=proposals_override(args.test_proposals))
    except CheckpointError as e:
        raise SystemExit(f"error: {e}") from None
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
