"""edge.pose/1, edge.mask/1, edge.status/1: round trips and one-line errors for bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from edge.publish.messages import (
    MaskMessage,
    MessageError,
    StatusMessage,
    check_device_id,
    decode_mask,
    decode_pose,
    decode_status,
    device_from_key,
    encode_mask,
    encode_pose,
    encode_status,
    pose_from_T,
    pose_key,
)
from edge.transforms import make_T, so3_exp


def a_pose() -> np.ndarray:
    return make_T(so3_exp(np.array([0.3, -1.2, 0.7])), np.array([1.5, -0.25, 3.0]))


def good_pose_obj() -> dict:
    return json.loads(encode_pose(pose_from_T("cam0", 3, 123, state="ok", map_id=1,
                                              T_world_cam=a_pose())))


def test_pose_round_trip_keeps_the_pose() -> None:
    T = a_pose()
    msg = pose_from_T("cam0", 7, 1_700_000_000_123_456_789, state="ok", map_id=2,
                      T_world_cam=T, wall_ns=5)
    payload = encode_pose(msg)
    back = decode_pose(payload, pose_key("cam0"))
    assert back == msg
    assert back.t_ns == 1_700_000_000_123_456_789  # exact ns, no float on the way
    assert back.T_world_cam is not None
    np.testing.assert_allclose(back.T_world_cam, T, atol=1e-12)
    obj = json.loads(payload)
    assert obj["schema"] == "edge.pose/1"
    assert obj["p"] == [1.5, -0.25, 3.0]


def test_state_only_pose_has_null_p_q() -> None:
    msg = pose_from_T("cam0", 0, 10, state="lost", map_id=0, T_world_cam=None)
    obj = json.loads(encode_pose(msg))
    assert obj["p"] is None and obj["q"] is None and obj["state"] == "lost"
    assert decode_pose(encode_pose(msg)).T_world_cam is None


def test_unknown_fields_are_ignored_within_a_major_version() -> None:
    obj = {**good_pose_obj(), "covariance": [1, 2, 3]}
    assert decode_pose(json.dumps(obj).encode()).seq == 3


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        ({"schema": "edge.pose/2"}, "schema 'edge.pose/2' is not supported (this build reads "
                                    "edge.pose/1)"),
        ({"schema": "edge.status/1"}, "schema is 'edge.status/1', expected 'edge.pose/1'"),
        ({"seq": "3"}, "field 'seq' must be an integer, got '3'"),
        ({"seq": True}, "field 'seq' must be an integer, got True"),
        ({"seq": -1}, "field 'seq' must be >= 0"),
        ({"state": "great"}, "field 'state' is 'great', expected one of"),
        ({"p": [1, 2]}, "field 'p' must be a list of 3 finite numbers or null"),
        ({"q": [0, 0, 0, 2]}, "field 'q' must be a unit quaternion"),
        ({"q": None}, "fields 'p' and 'q' must both be present or both be null"),
        ({"p": None, "q": None}, "state 'ok' requires a pose"),
        ({"device": "a/b"}, "device id 'a/b' must be"),
    ],
)
def test_bad_pose_fields_give_one_clear_line(change: dict, problem: str) -> None:
    obj = {**good_pose_obj(), **change}
    with pytest.raises(MessageError) as info:
        decode_pose(json.dumps(obj).encode(), "edge/cam0/pose")
    text = str(info.value)
    assert text.startswith("edge/cam0/pose: ")
    assert problem in text
    assert "\n" not in text


def test_missing_field_and_bad_json() -> None:
    obj = good_pose_obj()
    del obj["t_ns"]
    with pytest.raises(MessageError, match="edge/x/pose: missing field 't_ns'"):
        decode_pose(json.dumps(obj).encode(), "edge/x/pose")
    with pytest.raises(MessageError, match=r"^k: not valid JSON \("):
        decode_pose(b'{"schema": ', "k")
    with pytest.raises(MessageError, match="expected a JSON object, got list"):
        decode_pose(b"[1, 2]", "k")
    with pytest.raises(MessageError, match="not valid JSON"):
        decode_pose(b"\xff\xfe", "k")


def test_mask_round_trip_is_exact() -> None:
    rng = np.random.default_rng(3)
    mask = rng.random((48, 64)) > 0.7
    png, head = encode_mask(MaskMessage("cam0", 5, 99, "model-a", mask))
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    back = decode_mask(png, head, "edge/cam0/mask")
    assert back.mask.shape == (48, 64) and back.mask.dtype == np.bool_
    assert np.array_equal(back.mask, mask)
    assert (back.t_ns, back.model_id, back.seq) == (99, "model-a", 5)
    assert json.loads(head)["width"] == 64


def test_bad_masks() -> None:
    mask = np.zeros((4, 6), bool)
    png, head = encode_mask(MaskMessage("cam0", 0, 1, "m", mask))
    with pytest.raises(MessageError, match="no attachment"):
        decode_mask(png, None)
    wrong = json.dumps({**json.loads(head), "width": 7}).encode()
    with pytest.raises(MessageError, match="PNG is 6x4 but the attachment says 7x4"):
        decode_mask(png, wrong)
    with pytest.raises(MessageError, match="payload is not a PNG image"):
        decode_mask(b"nope", head)
    with pytest.raises(MessageError, match="2-D bool array"):
        encode_mask(MaskMessage("cam0", 0, 1, "m", np.zeros((4, 6), np.uint8)))


def test_status_round_trip_and_validation() -> None:
    msg = StatusMessage("cam0", 2, 29.5, 3, "ok", "net-int8", 12.5, 4, 77)
    assert decode_status(encode_status(msg)) == msg
    obj = {**json.loads(encode_status(msg)), "fps": "fast"}
    with pytest.raises(MessageError, match="field 'fps' must be a number"):
        decode_status(json.dumps(obj).encode(), "edge/cam0/status")


def test_device_ids_and_keys() -> None:
    assert check_device_id("robot-7_left") == "robot-7_left"
    for bad in ("", "a/b", "a*", "x" * 65, "$cam"):
        with pytest.raises(MessageError, match="--device-id"):
            check_device_id(bad)
    assert device_from_key("edge/cam3/pose") == "cam3"
    with pytest.raises(MessageError):
        device_from_key("other/cam3")
