"""Compiled kernels, on demand: numba where it is installed, the callers' numpy code where not.

A few inner loops of the runtime are compiled with numba: ORB's descriptors
(:mod:`edge.features.rbrief`), the stereo window costs (:mod:`edge.features.stereo_match`), the
projection search (:mod:`edge.slam.matching`) and the pose optimisation
(:mod:`edge.slam.optimizer`). numba is imported, and each kernel compiled or loaded from numba's
cache next to its source file, on the kernel's first call: about 0.3 s of CPU for numba and up
to 0.3 s per kernel from the cache (0.5-3 s to compile one), so a process that never runs a
kernel pays nothing.

Every kernel has a numpy or OpenCV twin that gives the same result (the tests compare them;
the pose optimiser's to rounding);
:data:`AVAILABLE` says which one runs. ``EDGE_NO_JIT=1`` in the environment turns the kernels
off (to compare, or where numba misbehaves).
"""

from __future__ import annotations

import functools
import importlib.util
import os
import sys
from collections.abc import Callable
from typing import Any

#: True when numba is installed and not turned off by ``EDGE_NO_JIT``.
AVAILABLE: bool = (importlib.util.find_spec("numba") is not None
                   and os.environ.get("EDGE_NO_JIT", "") in ("", "0"))


class Kernel:
    """A function compiled by ``numba.njit(cache=True, nogil=True)`` at its first call.

    Compiling it first compiles the kernels it calls (globals of its module that are
    :class:`Kernel` objects) and puts each compiled function in its module in place of the
    :class:`Kernel`: numba then sees, and inlines, compiled functions.
    """

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.fn = fn
        functools.update_wrapper(self, fn)

    @functools.cached_property
    def compiled(self) -> Callable[..., Any]:
        import numba

        module = sys.modules[self.fn.__module__].__dict__
        for name in self.fn.__code__.co_names:
            inner = module.get(name)
            if isinstance(inner, Kernel) and inner is not self:
                module[name] = inner.compiled
        compiled: Callable[..., Any] = numba.njit(cache=True, nogil=True)(self.fn)
        if module.get(self.fn.__name__) is self:
            module[self.fn.__name__] = compiled
        return compiled

    def __call__(self, *args: Any) -> Any:
        return self.compiled(*args)


def kernel(fn: Callable[..., Any]) -> Kernel:
    """Decorator: ``fn`` becomes a :class:`Kernel` (call it only when :data:`AVAILABLE`)."""
    return Kernel(fn)
