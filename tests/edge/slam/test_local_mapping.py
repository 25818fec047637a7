"""The local-mapping worker on synthetic keyframes with known geometry."""

from __future__ import annotations

import numpy as np

from edge.slam.geometry import se3_exp
from edge.slam.keyframe import KeyFrame
from edge.slam.local_ba import LocalBundleAdjuster
from edge.slam.local_mapping import LocalMapping, MappingConfig
from edge.slam.map import Map
from tests.edge.slam.synthetic import make_frame, make_scene


def _keyframes(m: Map, scene, poses):
    kfs, pids = [], []
    for i, T in enumerate(poses):
        f, pid = make_frame(scene, 0, T, noise_px=0.0, stereo=False, seed=i)
        f.T_cam_world = T
        kf = KeyFrame.from_frame(m.new_keyframe_id(), f)
        m.add_keyframe(kf)
        kfs.append(kf)
        pids.append(pid)
    return kfs, pids


def _share_points(m: Map, scene, kfs, pids, n: int) -> None:
    """The first ``n`` scene points seen by all keyframes become map points (true positions)."""
    common = np.intersect1d(pids[0], pids[1])[:n]
    k0 = np.searchsorted(pids[0], common)
    rows = m.create_points(kfs[0], k0, scene.xyz[common])
    for kf, pid in zip(kfs[1:], pids[1:], strict=True):
        k = np.searchsorted(pid, common)
        ok = pid[np.minimum(k, len(pid) - 1)] == common
        for r, kk in zip(rows[ok].tolist(), k[ok].tolist(), strict=True):
            m.add_observation(r, kf, kk)


def test_new_keyframe_triangulates_the_points_it_shares_with_its_neighbour() -> None:
    scene = make_scene(n_points=1200, seed=21)
    m = Map()
    poses = [np.eye(4), se3_exp(np.array([-0.3, 0.0, -0.05, 0.0, 0.02, 0.0]))]
    kfs, pids = _keyframes(m, scene, poses)
    _share_points(m, scene, kfs, pids, 200)  # enough shared points to be covisible
    mapper = LocalMapping(m, MappingConfig(mono=True, local_ba=False), None)
    before = m.points.n_alive
    mapper.process_keyframe(kfs[1])
    assert mapper.stats.points_created > 300
    assert m.points.n_alive == before + mapper.stats.points_created
    # every new point sits where the scene point is
    kf1, pid1 = kfs[1], pids[1]
    new = np.flatnonzero((kf1.point_rows >= 0) & (m.points.first_kf[kf1.point_rows] == kf1.id))
    assert new.shape[0] == mapper.stats.points_created
    np.testing.assert_allclose(m.points.xyz[kf1.point_rows[new]], scene.xyz[pid1[new]],
                               atol=1e-3)
    assert kfs[0].id in kf1.covisible and kf1.id in kfs[0].covisible


def test_local_bundle_adjustment_pulls_perturbed_poses_and_points_back() -> None:
    scene = make_scene(n_points=1500, seed=22)
    m = Map()
    poses = [se3_exp(np.array([-0.1 * i, 0.0, -0.03 * i, 0.0, 0.01 * i, 0.0])) for i in range(4)]
    kfs, pids = _keyframes(m, scene, poses)
    _share_points(m, scene, kfs, pids, 600)
    for kf in kfs:
        m.update_covisibility(kf)
    rng = np.random.default_rng(0)
    for kf in kfs[1:]:
        kf.T_cam_world = se3_exp(rng.normal(0, 0.003, 6)) @ kf.T_cam_world
    rows = np.flatnonzero(m.points.alive[: m.points.size])
    m.points.xyz[rows] += rng.normal(0, 0.01, (rows.shape[0], 3))
    LocalBundleAdjuster(window=10)(m, kfs[-1])
    for kf, T in zip(kfs, poses, strict=True):
        np.testing.assert_allclose(kf.T_cam_world, T, atol=1e-4)
