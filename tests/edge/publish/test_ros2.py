"""ROS 2 interop: PoseStamped CDR bytes, rmw_zenoh key expressions, tokens and attachment.

No ROS 2 install is available here; the CDR is checked against pycdr2 (an independent CDR
implementation from PyPI) and against bytes derived by hand from the CDR rules.
"""


import re
import time
from dataclasses import dataclass

import numpy as np
import zenoh
import zenoh.ext as zext
from pycdr2 import IdlStruct
from pycdr2.types import float64, int32, uint32

from edge.publish.config import build_zenoh_config, open_session
from edge.publish.ros2 import (
    POSE_STAMPED_DDS_TYPE,
    POSE_STAMPED_TYPE_HASH,
    decode_pose_stamped,
    encode_pose_stamped,
    node_liveliness_keyexpr,
    publisher_liveliness_keyexpr,
    rmw_attachment,
    topic_keyexpr,
)
from edge.publish.zenoh_pub import ZenohPublisher
from edge.transforms import make_T, rotation_to_quat_xyzw, so3_exp
from tests.edge.publish.helpers import free_port


@dataclass
class Time(IdlStruct, typename="builtin_interfaces/msg/Time"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs/msg/Header"):
    stamp: Time
    frame_id: str


@dataclass
class Point(IdlStruct, typename="geometry_msgs/msg/Point"):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs/msg/Quaternion"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Pose(IdlStruct, typename="geometry_msgs/msg/Pose"):
    position: Point
    orientation: Quaternion


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs/msg/PoseStamped"):
    header: Header
    pose: Pose


def test_cdr_matches_pycdr2_for_several_frame_ids() -> None:
    p = np.array([1.25, -2.5, 3.75])
    q = rotation_to_quat_xyzw(so3_exp(np.array([0.1, 0.2, -0.3])))
    t_ns = 1_700_000_123_987_654_321
    for frame in ("", "m", "map", "world", "odom_frame_long"):
        ref = PoseStamped(Header(Time(1_700_000_123, 987_654_321), frame),
                          Pose(Point(*p), Quaternion(*q))).serialize()
        assert encode_pose_stamped(t_ns, frame, p, q) == ref, frame
        back = decode_pose_stamped(ref)
        assert (back.sec, back.nanosec, back.frame_id) == (1_700_000_123, 987_654_321, frame)
        assert back.position == tuple(p) and back.orientation == tuple(q)


def test_cdr_hand_derived_bytes() -> None:
    # header 00 01 00 00 (CDR little endian); sec=1, nanosec=2; frame_id "map": length 4
    # (with NUL) then 'm' 'a' 'p' 0 -> body offset 16, already 8-aligned; 7 doubles.
    want = bytes.fromhex(
        "00010000" "01000000" "02000000" "04000000" "6d617000"
        "000000000000f03f" "0000000000000040" "0000000000000840"
        "0000000000000000" "0000000000000000" "0000000000000000" "000000000000f03f")
    got = encode_pose_stamped(1_000_000_002, "map", np.array([1.0, 2.0, 3.0]),
                              np.array([0.0, 0.0, 0.0, 1.0]))
    assert got == want and len(got) == 76
    # "world": length 6 -> ends at body offset 18, padded to 24 before the doubles.
    got = encode_pose_stamped(0, "world", np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))
    assert got[4 + 12:4 + 18] == b"world\x00" and got[4 + 18:4 + 24] == b"\x00" * 6
    assert len(got) == 4 + 24 + 56


def test_key_expression_and_type_hash_format() -> None:
    assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", POSE_STAMPED_TYPE_HASH)
    key = topic_keyexpr(0, "/edge/cam0/pose/", POSE_STAMPED_DDS_TYPE, POSE_STAMPED_TYPE_HASH)
    assert key == ("0/edge/cam0/pose/geometry_msgs::msg::dds_::PoseStamped_/"
                   "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8")
    zenoh.KeyExpr(key)  # a valid zenoh key expression


def test_liveliness_tokens_follow_rmw_zenoh_layout() -> None:
    node = node_liveliness_keyexpr(3, "abc123", 0, "edge_slam_cam0")
    assert node == "@ros2_lv/3/abc123/0/0/NN/%/%/edge_slam_cam0"
    pub = publisher_liveliness_keyexpr(3, "abc123", 0, 1, "edge_slam_cam0", "/edge/cam0/pose")
    parts = pub.split("/")
    assert parts[:9] == ["@ros2_lv", "3", "abc123", "0", "1", "MP", "%", "%", "edge_slam_cam0"]
    assert parts[9:12] == ["%edge%cam0%pose", POSE_STAMPED_DDS_TYPE, POSE_STAMPED_TYPE_HASH]
    assert parts[12] == "::,:,:,:,,"  # every QoS field at rmw_zenoh's default
    assert len(parts) == 13
    zenoh.KeyExpr(pub)


def test_attachment_equals_zenoh_ext_serialisation() -> None:
    gid = bytes(range(16))
    ref = zext.z_serialize((zext.Int64(42), zext.Int64(-5), gid)).to_bytes()
    assert rmw_attachment(42, -5, gid) == ref
    assert len(ref) == 8 + 8 + 1 + 16


def test_publisher_with_ros2_puts_cdr_on_the_rmw_key() -> None:
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    listener = open_session(build_zenoh_config(listen=[ep], role="listener"), "test")
    got: list[zenoh.Sample] = []
    tokens: list[str] = []
    sub = listener.declare_subscriber("0/edge/cam0/pose/**", got.append)
    live = listener.liveliness().declare_subscriber(
        "@ros2_lv/0/**", lambda s: tokens.append(str(s.key_expr))
        if s.kind == zenoh.SampleKind.PUT else None, history=True)
    pub = ZenohPublisher.open(build_zenoh_config(connect=[ep]), "cam0", ros2_domain=0)
    try:
        deadline = time.monotonic() + 5
        while len(tokens) < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
        T = make_T(so3_exp(np.array([0.0, 0.5, 0.0])), np.array([1.0, 0.0, 2.0]))
        pub.pose(3_000_000_007, "ok", 0, T)
        while not got and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        pub.close()
        sub.undeclare()
        live.undeclare()
        listener.close()
    assert len(got) == 1
    sample = got[0]
    assert str(sample.key_expr) == topic_keyexpr(0, "edge/cam0/pose", POSE_STAMPED_DDS_TYPE,
                                                  POSE_STAMPED_TYPE_HASH)
    msg = decode_pose_stamped(sample.payload.to_bytes())
    assert (msg.sec, msg.nanosec, msg.frame_id) == (3, 7, "map")
    np.testing.assert_allclose(msg.position, [1.0, 0.0, 2.0])
    np.testing.assert_allclose(msg.orientation, rotation_to_quat_xyzw(T[:3, :3]))
    assert sample.attachment is not None and len(sample.attachment.to_bytes()) == 33
    assert sum("/NN/" in t for t in tokens) == 1 and sum("/MP/" in t for t in tokens) == 1
