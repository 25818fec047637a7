"""Size and replay speed of the native recording's frame encodings, on rendered scenes.

Run: ``python -m bench.recording_formats [--frames 40] [--scene hard_dragon]``. For each preset
(752x480, 1280x720) it renders ``--frames`` frames of the scene, writes them with every encoding
(``jpeg`` at several qualities, ``png``, ``gray8``, ``yuyv``) and reads them back through
:class:`edge.sources.recording.RecordingReader`. It prints a Markdown table: KiB per stereo frame,
write and read frames/s (one process, OpenCV on one thread), mean absolute error of the decoded
left image. Timings on a shared machine are noisy: compare rows of one run.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from bench.scenes.catalog import SceneParams, build_scene
from bench.scenes.sequence import SequenceRenderer, calibration
from edge.record.writer import RecordingWriter
from edge.sources.recording import RecordingReader
from edge.types import StereoFrame

OPTIONS: tuple[tuple[str, int], ...] = (
    ("jpeg", 72),
    ("jpeg", 90),
    ("png", 0),
    ("gray8", 0),
    ("yuyv", 0),
)


def measure(scene_name: str, preset: str, n_frames: int, root: Path) -> list[str]:
    """Table rows (Markdown) for one scene at one preset."""
    scene = build_scene(SceneParams(scene_name, preset=preset, frames=n_frames))
    renderer = SequenceRenderer(scene)
    frames: list[StereoFrame] = [renderer.frame(i) for i in range(n_frames)]
    calib = calibration(scene)
    rows = []
    for encoding, quality in OPTIONS:
        folder = root / f"{encoding}{quality or ''}_{preset}"
        t0 = time.perf_counter()
        with RecordingWriter(folder, calib, encoding=encoding, jpeg_quality=quality or 90) as w:
            for f in frames:
                w.write(StereoFrame(f.index, f.t_ns, f.left, f.right))
        write_fps = n_frames / (time.perf_counter() - t0)
        kib = (folder / "frames.bin").stat().st_size / n_frames / 1024
        reader = RecordingReader(folder)
        t0 = time.perf_counter()
        decoded = list(reader)
        read_fps = n_frames / (time.perf_counter() - t0)
        reader.close()
        pairs = zip(decoded, frames, strict=True)
        err = np.mean([np.abs(d.left.astype(np.int16) - f.left).mean() for d, f in pairs])
        name = f"{encoding} q{quality}" if quality else encoding
        rows.append(
            f"| {preset} | {name} | {kib:.1f} | {write_fps:.0f} | {read_fps:.0f} | {err:.2f} |"
        )
        shutil.rmtree(folder)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.recording_formats")
    parser.add_argument("--scene", default="hard_dragon")
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--presets", nargs="+", default=["752x480", "1280x720"])
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    print("| preset | encoding | KiB/frame | write frames/s | read frames/s | mean abs error |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for preset in args.presets:
            for row in measure(args.scene, preset, args.frames, Path(tmp)):
                print(row, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
