"""A PNG of what an episode recording holds, read back from the `.rrd` with Rerun's own reader.

    python -m pour.snapshot recordings/episode_seed0_affordancenet.rrd --out docs/recording.png

Panels: the camera image with the logged detections, the logged predicted affordance map over it, the liquid
fractions over simulated time, and the tool's tracking error and the gripper width. For the full 3D scene open
the file in the viewer: `rerun FILE.rrd`.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import rerun.chunk as rc  # noqa: E402

from pour.blueprint import affordance_display_colors  # noqa: E402
from scenes.iit_aff import AFFORDANCES  # noqa: E402


def _image(batch, prefix: str) -> np.ndarray:
    """The first row's image of an `Image`, `SegmentationImage` or `EncodedImage` (JPEG, PNG) column set."""
    if f"{prefix}:blob" in batch.schema.names:
        import io

        from PIL import Image

        blob = bytes(batch.column(f"{prefix}:blob")[0].as_py()[0])
        return np.asarray(Image.open(io.BytesIO(blob)))
    fmt = batch.column(f"{prefix}:format")[0].as_py()[0]
    buf = np.asarray(batch.column(f"{prefix}:buffer")[0].as_py()[0], dtype=np.uint8)
    channels = buf.size // (fmt["width"] * fmt["height"])
    return buf.reshape(fmt["height"], fmt["width"], channels).squeeze()


def _series(batches) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and values of a scalar entity's temporal rows (its static series style has none)."""
    pts = []
    for b in batches:
        if "Scalars:scalars" not in b.schema.names or "sim_time" not in b.schema.names:
            continue
        times = [t.total_seconds() for t in b.column("sim_time").to_pylist()]
        pts += [(t, v[0]) for t, v in zip(times, b.column("Scalars:scalars").to_pylist())]
    pts.sort()
    arr = np.asarray(pts, dtype=float).reshape(-1, 2)
    return arr[:, 0], arr[:, 1]


def _phase_name(line: str) -> str | None:
    """The phase a phase-log line starts ("  0.30 s  phase approach"; older recordings: "phase approach starts
    at ..."), or None for other lines."""
    match = re.match(r"\s*(?:[\d.]+ s\s+)?phase (\S+)", line)
    return match.group(1) if match else None


def read_recording(path: Path) -> dict[str, list]:
    chunks: dict[str, list] = {}
    for chunk in rc.RrdReader(path).store().stream():
        chunks.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return chunks


def snapshot(path: Path, out: Path) -> Path:
    chunks = read_recording(path)
    rgb = _image(chunks["/camera/rgb"][0], "EncodedImage")
    fig, axes = plt.subplots(2, 2, figsize=(13, 8.5))
    ax = axes[0, 0]
    ax.imshow(rgb)
    det = chunks.get("/camera/rgb/detections", [None])[0]
    if det is not None:
        centres = det.column("Boxes2D:centers")[0].as_py()
        halves = det.column("Boxes2D:half_sizes")[0].as_py()
        labels = det.column("Boxes2D:labels")[0].as_py()
        for (cx, cy), (hx, hy), label in zip(centres, halves, labels):
            ax.add_patch(plt.Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, fill=False, color="white", lw=1.5))
            ax.text(cx - hx, cy - hy - 4, label, color="white", fontsize=9, backgroundcolor=(0, 0, 0, 0.4))
    ax.set_title("camera/rgb + detections")
    ax = axes[0, 1]
    aff = _image(chunks["/camera/affordance_pred"][0], "SegmentationImage")
    palette = np.asarray(affordance_display_colors(), dtype=np.float32)  # as the viewer draws them
    overlay = rgb.astype(np.float32)
    mask = aff > 0
    overlay[mask] = 0.4 * overlay[mask] + 0.6 * palette[aff[mask]]
    ax.imshow(overlay.astype(np.uint8))
    present = [int(a) for a in np.unique(aff) if a > 0]
    ax.legend(handles=[plt.Rectangle((0, 0), 1, 1, color=palette[a] / 255) for a in present],
              labels=[AFFORDANCES[a] for a in present], loc="lower right", fontsize=8)
    ax.set_title("camera/affordance_pred")
    for a in axes[0]:
        a.axis("off")
    ax = axes[1, 0]
    for name in ("poured_fraction", "spilled_fraction", "in_bottle_fraction", "in_flight_fraction"):
        if f"/metrics/{name}" in chunks:
            t, v = _series(chunks[f"/metrics/{name}"])
            ax.plot(t, v, label=name)
    phases = [(b.column("sim_time").to_pylist(), b.column("TextLog:text").to_pylist()) for b in chunks["/log/phases"]]
    for times, texts in phases:
        for t, text in zip(times, texts):
            phase = _phase_name(text[0] if isinstance(text, list) else text)
            if phase is not None:
                ax.axvline(t.total_seconds(), color="grey", lw=0.5)
                ax.text(t.total_seconds(), 1.02, phase, rotation=90, fontsize=7, va="bottom")
    ax.set_xlabel("simulated time (s)")
    ax.set_ylim(-0.02, 1.25)
    ax.legend(loc="center left", fontsize=8)
    ax.set_title("metrics/*")
    ax = axes[1, 1]
    if "/control/tool_position_error_mm" in chunks:
        t, v = _series(chunks["/control/tool_position_error_mm"])
        ax.plot(t, v, label="tool position error (mm)")
    t, v = _series(chunks["/robot/gripper_width_mm"])
    ax.plot(t, v, label="gripper width (mm)")
    ax.set_xlabel("simulated time (s)")
    ax.legend(fontsize=8)
    ax.set_title("control/* and robot/gripper_width_mm")
    outcome = chunks.get("/__properties/outcome")
    if outcome:
        ok = outcome[-1].column("success")[0].as_py()[0]
        poured = float(outcome[-1].column("poured_fraction")[0].as_py()[0])
        fig.suptitle(f"{path.name}: success={ok}, poured {poured:.2f}")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("recording", type=Path, help="an episode .rrd written by run_demo.py")
    parser.add_argument("--out", type=Path, default=Path("docs/recording.png"), help="output PNG")
    args = parser.parse_args(argv)
    if not args.recording.is_file():
        raise SystemExit(f"error: no recording at {args.recording}; write one with python run_demo.py")
    print(f"wrote {snapshot(args.recording, args.out)}")


if __name__ == "__main__":
    main()
