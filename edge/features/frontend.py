"""The feature front end of one stereo frame: ORB on both images, masking, stereo matching.

``StereoFrontend.process(left, right, dynamic)`` extracts ORB keypoints on the left image in the
calling thread and on the right image in a worker thread at the same time (OpenCV releases the
GIL in FAST, resize, blur and descriptor computation, so on two cores the two extractions overlap),
removes left keypoints on dynamic pixels *before* the per-level quotas are filled (so the target
count is met from static pixels, and before stereo matching), then matches left to right.
Inputs must be rectified.

The right image's keypoints serve only as stereo candidates, and its FAST low threshold is
raised above its measured sensor noise (:data:`RIGHT_NOISE_FLOOR` sigma,
:attr:`OrbConfig.noise_floor`): the weak corners below it are mostly noise, which differs between
the cameras and never matches. On clean images nothing changes (ORB-SLAM2's 7 stays); on the
sigma 4, 1280x720 robot recordings the right image's extraction costs 0.86x and 1-2 % more left
keypoints get a stereo match. The left image keeps ORB-SLAM2's threshold: raised there too, the
low-contrast corners the monocular map lives on went with the noise (BENCHMARKS.md,
2026-12-21, eighth sitting: the monocular hard_robot with the gt mask lost tracking in 2 of 3
runs, against 0 of 3).

The overlap is partial: about a third to a half of an extraction holds the GIL (OpenCV builds a
Python ``KeyPoint`` object per FAST corner and per described keypoint, and the glue between the
calls is Python), so on two cores the pair costs roughly 0.75x (752x480) to 0.95x (1280x720) of
extracting both images one after the other (``python -m bench.frontend_speed``). Per-thread CPU,
not this wall time, is what the rest of the pipeline competes with.
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, replace

from edge.features.orb import LazyMask, OrbConfig, OrbExtractor
from edge.features.pyramid import ImagePyramid
from edge.features.stereo_match import StereoMatchConfig, match_stereo
from edge.features.types import Keypoints, StereoKeypoints
from edge.types import BoolMask, GrayImage, RectifiedCamera

#: The right image's FAST low threshold is at least this many times its noise sigma.
RIGHT_NOISE_FLOOR = 3.0


@dataclass(frozen=True)
class FrontendTimings:
    """Wall-clock milliseconds of the stages of one frame."""

    extract_ms: float
    match_ms: float


@dataclass(frozen=True)
class FrontendResult:
    """Stereo keypoints of one frame, the left pyramid (for later use) and the stage timings."""

    stereo: StereoKeypoints
    left_pyramid: ImagePyramid
    timings: FrontendTimings


class StereoFrontend:
    """Extracts and stereo-matches ORB features of rectified stereo pairs.

    Args:
        camera: the rectified stereo camera (``fx``, baseline) the images come from.
        orb: extractor settings (one extractor per image, same settings).
        stereo: stereo matching settings.
        parallel: extract the right image in a worker thread while the left one is extracted in
            the caller's thread. Call :meth:`close` (or use ``with``) to stop the worker.
        right_noise_floor: the right image's :attr:`OrbConfig.noise_floor` (None: ORB-SLAM2's
            fixed low threshold there too).
    """

    def __init__(
        self,
        camera: RectifiedCamera,
        orb: OrbConfig | None = None,
        stereo: StereoMatchConfig | None = None,
        parallel: bool = True,
        right_noise_floor: float | None = RIGHT_NOISE_FLOOR,
    ) -> None:
        self.camera = camera
        self._left = OrbExtractor(orb)
        self._right = OrbExtractor(replace(self._left.config, noise_floor=right_noise_floor))
        self._stereo = stereo or StereoMatchConfig()
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="orb-right") if parallel else None

    def process(
        self, left: GrayImage, right: GrayImage, dynamic: BoolMask | LazyMask | None = None
    ) -> FrontendResult:
        """Stereo keypoints of one rectified pair; ``dynamic`` (bool ``(h, w)``, left image)
        marks pixels whose keypoints are dropped. A callable ``dynamic`` is called after the
        left image's FAST candidates are found (see :meth:`OrbExtractor.extract`)."""
        t0 = time.perf_counter()
        future: Future[tuple[Keypoints, ImagePyramid]] | None = None
        if self._pool is not None:
            future = self._pool.submit(self._right.extract, right)
        kl, pl = self._left.extract(left, exclude=dynamic)
        kr, pr = future.result() if future is not None else self._right.extract(right)
        t1 = time.perf_counter()
        stereo = match_stereo(kl, pl, kr, pr, self.camera, config=self._stereo)
        t2 = time.perf_counter()
        return FrontendResult(stereo, pl, FrontendTimings((t1 - t0) * 1e3, (t2 - t1) * 1e3))

    def process_mono(
        self, left: GrayImage, dynamic: BoolMask | LazyMask | None = None
    ) -> tuple[Keypoints, ImagePyramid]:
        """Left keypoints only (monocular mode), dynamic pixels dropped as in :meth:`process`."""
        return self._left.extract(left, exclude=dynamic)

    def close(self) -> None:
        """Stop the worker thread (idempotent)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def __enter__(self) -> StereoFrontend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
