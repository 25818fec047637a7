"""Encode and decode one side-by-side stereo record (left | right in one image of width 2·w).

Encodings (``recording.yaml`` key ``frame_encoding``):

* ``jpeg``: one baseline grey JPEG (what a MYNT EYE's MJPG mode sends), lossy, quality 1-100;
* ``png``: one lossless grey PNG (:data:`PNG_PARAMS`: zlib level 1, run-length strategy, which
  on noisy camera images is smaller and about 2.5x faster to write than level 3 default);
* ``gray8``: raw ``h * 2w`` bytes, row-major;
* ``yuyv``: raw YUYV 4:2:2, ``h * 2w * 2`` bytes, Y then chroma (fixed 128) per pixel.

Encoding is deterministic: the same images and options give the same bytes.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from edge.types import GrayImage

ENCODINGS = ("jpeg", "png", "gray8", "yuyv")
MASK_PNG_PARAMS = (cv2.IMWRITE_PNG_BILEVEL, 1, cv2.IMWRITE_PNG_COMPRESSION, 9)
PNG_PARAMS = (
    cv2.IMWRITE_PNG_COMPRESSION,
    1,
    cv2.IMWRITE_PNG_STRATEGY,
    cv2.IMWRITE_PNG_STRATEGY_RLE,
)


class FrameCodecError(ValueError):
    """A record cannot be decoded into the expected image (the reader adds file and row)."""


def side_by_side(left: GrayImage, right: GrayImage) -> GrayImage:
    """``(h, 2w)`` uint8 image holding ``left`` then ``right`` (both ``(h, w)`` uint8)."""
    if left.shape != right.shape or left.ndim != 2:
        raise ValueError(f"left {left.shape} and right {right.shape} must be equal (h, w) images")
    if left.dtype != np.uint8 or right.dtype != np.uint8:
        raise ValueError(f"images must be uint8 grey, got {left.dtype} and {right.dtype}")
    return np.hstack((left, right))


def encode_stereo(
    left: GrayImage, right: GrayImage, encoding: str, jpeg_quality: int = 90
) -> bytes:
    """One record's bytes for the pair ``left``/``right`` (uint8 ``(h, w)`` each)."""
    sbs = side_by_side(left, right)
    if encoding == "jpeg":
        ok, buf = cv2.imencode(
            ".jpg", sbs, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality), cv2.IMWRITE_JPEG_OPTIMIZE, 1]
        )
    elif encoding == "png":
        ok, buf = cv2.imencode(".png", sbs, list(PNG_PARAMS))
    elif encoding == "gray8":
        return sbs.tobytes()
    elif encoding == "yuyv":
        yuyv = np.empty((*sbs.shape, 2), dtype=np.uint8)
        yuyv[..., 0] = sbs
        yuyv[..., 1] = 128
        return yuyv.tobytes()
    else:
        raise ValueError(f"unknown frame encoding {encoding!r}; expected one of {ENCODINGS}")
    if not ok:
        raise ValueError(f"OpenCV could not encode a {sbs.shape} image as {encoding}")
    return bytes(buf.tobytes())


def record_size(encoding: str, width: int, height: int) -> int | None:
    """Fixed byte size of a raw record, or None for compressed encodings."""
    if encoding == "gray8":
        return width * 2 * height
    if encoding == "yuyv":
        return width * 2 * height * 2
    return None


def decode_stereo(
    data: bytes | NDArray[np.uint8], encoding: str, width: int, height: int
) -> tuple[GrayImage, GrayImage]:
    """``(left, right)``, each C-contiguous uint8 ``(height, width)``, from one record.

    ``data`` may be a zero-copy view (e.g. ``np.frombuffer`` on a memory map). Raises
    :class:`FrameCodecError` when the record is corrupt or has the wrong size.
    """
    buf = np.frombuffer(data, dtype=np.uint8) if isinstance(data, bytes | bytearray) else data
    fixed = record_size(encoding, width, height)
    if fixed is not None and buf.size != fixed:
        raise FrameCodecError(f"{encoding} record has {buf.size} bytes, expected {fixed}")
    if encoding in ("jpeg", "png"):
        sbs = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
        if sbs is None:
            raise FrameCodecError(f"corrupt {encoding} record ({buf.size} bytes)")
    elif encoding == "gray8":
        sbs = buf.reshape(height, 2 * width)
    elif encoding == "yuyv":
        sbs = buf.reshape(height, 2 * width, 2)[..., 0]
    else:
        raise FrameCodecError(f"unknown frame encoding {encoding!r}")
    if sbs.shape != (height, 2 * width):
        raise FrameCodecError(
            f"record decodes to {sbs.shape[1]}x{sbs.shape[0]}, expected {2 * width}x{height}"
        )
    return np.ascontiguousarray(sbs[:, :width]), np.ascontiguousarray(sbs[:, width:])


def encode_mask(mask: NDArray[np.bool_]) -> bytes:
    """1-bit PNG record of a boolean mask ``(h, w)``; it decodes to 0 / 255 grey."""
    img = np.where(mask, np.uint8(255), np.uint8(0)).astype(np.uint8)
    ok, buf = cv2.imencode(".png", img, list(MASK_PNG_PARAMS))
    if not ok:
        raise ValueError(f"OpenCV could not encode a {img.shape} mask")
    return bytes(buf.tobytes())


def decode_mask(data: bytes | NDArray[np.uint8], width: int, height: int) -> NDArray[np.bool_]:
    """Boolean ``(height, width)`` mask (True where the PNG is > 127)."""
    buf = np.frombuffer(data, dtype=np.uint8) if isinstance(data, bytes | bytearray) else data
    img = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise FrameCodecError(f"corrupt mask PNG record ({buf.size} bytes)")
    if img.shape != (height, width):
        raise FrameCodecError(
            f"mask decodes to {img.shape[1]}x{img.shape[0]}, expected {width}x{height}"
        )
    return np.asarray(img > 127)
