"""``edge-bench synth``: render synthetic Consensus-Inversion scenes into native recordings.

    edge-bench synth SCENE --out DIR [--preset 752x480] [--frames N] [--rate HZ] [--seed S]
    edge-bench synth --list
    edge-bench synth --samples [--out recordings]      # regenerate + check the committed samples
    edge-bench synth --make-samples [--out recordings] # maintainers: render them, write manifest
    edge-bench synth --long [--cache cache/long]       # the long suite of the paper's tables
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tqdm import tqdm

from bench.scenes import samples
from bench.scenes.catalog import PRESETS, SCENE_NAMES, SceneParams
from bench.scenes.long_suite import DEFAULT_CACHE, render_long_suite
from bench.scenes.record import DEFAULT_JPEG_QUALITY, write_recording
from edge.errors import InputError

DESCRIPTIONS = {
    "static": "a static book close to the camera, the camera moves (GT mask all zero)",
    "easy": "the object moves but covers a small part of the image",
    "hard": "the object is close, covers most features, and moves: consensus inversion",
    "veryhard": "the object is taken up and moves rigidly with the camera, very close",
    "staticcam": "the camera never moves; a close object starts moving",
}


def register(subparsers: Any) -> None:
    """Add the ``synth`` subcommand to ``edge-bench``'s subparsers."""
    defaults = SceneParams("static_book")
    p = subparsers.add_parser(
        "synth",
        help="render a synthetic stereo scene with ground truth into a recording",
        description="Render a synthetic Consensus-Inversion scene (rectified stereo, GT poses "
        "and GT dynamic masks) into a native recording. The same parameters and seed always "
        "give the same bytes.",
    )
    p.add_argument("scene", nargs="?", help="scene name, e.g. hard_dragon (see --list)")
    p.add_argument("--out", type=Path, help="output recording folder (with --samples: the "
                   "folder holding the samples, default: the manifest's folder)")
    p.add_argument("--preset", default=defaults.preset, choices=sorted(PRESETS),
                   help="image size and intrinsics (default %(default)s)")
    p.add_argument("--frames", type=int, default=samples.SAMPLE_FRAMES,
                   help="number of frames (default %(default)s)")
    p.add_argument("--rate", type=float, default=samples.SAMPLE_RATE_HZ,
                   help="frame rate in Hz (default %(default)s)")
    p.add_argument("--seed", type=int, default=defaults.seed, help="random seed (default 0)")
    p.add_argument("--baseline", type=float, default=defaults.baseline_m,
                   help="stereo baseline in metres (default %(default)s, like a MYNT EYE D1000)")
    p.add_argument("--fx", type=float, default=None,
                   help="focal length in pixels (fx = fy; default: the preset's)")
    p.add_argument("--noise", type=float, default=defaults.noise_sigma,
                   help="sensor noise sigma in grey levels (default %(default)s)")
    p.add_argument("--encoding", default="jpeg", choices=("jpeg", "png", "gray8", "yuyv"),
                   help="frame encoding of the recording (default %(default)s)")
    p.add_argument("--quality", type=int, default=DEFAULT_JPEG_QUALITY,
                   help="JPEG quality (default %(default)s)")
    p.add_argument("--overwrite", action="store_true", help="replace a recording in --out")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--list", action="store_true", help="list the scenes and presets")
    mode.add_argument("--samples", action="store_true",
                      help="regenerate every committed sample from its manifest and check sha256")
    mode.add_argument("--make-samples", action="store_true",
                      help="render the default sample set into --out and write samples.yaml")
    mode.add_argument("--long", action="store_true",
                      help="render the long sequences of bench/suites/long_*.yaml into --cache "
                           "(those missing; 300-600 frames, 752x480 and 1280x720)")
    p.add_argument("--cache", type=Path, default=DEFAULT_CACHE,
                   help="folder of the long sequences (default %(default)s)")
    p.add_argument("--manifest", type=Path, default=Path("recordings/samples.yaml"),
                   help="samples manifest for --samples (default %(default)s)")
    p.set_defaults(func=run)


def _progress(label: str, total: int) -> Callable[[int], None]:
    bar = tqdm(total=total, desc=label, unit="frame", leave=True, file=sys.stderr)

    def on_frame(index: int) -> None:
        bar.update(1)
        if index == total - 1:
            bar.close()

    return on_frame


def _list() -> int:
    print("scenes (name = <category>_<object>):")
    for name in SCENE_NAMES:
        print(f"  {name:22s} {DESCRIPTIONS[name.split('_', 1)[0]]}")
    print("presets:")
    for key, preset in PRESETS.items():
        print(f"  {key:10s} fx {preset.fx:g}  {preset.note}")
    return 0


def run(args: argparse.Namespace) -> int:
    """Entry point of ``edge-bench synth``; returns the exit status."""
    if args.list:
        return _list()
    if args.samples:
        out = args.out if args.out is not None else args.manifest.parent
        problems = samples.regenerate(args.manifest, out, progress=_progress)
        if problems:
            for line in problems:
                print(f"edge-bench synth: {line}", file=sys.stderr)
            print(f"edge-bench synth: {len(problems)} file(s) differ from {args.manifest}",
                  file=sys.stderr)
            return 1
        n = len(samples.read_manifest(args.manifest))
        print(f"all {n} samples in {out} regenerated bit for bit (sha256 match {args.manifest})")
        return 0
    if args.long:
        done = render_long_suite(args.cache, progress=_progress)
        for folder, new in done:
            print(f"{'rendered' if new else 'present '} {folder}")
        return 0
    if args.make_samples:
        out = args.out if args.out is not None else Path("recordings")
        made = samples.make_samples(out, samples.default_samples(), jpeg_quality=args.quality,
                                    progress=_progress)
        total = sum(sum(s.sizes.values()) for s in made)
        print(f"wrote {len(made)} samples ({total / 1e6:.1f} MB) and {out / 'samples.yaml'}")
        return 0
    if args.scene is None:
        raise InputError(None, "give a SCENE (see edge-bench synth --list), or --samples")
    if args.out is None:
        raise InputError(None, "--out DIR is required to render a scene")
    params = SceneParams(
        name=args.scene,
        preset=args.preset,
        frames=args.frames,
        rate_hz=args.rate,
        seed=args.seed,
        baseline_m=args.baseline,
        fx=args.fx,
        noise_sigma=args.noise,
    )
    params.check()
    write_recording(params, args.out, encoding=args.encoding, jpeg_quality=args.quality,
                    overwrite=args.overwrite, on_frame=_progress(params.name, params.frames))
    print(f"wrote {args.out} ({params.frames} frames of {params.name}, {params.preset})")
    return 0
