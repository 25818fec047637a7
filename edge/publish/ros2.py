"""ROS 2 interop without a bridge: geometry_msgs/PoseStamped as CDR on rmw_zenoh's key expression.

What a ROS 2 node running ``rmw_zenoh_cpp`` expects (ros2/rmw_zenoh, ``liveliness_utils.cpp``,
``attachment_helpers.cpp``; see docs/zenoh.md for the caveats):

* data key ``<domain>/<topic without leading/trailing '/'>/<DDS type name>/<type hash>``, e.g.
  ``0/edge/cam0/pose/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_10f3...4cd8``;
* payload: the message as little-endian plain CDR with the 4-byte encapsulation header
  ``00 01 00 00``;
* attachment: zenoh-ext serialisation of ``(int64 sequence_number, int64 source_timestamp_ns,
  uint8[16] source_gid)``, the array written as a sequence (LEB128 length 16, then the bytes);
* liveliness tokens for graph discovery, a node (``NN``) and a publisher (``MP``):
  ``@ros2_lv/<domain>/<zid>/<nid>/<id>/<NN|MP>/<enclave>/<namespace>/<node>`` and, for ``MP``,
  ``/<topic>/<type>/<hash>/<qos>``, with ``/`` inside a name written as ``%``.

No ROS 2 install was available to check this end to end; the CDR bytes are checked against
``pycdr2`` and a hand-derived encoding in the tests.
"""

from __future__ import annotations

import hashlib
import logging
import struct
from dataclasses import dataclass

import numpy as np
import zenoh
from numpy.typing import NDArray

from edge.publish.messages import MessageError
from edge.transforms import rotation_to_quat_xyzw

log = logging.getLogger(__name__)

POSE_STAMPED_DDS_TYPE = "geometry_msgs::msg::dds_::PoseStamped_"
# REP-2016 type hash of geometry_msgs/msg/PoseStamped (Iron, Jazzy and later).
POSE_STAMPED_TYPE_HASH = "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"
CDR_LE_HEADER = b"\x00\x01\x00\x00"
# All QoS fields at rmw_zenoh's defaults (reliable, volatile, keep-last 10, no deadline, ...):
# rmw_zenoh writes a field only when it differs from its default.
DEFAULT_QOS_KEYEXPR = "::,:,:,:,,"


@dataclass(frozen=True)
class PoseStampedCdr:
    """geometry_msgs/PoseStamped fields as they travel (decoded form, for checks)."""

    sec: int
    nanosec: int
    frame_id: str
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]


def encode_pose_stamped(
    t_ns: int, frame_id: str, position: NDArray[np.float64], quat_xyzw: NDArray[np.float64]
) -> bytes:
    """Little-endian CDR (XCDR1) of geometry_msgs/PoseStamped, encapsulation header included.

    Layout after the header (offsets from the body start; doubles are 8-aligned):
    ``int32 sec, uint32 nanosec, uint32 len(frame_id)+1, frame_id bytes, NUL, pad to 8,
    float64 x y z, float64 qx qy qz qw``.
    """
    sec, nanosec = divmod(int(t_ns), 1_000_000_000)
    name = frame_id.encode() + b"\x00"
    body = struct.pack("<iII", sec, nanosec, len(name)) + name
    body += b"\x00" * (-len(body) % 8)
    body += struct.pack("<7d", *(float(v) for v in position), *(float(v) for v in quat_xyzw))
    return CDR_LE_HEADER + body


def decode_pose_stamped(data: bytes) -> PoseStampedCdr:
    """Inverse of :func:`encode_pose_stamped` (little-endian only); MessageError if malformed."""
    if len(data) < 4 + 12 + 56 or data[:4] != CDR_LE_HEADER:
        raise MessageError("ros2 PoseStamped", "not little-endian CDR or too short")
    body = data[4:]
    sec, nanosec, n = struct.unpack_from("<iII", body, 0)
    end = 12 + n
    if n == 0 or end + 56 > len(body) or body[end - 1] != 0:
        raise MessageError("ros2 PoseStamped", "bad frame_id string")
    frame_id = body[12:end - 1].decode()
    off = end + (-end % 8)
    values = struct.unpack_from("<7d", body, off)
    return PoseStampedCdr(sec, nanosec, frame_id, values[:3], values[3:])


