"""``--mask lk``: rotation-compensated Lucas-Kanade flow on scenes with a known moving region."""

from __future__ import annotations

import cv2
import numpy as np

from edge.mask.lk import LucasKanadeMask, kabsch
from edge.transforms import so3_exp
from edge.types import RectifiedCamera, StereoFrame

H, W = 240, 320
CAM = RectifiedCamera(W, H, 300.0, 300.0, W / 2, H / 2, 0.1)


def _texture(seed: int, h: int = H, w: int = W) -> np.ndarray:
    noise = np.random.default_rng(seed).uniform(0, 255, (h, w)).astype(np.float32)
    return np.clip(cv2.GaussianBlur(noise, (0, 0), 1.5) * 2.5 - 190, 0, 255).astype(np.uint8)


def _rotated(img: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``img`` as seen after the camera rotates by ``R`` (points: bearing' = R^T bearing)."""
    Hm = CAM.K @ R.T @ np.linalg.inv(CAM.K)
    return cv2.warpPerspective(img, Hm, (W, H), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REFLECT)


def _frame(img: np.ndarray, index: int) -> StereoFrame:
    return StereoFrame(index=index, t_ns=index, left=img, right=img)


def _run(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, LucasKanadeMask]:
    lk = LucasKanadeMask(CAM)
    assert lk.mask_for(_frame(a, 0)) is None  # the first frame has no predecessor
    m = lk.mask_for(_frame(b, 1))
    assert m is not None and m.shape == (H, W) and m.dtype == np.bool_
    return m, lk


def test_kabsch_recovers_a_rotation() -> None:
    R = so3_exp(np.array([0.1, -0.2, 0.05]))
    a = np.random.default_rng(0).normal(size=(20, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    np.testing.assert_allclose(kabsch(a, a @ R.T), R, atol=1e-12)


def test_a_pure_camera_rotation_is_compensated() -> None:
    bg = _texture(1)
    R = so3_exp(np.array([0.004, 0.012, 0.003]))  # 0.75 degrees: about 4 px of flow
    m, lk = _run(bg, _rotated(bg, R))
    assert abs(lk.last_rotation_deg - np.degrees(np.linalg.norm([0.004, 0.012, 0.003]))) < 0.05
    assert m[16:-16, 16:-16].mean() < 0.01  # borders: reflected pixels are not a rotation


def test_a_moving_patch_is_masked_and_the_background_is_not() -> None:
    bg, patch = _texture(1), _texture(2, 60, 60)
    R = so3_exp(np.array([0.0, 0.01, 0.0]))
    a = bg.copy()
    a[90:150, 100:160] = patch
    b = _rotated(bg, R)
    b[90:150, 106:166] = patch  # the patch moves 6 px right while the camera turns
    truth = np.zeros((H, W), bool)
    truth[90:150, 106:166] = True
    m, _ = _run(a, b)
    inter, union = (m & truth).sum(), (m | truth).sum()
    assert inter / union > 0.6
    inner = np.zeros((H, W), bool)
    inner[16:-16, 16:-16] = True
    ring = cv2.dilate(truth.astype(np.uint8), np.ones((25, 25), np.uint8)) > 0
    assert (m & inner & ~ring).mean() < 0.01  # the background, away from the patch's edges


def test_a_patch_filling_most_of_the_view_inverts_the_consensus() -> None:
    """Expected failure, as in the paper: the dominant motion is the object's."""
    bg, patch = _texture(1), _texture(2, 200, 280)
    a = bg.copy()
    a[20:220, 20:300] = patch
    b = bg.copy()
    b[20:220, 26:306] = patch  # 73% of the image moves 6 px; the camera does not move
    m, _ = _run(a, b)
    assert m[40:200, 60:280].mean() < 0.05  # the object is taken as static
    assert m[:16, 40:280].mean() > 0.5  # the static border strip is marked dynamic
