"""What the runtime calls to publish, and the publisher that does nothing (``--no-publish``).

The SLAM loop calls exactly these four methods. Implementations must never block the caller for
longer than a few microseconds and must never raise for network trouble: they drop and count.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray


class Publisher(Protocol):
    """Where the runtime sends what it computes."""

    def pose(
        self, t_ns: int, state: str, map_id: int, T_world_cam: NDArray[np.float64] | None
    ) -> None:
        """One processed frame. ``state`` in {"initializing", "ok", "lost"}.

        ``T_world_cam`` (4x4 float64) is None when the frame was not tracked; then only a state
        change is published (nothing at all if the state did not change).
        """
        ...

    def mask(self, t_ns: int, mask: NDArray[np.bool_], model_id: str) -> None:
        """The (H, W) bool mask (True = dynamic pixel) used on frame ``t_ns``. Copied on call."""
        ...

    def status(self, fps: float, dropped: int, state: str, model_id: str) -> None:
        """Called every frame; published about once a second. ``dropped``: frames dropped so far."""
        ...

    def close(self) -> None:
        """Flush what can be flushed quickly, withdraw the liveliness token, close the session."""
        ...


@dataclass
class PublishCounters:
    """What a publisher did, for logs and the status message.

    ``*_dropped`` counts messages the publisher discarded itself because its queue was full (the
    oldest is dropped first). Messages zenoh drops under congestion (``CongestionControl.DROP``)
    are invisible here; subscribers see them as gaps in ``seq``. ``poses_matched``: poses put
    while at least one subscriber matched the pose key (the others can still reach a subscriber
    that links up later, from the publisher's cache).
    """

    poses_queued: int = 0
    poses_sent: int = 0
    poses_matched: int = 0
    poses_dropped: int = 0
    masks_sent: int = 0
    masks_dropped: int = 0
    status_sent: int = 0
    ros2_sent: int = 0
    send_errors: int = 0

    @property
    def dropped(self) -> int:
        return self.poses_dropped + self.masks_dropped


class NullPublisher:
    """Publishes nothing; every call returns at once. Used for ``--no-publish`` and in tests."""

    def __init__(self) -> None:
        self.counters = PublishCounters()

    def pose(
        self, t_ns: int, state: str, map_id: int, T_world_cam: NDArray[np.float64] | None
    ) -> None:
        return None

    def mask(self, t_ns: int, mask: NDArray[np.bool_], model_id: str) -> None:
        return None

    def status(self, fps: float, dropped: int, state: str, model_id: str) -> None:
        return None

    def close(self) -> None:
        return None
