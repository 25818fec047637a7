"""``edge-bench blackout``: a recording with a loss and a return to a mapped place, and its score.

The recording (native format, ground truth included) has three parts:

1. ``--frames`` frames of a room tour: the camera walks from side to side in front of the far
   wall, then turns round (over a quarter of the frames) and walks along the back wall, so that
   where it ends no keyframe sees where it started;
2. ``--black`` black frames (the lens covered; no ground truth);
3. ``--revisit`` frames of the start of the tour again (already mapped), with their
   ground-truth poses, continuing the timestamps.

Score a run with ``--trajectory EST.txt`` (the TUM file of ``edge-slam --replay DIR
--trajectory EST.txt``): frames posed after the blackout, the first posed one (time to
relocalise, in frames and in stream time), and the ATE of the posed revisit frames (no
alignment: the map's frame is the recording's world frame, the first left camera).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from bench.scenes.catalog import PRESETS, SceneParams, build_scene
from bench.scenes.geometry import Matrix, look_at, smoothstep
from bench.scenes.sequence import SequenceRenderer, calibration
from edge.errors import InputError
from edge.record.writer import RecordingWriter
from edge.trajectory import read_tum
from edge.types import StereoFrame

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TourPath:
    """The camera walks from side to side across the room (``walk_m`` either way of the centre,
    one way in ``walk_period_s / 2``), swaying, looking at ``target``; between ``turn_from_s``
    and ``turn_to_s`` the target swings (smoothly) by ``turn_rad`` about the vertical axis."""

    turn_from_s: float
    turn_to_s: float
    turn_rad: float = math.radians(165.0)
    target: tuple[float, float, float] = (0.1, 0.1, 2.2)
    walk_m: float = 1.2
    walk_period_s: float = 16.0

    def pose(self, t_s: float) -> Matrix:
        walk = self.walk_m * math.sin(2 * math.pi * t_s / self.walk_period_s)
        p = np.array([walk + 0.1 * math.sin(0.9 * t_s), 0.04 * math.sin(1.3 * t_s + 1.0),
                      0.25 * math.sin(0.6 * t_s + 2.0)])
        s = smoothstep((t_s - self.turn_from_s) / (self.turn_to_s - self.turn_from_s))
        a = s * self.turn_rad + 0.15 * math.sin(0.7 * t_s)
        tx, ty, tz = self.target
        c, sn = math.cos(a), math.sin(a)
        q = np.array([tx * c + tz * sn, ty, -tx * sn + tz * c])
        return look_at(p, q)

    def moving(self, t_s: float) -> bool:
        return True


@dataclass(frozen=True)
class BlackoutPlan:
    """The three parts (see the module docstring); frame counts."""

    frames: int = 1100
    black: int = 40
    revisit: int = 400

    def check(self) -> None:
        if self.frames < 4:
            raise InputError(None, f"--frames must be at least 4, got {self.frames}")
        if self.black < 0:
            raise InputError(None, f"--black must be >= 0, got {self.black}")
        if not 1 <= self.revisit <= self.frames:
            raise InputError(None, f"--revisit must be in [1, --frames], got {self.revisit}")

    @property
    def first_back(self) -> int:
        """Index of the first frame after the blackout."""
        return self.frames + self.black

    @property
    def total(self) -> int:
        return self.frames + self.black + self.revisit


def blackout_frames(params: SceneParams, plan: BlackoutPlan) -> Iterator[StereoFrame]:
    """The recording's frames, in order (rendered on demand)."""
    plan.check()
    tour = TourPath(0.4 * plan.frames / params.rate_hz, 0.65 * plan.frames / params.rate_hz)
    scene = dataclasses.replace(build_scene(params), camera_motion=tour)
    renderer = SequenceRenderer(scene)
    for i in range(plan.frames):
        yield renderer.frame(i)
    cam = scene.camera
    black = np.zeros((cam.height, cam.width), np.uint8)
    for k in range(plan.frames, plan.first_back):
        yield StereoFrame(k, params.t_ns(k), black, black)
    for j in range(plan.revisit):
        k = plan.first_back + j
        yield dataclasses.replace(renderer.frame(j), index=k, t_ns=params.t_ns(k))


