"""Fuzz: every malformed input ends in one clear error line, never a traceback or a hang.

Each test starts from a *valid* file of the format (so the mutations reach deep into the parser,
not only its first check), applies random damage (flipped, inserted, deleted bytes, truncation,
junk lines, odd numbers) and hands it to the reader the user's command would use. The reader
must either accept the input or raise an :class:`edge.errors.EdgeError` whose message is one
line; any other exception is a bug. The per-example deadline (10 s, tests/fuzz/conftest.py)
catches hangs. ``HYPOTHESIS_PROFILE=long`` runs 2,000 examples per test instead of 40.

The model manifest (``edge.mask-model/1``, docs/mask_model.md) is fuzzed as damaged bytes and
as a valid manifest with one field (top level or nested) replaced or removed.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Callable, Iterator
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from bench.suite_config import load_config
from edge.calib.io import load_calibration, save_calibration
from edge.errors import EdgeError
from edge.mask.manifest import load_manifest
from edge.publish.config import build_zenoh_config
from edge.publish.messages import (
    MaskMessage,
    StatusMessage,
    decode_mask,
    decode_pose,
    decode_status,
    encode_mask,
    encode_pose,
    encode_status,
    pose_from_T,
)
from edge.record.euroc_writer import write_euroc
from edge.record.outlier_log import ENTRY_DTYPE, OutlierLogReader, OutlierLogWriter
from edge.record.writer import RecordingWriter
from edge.sources.euroc import EurocReader
from edge.sources.recording import RecordingReader
from edge.trajectory import Trajectory, read_tum, write_tum
from tests.edge.mask.tiny_model import write_tiny_model
from tests.edge.stereo_fixtures import frames, rectified_calibration

CAL = rectified_calibration(64, 48)
_ODD = [b"-1", b"0", b"nan", b"inf", b"-inf", b"1e309", b"99999999999999999999999", b"",
        b"\xff\xfe", b"'", b"[", b"{", b":", b",", b"#", b"\n", b"\r\n", b"\x00"]


@st.composite
def damaged(draw: st.DrawFn, original: bytes) -> bytes:
    """``original`` with 1-4 random kinds of damage."""
    data = bytearray(original)
    for op in draw(st.lists(st.sampled_from(
            ["flip", "truncate", "insert", "delete", "junk_line", "odd"]), min_size=1,
            max_size=4)):
        i = draw(st.integers(0, max(0, len(data) - 1)))
        if op == "flip" and data:
            data[i] = draw(st.integers(0, 255))
        elif op == "truncate":
            del data[i:]
        elif op == "insert":
            data[i:i] = draw(st.binary(min_size=1, max_size=16))
        elif op == "delete":
            del data[i:i + draw(st.integers(1, 64))]
        elif op == "junk_line":
            data[i:i] = draw(st.text(max_size=40)).encode("utf-8", "surrogatepass") + b"\n"
        else:
            data[i:i + draw(st.integers(0, 4))] = draw(st.sampled_from(_ODD))
    return bytes(data)


def clean_outcome(action: Callable[[], Any]) -> str | None:
    """Run ``action``; None if it accepted the input, else its one-line EdgeError message.

    Any other exception propagates and fails the test (it would be a traceback for the user).
    """
    try:
        action()
    except EdgeError as exc:
        msg = str(exc)
        assert msg.strip(), f"{type(exc).__name__} with an empty message"
        assert "\n" not in msg, f"message spans lines: {msg!r}"
        assert "Traceback" not in msg
        return msg
    return None


@cache
def _templates() -> Path:
    """Valid files of every format, made once per test session."""
    root = Path(tempfile.mkdtemp(prefix="edge-fuzz-"))
    src = frames(CAL, 3)
    with RecordingWriter(root / "native", CAL, encoding="png", rate_hz=20.0) as w:
        for f in src:
            w.write(f)
    write_euroc(root / "euroc", src, CAL, rate_hz=20.0)
    save_calibration(root / "calibration.yaml", CAL)
    with OutlierLogWriter(root / "outliers.log", {"camera": {"width": 64}, "mono": False}) as lw:
        for i in range(3):
            n = 4 + i
            lw.write(t_ns=1000 + i, frame_index=i, map_id=0, state="ok", n_keypoints=10,
                     T_world_cam=np.eye(4), xy=np.full((n, 2), 3.5, np.float32),
                     point_id=np.arange(n, dtype=np.int64), octave=np.zeros(n, np.int8),
                     inlier=np.arange(n) % 2 == 0, stereo=np.ones(n, bool))
    write_tum(root / "traj.txt", Trajectory(np.array([1, 2, 3], np.int64),
                                            np.zeros((3, 3)), np.tile([0, 0, 0, 1.0], (3, 1))))
    (root / "suite.yaml").write_text(
        "runs: 2\ntimeout_s: 60\nout: results\nmethods:\n  edge-slam:\n    command: "
        "'{python} -m edge.cli --replay {sequence} --trajectory {output}'\n    align: se3\n"
        "sequences: [recordings/easy_car]\nmax_diff_s: 0.01\n")
    write_tiny_model(root / "model", name="tiny", int8=False)
    (root / "zenoh.json5").write_text(
        '{\n  mode: "peer",\n  // a comment\n  connect: { endpoints: ["tcp/127.0.0.1:7447"] },'
        '\n  scouting: { multicast: { enabled: false } },\n}\n')
    return root


def _template_bytes(name: str) -> bytes:
    return (_templates() / name).read_bytes()


def _files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())


@st.composite
def damaged_folder(draw: st.DrawFn, name: str) -> tuple[str, bytes]:
    """(relative path of one file of the template folder ``name``, its damaged bytes)."""
    folder = _templates() / name
    rel = draw(st.sampled_from(_files(folder)))
    return rel, draw(damaged((folder / rel).read_bytes()))


def _with_copy(name: str, rel: str, data: bytes) -> Iterator[Path]:
    tmp = Path(tempfile.mkdtemp(prefix="edge-fuzz-case-"))
    try:
        shutil.copytree(_templates() / name, tmp / name)
        (tmp / name / rel).write_bytes(data)
        yield tmp / name
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _read_all(reader: Any) -> None:
    with reader as r:
        n = len(r)
        for f in r:
            assert f.left.shape == (CAL.left.size[1], CAL.left.size[0])
        assert n >= 0


# --- readers --------------------------------------------------------------------------------

@given(damaged_folder("native"))
def test_native_recording_reader(case: tuple[str, bytes]) -> None:
    for path in _with_copy("native", *case):
        clean_outcome(lambda p=path: _read_all(RecordingReader(p)))


@given(damaged_folder("euroc"))
def test_euroc_reader(case: tuple[str, bytes]) -> None:
    for path in _with_copy("euroc", *case):
        clean_outcome(lambda p=path: _read_all(EurocReader(p)))


def _one_file(name: str, data: bytes, read: Callable[[Path], Any]) -> str | None:
    tmp = Path(tempfile.mkdtemp(prefix="edge-fuzz-file-"))
    try:
        path = tmp / name
        path.write_bytes(data)
        return clean_outcome(lambda: read(path))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@given(st.one_of(damaged(_template_bytes("outliers.log")),
                 st.binary(max_size=200)))
def test_outlier_log_reader(data: bytes) -> None:
    def read(p: Path) -> None:
        for frame in OutlierLogReader(p):
            assert frame.entries.dtype == ENTRY_DTYPE
    _one_file("outliers.log", data, read)


@given(st.one_of(damaged(_template_bytes("traj.txt")),
                 st.binary(max_size=200)))
def test_tum_trajectory_reader(data: bytes) -> None:
    _one_file("traj.txt", data, read_tum)


# --- parsers of settings ----------------------------------------------------------------------

@given(st.one_of(damaged(_template_bytes("calibration.yaml")),
                 st.text(max_size=200).map(str.encode)))
def test_calibration_parser(data: bytes) -> None:
    _one_file("calibration.yaml", data, load_calibration)


@given(st.one_of(damaged(_template_bytes("suite.yaml")),
                 st.text(max_size=200).map(str.encode)))
def test_suite_config_parser(data: bytes) -> None:
    _one_file("suite.yaml", data, load_config)


@given(st.one_of(damaged(_template_bytes("zenoh.json5")),
                 st.text(max_size=200).map(str.encode)))
def test_zenoh_config_file_parser(data: bytes) -> None:
    _one_file("zenoh.json5", data, lambda p: build_zenoh_config(config_file=p))


@given(st.lists(st.one_of(st.text(max_size=40),
                          st.from_regex(r"(tcp|udp|tls|quic)/[a-z0-9.:\[\]]{0,20}(:\d{0,7})?",
                                        fullmatch=True)), max_size=3),
       st.sampled_from(["device", "listener"]))
def test_zenoh_endpoint_options(endpoints: list[str], role: str) -> None:
    clean_outcome(lambda: build_zenoh_config(connect=endpoints, listen=endpoints[:1], role=role))


# --- Zenoh message decoders -------------------------------------------------------------------

_POSE = encode_pose(pose_from_T("cam0", 7, 1_700_000_000_000_000_000, state="ok", map_id=1,
                                T_world_cam=np.eye(4), wall_ns=5))
_STATUS = encode_status(StatusMessage("cam0", 3, 29.9, 0, "ok", "m1", 12.5, 0, 5))
_MASK_PNG, _MASK_HEAD = encode_mask(MaskMessage("cam0", 1, 10, "m1",
                                                np.eye(6, 8, dtype=bool), 5))

_json = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=10),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                 max_size=4),
    max_leaves=12)


@st.composite
def field_swapped(draw: st.DrawFn, payload: bytes) -> bytes:
    """A valid message with one field replaced by an arbitrary JSON value (or removed)."""
    obj = json.loads(payload)
    key = draw(st.sampled_from(sorted(obj)))
    if draw(st.booleans()):
        del obj[key]
    else:
        obj[key] = draw(_json)
    return json.dumps(obj).encode()


@given(st.one_of(damaged(_POSE), field_swapped(_POSE), st.binary(max_size=100)))
def test_pose_decoder(data: bytes) -> None:
    clean_outcome(lambda: decode_pose(data, "edge/cam0/pose"))


@given(st.one_of(damaged(_STATUS), field_swapped(_STATUS), st.binary(max_size=100)))
def test_status_decoder(data: bytes) -> None:
    clean_outcome(lambda: decode_status(data, "edge/cam0/status"))


@given(st.one_of(damaged(_MASK_PNG), st.just(_MASK_PNG), st.binary(max_size=100)),
       st.one_of(damaged(_MASK_HEAD), field_swapped(_MASK_HEAD), st.just(_MASK_HEAD),
                 st.none()))
def test_mask_decoder(png: bytes, head: bytes | None) -> None:
    clean_outcome(lambda: decode_mask(png, head, "edge/cam0/mask"))


# --- the model manifest -----------------------------------------------------------------------

@st.composite
def nested_swapped(draw: st.DrawFn, payload: bytes) -> bytes:
    """A valid JSON document with one field one level down replaced by any JSON value."""
    obj = json.loads(payload)
    parents = [k for k in sorted(obj) if isinstance(obj[k], dict) and obj[k]]
    parent = draw(st.sampled_from(parents))
    key = draw(st.sampled_from(sorted(obj[parent])))
    obj[parent][key] = draw(_json)
    return json.dumps(obj).encode()


@given(st.one_of(damaged(_template_bytes("model/tiny.json")),
                 field_swapped(_template_bytes("model/tiny.json")),
                 nested_swapped(_template_bytes("model/tiny.json"))))
def test_model_manifest_loader(data: bytes) -> None:
    for folder in _with_copy("model", "tiny.json", data):
        clean_outcome(lambda f=folder: load_manifest(f / "tiny.json"))


# --- the fuzzers themselves find what they should ---------------------------------------------

def test_templates_are_valid_so_the_damage_is_what_is_tested() -> None:
    root = _templates()
    assert clean_outcome(lambda: _read_all(RecordingReader(root / "native"))) is None
    assert clean_outcome(lambda: _read_all(EurocReader(root / "euroc"))) is None
    assert clean_outcome(lambda: load_calibration(root / "calibration.yaml")) is None
    assert len(list(OutlierLogReader(root / "outliers.log"))) == 3
    assert len(read_tum(root / "traj.txt")) == 3
    assert clean_outcome(lambda: load_config(root / "suite.yaml")) is None
    assert clean_outcome(lambda: build_zenoh_config(config_file=root / "zenoh.json5")) is None
    assert clean_outcome(lambda: load_manifest(root / "model" / "tiny.json")) is None
    assert decode_pose(_POSE).seq == 7
    assert decode_status(_STATUS).seq == 3
    assert decode_mask(_MASK_PNG, _MASK_HEAD).mask.shape == (6, 8)


def test_clean_outcome_lets_a_traceback_through() -> None:
    def buggy() -> None:
        raise KeyError("x")

    try:
        clean_outcome(buggy)
    except KeyError:
        pass
    else:  # pragma: no cover - would mean the fuzz tests could never fail
        raise AssertionError("a non-EdgeError was swallowed")
