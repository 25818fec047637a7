"""The runtime's summary ATE against the recording's own ground truth."""

from __future__ import annotations

import numpy as np

from edge.ground_truth import GroundTruthTally
from edge.transforms import make_T, so3_exp
from edge.types import StereoFrame


def _frames(positions: np.ndarray, with_gt: bool = True) -> list[StereoFrame]:
    img = np.zeros((4, 4), np.uint8)
    return [
        StereoFrame(i, 1000 * i, img, img, gt_T_world_cam=make_T(np.eye(3), p) if with_gt else None)
        for i, p in enumerate(positions)
    ]


def test_a_rigidly_moved_estimate_has_zero_ate_and_an_offset_its_size() -> None:
    rng = np.random.default_rng(3)
    gt = np.cumsum(rng.normal(0, 0.05, (40, 3)), axis=0)
    R, t = so3_exp(np.array([0.2, -0.1, 0.4])), np.array([1.0, 2.0, -0.5])
    tally = GroundTruthTally()
    for f in tally.watch(_frames(gt)):
        tally.tracked(f.t_ns, make_T(np.eye(3), R @ f.gt_T_world_cam[:3, 3] + t))  # type: ignore[index]
    assert len(tally) == 40
    assert tally.ate_m(with_scale=False) < 1e-7  # from running moments: 0.1 um of rounding
    # half the frames 3 mm too far along a direction, half 3 mm the other way: RMSE 3 mm
    tally = GroundTruthTally()
    for f in tally.watch(_frames(gt)):
        sign = 1.0 if f.index % 2 else -1.0
        tally.tracked(f.t_ns, make_T(np.eye(3), gt[f.index] + sign * np.array([0.003, 0, 0])))
    assert abs(tally.ate_m(with_scale=False) - 0.003) < 2e-4  # type: ignore[operator]
    assert "ATE" in (tally.summary_line(mono=False) or "")


def test_untracked_frames_and_recordings_without_ground_truth_say_nothing() -> None:
    gt = np.linspace([0, 0, 0], [1, 0, 0], 10)
    tally = GroundTruthTally()
    for f in tally.watch(_frames(gt, with_gt=False)):
        tally.tracked(f.t_ns, np.eye(4))
    assert len(tally) == 0 and tally.summary_line(mono=False) is None
    tally = GroundTruthTally()
    for f in tally.watch(_frames(gt)):
        if f.index < 2:  # only two tracked frames: too few to align
            tally.tracked(f.t_ns, np.eye(4))
    assert tally.summary_line(mono=False) is None
    # a static estimate cannot be Sim(3)-aligned: no number rather than a wrong one
    tally = GroundTruthTally()
    for f in tally.watch(_frames(gt)):
        tally.tracked(f.t_ns, np.eye(4))
    assert tally.summary_line(mono=True) is None


def test_ate_equals_the_batch_umeyama_far_from_the_origin() -> None:
    from edge.alignment import umeyama

    rng = np.random.default_rng(5)
    gt = 1000.0 + np.cumsum(rng.normal(0, 0.05, (500, 3)), axis=0)  # a kilometre out
    R, t = so3_exp(np.array([0.3, 0.2, -0.1])), np.array([-40.0, 7.0, 3.0])
    est = (gt - t) @ R + rng.normal(0, 0.004, gt.shape)  # R^T (gt - t) + noise
    for with_scale in (False, True):
        tally = GroundTruthTally()
        for f in tally.watch(_frames(gt)):
            tally.tracked(f.t_ns, make_T(np.eye(3), est[f.index]))
        al = umeyama(est, gt, with_scale=with_scale)
        batch = float(np.sqrt(np.mean(np.sum((al.apply(est) - gt) ** 2, axis=1))))
        assert abs(tally.ate_m(with_scale=with_scale) - batch) < 1e-9  # type: ignore[operator]
        assert 0.003 < batch < 0.01


def test_memory_stays_flat_over_a_long_run() -> None:
    """``--loop`` on a device: four times the frames (a tenth of them lost) in the same memory
    (before: every tracked pose was kept, and every lost frame's ground truth)."""
    import tracemalloc

    def run(n: int) -> int:
        tally = GroundTruthTally()
        img = np.zeros((2, 2), np.uint8)
        T = np.eye(4)
        frames = (StereoFrame(i, i, img, img, gt_T_world_cam=T) for i in range(n))
        tracemalloc.start()
        for f in tally.watch(frames):
            if f.index % 10 != 0:  # every tenth frame is lost: stays pending
                tally.tracked(f.t_ns, T)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert len(tally) == n - n // 10
        return peak

    small, big = run(15_000), run(60_000)
    assert big < small + 50_000  # bytes
