"""The committed sample recordings: complete, within budget, and regenerable bit for bit."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.scenes.catalog import DYNAMIC_OBJECTS
from bench.scenes.record import write_recording
from bench.scenes.samples import Sample, hash_folder, read_manifest

RECORDINGS = Path(__file__).resolve().parents[2] / "recordings"
MANIFEST = RECORDINGS / "samples.yaml"
REQUIRED = {f"{c}_{o}" for c in ("easy", "hard", "veryhard") for o in DYNAMIC_OBJECTS} | {
    "static_book",
    "staticcam_dragon",
}


def _samples() -> list[Sample]:
    return read_manifest(MANIFEST)


def test_manifest_lists_the_required_samples_within_the_size_budget() -> None:
    samples = _samples()
    assert {s.params.name for s in samples} >= REQUIRED
    total = sum(sum(s.sizes.values()) for s in samples)
    assert total < 55e6


def test_committed_files_match_the_manifest() -> None:
    for s in _samples():
        files, sizes = hash_folder(RECORDINGS / s.folder)
        assert files == s.files, s.folder
        assert sizes == s.sizes, s.folder


def _lines(path: Path, n: int) -> list[str]:
    return path.read_text().splitlines()[:n]


@pytest.mark.parametrize("name", ["hard_dragon", "static_book"])
def test_start_of_a_committed_sample_regenerates_bit_for_bit(name: str, tmp_path: Path) -> None:
    sample = next(s for s in _samples() if s.params.name == name)
    committed = RECORDINGS / sample.folder
    n = 3
    fresh = write_recording(sample.params, tmp_path / name, encoding=sample.encoding,
                            jpeg_quality=sample.jpeg_quality, first_frames=n)
    for whole in ("recording.yaml", "calibration.yaml"):
        assert (fresh / whole).read_bytes() == (committed / whole).read_bytes()
    for blobs in ("frames", "masks"):
        index = _lines(committed / f"{blobs}.csv", n + 1)
        assert _lines(fresh / f"{blobs}.csv", n + 1) == index
        end = sum(int(row.split(",")[2]) for row in index[1:])
        new = (fresh / f"{blobs}.bin").read_bytes()
        assert len(new) == end
        assert new == (committed / f"{blobs}.bin").read_bytes()[:end]
    assert _lines(fresh / "groundtruth.txt", n) == _lines(committed / "groundtruth.txt", n)
