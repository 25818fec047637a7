"""The mask model's manifest (``edge.mask-model/1``, docs/mask_model.md): read and check it.

``load_manifest(path)`` reads ``NAME.json`` and checks, before any frame is processed, that the
runtime can use what it describes: the format is known, every listed file exists and has the
sha256 and size the manifest gives, the input is one float32 grey channel in NCHW at a fixed
positive size, the normalisation and threshold are usable. Any problem is one
:class:`edge.errors.ModelError` naming the file and what is wrong; there is no fallback to
"no mask".

``manifest_path_for(onnx)`` maps ``--mask FILE.onnx`` to its manifest: ``FILE.json``, and for
``NAME.int8.onnx`` also ``NAME.json``.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from edge.errors import ModelError

FORMAT = "edge.mask-model/1"
#: ``--mask model``: the shipped model, relative to the current directory (the repo root).
DEFAULT_MANIFEST = Path("models/dynamic.json")
PRECISIONS = ("fp32", "int8")


@dataclass(frozen=True)
class ModelFile:
    """One network file of the manifest, with the path resolved next to the manifest."""

    precision: str
    path: Path
    sha256: str
    bytes: int


@dataclass(frozen=True)
class ModelManifest:
    """What the runtime needs from ``NAME.json`` (checked: see :func:`load_manifest`).

    ``files`` maps ``"fp32"`` (always present) and ``"int8"`` (optional) to the network files.
    ``height`` x ``width`` is the network's input size; ``x = (pixel / 255 - mean) / std``;
    a pixel is dynamic where the upsampled ``prob_dynamic > threshold``.
    """

    path: Path
    model_id: str
    files: dict[str, ModelFile]
    input_name: str
    output_name: str
    height: int
    width: int
    mean: float
    std: float
    threshold: float
    raw: dict[str, Any]


def manifest_path_for(onnx: Path) -> Path:
    """The manifest of ``FILE.onnx`` (``FILE.json``; ``NAME.int8.onnx`` -> ``NAME.json``)."""
    name = onnx.name
    stem = name[: -len(".int8.onnx")] if name.endswith(".int8.onnx") else onnx.stem
    return onnx.with_name(stem + ".json")


def sha256_of(path: Path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _get(obj: dict[str, Any], key: str, kind: type | tuple[type, ...], path: Path,
         where: str = "") -> Any:
    if not isinstance(obj, dict) or key not in obj:
        raise ModelError(path, f"manifest has no {where}{key!r}")
    value = obj[key]
    if isinstance(value, bool) or not isinstance(value, kind):
        raise ModelError(path, f"manifest {where}{key!r} has the wrong type "
                               f"({type(value).__name__})")
    return value


def _file(obj: Any, precision: str, path: Path, check_sha: bool) -> ModelFile:
    where = f"files.{precision}."
    if not isinstance(obj, dict):
        raise ModelError(path, f"manifest files.{precision} is not an object")
    rel = _get(obj, "path", str, path, where)
    digest = _get(obj, "sha256", str, path, where).lower()
    size = _get(obj, "bytes", int, path, where)
    f = (path.parent / rel).resolve()
    if not f.is_file():
        raise ModelError(f, f"the {precision} network listed in {path} does not exist")
    actual_size = f.stat().st_size
    if actual_size != size:
        raise ModelError(f, f"is {actual_size} bytes, the manifest {path} says {size}: "
                            "the file does not belong to this manifest")
    if check_sha:
        actual = sha256_of(f)
        if actual != digest:
            raise ModelError(f, f"sha256 {actual[:12]}... does not match {digest[:12]}... in "
                                f"{path}: the file does not belong to this manifest")
    return ModelFile(precision, f, digest, size)


def load_manifest(path: str | Path, *, check_sha: bool = True) -> ModelManifest:
    """Read and check a manifest; every listed file is hashed (``check_sha``).

    Raises:
        ModelError: the manifest is missing or not JSON, its ``format`` is unknown, a file is
            missing or differs from its sha256/size, or its input/normalisation/threshold is one
            the runtime cannot use.
    """
    path = Path(path)
    if not path.is_file():
        raise ModelError(path, "mask model manifest does not exist")
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ModelError(path, f"manifest is not readable JSON ({e})") from e
    if not isinstance(obj, dict):
        raise ModelError(path, "manifest is not a JSON object")
    fmt = obj.get("format")
    if fmt != FORMAT:
        raise ModelError(path, f"unknown manifest format {fmt!r} (this runtime reads {FORMAT!r})")
    model_id = _get(obj, "model_id", str, path)
    if not model_id:
        raise ModelError(path, "manifest model_id is empty")
    files_obj = _get(obj, "files", dict, path)
    if "fp32" not in files_obj:
        raise ModelError(path, "manifest lists no fp32 network (files.fp32)")
    unknown = sorted(set(files_obj) - set(PRECISIONS))
    if unknown:
        raise ModelError(path, f"manifest lists unknown precisions {unknown} (known: fp32, int8)")
    files = {p: _file(files_obj[p], p, path, check_sha) for p in PRECISIONS if p in files_obj}

    inp = _get(obj, "input", dict, path)
    name = _get(inp, "name", str, path, "input.")
    h = _get(inp, "height", int, path, "input.")
    w = _get(inp, "width", int, path, "input.")
    if not (8 <= h <= 4096 and 8 <= w <= 4096):
        raise ModelError(path, f"manifest input size {w}x{h} is not in 8..4096 pixels")
    for key, want in (("channels", 1), ("layout", "NCHW"), ("dtype", "float32")):
        got = inp.get(key)
        if got != want:
            raise ModelError(path, f"manifest input.{key} is {got!r}; this runtime feeds "
                                   f"{want!r} (one grey channel, NCHW, float32)")
    out = _get(obj, "output", dict, path)
    out_name = _get(out, "name", str, path, "output.")
    norm = _get(obj, "normalisation", dict, path)
    mean = float(_get(norm, "mean", (int, float), path, "normalisation."))
    std = float(_get(norm, "std", (int, float), path, "normalisation."))
    if not (math.isfinite(mean) and math.isfinite(std) and std > 0):
        raise ModelError(path, f"manifest normalisation mean {mean}, std {std}: std must be > 0")
    threshold = float(_get(obj, "threshold", (int, float), path))
    if not 0.0 < threshold < 1.0:
        raise ModelError(path, f"manifest threshold {threshold} is not in (0, 1)")
    return ModelManifest(
        path=path, model_id=model_id, files=files, input_name=name, output_name=out_name,
        height=h, width=w, mean=mean, std=std, threshold=threshold, raw=obj,
    )
