"""The trainer's work folder: one sub-folder per step, each with the key that made it.

A step's folder ``WORK/<step>/`` holds its outputs and ``step.json`` = ``{"key": ..., "params":
...}``; the key is the sha256 of the step's parameters and of its inputs' keys/hashes. A rerun with
the same key reuses the step; any change (a parameter, an upstream step, a recording's bytes)
recomputes it and everything after it. ``step.json`` is written last, by rename, so a step
interrupted half-way is never mistaken for a finished one.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np


class WorkLock:
    """An exclusive lock on a work folder (``WORK/.lock``): two trainers in one folder would
    remove each other's half-written steps. Raises :class:`~edge.errors.InputError` at once
    when another process holds it."""

    def __init__(self, work: Path) -> None:
        self.path = work / ".lock"
        self._fh: Any = None

    def __enter__(self) -> WorkLock:
        import fcntl

        from edge.errors import InputError

        self._fh = self.path.open("a")
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._fh.close()
            raise InputError(self.path.parent, "another edge-train is using this work folder; "
                             "wait for it or give another --work") from None
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fh is not None:
            self._fh.close()


def stable_key(*parts: Any) -> str:
    """sha256 (hex) of JSON-serialisable ``parts`` (keys sorted)."""
    blob = json.dumps(parts, sort_keys=True, default=str).encode("utf-8")
    return hashlib.sha256(blob).hexdigest()


def file_sha256(path: Path, chunk: int = 1 << 20) -> str:
    """sha256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with path.open("rb") as fh:
        while True:
            b = fh.read(chunk)
            if not b:
                return h.hexdigest()
            h.update(b)


def recording_fingerprint(path: Path) -> str:
    """sha256 over the files of a recording folder (names and bytes; small files fully, large
    ones by size + first/last MiB), cheap enough to run at every start."""
    h = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file())
    for p in files:
        rel = p.relative_to(path).as_posix()
        size = p.stat().st_size
        h.update(f"{rel}\0{size}\0".encode())
        with p.open("rb") as fh:
            if size <= 4 << 20:
                h.update(fh.read())
            else:
                h.update(fh.read(1 << 20))
                fh.seek(size - (1 << 20))
                h.update(fh.read())
    return h.hexdigest()


def code_key(*modules: str) -> str:
    """sha256 of the named modules' source (``"training_offline.refine"``, ...): a step's key
    includes the code that computes it, so changing the code recomputes it."""
    import importlib.util

    h = hashlib.sha256()
    for name in modules:
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            raise ValueError(f"no module {name}")
        h.update(Path(spec.origin).read_bytes())
    return h.hexdigest()


def package_key(*packages: str) -> str:
    """sha256 of every module's source in the named packages (``"edge.slam"``): the harvest
    depends on the whole SLAM, not one file of it."""
    import importlib.util

    h = hashlib.sha256()
    for name in packages:
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            raise ValueError(f"no package {name}")
        for root in spec.submodule_search_locations:
            for f in sorted(Path(root).rglob("*.py")):
                h.update(f.name.encode())
                h.update(f.read_bytes())
    return h.hexdigest()


class StepDir:
    """``WORK/<name>/`` for one step; :meth:`done` tells whether its key matches."""

    def __init__(self, work: Path, name: str, key: str, params: Mapping[str, Any]) -> None:
        self.path = work / name
        self.name = name
        self.key = key
        self.params = dict(params)

    @property
    def _marker(self) -> Path:
        return self.path / "step.json"

    def done(self) -> bool:
        try:
            meta = json.loads(self._marker.read_text())
        except (OSError, ValueError):
            return False
        return bool(meta.get("key") == self.key)

    def start(self) -> Path:
        """Empty the folder (a stale or half-finished run) and return it."""
        if self.path.exists():
            shutil.rmtree(self.path)
        self.path.mkdir(parents=True)
        return self.path

    def finish(self, summary: Mapping[str, Any] | None = None) -> None:
        """Mark the step finished (``step.json``, written last by rename)."""
        write_json(self._marker, {"key": self.key, "params": self.params,
                                  "summary": dict(summary or {})})

    def summary(self) -> dict[str, Any]:
        meta = json.loads(self._marker.read_text())
        return dict(meta.get("summary", {}))


def write_json(path: Path, obj: Any) -> None:
    """Write JSON to ``path`` atomically (temporary file, then rename)."""
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n")
    os.replace(tmp, path)


def save_npz(path: Path, **arrays: Any) -> None:
    """``np.savez_compressed`` to ``path`` atomically."""
    tmp = path.with_name(path.name + ".part.npz")
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
