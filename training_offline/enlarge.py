"""The object enlarged: a training crop with the recording's own object pasted in, close up.

One recording per object shows it at one distance, often far (40 px wide at 752x480), while the
camera will meet it close, filling half the view. Zooming the whole crop on the object (the
dataset's zoom) shows it larger, but with the room magnified alike: a close object in front of a
room at its usual scale is never seen. Pasting the object alone, cut out by its label and
magnified, onto a crop of the room at its usual (or a smaller) scale shows exactly that — the
copy-paste augmentation of instance segmentation, with the trainer's own labels.

The label is the trainer's (wider than the object: a rim of the room comes along with it); the
pasted pixels are dynamic, whatever the crop held there.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

U8 = NDArray[np.uint8]
BoolMap = NDArray[np.bool_]


@dataclass(frozen=True)
class EnlargeParams:
    #: share of the crops that get the object pasted in
    p: float = 0.5
    #: the pasted object's height, as a fraction of the crop's height (log-uniform): from a
    #: little larger than far up to larger than the crop (cut by its edge, as close objects are)
    size: tuple[float, float] = (0.4, 2.0)
    #: an object smaller than this many pixels in its label is not pasted (too few to magnify)
    min_pixels: int = 30


def largest_part(mask: BoolMap) -> tuple[int, int, int, int] | None:
    """The bounding box ``(x, y, w, h)`` of the largest 8-connected part of ``mask``, or None."""
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n < 2:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x, y, w, h, _ = (int(v) for v in stats[k])
    return x, y, w, h


def paste_object(image: U8, mask: NDArray[np.uint8], donor: tuple[U8, BoolMap],
                 rng: np.random.Generator, p: EnlargeParams) -> tuple[U8, NDArray[np.uint8]]:
    """``image`` (a crop) with the largest labelled object of ``donor`` (a full frame and its
    label) pasted in at a random place, size (:attr:`EnlargeParams.size`) and side; ``mask`` set
    under it. What is cut out is every labelled pixel inside that part's bounding box (a smaller
    part overlapping the box comes along). Unchanged when those are fewer than
    :attr:`EnlargeParams.min_pixels`."""
    dimg, dmask = donor
    box = largest_part(dmask)
    if box is None:
        return image, mask
    x, y, w, h = box
    part = dmask[y:y + h, x:x + w]
    if int(part.sum()) < p.min_pixels:
        return image, mask
    ch, cw = image.shape
    th = float(np.exp(rng.uniform(np.log(p.size[0]), np.log(p.size[1])))) * ch
    scale = th / h
    ow, oh = max(2, round(w * scale)), max(2, round(h * scale))
    interp = cv2.INTER_LINEAR if scale >= 1.0 else cv2.INTER_AREA
    both = np.dstack([dimg[y:y + h, x:x + w].astype(np.float32), part.astype(np.float32)])
    big = np.asarray(cv2.resize(both, (ow, oh), interpolation=interp), np.float32)
    if rng.random() < 0.5:
        big = big[:, ::-1]
    # the object's centre anywhere in the crop: a part of it may lie outside, as close up
    x0 = int(rng.integers(0, cw)) - ow // 2
    y0 = int(rng.integers(0, ch)) - oh // 2
    xs, xe, ys, ye = max(0, x0), min(cw, x0 + ow), max(0, y0), min(ch, y0 + oh)
    if xe <= xs or ye <= ys:
        return image, mask
    sub = big[ys - y0:ye - y0, xs - x0:xe - x0]
    on = sub[..., 1] > 0.5
    out = image.copy()
    lab = mask.copy()
    out[ys:ye, xs:xe][on] = np.clip(np.round(sub[..., 0][on]), 0, 255).astype(np.uint8)
    lab[ys:ye, xs:xe][on] = 1
    return out, lab
