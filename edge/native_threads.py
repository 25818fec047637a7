"""Native thread pools under the runtime's own threads: BLAS runs in the calling thread.

The runtime parallelises with threads of its own (reader, front end, the right image's ORB,
tracking, local mapping; OpenCV and numpy release the GIL). numpy's BLAS (OpenBLAS in the
numpy wheels) would by default add a pool of one worker per core for every matrix product
above a small size (the intensity centroids' ``(n, 961) @ (961, 2)``, the pose optimiser's
normal equations, bundle adjustment) and its workers busy-wait between calls: on a 2-core
device they take the cores the runtime's threads need. Measured on the 2-core AMD EPYC
(BENCHMARKS.md, issue 10, 2026-12-18): ORB extraction of one 1280x720 image 98 -> 18 ms CPU,
the whole loop 156 -> 79 ms CPU per 1280x720 stereo frame with one BLAS thread.
"""

from __future__ import annotations

import logging
import os

log = logging.getLogger(__name__)

#: Environment variables that, when set, choose the BLAS thread count instead of the runtime.
BLAS_ENV = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")


def limit_blas_threads(n: int = 1) -> bool:
    """Limit every loaded BLAS library to ``n`` threads, process-wide, from now on.

    Left alone when one of :data:`BLAS_ENV` is set (the user chose) or threadpoolctl is
    missing. Returns whether a limit was applied.
    """
    if any(os.environ.get(k) for k in BLAS_ENV):
        return False
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - a declared dependency
        log.debug("threadpoolctl not installed: BLAS threads left as they are")
        return False
    threadpool_limits(limits=n, user_api="blas")
    return True
