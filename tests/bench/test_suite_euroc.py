"""``edge-bench run --sequences`` takes the EuRoC folders that ``edge-slam --replay`` takes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from bench.cli import main
from bench.suite_config import load_sequence
from edge.record.euroc_writer import write_euroc
from edge.sources.recording import RecordingReader
from tests.edge.slam.recording_fixture import render


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("seq")
    native = render(root / "easy_car", name="easy_car", frames=6)
    with RecordingReader(native) as src:
        write_euroc(root / "euroc_car", list(src), src.calibration, rate_hz=src.rate_hz)
    return native, root / "euroc_car"


def test_a_euroc_sequence_loads_like_its_native_twin(pair: tuple[Path, Path]) -> None:
    native, euroc = pair
    info_n, gt_n = load_sequence(native, 0.01)
    info_e, gt_e = load_sequence(euroc, 0.01)
    assert info_e.n_frames == info_n.n_frames == 6
    assert np.array_equal(info_e.t_frames_ns, info_n.t_frames_ns)
    assert info_e.gt_fraction == 1.0
    assert np.array_equal(gt_e.t_ns, gt_n.t_ns)
    np.testing.assert_allclose(gt_e.positions, gt_n.positions, atol=1e-9)


def test_edge_bench_run_accepts_a_euroc_folder(pair: tuple[Path, Path], tmp_path: Path) -> None:
    _, euroc = pair
    cfg = tmp_path / "suite.yaml"
    cfg.write_text(yaml.safe_dump({
        "runs": 1, "timeout_s": 120, "out": str(tmp_path / "out"),
        "methods": {"edge-slam": {"command": "{python} -m edge.cli --replay {sequence} "
                                             "--trajectory {output} --no-publish --mask none",
                                  "align": "se3"}},
        "sequences": ["placeholder"],
    }))
    assert main(["run", str(cfg), "--sequences", str(euroc)]) == 0
    data = json.loads(next((tmp_path / "out").rglob("*.json")).read_text())
    runs = [r for r in data["runs"] if r["method"] == "edge-slam"]
    assert len(runs) == 1 and runs[0]["returncode"] == 0 and runs[0]["reason"] is None, runs
    assert runs[0]["tracking_rate"] == 1.0
    assert runs[0]["ate_m"] is not None and runs[0]["ate_m"] < 0.05
