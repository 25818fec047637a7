"""The long sequences of the paper's tables, rendered on demand into a cache (not committed).

The committed samples (120 frames) are too short for a consensus inversion to push the error
past l_max = 10 cm; these are the same scenes and objects, 300 to 600 frames, at 752x480 and
1280x720. ``edge-bench synth --long [--cache DIR]`` renders the missing ones into
``DIR/<name>_<preset>_<frames>`` (default ``cache/long``); a folder whose ``recording.yaml``
already describes the same parameters is kept. The same parameters always give the same bytes,
so every machine gets the same sequences.

Each recording is written into a temporary folder and renamed when complete: an interrupted
render leaves no half recording that a suite could pick up.
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Callable
from pathlib import Path

import yaml

from bench.scenes.catalog import SceneParams
from bench.scenes.record import write_recording

log = logging.getLogger(__name__)

DEFAULT_CACHE = Path("cache/long")

#: (scene, preset, frames): the long suite (20 Hz like the samples, seed 0).
LONG_SEQUENCES: tuple[tuple[str, str, int], ...] = (
    ("veryhard_dragon", "752x480", 400),
    ("staticcam_dragon", "752x480", 400),
    ("veryhard_car", "752x480", 400),
    ("veryhard_dragon", "1280x720", 300),
    ("hard_dragon", "752x480", 600),
    ("static_book", "752x480", 300),
    ("hard_car", "752x480", 450),
    ("hard_dragon", "1280x720", 300),
)


def long_params() -> list[SceneParams]:
    """The :class:`SceneParams` of every long sequence."""
    return [SceneParams(name, preset=preset, frames=frames, rate_hz=20.0)
            for name, preset, frames in LONG_SEQUENCES]


def folder_name(p: SceneParams) -> str:
    """``<scene>_<preset>_<frames>``, e.g. ``hard_dragon_752x480_600``."""
    return f"{p.name}_{p.preset}_{p.frames}"


def _is_complete(folder: Path, p: SceneParams) -> bool:
    meta_path = folder / "recording.yaml"
    if not meta_path.is_file():
        return False
    try:
        scene = yaml.safe_load(meta_path.read_text())["metadata"]["scene"]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return False
    same = (scene.get("name") == p.name and scene.get("preset") == p.preset
            and scene.get("frames") == p.frames and scene.get("seed") == p.seed
            and scene.get("rate_hz") == p.rate_hz)
    return bool(same)


def render_long_suite(cache: Path, progress: Callable[[str, int], Callable[[int], None]]
                      | None = None) -> list[tuple[Path, bool]]:
    """Render every missing long sequence into ``cache``; ``(folder, rendered_now)`` each."""
    cache.mkdir(parents=True, exist_ok=True)
    out: list[tuple[Path, bool]] = []
    for p in long_params():
        folder = cache / folder_name(p)
        if _is_complete(folder, p):
            out.append((folder, False))
            continue
        tmp = cache / f".{folder.name}.partial"
        if tmp.exists():
            shutil.rmtree(tmp)
        if folder.exists():
            shutil.rmtree(folder)
        on_frame = progress(folder.name, p.frames) if progress is not None else None
        write_recording(p, tmp, on_frame=on_frame)
        tmp.rename(folder)
        log.info("rendered %s", folder)
        out.append((folder, True))
    return out
