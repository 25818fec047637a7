"""Training samples: a recording's frames with their propagated masks, augmented.

One recording per object is little data, and the network must recognise the object at any size
and place, on any camera: each sample is a random crop (half of them zoomed on the object, up to
``max_zoom`` times, so a far object seen while training is also learnt close up), resized to the
network's input, flipped, with brightness/contrast, blur and sensor noise drawn at random.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from training_offline.distractors import DistractorParams, paste
from training_offline.enlarge import EnlargeParams, paste_object

U8 = NDArray[np.uint8]
BoolMap = NDArray[np.bool_]


@dataclass(frozen=True)
class AugmentParams:
    max_zoom: float = 6.0
    zoom_fraction: float = 0.5
    aspect_range: tuple[float, float] = (1.45, 1.85)
    contrast: tuple[float, float] = (0.6, 1.4)
    brightness: float = 30.0
    blur_p: float = 0.3
    max_noise: float = 4.0
    #: crops zoomed *out* (down to ``min_zoom``), a share of the crops not zoomed on the object:
    #: what the coarse pyramid levels of the exported graph show the network
    zoom_out_fraction: float = 0.3
    min_zoom: float = 0.25
    #: procedural static things pasted into the crops (:mod:`training_offline.distractors`);
    #: None: none
    distractors: DistractorParams | None = None
    #: the sample's own object pasted in, magnified (:mod:`training_offline.enlarge`); None: never
    enlarge: EnlargeParams | None = None


@dataclass(frozen=True)
class Sample:
    image: U8
    mask: BoolMap


def resize_input(image: U8, width: int, height: int) -> U8:
    """The network's view of a grey image (what the runtime does too: INTER_AREA)."""
    return np.asarray(cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA), np.uint8)


def normalise(images: NDArray[np.uint8], mean: float, std: float) -> NDArray[np.float32]:
    """``(n, h, w)`` uint8 -> ``(n, 1, h, w)`` float32 ``(x / 255 - mean) / std``."""
    x = images.astype(np.float32) / 255.0
    return np.asarray(((x - mean) / std)[:, None], np.float32)


def augment(s: Sample, out_w: int, out_h: int, rng: np.random.Generator,
            p: AugmentParams, view: float = 1.0) -> tuple[U8, NDArray[np.uint8]]:
    """One augmented ``(image, mask)`` pair at ``out_w x out_h`` (mask 0/1). ``view`` < 1
    trains on a part of the network's field: the crop shows ``view`` of the image width at
    zoom 1, at the pixel scale the network sees whole images with (a fully convolutional net
    learns the same, faster)."""
    h, w = s.image.shape
    aspect = float(rng.uniform(*p.aspect_range))
    if s.mask.any() and rng.random() < p.zoom_fraction:
        zoom = float(np.exp(rng.uniform(0.0, np.log(p.max_zoom))))
        ys, xs = np.nonzero(s.mask)
        k = int(rng.integers(xs.shape[0]))
        cx, cy = float(xs[k]), float(ys[k])
    elif p.zoom_out_fraction > 0 and rng.random() < p.zoom_out_fraction:
        zoom = float(np.exp(rng.uniform(np.log(p.min_zoom), 0.0)))
        cx, cy = float(rng.uniform(0, w)), float(rng.uniform(0, h))
    else:
        zoom = float(rng.uniform(1.0, 1.6))
        cx, cy = float(rng.uniform(0, w)), float(rng.uniform(0, h))
    cw = min(w, h * aspect) / zoom * view
    ch = cw / aspect
    cx = float(np.clip(cx + rng.normal(0, cw / 4), min(cw, w) / 2, w - min(cw, w) / 2))
    cy = float(np.clip(cy + rng.normal(0, ch / 4), min(ch, h) / 2, h - min(ch, h) / 2))
    sx, sy = out_w / cw, out_h / ch
    M = np.array([[sx, 0.0, out_w / 2 - sx * cx], [0.0, sy, out_h / 2 - sy * cy]])
    if rng.random() < 0.5:
        M = np.array([[-1.0, 0.0, out_w - 1.0], [0.0, 1.0, 0.0]]) @ np.vstack([M, [0, 0, 1]])
    src: NDArray[np.float32] = np.dstack([s.image.astype(np.float32),
                                          s.mask.astype(np.float32)])
    Mi = M
    if sx < 1.0:
        # shrinking: average first, as the runtime's INTER_AREA resize does (warpAffine has no
        # area filter; its bilinear samples alias the sensor noise and fine texture into a
        # rougher image than the network is ever shown at run time)
        src = np.asarray(cv2.resize(src, (max(1, round(w * sx)), max(1, round(h * sy))),
                                    interpolation=cv2.INTER_AREA), np.float32)
        Mi = M @ np.diag([w / src.shape[1], h / src.shape[0], 1.0])
    # image and mask resampled alike (the mask's edge where its average crosses one half); a crop
    # larger than the image (zoomed out) shows its reflection, the mask's too
    both = cv2.warpAffine(src, Mi, (out_w, out_h), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REFLECT)
    img = np.clip(np.round(both[..., 0]), 0, 255).astype(np.uint8)
    mask = (both[..., 1] > 0.5).astype(np.uint8)
    if p.enlarge is not None and s.mask.any() and rng.random() < p.enlarge.p:
        img, mask = paste_object(img, mask, (s.image, s.mask), rng, p.enlarge)
    if p.distractors is not None and rng.random() < p.distractors.p:
        img, mask = paste(np.asarray(img, np.uint8), np.asarray(mask, np.uint8), rng,
                          p.distractors, (s.image, s.mask))
    x = img.astype(np.float32) * float(rng.uniform(*p.contrast))
    x += float(rng.uniform(-p.brightness, p.brightness))
    if rng.random() < p.blur_p:
        x = np.asarray(cv2.GaussianBlur(x, (0, 0), float(rng.uniform(0.3, 1.5))), np.float32)
    x += rng.normal(0.0, float(rng.uniform(0.0, p.max_noise)), x.shape).astype(np.float32)
    return np.clip(x, 0, 255).astype(np.uint8), np.asarray(mask, np.uint8)