def write_blackout_recording(params: SceneParams, plan: BlackoutPlan, out: Path, *,
                             encoding: str = "jpeg", overwrite: bool = False) -> Path:
    """Render the blackout recording into ``out`` (see :func:`blackout_frames`)."""
    params = dataclasses.replace(params, frames=plan.total)
    params.check()
    meta = {"blackout": {"scene": params.name, "preset": params.preset, "seed": params.seed,
                         "frames": plan.frames, "black": plan.black, "revisit": plan.revisit,
                         "first_back_index": plan.first_back,
                         "first_back_t_ns": params.t_ns(plan.first_back)}}
    scene = build_scene(params)
    with RecordingWriter(Path(out), calibration(scene), encoding=encoding,
                         rate_hz=params.rate_hz, metadata=meta, overwrite=overwrite) as writer:
        for frame in blackout_frames(params, plan):
            writer.write(frame)
    log.info("%s: wrote %d frames (%d tour, %d black, %d revisit)", out, plan.total,
             plan.frames, plan.black, plan.revisit)
    return Path(out)


def score(recording: Path, trajectory: Path) -> dict[str, Any]:
    """How a run (its TUM ``trajectory``) recovered after the blackout of ``recording``."""
    meta_path = recording / "recording.yaml"
    try:
        meta = yaml.safe_load(meta_path.read_text())["metadata"]["blackout"]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        raise InputError(meta_path, "not a blackout recording (edge-bench blackout --out DIR "
                         "makes one)") from None
    rate = float(yaml.safe_load(meta_path.read_text()).get("rate_hz") or 20.0)
    gt = read_tum(recording / "groundtruth.txt")
    est = read_tum(trajectory)
    t0 = int(meta["first_back_t_ns"])
    period = round(1e9 / rate)
    after = est.t_ns >= t0
    posed = np.round((est.t_ns[after] - t0) / period).astype(np.int64)
    n_after = int(meta["revisit"])
    gt_of = {int(t): i for i, t in enumerate(gt.t_ns.tolist())}
    errs = [float(np.linalg.norm(est.positions[i] - gt.positions[gt_of[t]]))
            for i in np.flatnonzero(after).tolist() if (t := int(est.t_ns[i])) in gt_of]
    first = int(posed.min()) if posed.size else None
    return {
        "frames_after": n_after,
        "posed_after": int(posed.size),
        "first_posed_after": first,
        "relocalise_ms": None if first is None else first * 1e3 / rate,
        "ate_after_m": float(np.sqrt(np.mean(np.square(errs)))) if errs else None,
    }


def register(subparsers: Any) -> None:
    """Add the ``blackout`` subcommand to ``edge-bench``'s subparsers."""
    plan = BlackoutPlan()
    p = subparsers.add_parser(
        "blackout", help="render a recording with a blackout and a return to a mapped place, "
        "or score a run on it",
        description="Without --trajectory: render the recording into --out (a room tour, black "
        "frames, the start of the tour again). With --trajectory: score that run's TUM file.")
    p.add_argument("--out", type=Path, required=True, help="the recording folder")
    p.add_argument("--trajectory", type=Path, help="score this TUM estimate of --out")
    p.add_argument("--scene", default="static_book", help="scene (default %(default)s)")
    p.add_argument("--preset", default="752x480", choices=sorted(PRESETS),
                   help="image size (default %(default)s)")
    p.add_argument("--frames", type=int, default=plan.frames,
                   help="frames of the tour (default %(default)s)")
    p.add_argument("--black", type=int, default=plan.black,
                   help="black frames after it (default %(default)s)")
    p.add_argument("--revisit", type=int, default=plan.revisit,
                   help="frames of the tour's start again (default %(default)s)")
    p.add_argument("--rate", type=float, default=20.0, help="Hz (default %(default)s)")
    p.add_argument("--encoding", default="jpeg", choices=("jpeg", "png", "gray8"),
                   help="frame encoding (default %(default)s)")
    p.add_argument("--overwrite", action="store_true", help="replace a recording in --out")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``edge-bench blackout``."""
    if args.trajectory is not None:
        s = score(args.out, args.trajectory)
        first = s["first_posed_after"]
        print(f"after the blackout: {s['posed_after']} / {s['frames_after']} frames posed "
              f"({100.0 * s['posed_after'] / s['frames_after']:.1f} %)")
        if first is None:
            print("never relocalised")
        else:
            print(f"first pose {first} frames after the blackout ({s['relocalise_ms']:.0f} ms "
                  f"of stream time); ATE of the posed frames {1e3 * s['ate_after_m']:.1f} mm")
        return 0
    plan = BlackoutPlan(args.frames, args.black, args.revisit)
    params = SceneParams(name=args.scene, preset=args.preset, rate_hz=args.rate)
    plan.check()
    write_blackout_recording(params, plan, args.out, encoding=args.encoding,
                             overwrite=args.overwrite)
    print(f"wrote {args.out}: {plan.frames} frames of a tour of {args.scene}, {plan.black} "
          f"black, {plan.revisit} of the tour's start again (from frame {plan.first_back})")
    return 0
