"""A small Python API for applications that use what edge-slam devices publish.

>>> with subscribe_poses(lambda m: print(m.device, m.p), device="all",
...                      connect=["tcp/192.168.1.20:7447"]) as sub:
...     time.sleep(10)
>>> latest_pose("cam0", connect=["tcp/192.168.1.20:7447"])   # PoseMessage or None

Callbacks run on a zenoh thread: keep them short (hand work to a queue).

Nothing lost at the start: a device's pose publisher keeps its last poses in a cache
(:data:`edge.publish.zenoh_pub.POSE_CACHE`). For each device, once its liveliness token
``edge/<id>`` arrives, the subscription declares a zenoh-ext *advanced subscriber* that fetches
that history first and then the live stream, in order; heartbeats let it recover poses lost in
transit (a router that died and came back). If the first pose it sees is still not seq 0 (a
live pose overtook the history at first contact), a gap fill asks the device for the earlier
ones (``edge/<id>/pose?since=0;until=...``) and delivers everything in seq order. So a listener
started before the device receives every pose from seq 0, and one started late receives the
cached ones first. Poses whose device token was never seen are not delivered (undecodable ones
are still reported).

Honest counting: ``missed`` is, per device, the number of seqs up to the highest received that
never arrived, counting the ones *before the first received* (a device's first seq is 0). A
``seq`` that goes backwards means the device restarted; the earlier run's count is kept.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh
from zenoh import ext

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


_REORDER_WINDOW = 64
#: Seconds a gap-fill query waits for the device's answer.
FILL_TIMEOUT_S = 2.0

#: Poses a subscriber asks each publisher's cache for when it detects it (its history).
HISTORY_SAMPLES = 4096


@dataclass
class SubscriptionCounters:
    """What arrived, per subscription.

    ``poses`` delivered; ``missed``: seqs never received up to the highest one seen, including
    the ones before the first received (``missed_before_first`` of them), summed over devices
    and device restarts; ``duplicates`` (a seq delivered twice, dropped); ``bad`` (undecodable);
    ``restarts`` (seq went backwards).
    """

    poses: int = 0
    status: int = 0
    missed_closed: int = 0
    missed_before_first: int = 0
    duplicates: int = 0
    bad: int = 0
    restarts: int = 0
    last_seq: dict[str, int] = field(default_factory=dict)
    received_in_run: dict[str, int] = field(default_factory=dict)
    _recent: dict[str, deque[int]] = field(default_factory=dict, repr=False)

    @property
    def missed(self) -> int:
        """Seqs never received: ``sum(last + 1 - received)`` over devices and restarts."""
        live = sum(last + 1 - self.received_in_run.get(dev, 0)
                   for dev, last in self.last_seq.items())
        return self.missed_closed + live

    def count(self, device: str, seq: int) -> bool:
        """Record the arrival of ``seq`` from ``device``; False for a duplicate (drop it).

        A seq a little behind the highest (within :data:`_REORDER_WINDOW`) that was not seen yet
        is a late arrival and fills its gap; one further behind means the device restarted.
        """
        last = self.last_seq.get(device)
        recent = self._recent.setdefault(device, deque(maxlen=_REORDER_WINDOW))
        if last is None:
            self.missed_before_first += seq
        elif seq <= last and last - seq < _REORDER_WINDOW:
            if seq in recent:
                self.duplicates += 1
                return False
            recent.append(seq)  # a late arrival fills its gap
            self.received_in_run[device] += 1
            self.poses += 1
            return True
        elif seq < last:
            self.restarts += 1
            self.missed_closed += last + 1 - self.received_in_run.get(device, 0)
            self.received_in_run[device] = 0
            self.missed_before_first += seq
            recent.clear()
        recent.append(seq)
        self.last_seq[device] = seq
        self.received_in_run[device] = self.received_in_run.get(device, 0) + 1
        self.poses += 1
        return True


class Subscription:
    """Live pose (and optionally status / presence) stream; :meth:`close` ends it.

    ``history``: first fetch what each device's pose cache holds (up to
    :data:`HISTORY_SAMPLES`), also from devices that appear later, recover poses lost in
    transit (heartbeats) and fill a gap at first contact; False: live poses only (what is lost
    is counted in ``missed``, nothing is fetched).
    """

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
        history: bool = True,
    ) -> None:
        chunk = "*" if device == "all" else check_device_id(device, "--device")
        self.counters = SubscriptionCounters()
        self._on_pose, self._on_status = on_pose, on_status
        self._on_presence, self._on_error = on_presence, on_error
        self._lock = threading.Lock()
        self._owns = session is None
        self._session = session if session is not None else open_session(
            conf if conf is not None else build_zenoh_config(role="listener"), "subscriber")
        self._peers_seen = False
        self._history = history
        self._closing = False
        # One advanced subscriber per device, declared when the device's liveliness token is
        # seen (see _declare_device); a plain one reports what cannot be decoded.
        self._devices: dict[str, list[Any]] = {}
        self._todo: queue.Queue[tuple[str, str, int] | None] = queue.Queue()
        self._filling: dict[str, list[PoseMessage]] = {}
        self._worker = threading.Thread(target=self._declare_loop, name="edge-subscribe",
                                        daemon=True)
        self._worker.start()
        self._subs: list[Any] = [
            self._session.declare_subscriber(pose_key(chunk), self._pose_plain),
            self._session.liveliness().declare_subscriber(
                liveliness_key(chunk), self._token, history=True),
        ]
        if on_status is not None:
            self._subs.append(self._session.declare_subscriber(status_key(chunk), self._status))
        if on_presence is not None:
            self._subs.append(self._session.liveliness().declare_subscriber(
                liveliness_key(chunk), self._presence, history=True))

    def peers_reached(self) -> bool:
        """Whether this session is (or was, at any earlier call) linked to a peer or router."""
        if not self._peers_seen:
            info = self._session.info
            self._peers_seen = bool(list(info.peers_zid()) or list(info.routers_zid()))
        return self._peers_seen

    def devices(self) -> list[str]:
        """The devices whose pose stream this subscription has opened (token seen)."""
        with self._lock:
            return sorted(self._devices)

    def close(self) -> None:
        self.peers_reached()
        self._closing = True
        self._todo.put(None)
        self._worker.join(timeout=5.0)
        with self._lock:
            device_subs = [s for subs in self._devices.values() for s in subs]
        for sub in [*reversed(device_subs), *reversed(self._subs)]:
            with contextlib.suppress(zenoh.ZError):
                sub.undeclare()
        self._subs = []
        if self._owns:
            close_session(self._session, "subscriber")

    # --- per-device advanced subscribers --------------------------------------------------------

    def _token(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT or self._closing:
            return
        try:
            device = device_from_key(str(sample.key_expr))
        except MessageError:
            return
        self._todo.put(("declare", device, 0))

    def _declare_loop(self) -> None:
        while True:
            task = self._todo.get()
            if task is None:
                return
            what, device, first_seq = task
            if what == "fill":
                self._fill(device, first_seq)
                continue
            with self._lock:
                if device in self._devices or self._closing:
                    continue
            try:
                subs = self._declare_device(device)
            except zenoh.ZError as exc:
                log.warning("subscriber: cannot subscribe to %s: %s", device, exc)
                continue
            with self._lock:
                self._devices[device] = subs

    def _declare_device(self, device: str) -> list[Any]:
        """The advanced subscriber of one device, declared once its liveliness token is seen.

        By then the device's declarations, its pose cache among them, have reached this
        session (declarations travel in order, the token last), so the initial history query
        finds the cache; live poses that arrive while it runs are held back and delivered in
        seq order after it. Declared earlier (before any link), the first live pose could
        overtake a late history and the poses before it would be lost.
        """
        hist = (ext.HistoryConfig(detect_late_publishers=True, max_samples=HISTORY_SAMPLES)
                if self._history else None)
        recovery = (ext.RecoveryConfig(periodic_queries=None, heartbeat=True)
                    if self._history else None)
        sub = ext.declare_advanced_subscriber(
            self._session, pose_key(device), self._pose, history=hist, recovery=recovery,
            subscriber_detection=True)
        # No sample-miss listener: ``missed`` is counted from the seqs, and a miss callback
        # that zenoh's background task fires while Python shuts down aborts the process.
        return [sub]

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # --- zenoh callbacks ----------------------------------------------------------------------

    def _pose_plain(self, sample: zenoh.Sample) -> None:
        """Every sample on the pose key: only reports what cannot be decoded, for devices
        without their own subscriber (theirs reports it); poses are delivered by those."""
        try:
            device = device_from_key(str(sample.key_expr))
        except MessageError:
            device = ""
        with self._lock:
            if device in self._devices:
                return
        try:
            decode_pose(sample.payload.to_bytes(), str(sample.key_expr))
        except MessageError as exc:
            self._report(exc)
            return
        log.debug("subscriber: pose on %s before (or without) the device's liveliness token",
                  sample.key_expr)

    def _pose(self, sample: zenoh.Sample) -> None:
        msg = self._decode(sample, decode_pose)
        if msg is None:
            return
        with self._lock:
            held = self._filling.get(msg.device)
            if held is not None:  # a gap fill is running: keep the order, deliver after it
                held.append(msg)
                return
            if self._history and msg.seq > 0 and msg.device not in self.counters.last_seq:
                self._filling[msg.device] = [msg]
                self._todo.put(("fill", msg.device, msg.seq))
                return
            fresh = self.counters.count(msg.device, msg.seq)
        if fresh:
            self._on_pose(msg)

    def _fill(self, device: str, first_seq: int) -> None:
        """The first pose seen from ``device`` is ``first_seq`` > 0: ask the device for the
        earlier ones it still keeps (``edge/<id>/pose?since=0;until=first_seq-1``), deliver
        them in order, then the live poses held meanwhile. Normally zenoh's history already
        delivered them (then the first pose seen is seq 0 and this never runs); this covers
        the live pose that overtakes the history at the very first contact."""
        found: dict[int, PoseMessage] = {}
        key = pose_key(device)
        selector = zenoh.Selector(key, zenoh.Parameters({"since": "0",
                                                         "until": str(first_seq - 1)}))
        try:
            for reply in self._session.get(selector, timeout=FILL_TIMEOUT_S,
                                           consolidation=zenoh.ConsolidationMode.NONE):
                if reply.ok is None:
                    continue
                msg = self._decode(reply.ok, decode_pose)
                if msg is not None and msg.device == device and msg.seq < first_seq:
                    found[msg.seq] = msg
        except zenoh.ZError as exc:
            log.warning("subscriber: gap fill for %s failed: %s", device, exc)
        if found:
            log.debug("subscriber: %s: %d earlier poses fetched by gap fill", device, len(found))
        batch = [found[s] for s in sorted(found)]
        while True:
            with self._lock:
                held = self._filling.get(device, [])
                if not batch and not held:
                    self._filling.pop(device, None)
                    return
                self._filling[device] = []
            for msg in batch + held:
                with self._lock:
                    fresh = self.counters.count(msg.device, msg.seq)
                if fresh:
                    self._on_pose(msg)
            batch = []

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
            self._report(exc)
            return None

    def _report(self, exc: MessageError) -> None:
        self.counters.bad += 1
        if self._on_error is not None:
            self._on_error(exc)
        else:
            log.warning("%s", exc)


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
    :class:`Subscription` (``on_status``, ``on_presence``, ``on_error``, ``history``,
    ``session``).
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
