"""Per-frame masks on disk (bit-packed npz) and the pictures a person looks at."""

from __future__ import annotations

import itertools
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from training_offline.workdir import save_npz

BoolMap = NDArray[np.bool_]
U8 = NDArray[np.uint8]


def save_masks(path: Path, masks: dict[int, BoolMap], shape: tuple[int, int]) -> None:
    """``{frame position: (h, w) bool}`` -> one npz (atomically)."""
    keys = np.array(sorted(masks), np.int64)
    packed = np.stack([np.packbits(masks[int(k)].ravel()) for k in keys]) if len(keys) else \
        np.zeros((0, (shape[0] * shape[1] + 7) // 8), np.uint8)
    save_npz(path, frames=keys, packed=packed, shape=np.array(shape, np.int64))


def load_masks(path: Path) -> dict[int, BoolMap]:
    with np.load(path) as z:
        h, w = (int(v) for v in z["shape"])
        return {int(k): np.unpackbits(row)[: h * w].reshape(h, w).astype(bool)
                for k, row in zip(z["frames"], z["packed"], strict=True)}


def overlay(image: U8, mask: BoolMap | None, boxes: list[tuple[int, int, int, int]] = (),  # type: ignore[assignment]
            label: str = "") -> U8:
    """The grey image with the mask tinted red, boxes in green and a label."""
    im = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if mask is not None and mask.any():
        tint = im[mask].astype(np.float32) * 0.5
        tint[:, 2] += 127
        im[mask] = tint.astype(np.uint8)
        cs, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL,
                                 cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(im, cs, -1, (0, 0, 255), 1)
    for x0, y0, x1, y1 in boxes:
        cv2.rectangle(im, (x0, y0), (x1 - 1, y1 - 1), (0, 255, 0), 1)
    if label:
        cv2.putText(im, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 255, 255), 1,
                    cv2.LINE_AA)
    return np.asarray(im, np.uint8)


def contact_sheet(tiles: list[U8], cols: int = 6, tile_w: int = 256) -> U8:
    """Tiles (BGR) resized to ``tile_w`` wide on a grid."""
    if not tiles:
        return np.zeros((8, 8, 3), np.uint8)
    th = round(tiles[0].shape[0] * tile_w / tiles[0].shape[1])
    small = [cv2.resize(t, (tile_w, th), interpolation=cv2.INTER_AREA) for t in tiles]
    while len(small) % cols:
        small.append(np.zeros_like(small[0]))
    rows = [np.hstack(small[r:r + cols]) for r in range(0, len(small), cols)]
    return np.asarray(np.vstack(rows), np.uint8)


def write_png(path: Path, image: U8) -> None:
    """The runtime's atomic PNG writer (edge.mask.writer)."""
    from edge.mask.writer import write_png_atomic

    write_png_atomic(path, image, "picture")


def plot_curve(values: NDArray[np.float64], threshold: float, title: str,
               marks: NDArray[np.bool_] | None = None, w: int = 900, h: int = 300) -> U8:
    """A small line plot (log scale, values clipped to [1e-3, 1e2]) with the threshold line;
    frames where ``marks`` is True are drawn as red ticks at the bottom."""
    img = np.full((h, w, 3), 255, np.uint8)
    n = len(values)
    lo, hi = np.log10(1e-3), np.log10(1e2)
    left, right, top, bottom = 50, w - 10, 25, h - 30

    def ypos(v: float) -> int:
        lv = np.log10(np.clip(v, 1e-3, 1e2))
        return int(bottom - (lv - lo) / (hi - lo) * (bottom - top))

    def xpos(i: int) -> int:
        return int(left + i * (right - left) / max(1, n - 1))

    cv2.rectangle(img, (left, top), (right, bottom), (0, 0, 0), 1)
    for v in (1e-2, 1e-1, 1.0, 10.0):
        cv2.putText(img, f"{v:g}", (5, ypos(v) + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    ty = ypos(threshold)
    cv2.line(img, (left, ty), (right, ty), (0, 0, 255), 1)
    pts = [(xpos(i), ypos(float(v))) for i, v in enumerate(values) if np.isfinite(v)]
    for a, b in itertools.pairwise(pts):
        cv2.line(img, a, b, (160, 60, 0), 1, cv2.LINE_AA)
    for p in pts:
        cv2.circle(img, p, 2, (160, 60, 0), -1)
    if marks is not None:
        for i in np.flatnonzero(marks):
            cv2.line(img, (xpos(int(i)), bottom - 6), (xpos(int(i)), bottom), (0, 0, 255), 2)
    cv2.putText(img, title, (left, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    # frame numbers under the axis: about 8 round ticks
    raw = max(1.0, (n - 1) / 8)
    step = next(m * 10 ** e for e in range(7) for m in (1, 2, 5) if m * 10 ** e >= raw)
    for k in range(0, n, step):
        x = xpos(k)
        cv2.line(img, (x, bottom), (x, bottom + 4), (0, 0, 0), 1)
        cv2.putText(img, str(k), (x - 8, bottom + 16), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1)
    cv2.putText(img, "frame", (right - 40, h - 2), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    return img
