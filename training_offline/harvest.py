"""Step 1, harvest: the SLAM's inliers and outliers of every frame, merged over N runs.

The runtime's monocular SLAM (left images only) runs ``N`` times on one recording, in parallel
processes (``edge-slam --replay REC --mono --outlier-log FILE --no-publish``), each writing an
outlier log (edge/record/outlier_log.py). The SLAM is not deterministic (local mapping runs in its
own thread), so the runs differ a little; a keypoint location that only some runs label is noise
that would make spurious clusters. Merging, per frame:

* every labelled keypoint of every run falls in a cell of a ``grid_px`` pixel grid;
* a cell is kept when at least ``min_runs`` of the ``N`` runs labelled a keypoint in it;
* the kept cell is one point at the mean position of its keypoints, an *outlier* when at least
  half of the runs that saw it called it one.

The camera rotation of every frame comes from the run that tracked most frames (rotations of
different runs live in different world frames, so they are never mixed); ``map_id`` is kept, since
a relative rotation between two frames is meaningful only within one map.

Only the SLAM's own output is read here: never the recording's ground truth.
"""

from __future__ import annotations

import logging
import math
import subprocess
import sys
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from edge.errors import EdgeError
from edge.features.orb import features_for_size
from edge.record.outlier_log import OutlierLogFrame, OutlierLogReader

log = logging.getLogger(__name__)

F64 = NDArray[np.float64]


class HarvestError(EdgeError):
    """The SLAM could not produce usable labels for a recording."""


@dataclass(frozen=True)
class Harvest:
    """Merged labels of one recording.

    ``frame_index``, ``t_ns``, ``map_id`` are ``(n,)`` per frame of the recording (in order);
    ``T_world_cam`` is ``(n, 4, 4)`` (monocular: translation up to one scale per map), NaN where
    the reference run did not track the frame;
    points of frame ``i`` are ``xy[offsets[i]:offsets[i+1]]`` (``(m, 2)`` float32 pixels of the
    rectified left image) with ``inlier`` (``(m,)`` bool); ``K`` is the rectified camera matrix.
    """

    frame_index: NDArray[np.int64]
    t_ns: NDArray[np.int64]
    map_id: NDArray[np.int64]
    T_world_cam: F64
    offsets: NDArray[np.int64]
    xy: NDArray[np.float32]
    inlier: NDArray[np.bool_]
    K: F64
    width: int
    height: int
    runs: int
    min_runs: int

    def __len__(self) -> int:
        return int(self.frame_index.shape[0])

    def points(self, i: int) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        """``(xy, inlier)`` of frame position ``i``."""
        a, b = int(self.offsets[i]), int(self.offsets[i + 1])
        return self.xy[a:b], self.inlier[a:b]

    def tracked(self) -> NDArray[np.bool_]:
        """``(n,)``: True where the frame has a rotation."""
        return np.isfinite(self.T_world_cam[:, 0, 0])

    @property
    def R_world_cam(self) -> F64:
        """``(n, 3, 3)`` rotations (NaN where untracked)."""
        return self.T_world_cam[:, :3, :3]

    def to_arrays(self) -> dict[str, NDArray[np.generic]]:
        return {
            "frame_index": self.frame_index, "t_ns": self.t_ns, "map_id": self.map_id,
            "T_world_cam": self.T_world_cam, "offsets": self.offsets, "xy": self.xy,
            "inlier": self.inlier, "K": self.K,
            "shape": np.array([self.width, self.height, self.runs, self.min_runs], np.int64),
        }

    @staticmethod
    def from_arrays(a: dict[str, NDArray[np.generic]]) -> Harvest:
        w, h, runs, min_runs = (int(v) for v in a["shape"])
        return Harvest(
            frame_index=np.asarray(a["frame_index"], np.int64),
            t_ns=np.asarray(a["t_ns"], np.int64), map_id=np.asarray(a["map_id"], np.int64),
            T_world_cam=np.asarray(a["T_world_cam"], np.float64),
            offsets=np.asarray(a["offsets"], np.int64), xy=np.asarray(a["xy"], np.float32),
            inlier=np.asarray(a["inlier"], bool), K=np.asarray(a["K"], np.float64),
            width=w, height=h, runs=runs, min_runs=min_runs,
        )


