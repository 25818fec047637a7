"""A long run with a loss, at the tracker level: ``python -m bench.relocalisation_run``.

Synthetic stereo observations (no rendering, so a thousand frames take a minute or two): a
ring of points around the start (place A) and a long strip of points behind it (place B). The
camera maps A, turns round, travels ``--away`` frames along the strip (many keyframes, none
sharing a point with A: the conditions of a long run), is blinded for ``--black`` frames and
comes back to A for ``--back`` frames. Default tracking settings (frame rate 20 Hz).
Prints the frames posed after the blackout, the state changes and when it relocalised.
"""

from __future__ import annotations

import argparse
import inspect
import time
from collections.abc import Iterator

import numpy as np
from numpy.typing import NDArray

from edge.features.types import Keypoints
from edge.slam.frame import Frame
from edge.slam.geometry import transform_points
from edge.slam.local_mapping import LocalMapping, MappingConfig
from edge.slam.map import Map
from edge.slam.stereo_init import StereoInitializer
from edge.slam.tracking import Tracker
from edge.slam.tracking_types import TrackingConfig, TrackingState
from edge.transforms import invert_T, make_T, so3_exp
from edge.types import RectifiedCamera

F64 = NDArray[np.float64]
CAMERA = RectifiedCamera(752, 480, 458.0, 458.0, 376.0, 240.0, 0.12)
PERIOD_NS = 50_000_000


def _points(away: int, rng: np.random.Generator) -> tuple[F64, NDArray[np.uint8]]:
    ang = rng.uniform(-np.pi, np.pi, 6000)
    r = rng.uniform(3, 8, 6000)
    ring = np.c_[r * np.sin(ang), rng.uniform(-2.5, 2.5, 6000), r * np.cos(ang)]
    n_strip = 20 * away
    strip = np.c_[rng.uniform(-0.05 * away - 3, 2, n_strip), rng.uniform(-2.5, 2.5, n_strip),
                  rng.uniform(-8, -3, n_strip)]
    xyz = np.vstack([ring, strip])
    return xyz, rng.integers(0, 256, (xyz.shape[0], 32), dtype=np.uint8)


def _T_cam_world(yaw: float, x: float) -> F64:
    return invert_T(make_T(so3_exp(np.array([0.0, yaw, 0.0])), np.array([x, 0.0, 0.0])))


def _poses(away: int, black: int, back: int) -> list[F64 | None]:
    out: list[F64 | None] = [_T_cam_world(0.0, 0.01 * i) for i in range(20)]
    out += [_T_cam_world(np.pi * (i + 1) / 60, 0.2) for i in range(60)]
    out += [_T_cam_world(np.pi, 0.2 - 0.05 * i) for i in range(away)]
    out += [None] * black
    out += [_T_cam_world(0.3 * np.sin(i / 40), 0.05 + 0.2 * np.sin(i / 60)) for i in range(back)]
    return out


def _frame(index: int, T: F64 | None, xyz: F64, desc: NDArray[np.uint8], *,
           octave: NDArray[np.int32], rng: np.random.Generator) -> Frame:
    if T is None:
        e = np.zeros(0)
        return Frame(index, index * PERIOD_NS, Keypoints.empty(), e, e, CAMERA)
    cam = CAMERA
    Xc = transform_points(T, xyz)
    z = np.where(Xc[:, 2] > 0.1, Xc[:, 2], 1.0)
    u = cam.fx * Xc[:, 0] / z + cam.cx
    v = cam.fy * Xc[:, 1] / z + cam.cy
    idx = np.flatnonzero((Xc[:, 2] > 0.5) & (u >= 2) & (u < cam.width - 2) & (v >= 2)
                         & (v < cam.height - 2))
    n = idx.shape[0]
    xy = (np.c_[u[idx], v[idx]] + rng.normal(0, 0.2, (n, 2))).astype(np.float32)
    d = desc[idx].copy()
    flips = rng.integers(0, 256, (n, 3))
    for c in range(3):
        d[np.arange(n), flips[:, c] // 8] ^= (1 << (flips[:, c] % 8)).astype(np.uint8)
    ur = u[idx] - cam.bf / z[idx] + rng.normal(0, 0.2, n)
    kps = Keypoints(xy, octave[idx], np.zeros(n, np.float32), np.ones(n, np.float32), d)
    return Frame(index, index * PERIOD_NS, kps, ur, cam.bf / (xy[:, 0] - ur), cam)


def run(away: int, black: int, back: int, seed: int = 0) -> Iterator[str]:
    """Track the sequence; yields the report lines."""
    rng = np.random.default_rng(seed)
    xyz, desc = _points(away, rng)
    octave = np.asarray(rng.integers(0, 4, size=xyz.shape[0]), dtype=np.int32)
    poses = _poses(away, black, back)
    m = Map()
    tracker = Tracker(m, StereoInitializer(300), LocalMapping(m, MappingConfig(), None),
                      TrackingConfig())
    # trackers from before blind frames existed are given the blind frames as empty frames
    knows_blind = "blind" in inspect.signature(tracker.track).parameters
    first_back = len(poses) - back
    posed_after, first_posed = 0, None
    t0 = time.perf_counter()
    for i, T in enumerate(poses):
        f = _frame(i, T, xyz, desc, octave=octave, rng=rng)
        r = tracker.track(f, blind="black") if T is None and knows_blind else tracker.track(f)
        if i >= first_back and r.T_world_cam is not None and r.state is TrackingState.OK:
            posed_after += 1
            first_posed = i if first_posed is None else first_posed
    yield (f"{len(poses)} frames ({away} away, {black} blind, {back} back) in "
           f"{time.perf_counter() - t0:.0f} s; {len(m.keyframes)} keyframes, map id {m.map_id}")
    yield (f"after the blackout: {posed_after} / {back} frames posed "
           f"({100.0 * posed_after / back:.1f} %)")
    if first_posed is not None:
        yield (f"first pose {first_posed - first_back} frames after the blackout "
               f"(frame {first_posed})")
    changes = tracker.state_changes
    yield f"state changes: {len(changes)}"
    for _, msg in changes[:6]:
        yield f"  {msg}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.relocalisation_run",
                                description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("--away", type=int, default=600, help="frames along the strip (600)")
    p.add_argument("--black", type=int, default=40, help="blind frames (40)")
    p.add_argument("--back", type=int, default=400, help="frames back at the start (400)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    for line in run(args.away, args.black, args.back, args.seed):
        print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
