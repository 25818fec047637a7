"""When to insert a keyframe: ORB-SLAM2's ``NeedNewKeyFrame`` rules as one pure function."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class KeyframeContext:
    """What the decision looks at, gathered by the tracker for the current frame.

    Attributes:
        frames_since_keyframe: input frames since the last keyframe was inserted.
        frames_since_relocalisation: input frames since the last relocalisation (large if none).
        max_frames: frames after which a keyframe is due anyway (ORB-SLAM2: the frame rate).
        min_frames: frames before which no keyframe is inserted while mapping is busy (0).
        n_keyframes: keyframes in the map.
        n_inliers: map points tracked (inliers) in the current frame.
        n_ref_tracked: points of the reference keyframe seen by at least 3 (2 when the map has
            at most 2 keyframes) keyframes.
        n_tracked_close / n_untracked_close: stereo keypoints closer than the close/far depth
            threshold with / without a tracked map point.
        mapping_idle: the local-mapping worker has nothing to do.
        mapping_queue: keyframes waiting in its queue.
        mono: monocular mode (no close-point rule; never insert while mapping is busy).
    """

    frames_since_keyframe: int
    frames_since_relocalisation: int
    max_frames: int
    min_frames: int
    n_keyframes: int
    n_inliers: int
    n_ref_tracked: int
    n_tracked_close: int
    n_untracked_close: int
    mapping_idle: bool
    mapping_queue: int
    mono: bool


def need_new_keyframe(ctx: KeyframeContext) -> bool:
    """True when the current frame should become a keyframe.

    Rules (ORB-SLAM2): no keyframe right after a relocalisation while the map is big enough;
    insert when (a) ``max_frames`` have passed, (b) ``min_frames`` have passed and mapping is
    idle, or (c, stereo) tracking is weak (fewer than 25% of the reference keyframe's points,
    or too few close points), provided tracking is still reasonably good (more than 15
    inliers, and fewer than 75% of the reference's points, 40% with one keyframe, 90% mono,
    or too few close points). If mapping is busy, a stereo keyframe still goes in while its
    queue holds fewer than 3.
    """
    if not keyframe_wanted(ctx):
        return False
    if ctx.mapping_idle:
        return True
    return (not ctx.mono) and ctx.mapping_queue < 3


def keyframe_wanted(ctx: KeyframeContext) -> bool:
    """The rules of :func:`need_new_keyframe` without the final "is mapping ready" test.

    When a keyframe is wanted but mapping is busy, tracking asks the local bundle adjustment
    to stop (ORB-SLAM2's ``InterruptBA``), so that mapping takes the next one sooner.
    """
    if ctx.frames_since_relocalisation < ctx.max_frames and ctx.n_keyframes > ctx.max_frames:
        return False
    need_close = (not ctx.mono) and ctx.n_tracked_close < 100 and ctx.n_untracked_close > 70
    # ORB-SLAM2 uses 0.4 while the map has a single keyframe; stereo depth noise on far points
    # makes an early second keyframe (and bundle adjustment) worth more here.
    ref_ratio = 0.9 if ctx.mono else 0.75
    c1a = ctx.frames_since_keyframe >= ctx.max_frames
    c1b = ctx.frames_since_keyframe >= ctx.min_frames and ctx.mapping_idle
    c1c = (not ctx.mono) and (ctx.n_inliers < 0.25 * ctx.n_ref_tracked or need_close)
    c2 = (ctx.n_inliers < ref_ratio * ctx.n_ref_tracked or need_close) and ctx.n_inliers > 15
    return (c1a or c1b or c1c) and c2
