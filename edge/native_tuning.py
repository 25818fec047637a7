"""Process-wide native settings under the runtime: BLAS in the calling thread, freed memory kept.

* **BLAS threads.** The runtime parallelises with threads of its own (reader, front end, the
  right image's ORB, tracking, local mapping; OpenCV and numpy release the GIL). numpy's BLAS
  (OpenBLAS in the numpy wheels) would by default add a pool of one worker per core for every
  matrix product above a small size (the intensity centroids' ``(n, 961) @ (961, 2)``, the pose
  optimiser's normal equations, bundle adjustment) and its workers busy-wait between calls: on
  a 2-core device they take the cores the runtime's threads need. Measured on the 2-core AMD
  EPYC (BENCHMARKS.md, issue 10, 2026-12-18): ORB extraction of one 1280x720 image 98 -> 18 ms
  CPU, the whole loop about 156 -> 79 ms CPU per 1280x720 stereo frame with one BLAS thread.
* **The allocator.** Every frame allocates and frees tens of megabytes of numpy temporaries
  (pyramids, stereo windows, candidate pairs). glibc's malloc serves blocks above its mmap
  threshold with fresh ``mmap`` pages and hands freed heap tops back to the kernel, so the
  next frame page-faults them in again: about 2,000 faults per 1280x720 frame, 3 us each on
  this virtual machine (stereo matching alone 13.4 -> 8.2 ms per frame without them). With a
  fixed mmap threshold of 32 MB and a trim threshold of 128 MB the freed blocks are reused;
  the peak resident memory is unchanged (it was already reached by the first frames).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os

log = logging.getLogger(__name__)

#: Environment variables that, when set, choose the BLAS thread count instead of the runtime.
BLAS_ENV = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")
#: glibc's environment variables for the two malloc settings (they win when set).
MALLOC_ENV = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")
#: ``mallopt`` parameters (glibc's ``malloc.h``).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
#: Blocks above this are mmapped (glibc's largest allowed value on 64-bit).
MMAP_THRESHOLD = 32 * 1024 * 1024
#: Free memory at the top of a heap is returned to the kernel above this.
TRIM_THRESHOLD = 128 * 1024 * 1024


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


def keep_freed_memory(
    mmap_threshold: int = MMAP_THRESHOLD, trim_threshold: int = TRIM_THRESHOLD
) -> bool:
    """Let glibc's malloc reuse freed blocks instead of returning them to the kernel (see the
    module docstring). Left alone when one of :data:`MALLOC_ENV` is set, or without glibc.
    Returns whether both settings were applied."""
    if any(os.environ.get(k) for k in MALLOC_ENV):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl has no tunable mallopt either)
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    ok = mallopt(_M_MMAP_THRESHOLD, mmap_threshold) == 1
    return mallopt(_M_TRIM_THRESHOLD, trim_threshold) == 1 and ok
