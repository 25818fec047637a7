"""Map points as one struct-of-arrays table, so tracking can work on them without Python loops.

A point is addressed by its *row*. Rows of erased points are reused; ``uid`` stays unique for
the whole run, across new maps (a new table starts at the old one's :attr:`MapPoints.next_uid`),
and is what goes into logs. Observations (which keyframe saw the point
with which keypoint) live in one dict per row. The table is not thread-safe by itself: callers
hold the owning ``Map``'s lock.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from edge.features.types import DESCRIPTOR_BYTES

F64 = NDArray[np.float64]
Rows = NDArray[np.int64]


class MapPoints:
    """Growable table of 3D points.

    Columns (first dimension = capacity; only rows with ``alive`` set are meaningful):
        xyz ``(c, 3)`` float64 world position; descriptor ``(c, 32)`` uint8 representative ORB
        descriptor; normal ``(c, 3)`` mean unit viewing direction; ref_dist ``(c,)`` distance from
        the camera that created it; ref_octave ``(c,)`` pyramid level it was seen at then;
        uid ``(c,)`` int64; first_kf ``(c,)`` id of the creating keyframe; n_visible / n_found
        ``(c,)`` how often it was predicted in view / actually matched (tracking's found ratio);
        n_obs ``(c,)`` observation count, a stereo observation counting 2 (ORB-SLAM2's rule).
    """

    def __init__(self, capacity: int = 4096, first_uid: int = 0) -> None:
        """An empty table of ``capacity`` rows whose first point gets uid ``first_uid``."""
        self._next_uid = int(first_uid)
        self._free: list[int] = []
        self.size = 0
        self._alloc(capacity)
        self.observations: list[dict[int, int]] = [{} for _ in range(capacity)]

    def _alloc(self, capacity: int) -> None:
        self.xyz = np.zeros((capacity, 3))
        self.descriptor = np.zeros((capacity, DESCRIPTOR_BYTES), np.uint8)
        self.normal = np.zeros((capacity, 3))
        self.ref_dist = np.ones(capacity)
        self.ref_octave = np.zeros(capacity, np.int32)
        self.uid = np.full(capacity, -1, np.int64)
        self.first_kf = np.full(capacity, -1, np.int64)
        self.n_visible = np.zeros(capacity, np.int64)
        self.n_found = np.zeros(capacity, np.int64)
        self.alive = np.zeros(capacity, bool)
        self.n_obs = np.zeros(capacity, np.int64)

    @property
    def next_uid(self) -> int:
        """The uid the next added point gets (a table replacing this one starts there)."""
        return self._next_uid

    @property
    def capacity(self) -> int:
        return int(self.alive.shape[0])

    def _grow(self, need: int) -> None:
        old = self.capacity
        new = max(need, 2 * old)
        cols = ("xyz", "descriptor", "normal", "ref_dist", "ref_octave", "uid", "first_kf",
                "n_visible", "n_found", "alive", "n_obs")
        saved = {c: getattr(self, c) for c in cols}
        self._alloc(new)
        for c, arr in saved.items():
            getattr(self, c)[:old] = arr
        self.observations.extend({} for _ in range(new - old))

    def add(
        self,
        xyz: F64,
        descriptor: NDArray[np.uint8],
        *,
        normal: F64,
        ref_dist: F64,
        ref_octave: NDArray[np.int32],
        first_kf: int,
    ) -> Rows:
        """Append ``m`` points; returns their rows ``(m,)`` int64 (reusing erased rows first)."""
        m = int(np.asarray(xyz).shape[0])
        reuse = [self._free.pop() for _ in range(min(m, len(self._free)))]
        fresh = m - len(reuse)
        if self.size + fresh > self.capacity:
            self._grow(self.size + fresh)
        rows = np.array(reuse + list(range(self.size, self.size + fresh)), dtype=np.int64)
        self.size += fresh
        self.xyz[rows] = xyz
        self.descriptor[rows] = descriptor
        self.normal[rows] = normal
        self.ref_dist[rows] = ref_dist
        self.ref_octave[rows] = ref_octave
        self.uid[rows] = np.arange(self._next_uid, self._next_uid + m)
        self._next_uid += m
        self.first_kf[rows] = first_kf
        self.n_visible[rows] = 1
        self.n_found[rows] = 1
        self.alive[rows] = True
        self.n_obs[rows] = 0
        for r in rows.tolist():
            self.observations[r] = {}
        return rows

    def release(self, row: int) -> None:
        """Mark a row dead and free it for reuse (the caller clears keyframe references)."""
        if not self.alive[row]:
            return
        self.alive[row] = False
        self.observations[row] = {}
        self.uid[row] = -1
        self.n_obs[row] = 0
        self._free.append(int(row))

    @property
    def n_alive(self) -> int:
        return int(self.alive[: self.size].sum())

    def found_ratio(self, rows: Rows) -> F64:
        """``n_found / n_visible`` per row."""
        return self.n_found[rows] / np.maximum(self.n_visible[rows], 1)
