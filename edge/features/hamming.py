"""Hamming distances between packed 256-bit ORB descriptors, vectorised.

Descriptors are ``(n, 32)`` uint8 rows. They are viewed as four uint64 words so one XOR and one
``np.bitwise_count`` (numpy >= 2.0, a popcount instruction) per word give the distance.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from edge.features.types import DESCRIPTOR_BYTES

#: Largest possible distance between two descriptors (all 256 bits differ).
MAX_DISTANCE = DESCRIPTOR_BYTES * 8


def as_words(descriptors: NDArray[np.uint8]) -> NDArray[np.uint64]:
    """View ``(n, 32)`` uint8 descriptors as ``(n, 4)`` uint64 (a copy only if not contiguous)."""
    d = np.ascontiguousarray(descriptors, dtype=np.uint8)
    if d.ndim != 2 or d.shape[1] != DESCRIPTOR_BYTES:
        raise ValueError(f"descriptors must be (n, {DESCRIPTOR_BYTES}) uint8, got {d.shape}")
    return d.view(np.uint64)


def hamming_pairs(
    a: NDArray[np.uint8], b: NDArray[np.uint8]
) -> NDArray[np.int32]:
    """Distances between rows ``i`` of ``a`` and ``b``, both ``(n, 32)``; out ``(n,)`` int32."""
    x = np.bitwise_xor(as_words(a), as_words(b))
    return np.bitwise_count(x).sum(axis=1, dtype=np.int32)


def hamming_indexed(
    a: NDArray[np.uint8],
    ia: NDArray[np.intp],
    b: NDArray[np.uint8],
    ib: NDArray[np.intp],
) -> NDArray[np.int32]:
    """Distances between ``a[ia[k]]`` and ``b[ib[k]]`` for candidate pairs ``k``; out ``(m,)``.

    Works one 64-bit word at a time on contiguous columns: about 7x faster than gathering whole
    rows for tens of thousands of pairs.
    """
    wa = np.ascontiguousarray(as_words(a).T)  # (4, n)
    wb = np.ascontiguousarray(as_words(b).T)
    out = np.zeros(len(ia), dtype=np.int32)
    for k in range(wa.shape[0]):
        x = np.take(wa[k], ia)
        x ^= np.take(wb[k], ib)
        out += np.bitwise_count(x)
    return out


def hamming_matrix(
    a: NDArray[np.uint8], b: NDArray[np.uint8]
) -> NDArray[np.int32]:
    """All distances: ``(n, 32)`` against ``(m, 32)`` gives ``(n, m)`` int32.

    Memory is ``n * m * 32`` bytes transiently; for large sets use :func:`hamming_indexed` on the
    candidate pairs instead.
    """
    wa, wb = as_words(a), as_words(b)
    out = np.zeros((wa.shape[0], wb.shape[0]), dtype=np.int32)
    for w in range(wa.shape[1]):
        out += np.bitwise_count(np.bitwise_xor(wa[:, w, None], wb[None, :, w]))
    return out
