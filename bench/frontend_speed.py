"""Cost and accuracy of the feature front end (ORB on both images + stereo matching).

Run: ``python -m bench.frontend_speed [--frames 30] [--recording recordings/easy_dragon]
[--scene easy_dragon] [--cv-threads 1]``. Two inputs:

* the committed 752x480 recording (JPEG-decoded, as ``edge-slam --replay`` sees it), and
* a rendered 1280x720 scene (``bench.scenes`` ``SceneParams(scene, preset='1280x720')``).

For each it prints, as a Markdown table, the MEDIAN over frames of:

* per-thread CPU milliseconds (``time.thread_time``) of extracting the left image, the right
  image and stereo matching, each run alone on the calling thread;
* wall milliseconds of ``StereoFrontend.process`` (right image in the worker thread);
* keypoints per image and the fraction of left keypoints with a stereo match.

On rendered frames (which carry the true inverse depth) it also prints the stereo accuracy:
median ``|disparity - fx * b / z|`` over matched keypoints, and the share off by more than one
pixel of the keypoint's pyramid level ("wrong"). The machine may be shared: CPU time per thread
and medians are used so that other processes disturb the numbers little; compare rows of one run.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from bench.scenes.catalog import SceneParams, build_scene
from bench.scenes.sequence import SequenceRenderer
from edge.calib.rectify import Rectifier
from edge.features.frontend import StereoFrontend
from edge.features.orb import OrbExtractor
from edge.features.stereo_match import match_stereo
from edge.features.types import LEVEL_SCALE, StereoKeypoints
from edge.sources.replay import open_replay
from edge.types import GrayImage, RectifiedCamera

Pair = tuple[GrayImage, GrayImage]


@dataclass(frozen=True)
class SpeedRow:
    """Median costs of one input (milliseconds; ``n_kp`` keypoints per left image)."""

    label: str
    extract_left_cpu: float
    extract_right_cpu: float
    match_cpu: float
    frontend_wall: float
    n_kp: float
    matched: float

    @property
    def total_cpu(self) -> float:
        return self.extract_left_cpu + self.extract_right_cpu + self.match_cpu


@dataclass(frozen=True)
class AccuracyRow:
    """Stereo accuracy against the true disparity, pooled over frames."""

    label: str
    median_abs_err_px: float
    wrong_pct: float
    matched_pct: float
    n_matches: int


def recording_pairs(path: Path, n: int) -> tuple[list[Pair], RectifiedCamera]:
    """``n`` rectified pairs spread over the recording at ``path``, and its camera."""
    src = open_replay(path)
    rect = Rectifier(src.calibration)
    step = max(1, len(src) // n)
    pairs = []
    for i in range(0, min(len(src), n * step), step):
        f = rect.rectify(src[i])
        pairs.append((f.left, f.right))
    return pairs, rect.camera


def rendered_frames(
    scene_name: str, preset: str, n: int
) -> tuple[list[Pair], list[NDArray[np.float32]], RectifiedCamera]:
    """``n`` rendered pairs of a scene, the true inverse depth of each left image, the camera."""
    scene = build_scene(SceneParams(scene_name, preset=preset, frames=n))
    renderer = SequenceRenderer(scene)
    pairs, inv_depths = [], []
    for i in range(n):
        f = renderer.frame(i)
        pairs.append((f.left, f.right))
        inv_depths.append(renderer.views(i)[0].inv_depth)
    return pairs, inv_depths, scene.camera


def measure_speed(label: str, pairs: Sequence[Pair], camera: RectifiedCamera,
                  repeats: int = 2) -> SpeedRow:
    """Median per-stage costs of the front end over ``pairs`` (each pair run ``repeats`` times)."""
    left_ex, right_ex = OrbExtractor(), OrbExtractor()
    cpu: list[tuple[float, float, float]] = []
    wall: list[float] = []
    n_kp: list[int] = []
    matched: list[float] = []
    with StereoFrontend(camera, parallel=True) as frontend:
        frontend.process(*pairs[0])  # warm-up: thread start, first allocations
        for _ in range(repeats):
            for left, right in pairs:
                t0 = time.thread_time()
                kl, pl = left_ex.extract(left)
                t1 = time.thread_time()
                kr, pr = right_ex.extract(right)
                t2 = time.thread_time()
                sk = match_stereo(kl, pl, kr, pr, camera)
                t3 = time.thread_time()
                cpu.append(((t1 - t0) * 1e3, (t2 - t1) * 1e3, (t3 - t2) * 1e3))
                w0 = time.perf_counter()
                frontend.process(left, right)
                wall.append((time.perf_counter() - w0) * 1e3)
                n_kp.append(len(kl))
                matched.append(float(sk.matched.mean()) if len(sk) else 0.0)
    med = [statistics.median(c[i] for c in cpu) for i in range(3)]
    return SpeedRow(label, med[0], med[1], med[2], statistics.median(wall),
                    statistics.median(n_kp), statistics.median(matched))


def disparity_errors(sk: StereoKeypoints, inv_depth: NDArray[np.float32],
                     camera: RectifiedCamera) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
    """Disparity error (px) of each matched keypoint against ``fx * b * inv_depth``, and octaves.

    Keypoints whose 3x3 neighbourhood spans a depth edge (inverse depth varying by more than
    5 %) are left out: their true disparity is not defined to a pixel.
    """
    m = sk.matched
    xy = sk.left.xy[m]
    xi = np.clip(np.rint(xy[:, 0]).astype(np.intp), 1, inv_depth.shape[1] - 2)
    yi = np.clip(np.rint(xy[:, 1]).astype(np.intp), 1, inv_depth.shape[0] - 2)
    near = np.stack([inv_depth[yi + dy, xi + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
    centre = near[4]
    smooth = (centre > 0) & (near.max(axis=0) - near.min(axis=0) <= 0.05 * centre)
    # True disparity at the exact sub-pixel position: bilinear in the inverse depth.
    truth = camera.bf * cv2.remap(inv_depth, xy[:, 0:1].copy(), xy[:, 1:2].copy(),
                                  cv2.INTER_LINEAR)[:, 0]
    disp = xy[:, 0].astype(np.float64) - sk.u_right[m]
    return (disp - truth)[smooth], sk.left.octave[m][smooth]


def measure_accuracy(label: str, pairs: Sequence[Pair], inv_depths: Sequence[NDArray[np.float32]],
                     camera: RectifiedCamera) -> AccuracyRow:
    """Stereo accuracy of the front end over rendered ``pairs`` with true inverse depths."""
    errs, octs, matched = [], [], []
    with StereoFrontend(camera, parallel=False) as frontend:
        for (left, right), inv in zip(pairs, inv_depths, strict=True):
            sk = frontend.process(left, right).stereo
            e, o = disparity_errors(sk, inv, camera)
            errs.append(e)
            octs.append(o)
            matched.append(float(sk.matched.mean()))
    err, octave = np.concatenate(errs), np.concatenate(octs)
    wrong = np.abs(err) > LEVEL_SCALE[octave]
    return AccuracyRow(label, float(np.median(np.abs(err))), 100.0 * float(wrong.mean()),
                       100.0 * statistics.median(matched), int(err.size))


def speed_table(rows: Sequence[SpeedRow]) -> str:
    """Markdown table of speed rows."""
    out = ["| input | extract left CPU ms | extract right CPU ms | match CPU ms | total CPU ms "
           "| frontend wall ms | keypoints | matched |",
           "|---|---:|---:|---:|---:|---:|---:|---:|"]
    out += [f"| {r.label} | {r.extract_left_cpu:.2f} | {r.extract_right_cpu:.2f} | "
            f"{r.match_cpu:.2f} | {r.total_cpu:.2f} | {r.frontend_wall:.2f} | {r.n_kp:.0f} | "
            f"{100 * r.matched:.0f} % |" for r in rows]
    return "\n".join(out)


def accuracy_table(rows: Sequence[AccuracyRow]) -> str:
    """Markdown table of accuracy rows."""
    out = ["| input | median abs disparity error px | wrong (> 1 level px) | matched | matches |",
           "|---|---:|---:|---:|---:|"]
    out += [f"| {r.label} | {r.median_abs_err_px:.3f} | {r.wrong_pct:.2f} % | "
            f"{r.matched_pct:.0f} % | {r.n_matches} |" for r in rows]
    return "\n".join(out)


def run(args: argparse.Namespace, say: Callable[[str], None]) -> None:
    """Measure and report through ``say`` (one Markdown block per table)."""
    cv2.setNumThreads(args.cv_threads)
    rec_pairs, rec_cam = recording_pairs(Path(args.recording), args.frames)
    hd_pairs, hd_inv, hd_cam = rendered_frames(args.scene, "1280x720", args.frames)
    vga_pairs, vga_inv, vga_cam = rendered_frames(args.scene, "752x480", args.frames)
    say(f"cv2 threads: {args.cv_threads}; {args.frames} frames; medians\n")
    say(speed_table([
        measure_speed(f"{Path(args.recording).name} 752x480 (recording)", rec_pairs, rec_cam),
        measure_speed(f"{args.scene} 1280x720 (rendered)", hd_pairs, hd_cam),
    ]))
    say("")
    say(accuracy_table([
        measure_accuracy(f"{args.scene} 752x480 (rendered)", vga_pairs, vga_inv, vga_cam),
        measure_accuracy(f"{args.scene} 1280x720 (rendered)", hd_pairs, hd_inv, hd_cam),
    ]))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.frontend_speed",
                                     description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--frames", type=int, default=30, help="frames per input (default 30)")
    parser.add_argument("--recording", default="recordings/easy_dragon",
                        help="752x480 recording to time (default recordings/easy_dragon)")
    parser.add_argument("--scene", default="easy_dragon",
                        help="scene rendered at 1280x720 and 752x480 (default easy_dragon)")
    parser.add_argument("--cv-threads", type=int, default=1,
                        help="cv2.setNumThreads (default 1: per-thread CPU is then exact)")
    args = parser.parse_args(argv)
    run(args, print)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
