"""The feature front end of one stereo frame: ORB on both images, masking, stereo matching.

``StereoFrontend.process(left, right, dynamic)`` extracts ORB keypoints on the left image in the
calling thread and on the right image in a worker thread at the same time (OpenCV releases the
GIL in FAST, resize, blur and descriptor computation, so on two cores the two extractions overlap),
removes left keypoints on dynamic pixels *before* the per-level quotas are filled (so the target
count is met from static pixels, and before stereo matching), then matches left to right.
Inputs must be rectified.

The overlap is partial: about a third to a half of an extraction holds the GIL (OpenCV builds a
Python ``KeyPoint`` object per FAST corner and per described keypoint, and the glue between the
calls is Python), so on two cores the pair costs roughly 0.75x (752x480) to 0.95x (1280x720) of
extracting both images one after the other (``python -m bench.frontend_speed``). Per-thread CPU,
not this wall time, is what the rest of the pipeline competes with.
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass

from edge.features.orb import LazyMask, OrbConfig, OrbExtractor
from edge.features.pyramid import ImagePyramid
from edge.features.stereo_match import StereoMatchConfig, match_stereo
from edge.features.types import Keypoints, StereoKeypoints
from edge.types import BoolMask, GrayImage, RectifiedCamera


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
    """

    def __init__(
        self,
        camera: RectifiedCamera,
        orb: OrbConfig | None = None,
        stereo: StereoMatchConfig | None = None,
        parallel: bool = True,
    ) -> None:
        self.camera = camera
        self._left = OrbExtractor(orb)
        self._right = OrbExtractor(orb)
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
