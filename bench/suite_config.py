"""Suite configuration for ``edge-bench run``: methods, sequences and their loading.

The format is documented in :mod:`bench.suite`.
"""

from __future__ import annotations

import glob
import logging
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from bench import metrics
from bench.report import SequenceInfo
from edge.errors import InputError, RecordingError
from edge.sources.euroc import EurocReader
from edge.sources.replay import replay_kind
from edge.trajectory import Trajectory, read_tum
from edge.yaml_errors import yaml_problem

log = logging.getLogger(__name__)

STATIC_GT_PATH_M = 0.01
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
_PLACEHOLDER_RE = re.compile(r"\{\{|\}\}|\{([A-Za-z_][A-Za-z0-9_]*)\}")
_BUILTINS = ("sequence", "output", "run", "name", "method", "python")


@dataclass(frozen=True)
class Method:
    """A method: its name, command template (split into words), alignment and extra vars."""

    name: str
    command: list[str]
    align: str = "se3"
    vars: dict[str, str] = field(default_factory=dict)

    def argv(self, values: dict[str, str]) -> list[str]:
        """The command line with every placeholder replaced (``values``: the built-ins)."""
        out: list[str] = []
        for word in self.command:
            m = _PLACEHOLDER_RE.fullmatch(word)
            if m and m.group(1) in self.vars:
                out += shlex.split(self.vars[m.group(1)])
                continue
            out.append(_PLACEHOLDER_RE.sub(lambda mm: _fill(mm, {**values, **self.vars}), word))
        return out


def _fill(m: re.Match[str], values: dict[str, str]) -> str:
    if m.group(0) in ("{{", "}}"):
        return m.group(0)[0]
    return values[m.group(1)]


@dataclass(frozen=True)
class SuiteConfig:
    """The config actually used (file values with the CLI overrides applied)."""

    methods: list[Method]
    sequences: list[Path]
    runs: int = 10
    timeout_s: float = 3600.0
    out: Path = Path("results")
    params: dict[str, float] = field(default_factory=dict)

    def to_yaml(self) -> str:
        data: dict[str, Any] = {
            "runs": self.runs,
            "timeout_s": self.timeout_s,
            "out": str(self.out),
            **self.params,
            "methods": {
                m.name: {"command": shlex.join(m.command), "align": m.align, "vars": m.vars}
                for m in self.methods
            },
            "sequences": [str(s.resolve()) for s in self.sequences],
        }
        return yaml.safe_dump(data, sort_keys=False)


DEFAULT_PARAMS: dict[str, float] = {
    "max_diff_s": metrics.DEFAULT_MAX_DIFF_S,
    "min_poses": metrics.DEFAULT_MIN_POSES,
    "l_max_m": metrics.L_MAX_M,
    "tau": metrics.TAU,
    "tracking_margin": metrics.TRACKING_MARGIN,
}


def _parse_method(path: Path, name: str, spec: Any) -> Method:
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise InputError(path, f"method name {name!r} must be letters, digits, '.', '_' or '-'")
    if isinstance(spec, str):
        spec = {"command": spec}
    if not isinstance(spec, dict) or not isinstance(spec.get("command"), str):
        raise InputError(path, f"method {name}: needs a 'command' string")
    align = spec.get("align", "se3")
    if align not in metrics.ALIGN_CHOICES:
        raise InputError(path, f"method {name}: align must be one of {metrics.ALIGN_CHOICES}")
    extra = spec.get("vars") or {}
    if not isinstance(extra, dict):
        raise InputError(path, f"method {name}: 'vars' must be a mapping")
    extra = {str(k): "" if v is None else str(v) for k, v in extra.items()}
    try:
        words = shlex.split(spec["command"])
    except ValueError as exc:
        raise InputError(path, f"method {name}: command: {exc}") from None
    for word in words:
        for m in _PLACEHOLDER_RE.finditer(word):
            key = m.group(1)
            if key is not None and key not in _BUILTINS and key not in extra:
                raise InputError(path, f"method {name}: unknown placeholder {{{key}}}")
    if not words:
        raise InputError(path, f"method {name}: empty command")
    return Method(name, words, align, extra)


