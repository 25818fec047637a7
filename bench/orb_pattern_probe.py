"""Recover the point pairs of OpenCV's ORB descriptor from ``cv2.ORB.compute`` alone.

``edge.features.rbrief`` computes rBRIEF descriptors bit for bit as OpenCV's ORB does, and needs
its 256 point pairs. They were not copied from any source: this tool finds them by probing. At
angle 0 a descriptor bit ``i`` is ``B(p_i) < B(q_i)``, where ``B`` is the image blurred by a 7x7
Gaussian (sigma 2) and ``p_i``, ``q_i`` are the pair's two pixels relative to the keypoint.
Random images with known ``B`` are described by OpenCV; every candidate pair ``(p, q)`` of a
35x35 window whose predicted bit disagrees with OpenCV's on any image is dropped, until one is
left per bit. About 40 s on one core.

    python -m bench.orb_pattern_probe            # prints the table in rbrief.py's layout
    python -m bench.orb_pattern_probe --check    # exit 1 if it differs from rbrief.py's
"""

from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np
from numpy.typing import NDArray

from edge.features.rbrief import ORB_PAIRS, descriptor_blur

#: Half size of the searched window (the pattern lies within +-13 px).
RADIUS = 17
#: Probe images (each halves the candidates; neighbouring pixels need many to tell apart).
PROBES = 160


def probe_pairs(probes: int = PROBES, seed: int = 1) -> NDArray[np.int8]:
    """``(256, 4)`` int8 ``x0, y0, x1, y1`` of OpenCV's ORB pattern (bit ``i`` = row ``i``)."""
    cv2.setNumThreads(1)
    size = 4 * RADIUS + 32
    c = size // 2
    orb = cv2.ORB.create(nfeatures=1, nlevels=1, edgeThreshold=19, patchSize=31, WTA_K=2)
    rng = np.random.default_rng(seed)
    blurred, bits = [], []
    for _ in range(probes):
        img = rng.integers(0, 256, (size, size), dtype=np.uint8)
        _, desc = orb.compute(img, [cv2.KeyPoint(float(c), float(c), 31, 0.0)])
        bits.append(np.unpackbits(desc[0], bitorder="little"))
        b = descriptor_blur(img)[c - RADIUS:c + RADIUS + 1, c - RADIUS:c + RADIUS + 1]
        blurred.append(b.astype(np.int16).ravel())
    vals, obs = np.array(blurred), np.array(bits, bool)
    side, n = 2 * RADIUS + 1, vals.shape[1]
    out = np.empty((256, 4), np.int8)
    for i in range(256):
        cand_p, cand_q = np.repeat(np.arange(n), n), np.tile(np.arange(n), n)
        for k in range(probes):
            ok = (vals[k, cand_p] < vals[k, cand_q]) == obs[k, i]
            cand_p, cand_q = cand_p[ok], cand_q[ok]
        if cand_p.size != 1:
            raise RuntimeError(f"bit {i}: {cand_p.size} candidate pairs left (more probes?)")
        (py, px), (qy, qx) = divmod(int(cand_p[0]), side), divmod(int(cand_q[0]), side)
        out[i] = (px - RADIUS, py - RADIUS, qx - RADIUS, qy - RADIUS)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true",
                    help="compare with edge.features.rbrief.ORB_PAIRS; exit 1 if they differ")
    args = ap.parse_args(argv)
    pairs = probe_pairs()
    if args.check:
        same = bool(np.array_equal(pairs, ORB_PAIRS))
        print("the probed pattern equals ORB_PAIRS" if same else
              f"the probed pattern differs from ORB_PAIRS in {(pairs != ORB_PAIRS).any(1).sum()} "
              "rows")
        return 0 if same else 1
    for i in range(0, 256, 4):
        print("    " + " ".join(f"{a:3d},{b:3d},{c:3d},{d:3d}," for a, b, c, d in pairs[i:i + 4]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
