"""The committed sample recordings and their manifest ``recordings/samples.yaml``.

The manifest holds, per sample, the folder name, the full :class:`SceneParams`, the frame
encoding, and the sha256 and size of every file of the recording. :func:`regenerate` renders
every sample again from the manifest and compares the hashes: the samples are reproducible bit
for bit with one command (``edge-bench synth --samples``). :func:`make_samples` renders the
default sample set and writes the manifest (for maintainers, when the scenes change).
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from bench.scenes.catalog import SceneParams
from bench.scenes.record import DEFAULT_JPEG_QUALITY, write_recording
from bench.scenes.sequence import GENERATOR
from edge.calib.io import dump_yaml, write_text_atomic
from edge.errors import InputError

logger = logging.getLogger(__name__)

MANIFEST_FORMAT = "edge.samples/1"

SAMPLE_FRAMES = 120
SAMPLE_RATE_HZ = 20.0

SAMPLE_NAMES = (
    "static_book",
    "easy_dragon",
    "easy_dromedary",
    "easy_car",
    "hard_dragon",
    "hard_dromedary",
    "hard_car",
    "veryhard_dragon",
    "veryhard_dromedary",
    "veryhard_car",
    "staticcam_dragon",
)

ProgressFactory = Callable[[str, int], Callable[[int], None]]
"""``(label, total) -> on_frame``: makes a per-frame callback (a progress bar) for one sample."""


@dataclass(frozen=True)
class Sample:
    """One manifest entry: where it lives, what it is, how it is encoded, what it must hash to."""

    folder: str
    params: SceneParams
    encoding: str
    jpeg_quality: int
    files: dict[str, str]
    sizes: dict[str, int]


def default_samples() -> list[SceneParams]:
    """The sample set the project commits (seed 0, 752x480, 20 Hz, ``SAMPLE_FRAMES`` frames)."""
    return [
        SceneParams(name, frames=SAMPLE_FRAMES, rate_hz=SAMPLE_RATE_HZ)
        for name in SAMPLE_NAMES
    ]


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def hash_folder(folder: Path) -> tuple[dict[str, str], dict[str, int]]:
    """sha256 and size of every regular file directly in ``folder``, by name (sorted)."""
    files = sorted(p for p in folder.iterdir() if p.is_file())
    return {p.name: sha256_of(p) for p in files}, {p.name: p.stat().st_size for p in files}


def _params_from(entry: Any, path: Path) -> SceneParams:
    if not isinstance(entry, dict):
        raise InputError(path, "params: expected a mapping")
    known = {f.name for f in dataclasses.fields(SceneParams)}
    unknown = sorted(set(entry) - known)
    if unknown:
        raise InputError(path, f"params: unknown keys {', '.join(unknown)}")
    try:
        params = SceneParams(**entry)
    except TypeError as exc:
        raise InputError(path, f"params: {exc}") from None
    try:
        params.check()
    except InputError as exc:
        raise InputError(path, f"params of {params.name}: {exc.problem}") from None
    return params


def read_manifest(path: Path) -> list[Sample]:
    """The samples listed in ``path``; :class:`InputError` naming the file if it is malformed."""
    if not path.is_file():
        raise InputError(path, "no such samples manifest")
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError):
        raise InputError(path, "not valid YAML") from None
    if not isinstance(doc, dict) or doc.get("format") != MANIFEST_FORMAT:
        raise InputError(path, f"expected a mapping with format: {MANIFEST_FORMAT}")
    entries = doc.get("samples")
    if not isinstance(entries, list) or not entries:
        raise InputError(path, "samples: expected a non-empty list")
    samples = []
    for i, e in enumerate(entries):
        if not isinstance(e, dict) or not {"folder", "params", "files"} <= set(e):
            raise InputError(path, f"samples[{i}]: expected folder, params, files")
        if not isinstance(e["files"], dict):
            raise InputError(path, f"samples[{i}].files: expected a mapping name -> sha256")
        samples.append(
            Sample(
                folder=str(e["folder"]),
                params=_params_from(e["params"], path),
                encoding=str(e.get("encoding", "jpeg")),
                jpeg_quality=int(e.get("jpeg_quality", DEFAULT_JPEG_QUALITY)),
                files={str(k): str(v) for k, v in e["files"].items()},
                sizes={str(k): int(v) for k, v in (e.get("sizes") or {}).items()},
            )
        )
    return samples


def write_manifest(path: Path, samples: list[Sample]) -> None:
    """Write the manifest atomically (deterministic YAML)."""
    doc: dict[str, Any] = {
        "format": MANIFEST_FORMAT,
        "generator": GENERATOR,
        "regenerate": "edge-bench synth --samples --out recordings",
        "total_bytes": sum(sum(s.sizes.values()) for s in samples),
        "samples": [
            {
                "folder": s.folder,
                "params": dataclasses.asdict(s.params),
                "encoding": s.encoding,
                "jpeg_quality": s.jpeg_quality,
                "bytes": sum(s.sizes.values()),
                "files": s.files,
                "sizes": s.sizes,
            }
            for s in samples
        ],
    }
    write_text_atomic(path, dump_yaml(doc))


def _render(sample_params: SceneParams, folder: Path, encoding: str, quality: int,
            progress: ProgressFactory | None) -> None:
    on_frame = None if progress is None else progress(sample_params.name, sample_params.frames)
    write_recording(sample_params, folder, encoding=encoding, jpeg_quality=quality,
                    overwrite=True, on_frame=on_frame)


def make_samples(out: Path, params: list[SceneParams], *, encoding: str = "jpeg",
                 jpeg_quality: int = DEFAULT_JPEG_QUALITY,
                 progress: ProgressFactory | None = None) -> list[Sample]:
    """Render ``params`` into ``out/<name>/`` and write ``out/samples.yaml``."""
    out.mkdir(parents=True, exist_ok=True)
    samples = []
    for p in params:
        folder = out / p.name
        _render(p, folder, encoding, jpeg_quality, progress)
        files, sizes = hash_folder(folder)
        samples.append(Sample(p.name, p, encoding, jpeg_quality, files, sizes))
    write_manifest(out / "samples.yaml", samples)
    return samples


def regenerate(manifest: Path, out: Path, *, progress: ProgressFactory | None = None
               ) -> list[str]:
    """Render every sample of ``manifest`` into ``out/<folder>/`` and check its hashes.

    Returns one line per difference (a file missing, extra, or with another sha256); an empty
    list means every sample was reproduced bit for bit.
    """
    problems: list[str] = []
    for s in read_manifest(manifest):
        folder = out / s.folder
        _render(s.params, folder, s.encoding, s.jpeg_quality, progress)
        files, _ = hash_folder(folder)
        for name in sorted(set(s.files) | set(files)):
            if name not in files:
                problems.append(f"{folder / name}: missing")
            elif name not in s.files:
                problems.append(f"{folder / name}: not in the manifest")
            elif files[name] != s.files[name]:
                problems.append(f"{folder / name}: sha256 {files[name][:12]}... differs from "
                                f"the manifest's {s.files[name][:12]}...")
    return problems