def mangle(name: str) -> str:
    """rmw_zenoh's name mangling for liveliness keys: every ``/`` becomes ``%``."""
    return name.replace("/", "%")


def topic_keyexpr(domain_id: int, topic: str, dds_type: str, type_hash: str) -> str:
    """``<domain>/<topic stripped of leading/trailing '/'>/<type>/<hash>``."""
    return f"{domain_id}/{topic.strip('/')}/{dds_type}/{type_hash}"


def node_liveliness_keyexpr(
    domain_id: int, zid: str, node_id: int, node: str, *, namespace: str = "/", enclave: str = "/"
) -> str:
    return (f"@ros2_lv/{domain_id}/{zid}/{node_id}/{node_id}/NN/{mangle(enclave)}/"
            f"{mangle(namespace)}/{mangle(node)}")


def publisher_liveliness_keyexpr(
    domain_id: int, zid: str, node_id: int, entity_id: int, node: str, topic: str, *,
    dds_type: str = POSE_STAMPED_DDS_TYPE, type_hash: str = POSE_STAMPED_TYPE_HASH,
    qos: str = DEFAULT_QOS_KEYEXPR, namespace: str = "/", enclave: str = "/",
) -> str:
    return (f"@ros2_lv/{domain_id}/{zid}/{node_id}/{entity_id}/MP/{mangle(enclave)}/"
            f"{mangle(namespace)}/{mangle(node)}/{mangle(topic)}/{mangle(dds_type)}/"
            f"{mangle(type_hash)}/{qos}")


def rmw_attachment(sequence_number: int, source_timestamp_ns: int, gid: bytes) -> bytes:
    """zenoh-ext serialisation of ``(int64, int64, std::array<uint8_t, 16>)``, as rmw_zenoh."""
    if len(gid) != 16:
        raise ValueError("gid must be 16 bytes")
    return struct.pack("<qq", sequence_number, source_timestamp_ns) + b"\x10" + gid


class Ros2PosePublisher:
    """Publishes each tracked pose as geometry_msgs/PoseStamped for rmw_zenoh subscribers.

    Declares a node token and a publisher token so ``ros2 topic list`` sees the topic. Call
    :meth:`publish` from the publishing thread only; :meth:`close` withdraws the tokens.
    """

    def __init__(self, session: zenoh.Session, device_id: str, *, domain_id: int = 0,
                 topic: str | None = None, frame_id: str = "map", node: str | None = None) -> None:
        self.topic = topic or f"/edge/{device_id}/pose"
        self.frame_id = frame_id
        self.key = topic_keyexpr(domain_id, self.topic, POSE_STAMPED_DDS_TYPE,
                                 POSE_STAMPED_TYPE_HASH)
        zid = str(session.zid())
        node_name = node or f"edge_slam_{device_id}".replace("-", "_")
        self.node_token_key = node_liveliness_keyexpr(domain_id, zid, 0, node_name)
        self.pub_token_key = publisher_liveliness_keyexpr(domain_id, zid, 0, 1, node_name,
                                                          self.topic)
        self._gid = hashlib.sha256(self.pub_token_key.encode()).digest()[:16]
        self._seq = 0
        self._pub = session.declare_publisher(
            self.key, encoding=zenoh.Encoding.APPLICATION_CDR,
            congestion_control=zenoh.CongestionControl.DROP)  # batched, as the pose publisher
        live = session.liveliness()
        self._tokens = [live.declare_token(self.node_token_key),
                        live.declare_token(self.pub_token_key)]
        log.info("ROS 2: publishing geometry_msgs/PoseStamped on %s", self.key)

    def publish(self, t_ns: int, T_world_cam: NDArray[np.float64], source_ns: int) -> None:
        q = rotation_to_quat_xyzw(T_world_cam[:3, :3])
        payload = encode_pose_stamped(t_ns, self.frame_id, T_world_cam[:3, 3], q)
        self._seq += 1
        self._pub.put(payload, attachment=rmw_attachment(self._seq, source_ns, self._gid))

    def close(self) -> None:
        for token in self._tokens:
            token.undeclare()
        self._tokens = []
        self._pub.undeclare()
