"""The keyframe decision on hand-made situations."""

from __future__ import annotations

from dataclasses import replace

from edge.slam.keyframe_policy import KeyframeContext, need_new_keyframe

BASE = KeyframeContext(
    frames_since_keyframe=5, frames_since_relocalisation=1000, max_frames=20, min_frames=0,
    n_keyframes=10, n_inliers=300, n_ref_tracked=350, n_tracked_close=200,
    n_untracked_close=10, mapping_idle=True, mapping_queue=0, mono=False,
)


def test_good_tracking_needs_no_keyframe() -> None:
    assert not need_new_keyframe(BASE)


def test_weakening_tracking_with_idle_mapping_inserts() -> None:
    assert need_new_keyframe(replace(BASE, n_inliers=200))


def test_too_few_close_points_inserts_in_stereo_only() -> None:
    ctx = replace(BASE, n_tracked_close=50, n_untracked_close=120)
    assert need_new_keyframe(ctx)
    assert not need_new_keyframe(replace(ctx, mono=True, n_inliers=340))


def test_busy_mapping_takes_stereo_keyframes_until_three_wait() -> None:
    ctx = replace(BASE, n_inliers=200, mapping_idle=False, frames_since_keyframe=25)
    assert need_new_keyframe(replace(ctx, mapping_queue=2))
    assert not need_new_keyframe(replace(ctx, mapping_queue=3))
    assert not need_new_keyframe(replace(ctx, mono=True))


def test_nearly_lost_tracking_inserts_nothing() -> None:
    assert not need_new_keyframe(replace(BASE, n_inliers=15, frames_since_keyframe=50))


def test_no_keyframe_right_after_relocalisation_in_a_big_map() -> None:
    ctx = replace(BASE, n_inliers=100, frames_since_relocalisation=3, n_keyframes=50)
    assert not need_new_keyframe(ctx)


def test_a_wanted_keyframe_refused_by_busy_mapping_is_still_wanted() -> None:
    """What makes tracking interrupt the local BA: mono never inserts while mapping is busy,
    stereo not once 3 keyframes wait, but the keyframe is wanted in both cases."""
    from edge.slam.keyframe_policy import keyframe_wanted

    weak = replace(BASE, n_inliers=200, frames_since_keyframe=25, mapping_idle=False)
    for ctx in (replace(weak, mono=True, n_inliers=300), replace(weak, mapping_queue=3)):
        assert keyframe_wanted(ctx) and not need_new_keyframe(ctx)
    assert not keyframe_wanted(BASE)
