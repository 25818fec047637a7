"""Procedural grey textures, rich in corners, with different statistics per object class.

A segmentation network trained from scratch on grey images must later tell the dynamic objects
from the room, so each class has its own look:

* ``mondrian`` (room walls, floor, ceiling) and ``furniture`` (static boxes, the same with more
  small rectangles): axis-aligned rectangles at three scales over a flat base;
* ``scales`` (dragon): rows of overlapping outlined discs, like fish scales;
* ``spots`` (dromedary): dark random ellipses on a sandy base;
* ``stripes`` (car): panels of diagonal stripes and checkerboards;
* ``text`` (book): rows of short dark strokes on a light page, like print;
* ``rivets`` (robot, held out of the committed samples: an object no model here was trained
  on): dark metal plates with bright bolt heads at their corners and concentric rings.

Every generator is deterministic: the same ``rng`` state gives the same texture. Sizes are given
in metres with a texel density so that pattern scales are physical (a scale is 2 cm wide whatever
the face). Textures are ``uint8`` ``(height, width)`` arrays, C-contiguous.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import cv2
import numpy as np
from numpy.typing import NDArray

logger = logging.getLogger(__name__)

Texture = NDArray[np.uint8]
TextureMaker = Callable[[int, int, float, np.random.Generator], Texture]

# Smallest pyramid level kept (texels): coarser levels are not useful and cost nothing to skip.
_MIN_LEVEL_SIZE = 8


def _canvas(h: int, w: int, value: int) -> Texture:
    return np.full((h, w), value, dtype=np.uint8)


def _count(area_m2: float, per_m2: float, rng: np.random.Generator) -> int:
    """A Poisson-like count proportional to the area (at least one for non-empty faces)."""
    return max(1, int(rng.poisson(max(per_m2 * area_m2, 0.0))))


def _signed_greys(
    base: int, n: int, lo: int, hi: int, rng: np.random.Generator
) -> NDArray[np.int64]:
    """``n`` grey levels that differ from ``base`` by ``lo`` to ``hi`` (either sign), in 0-255."""
    delta = rng.integers(lo, hi, size=n) * rng.choice(np.array([-1, 1]), size=n)
    return np.clip(base + delta, 5, 250)


def mondrian(
    h: int, w: int, tpm: float, rng: np.random.Generator, small_per_m2: float = 6.0
) -> Texture:
    """Room texture: filled rectangles at three scales (sides 3 cm to 90 cm) over a flat base.

    ``small_per_m2`` sets the density of the small, crisp rectangles (the corner-rich layer).
    """
    base = int(rng.integers(100, 160))
    img = _canvas(h, w, base)
    area = (h / tpm) * (w / tpm)
    # (count per m2, side range m, contrast range): big soft patches, crisp small ones.
    layers = (
        (1.2, 0.3, 0.9, 8, 25),
        (3.0, 0.08, 0.25, 15, 45),
        (small_per_m2, 0.025, 0.06, 45, 100),
    )
    for per_m2, lo_m, hi_m, lo_c, hi_c in layers:
        n = _count(area, per_m2, rng)
        sizes = rng.uniform(lo_m, hi_m, size=(n, 2)) * tpm
        x0 = rng.uniform(-0.1 * w, w, size=n)
        y0 = rng.uniform(-0.1 * h, h, size=n)
        greys = _signed_greys(base, n, lo_c, hi_c, rng)
        for i in range(n):
            p0 = (int(x0[i]), int(y0[i]))
            p1 = (int(x0[i] + sizes[i, 0]), int(y0[i] + sizes[i, 1]))
            cv2.rectangle(img, p0, p1, int(greys[i]), thickness=-1)
    return img


def scales(h: int, w: int, tpm: float, rng: np.random.Generator) -> Texture:
    """Dragon skin: staggered rows of outlined discs (radius about 2 cm), drawn top to bottom."""
    img = _canvas(h, w, 60)
    r = max(3.0, 0.032 * tpm * rng.uniform(0.9, 1.1))
    step_x, step_y = 1.7 * r, 1.1 * r
    outline = max(1, round(0.1 * r))
    rows = int(h / step_y) + 2
    cols = int(w / step_x) + 2
    greys = rng.integers(125, 175, size=(rows, cols))
    jitter = rng.uniform(-0.1, 0.1, size=(rows, cols, 2)) * r
    for j in range(rows):
        shift = 0.5 * step_x if j % 2 else 0.0
        for i in range(cols):
            cx = int(i * step_x + shift + jitter[j, i, 0])
            cy = int(j * step_y + jitter[j, i, 1])
            rr = int(r)
            cv2.circle(img, (cx, cy), rr, int(greys[j, i]), thickness=-1, lineType=cv2.LINE_8)
            cv2.circle(img, (cx, cy), rr, 90, thickness=outline, lineType=cv2.LINE_8)
    return img


def spots(h: int, w: int, tpm: float, rng: np.random.Generator) -> Texture:
    """Dromedary coat: random dark ellipses (8 mm to 4 cm) on a sandy base."""
    img = _canvas(h, w, int(rng.integers(165, 200)))
    area = (h / tpm) * (w / tpm)
    for per_m2, lo_m, hi_m, lo_g, hi_g in (
        (220.0, 0.015, 0.035, 30, 90),
        (450.0, 0.006, 0.012, 50, 110),
    ):
        n = _count(area, per_m2, rng)
        cx = rng.uniform(0, w, size=n)
        cy = rng.uniform(0, h, size=n)
        ax = rng.uniform(lo_m, hi_m, size=(n, 2)) * tpm / 2
        ang = rng.uniform(0, 180, size=n)
        greys = rng.integers(lo_g, hi_g, size=n)
        for i in range(n):
            axes = (max(1, int(ax[i, 0])), max(1, int(ax[i, 1])))
            cv2.ellipse(
                img, (int(cx[i]), int(cy[i])), axes, float(ang[i]), 0, 360, int(greys[i]), -1
            )
    return img


def stripes(h: int, w: int, tpm: float, rng: np.random.Generator) -> Texture:
    """Car paint: a grid of 12 cm panels, each diagonal stripes or a checkerboard."""
    img = _canvas(h, w, 128)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    panel = 0.12 * tpm
    py = np.floor(yy / panel).astype(np.int32)
    px = np.floor(xx / panel).astype(np.int32)
    n_py, n_px = int(py.max()) + 1, int(px.max()) + 1
    kind = rng.integers(0, 3, size=(n_py, n_px))
    period = rng.uniform(0.022, 0.04, size=(n_py, n_px)) * tpm
    angle = rng.choice(np.array([0.25, 0.75, 0.0, 0.5]) * np.pi, size=(n_py, n_px))
    lo = rng.integers(40, 100, size=(n_py, n_px))
    hi = rng.integers(150, 210, size=(n_py, n_px))
    k, per, ang = kind[py, px], period[py, px], angle[py, px]
    along = xx * np.cos(ang) + yy * np.sin(ang)
    stripe = (np.floor(along / per).astype(np.int32) % 2) == 0
    check = ((np.floor(xx / per).astype(np.int32) + np.floor(yy / per).astype(np.int32)) % 2) == 0
    on = np.where(k == 0, check, stripe)
    img[:] = np.where(on, hi[py, px], lo[py, px]).astype(np.uint8)
    # Panel seams, like the gaps between car body panels.
    seam = max(1, int(0.005 * tpm))
    for j in range(1, n_py):
        cv2.line(img, (0, int(j * panel)), (w, int(j * panel)), 20, seam)
    for i in range(1, n_px):
        cv2.line(img, (int(i * panel), 0), (int(i * panel), h), 20, seam)
    return img


def text(h: int, w: int, tpm: float, rng: np.random.Generator) -> Texture:
    """Book cover: a title block and rows of dark word-like strokes on a light page."""
    img = _canvas(h, w, int(rng.integers(200, 230)))
    line_h = max(2, int(0.007 * tpm))
    pitch = max(line_h + 2, int(0.028 * tpm))
    margin = int(0.02 * tpm)
    title_rows = int(rng.integers(2, 4))
    y = margin
    row = 0
    while y + line_h < h - margin:
        x = margin
        big = row < title_rows
        hh = 2 * line_h if big else line_h
        while x < w - margin:
            word = int(rng.uniform(0.015, 0.06) * tpm) * (2 if big else 1)
            x1 = min(x + word, w - margin)
            cv2.rectangle(img, (x, y), (x1, y + hh), int(rng.integers(40, 100)), -1)
            x = x1 + max(2, int(0.012 * tpm))
        y += pitch * (2 if big else 1)
        row += 1
    return img


def rivets(h: int, w: int, tpm: float, rng: np.random.Generator) -> Texture:
    """Robot shell: 7 cm metal plates of their own grey, outlined, a bolt head at each corner and
    a few concentric rings (dials, vents) on some of them."""
    img = _canvas(h, w, 70)
    plate = max(4.0, 0.07 * tpm)
    rows, cols = int(h / plate) + 1, int(w / plate) + 1
    greys = rng.integers(45, 115, size=(rows, cols))
    bolt = max(1, round(0.004 * tpm))
    ring_step = max(2, round(0.006 * tpm))
    for j in range(rows):
        for i in range(cols):
            x0, y0 = int(i * plate), int(j * plate)
            x1, y1 = int((i + 1) * plate) - 1, int((j + 1) * plate) - 1
            cv2.rectangle(img, (x0, y0), (x1, y1), int(greys[j, i]), -1)
            cv2.rectangle(img, (x0, y0), (x1, y1), 25, max(1, round(0.003 * tpm)))
            inset = max(2, round(0.008 * tpm))
            for bx, by in ((x0 + inset, y0 + inset), (x1 - inset, y0 + inset),
                           (x0 + inset, y1 - inset), (x1 - inset, y1 - inset)):
                cv2.circle(img, (bx, by), bolt, 215, -1)
            if rng.random() < 0.4:
                c = ((x0 + x1) // 2, (y0 + y1) // 2)
                for k, rr in enumerate(range(int(0.3 * plate), 1, -ring_step)):
                    cv2.circle(img, c, rr, 200 if k % 2 == 0 else int(greys[j, i]), -1)
    return img


MAKERS: dict[str, TextureMaker] = {
    "mondrian": mondrian,
    "furniture": partial(mondrian, small_per_m2=12.0),
    "scales": scales,
    "spots": spots,
    "stripes": stripes,
    "text": text,
    "rivets": rivets,
}


@dataclass(frozen=True)
class TexturePyramid:
    """A texture and its successive ``cv2.pyrDown`` halvings (level 0 first).

    ``texels_per_m`` is the density of level 0 on the face it covers; level ``L`` has
    ``texels_per_m / 2**L``. A texel ``(x, y)`` of level ``L`` has its centre at level-0
    continuous coordinates ``((x + 0.5) * 2**L, (y + 0.5) * 2**L)`` (texel edges at integers).
    """

    levels: tuple[Texture, ...]
    texels_per_m: float

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)`` of level 0."""
        h, w = self.levels[0].shape
        return int(h), int(w)

    @staticmethod
    def from_image(image: Texture, texels_per_m: float) -> TexturePyramid:
        levels = [np.ascontiguousarray(image, dtype=np.uint8)]
        while min(levels[-1].shape) >= 2 * _MIN_LEVEL_SIZE:
            levels.append(np.asarray(cv2.pyrDown(levels[-1]), dtype=np.uint8))
        return TexturePyramid(tuple(levels), texels_per_m)


def make_texture(
    kind: str, width_m: float, height_m: float, texels_per_m: float, rng: np.random.Generator
) -> TexturePyramid:
    """A texture of ``kind`` (a key of :data:`MAKERS`) covering ``width_m`` x ``height_m``.

    Raises ``KeyError`` for an unknown kind (a programming error, not user input).
    """
    w = max(8, round(width_m * texels_per_m))
    h = max(8, round(height_m * texels_per_m))
    image = MAKERS[kind](h, w, texels_per_m, rng)
    logger.debug("texture %s %dx%d", kind, w, h)
    return TexturePyramid.from_image(image, texels_per_m)
