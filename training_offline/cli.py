"""``edge-train REC [REC ...] --out models/NAME.onnx``: the offline trainer.

From one monocular recording per dynamic object (the object first still, then moving) to a
quantised ONNX mask network and its manifest (docs/mask_model.md), with no manual labels:
harvest the SLAM's outliers over ``--runs`` runs, find the windows whose outlier score drops,
refine them into masks, propagate the masks over each recording, train, export. Every step's
files are in ``--work`` (default ``work/NAME``) and reused on a rerun when their inputs did not
change.

After the export, and only then, recordings that carry ground-truth masks are used to *measure*
each step and the network (``bench.trainer_eval``); the figures go into the manifest. The
training itself never reads ground truth.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path
from typing import Any

from edge.cli_util import run_with_error_boundary, setup_logging
from edge.errors import InputError

PROG = "edge-train"
log = logging.getLogger(__name__)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Offline trainer: SLAM outliers -> dynamic-object masks -> ONNX network "
                    "(fp32 + int8) and manifest. One recording per dynamic object.")
    p.add_argument("recordings", nargs="+", type=Path, metavar="REC",
                   help="native recordings or EuRoC folders, one per dynamic object")
    p.add_argument("--out", type=Path, required=True, metavar="models/NAME.onnx",
                   help="the fp32 model; NAME.int8.onnx and NAME.json are written beside it")
    p.add_argument("--runs", type=int, default=5, metavar="N",
                   help="SLAM runs per recording whose labels are merged (default 5)")
    p.add_argument("--jobs", type=int, default=0, metavar="N",
                   help="SLAM runs at once (default: the number of CPU cores)")
    p.add_argument("--work", type=Path, metavar="DIR",
                   help="work folder holding every step's outputs (default work/NAME)")
    p.add_argument("--procedure", choices=["union", "superimpose"], default="union",
                   help="union: one net on all recordings' propagated masks (default); "
                        "superimpose: one net per object, their masks superimposed, a final "
                        "net on them (the paper)")
    p.add_argument("--steps", type=int, metavar="N",
                   help="training steps of the final network (default 700)")
    p.add_argument("--steps-per-object", type=int, metavar="N",
                   help="training steps of each per-object network of --procedure "
                        "superimpose (default 300)")
    p.add_argument("--seed", type=int, default=0, metavar="N",
                   help="the networks' training seed (default 0); the training varies with "
                        "it (BENCHMARKS.md): a rerun with another seed trains again and reuses "
                        "the finished mask steps")
    p.add_argument("--final-dynamic-weight", type=float, default=2.0, metavar="W",
                   help="loss weight of the dynamic class in the final network (default 2): "
                        "4 was steadier across seeds when several objects are superimposed, "
                        "with more false positives (BENCHMARKS.md)")
    p.add_argument("--device", choices=["cpu", "cuda"], default="cpu",
                   help="where to train (default cpu)")
    p.add_argument("--pyramid-levels", type=int, default=3, metavar="N",
                   help="the exported network also runs on the image halved N-1 times and "
                        "keeps the most probable: objects closer, so larger, than in the "
                        "training recordings are found (default 3: up to 4x; 1: off)")
    p.add_argument("--distractors", type=float, default=0.0, metavar="P",
                   help="paste procedural static shapes into this share of the training crops "
                        "(0..1; default 0): fewer false positives on static things the "
                        "recordings never showed, less recall on unseen views of the objects")
    p.add_argument("--enlarge", type=float, default=0.5, metavar="P",
                   help="paste the recording's own object, magnified, into this share of the "
                        "final network's training crops (0..1; default 0.5; 0: off): objects "
                        "met closer than the recordings showed them are found")
    p.add_argument("--no-int8", action="store_true", help="skip the int8 model")
    p.add_argument("--evaluate", type=Path, nargs="*", default=[], metavar="REC",
                   help="recordings with ground-truth masks the network never saw, measured "
                        "after the export (IoU, false-positive area) into the manifest")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    return p


def check_out(out: Path) -> str:
    """The model's NAME; one clear error for an unusable ``--out``."""
    if out.suffix != ".onnx" or out.name.endswith(".int8.onnx"):
        raise InputError(out, "--out must name the fp32 model file, NAME.onnx")
    if out.is_dir():
        raise InputError(out, "--out is a folder; give the model file, NAME.onnx")
    parent = out.parent if str(out.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        probe = parent / f".{out.stem}.write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise InputError(parent, f"--out: cannot write here ({e.strerror})") from None
    return out.stem


def check_pyramid(levels: int, width: int, height: int) -> None:
    """One clear error when the network's input cannot be halved ``levels - 1`` times."""
    from training_offline.model import pyramid_divisor

    if levels < 1:
        raise InputError(None, f"--pyramid-levels must be at least 1, got {levels}")
    d = pyramid_divisor(levels)
    if width % d or height % d:
        raise InputError(None, f"--pyramid-levels {levels}: the network's input {width}x{height}"
                               f" must be a multiple of {d} for that many levels")


def check_recordings(recs: list[Path]) -> None:
    from edge.sources.replay import replay_kind

    for r in recs:
        replay_kind(r)  # one clear RecordingError when it is not a recording


class Bars:
    """One tqdm bar per (step, recording), closed when it completes."""

    def __init__(self) -> None:
        self._bars: dict[tuple[str, str], Any] = {}

    def __call__(self, step: str, rec: str, done: int, total: int) -> None:
        from tqdm import tqdm

        key = (step, rec)
        bar = self._bars.get(key)
        if bar is None:
            bar = tqdm(total=total, desc=f"{step} {rec}".strip(), unit="", leave=True,
                       file=sys.stderr, mininterval=0.5)
            self._bars[key] = bar
        bar.total = total
        bar.n = done
        bar.refresh()
        if done >= total:
            bar.close()

    def close(self) -> None:
        for b in self._bars.values():
            b.close()


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from training_offline.pipeline import (
        TrainerConfig,
    )

    name = check_out(args.out)
    check_recordings(args.recordings)
    check_recordings(args.evaluate)
    if args.runs < 1:
        raise InputError(None, f"--runs must be at least 1, got {args.runs}")
    if not 0.0 <= args.distractors <= 1.0:
        raise InputError(None, f"--distractors must be a share from 0 to 1, got "
                               f"{args.distractors}")
    if not 0.0 <= args.enlarge <= 1.0:
        raise InputError(None, f"--enlarge must be a share from 0 to 1, got {args.enlarge}")
    if args.seed < 0:
        raise InputError(None, f"--seed must be a whole number >= 0, got {args.seed}")
    if not args.final_dynamic_weight > 0:
        raise InputError(None, f"--final-dynamic-weight must be > 0, got "
                               f"{args.final_dynamic_weight}")
    cfg = TrainerConfig(runs=args.runs, jobs=args.jobs, procedure=args.procedure,
                        device=args.device, int8=not args.no_int8, seed=args.seed,
                        pyramid_levels=args.pyramid_levels, distractors=args.distractors,
                        enlarge=args.enlarge,
                        final_dynamic_weight=args.final_dynamic_weight)
    check_pyramid(cfg.pyramid_levels, cfg.input_w, cfg.input_h)
    if args.steps is not None:
        cfg = dataclasses.replace(cfg, steps_final=max(1, args.steps))
    if args.steps_per_object is not None:
        cfg = dataclasses.replace(cfg, steps_per_object=max(1, args.steps_per_object))
    work = args.work or Path("work") / name
    work.mkdir(parents=True, exist_ok=True)
    bars = Bars()
    t0 = time.perf_counter()
    from training_offline.workdir import WorkLock

    with WorkLock(work):
        return _train(args, cfg, name, work, bars, t0)


def _train(args: argparse.Namespace, cfg: Any, name: str, work: Path, bars: Bars,
           t0: float) -> int:
    from training_offline.pipeline import TrainerError, masks_for_recording, unique_names

    try:
        results, keys, skipped = [], [], []
        for rec, rname in zip(args.recordings, unique_names(args.recordings), strict=True):
            try:
                res, key = masks_for_recording(rec, rname, work, cfg, bars)
            except TrainerError as e:
                if len(args.recordings) == 1:
                    raise
                # one recording that teaches nothing does not spoil the others: say so, go on
                print(f"{PROG}: warning: {e} (skipped)", file=sys.stderr)
                skipped.append(str(rec))
                continue
            results.append(res)
            keys.append(key)
        if not results:
            raise TrainerError(f"none of the {len(args.recordings)} recordings gave a mask "
                               "(see the warnings above)")
        t_masks = time.perf_counter() - t0
        from training_offline.fit import fit

        net, info = fit(results, keys, cfg, work, bars)
        t_train = time.perf_counter() - t0 - t_masks
        from training_offline.publish import publish_model

        info = {**info, "skipped_recordings": skipped}
        manifest = publish_model(net, cfg, name, args.out, results, info, args.evaluate, work,
                                 argv=sys.argv, seconds={"masks": t_masks, "train": t_train})
    finally:
        bars.close()
    total = time.perf_counter() - t0
    print(f"trained {manifest['model_id']} from {len(results)} recording(s) in {total:.0f} s "
          f"(work folder {work})")
    for r in results:
        s = r.summary
        print(f"  {r.name}: {s['windows_fired']} dynamic windows, {s['events']} event(s), "
              f"{len(s['anchor_frames'])} refined frames, masks on {s['masked_frames']} / "
              f"{s['frames']} frames")
    lat = manifest["latency_ms"]
    files = manifest["files"]
    print(f"  wrote {args.out} ({files['fp32']['bytes'] / 1e6:.2f} MB, {lat['fp32']:.2f} ms)"
          + (f", {args.out.with_suffix('.int8.onnx')} ({files['int8']['bytes'] / 1e6:.2f} MB, "
             f"{lat['int8']:.2f} ms)" if "int8" in files else "")
          + f" and {args.out.with_suffix('.json')}")
    ev = manifest["metrics"].get("evaluation")
    if ev:
        def num(v: float | None) -> str:
            return "-" if v is None else f"{v:.3f}"

        for rname, m in ev.items():
            print(f"  {rname}: IoU {num(m.get('iou_fp32'))} (int8 {num(m.get('iou_int8'))}), "
                  f"false-positive area {100 * (m.get('fp_area_fp32') or 0.0):.2f} %")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    return run_with_error_boundary(lambda: run(args), PROG)


if __name__ == "__main__":
    sys.exit(main())