def default_min_runs(runs: int) -> int:
    """A location must be labelled in a majority of the runs (1 of 1, 2 of 3, 3 of 5)."""
    return max(1, math.ceil(runs / 2))


def default_grid_px(width: int) -> float:
    """4 px at 1280 wide, scaled with the image width (about 2.4 px at 752)."""
    return 4.0 * width / 1280.0


# -- running the SLAM ------------------------------------------------------------------------
def harvest_features(width: int, height: int, scale: float) -> int:
    """Keypoint budget of a labelling run: ``scale`` times the runtime's for the image size.

    Offline, time is cheap and labels are not: a denser set of keypoints puts more labelled
    matches on a small object (easy_dragon, about 3,000 px at 752x480: 5-10 labelled matches
    at the runtime's 1,200 keypoints, 25-33 at twice that), so its outliers form a cluster a
    window can score.
    """
    return max(1, round(scale * features_for_size(width, height)))


def slam_command(recording: Path, log_path: Path, features: int | None = None) -> list[str]:
    """The runtime's command line for one labelling run (``features``: its keypoint budget,
    None for the runtime's default). The runs already fill the cores side by side, so each
    keeps its front end in its own threads (no front-end processes)."""
    cmd = [sys.executable, "-m", "edge.cli", "--replay", str(recording), "--mono",
           "--mask", "none", "--outlier-log", str(log_path), "--no-publish",
           "--frontend-processes", "0"]
    return cmd if features is None else [*cmd, "--features", str(features)]


