"""The long camera path of bench.long_path leaves the start area and sweeps the room."""

from __future__ import annotations

import numpy as np

from bench.long_path import LAP_S, OrbitPath


def test_the_path_reaches_the_far_side_and_turns_all_the_way_round() -> None:
    path = OrbitPath()
    t = np.arange(1500) / 20.0  # 1500 frames at 20 Hz
    T = np.array([path.pose(float(s)) for s in t])
    centres = T[:, :3, 3]
    assert np.linalg.norm(centres - centres[0], axis=1).max() > 2.5  # metres from the start
    heading = np.degrees(np.unwrap(np.arctan2(T[:, 0, 2], T[:, 2, 2])))  # optical axis, x-z
    assert abs(heading[-1] - heading[0]) > 360.0 * (t[-1] / LAP_S) * 0.95
    # the camera looks outwards: the optical axis points away from the centre of the ellipse
    out = centres - path.center
    assert (np.einsum("ij,ij->i", T[:, :3, 2], out) > 0).all()
