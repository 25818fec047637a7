"""Mask providers: none, ground truth, a folder of PNGs; and the writer that feeds the folder."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from edge.errors import InputError, RecordingError
from edge.mask.base import MaskProvider, NullMask
from edge.mask.folder import FolderMask
from edge.mask.gt import GroundTruthMask
from edge.mask.writer import MaskWriter
from edge.types import StereoFrame

H, W = 48, 64


def _frame(t_ns: int, gt: np.ndarray | None = None, index: int = 0) -> StereoFrame:
    img = np.zeros((H, W), np.uint8)
    return StereoFrame(index=index, t_ns=t_ns, left=img, right=img, gt_mask=gt)


def _mask(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).random((H, W)) < 0.3


def _read(provider: MaskProvider, t_ns: int) -> np.ndarray:
    mask = provider.mask_for(_frame(t_ns))
    assert mask is not None
    return mask


def test_every_provider_follows_the_protocol(tmp_path: Path) -> None:
    MaskWriter(tmp_path).write(5, None, (H, W))
    for p in (NullMask(), GroundTruthMask(), FolderMask(tmp_path)):
        assert isinstance(p, MaskProvider)
    assert NullMask().mask_for(_frame(5)) is None


def test_ground_truth_mask_is_passed_through() -> None:
    m = _mask(1)
    got = GroundTruthMask().mask_for(_frame(7, m))
    assert got is not None and np.array_equal(got, m)


def test_ground_truth_missing_or_wrong_size_is_a_clear_error() -> None:
    with pytest.raises(RecordingError, match=r"rec: --mask gt: frame 3 \(t_ns 9\) has no"):
        GroundTruthMask("rec").mask_for(_frame(9, None, index=3))
    with pytest.raises(RecordingError, match="10x5, the image is 64x48"):
        GroundTruthMask("rec").mask_for(_frame(9, np.zeros((5, 10), bool)))


def test_written_masks_read_back_identically(tmp_path: Path) -> None:
    writer = MaskWriter(tmp_path / "new" / "masks")  # created with its parents
    masks = {1_000_000_123: _mask(2), 2_000_000_456: _mask(3)}
    for t, m in masks.items():
        path = writer.write(t, m, (H, W))
        assert path.name == f"{t:019d}.png"
    writer.write(3_000_000_789, None, (H, W))  # no mask used: all static
    assert sorted(p.name for p in (tmp_path / "new" / "masks").iterdir()) == [
        "0000000001000000123.png", "0000000002000000456.png",
        "0000000003000000789.png"]  # no temporary left behind
    folder = FolderMask(tmp_path / "new" / "masks")
    for t, m in masks.items():
        assert np.array_equal(_read(folder, t), m)
    assert not _read(folder, 3_000_000_789).any()
    assert writer.written == 3


def test_saved_mask_names_sort_in_time_order_and_both_spellings_read(tmp_path: Path) -> None:
    writer = MaskWriter(tmp_path / "m")
    times = [999_999_999, 1_000_000_000, 20_000_000_000]  # 9, 10 and 11 digits
    for i, t in enumerate(times):
        writer.write(t, _mask(i + 1), (H, W))
    names = sorted(p.name for p in (tmp_path / "m").iterdir())
    assert [int(n[:-4]) for n in names] == times  # lexical order is time order
    cv2.imwrite(str(tmp_path / "m" / "5.png"), np.full((H, W), 255, np.uint8))  # unpadded
    folder = FolderMask(tmp_path / "m")
    assert _read(folder, 5).all()
    for i, t in enumerate(times):
        assert np.array_equal(_read(folder, t), _mask(i + 1))


def test_mask_writer_refuses_a_file_at_once(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="--save-masks names a file"):
        MaskWriter(tmp_path / "f")


def test_any_non_zero_value_or_channel_is_dynamic(tmp_path: Path) -> None:
    grey16 = np.zeros((H, W), np.uint16)
    grey16[1, 2] = 1
    colour = np.zeros((H, W, 3), np.uint8)
    colour[3, 4, 2] = 9
    cv2.imwrite(str(tmp_path / "1.png"), grey16)
    cv2.imwrite(str(tmp_path / "2.png"), colour)
    folder = FolderMask(tmp_path)
    assert np.argwhere(_read(folder, 1)).tolist() == [[1, 2]]
    assert np.argwhere(_read(folder, 2)).tolist() == [[3, 4]]


def test_folder_errors_name_the_path_and_the_problem(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="nope: mask folder does not exist"):
        FolderMask(tmp_path / "nope")
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(InputError, match="is not a folder"):
        FolderMask(tmp_path / "file.txt")
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.png").write_bytes(b"")  # not <t_ns>.png: ignored
    with pytest.raises(InputError, match=r"holds no mask named <timestamp_ns>\.png"):
        FolderMask(tmp_path / "empty")


def test_a_frame_without_its_mask_is_an_error_unless_allowed(tmp_path: Path) -> None:
    MaskWriter(tmp_path).write(10, _mask(4), (H, W))
    with pytest.raises(InputError, match=r"20\.png: no mask for frame 2"):
        FolderMask(tmp_path).mask_for(_frame(20, index=2))
    lenient = FolderMask(tmp_path, allow_missing=True)
    assert lenient.mask_for(_frame(20)) is None
    assert lenient.mask_for(_frame(30)) is None
    assert lenient.missing_count == 2
    assert lenient.mask_for(_frame(10)) is not None


def test_wrong_size_and_corrupt_masks_are_errors(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "1.png"), np.zeros((H + 1, W), np.uint8))
    (tmp_path / "2.png").write_bytes(b"not a png")
    folder = FolderMask(tmp_path)
    with pytest.raises(InputError, match=r"1\.png: mask is 64x49, the image is 64x48"):
        folder.mask_for(_frame(1))
    with pytest.raises(InputError, match=r"2\.png: is not a readable PNG"):
        folder.mask_for(_frame(2))


def test_writer_cannot_create_its_folder_under_a_file(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="is a file, not a folder"):
        MaskWriter(tmp_path / "f" / "masks")


def test_writer_refuses_a_mask_of_another_size(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="does not match"):
        MaskWriter(tmp_path).write(1, np.zeros((2, 2), bool), (H, W))
