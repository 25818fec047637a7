"""``ZenohPublisher``: poses, masks and status over Zenoh, without ever blocking the SLAM loop.

The caller's methods only stamp, copy and append to bounded queues (a few microseconds); one
background thread ("edge-publish") encodes and calls ``put``. When a queue is full the *oldest*
entry is dropped and counted (:class:`PublishCounters`). All zenoh publishers use
``CongestionControl.DROP``: a slow or stalled subscriber, or a dead router, costs messages, never
time on the tracking thread. The session reconnects by itself (see :mod:`edge.publish.config`).

Nothing lost at the start: the pose publisher is a zenoh-ext *advanced publisher* that keeps its
last :data:`POSE_CACHE` poses, announces itself (publisher detection) and sends a heartbeat with
its last sequence number. A subscriber (:mod:`edge.publish.subscribe`) that links up later, for
example a listener still retrying its connection when the replay starts, fetches the cache first,
so it gets every pose from seq 0 as long as it connects within the cache's span.

Late joiners that only want the newest value: queryables on ``edge/<id>/pose`` and
``edge/<id>/status`` answer a ``get`` with the latest message at once; ``edge/<id>/pose?since=A;
until=B`` answers every pose still kept (the last :data:`POSE_CACHE`) with ``A <= seq <= B`` —
the subscriber's gap fill when its first pose of a device is not seq 0. Presence: the liveliness
token ``edge/<id>`` lives as long as the session.

Who received it: the publisher watches whether any subscriber matches its pose key and whether
any zenoh peer or router is linked at all; :meth:`ZenohPublisher.delivery_line` says so at the
end (and a warning says so a few seconds in when nothing has been reached yet).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from typing import Any

import numpy as np
import zenoh
from numpy.typing import NDArray
from zenoh import ext

from edge.publish.base import PublishCounters
from edge.publish.config import (
    clean_zenoh_error,
    close_session,
    describe_endpoints,
    open_session,
)
from edge.publish.messages import (
    TRACKING_STATES,
    MaskMessage,
    MessageError,
    StatusMessage,
    check_device_id,
    encode_mask,
    encode_pose,
    encode_status,
    liveliness_key,
    mask_key,
    pose_from_T,
    pose_key,
    status_key,
)
from edge.publish.ros2 import Ros2PosePublisher

log = logging.getLogger(__name__)

#: Poses the advanced publisher keeps for subscribers that link up late (about 34 s at 30 Hz).
POSE_CACHE = 1024
#: Seconds between heartbeats (lets subscribers detect and recover a lost last pose).
HEARTBEAT_S = 0.5
#: Seconds after opening before warning that no peer or router has been reached.
REACH_WARN_S = 3.0

_JSON = zenoh.Encoding.APPLICATION_JSON
_DROP = zenoh.CongestionControl.DROP


class ZenohPublisher:
    """Implements :class:`edge.publish.base.Publisher` on an open zenoh session.

    ``pose_queue`` / ``mask_queue`` bound the hand-over queues (oldest dropped first).
    ``ros2_domain`` not None also publishes geometry_msgs/PoseStamped for rmw_zenoh.
    ``owns_session``: close the session in :meth:`close`. ``endpoints``: how the session was
    told to reach others (for the "nobody reached" message), e.g. ``"connect tcp/10.0.0.2:7447"``.
    ``zenoh_cache``: poses zenoh-ext's cache keeps (the gap-fill queryable keeps
    :data:`POSE_CACHE` either way; smaller only in tests of the gap fill).
    """

    def __init__(
        self,
        session: zenoh.Session,
        device_id: str,
        *,
        status_period_s: float = 1.0,
        pose_queue: int = 1024,
        mask_queue: int = 2,
        ros2_domain: int | None = None,
        ros2_topic: str | None = None,
        owns_session: bool = True,
        endpoints: str = "",
        zenoh_cache: int = POSE_CACHE,
    ) -> None:
        self.device_id = check_device_id(device_id)
        self.counters = PublishCounters()
        self._session = session
        self._owns_session = owns_session
        self._status_period_s = status_period_s
        self._t0 = time.monotonic()
        self._last_status = -float("inf")
        self._last_state: str | None = None
        self._pose_seq = 0
        self._mask_seq = 0
        self._status_seq = 0
        self._latest_pose: bytes | None = None
        self._recent_poses: deque[tuple[int, bytes]] = deque(maxlen=POSE_CACHE)
        self._latest_status: bytes | None = None
        self._poses: deque[tuple[Any, ...]] = deque()
        self._masks: deque[tuple[Any, ...]] = deque()
        self._statuses: deque[StatusMessage] = deque()
        self._pose_cap, self._mask_cap = pose_queue, mask_queue
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stopping = False
        self._closed = False
        self._warned = False
        self._endpoints = endpoints
        self._reached = False
        self._reach_warned = False
        self._matched = False

        # Not ``express``: an express message takes a transmit batch of its own, so a burst (the
        # sender draining its queue after a stall) overflows zenoh's few batches and is dropped;
        # batched, the burst shares one. zenoh sends a batch as soon as the link is free, so a
        # lone pose is not delayed (bench.zenoh_latency: the same p50 either way).
        self._pose_pub = ext.declare_advanced_publisher(
            session, pose_key(device_id), encoding=_JSON, congestion_control=_DROP,
            priority=zenoh.Priority.DATA_HIGH,
            cache=ext.CacheConfig(zenoh_cache),
            sample_miss_detection=ext.MissDetectionConfig(heartbeat=HEARTBEAT_S,
                                                          sporadic_heartbeat=None),
            publisher_detection=True)
        # The advanced publisher has no matching status: a plain publisher on the same key,
        # never put on, tells whether any subscriber matches.
        self._match_probe = session.declare_publisher(pose_key(device_id))
        self._match_listener = self._match_probe.declare_matching_listener(self._on_matching)
        # (the stub says bool; zenoh 1.10 returns a MatchingStatus: read either)
        status = self._match_probe.matching_status
        self._matched = bool(getattr(status, "matching", status))
        self._status_pub = session.declare_publisher(
            status_key(device_id), encoding=_JSON, congestion_control=_DROP)
        self._mask_pub = session.declare_publisher(
            mask_key(device_id), encoding=zenoh.Encoding.IMAGE_PNG, congestion_control=_DROP,
            priority=zenoh.Priority.DATA_LOW)
        self._queryables = [
            session.declare_queryable(pose_key(device_id), self._answer_pose),
            session.declare_queryable(status_key(device_id), self._answer_status),
        ]
        self._token = session.liveliness().declare_token(liveliness_key(device_id))
        self._ros2 = (None if ros2_domain is None else
                      Ros2PosePublisher(session, device_id, domain_id=ros2_domain,
                                        topic=ros2_topic))
        self._thread = threading.Thread(target=self._run, name="edge-publish", daemon=True)
        self._thread.start()
        log.info("publishing under edge/%s/{pose,mask,status} (zenoh id %s)",
                 device_id, session.zid())

    @classmethod
    def open(cls, conf: zenoh.Config, device_id: str, **kwargs: Any) -> ZenohPublisher:
        """Open a session from ``conf`` (see :func:`build_zenoh_config`) and publish on it."""
        session = open_session(conf, f"publisher {device_id}")
        try:
            return cls(session, device_id, owns_session=True,
                       endpoints=kwargs.pop("endpoints", None) or describe_endpoints(conf),
                       **kwargs)
        except BaseException:
            close_session(session, f"publisher {device_id}")
            raise

    # --- the Publisher protocol (called on the tracking thread) -----------------------------

    def pose(
        self, t_ns: int, state: str, map_id: int, T_world_cam: NDArray[np.float64] | None
    ) -> None:
        if state not in TRACKING_STATES:
            raise MessageError("pose", f"state {state!r} is not one of {TRACKING_STATES}")
        if T_world_cam is None:
            if state == "ok":
                raise MessageError("pose", "state 'ok' needs T_world_cam")
            if state == self._last_state:
                return
        self._last_state = state
        T = None if T_world_cam is None else np.array(T_world_cam, dtype=np.float64)
        item = (self._pose_seq, int(t_ns), state, int(map_id), T, time.time_ns())
        self._pose_seq += 1
        self.counters.poses_queued += 1
        with self._lock:
            if len(self._poses) >= self._pose_cap:
                self._poses.popleft()
                self.counters.poses_dropped += 1
            self._poses.append(item)
        self._wake.set()

    def mask(self, t_ns: int, mask: NDArray[np.bool_], model_id: str) -> None:
        item = (self._mask_seq, int(t_ns), np.array(mask, dtype=np.bool_), model_id,
                time.time_ns())
        self._mask_seq += 1
        with self._lock:
            if len(self._masks) >= self._mask_cap:
                self._masks.popleft()
                self.counters.masks_dropped += 1
            self._masks.append(item)
        self._wake.set()

    def status(self, fps: float, dropped: int, state: str, model_id: str) -> None:
        now = time.monotonic()
        if now - self._last_status < self._status_period_s:
            return
        self._last_status = now
        msg = StatusMessage(self.device_id, self._status_seq, round(float(fps), 3), int(dropped),
                            state, model_id, round(now - self._t0, 3), self.counters.dropped,
                            time.time_ns(), publish_queue=len(self._poses))
        self._status_seq += 1
        with self._lock:
            self._statuses.append(msg)
            if len(self._statuses) > 4:
                self._statuses.popleft()
        self._wake.set()

    def close(self) -> None:
        """Send what is queued (up to 2 s), withdraw the token, close the session. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stopping = True
        self._wake.set()
        self._thread.join(timeout=2.0)
        if self._thread.is_alive():
            log.warning("publisher %s: background sender did not stop in 2 s", self.device_id)
        self._check_reach()
        try:
            if self._ros2 is not None:
                self._ros2.close()
            self._token.undeclare()
            self._match_listener.undeclare()
            for q in self._queryables:
                q.undeclare()
            for p in (self._pose_pub, self._match_probe, self._status_pub, self._mask_pub):
                p.undeclare()
        except zenoh.ZError as exc:
            log.warning("publisher %s: undeclare: %s", self.device_id, clean_zenoh_error(exc))
        if self._owns_session:
            close_session(self._session, f"publisher {self.device_id}")
        (log.info if self._reached else log.warning)("%s", self.delivery_line())

    def delivery_line(self) -> str:
        """One line: what was published and whether anyone could have received it."""
        c = self.counters
        head = f"publisher {self.device_id}: {c.poses_sent} poses published"
        tail = (f"{c.poses_dropped} dropped in queue; {c.masks_sent} masks, {c.masks_dropped} "
                f"dropped; {c.send_errors} send errors")
        if not self._reached:
            where = f" ({self._endpoints})" if self._endpoints else ""
            return (f"{head} but no zenoh peer or router was reached{where}: nobody received "
                    f"them; {tail}")
        if c.poses_matched == 0:
            return (f"{head}; peers were reached but no subscriber to edge/{self.device_id}/pose "
                    f"was matched (a subscriber that links up later gets the last {POSE_CACHE} "
                    f"from the cache); {tail}")
        return (f"{head}, {c.poses_matched} of them while a subscriber was matched (the others "
                f"wait in the last-{POSE_CACHE} cache for late subscribers); {tail}")

    def _on_matching(self, status: zenoh.MatchingStatus) -> None:
        self._matched = bool(status.matching)

    def _check_reach(self) -> None:
        """Update whether a peer or router is (or was) linked; warn once if none after a while."""
        try:
            if not self._reached:
                info = self._session.info
                self._reached = bool(list(info.peers_zid()) or list(info.routers_zid()))
        except zenoh.ZError:
            return
        if (not self._reached and not self._reach_warned
                and time.monotonic() - self._t0 > REACH_WARN_S):
            self._reach_warned = True
            where = f" at {self._endpoints}" if self._endpoints else ""
            log.warning("publisher %s: no zenoh peer or router reached%s after %.0f s; still "
                        "trying in the background (is the router or listener running?)",
                        self.device_id, where, REACH_WARN_S)

    def __enter__(self) -> ZenohPublisher:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # --- background sender --------------------------------------------------------------------

    def _run(self) -> None:
        last_check = -float("inf")
        while True:
            self._wake.wait(0.5)
            self._wake.clear()
            if time.monotonic() - last_check >= 0.25:
                last_check = time.monotonic()
                self._check_reach()
            while True:
                item: Any
                with self._lock:
                    if self._poses:
                        kind, item = "pose", self._poses.popleft()
                    elif self._statuses:
                        kind, item = "status", self._statuses.popleft()
                    elif self._masks:
                        kind, item = "mask", self._masks.popleft()
                    else:
                        break
                self._send(kind, item)
            if self._stopping:
                return

    def _send(self, kind: str, item: Any) -> None:
        try:
            if kind == "pose":
                seq, t_ns, state, map_id, T, wall_ns = item
                payload = encode_pose(pose_from_T(self.device_id, seq, t_ns, state=state,
                                                  map_id=map_id, T_world_cam=T,
                                                  wall_ns=wall_ns))
                self._pose_pub.put(payload)
                self._latest_pose = payload
                self._recent_poses.append((seq, payload))
                self.counters.poses_sent += 1
                if self._matched:
                    self.counters.poses_matched += 1
                if self._ros2 is not None and T is not None:
                    self._ros2.publish(t_ns, T, wall_ns)
                    self.counters.ros2_sent += 1
            elif kind == "status":
                payload = encode_status(item)
                self._status_pub.put(payload)
                self._latest_status = payload
                self.counters.status_sent += 1
            else:
                seq, t_ns, mask, model_id, wall_ns = item
                png, head = encode_mask(MaskMessage(self.device_id, seq, t_ns, model_id, mask,
                                                    wall_ns))
                self._mask_pub.put(png, attachment=head)
                self.counters.masks_sent += 1
        except (zenoh.ZError, MessageError) as exc:
            self.counters.send_errors += 1
            text = clean_zenoh_error(exc) if isinstance(exc, zenoh.ZError) else str(exc)
            (log.debug if self._warned else log.warning)(
                "publisher %s: %s not sent: %s", self.device_id, kind, text)
            self._warned = True

    # --- late joiners -------------------------------------------------------------------------

    def _answer_pose(self, query: zenoh.Query) -> None:
        """The latest pose; with ``?since=A;until=B`` every kept pose with A <= seq <= B."""
        key = pose_key(self.device_id)
        since = query.parameters.get("since")
        if since is None:
            self._answer(query, key, self._latest_pose)
            return
        until = query.parameters.get("until")
        try:
            lo, hi = int(since), (int(until) if until is not None else None)
        except ValueError:
            with query:
                query.reply_err(f"since/until must be integers, got {since!r}/{until!r}")
            return
        with query:
            for seq, payload in list(self._recent_poses):
                if seq >= lo and (hi is None or seq <= hi):
                    query.reply(key, payload, encoding=_JSON)

    def _answer_status(self, query: zenoh.Query) -> None:
        self._answer(query, status_key(self.device_id), self._latest_status)

    @staticmethod
    def _answer(query: zenoh.Query, key: str, latest: bytes | None) -> None:
        with query:
            if latest is not None:
                query.reply(key, latest, encoding=_JSON)
