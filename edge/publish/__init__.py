"""Publishing what the runtime computes over Zenoh, and subscribing to it (docs/zenoh.md).

``from edge.publish import subscribe_poses, latest_pose`` for applications; the runtime uses
``edge.publish.cli_args``. Zenoh is imported only when one of those names is first used, so
``edge.publish.base`` (the Publisher protocol, NullPublisher) stays free of it.
"""

from __future__ import annotations

from typing import Any

__all__ = ["NullPublisher", "Publisher", "Subscription", "latest_pose", "subscribe_poses"]


def __getattr__(name: str) -> Any:
    if name in ("Publisher", "NullPublisher"):
        from edge.publish import base

        return getattr(base, name)
    if name in ("subscribe_poses", "latest_pose", "Subscription"):
        from edge.publish import subscribe

        return getattr(subscribe, name)
    raise AttributeError(f"module 'edge.publish' has no attribute {name!r}")
