"""``StereoSource``: what every frame source (recording, EuRoC folder, camera) provides.

A source yields frames **as captured**, i.e. not rectified: the runtime builds one
:class:`edge.calib.rectify.Rectifier` from ``source.calibration`` (and ``source.rectification``
when the source stores one, e.g. a camera's on-board rectification) and rectifies each frame.
Frames come in increasing ``t_ns`` order with ``index`` counting from 0.
"""

from __future__ import annotations

from collections.abc import Iterator
from types import TracebackType
from typing import Protocol, TypeVar, runtime_checkable

from edge.calib.io import StereoRectification
from edge.types import StereoCalibration, StereoFrame

_S = TypeVar("_S", bound="StereoSource")


@runtime_checkable
class StereoSource(Protocol):
    """A stream of :class:`~edge.types.StereoFrame` plus the calibration of the pair.

    Classes that subclass this protocol explicitly inherit the context-manager methods
    (``with source: ...`` closes it).
    """

    @property
    def calibration(self) -> StereoCalibration:
        """The pair's calibration (intrinsics, distortion, extrinsics) as captured."""
        ...

    @property
    def rectification(self) -> StereoRectification | None:
        """A stored rectification to use instead of computing one; None to compute."""
        ...

    def __iter__(self) -> Iterator[StereoFrame]:
        """The frames in time order (a recording starts again from its first frame)."""
        ...

    def close(self) -> None:
        """Release files or devices; idempotent."""
        ...

    def __enter__(self: _S) -> _S:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


@runtime_checkable
class CountsDrops(Protocol):
    """A live source that counts the camera frames it delivered to nobody (the front end was
    busy, or the camera lost them): :class:`edge.sources.newest.NewestFrames`."""

    @property
    def dropped(self) -> int: ...
