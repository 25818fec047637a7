"""Rectifier: raw pairs become row-aligned; rectified pairs pass through untouched."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from edge.calib.rectify import Rectifier
from edge.errors import CalibrationError
from edge.transforms import invert_T, make_T, so3_exp
from edge.types import StereoFrame
from tests.edge.stereo_fixtures import (
    distorted_calibration,
    frames,
    rectified_calibration,
    render_dots,
    row_errors,
)

Z_M = 2.5


def test_distorted_pair_gets_corresponding_points_on_the_same_row() -> None:
    cal = distorted_calibration()
    raw_left, raw_right = render_dots(cal, z_m=Z_M)
    rect = Rectifier(cal)
    cam = rect.camera
    assert not rect.is_identity and cam.baseline_m == pytest.approx(cal.baseline_m, rel=1e-9)
    left, right = rect.rectify_images(raw_left, raw_right)
    dy = row_errors(left, right, cam.bf / Z_M)
    assert len(dy) > 100
    assert np.abs(dy).max() < 0.5
    # the same measurement on the raw images finds the rows misaligned
    raw_dy = row_errors(raw_left, raw_right, cam.bf / Z_M)
    assert np.abs(raw_dy).max() > 2.0


def test_already_rectified_pair_passes_through_unchanged() -> None:
    cal = rectified_calibration()
    frame = frames(cal, 1)[0]
    rect = Rectifier(cal)
    out = rect.rectify(frame)
    assert rect.is_identity and out is frame
    cam = rect.camera
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (cal.left.fx, cal.left.fy, cal.left.cx,
                                                 cal.left.cy)
    assert cam.baseline_m == cal.baseline_m
    np.testing.assert_array_equal(cam.R_rect_left, np.eye(3))


def test_stored_rectification_is_used_as_given() -> None:
    cal = distorted_calibration()
    computed = Rectifier(cal).rectification
    P_left = computed.P_left.copy()
    P_left[0, 2] += 3.0
    P_right = computed.P_right.copy()
    P_right[0, 2] += 3.0
    stored = dataclasses.replace(computed, P_left=P_left, P_right=P_right)
    rect = Rectifier(cal, stored)
    assert rect.camera.cx == pytest.approx(Rectifier(cal).camera.cx + 3.0)


def test_pose_and_mask_follow_the_rectified_left_camera() -> None:
    cal = distorted_calibration()
    raw_left, raw_right = render_dots(cal, z_m=Z_M)
    T_world_raw = make_T(so3_exp(np.array([0.1, -0.2, 0.05])), np.array([1.0, 2.0, 3.0]))
    mask = raw_left > 120
    frame = StereoFrame(3, 42, raw_left, raw_right, gt_mask=mask, gt_T_world_cam=T_world_raw)
    rect = Rectifier(cal)
    out = rect.rectify(frame)
    assert (out.index, out.t_ns) == (3, 42)
    # a world point seen by the raw camera is, in the rectified frame, R_left times it
    p_world = np.array([0.3, -0.1, 4.0, 1.0])
    p_raw = invert_T(T_world_raw) @ p_world
    assert out.gt_T_world_cam is not None
    p_rect = invert_T(out.gt_T_world_cam) @ p_world
    np.testing.assert_allclose(p_rect[:3], rect.rectification.R_left @ p_raw[:3], atol=1e-12)
    # the mask lands where its pixels did: it still covers the bright dots of the image
    assert out.gt_mask is not None and out.gt_mask.dtype == np.bool_
    agree = np.mean(out.gt_mask == (out.left > 120))
    assert agree > 0.98 and out.gt_mask.sum() > 0.5 * mask.sum()


def test_vertical_pair_is_refused() -> None:
    cal = rectified_calibration()
    cal = dataclasses.replace(cal, rectified=False,
                              T_right_left=make_T(np.eye(3), np.array([0.0, -0.12, 0.0])))
    with pytest.raises(CalibrationError, match=r"not left\|right"):
        Rectifier(cal)
