"""Render a scene into a native recording (through :class:`edge.record.writer.RecordingWriter`).

The recording gets the frames, the ground-truth masks and poses, the calibration, and in
``recording.yaml`` ``metadata: {scene: ...}`` (see :func:`bench.scenes.sequence.metadata`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

from bench.scenes.catalog import SceneParams, build_scene
from bench.scenes.sequence import SequenceRenderer, calibration, metadata
from edge.record.writer import RecordingWriter

logger = logging.getLogger(__name__)

DEFAULT_ENCODING = "jpeg"
DEFAULT_JPEG_QUALITY = 72


def write_recording(
    params: SceneParams,
    out: Path,
    *,
    encoding: str = DEFAULT_ENCODING,
    jpeg_quality: int = DEFAULT_JPEG_QUALITY,
    overwrite: bool = False,
    first_frames: int | None = None,
    on_frame: Callable[[int], None] | None = None,
) -> Path:
    """Render ``params`` into the recording folder ``out`` and return ``out``.

    ``first_frames`` stops after that many frames (the scene itself, its timing and metadata,
    are those of the full ``params.frames`` sequence, so the bytes written are a prefix of the
    full recording's). ``on_frame(i)`` is called after frame ``i`` is written (progress bars).
    Raises :class:`edge.errors.InputError` for bad parameters and
    :class:`edge.errors.RecordingError` when ``out`` holds a recording and not ``overwrite``.
    """
    scene = build_scene(params)
    renderer = SequenceRenderer(scene)
    n = params.frames if first_frames is None else min(first_frames, params.frames)
    with RecordingWriter(
        Path(out),
        calibration(scene),
        encoding=encoding,
        jpeg_quality=jpeg_quality,
        rate_hz=params.rate_hz,
        metadata={"scene": metadata(scene)},
        overwrite=overwrite,
        overwrite_option="--overwrite",
    ) as writer:
        for frame in renderer.frames(range(n)):
            writer.write(frame)
            if on_frame is not None:
                on_frame(frame.index)
    logger.info("%s: wrote %d frames of %s", out, n, params.name)
    return Path(out)
