"""``edge-slam --replay DIR | --camera usb|oak``: the runtime's command line.

Parse arguments -> open the source -> ``EdgeRuntime.process_stream`` (rectify, mask, ORB,
stereo matching one frame ahead in a worker thread; tracking with local mapping in its own
thread; publishing; outlier log) -> the TUM trajectory written as it goes (tracked frames only,
input timestamps) -> a summary: frames, tracked %, frames/s, ms per stage, keyframes, map
points, state changes. SIGTERM / Ctrl-C finish the current frame and close every file; under
systemd the service reports READY, pings the watchdog per frame and says STOPPING.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from tqdm import tqdm

from edge.calib.rectify import Rectifier
from edge.cli_util import run_with_error_boundary, setup_logging
from edge.errors import InputError
from edge.features.frontend_pool import auto_frontend_processes
from edge.features.orb import OrbConfig
from edge.ground_truth import GroundTruthTally
from edge.mask.drop_threshold import parse_threshold
from edge.mask.every import EveryNthMask
from edge.mask.model import OnnxMask
from edge.mask.overlay import OverlayWriter
from edge.mask.select import MaskChoice, add_mask_arguments, open_mask
from edge.mask.writer import MaskWriter
from edge.publish.cli_args import add_publish_arguments, publisher_from_args
from edge.record.outlier_log import OutlierLogWriter
from edge.runtime import READ_AHEAD, EdgeRuntime, FrameResult, RuntimeConfig
from edge.slam.point_motion import CHECK_SPAN_S, LONG_CHECK_SPAN_S
from edge.sources.base import CountsDrops, StereoSource
from edge.sources.camera_args import (
    add_camera_arguments,
    add_record_arguments,
    open_camera_or_fail,
    recorder_from_args,
)
from edge.sources.replay import open_replay, replay_kind
from edge.sources.sdnotify import SystemdNotifier
from edge.sources.shutdown import handle_shutdown_signals, until_stopped
from edge.trajectory import TumWriter
from edge.types import StereoFrame

PROG = "edge-slam"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG, description="Stereo (or monocular) feature SLAM on a recording or a camera.",
        epilog="'edge-slam listen --help' for the subscriber.")
    p.add_argument("--replay", type=Path, metavar="DIR",
                   help="a native recording or a EuRoC ASL folder")
    p.add_argument("--mono", action="store_true",
                   help="monocular mode: left image only, two-view initialisation, "
                        "arbitrary scale")
    add_mask_arguments(p)
    p.add_argument("--save-masks", type=Path, metavar="DIR",
                   help="write the mask used for each frame as DIR/<t_ns>.png")
    p.add_argument("--overlay", type=Path, metavar="DIR",
                   help="write every N-th frame with the mask tinted and the kept/dropped "
                        "keypoints drawn, as DIR/<index>_<t_ns>.png")
    p.add_argument("--overlay-every", type=int, default=10, metavar="N",
                   help="frame interval of --overlay (default %(default)s)")
    p.add_argument("--trajectory", type=Path, metavar="OUT",
                   help="write the TUM trajectory (tracked frames only) as it goes")
    p.add_argument("--outlier-log", type=Path, metavar="FILE",
                   help="write every match of every frame with its inlier/outlier label "
                        "(binary, documented in edge/record/outlier_log.py)")
    p.add_argument("--max-frames", type=int, metavar="N", help="stop after N frames")
    p.add_argument("--loop", action="store_true",
                   help="replay: start again at the end (Ctrl-C or --max-frames stops); "
                        "timestamps keep increasing across loops")
    p.add_argument("--features", type=int, metavar="N",
                   help="ORB keypoints per image (default: 1200 at 752x480, scaled by area)")
    p.add_argument("--no-local-ba", action="store_true", help="skip local bundle adjustment")
    p.add_argument("--no-point-motion-check", action="store_true",
                   help="stereo: let a keyframe's new close points into the map without "
                        f"checking that they did not move since a frame {CHECK_SPAN_S:g} s earlier "
                        f"and were not seen elsewhere {LONG_CHECK_SPAN_S or 0:g} s earlier "
                        "(ORB-SLAM2's behaviour; the check keeps objects the mask missed out)")
    p.add_argument("--sync-mapping", action="store_true",
                   help="run local mapping inline after each keyframe instead of in its own "
                        "thread: slower, but the same input always gives the same poses "
                        "(for comparisons and debugging)")
    p.add_argument("--frontend-processes", default="auto", metavar="N|auto",
                   type=_frontend_processes,
                   help="worker processes extracting and matching the features of whole "
                        "frames while this one tracks (0: threads of this process; same "
                        "results either way; default: auto, "
                        f"{auto_frontend_processes()} on this machine)")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    add_camera_arguments(p)
    add_record_arguments(p)
    add_publish_arguments(p)
    return p


def _frontend_processes(text: str) -> int:
    if text == "auto":
        return auto_frontend_processes()
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'auto', got {text!r}") from None
    if not 0 <= n <= 64:
        raise argparse.ArgumentTypeError(f"must be 0..64, got {n}")
    return n


def frames_of(source: StereoSource, loop: bool) -> Iterator[StereoFrame]:
    """The source's frames; with ``loop`` again and again, shifted in time so that timestamps
    keep increasing (one frame period after the last one) and indices keep counting."""
    offset_ns = 0
    index = 0
    while True:
        first = last = None
        n = 0
        for frame in source:
            first = frame.t_ns if first is None else first
            last = frame.t_ns
            n += 1
            yield dataclasses.replace(frame, t_ns=frame.t_ns + offset_ns, index=index)
            index += 1
        if not loop or first is None or last is None:
            return
        period = max(1, (last - first) // max(1, n - 1))
        offset_ns += last - first + period


def camera_drop_line(dropped: int, rate_hz: float | None) -> str:
    """The summary's line about the frames a live camera delivered and the run never processed
    (:class:`edge.sources.newest.NewestFrames`: the front end takes the newest frame)."""
    rate = f"{rate_hz:g} Hz" if rate_hz else ""
    if dropped == 0:
        why = f"the front end kept up with {rate or 'the camera'}"
    else:
        why = f"front end slower than {rate or 'the camera'}"
    return f"  camera     dropped {dropped} frames of the camera ({why})"


def recorded(frames: Iterable[StereoFrame], recorder: Any) -> Iterator[StereoFrame]:
    """``frames``, each written to ``recorder`` (``--record``) as it passes."""
    for frame in frames:
        recorder.write(frame)
        yield frame


def format_summary(what: str, kind: str, rectifier: Rectifier, s: dict[str, Any], *,
                   mono: bool, elapsed: float, interrupted: bool,
                   stopped_by: str | None = None, mask: MaskChoice | None = None) -> str:
    """What the user reads at the end of a run."""
    n = s["frames"]
    cam = rectifier.camera
    pct = 100.0 * s["tracked"] / n if n else 0.0
    verb = "replayed"
    if interrupted:
        verb = "interrupted after"
    elif stopped_by is not None:
        verb = f"stopped ({stopped_by}) after"
    lines = [
        f"{verb} {n} frames from {what} "
        f"({kind}, {cam.width}x{cam.height}, "
        f"{'already rectified' if rectifier.is_identity else 'rectified here'}) with "
        f"{'mono' if mono else 'stereo'} SLAM in {elapsed:.2f} s: "
        f"{n / elapsed if elapsed > 0 else 0.0:.1f} frames/s",
        f"  tracked    {s['tracked']} / {n} frames ({pct:.1f} %) got a pose (tracked = "
        f"estimated, not checked; accuracy is the ground-truth ATE)",
        f"  keyframes  {s['keyframes']}   map points {s['map_points']}   map id {s['map_id']}",
    ]
    if mask is not None:
        lines.append(f"  mask       {mask.label}")
    procs = s.get("frontend_processes", 0)
    if procs:
        lines.append(f"  time per stage (check, rectify and mask run up to {procs + 1} frames "
                     f"ahead of tracking, in a worker thread; read = its wait for the reader "
                     f"thread on a replay; extract and match in {procs} front-end processes, "
                     f"their own times; front_wait = tracking's wait for them):")
    else:
        lines.append("  time per stage (check..match run one frame ahead of tracking, in a "
                     "worker thread; read = its wait for the reader thread on a replay; the "
                     "mask in its own thread alongside extract, which includes mask_wait):")
    for name, mean in s["stage_ms"].items():
        median = s["stage_ms_median"][name]
        lines.append(f"    {name:<9} {mean:8.2f} ms/frame (median {median:.2f})")
    net = mask.provider if mask is not None else None
    per = "frame"
    while net is not None and not isinstance(net, OnnxMask) and hasattr(net, "inner"):
        if isinstance(net, EveryNthMask):
            lines.append(f"    mask computed on {net.computed} frames, reused on {net.reused}")
            per = "computed frame"
        net = net.inner
    if isinstance(net, OnnxMask):
        parts = ", ".join(f"{k} {v:.2f}" for k, v in net.times.mean_ms().items())
        lines.append(f"    mask stages: {parts} ms per {per} (mean)")
    mp = s["mapping"]
    lines.append(f"  local mapping: {mp['keyframes']} keyframes, {mp['ba_runs']} local BAs "
                 f"({mp['ba_ms_mean']:.1f} ms each, {mp['ba_interrupted']} interrupted), "
                 f"{mp['points_created']} points triangulated, {mp['points_culled']} culled")
    lines.append(f"  keyframes removed: {mp['keyframes_culled']} redundant, "
                 f"{mp['keyframes_forgotten']} oldest at the cap")
    if s.get("new_points_held_back"):
        also = (f", or were seen elsewhere {LONG_CHECK_SPAN_S:g} s earlier"
                if LONG_CHECK_SPAN_S else "")
        lines.append(f"  new close points held back: {s['new_points_held_back']} (they moved "
                     f"since a frame {CHECK_SPAN_S:g} s earlier{also}: not static)")
    lines.extend(_blind_lines(s))
    lines.extend(_state_change_lines(s))
    return "\n".join(lines)


#: State changes listed one per line in the summary (all are counted).
SUMMARY_CHANGES = 8


def _counts(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in counts.items() if v)


def _blind_lines(s: dict[str, Any]) -> list[str]:
    """``no image information: 40 frames (black 40): black 1100-1139``, or nothing."""
    counts: dict[str, int] = s.get("blind_frames", {})
    total = sum(counts.values())
    if not total:
        return []
    runs = s.get("blind_runs", [])
    shown = ", ".join(f"{k} {a}" if a == b else f"{k} {a}-{b}" for k, a, b in runs[:6])
    more = f", ... ({len(runs) - 6} more runs)" if len(runs) > 6 else ""
    return [f"  no image information (not tracked): {total} frames ({_counts(counts)}): "
            f"frames {shown}{more}"]


def _state_change_lines(s: dict[str, Any]) -> list[str]:
    """The state changes: how many of each kind, then the first few."""
    changes = s["state_changes"]
    counts: dict[str, int] = s.get("state_change_counts") or {"": len(changes)}
    total = sum(counts.values())
    kinds = _counts(counts) if "" not in counts else ""
    lines = [f"  state changes: {total}" + (f" ({kinds})" if kinds else "")]
    lines.extend(f"    {msg}" for _, msg in changes[:SUMMARY_CHANGES])
    if total > SUMMARY_CHANGES:
        lines.append(f"    ... and {total - SUMMARY_CHANGES} more")
    return lines


def _write_pose(traj: TumWriter | None, r: FrameResult) -> None:
    if traj is None:
        return
    for q in r.recovered:
        if q.T_world_cam is not None:
            traj.write(q.t_ns, q.T_world_cam)
    if r.T_world_cam is not None:
        traj.write(r.t_ns, r.T_world_cam)


def _check_args(args: argparse.Namespace) -> None:
    if (args.replay is None) == (args.camera is None):
        raise InputError(None, "give exactly one source: --replay DIR or --camera usb|oak")
    if args.max_frames is not None and args.max_frames <= 0:
        raise InputError(None, f"--max-frames must be positive, got {args.max_frames}")
    if args.features is not None and args.features < 100:
        raise InputError(None, f"--features must be at least 100, got {args.features}")
    if args.loop and args.replay is None:
        raise InputError(None, "--loop needs --replay")
    if args.overlay_every < 1:
        raise InputError(None, f"--overlay-every must be at least 1, got {args.overlay_every}")


def run(args: argparse.Namespace) -> int:
    _check_args(args)
    kind = replay_kind(args.replay) if args.replay is not None else f"camera {args.camera}"
    notifier = SystemdNotifier()
    with contextlib.ExitStack() as stack:
        stop = stack.enter_context(handle_shutdown_signals())
        source: StereoSource = stack.enter_context(
            # ground-truth masks are decoded only for --mask gt or --record (poses: always)
            open_replay(args.replay, masks=args.mask == "gt" or args.record is not None)
            if args.replay is not None else open_camera_or_fail(args)
        )
        rectifier = Rectifier(source.calibration, source.rectification)
        cam = rectifier.camera
        masks = open_mask(args.mask, recording=args.replay, camera=cam,
                          precision=args.mask_precision, threads=args.mask_threads,
                          margin=args.mask_margin, every=args.mask_every, mono=args.mono,
                          threshold=None if args.mask_threshold is None
                          else parse_threshold(args.mask_threshold))
        publisher = publisher_from_args(args)
        stack.callback(publisher.close)
        recorder = recorder_from_args(args, source)
        if recorder is not None:
            stack.enter_context(recorder)
        outlier_log = None
        if args.outlier_log is not None:
            outlier_log = stack.enter_context(OutlierLogWriter(args.outlier_log, {
                "camera": {"width": cam.width, "height": cam.height, "fx": cam.fx,
                           "fy": cam.fy, "cx": cam.cx, "cy": cam.cy,
                           "baseline_m": cam.baseline_m},
                "mono": bool(args.mono), "source": str(args.replay or kind), "mask": args.mask,
                "mask_model_id": masks.model_id,
            }))
        traj = stack.enter_context(TumWriter(args.trajectory)) if args.trajectory else None
        config = RuntimeConfig(mono=args.mono, local_ba=not args.no_local_ba,
                               check_new_point_motion=not args.no_point_motion_check,
                               threaded_mapping=not args.sync_mapping,
                               n_features=args.features,
                               fps=float(getattr(source, "rate_hz", None) or 20.0),
                               model_id=masks.model_id,
                               frontend_processes=args.frontend_processes)
        overlay = None
        if args.overlay is not None:
            overlay = OverlayWriter(args.overlay, args.overlay_every, masks.model_id,
                                    OrbConfig(n_features=args.features))
        drops: CountsDrops | None = (source if isinstance(source, CountsDrops)
                                     and args.replay is None
                                     and getattr(source, "live", True) else None)
        runtime = EdgeRuntime(
            rectifier, masks.provider, config, publisher=publisher, outlier_log=outlier_log,
            mask_sink=MaskWriter(args.save_masks) if args.save_masks is not None else None,
            overlay=overlay, camera_dropped=(lambda: drops.dropped) if drops else None,
        )
        stack.callback(runtime.close)  # runs first: mapping finishes before files close
        total: int | None = args.max_frames
        if args.replay is not None and not args.loop:
            n_src = len(source)  # type: ignore[arg-type]
            total = min(n_src, args.max_frames or n_src)
        tally = GroundTruthTally()
        frames: Iterable[StereoFrame] = tally.watch(frames_of(source, args.loop))
        if recorder is not None:
            frames = recorded(frames, recorder)
        interrupted = False
        start = time.perf_counter()
        try:
            with tqdm(total=total, unit=" frames", mininterval=0.5, file=sys.stderr) as bar:
                stream = runtime.process_stream(  # a camera: no read-ahead (no stale frames)
                    until_stopped(frames, stop), READ_AHEAD if args.replay is not None else 0)
                for count, r in enumerate(stream, start=1):
                    _write_pose(traj, r)
                    for q in (*r.recovered, r):
                        if q.T_world_cam is not None:
                            tally.tracked(q.t_ns, q.T_world_cam)
                    if count == 1:
                        notifier.ready(f"{r.state.value}")
                    notifier.tick()
                    bar.set_postfix_str(f"{r.state.value}, {r.n_inliers} inliers", refresh=False)
                    bar.update(1)
                    if args.max_frames is not None and count >= args.max_frames:
                        break
        except KeyboardInterrupt:
            interrupted = True
        finally:
            notifier.stopping()
        elapsed = time.perf_counter() - start
        runtime.close()
        what = str(args.replay) if args.replay is not None else f"--camera {args.camera}"
        print(format_summary(what, kind, rectifier, runtime.summary(), mono=args.mono,
                             elapsed=elapsed, interrupted=interrupted,
                             stopped_by=stop.reason if stop.requested else None,
                             mask=masks))
        if drops is not None:
            source.close()  # the reader thread stops: a frame it left untaken counts too
            print(camera_drop_line(drops.dropped, getattr(source, "rate_hz", None)))
        gt_line = tally.summary_line(args.mono)
        if gt_line is not None:
            print(gt_line)
    return 130 if interrupted else 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    return run_with_error_boundary(lambda: run(args), PROG)


if __name__ == "__main__":
    sys.exit(main())
