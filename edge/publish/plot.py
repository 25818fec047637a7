"""A top-down picture of received trajectories (the x-z plane of the world frame)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from edge.errors import InputError
from edge.output_paths import check_output_file


def check_plot_path(path: str | Path) -> Path:
    """Fail now, in one line, if ``--plot PATH`` could not be written at the end.

    Raises InputError: matplotlib is not installed (the base install has none), or the path is
    a folder, its folder does not exist or is not writable.
    """
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise InputError(None, "--plot needs matplotlib, which is not installed: pip install "
                               "'edge-slam[bench]' (or pip install matplotlib)") from None
    return check_output_file(path, "--plot")


def write_topdown_plot(
    tracks: Mapping[str, Sequence[tuple[float, float, float]]], path: str | Path, title: str = ""
) -> Path:
    """Draw each device's positions ``(x, y, z)`` as a line in the x-z plane; write a PNG.

    The world frame is the first camera frame (x right, y down, z forward), so the x-z plane is
    the ground seen from above. Written to a temporary file and renamed, so an interrupted run
    never leaves half a picture. Raises InputError as :func:`check_plot_path` does.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = check_plot_path(path)
    fig, ax = plt.subplots(figsize=(6, 6), dpi=100)
    for device, pts in sorted(tracks.items()):
        if not pts:
            continue
        xs = [p[0] for p in pts]
        zs = [p[2] for p in pts]
        ax.plot(xs, zs, "-", lw=1.5, label=f"{device} ({len(pts)} poses)")
        ax.plot(xs[0], zs[0], "o", color="green")
        ax.plot(xs[-1], zs[-1], "s", color="red")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m] (forward)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.set_title(title or "trajectories seen by edge-slam listen (start o, end s)")
    if tracks:
        ax.legend(loc="best", fontsize=8)
    tmp = out.with_name(out.name + ".part")
    fig.savefig(tmp, format="png")
    plt.close(fig)
    os.replace(tmp, out)
    return out
