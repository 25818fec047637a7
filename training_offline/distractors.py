"""Distractors: procedural static things pasted into training crops, labelled static.

One recording per object shows the network one room: every textured thing in it that is not the
room is the object. Shown an unfamiliar static thing (a book, a poster, a box close to the camera)
such a network calls it dynamic, because "not the room" is all it has learnt. Pasting shapes
filled with textures of many kinds (flat and shaded, blocks, bars, stripes, blotches, speckle,
the room itself magnified) into the crops, as static pixels, teaches it the opposite: unfamiliar
texture is not enough, the object's own appearance is what makes a pixel dynamic. The textures are
drawn from broad families at random scales, orientations and contrasts, not from any test scene.

A distractor may cover part of the object: the covered pixels are static (an occluder), so the
network also learns that an object can be partly hidden.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

U8 = NDArray[np.uint8]
F32 = NDArray[np.float32]


@dataclass(frozen=True)
class DistractorParams:
    #: share of the crops that get distractors
    p: float = 0.5
    max_count: int = 3
    #: a distractor's size, as a fraction of the crop's shorter side
    size: tuple[float, float] = (0.15, 0.8)
    #: the texture families drawn from (:func:`texture`)
    families: tuple[int, ...] = (0, 1, 2, 3, 4, 5, 6)
    #: share of the distractors cut from the recording's own static part, magnified
    room_p: float = 0.25


def _lowpass_noise(h: int, w: int, rng: np.random.Generator, scale: float) -> F32:
    n = rng.normal(0.0, 1.0, (h, w)).astype(np.float32)
    n = np.asarray(cv2.GaussianBlur(n, (0, 0), scale), np.float32)
    return n / max(float(n.std()), 1e-6)


def texture(h: int, w: int, rng: np.random.Generator,
            families: tuple[int, ...] = (0, 1, 2, 3, 4, 5, 6)) -> F32:
    """A random grey texture ``(h, w)`` in about 0..255, from one of ``families``: 0 flat and
    shaded, 1 blocks, 2 bars, 3 stripes, 4 blotches, 5 speckle, 6 checker."""
    kind = int(families[int(rng.integers(len(families)))])
    base = float(rng.uniform(20, 235))
    amp = float(rng.uniform(15, 110))
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    if kind == 0:  # flat, shaded by a gradient
        a = float(rng.uniform(0, 2 * np.pi))
        g = (np.cos(a) * xx + np.sin(a) * yy) / max(h, w)
        t = base + amp * 0.5 * g
    elif kind == 1:  # blocks of random grey (rectangles over rectangles)
        t = np.full((h, w), base, np.float32)
        for _ in range(int(rng.integers(3, 25))):
            bw, bh = (int(rng.integers(2, max(3, w // 2))), int(rng.integers(2, max(3, h // 2))))
            x0, y0 = int(rng.integers(0, max(1, w - bw))), int(rng.integers(0, max(1, h - bh)))
            t[y0:y0 + bh, x0:x0 + bw] = float(rng.uniform(0, 255))
    elif kind == 2:  # bars: short dark or bright strokes in rows (print, shelves, grilles)
        t = np.full((h, w), base, np.float32)
        ink = float(np.clip(base + rng.choice([-1, 1]) * amp * 1.5, 0, 255))
        pitch = int(rng.integers(3, max(4, h // 3)))
        thick = max(1, int(pitch * rng.uniform(0.2, 0.6)))
        for y0 in range(int(rng.integers(0, pitch)), h, pitch):
            x = int(rng.integers(0, max(1, w // 6)))
            while x < w:
                ln = int(rng.integers(2, max(3, w // 2)))
                t[y0:y0 + thick, x:x + ln] = ink
                x += ln + int(rng.integers(1, max(2, w // 8)))
    elif kind == 3:  # stripes at any angle and period
        a = float(rng.uniform(0, np.pi))
        period = float(rng.uniform(3, max(4.0, min(h, w) / 2)))
        ph = (np.cos(a) * xx + np.sin(a) * yy) * (2 * np.pi / period)
        s = np.sin(ph)
        t = base + amp * (np.sign(s) if rng.random() < 0.5 else s)
    elif kind == 4:  # blotches: low-pass noise at a random scale, sometimes thresholded
        n = _lowpass_noise(h, w, rng, float(rng.uniform(1.0, max(1.5, min(h, w) / 6))))
        t = base + amp * (np.sign(n) if rng.random() < 0.4 else n)
    elif kind == 5:  # speckle: fine noise, or sparse dots
        n = _lowpass_noise(h, w, rng, float(rng.uniform(0.5, 1.2)))
        t = base + amp * (n if rng.random() < 0.5 else (n > 1.5) * 2.0)
    else:  # grid / checker
        cell = float(rng.uniform(3, max(4.0, min(h, w) / 3)))
        t = base + amp * np.where(((xx // cell) + (yy // cell)) % 2 == 0, 1.0, -1.0)
    return np.asarray(t, np.float32)


def shape_mask(h: int, w: int, rng: np.random.Generator) -> NDArray[np.bool_]:
    """A random filled shape spanning most of ``(h, w)``: a rotated rectangle, an ellipse or a
    polygon."""
    m = np.zeros((h, w), np.uint8)
    kind = int(rng.integers(3))
    c = (w / 2, h / 2)
    if kind == 0:
        box = cv2.boxPoints((c, (w * rng.uniform(0.6, 1.0), h * rng.uniform(0.6, 1.0)),
                             float(rng.uniform(-25, 25))))
        cv2.fillConvexPoly(m, np.round(box).astype(np.int32), 1)
    elif kind == 1:
        cv2.ellipse(m, (round(c[0]), round(c[1])), (max(1, w // 2), max(1, h // 2)),
                    0.0, 0.0, 360.0, 1, -1)
    else:
        k = int(rng.integers(3, 8))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        r = rng.uniform(0.5, 1.0, k)
        pts = np.stack([c[0] + r * np.cos(ang) * w / 2, c[1] + r * np.sin(ang) * h / 2], 1)
        cv2.fillPoly(m, [np.round(pts).astype(np.int32)], 1)
    return m.astype(bool)


def paste(image: U8, mask: NDArray[np.uint8], rng: np.random.Generator,
          p: DistractorParams, room: tuple[U8, NDArray[np.bool_]] | None = None
          ) -> tuple[U8, NDArray[np.uint8]]:
    """``image`` with 1..``max_count`` distractors pasted in and ``mask`` cleared under them.
    ``room``, when given, is an image and its dynamic mask: a distractor may also be cut from
    its static part, magnified (the recording's own texture, seen closer than it ever was)."""
    h, w = image.shape
    out = image.astype(np.float32)
    lab = mask.copy()
    short = min(h, w)
    for _ in range(int(rng.integers(1, p.max_count + 1))):
        dh = max(4, int(short * rng.uniform(*p.size)))
        dw = max(4, int(dh * rng.uniform(0.5, 2.0)))
        dw = min(dw, w)
        y0, x0 = int(rng.integers(-dh // 3, h - dh // 2)), int(rng.integers(-dw // 3, w - dw // 2))
        tex = None
        if room is not None and rng.random() < p.room_p:
            zoom = float(rng.uniform(1.5, 4.0))
            sw, sh = max(2, int(dw / zoom)), max(2, int(dh / zoom))
            rim, rmask = room
            rh, rw = rim.shape
            sx, sy = int(rng.integers(0, max(1, rw - sw))), int(rng.integers(0, max(1, rh - sh)))
            if not rmask[sy:sy + sh, sx:sx + sw].any():
                tex = np.asarray(cv2.resize(rim[sy:sy + sh, sx:sx + sw].astype(np.float32),
                                            (dw, dh), interpolation=cv2.INTER_LINEAR),
                                 np.float32)
        if tex is None:
            tex = texture(dh, dw, rng, p.families)
        shp = shape_mask(dh, dw, rng)
        ys, ye = max(0, y0), min(h, y0 + dh)
        xs, xe = max(0, x0), min(w, x0 + dw)
        if ye <= ys or xe <= xs:
            continue
        sub = shp[ys - y0:ye - y0, xs - x0:xe - x0]
        out[ys:ye, xs:xe][sub] = tex[ys - y0:ye - y0, xs - x0:xe - x0][sub]
        lab[ys:ye, xs:xe][sub] = 0
    return np.clip(out, 0, 255).astype(np.uint8), lab
