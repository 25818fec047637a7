"""The wire contract: key expressions and the versioned messages a runtime publishes.

Keys (``<device>`` is the device id, ``[A-Za-z0-9_-]+``):

* ``edge/<device>/pose``   -- JSON (``application/json``), schema ``edge.pose/1``.
* ``edge/<device>/mask``   -- PNG (``image/png``, 1 bit, 255 = dynamic pixel); the JSON attachment
  (schema ``edge.mask/1``) carries ``t_ns``, ``width``, ``height``, ``model_id``, ``seq``.
* ``edge/<device>/status`` -- JSON, schema ``edge.status/1``, about once a second.
* liveliness token ``edge/<device>`` while the runtime is up.

Versioning: a schema string is ``<name>/<major>``. Fields may be *added* within a major version
(decoders ignore fields they do not know); removing or changing the meaning of a field bumps the
major version, and a decoder refuses a major version it does not know with a clear error.

Every decoder raises :class:`MessageError` (one line, naming the key and the problem) for bad input.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from edge.errors import EdgeError
from edge.transforms import make_T, quat_xyzw_to_rotation, rotation_to_quat_xyzw

POSE_SCHEMA = "edge.pose/1"
MASK_SCHEMA = "edge.mask/1"
STATUS_SCHEMA = "edge.status/1"
TRACKING_STATES = ("initializing", "ok", "lost")
KEY_PREFIX = "edge"

_DEVICE_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


class MessageError(EdgeError):
    """A received message is not valid JSON, has the wrong schema or a malformed field."""

    def __init__(self, where: str, problem: str) -> None:
        self.where = where
        self.problem = problem
        super().__init__(f"{where}: {problem}")


def check_device_id(device: str, option: str = "--device-id") -> str:
    """Return ``device`` if it is usable as one key-expression chunk, else raise MessageError."""
    if not _DEVICE_ID.match(device):
        raise MessageError(
            option, f"device id {device!r} must be 1-64 characters of A-Z a-z 0-9 _ -"
        )
    return device


def pose_key(device: str) -> str:
    return f"{KEY_PREFIX}/{device}/pose"


def mask_key(device: str) -> str:
    return f"{KEY_PREFIX}/{device}/mask"


def status_key(device: str) -> str:
    return f"{KEY_PREFIX}/{device}/status"


def liveliness_key(device: str) -> str:
    return f"{KEY_PREFIX}/{device}"


def device_from_key(key: str) -> str:
    """``edge/cam0/pose`` -> ``cam0`` (raises MessageError for a key outside ``edge/*/...``)."""
    parts = key.split("/")
    if len(parts) < 2 or parts[0] != KEY_PREFIX:
        raise MessageError(key, "not an edge/<device>/... key")
    return parts[1]


@dataclass(frozen=True)
class PoseMessage:
    """``edge.pose/1``. ``p``/``q`` are None when the frame was not tracked (a state change).

    ``p`` is the camera centre in the world frame (metres), ``q`` the rotation world<-camera as
    ``(x, y, z, w)``, unit norm. ``wall_ns`` is the publisher's wall clock when the runtime handed
    the pose over (for latency measurements); ``t_ns`` is the frame's own timestamp.
    """

    device: str
    seq: int
    t_ns: int
    state: str
    map_id: int
    p: tuple[float, float, float] | None
    q: tuple[float, float, float, float] | None
    wall_ns: int = 0

    @property
    def T_world_cam(self) -> NDArray[np.float64] | None:
        """4x4 float64 pose, or None for a state-only message."""
        if self.p is None or self.q is None:
            return None
        return make_T(quat_xyzw_to_rotation(np.array(self.q)), np.array(self.p))


@dataclass(frozen=True)
class StatusMessage:
    """``edge.status/1``: the runtime's health, about once a second."""

    device: str
    seq: int
    fps: float
    dropped_frames: int
    state: str
    model_id: str
    uptime_s: float
    publish_dropped: int = 0
    wall_ns: int = 0
    publish_queue: int = 0  # poses waiting in the publisher's queue (added within version 1)


@dataclass(frozen=True)
class MaskMessage:
    """``edge.mask/1``: the binary mask (True = dynamic pixel) used on frame ``t_ns``."""

    device: str
    seq: int
    t_ns: int
    model_id: str
    mask: NDArray[np.bool_]
    wall_ns: int = 0


def pose_from_T(
    device: str, seq: int, t_ns: int, *, state: str, map_id: int,
    T_world_cam: NDArray[np.float64] | None, wall_ns: int = 0,
) -> PoseMessage:
    """Build a PoseMessage from a 4x4 ``T_world_cam`` (or None for a state-only message)."""
    if T_world_cam is None:
        return PoseMessage(device, seq, t_ns, state, map_id, None, None, wall_ns)
    t = T_world_cam[:3, 3]
    q = rotation_to_quat_xyzw(T_world_cam[:3, :3])
    return PoseMessage(
        device, seq, t_ns, state, map_id,
        (float(t[0]), float(t[1]), float(t[2])),
        (float(q[0]), float(q[1]), float(q[2]), float(q[3])),
        wall_ns,
    )


def encode_pose(msg: PoseMessage) -> bytes:
    """PoseMessage -> UTF-8 JSON bytes (validated first, so a bad message never leaves)."""
    obj = {
        "schema": POSE_SCHEMA, "device": msg.device, "seq": msg.seq, "t_ns": msg.t_ns,
        "state": msg.state, "map_id": msg.map_id,
        "p": None if msg.p is None else list(msg.p),
        "q": None if msg.q is None else list(msg.q),
        "wall_ns": msg.wall_ns,
    }
    _check_pose(obj, "pose")
    return json.dumps(obj, separators=(",", ":")).encode()


def decode_pose(payload: bytes, where: str = "pose") -> PoseMessage:
    """JSON bytes -> PoseMessage; MessageError naming ``where`` for anything malformed."""
    obj = _load(payload, where, POSE_SCHEMA)
    _check_pose(obj, where)
    p, q = obj["p"], obj["q"]
    return PoseMessage(
        obj["device"], obj["seq"], obj["t_ns"], obj["state"], obj["map_id"],
        None if p is None else (float(p[0]), float(p[1]), float(p[2])),
        None if q is None else (float(q[0]), float(q[1]), float(q[2]), float(q[3])),
        _optional_int(obj, where, "wall_ns"),
    )


def encode_status(msg: StatusMessage) -> bytes:
    obj = {
        "schema": STATUS_SCHEMA, "device": msg.device, "seq": msg.seq, "fps": msg.fps,
        "dropped_frames": msg.dropped_frames, "state": msg.state, "model_id": msg.model_id,
        "uptime_s": msg.uptime_s, "publish_dropped": msg.publish_dropped,
        "wall_ns": msg.wall_ns, "publish_queue": msg.publish_queue,
    }
    _check_status(obj, "status")
    return json.dumps(obj, separators=(",", ":")).encode()


def decode_status(payload: bytes, where: str = "status") -> StatusMessage:
    obj = _load(payload, where, STATUS_SCHEMA)
    _check_status(obj, where)
    return StatusMessage(
        obj["device"], obj["seq"], float(obj["fps"]), obj["dropped_frames"], obj["state"],
        obj["model_id"], float(obj["uptime_s"]), _optional_int(obj, where, "publish_dropped"),
        _optional_int(obj, where, "wall_ns"), _optional_int(obj, where, "publish_queue"),
    )


def encode_mask(msg: MaskMessage) -> tuple[bytes, bytes]:
    """MaskMessage -> ``(png_bytes, attachment_json_bytes)``; the PNG is 1-bit (bilevel)."""
    mask = msg.mask
    if mask.ndim != 2 or mask.dtype != np.bool_ or mask.size == 0:
        raise MessageError("mask", f"mask must be a non-empty 2-D bool array, got {mask.dtype}"
                           f" {mask.shape}")
    img = np.where(mask, np.uint8(255), np.uint8(0))
    ok, png = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_BILEVEL, 1])
    if not ok:
        raise MessageError("mask", "PNG encoding failed")
    head = {
        "schema": MASK_SCHEMA, "device": msg.device, "seq": msg.seq, "t_ns": msg.t_ns,
        "width": int(mask.shape[1]), "height": int(mask.shape[0]), "model_id": msg.model_id,
        "wall_ns": msg.wall_ns,
    }
    _check_mask_head(head, "mask")
    return png.tobytes(), json.dumps(head, separators=(",", ":")).encode()


def decode_mask(payload: bytes, attachment: bytes | None, where: str = "mask") -> MaskMessage:
    """PNG payload + JSON attachment -> MaskMessage (shape checked against the attachment)."""
    if attachment is None:
        raise MessageError(where, "mask sample has no attachment (expected edge.mask/1 JSON)")
    head = _load(attachment, where, MASK_SCHEMA)
    _check_mask_head(head, where)
    img = None
    if payload:
        try:
            img = cv2.imdecode(np.frombuffer(payload, np.uint8), cv2.IMREAD_GRAYSCALE)
        except cv2.error:
            img = None
    if img is None:
        raise MessageError(where, "payload is not a PNG image")
    if img.shape != (head["height"], head["width"]):
        raise MessageError(where, f"PNG is {img.shape[1]}x{img.shape[0]} but the attachment says"
                           f" {head['width']}x{head['height']}")
    return MaskMessage(head["device"], head["seq"], head["t_ns"], head["model_id"], img > 127,
                       _optional_int(head, where, "wall_ns"))


# --- validation -------------------------------------------------------------------------------


def _load(payload: bytes, where: str, schema: str) -> dict[str, Any]:
    try:
        obj = json.loads(payload)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MessageError(where, f"not valid JSON ({exc})") from None
    if not isinstance(obj, dict):
        raise MessageError(where, f"expected a JSON object, got {type(obj).__name__}")
    got = obj.get("schema")
    if got != schema:
        name = schema.split("/", maxsplit=1)[0]
        if isinstance(got, str) and got.split("/", maxsplit=1)[0] == name:
            raise MessageError(where, f"schema {got!r} is not supported (this build reads "
                               f"{schema})")
        raise MessageError(where, f"schema is {got!r}, expected {schema!r}")
    return obj


def _require(obj: dict[str, Any], where: str, name: str, kind: type | tuple[type, ...]) -> Any:
    if name not in obj:
        raise MessageError(where, f"missing field {name!r}")
    value = obj[name]
    if (isinstance(value, bool) and kind is not bool) or not isinstance(value, kind):
        raise MessageError(where, f"field {name!r} must be {_kind_name(kind)}, got {value!r}")
    return value


def _optional_int(obj: dict[str, Any], where: str, name: str) -> int:
    """An optional integer field (0 when absent); present, it must be an integer."""
    if name not in obj:
        return 0
    return int(_require(obj, where, name, int))


def _kind_name(kind: type | tuple[type, ...]) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if float in kinds:
        return "a number"
    return " or ".join({int: "an integer", float: "a number", str: "a string"}.get(k, k.__name__)
                       for k in kinds)


def _check_common(obj: dict[str, Any], where: str) -> None:
    check_device_id(_require(obj, where, "device", str), option=f"{where}: field 'device'")
    if _require(obj, where, "seq", int) < 0:
        raise MessageError(where, "field 'seq' must be >= 0")


def _check_state(obj: dict[str, Any], where: str) -> str:
    state: str = _require(obj, where, "state", str)
    if state not in TRACKING_STATES:
        raise MessageError(where, f"field 'state' is {state!r}, expected one of {TRACKING_STATES}")
    return state


def _check_vector(obj: dict[str, Any], where: str, name: str, n: int) -> list[float] | None:
    value = obj.get(name)
    if value is None:
        return None
    if (not isinstance(value, list) or len(value) != n
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                       and math.isfinite(v) for v in value)):
        raise MessageError(where, f"field {name!r} must be a list of {n} finite numbers or null")
    return value


def _check_pose(obj: dict[str, Any], where: str) -> None:
    _check_common(obj, where)
    _require(obj, where, "t_ns", int)
    _require(obj, where, "map_id", int)
    state = _check_state(obj, where)
    p = _check_vector(obj, where, "p", 3)
    q = _check_vector(obj, where, "q", 4)
    if (p is None) != (q is None):
        raise MessageError(where, "fields 'p' and 'q' must both be present or both be null")
    if q is not None and abs(math.sqrt(sum(v * v for v in q)) - 1.0) > 1e-3:
        raise MessageError(where, "field 'q' must be a unit quaternion")
    if state == "ok" and p is None:
        raise MessageError(where, "state 'ok' requires a pose ('p' and 'q')")


def _check_status(obj: dict[str, Any], where: str) -> None:
    _check_common(obj, where)
    _check_state(obj, where)
    _require(obj, where, "fps", (int, float))
    _require(obj, where, "dropped_frames", int)
    _require(obj, where, "model_id", str)
    _require(obj, where, "uptime_s", (int, float))


def _check_mask_head(obj: dict[str, Any], where: str) -> None:
    _check_common(obj, where)
    _require(obj, where, "t_ns", int)
    _require(obj, where, "model_id", str)
    for name in ("width", "height"):
        if _require(obj, where, name, int) <= 0:
            raise MessageError(where, f"field {name!r} must be positive")
