"""A raw (distorted, unrectified) EuRoC twin of a rendered recording: the calibration path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bench.metrics import ate_rmse
from bench.raw_euroc import main as raw_main
from edge.calib.rectify import Rectifier
from edge.cli import main as slam_main
from edge.sources.euroc import EurocReader
from edge.trajectory import read_tum
from tests.edge.slam.recording_fixture import render


@pytest.fixture(scope="module")
def twins(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("raw")
    native = render(root / "easy_car", name="easy_car", frames=16)
    assert raw_main([str(native), str(root / "raw")]) == 0
    return native, root / "raw"


def test_the_twin_is_distorted_and_its_reader_rectifies_it(twins: tuple[Path, Path]) -> None:
    _, raw = twins
    with EurocReader(raw) as r:
        assert not r.calibration.rectified
        assert r.calibration.left.distortion[0] < -0.1
        assert r[0].gt_mask is not None and r[0].gt_mask.any()
        rect = Rectifier(r.calibration, r.rectification)
        f = rect.rectify(r[0])
    assert f.left.shape == (360, 640) and not (f.left == 0).all(axis=0).any()  # no black columns
    assert f.gt_mask is not None and f.gt_mask.any()


def test_stereo_slam_on_the_raw_twin_follows_the_native_path(twins: tuple[Path, Path],
                                                             tmp_path: Path) -> None:
    native, raw = twins
    trajs = []
    for rec, name in ((native, "native.txt"), (raw, "raw.txt")):
        out = tmp_path / name
        assert slam_main(["--replay", str(rec), "--mask", "gt", "--no-publish",
                          "--sync-mapping", "--trajectory", str(out)]) == 0
        trajs.append(read_tum(out))
    a, b = trajs
    assert len(a.t_ns) == len(b.t_ns) == 16
    # the two runs' world frames differ by the rectification's rotation: align, then compare
    assert ate_rmse(a, b, align="se3").rmse_m < 0.01
    assert np.ptp(a.positions, axis=0).max() > 0.01  # the camera moved: the check means something
