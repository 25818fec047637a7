"""A small Python API for applications that use what edge-slam devices publish.

>>> with subscribe_poses(lambda m: print(m.device, m.p), device="all",
...                      connect=["tcp/192.168.1.20:7447"]) as sub:
...     time.sleep(10)
>>> latest_pose("cam0", connect=["tcp/192.168.1.20:7447"])   # PoseMessage or None

Callbacks run on a zenoh thread: keep them short (hand work to a queue). A late joiner gets each
device's latest pose at once (a query to the device's queryable) and then the live stream; the
query answer is delivered only if no live pose from that device came first. ``seq`` gaps are
counted per device as ``missed``; a ``seq`` that goes backwards means the device restarted.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from edge.publish.config import build_zenoh_config, close_session, open_session
from edge.publish.messages import (
    MessageError,
    PoseMessage,
    StatusMessage,
    check_device_id,
    decode_pose,
    decode_status,
    device_from_key,
    liveliness_key,
    pose_key,
    status_key,
)

log = logging.getLogger(__name__)


@dataclass
class SubscriptionCounters:
    """What arrived: ``poses`` delivered, ``missed`` (seq gaps), ``bad`` (undecodable)."""

    poses: int = 0
    status: int = 0
    missed: int = 0
    bad: int = 0
    restarts: int = 0
    last_seq: dict[str, int] = field(default_factory=dict)


class Subscription:
    """Live pose (and optionally status / presence) stream; :meth:`close` ends it."""

    def __init__(
        self,
        on_pose: Callable[[PoseMessage], None],
        *,
        device: str = "all",
        session: zenoh.Session | None = None,
        conf: zenoh.Config | None = None,
        on_status: Callable[[StatusMessage], None] | None = None,
        on_presence: Callable[[str, bool], None] | None = None,
        on_error: Callable[[MessageError], None] | None = None,
        latest: bool = True,
        query_timeout_s: float = 2.0,
    ) -> None:
        chunk = "*" if device == "all" else check_device_id(device, "--device")
        self.counters = SubscriptionCounters()
        self._on_pose, self._on_status = on_pose, on_status
        self._on_presence, self._on_error = on_presence, on_error
        self._lock = threading.Lock()
        self._owns = session is None
        self._session = session if session is not None else open_session(
            conf if conf is not None else build_zenoh_config(role="listener"), "subscriber")
        self._subs: list[Any] = [self._session.declare_subscriber(pose_key(chunk), self._pose)]
        if on_status is not None:
            self._subs.append(self._session.declare_subscriber(status_key(chunk), self._status))
        if on_presence is not None:
            self._subs.append(self._session.liveliness().declare_subscriber(
                liveliness_key(chunk), self._presence, history=True))
        if latest:
            self._session.get(pose_key(chunk), self._reply, timeout=query_timeout_s)

    def close(self) -> None:
        for sub in self._subs:
            with contextlib.suppress(zenoh.ZError):
                sub.undeclare()
        self._subs = []
        if self._owns:
            close_session(self._session, "subscriber")

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # --- zenoh callbacks ----------------------------------------------------------------------

    def _pose(self, sample: zenoh.Sample) -> None:
        msg = self._decode(sample, decode_pose)
        if msg is None:
            return
        with self._lock:
            last = self.counters.last_seq.get(msg.device)
            if last is not None:
                if msg.seq > last + 1:
                    self.counters.missed += msg.seq - last - 1
                elif msg.seq <= last:
                    self.counters.restarts += 1
            self.counters.last_seq[msg.device] = msg.seq
            self.counters.poses += 1
        self._on_pose(msg)

    def _reply(self, reply: zenoh.Reply) -> None:
        sample = reply.ok
        if sample is None:
            return
        msg = self._decode(sample, decode_pose)
        if msg is None:
            return
        with self._lock:
            if msg.device in self.counters.last_seq:
                return  # the live stream got there first
            self.counters.last_seq[msg.device] = msg.seq
            self.counters.poses += 1
        self._on_pose(msg)

    def _status(self, sample: zenoh.Sample) -> None:
        msg = self._decode(sample, decode_status)
        if msg is not None and self._on_status is not None:
            self.counters.status += 1
            self._on_status(msg)

    def _presence(self, sample: zenoh.Sample) -> None:
        if self._on_presence is None:
            return
        try:
            device = device_from_key(str(sample.key_expr))
        except MessageError:
            return
        self._on_presence(device, sample.kind == zenoh.SampleKind.PUT)

    def _decode(self, sample: zenoh.Sample, decode: Callable[[bytes, str], Any]) -> Any:
        try:
            return decode(sample.payload.to_bytes(), str(sample.key_expr))
        except MessageError as exc:
            self.counters.bad += 1
            if self._on_error is not None:
                self._on_error(exc)
            else:
                log.warning("%s", exc)
            return None


def subscribe_poses(
    callback: Callable[[PoseMessage], None],
    *,
    device: str = "all",
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    config_file: str | Path | None = None,
    mode: str | None = None,
    **kwargs: Any,
) -> Subscription:
    """Call ``callback(PoseMessage)`` for every pose of ``device`` (or of every device).

    Connection options as for ``edge-slam listen``; other keyword arguments go to
    :class:`Subscription` (``on_status``, ``on_presence``, ``on_error``, ``latest``, ``session``).
    """
    conf = None
    if "session" not in kwargs:
        conf = build_zenoh_config(connect=connect, listen=listen, config_file=config_file,
                                  mode=mode, role="listener")
    return Subscription(callback, device=device, conf=conf, **kwargs)


def latest_pose(
    device: str,
    *,
    connect: Sequence[str] = (),
    config_file: str | Path | None = None,
    mode: str | None = None,
    timeout_s: float = 2.0,
    session: zenoh.Session | None = None,
) -> PoseMessage | None:
    """The device's latest pose by query, or None if nobody answered within ``timeout_s``."""
    check_device_id(device, "--device")
    owns = session is None
    if session is None:
        session = open_session(build_zenoh_config(connect=connect, config_file=config_file,
                                                  mode=mode, role="listener"), "latest_pose")
    try:
        for reply in session.get(pose_key(device), timeout=timeout_s):
            if reply.ok is not None:
                return decode_pose(reply.ok.payload.to_bytes(), pose_key(device))
        return None
    finally:
        if owns:
            close_session(session, "latest_pose")
