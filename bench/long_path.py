"""A long camera path that leaves the start area, and what the SLAM's map does over it.

Two steps (``python -m bench.long_path render|run``):

* ``render --out DIR [--frames 1500]``: the ``static_book`` room with the camera walking
  around an ellipse (1.3 m x 0.9 m half-axes) and looking outwards, so it sweeps all four walls
  and reaches the far side of the room (2.6 m from the start) halfway round; one lap takes
  :data:`LAP_S` seconds. Written as a native recording with ground-truth poses.
* ``run DIR --csv FILE [--plot FILE.png] [--max-keyframes N] [--mono]``: replays it through
  :class:`edge.runtime.EdgeRuntime` (mapping thread on, as on a device) and writes, per
  frame, the tracking state, the position error (after an SE(3) alignment of the whole run
  to the ground truth, computed at the end), the keyframe and map-point counts, the process's
  resident memory and the frame's wall time; the plot shows them over the run.
"""

from __future__ import annotations

import argparse
import csv
import logging
import math
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from bench.scenes.catalog import SceneParams, build_scene
from bench.scenes.geometry import look_at
from bench.scenes.sequence import SequenceRenderer, calibration, metadata
from edge.record.writer import RecordingWriter
from edge.types import StereoFrame

log = logging.getLogger(__name__)

Matrix = NDArray[np.float64]

#: Seconds per lap of the ellipse.
LAP_S = 50.0


@dataclass(frozen=True)
class OrbitPath:
    """Camera on an ellipse in the room's x-z plane, looking outwards (room frame, y down).

    Position ``center + (rx cos a, bob sin 3a, rz sin a)`` with ``a = 2 pi t / lap_s``; the
    camera looks at ``center + 3 (p - center)`` lowered by ``look_down_m`` (it sees the walls
    and a strip of floor).
    """

    center: Matrix = field(default_factory=lambda: np.array([0.0, 0.0, 1.05]))
    rx: float = 1.3
    rz: float = 0.9
    bob_m: float = 0.05
    lap_s: float = LAP_S
    look_down_m: float = 0.3

    def pose(self, t_s: float) -> Matrix:
        a = 2 * math.pi * t_s / self.lap_s
        p = self.center + np.array([self.rx * math.cos(a), self.bob_m * math.sin(3 * a),
                                    self.rz * math.sin(a)])
        target = self.center + 3.0 * (p - self.center)
        target[1] = self.center[1] + self.look_down_m
        return look_at(p, target)

    def moving(self, t_s: float) -> bool:
        return True


def render(out: Path, frames: int, overwrite: bool = False) -> Path:
    """Render the orbit into the native recording ``out`` (returns ``out``)."""
    params = SceneParams("static_book", frames=frames)
    scene = replace(build_scene(params), camera_motion=OrbitPath())
    renderer = SequenceRenderer(scene)
    meta = metadata(scene)
    meta["camera_path"] = (f"ellipse 1.3 m x 0.9 m around the room centre, looking outwards, "
                           f"{LAP_S:.0f} s per lap")
    with RecordingWriter(out, calibration(scene), encoding="jpeg", jpeg_quality=72,
                         rate_hz=params.rate_hz, metadata={"scene": meta},
                         overwrite=overwrite) as writer:
        for frame in renderer.frames(range(frames)):
            writer.write(frame)
            if frame.index % 100 == 0:
                log.info("rendered frame %d / %d", frame.index, frames)
    return out


