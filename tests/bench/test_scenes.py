"""``edge-bench synth``: determinism, the recordings it writes, its command line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bench.cli import main as bench_main
from bench.scenes import samples
from bench.scenes.catalog import PRESETS, SCENE_NAMES, SceneParams, build_scene
from bench.scenes.record import write_recording
from bench.scenes.sequence import SequenceRenderer
from bench.scenes.textures import MAKERS, make_texture
from edge.sources.recording import RecordingReader

SMALL = {"preset": "640x360", "frames": 40}


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path: Path) -> None:
    p = SceneParams("hard_car", **SMALL)  # type: ignore[arg-type]
    a = write_recording(p, tmp_path / "a", first_frames=3)
    b = write_recording(p, tmp_path / "b", first_frames=3)
    c = write_recording(SceneParams("hard_car", seed=7, **SMALL),  # type: ignore[arg-type]
                        tmp_path / "c", first_frames=3)
    assert _files(a) == _files(b)
    assert _files(a)["frames.bin"] != _files(c)["frames.bin"]


def test_a_frame_rendered_alone_equals_the_same_frame_in_sequence() -> None:
    p = SceneParams("easy_dragon", **SMALL)  # type: ignore[arg-type]
    in_order = list(SequenceRenderer(build_scene(p)).frames(range(3)))
    alone = SequenceRenderer(build_scene(p)).frame(2)
    np.testing.assert_array_equal(in_order[2].left, alone.left)
    np.testing.assert_array_equal(in_order[2].right, alone.right)
    assert in_order[2].gt_mask is not None and alone.gt_mask is not None
    np.testing.assert_array_equal(in_order[2].gt_mask, alone.gt_mask)


@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_textures_are_deterministic_and_rich_in_structure(kind: str) -> None:
    a = make_texture(kind, 0.3, 0.2, 700.0, np.random.default_rng(1))
    b = make_texture(kind, 0.3, 0.2, 700.0, np.random.default_rng(1))
    c = make_texture(kind, 0.3, 0.2, 700.0, np.random.default_rng(2))
    assert a.shape == (140, 210)
    np.testing.assert_array_equal(a.levels[0], b.levels[0])
    assert not np.array_equal(a.levels[0], c.levels[0])
    assert a.levels[0].std() > 10
    assert [lv.shape[0] for lv in a.levels[:3]] == [140, 70, 35]


def test_written_recording_reads_back_with_ground_truth(tmp_path: Path) -> None:
    out = tmp_path / "rec"
    rc = bench_main(["synth", "veryhard_dragon", "--out", str(out), "--preset", "640x360",
                     "--frames", "4", "--rate", "10", "--seed", "3", "--baseline", "0.1"])
    assert rc == 0
    reader = RecordingReader(out)
    try:
        assert len(reader) == 4 and reader.has_masks
        cal = reader.calibration
        assert cal.rectified and cal.left.size == (640, 360)
        assert cal.left.fx == PRESETS["640x360"].fx
        assert cal.baseline_m == pytest.approx(0.1)
        scene = reader.metadata["scene"]
        assert scene["name"] == "veryhard_dragon" and scene["seed"] == 3
        assert scene["frames"] == 4 and len(scene["moving"]) == 4
        frames = list(reader)
        assert [f.t_ns for f in frames] == [0, 100_000_000, 200_000_000, 300_000_000]
        assert frames[0].gt_T_world_cam is not None
        np.testing.assert_allclose(frames[0].gt_T_world_cam, np.eye(4), atol=1e-9)
        expected = SequenceRenderer(build_scene(SceneParams(
            "veryhard_dragon", preset="640x360", frames=4, rate_hz=10, seed=3, baseline_m=0.1)))
        for f in frames:
            exp = expected.frame(f.index)
            assert f.gt_mask is not None and exp.gt_mask is not None
            np.testing.assert_array_equal(f.gt_mask, exp.gt_mask)  # masks are lossless
            assert f.gt_mask.any()  # the object is in view
            # JPEG (default quality): close to the rendered image, not equal.
            assert np.abs(f.left.astype(int) - exp.left).mean() < 4
            assert f.gt_T_world_cam is not None and exp.gt_T_world_cam is not None
            np.testing.assert_allclose(f.gt_T_world_cam, exp.gt_T_world_cam, atol=1e-8)
    finally:
        reader.close()


def test_list_names_every_scene_and_preset(capsys: pytest.CaptureFixture[str]) -> None:
    assert bench_main(["synth", "--list"]) == 0
    out = capsys.readouterr().out
    for name in [*SCENE_NAMES, *PRESETS]:
        assert name in out


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["synth", "hard_unicorn", "--out", "X"], "unknown scene 'hard_unicorn'"),
        (["synth", "hard_car", "--out", "X", "--frames", "1"], "--frames must be at least 2"),
        (["synth", "hard_car", "--out", "X", "--rate", "0"], "--rate must be in"),
        (["synth", "hard_car"], "--out DIR is required"),
        (["synth"], "give a SCENE"),
    ],
)
def test_bad_options_end_in_one_error_line(argv: list[str], needle: str, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    argv = [str(tmp_path / a) if a == "X" else a for a in argv]
    assert bench_main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and err[0].startswith("edge-bench: error:")


def test_existing_recording_is_kept_without_overwrite(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    args = ["synth", "easy_car", "--out", str(tmp_path), "--frames", "2", "--preset", "640x360"]
    assert bench_main(args) == 0
    before = _files(tmp_path)
    capsys.readouterr()
    assert bench_main(args) == 2
    assert "already holds a recording" in capsys.readouterr().err
    assert _files(tmp_path) == before
    assert bench_main([*args, "--overwrite"]) == 0


def test_samples_regenerate_and_report_a_changed_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    params = [SceneParams("static_book", preset="640x360", frames=2),
              SceneParams("staticcam_car", preset="640x360", frames=2, seed=4)]
    made = samples.make_samples(tmp_path, params)
    assert [s.folder for s in made] == ["static_book", "staticcam_car"]
    manifest = tmp_path / "samples.yaml"
    assert samples.read_manifest(manifest)[1].params == params[1]
    assert bench_main(["synth", "--samples", "--manifest", str(manifest)]) == 0
    assert "bit for bit" in capsys.readouterr().out
    # A sample whose files no longer match: the check names the file and fails.
    entry = manifest.read_text().replace(made[0].files["frames.bin"], "0" * 64)
    manifest.write_text(entry)
    assert bench_main(["synth", "--samples", "--manifest", str(manifest)]) == 1
    err = capsys.readouterr().err
    assert "static_book/frames.bin: sha256" in err and "1 file(s) differ" in err


def test_malformed_manifest_is_one_error_line(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "samples.yaml"
    bad.write_text("format: edge.samples/1\nsamples:\n  - folder: x\n    params: {name: nope}\n"
                   "    files: {}\n")
    assert bench_main(["synth", "--samples", "--manifest", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(bad) in err and "unknown scene 'nope'" in err
