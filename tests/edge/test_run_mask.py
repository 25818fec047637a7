"""``edge-slam --mask``: the learned default, the model id in messages and summary, overlays,
and the mask computed alongside ORB extraction."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from edge.calib.rectify import Rectifier
from edge.features.frontend_pool import auto_frontend_processes
from edge.features.orb import OrbExtractor
from edge.mask import select
from edge.mask.gt import GroundTruthMask
from edge.mask.manifest import load_manifest
from edge.mask.model import OnnxMask
from edge.run_cmd import main
from edge.runtime import EdgeRuntime, RuntimeConfig
from edge.sources.replay import open_replay
from tests.edge.mask.tiny_model import write_tiny_model
from tests.edge.slam.recording_fixture import render


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return render(tmp_path_factory.mktemp("rec") / "hard_dragon", name="hard_dragon", frames=8)


@pytest.fixture
def no_repo_model(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A working directory and repository root without models/ (the model is not shipped)."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(select, "_REPO", tmp_path)
    return tmp_path


def test_the_default_is_the_shipped_model_and_its_absence_is_one_clear_error(
    recording: Path, no_repo_model: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["--replay", str(recording), "--no-publish"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "models/dynamic.json" in err[0] and "shipped mask model is not here" in err[0]
    assert "--mask" in err[0] and "none" in err[0]


def test_the_default_runs_the_shipped_model_and_reports_its_id(
    recording: Path, no_repo_model: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    manifest = write_tiny_model(no_repo_model / "models", "dynamic", 48, 80)
    model_id = load_manifest(manifest).model_id
    overlays = no_repo_model / "ov"
    assert main(["--replay", str(recording), "--no-publish", "--overlay", str(overlays),
                 "--overlay-every", "3"]) == 0
    out = capsys.readouterr().out
    assert f"mask       model {model_id} (" in out
    assert "timed probe" in out and "mask stages: resize" in out
    # the wall time the mask costs: extraction's wait for it (threads) or tracking's wait for
    # the front-end processes, which get the frame once its mask exists (the default here)
    assert ("front_wait" if auto_frontend_processes() else "mask_wait") in out
    pngs = sorted(p.name for p in overlays.iterdir())
    assert [p.split("_")[0] for p in pngs] == ["000000", "000003", "000006"]
    img = cv2.imread(str(overlays / pngs[1]))
    assert img.shape == (360, 640, 3)
    assert (img[..., 2].astype(int) - img[..., 1] > 60).any()  # red: the mask tint, crosses


def test_the_network_margin_is_for_the_stereo_slam_not_the_monocular_one(
    recording: Path, no_repo_model: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    write_tiny_model(no_repo_model / "models", "dynamic", 48, 80)

    def mask_line(*extra: str) -> str:
        assert main(["--replay", str(recording), "--no-publish", "--max-frames", "3",
                     *extra]) == 0
        lines = [ln for ln in capsys.readouterr().out.splitlines()
                 if ln.startswith("  mask       ")]
        assert len(lines) == 1
        return lines[0]

    assert "margin 10 px (20 at 1280 wide)" in mask_line()  # the recording is 640 wide
    assert "margin" not in mask_line("--mono")
    assert "margin 4 px (8 at 1280 wide)" in mask_line("--mono", "--mask-margin", "8")


def test_the_point_motion_check_is_on_by_default_and_can_be_turned_off(
    recording: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """No mask: the dragon's close points are new points that moved, held back and counted in the
    summary; ``--no-point-motion-check`` lets them in (ORB-SLAM2's rule)."""
    def held_line(*extra: str) -> list[str]:
        assert main(["--replay", str(recording), "--no-publish", "--mask", "none",
                     "--sync-mapping", "--frontend-processes", "0", *extra]) == 0
        return [ln for ln in capsys.readouterr().out.splitlines()
                if "new close points held back" in ln]

    assert len(held_line()) == 1
    assert held_line("--no-point-motion-check") == []


def test_a_mismatched_manifest_stops_before_the_first_frame(
    recording: Path, no_repo_model: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    manifest = write_tiny_model(no_repo_model / "models", "dynamic", 48, 80)
    net = no_repo_model / "models" / "dynamic.onnx"
    net.write_bytes(net.read_bytes()[:-1] + b"\0")
    traj = no_repo_model / "t.txt"
    assert main(["--replay", str(recording), "--no-publish", "--trajectory", str(traj)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "dynamic.onnx" in err[0] and "sha256" in err[0]
    assert not traj.exists()
    assert manifest.exists()


@pytest.mark.parametrize(("args", "words"), [
    (["--mask", "x.onnx"], "network file does not exist"),
    (["--mask", "nowhere"], "not model, none, gt, lk"),
    (["--mask", "none", "--overlay-every", "0"], "--overlay-every"),
    (["--mask", "gt", "--mask-every", "0"], "--mask-every"),
])
def test_bad_mask_arguments_are_one_line(
    recording: Path, no_repo_model: Path, capsys: pytest.CaptureFixture[str],
    args: list[str], words: str,
) -> None:
    assert main(["--replay", str(recording), "--no-publish", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]


def test_naming_the_int8_file_runs_int8(recording: Path, no_repo_model: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    write_tiny_model(no_repo_model / "m", "net", 48, 80)
    assert main(["--replay", str(recording), "--no-publish", "--mask",
                 str(no_repo_model / "m" / "net.int8.onnx"), "--max-frames", "2"]) == 0
    assert "(int8, forced" in capsys.readouterr().out
    assert main(["--replay", str(recording), "--no-publish", "--mask",
                 str(no_repo_model / "m" / "net.int8.onnx"), "--mask-precision", "fp32"]) == 2
    assert "is the int8 network" in capsys.readouterr().err


class _Capture:
    def __init__(self) -> None:
        self.masks: list[tuple[int, str, tuple[int, int]]] = []
        self.status_ids: list[str] = []

    def pose(self, t_ns: int, state: str, map_id: int, T: object) -> None:
        pass

    def mask(self, t_ns: int, mask: np.ndarray, model_id: str) -> None:
        self.masks.append((t_ns, model_id, mask.shape))

    def status(self, fps: float, dropped: int, state: str, model_id: str) -> None:
        self.status_ids.append(model_id)

    def close(self) -> None:
        pass


def test_model_id_travels_in_mask_and_status_messages(recording: Path, tmp_path: Path) -> None:
    net = OnnxMask(load_manifest(write_tiny_model(tmp_path, "dyn", 48, 80, int8=False)))
    pub = _Capture()
    with open_replay(recording) as src:
        rt = EdgeRuntime(Rectifier(src.calibration, src.rectification), net,
                         RuntimeConfig(model_id=net.model_id), publisher=pub)
        try:
            frames = list(src)
            results = list(rt.process_stream(frames))
        finally:
            rt.close()
    assert len(results) == len(frames)
    assert [m[0] for m in pub.masks] == [f.t_ns for f in frames]
    assert {m[1] for m in pub.masks} == {net.model_id} and set(pub.status_ids) == {net.model_id}
    assert pub.masks[0][2] == frames[0].left.shape
    s = rt.summary()["stage_ms"]
    assert s["mask"] > 0 and "mask_wait" in s and s["read"] >= 0
    assert net.times.frames == len(frames)


def test_a_mask_given_late_drops_the_same_keypoints(recording: Path) -> None:
    with open_replay(recording) as src:
        frame = next(iter(src))
    gt = GroundTruthMask(recording).mask_for(frame)
    assert gt.any()
    eager, _ = OrbExtractor().extract(frame.left, exclude=gt)
    calls: list[int] = []

    def late() -> np.ndarray:
        calls.append(1)
        return gt

    lazy, _ = OrbExtractor().extract(frame.left, exclude=late)
    assert calls == [1]
    np.testing.assert_array_equal(lazy.xy, eager.xy)
    np.testing.assert_array_equal(lazy.descriptors, eager.descriptors)
