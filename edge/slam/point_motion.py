"""Stereo points that moved: the check a keyframe's new close points pass before they enter the map.

A stereo keyframe turns its untracked close keypoints into map points at once, from one frame's
depth (ORB-SLAM2's ``CreateNewKeyFrame``). A keypoint on a moving object that the dynamic mask
missed becomes a point then, is tracked as an inlier on the next frames (the object moves a few
pixels per frame, within the tracker's tolerance) and drags the camera along with the object:
the consensus inversion enters the map this way. On the long hard_dromedary sequence 43 % of the
candidate close points of the keyframes lay on the dromedary, and creating none of those (an
oracle, with the ground-truth mask) took the stereo ATE from 27.6 to 3.2 mm (BENCHMARKS.md,
"new close points that moved").

The check asks what the paper's outlier signal asks, one step earlier: is the point where a
static point would be? Each candidate's stereo point, carried into a frame tracked a little
earlier (about 0.15 s) by the two poses, must land on a keypoint of that frame with a similar
descriptor within ``max_level_px`` pixels of the keypoint's level. A static corner does (up to
its depth noise and the poses' error); a corner on a moving object is displaced by the object's
own motion over that time; a corner the earlier frame did not detect cannot be vouched for and
waits for a later keyframe. Static points held back this way are made later by the next
keyframes or by local mapping's triangulation, so the cost is a few points, not tracking.

A second, longer look back (:data:`LONG_CHECK_SPAN_S`, about 0.6 s) catches what moves too
slowly to leave the tolerance in 0.15 s: a part of an object the mask missed, drifting a few
pixels a second (the dragon's wing in front of a still camera). There a point is held back only
when the older frame *saw it elsewhere*: a corner that frame did not detect (the camera moved
on, or it was hidden) is judged by the short check alone, so a moving camera keeps its new
points.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from edge.features.types import LEVEL_SCALE
from edge.slam.frame import Frame
from edge.slam.geometry import backproject_stereo, project, transform_points
from edge.slam.keyframe import KeyFrame
from edge.slam.matching import TH_HIGH, ProjectionQuery, search_by_projection

#: Seconds between a keyframe and the earlier frame its new close points are checked against
#: (the paper compares windows 3 frames apart at 30 Hz; 3 frames at 20 Hz).
CHECK_SPAN_S = 0.15
#: Largest displacement, in pixels of the keypoint's pyramid level, of a point that did not move.
MAX_LEVEL_PX = 2.0
#: Search radius (pixels, scaled by the predicted level) for the point's keypoint in the earlier
#: frame: wide enough to find a moving corner, whose displacement is then measured.
SEARCH_RADIUS_PX = 15.0


#: Seconds back to the older frame of the second check (see the module docstring); None: no
#: second check.
LONG_CHECK_SPAN_S: float | None = 0.6


def check_gap_frames(fps: float, span_s: float = CHECK_SPAN_S) -> int:
    """Frames between a keyframe and the frame it is checked against at ``fps`` (``span_s``
    seconds back): at least 1."""
    return max(1, round(span_s * fps))


def level_displacement(kf: KeyFrame, kps: NDArray[np.intp], earlier: Frame) -> NDArray[np.float64]:
    """``(m,)`` how far, in pixels of its pyramid level, keypoint ``kps[i]`` of ``kf`` (with
    stereo depth) lies in ``earlier`` (a tracked frame of the same map) from where a static point
    would be; NaN where ``earlier`` has no matching keypoint.

    Its stereo point is projected into ``earlier`` with that frame's pose and matched there by
    descriptor (ORB-SLAM2's projection search, radius :data:`SEARCH_RADIUS_PX`).
    """
    kps = np.asarray(kps, dtype=np.intp)
    out = np.full(kps.shape[0], np.nan)
    if kps.shape[0] == 0 or len(earlier) == 0 or earlier.T_cam_world is None:
        return out
    cam = kf.camera
    xyz = backproject_stereo(kf.uv[kps], kf.depth_m[kps], kf.T_world_cam, fx=cam.fx, fy=cam.fy,
                             cx=cam.cx, cy=cam.cy)
    query = ProjectionQuery(xyz, kf.keypoints.descriptors[kps],
                            np.linalg.norm(xyz - kf.center, axis=1), kf.keypoints.octave[kps])
    ecam = earlier.camera
    matches, _ = search_by_projection(
        earlier.T_cam_world, query, kp_xy=earlier.uv, kp_octave=earlier.keypoints.octave,
        kp_desc=earlier.keypoints.descriptors, kp_u_right=earlier.u_right,
        available=np.ones(len(earlier), dtype=np.bool_),
        camera_fx_fy_cx_cy_bf=(ecam.fx, ecam.fy, ecam.cx, ecam.cy, ecam.bf),
        image_size=(ecam.width, ecam.height), radius_px=SEARCH_RADIUS_PX, th=TH_HIGH, ratio=0.8,
        grid=earlier.grid(),
    )
    if len(matches) == 0:
        return out
    q, t = matches.query, matches.train
    uv, _ = project(transform_points(earlier.T_cam_world, xyz[q]), ecam.fx, ecam.fy, ecam.cx,
                    ecam.cy)
    moved = np.linalg.norm(uv - earlier.uv[t], axis=1) / LEVEL_SCALE[kf.keypoints.octave[kps[q]]]
    out[q] = moved
    return out


def still_since(
    kf: KeyFrame, kps: NDArray[np.intp], earlier: Frame, *, max_level_px: float = MAX_LEVEL_PX
) -> NDArray[np.bool_]:
    """``(m,)`` True where keypoint ``kps[i]`` of ``kf`` is where a static point would have been
    seen in ``earlier``: a match exists within ``max_level_px`` (:func:`level_displacement`)."""
    d = level_displacement(kf, kps, earlier)
    return np.nan_to_num(d, nan=np.inf) <= max_level_px


def seen_elsewhere(
    kf: KeyFrame, kps: NDArray[np.intp], earlier: Frame, *, max_level_px: float = MAX_LEVEL_PX
) -> NDArray[np.bool_]:
    """``(m,)`` True where ``earlier`` saw keypoint ``kps[i]`` of ``kf`` farther than
    ``max_level_px`` from where a static point would be: it moved. False where it was not seen."""
    d = level_displacement(kf, kps, earlier)
    return np.nan_to_num(d, nan=-np.inf) > max_level_px
