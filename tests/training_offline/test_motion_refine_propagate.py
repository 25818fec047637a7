"""Motion residuals, the refine step's segmenter and mask propagation, with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from edge.transforms import so3_exp
from tests.training_offline.synthetic import H, K, W, moving_square_video
from training_offline.harvest import Harvest
from training_offline.motion import (
    PairGeometry,
    dense_motion,
    point_motion,
    static_world,
)
from training_offline.propagate import (
    PropagateParams,
    propagate,
    propagate_vote,
    select_anchors,
    source_reach,
    vote_sources,
)
from training_offline.refine import (
    Event,
    RefineParams,
    evidence,
    frames_at,
    group_events,
    merge_boxes,
    refine_event,
)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum()) / max(1, int((a | b).sum()))


def test_epipolar_residual_is_zero_for_static_points_and_large_for_moving_ones() -> None:
    rng = np.random.default_rng(0)
    P = np.c_[rng.uniform(-2, 2, 50), rng.uniform(-1, 1, 50), rng.uniform(3, 9, 50)]
    Ta = np.eye(4)
    Tb = np.eye(4)
    Tb[:3, 3] = [0.2, 0.01, 0.05]  # the camera moves sideways (world from camera b)

    def proj(T: np.ndarray, X: np.ndarray) -> np.ndarray:
        Xc = (X - T[:3, 3]) @ T[:3, :3]
        p = Xc @ K.T
        return p[:, :2] / p[:, 2:3]

    g = PairGeometry.from_poses(K, Ta, Tb)
    assert g.F is not None
    xa, xb = proj(Ta, P), proj(Tb, P)
    assert np.abs(g.residual(xa, xb)).max() < 1e-6
    moved = xb + np.array([0.0, 4.0])  # moving across the (horizontal) epipolar lines
    assert (g.residual(xa, moved) > 3.0).all()


def test_pure_rotation_uses_the_homography() -> None:
    g = PairGeometry.from_poses(K, np.eye(4), np.eye(4))
    assert g.F is None
    x = np.array([[100.0, 100.0]])
    assert g.residual(x, x + np.array([3.0, 4.0]))[0] == pytest.approx(5.0)


def test_point_and_dense_motion_find_the_moving_square() -> None:
    frames, masks = moving_square_video()
    g = PairGeometry.from_poses(K, np.eye(4), np.eye(4))
    res, ok = dense_motion(g, frames[15], frames[18])
    inside, outside = masks[15] & ok, ~masks[15] & ok
    assert np.median(res[inside]) > 5.0
    assert np.median(res[outside]) < 0.5
    pts = np.array([[330.0, 180.0], [100.0, 100.0], [500.0, 300.0]])
    pres, pok = point_motion(g, frames[15], frames[18], pts)
    assert pok.all() and pres[0] > 5.0 and (pres[1:] < 0.5).all()
    # before the onset nothing moves
    res0, ok0 = dense_motion(g, frames[2], frames[5])
    assert np.median(res0[ok0 & masks[2]]) < 0.5


def test_static_world_is_fitted_to_the_images_not_to_a_fooled_slam() -> None:
    """A monocular SLAM that followed a corner-rich object reports a camera motion that makes
    the object look still and the background move; the model fitted to corners spread over the
    image (consensus by area) flags the object and only the object."""
    frames, masks = moving_square_video(speed=2.5)
    a, b = 15, 18  # the square moves 7.5 px to the right between them
    # the SLAM's (wrong) rotation: the one that carries the square's pixels with it
    fooled = np.eye(4)
    fooled[:3, :3] = so3_exp(np.array([0.0, -np.arctan(7.5 / K[0, 0]), 0.0]))
    sq = np.array([[330.0, 180.0], [315.0, 165.0], [345.0, 195.0]])
    bg = np.array([[100.0, 100.0], [500.0, 300.0], [150.0, 300.0], [560.0, 60.0]])
    pts = np.vstack([sq, bg])
    slam = PairGeometry.from_poses(K, np.eye(4), fooled)
    res, ok = point_motion(slam, frames[a], frames[b], pts)
    assert ok.all() and (res[:3] < 1.0).all() and (res[3:] > 5.0).all()  # fooled
    g = static_world(K, np.eye(4), fooled, frames[a], frames[b], bg)
    res, ok = point_motion(g, frames[a], frames[b], pts)
    assert ok.all() and (res[:3] > 5.0).all() and (res[3:] < 0.5).all(), res
    dres, dok = dense_motion(g, frames[a], frames[b])
    assert np.median(dres[masks[a] & dok]) > 5.0
    assert np.median(dres[~masks[a] & dok]) < 0.5


def _still_harvest(n: int) -> Harvest:
    T = np.tile(np.eye(4), (n, 1, 1))
    return Harvest(frame_index=np.arange(n), t_ns=np.arange(n), map_id=np.zeros(n, np.int64),
                   T_world_cam=T, offsets=np.zeros(n + 1, np.int64),
                   xy=np.zeros((0, 2), np.float32), inlier=np.zeros(0, bool), K=K, width=W,
                   height=H, runs=1, min_runs=1)


def test_merge_boxes_and_events() -> None:
    win = np.array([[0, 0, 10, 10], [5, 5, 20, 20], [50, 50, 60, 60]])
    boxes = sorted(merge_boxes(win))
    assert boxes == [(0, 0, 20, 20, 2), (50, 50, 60, 60, 1)]
    dyn = np.array([[3, 0, 0, 10, 10], [4, 2, 2, 12, 12], [4, 100, 100, 110, 110],
                    [20, 0, 0, 10, 10]])
    evs = group_events(dyn, max_gap=3)
    assert len(evs) == 3
    assert sorted(evs[0].boxes) == [3, 4]


def test_refine_segments_the_moving_object_and_propagation_reaches_every_frame() -> None:
    frames, masks = moving_square_video(n=24, onset=12)
    hv = _still_harvest(len(frames))
    ev = Event({15: (260, 110, 420, 260)}, {15: 5})
    refine_event(hv, frames.__getitem__, ev, rate_hz=20.0,
                 p=RefineParams(max_frames_per_event=5),
                 moving=np.zeros(0, bool))
    assert ev.masks, "the motion check found the moving square"
    for i, m in ev.masks.items():
        assert _iou(m, masks[i]) > 0.7, i
    anchors = select_anchors(ev.masks)
    prop = propagate(anchors, frames.__getitem__, len(frames), PropagateParams())
    assert len(prop) == len(frames)
    ious = [_iou(prop[i], masks[i]) for i in range(len(frames))]
    # the still square before the onset is masked too
    assert min(ious[:12]) > 0.7, ious
    assert np.mean(ious) > 0.8, ious
    voted = propagate_vote(anchors, frames.__getitem__, len(frames), PropagateParams(),
                           sources=3)
    assert len(voted) == len(frames)
    assert np.mean([_iou(voted[i], masks[i]) for i in range(len(frames))]) > 0.8


def test_refine_finds_the_object_a_fooled_slam_followed() -> None:
    """The monocular SLAM followed the square once it moved: under its poses the square stands
    still and the background moves. The refine step also measures motion against the model
    fitted to the image and keeps the blob that holds the moving outliers: the square."""
    speed, onset = 2.5, 12
    frames, masks = moving_square_video(n=24, onset=onset, speed=speed)
    n = len(frames)
    T = np.tile(np.eye(4), (n, 1, 1))
    rng = np.random.default_rng(0)
    xy, inlier, moving, offsets = [], [], [], [0]
    for i in range(n):
        shift = speed * max(0, i - onset)
        T[i, :3, :3] = so3_exp(np.array([0.0, -np.arctan(shift / K[0, 0]), 0.0]))
        sq = np.c_[rng.uniform(305, 355, 6) + shift, rng.uniform(155, 205, 6)]
        bg = np.c_[rng.uniform(20, W - 20, 30), rng.uniform(20, H - 20, 30)]
        bg = bg[~masks[i][bg[:, 1].astype(int), bg[:, 0].astype(int)]]
        xy += [sq, bg]
        inlier += [np.zeros(len(sq), bool), np.ones(len(bg), bool)]
        moving += [np.full(len(sq), i > onset), np.zeros(len(bg), bool)]
        offsets.append(offsets[-1] + len(sq) + len(bg))
    hv = Harvest(frame_index=np.arange(n), t_ns=np.arange(n), map_id=np.zeros(n, np.int64),
                 T_world_cam=T, offsets=np.array(offsets, np.int64),
                 xy=np.vstack(xy).astype(np.float32), inlier=np.concatenate(inlier), K=K,
                 width=W, height=H, runs=1, min_runs=1)
    ev = Event({17: (240, 100, 440, 260)}, {17: 5})
    refine_event(hv, frames.__getitem__, ev, rate_hz=20.0,
                 p=RefineParams(max_frames_per_event=3), moving=np.concatenate(moving))
    assert ev.masks, "no moving blob found"
    for i, m in ev.masks.items():
        assert _iou(m, masks[i]) > 0.6, (i, _iou(m, masks[i]))
        assert ev.evidence[i] > 0


def test_refine_finds_nothing_where_nothing_moves() -> None:
    frames, _ = moving_square_video(n=24, onset=40)  # never moves within the video
    hv = _still_harvest(len(frames))
    ev = Event({10: (260, 110, 420, 260)}, {10: 5})
    refine_event(hv, frames.__getitem__, ev, rate_hz=20.0, p=RefineParams(),
                 moving=np.zeros(0, bool))
    assert ev.masks == {}


def _disc(cx: int, cy: int, r: int) -> np.ndarray:
    ys, xs = np.mgrid[0:H, 0:W]
    return (xs - cx) ** 2 + (ys - cy) ** 2 <= r * r


def test_anchor_choice_follows_the_slams_moving_outliers_not_the_largest_group() -> None:
    # four agreeing masks of a flow artefact (no moving SLAM outlier on them) against three
    # agreeing masks of the object (the windows' outliers are on it): the object wins
    artefact = {i: _disc(80, 60, 20) for i in (1, 2, 3, 4)}
    obj = {i: _disc(400, 200, 40) for i in (10, 12, 14)}
    masks = {**artefact, **obj}
    ev = {**{i: 0 for i in artefact}, **{i: 15 for i in obj}}
    assert sorted(select_anchors(masks)) == [1, 2, 3, 4]  # without evidence: the consensus
    assert sorted(select_anchors(masks, evidence=ev)) == [10, 12, 14]
    # a group must hold enough evidence, and enough agreeing masks, to be an object at all
    assert select_anchors(masks, evidence=ev, min_evidence=46) == {}
    assert select_anchors(obj, evidence={10: 99, 12: 99}, min_votes=4) == {}


def test_evidence_counts_moving_outliers_on_or_near_the_mask() -> None:
    m = _disc(300, 200, 30)
    seeds = np.array([[300.0, 200.0], [329.0, 200.0], [333.0, 200.0], [500.0, 50.0]])
    assert evidence(m, seeds, r=0) == 2
    assert evidence(m, seeds, r=4) == 3  # a corner just outside the outline counts
    assert evidence(m, np.zeros((0, 2)), r=4) == 0


def test_frame_gaps_keep_their_time_span_at_any_rate() -> None:
    assert frames_at(30.0, 15) == 15
    assert frames_at(20.0, 15) == 10
    assert frames_at(20.0, 4) == 3  # the refine pairs: 3 frames at 20 Hz, as tuned
    assert frames_at(20.0, 9) == 6  # the outlier motion check: 6 frames at 20 Hz
    assert frames_at(60.0, 4) == 8
    assert frames_at(1.0, 4) == 1


def test_a_long_recording_votes_each_frame_with_its_nearest_sources_only() -> None:
    # anchors along 900 frames: one source per 30 frames of their span, not 5 for all of it
    anchors = {i: np.ones((2, 2), bool) for i in range(100, 1001, 2)}
    srcs = vote_sources(anchors, 5, spacing=30)
    assert len(srcs) == 31 and srcs[0] == 100 and srcs[-1] == 1000
    assert vote_sources(anchors, 5) == [100, 324, 550, 776, 1000]  # no spacing: as before
    short = {i: np.ones((2, 2), bool) for i in range(60, 90, 2)}
    assert vote_sources(short, 5, spacing=30) == vote_sources(short, 5)
    n, k = 1200, 5
    reach = source_reach(srcs, n, k)
    s = np.asarray(srcs)
    for f in range(n):
        covering = {j for j, (lo, hi) in enumerate(reach) if lo <= f < hi}
        nearest = set(np.argsort(np.abs(f - s), kind="stable")[:k].tolist())
        assert covering == nearest, f
    assert source_reach([3, 9], 20, 5) == [(0, 20), (0, 20)]  # few sources: everywhere