def _rss_mb() -> tuple[float, float]:
    """Resident memory of this process (MB): anonymous (heap: what the SLAM holds) and file
    backed (mostly the recording's memory-mapped frames, clean pages the kernel can drop)."""
    anon = file = 0.0
    with open(f"/proc/{os.getpid()}/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("RssAnon:"):
                anon = int(line.split()[1]) / 1e3
            elif line.startswith("RssFile:"):
                file = int(line.split()[1]) / 1e3
    return anon, file


def run(recording: Path, csv_path: Path, plot: Path | None, *, max_keyframes: int,
        mono: bool) -> dict[str, float]:
    """Replay ``recording``; write the per-frame CSV (and plot); return summary numbers."""
    from edge.alignment import umeyama
    from edge.calib.rectify import Rectifier
    from edge.mask.base import NullMask
    from edge.runtime import EdgeRuntime, RuntimeConfig
    from edge.sources.replay import open_replay

    source = open_replay(recording)
    rectifier = Rectifier(source.calibration, getattr(source, "rectification", None))
    rt = EdgeRuntime(rectifier, NullMask(), RuntimeConfig(
        mono=mono, fps=float(source.rate_hz or 20.0), max_keyframes=max_keyframes))
    rows: list[dict[str, float]] = []
    gt: dict[int, Matrix] = {}

    def frames() -> Iterator[StereoFrame]:
        for f in source:
            if f.gt_T_world_cam is not None:
                gt[f.index] = rectifier.rectify_pose(f.gt_T_world_cam)
            yield f

    t_last = time.perf_counter()
    est: dict[int, Matrix] = {}
    for r in rt.process_stream(frames()):
        now = time.perf_counter()
        for q in (*r.recovered, r):
            if q.T_world_cam is not None:
                est[q.index] = q.T_world_cam[:3, 3].copy()
        with rt.map.lock:
            n_kf = len(rt.map.keyframes)
            n_pts = rt.map.points.n_alive
        anon, file = _rss_mb()
        rows.append({"frame": r.index, "tracked": int(r.T_world_cam is not None),
                     "map_id": r.map_id, "keyframes": n_kf, "map_points": n_pts,
                     "rss_anon_mb": anon, "rss_file_mb": file,
                     "frame_ms": 1000 * (now - t_last),
                     "track_ms": r.timings_ms.get("track", float("nan"))})
        t_last = now
    rt.close()
    idx = sorted(i for i in est if i in gt)
    E = np.array([est[i] for i in idx])
    G = np.array([gt[i][:3, 3] for i in idx])
    al = umeyama(E, G, with_scale=mono)
    err = np.linalg.norm(al.apply(E) - G, axis=1)
    err_of = dict(zip(idx, err.tolist(), strict=True))
    for row in rows:
        row["error_m"] = err_of.get(int(row["frame"]), float("nan"))
    tmp = csv_path.with_suffix(csv_path.suffix + ".tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    tmp.replace(csv_path)
    summary = {
        "frames": len(rows), "tracked": sum(int(r["tracked"]) for r in rows),
        "ate_m": float(np.sqrt(np.mean(err**2))), "max_keyframes_seen": max(
            r["keyframes"] for r in rows), "final_keyframes": rows[-1]["keyframes"],
        "final_points": rows[-1]["map_points"], "maps": rows[-1]["map_id"] + 1,
        "rss_anon_first_mb": rows[min(100, len(rows) - 1)]["rss_anon_mb"],
        "rss_anon_last_mb": rows[-1]["rss_anon_mb"],
        "rss_file_last_mb": rows[-1]["rss_file_mb"],
        "frame_ms_median": float(np.median([r["frame_ms"] for r in rows])),
        "frame_ms_p99": float(np.percentile([r["frame_ms"] for r in rows], 99)),
        "keyframes_inserted": rt.mapping.stats.keyframes,
    }
    if plot is not None:
        _plot(rows, plot, title=f"{recording.name}, cap {max_keyframes} keyframes"
              + (", mono" if mono else ""))
    return summary


def _plot(rows: list[dict[str, float]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f = np.array([r["frame"] for r in rows])
    fig, ax = plt.subplots(5, 1, figsize=(8, 10), sharex=True)
    ax[0].plot(f, [1000 * r["error_m"] for r in rows])
    ax[0].set_ylabel("position error (mm)")
    ax[1].plot(f, [r["keyframes"] for r in rows])
    ax[1].set_ylabel("keyframes")
    ax[2].plot(f, [r["map_points"] for r in rows])
    ax[2].set_ylabel("map points")
    ax[3].plot(f, [r["rss_anon_mb"] for r in rows], label="anonymous (heap)")
    ax[3].plot(f, [r["rss_file_mb"] for r in rows], label="file-backed (mapped recording)")
    ax[3].set_ylabel("RSS (MB)")
    ax[3].legend(loc="upper left", fontsize="small")
    ms = np.array([r["frame_ms"] for r in rows])
    k = 25
    smooth = np.convolve(ms, np.ones(k) / k, mode="same")
    ax[4].plot(f, ms, lw=0.3, alpha=0.5)
    ax[4].plot(f, smooth)
    ax[4].set_ylabel("frame time (ms)")
    ax[4].set_ylim(0, max(1.0, float(np.percentile(ms, 99.5))))
    ax[4].set_xlabel("frame")
    ax[0].set_title(title)
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=80)
    plt.close(fig)
    tmp.replace(path)


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    ap = argparse.ArgumentParser(prog="python -m bench.long_path", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("render", help="render the long orbit into a recording")
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--frames", type=int, default=1500)
    r.add_argument("--overwrite", action="store_true")
    u = sub.add_parser("run", help="replay it and write per-frame map statistics")
    u.add_argument("recording", type=Path)
    u.add_argument("--csv", type=Path, required=True)
    u.add_argument("--plot", type=Path)
    u.add_argument("--max-keyframes", type=int, default=200)
    u.add_argument("--mono", action="store_true")
    args = ap.parse_args(argv)
    if args.cmd == "render":
        render(args.out, args.frames, args.overwrite)
        return 0
    s = run(args.recording, args.csv, args.plot, max_keyframes=args.max_keyframes,
            mono=args.mono)
    for k, v in s.items():
        print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
