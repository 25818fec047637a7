"""``--mask``: from the command line's words to a mask provider and the id it publishes.

    --mask model          the shipped network, models/dynamic.json (the default)
    --mask FILE.onnx      a network next to its manifest (FILE.json; NAME.int8.onnx -> NAME.json)
    --mask FILE.json      a manifest
    --mask none           no mask
    --mask gt             the recording's ground-truth masks
    --mask lk             the geometric baseline (rotation-compensated Lucas-Kanade flow)
    --mask DIR            a folder of <t_ns>.png masks

``--mask-margin PX`` grows the masks before keypoints are dropped (:mod:`edge.mask.margin`;
default for a network 20 px at 1280 wide with the stereo SLAM and none with the monocular one,
0 for the others).
``--mask-threshold P`` drops keypoints where a network's probability exceeds ``P``
(:mod:`edge.mask.drop_threshold`; default: the manifest's threshold).
``--mask-precision auto|fp32|int8`` picks the network's file (auto: a timed probe at start-up);
naming ``FILE.int8.onnx`` means int8. Every check (manifest, sha256, the graph's input and
output) happens here, before the first frame; a problem is one :class:`edge.errors.InputError`.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from edge.errors import InputError, ModelError
from edge.mask.base import MaskProvider, NullMask
from edge.mask.drop_threshold import check_threshold
from edge.mask.every import NETWORK_EVERY, EveryNthMask, check_every
from edge.mask.folder import FolderMask
from edge.mask.gt import GroundTruthMask
from edge.mask.lk import LucasKanadeMask
from edge.mask.manifest import DEFAULT_MANIFEST, load_manifest, manifest_path_for
from edge.mask.margin import (
    NETWORK_MARGIN_1280,
    NETWORK_MARGIN_MONO_1280,
    MarginMask,
    check_margin,
    margin_px,
)
from edge.mask.model import INT8_MIN_SPEEDUP, OnnxMask
from edge.native_tuning import usable_cores
from edge.types import RectifiedCamera

#: The repository root (where models/ lives in a source checkout or an editable install).
_REPO = Path(__file__).resolve().parents[2]


def add_mask_arguments(p: argparse.ArgumentParser) -> None:
    """``--mask``, ``--mask-precision``, ``--mask-threads``."""
    p.add_argument("--mask", default="model", metavar="model|FILE.onnx|none|gt|lk|DIR",
                   help="dynamic-pixel masks; keypoints on dynamic pixels are dropped before "
                        "stereo matching. model (default): the shipped network "
                        "models/dynamic.json; FILE.onnx: a network with its manifest; none; "
                        "gt: the recording's ground truth; lk: the optical-flow baseline; DIR: "
                        "a folder of <t_ns>.png (non-zero = dynamic)")
    p.add_argument("--mask-precision", default="auto", choices=("auto", "fp32", "int8"),
                   help="network precision; auto times both at start-up and keeps int8 "
                        f"only where it is at least {INT8_MIN_SPEEDUP:g}x faster (default "
                        "%(default)s)")
    p.add_argument("--mask-margin", type=float, default=None, metavar="PX",
                   help="grow the mask by PX pixels (at 1280 px wide, scaled with the image) "
                        "before dropping keypoints: corners on the object's outline move with "
                        f"it (default for a network {NETWORK_MARGIN_1280:g}, or "
                        f"{NETWORK_MARGIN_MONO_1280:g} with --mono; 0 for gt, lk and DIR)")
    p.add_argument("--mask-threshold", default=None, metavar="P|model",
                   help="a network's probability above which a keypoint is dropped (default "
                        "model: the manifest's threshold). Lower keeps more of a moving object's "
                        "outline out of the map and drops more static corners next to it: 0.2 "
                        "suits a camera that stands still")
    p.add_argument("--mask-every", type=int, default=None, metavar="N",
                   help="compute the mask on every N-th frame and reuse it in between (a "
                        "network's cost divided by N; the object moves a few pixels per frame, "
                        f"less than the margin; default {NETWORK_EVERY} for a network, 1 for "
                        "gt, lk and DIR)")
    p.add_argument("--mask-threads", type=int, default=None, metavar="N",
                   help="ONNX Runtime threads (default: half the CPU cores, at least 1)")


@dataclass(frozen=True)
class MaskChoice:
    """The provider, the id that travels in mask/status messages, and a line for the summary."""

    provider: MaskProvider
    model_id: str
    label: str


def default_manifest() -> Path:
    """``models/dynamic.json`` in the current directory if there, else in the repository."""
    return DEFAULT_MANIFEST if DEFAULT_MANIFEST.is_file() else _REPO / DEFAULT_MANIFEST


def _network(manifest: Path, precision: str, threads: int, named: Path | None,
             threshold: float | None) -> MaskChoice:
    m = load_manifest(manifest)
    if named is not None:
        match = [p for p, f in m.files.items() if f.path == named.resolve()]
        if not match:
            raise ModelError(named, f"is not a network listed in its manifest {manifest}")
        if precision == "auto":
            precision = match[0]
        elif precision != match[0]:
            raise ModelError(named, f"is the {match[0]} network; --mask-precision says "
                                    f"{precision} (give the other file or drop the option)")
    net = OnnxMask(m, precision=precision, threads=threads, threshold=threshold)
    probe = ", ".join(f"{p} {ms:.2f} ms" for p, ms in net.probe_ms.items())
    how = "timed probe" if precision == "auto" else "forced"
    return MaskChoice(net, net.model_id,
                      f"model {net.model_id} ({net.precision}, {how}: {probe}; input "
                      f"{m.width}x{m.height}, {net.threads} thread(s)), dynamic where p > "
                      f"{net.threshold:g}")


def open_mask(spec: str, *, recording: Path | None, camera: RectifiedCamera,
              precision: str = "auto", threads: int | None = None,
              margin: float | None = None, every: int | None = None,
              mono: bool = False, threshold: float | None = None) -> MaskChoice:
    """The provider ``--mask spec`` names (see the module docstring), its masks grown by
    ``margin`` px at 1280 wide and computed on every ``every``-th frame
    (:mod:`edge.mask.every`), a network's pixels dynamic where its probability exceeds
    ``threshold`` (None: the manifest's own); ``margin`` None: the default of its kind (a
    network's: for the monocular SLAM if ``mono``, else for the stereo one).

    Raises:
        InputError: (or a subclass) for anything unusable, in one line naming what to do.
    """
    if margin is not None:
        check_margin(margin)  # before the model is loaded, and also for --mask none
    if every is not None:
        check_every(every)
    if threshold is not None:
        check_threshold(threshold)
    opened = _open_mask(spec, recording=recording, camera=camera, precision=precision,
                        threads=threads, threshold=threshold)
    if threshold is not None and not isinstance(opened.provider, OnnxMask):
        raise InputError(None, f"--mask-threshold applies to a network's probability; --mask "
                               f"{spec} gives masks that have none")
    if every is None:
        every = NETWORK_EVERY if isinstance(opened.provider, OnnxMask) else 1
    choice = _with_margin(opened, margin, camera, mono)
    if every == 1 or isinstance(choice.provider, NullMask):
        return choice
    return MaskChoice(EveryNthMask(choice.provider, every), choice.model_id,
                      f"{choice.label}, computed every {every} frames")


def _with_margin(choice: MaskChoice, margin: float | None, camera: RectifiedCamera,
                 mono: bool) -> MaskChoice:
    network = NETWORK_MARGIN_MONO_1280 if mono else NETWORK_MARGIN_1280
    px = margin if margin is not None else (
        network if isinstance(choice.provider, OnnxMask) else 0.0)
    if px == 0 or isinstance(choice.provider, NullMask):
        return choice
    return MaskChoice(MarginMask(choice.provider, px), choice.model_id,
                      f"{choice.label}, margin {margin_px(px, camera.width)} px "
                      f"({px:g} at 1280 wide)")


def _open_mask(spec: str, *, recording: Path | None, camera: RectifiedCamera,
               precision: str, threads: int | None, threshold: float | None) -> MaskChoice:
    n_threads = threads if threads is not None else max(1, usable_cores() // 2)
    if n_threads < 1:
        raise InputError(None, f"--mask-threads must be at least 1, got {n_threads}")
    if spec == "model":
        manifest = default_manifest()
        if not manifest.is_file():
            raise ModelError(manifest, "the shipped mask model is not here: train it "
                             "(edge-train, see docs/mask_model.md) so that models/dynamic.json "
                             "exists, or choose another --mask (none, gt, lk, FILE.onnx, DIR)")
        return _network(manifest, precision, n_threads, None, threshold)
    if spec == "none":
        return MaskChoice(NullMask(), "none", "none")
    if spec == "gt":
        if recording is None:
            raise InputError(None, "--mask gt needs --replay (a live camera has no ground truth)")
        return MaskChoice(GroundTruthMask(recording), "gt", "ground truth (the recording's)")
    if spec == "lk":
        lk = LucasKanadeMask(camera)
        return MaskChoice(lk, "lk", f"lk (rotation-compensated Lucas-Kanade flow, residual > "
                                    f"{lk.threshold_px:g} px, grid {lk.grid_px} px)")
    path = Path(spec)
    if spec.endswith(".onnx"):
        if not path.is_file():
            raise ModelError(path, "--mask: the network file does not exist")
        return _network(manifest_path_for(path), precision, n_threads, path, threshold)
    if spec.endswith(".json"):
        return _network(path, precision, n_threads, None, threshold)
    if not path.is_dir():
        raise InputError(path, "--mask: not model, none, gt, lk, a .onnx/.json model or an "
                               "existing folder of masks")
    return MaskChoice(FolderMask(path), f"dir:{path.name}", f"folder {path}")
