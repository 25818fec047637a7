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
import math
import os
from pathlib import Path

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


def usable_cores(cgroup_root: Path = Path("/sys/fs/cgroup"),
                 proc_cgroup: Path = Path("/proc/self/cgroup")) -> int:
    """The cores this process can use: its CPU affinity, capped by a cgroup CPU quota.

    A container or a systemd unit (``CPUQuota=``) may give a process fewer cores than it can
    see: cgroup v2 ``cpu.max`` (``QUOTA PERIOD`` or ``max``) along the process's cgroup and its
    parents, or cgroup v1 ``cpu.cfs_quota_us`` / ``cpu.cfs_period_us``. A fractional quota
    counts as the next whole core. Unreadable files mean no quota.
    """
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    quota = _cgroup_cpu_quota(cgroup_root, proc_cgroup)
    if quota is not None:
        cores = min(cores, max(1, math.ceil(quota - 1e-9)))
    return max(1, cores)


def _cgroup_cpu_quota(root: Path, proc_cgroup: Path) -> float | None:
    """Cores' worth of CPU time the cgroups allow (the smallest along the path), or None."""
    try:
        lines = proc_cgroup.read_text().splitlines()
    except OSError:
        return None
    limits: list[float] = []
    for line in lines:
        parts = line.split(":", 2)
        if len(parts) != 3:
            continue
        _, controllers, path = parts
        rel = path.strip("/")
        if controllers == "":  # cgroup v2: cpu.max from the process's cgroup up to the root
            base = root if (root / "cgroup.controllers").exists() else root / "unified"
            for d in _up_to(base, rel):
                limits.extend(_v2_limit(d / "cpu.max"))
        elif "cpu" in controllers.split(","):
            for mount in (root / controllers, root / "cpu", root / "cpu,cpuacct"):
                if mount.is_dir():
                    for d in _up_to(mount, rel):
                        limits.extend(_v1_limit(d))
                    break
    return min(limits) if limits else None


def _up_to(base: Path, rel: str) -> list[Path]:
    """``base/rel`` and each parent folder up to ``base`` (those that exist)."""
    parts = [p for p in rel.split("/") if p]
    dirs = [base.joinpath(*parts[:i]) for i in range(len(parts), -1, -1)]
    return [d for d in dirs if d.is_dir()]


def _v2_limit(path: Path) -> list[float]:
    try:
        quota, period = path.read_text().split()[:2]
        return [] if quota == "max" else [int(quota) / int(period)]
    except (OSError, ValueError):
        return []


def _v1_limit(folder: Path) -> list[float]:
    try:
        quota = int((folder / "cpu.cfs_quota_us").read_text())
        period = int((folder / "cpu.cfs_period_us").read_text())
    except (OSError, ValueError):
        return []
    return [quota / period] if quota > 0 and period > 0 else []
