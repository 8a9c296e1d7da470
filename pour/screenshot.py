"""A screenshot of the real Rerun viewer showing an episode recording, its 3D scene at a chosen simulated time.

    python -m pour.screenshot recordings/episode_seed0_affordancenet.rrd --time 19.6 --out docs/viewer.png

The viewer has no option to place its time cursor, so the recording is cut at `--time` in a temporary copy (every
row logged later left out, in every view: the scene, the camera images, the plots, the phase log), and the copy is
opened with the episode's default blueprint (its framing, `view` property) following the latest data: what the
viewer shows with its cursor at that time, but for the plots, which end there. The viewer draws into a virtual X
display through Mesa's software Vulkan driver on a machine without a GPU (Debian: `apt-get install -y xvfb
mesa-vulkan-drivers libvulkan1`). Without `DISPLAY` set, this starts `Xvfb :98` (its Composite extension off: with
it on the window stays black) and stops it afterwards. The PNG is scaled to `--width`, in full colour.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from datetime import timedelta
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import rerun as rr
import rerun.blueprint as rrb
import rerun.chunk as rc

from pour.blueprint import TIMELINE, CameraTab, WorkspaceFraming, default_blueprint

WINDOW = (1920, 1080)  # the viewer window, in points
VIEWER_TIMEOUT_S = 900  # the software renderer draws a few frames per second; loading takes ~30 s, minutes on a busy machine


def _cut_chunk(chunk: rc.Chunk, until: timedelta) -> list[rc.Chunk]:
    """The rows of a temporal chunk at `sim_time` <= `until`; a static chunk as it is."""
    if chunk.is_static or TIMELINE not in chunk.timeline_names:
        return [chunk]
    batch = chunk.to_record_batch()
    times = batch.column(TIMELINE)
    keep = pc.less_equal(times, pa.scalar(until, type=times.type))
    kept = batch.filter(keep)
    return rc.Chunk.from_record_batch(kept) if kept.num_rows else []  # a list of chunks


def recorded_framing(chunks: list[rc.Chunk]) -> WorkspaceFraming:
    """The framing the recording's last blueprint was made with (its `view` property), else the default one."""
    values = {}
    for chunk in chunks:
        if chunk.entity_path == "/__properties/view":
            batch = chunk.to_record_batch()
            values = {name: batch.column(name)[batch.num_rows - 1].as_py() for name in ("eye", "look_at", "pour_window")
                      if name in batch.schema.names}
    return WorkspaceFraming.from_property(values) if "eye" in values else WorkspaceFraming()


def cut_recording(path: Path, until_s: float, out: Path, camera_tab: CameraTab = CameraTab.CAMERA) -> Path:
    """Write the part of recording `path` up to `until_s` (s of simulated time) to `out`, with the episode's
    default blueprint set to follow the latest data and open on `camera_tab`."""
    chunks = list(rc.RrdReader(path).store().stream())
    until = timedelta(seconds=until_s)
    rec = rr.RecordingStream("affordance_pour", recording_id=f"screenshot-{path.stem}")
    rec.save(str(out))
    following = rrb.TimePanel(state="collapsed", timeline=TIMELINE, play_state=rrb.components.PlayState.Following)
    rec.send_blueprint(default_blueprint(recorded_framing(chunks), time_panel=following, camera_tab=camera_tab))
    rec.send_chunks([part for chunk in chunks if not chunk.entity_path.startswith("/__properties")
                     for part in _cut_chunk(chunk, until)])
    rec.flush()
    rec.disconnect()
    return out


def _start_display(display: str = ":98") -> subprocess.Popen | None:
    """A virtual display when none is set (returns the Xvfb process to stop, or None when DISPLAY exists).

    The viewer renders at twice its window size in points, and the pointer of a fresh X server sits at the middle
    of its screen, where it would hover a view and draw a tooltip: the screen is made four times the window size
    per axis, so that its middle lies outside the (top-left) window.
    """
    if os.environ.get("DISPLAY"):
        return None
    if shutil.which("Xvfb") is None:
        raise SystemExit("error: no DISPLAY and no Xvfb; install it: apt-get install -y xvfb mesa-vulkan-drivers "
                         "libvulkan1")
    screen = f"{4 * WINDOW[0]}x{4 * WINDOW[1]}x24"
    xvfb = subprocess.Popen(["Xvfb", display, "-screen", "0", screen, "-extension", "Composite"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.environ["DISPLAY"] = display
    time.sleep(1.0)
    if xvfb.poll() is not None:
        raise SystemExit(f"error: Xvfb {display} did not start (is that display taken? set DISPLAY to use one)")
    return xvfb


def viewer_screenshot(recording: Path, png: Path) -> Path:
    """Open `recording` in the Rerun viewer (Vulkan renderer) and save what it shows to `png`."""
    rerun_cli = Path(sys.executable).parent / "rerun"
    cmd = [str(rerun_cli) if rerun_cli.exists() else "rerun", "--renderer", "vulkan",
           "--window-size", f"{WINDOW[0]}x{WINDOW[1]}", "--screenshot-to", str(png), str(recording)]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=VIEWER_TIMEOUT_S)
    if result.returncode != 0 or not png.is_file():
        raise SystemExit(f"error: the viewer saved no screenshot (exit {result.returncode}):\n{result.stderr[-2000:]}")
    return png


def shrink(png: Path, out: Path, width: int) -> Path:
    """`png` scaled to `width` pixels, in full colour (a palette turned the plots' magenta white and the green
    "poured" line grey), written to `out`."""
    from PIL import Image

    image = Image.open(png).convert("RGB")
    height = round(image.height * width / image.width)
    image = image.resize((width, height), Image.Resampling.LANCZOS)
    out.parent.mkdir(parents=True, exist_ok=True)
    image.save(out, optimize=True)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("recording", type=Path, help="an episode .rrd written by run_demo.py")
    parser.add_argument("--time", type=float, default=19.6, help="simulated time (s) the viewer shows")
    parser.add_argument("--out", type=Path, default=Path("docs/viewer.png"), help="output PNG")
    parser.add_argument("--width", type=int, default=1600, help="width of the saved PNG (pixels)")
    parser.add_argument("--tab", choices=[t.value for t in CameraTab], default=CameraTab.CAMERA.value,
                        help="the camera tab shown (wrist: the wrist camera's look at the approach)")
    args = parser.parse_args(argv)
    if not args.recording.is_file():
        raise SystemExit(f"error: no recording at {args.recording}; write one with python run_demo.py")
    xvfb = _start_display()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            cut = cut_recording(args.recording, args.time, Path(tmp) / "cut.rrd", CameraTab(args.tab))
            raw = viewer_screenshot(cut, Path(tmp) / "viewer.png")
            print(f"wrote {shrink(raw, args.out, args.width)}")
    finally:
        if xvfb is not None:
            xvfb.terminate()
            xvfb.wait(timeout=10)


if __name__ == "__main__":
    main()