def run_slam(recording: Path, out_dir: Path, runs: int, jobs: int,
             on_done: Callable[[int], None] | None = None,
             features: int | None = None) -> list[Path]:
    """Run the monocular SLAM ``runs`` times (``jobs`` at once); the outlier logs' paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"run{r}.olog" for r in range(runs)]

    def one(r: int) -> None:
        cmd = slam_command(recording, paths[r], features)
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        (out_dir / f"run{r}.log").write_text(proc.stdout + proc.stderr)
        if proc.returncode != 0:
            last = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise HarvestError(f"{recording}: the SLAM failed in run {r} (exit "
                               f"{proc.returncode}): {last}")
        if on_done is not None:
            on_done(r)

    with ThreadPoolExecutor(max(1, jobs)) as pool:
        for f in [pool.submit(one, r) for r in range(runs)]:
            f.result()
    return paths


# -- merging ---------------------------------------------------------------------------------
def _camera_matrix(meta: dict[str, object], path: Path) -> tuple[F64, int, int]:
    cam = meta.get("camera")
    if not isinstance(cam, dict):
        raise HarvestError(f"{path}: outlier log header has no camera")
    K = np.array([[cam["fx"], 0.0, cam["cx"]], [0.0, cam["fy"], cam["cy"]], [0.0, 0.0, 1.0]],
                 np.float64)
    return K, int(cam["width"]), int(cam["height"])


def merge_runs(logs: list[list[OutlierLogFrame]], K: F64, width: int, height: int,
               min_runs: int, grid_px: float) -> Harvest:
    """Merge the frame records of several runs of the same recording (see the module doc)."""
    runs = len(logs)
    if runs == 0:
        raise HarvestError("no runs to merge")
    index = sorted({f.frame_index for run in logs for f in run})
    pos = {fi: i for i, fi in enumerate(index)}
    n = len(index)
    t_ns = np.zeros(n, np.int64)
    per_run: list[dict[int, OutlierLogFrame]] = []
    for run in logs:
        by = {f.frame_index: f for f in run}
        per_run.append(by)
        for f in run:
            t_ns[pos[f.frame_index]] = f.t_ns
    tracked_counts = [sum(f.T_world_cam is not None for f in run) for run in logs]
    ref = int(np.argmax(tracked_counts))
    T = np.full((n, 4, 4), np.nan)
    map_id = np.full(n, -1, np.int64)
    for f in logs[ref]:
        i = pos[f.frame_index]
        map_id[i] = f.map_id
        if f.T_world_cam is not None:
            T[i] = f.T_world_cam
    cols = math.ceil(width / grid_px) + 1
    xy_out: list[NDArray[np.float32]] = []
    in_out: list[NDArray[np.bool_]] = []
    offsets = np.zeros(n + 1, np.int64)
    for i, fi in enumerate(index):
        cells, xs, ys, outl, run_of = [], [], [], [], []
        for r, by in enumerate(per_run):
            record = by.get(fi)
            if record is None or len(record.entries) == 0:
                continue
            e = record.entries
            x = e["x"].astype(np.float64)
            y = e["y"].astype(np.float64)
            c = np.floor(y / grid_px).astype(np.int64) * cols + np.floor(x / grid_px).astype(
                np.int64)
            cells.append(c)
            xs.append(x)
            ys.append(y)
            outl.append(e["inlier"] == 0)
            run_of.append(np.full(c.shape[0], r, np.int64))
        if not cells:
            xy_out.append(np.zeros((0, 2), np.float32))
            in_out.append(np.zeros(0, bool))
            offsets[i + 1] = offsets[i]
            continue
        c = np.concatenate(cells)
        x = np.concatenate(xs)
        y = np.concatenate(ys)
        o = np.concatenate(outl)
        rr = np.concatenate(run_of)
        uniq, inv = np.unique(c, return_inverse=True)
        # distinct runs per cell: unique (cell, run) pairs
        pair = np.unique(inv * runs + rr)
        runs_per_cell = np.bincount(pair // runs, minlength=uniq.shape[0])
        # outlier vote per (cell, run): a run votes outlier if any of its keypoints there is one
        pair_out = np.zeros(uniq.shape[0] * runs, bool)
        np.logical_or.at(pair_out, inv * runs + rr, o)
        out_votes = pair_out.reshape(-1, runs).sum(axis=1)
        cnt = np.bincount(inv, minlength=uniq.shape[0]).astype(np.float64)
        mx = np.bincount(inv, weights=x, minlength=uniq.shape[0]) / cnt
        my = np.bincount(inv, weights=y, minlength=uniq.shape[0]) / cnt
        keep = runs_per_cell >= min_runs
        is_out = out_votes * 2 >= runs_per_cell
        xy_out.append(np.stack([mx[keep], my[keep]], axis=1).astype(np.float32))
        in_out.append(~is_out[keep])
        offsets[i + 1] = offsets[i] + int(keep.sum())
    return Harvest(
        frame_index=np.asarray(index, np.int64), t_ns=t_ns, map_id=map_id, T_world_cam=T,
        offsets=offsets,
        xy=np.concatenate(xy_out) if xy_out else np.zeros((0, 2), np.float32),
        inlier=np.concatenate(in_out) if in_out else np.zeros(0, bool),
        K=K, width=width, height=height, runs=runs, min_runs=min_runs,
    )


def read_logs(paths: list[Path]) -> tuple[list[list[OutlierLogFrame]], F64, int, int]:
    """Read the runs' logs; the camera matrix and image size from the first."""
    logs: list[list[OutlierLogFrame]] = []
    K = np.eye(3)
    w = h = 0
    for k, p in enumerate(paths):
        reader = OutlierLogReader(p)
        if k == 0:
            K, w, h = _camera_matrix(reader.meta, p)
        logs.append(reader.frames())
    return logs, K, w, h


def check_initialised(logs: list[list[OutlierLogFrame]], recording: Path) -> None:
    """One clear error when no run ever tracked a frame."""
    if all(f.T_world_cam is None for run in logs for f in run):
        raise HarvestError(
            f"{recording}: the monocular SLAM never initialised in {len(logs)} run(s): the "
            "trainer needs a recording in which the camera moves (translates) while the scene "
            "is still, so that a map of the object exists before it moves")
