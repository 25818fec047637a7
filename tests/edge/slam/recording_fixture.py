"""A short rendered Consensus-Inversion recording for runtime and CLI tests (cached per session)."""

from __future__ import annotations

from pathlib import Path

from bench.scenes.catalog import SceneParams
from bench.scenes.record import write_recording


def render(out: Path, name: str = "easy_dragon", frames: int = 14,
           preset: str = "640x360") -> Path:
    """Render the first ``frames`` frames of scene ``name`` into ``out`` (PNG, lossless)."""
    params = SceneParams(name=name, preset=preset, frames=125)
    return write_recording(params, out, encoding="png", first_frames=frames)
