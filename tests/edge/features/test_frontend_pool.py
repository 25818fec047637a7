"""FrontendPool: worker processes give the in-process front end's features; failures are clear."""

from __future__ import annotations

import os
import signal
import tempfile
import threading

import numpy as np
import pytest

from edge.errors import EdgeError
from edge.features.frontend import StereoFrontend
from edge.features.frontend_pool import FrontendPool, FrontendPoolError, auto_frontend_processes
from edge.types import RectifiedCamera


def _pair(seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """A textured pair whose right image is the left one shifted by 8 px (disparity 8)."""
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 256, (60, 90), dtype=np.uint8)
    import cv2

    left = cv2.resize(base, (360, 240), interpolation=cv2.INTER_LINEAR)
    right = np.roll(left, -8, axis=1)
    return left, right


CAM = RectifiedCamera(width=360, height=240, fx=300.0, fy=300.0, cx=180.0, cy=120.0,
                      baseline_m=0.1)


def test_workers_give_the_in_process_features_with_and_without_a_mask() -> None:
    left, right = _pair()
    exclude = np.zeros(left.shape, bool)
    exclude[:, :180] = True
    with StereoFrontend(CAM, parallel=False) as here, FrontendPool(CAM, 2) as pool:
        futs = [pool.submit(left, right, None), pool.submit(left, right, exclude),
                pool.submit(left, None, exclude)]
        full, masked, mono = (pool.result(f) for f in futs)
        ref_full = here.process(left, right).stereo
        ref_masked = here.process(left, right, exclude).stereo
        ref_mono, _ = here.process_mono(left, exclude)
    assert full.stereo is not None and masked.stereo is not None and mono.mono is not None
    for got, ref in ((full.stereo, ref_full), (masked.stereo, ref_masked)):
        assert len(got) == len(ref) > 50
        np.testing.assert_array_equal(got.left.xy, ref.left.xy)
        np.testing.assert_array_equal(got.left.descriptors, ref.left.descriptors)
        np.testing.assert_array_equal(got.u_right, ref.u_right)
    assert masked.stereo.left.xy[:, 0].min() >= 175  # a coarse level's pixel spans several
    np.testing.assert_array_equal(mono.mono.xy, ref_mono.xy)
    # stereo matches exist and have the pair's disparity
    d = full.stereo.left.xy[:, 0] - full.stereo.u_right
    assert np.isfinite(d).sum() > 20 and abs(np.nanmedian(d) - 8.0) < 0.5


def test_a_worker_that_dies_is_one_clear_error_and_the_others_stop() -> None:
    left, right = _pair()
    pool = FrontendPool(CAM, 2)
    try:
        pool.result(pool.submit(left, right))
        pids = list(pool._pool._processes)  # type: ignore[union-attr]
        assert len(pids) == 2
        os.kill(pids[0], signal.SIGKILL)
        with pytest.raises(FrontendPoolError, match="died"):
            for _ in range(3):  # the death may be seen at submit or at result
                pool.result(pool.submit(left, right))
        assert isinstance(FrontendPoolError("x"), EdgeError)  # the CLI prints one line
    finally:
        # the survivor is ended too: no hang waiting for it (a thread, so a hang fails the test)
        closer = threading.Thread(target=pool.close, daemon=True)
        closer.start()
        closer.join(timeout=20)
        assert not closer.is_alive(), "closing the pool hung on the surviving worker"
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    with pytest.raises(FrontendPoolError, match="closed"):
        pool.submit(left, right)


def test_workers_ignore_ctrl_c_of_the_terminal() -> None:
    """A Ctrl-C reaches the whole process group: the workers keep going and the caller's own
    shutdown stops them."""
    left, right = _pair()
    with FrontendPool(CAM, 1) as pool:
        pool.result(pool.submit(left, right))
        for pid in list(pool._pool._processes):  # type: ignore[union-attr]
            os.kill(pid, signal.SIGINT)
        assert pool.result(pool.submit(left, right)).stereo is not None


def test_pool_size_is_checked_and_auto_follows_the_cores(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import edge.features.frontend_pool as fp

    with pytest.raises(ValueError, match="at least 1"):
        FrontendPool(CAM, 0)
    got = {}
    for cores in (1, 2, 3, 4, 16):
        monkeypatch.setattr(fp, "usable_cores", lambda n=cores: n)
        got[cores] = auto_frontend_processes()
    assert got == {1: 0, 2: 2, 3: 2, 4: 3, 16: 3}


def _frame_files() -> set[str]:
    folder = "/dev/shm" if os.path.isdir("/dev/shm") else tempfile.gettempdir()
    return {n for n in os.listdir(folder) if n.startswith("edge-frames-")}


def test_frames_travel_through_shared_slots_that_leave_no_file_and_are_reused() -> None:
    left, right = _pair()
    before = _frame_files()
    with FrontendPool(CAM, 1, slots=2) as pool:
        assert _frame_files() == before  # the name is gone once the workers mapped it
        ref = pool.result(pool.submit(left, right))
        # dropped tickets free their slots: more frames than slots go through
        for _ in range(3):
            pool.discard(pool.submit(left, right))
            pool.discard(pool.submit(left, right))
        # the caller may overwrite its arrays at once: the pool copied them
        mine = left.copy()
        t = pool.submit(mine, right)
        mine[:] = 0
        got = pool.result(t)
        assert got.stereo is not None and ref.stereo is not None
        np.testing.assert_array_equal(got.stereo.left.xy, ref.stereo.left.xy)
        with pytest.raises(ValueError, match="pool's camera"):
            pool.submit(left[:100], right)
    assert _frame_files() == before
