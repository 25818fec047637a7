"""Distractors: static shapes pasted into training crops, their pixels labelled static."""

from __future__ import annotations

import cv2
import numpy as np

from training_offline.dataset import AugmentParams, Sample, augment
from training_offline.distractors import DistractorParams, paste, shape_mask, texture


def test_pasted_pixels_are_static_and_the_rest_is_untouched() -> None:
    rng = np.random.default_rng(0)
    img = np.full((96, 160), 77, np.uint8)
    mask = np.ones((96, 160), np.uint8)  # all dynamic: whatever is cleared was pasted over
    for _ in range(30):
        out, lab = paste(img, mask, rng, DistractorParams(p=1.0))
        changed = out != img
        assert not (changed & (lab == 1)).any()  # every changed pixel is labelled static
        assert (lab == 0).any()  # something was pasted
        # and nothing but the pasted shapes lost its label (a shape may match the grey 77)
        assert ((lab == 0) & ~changed).mean() < 0.5 * (lab == 0).mean() + 0.05


def test_the_room_is_cut_only_where_it_is_static() -> None:
    rng = np.random.default_rng(1)
    room = np.full((96, 160), 200, np.uint8)
    room_mask = np.ones((96, 160), bool)  # the whole room is the object: never cut from it
    img = np.zeros((96, 160), np.uint8)
    for _ in range(30):
        out, _ = paste(img, np.zeros_like(img), rng, DistractorParams(p=1.0), (room, room_mask))
        # a texture may be any grey, but never a flat 200 copied from the object
        pasted = out[out != 0]
        assert pasted.size == 0 or not (np.abs(pasted.astype(int) - 200) == 0).all()


def test_textures_and_shapes_are_well_formed() -> None:
    rng = np.random.default_rng(2)
    for _ in range(50):
        h, w = int(rng.integers(4, 120)), int(rng.integers(4, 120))
        t = texture(h, w, rng)
        assert t.shape == (h, w) and np.isfinite(t).all()
        s = shape_mask(h, w, rng)
        assert s.shape == (h, w) and s.any()


def test_augment_with_distractors_keeps_the_object_where_nothing_covers_it() -> None:
    yy, xx = np.mgrid[0:192, 0:320]
    m = (xx - 160) ** 2 + (yy - 96) ** 2 < 40 ** 2
    s = Sample(np.where(m, 220, 30).astype(np.uint8), m)
    p = AugmentParams(max_noise=0.0, brightness=0.0, contrast=(1.0, 1.0), blur_p=0.0,
                      distractors=DistractorParams(p=1.0))
    rng = np.random.default_rng(3)
    for _ in range(20):
        img, lab = augment(s, 160, 96, rng, p)
        # every pixel still labelled dynamic (away from the resampled edges) shows the object
        inner = cv2.erode(lab, np.ones((5, 5), np.uint8), borderType=cv2.BORDER_CONSTANT,
                          borderValue=0) > 0
        assert inner.any()
        assert (np.abs(img[inner].astype(int) - 220) <= 3).all()


def _with_static_square(s: Sample) -> tuple[np.ndarray, np.ndarray]:
    """The disc frame with a bright striped square beside the disc: static, and unlike
    anything in the training frames (whose only bright thing is the dynamic disc)."""
    img = s.image.copy()
    yy, xx = np.mgrid[0:192, 0:320]
    sq = np.zeros((192, 320), bool)
    x0 = 20 if s.mask[:, :160].sum() < s.mask[:, 160:].sum() else 200
    sq[60:140, x0:x0 + 90] = True
    sq &= ~s.mask
    img[sq] = np.where(((xx + yy) // 4) % 2 == 0, 230, 120)[sq]
    return img, sq


def test_distractors_teach_that_an_unfamiliar_static_thing_is_static() -> None:
    from tests.training_offline.test_train_export import P, _disc_frames, _iou
    from training_offline.train import infer, train_net

    test = _disc_frames(6, 99)
    pairs = [_with_static_square(s) for s in test]

    def measure(aug: AugmentParams) -> tuple[float, float]:
        net = train_net(_disc_frames(24, 0), P, aug=aug)
        probs = infer(net, [im for im, _ in pairs], P)
        iou = float(np.mean([_iou(p > 0.5, s.mask) for p, s in zip(probs, test, strict=True)]))
        fp = float(np.mean([(p > 0.5)[sq].mean() for p, (_, sq) in zip(probs, pairs,
                                                                        strict=True)]))
        return iou, fp

    plain_iou, plain_fp = measure(AugmentParams())
    iou, fp = measure(AugmentParams(distractors=DistractorParams(p=0.5)))
    assert plain_fp > 0.5, plain_fp  # without: the bright square is "the object"
    assert fp < 0.1, fp  # with: it is static
    assert iou > 0.7 and iou > plain_iou, (iou, plain_iou)  # and the disc is still found