def load_config(
    path: Path,
    *,
    methods: list[str] | None = None,
    sequences: list[str] | None = None,
    runs: int | None = None,
    out: Path | None = None,
    timeout_s: float | None = None,
) -> SuiteConfig:
    """Read a suite config and apply the CLI overrides; :class:`InputError` on anything wrong."""
    if not path.is_file():
        raise InputError(path, "no such suite config")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise InputError(path, f"not valid YAML: {yaml_problem(exc)}") from None
    if not isinstance(data, dict):
        raise InputError(path, "must be a YAML mapping with 'methods' and 'sequences'")
    spec = data.get("methods")
    if not isinstance(spec, dict) or not spec:
        raise InputError(path, "'methods' must map method names to commands")
    all_methods = [_parse_method(path, k, v) for k, v in spec.items()]
    if methods:
        names = [m.name for m in all_methods]
        for want in methods:
            if want not in names:
                raise InputError(path, f"no method named {want!r} (have: {', '.join(names)})")
        all_methods = [m for m in all_methods if m.name in methods]
    seq_words = sequences if sequences else data.get("sequences")
    if not isinstance(seq_words, list) or not seq_words:
        raise InputError(path, "'sequences' must be a non-empty list of directories")
    seqs: list[Path] = []
    for word in seq_words:
        hits = sorted(glob.glob(str(word))) if glob.has_magic(str(word)) else [str(word)]
        if not hits:
            raise InputError(path, f"sequence pattern {word!r} matches nothing")
        seqs += [Path(h) for h in hits]
    params = dict(DEFAULT_PARAMS)
    for key in params:
        if key in data:
            try:
                params[key] = float(data[key])
            except (TypeError, ValueError):
                raise InputError(path, f"{key} must be a number, got {data[key]!r}") from None
    try:
        n_runs = int(runs if runs is not None else data.get("runs", 10))
        limit = float(timeout_s if timeout_s is not None else data.get("timeout_s", 3600.0))
    except (TypeError, ValueError):
        raise InputError(path, "runs and timeout_s must be numbers") from None
    if n_runs < 1 or limit <= 0:
        raise InputError(path, "runs must be >= 1 and timeout_s > 0")
    out_dir = out if out is not None else Path(str(data.get("out", "results")))
    return SuiteConfig(all_methods, seqs, n_runs, limit, out_dir, params)


def _read_frame_times(directory: Path) -> np.ndarray:
    """The frames' ``t_ns`` as the replay sees them (``edge.sources.recording.read_index``)."""
    from edge.sources.recording import read_index

    data = directory / "frames.bin"
    if not data.is_file():
        raise RecordingError(data, "missing frame data (a sequence is a native recording or a "
                             "EuRoC folder)")
    t_ns, _, _ = read_index(directory / "frames.csv", data.stat().st_size)
    if t_ns.size == 0:
        raise RecordingError(directory / "frames.csv", "no frames")
    return t_ns


def load_sequence(directory: Path, max_diff_s: float) -> tuple[SequenceInfo, Trajectory]:
    """A sequence's frame times, ground truth and static-camera flag; :class:`EdgeError` if bad."""
    if not directory.is_dir():
        raise RecordingError(directory, "no such sequence directory")
    if replay_kind(directory) == "euroc":  # what edge-slam --replay reads, ground truth too
        reader = EurocReader(directory)
        t_frames = reader.t_ns.copy()
        if t_frames.size == 0:
            raise RecordingError(directory, "no stereo pairs")
        t_gt, T_gt = reader.ground_truth()
        if t_gt.size == 0:
            raise RecordingError(directory, "no ground truth (mav0/state_groundtruth_estimate0/"
                                 "data.csv missing or outside the frames' time span)")
        gt = Trajectory.from_matrices(t_gt, T_gt)
    else:
        t_frames = _read_frame_times(directory)
        gt = read_tum(directory / "groundtruth.txt")
    category = None
    meta_path = directory / "recording.yaml"
    if meta_path.is_file():
        try:
            meta = yaml.safe_load(meta_path.read_text(encoding="utf-8")) or {}
        except (yaml.YAMLError, UnicodeDecodeError) as exc:
            raise RecordingError(meta_path, f"not valid YAML: {yaml_problem(exc)}") from None
        scene = (meta.get("metadata") or {}).get("scene") if isinstance(meta, dict) else None
        category = scene.get("category") if isinstance(scene, dict) else None
    gt_len = metrics.path_length(gt.positions)
    n_gt = metrics.count_tracked(t_frames, gt.t_ns, round(max_diff_s * 1e9))
    info = SequenceInfo(
        name=directory.resolve().name,
        path=str(directory.resolve()),
        n_frames=int(t_frames.size),
        gt_fraction=n_gt / t_frames.size,
        static_camera=category == "staticcam" or gt_len < STATIC_GT_PATH_M,
        gt_path_length_m=gt_len,
        t_frames_ns=t_frames,
    )
    return info, gt
