"""bench.frontend_speed: its inputs carry the truth they claim, its tables say what was measured."""

from __future__ import annotations

import numpy as np

from bench.frontend_speed import (
    NOISE_SIGMA,
    WALL_DISPARITY,
    measure_accuracy,
    measure_speed,
    measure_speeds,
    noise_table,
    speed_table,
    wall_inputs,
)


def test_textured_wall_pairs_have_the_stated_disparity_and_noise() -> None:
    clean, noisy = wall_inputs("752x480", 2)
    (lc, rc), (ln, _) = clean.pairs[0], noisy.pairs[0]
    d = WALL_DISPARITY
    # Right pixel u sees left pixel u + d; the clean pair agrees to rounding (away from the
    # borders, where each image's blur reflects its own edge).
    e = 5
    assert np.abs(lc[e:-e, d + e : -e].astype(int) - rc[e:-e, e : -d - e].astype(int)).max() <= 1
    # The noisy image differs from the clean one by the sensor noise, nothing else.
    diff = ln.astype(float) - lc.astype(float)
    assert abs(diff.std() - NOISE_SIGMA) < 0.1
    assert abs(diff.mean()) < 0.05
    # The same first frames whatever the count asked for (the figures of runs compare).
    np.testing.assert_array_equal(wall_inputs("752x480", 3)[1].pairs[0][0], ln)
    # The front end recovers the true disparity on it.
    acc = measure_accuracy(noisy)
    assert acc.median_abs_err_px < 0.1
    assert acc.wrong_pct < 1.0
    assert acc.n_matches > 1000


def test_speed_rows_and_noise_ratio() -> None:
    clean, noisy = wall_inputs("752x480", 2)
    rows = measure_speeds([clean, noisy], repeats=1)
    assert measure_speed(clean, repeats=1).strong == rows[0].strong  # counts do not vary
    for r in rows:
        assert 0.95 * 1200 <= r.n_kp <= 1200
        assert r.strong > 0 and r.weak >= 0
        assert r.extract_left_cpu > 0
    table = speed_table(rows)
    assert table.count("\n") == 3 and "textured wall 752x480 noisy" in table
    ratio_line = noise_table(rows).splitlines()[-1]
    c = rows[0].extract_left_cpu + rows[0].extract_right_cpu
    n = rows[1].extract_left_cpu + rows[1].extract_right_cpu
    assert ratio_line.startswith("| textured wall 752x480 |")
    assert f"| {n / c:.2f} |" in ratio_line
