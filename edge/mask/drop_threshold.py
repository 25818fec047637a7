"""``--mask-threshold P``: the network's probability above which the SLAM drops a keypoint.

The manifest's threshold (0.5) is the network's own decision, the one its IoU is measured with,
and the default. Dropping a keypoint is a decision with unequal costs: a static keypoint dropped
costs one match of several hundred; a keypoint on a moving object kept can drag the pose along
with the object. The keypoints the network is unsure of cluster on an object it found only in
part: on the long static-camera sequence (the camera still, a close dragon moving) the dragon's
keypoints that entered the map had a median probability of 0.09, the static ones 0.005.

Measured on the long stereo suite (BENCHMARKS.md, 2026-12-21, fifth sitting), a lower threshold
trades one failure for another. At 0.2 the still camera's fake motion fell from 3–13 cm (2 of 6
runs past the 10 cm line) to 2–6 cm, but the moving camera around a close object lost the static
corners next to it: veryhard_dragon's ATE rose from 6–11 mm to 9–16 mm. So the default stays the
manifest's; a fixed camera watching moving objects is better served by ``--mask-threshold 0.2``.
The threshold is the SLAM's policy, not the model's: measuring a network (``bench.trainer_eval``,
``bench.mask_quality``) uses the manifest's threshold.
"""

from __future__ import annotations

import math

from edge.errors import InputError


def parse_threshold(text: str) -> float | None:
    """``--mask-threshold``'s word: a probability (checked by :func:`check_threshold`), or None
    for ``model``, the manifest's own threshold (the default)."""
    if text == "model":
        return None
    try:
        return check_threshold(float(text))
    except ValueError:
        raise InputError(None, f"--mask-threshold must be a probability between 0 and 1 or "
                               f"'model', got {text!r}") from None


def check_threshold(p: float) -> float:
    """``p`` if it is a usable ``--mask-threshold`` (strictly between 0 and 1), else one clear
    error."""
    if not math.isfinite(p) or not 0.0 < p < 1.0:
        raise InputError(None, f"--mask-threshold must be a probability between 0 and 1 "
                               f"(exclusive), got {p}")
    return float(p)
