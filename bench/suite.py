"""``edge-bench run CONFIG.yaml``: run methods over sequences N times each and report the metrics.

Config format (YAML; example in ``bench/suites/example.yaml``)::

    runs: 10                 # N runs per method and sequence         (CLI --runs)
    timeout_s: 900           # per run, seconds; a run over it is invalid (CLI --timeout)
    out: results             # results root                            (CLI --out)
    max_diff_s: 0.01         # optional: association, as evo
    min_poses: 3             # optional: fewer associated poses -> invalid ATE
    l_max_m: 0.10            # optional: success threshold
    tau: 0.10                # optional: penalty factor of the Penalized ATE
    tracking_margin: 0.15    # optional: success needs tracking rate >= r_gt - margin
    methods:                 # name -> command line (a string) or a mapping:
      edge-slam:
        command: "{python} -m edge.cli --replay {sequence} --trajectory {output}"
        align: se3           # se3 (stereo, default) | sim3 (monocular) | none
        vars: {mono: ""}     # optional extra placeholders for this method
    sequences:               # directories (globs allowed), relative to the current directory
      - recordings/easy_dragon
      - recordings/static*

Placeholders in a command: ``{sequence}`` (the sequence directory), ``{output}`` (the TUM file the
method must write), ``{run}`` (run index, 0-based, e.g. a seed), ``{name}`` (the sequence's name),
``{method}``, ``{python}`` (this interpreter) and the method's ``vars``; a ``vars`` placeholder
standing alone as a word expands to zero or more words. Write ``{{`` / ``}}`` for literal braces;
an unknown ``{word}`` is a config error. The command is split like a shell line and run without a
shell.

A sequence is a native recording (recordings/README.md): the ground truth is
``<seq>/groundtruth.txt``, the frame count and timestamps come from ``<seq>/frames.csv``, and the
camera is static when ``recording.yaml`` says ``metadata.scene.category: staticcam`` or the ground
truth's path length is below 1 cm. On a static-camera sequence every method's ATE uses SE(3)
(Sim(3) scale is undefined there).

A run is invalid (never fatal) when its command exits non-zero, times out, cannot start, or leaves
no readable trajectory, or when too few poses associate. Results go to
``<out>/<YYYY-mm-dd_HH-MM-SS>/`` (``<out>/latest`` links to it): ``results.md``, ``results.json``
(rewritten atomically after every run), ``plots/<seq>.png``, ``logs/<method>/<seq>/run<k>.*``,
``trajectories/<method>/<seq>/run<k>.txt`` and ``config.yaml`` (the config actually used).
"""

from __future__ import annotations

import argparse
import datetime as dt
import logging
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench import metrics, report
from bench.report import RunRecord, SequenceInfo
from bench.suite_config import Method, SuiteConfig, load_config, load_sequence
from edge.errors import EdgeError, InputError
from edge.trajectory import Trajectory, read_tum

log = logging.getLogger(__name__)


def execute(
    argv: list[str], stdout_path: Path, stderr_path: Path, timeout_s: float
) -> tuple[int | None, float, str | None]:
    """Run one command, output to the two files; ``(returncode, wall_s, failure reason or None)``.

    The command runs in its own process group, killed as a whole on timeout or Ctrl-C.
    """
    t0 = time.monotonic()
    with stdout_path.open("wb") as out, stderr_path.open("wb") as err:
        try:
            proc = subprocess.Popen(argv, stdout=out, stderr=err, start_new_session=True)
        except OSError as exc:
            return None, time.monotonic() - t0, f"cannot start {argv[0]!r}: {exc.strerror}"
        try:
            rc = proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            _kill_group(proc)
            return None, time.monotonic() - t0, f"timed out after {timeout_s:g} s"
        except BaseException:
            _kill_group(proc)
            raise
    wall = time.monotonic() - t0
    return rc, wall, (None if rc == 0 else f"exit status {rc}")


def _kill_group(proc: subprocess.Popen[bytes]) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        proc.kill()
    proc.wait()


def evaluate_run(
    record: RunRecord,
    *,
    seq: SequenceInfo,
    gt: Trajectory,
    trajectory: Path,
    align: str,
    params: dict[str, float],
) -> RunRecord:
    """Fill ``record``'s metrics from the trajectory a run left (``record.reason`` set = failed).

    Tracking rate and motion come from whatever readable trajectory the run left, even a failed
    one; the ATE only from a run that exited cleanly. Static-camera sequences use SE(3).
    """
    max_diff_ns = round(params["max_diff_s"] * 1e9)
    if not trajectory.is_file():
        record.reason = record.reason or "no trajectory written"
        return record
    try:
        est = read_tum(trajectory)
    except EdgeError as exc:
        record.reason = record.reason or str(exc)
        return record
    n_tracked = metrics.count_tracked(seq.t_frames_ns, est.t_ns, max_diff_ns)
    record.tracking_rate = metrics.tracking_rate(n_tracked, seq.n_frames)
    record.path_length_m = metrics.path_length(est.positions)
    record.max_displacement_m = metrics.max_displacement(est.positions)
    if record.reason is not None:
        return record
    try:
        res = metrics.ate_rmse(
            gt,
            est,
            align="se3" if seq.static_camera and align == "sim3" else align,
            max_diff_s=params["max_diff_s"],
            min_poses=int(params["min_poses"]),
        )
    except metrics.MetricError as exc:
        record.reason = f"{trajectory}: {exc}"
        return record
    record.ate_m = res.rmse_m
    record.n_matched = res.n_matched
    record.success = metrics.run_succeeds(
        res.rmse_m,
        record.tracking_rate,
        seq.gt_fraction,
        static_camera=seq.static_camera,
        max_displacement_m=record.max_displacement_m,
        l_max_m=params["l_max_m"],
        margin=params["tracking_margin"],
    )
    return record


def make_results_dir(root: Path) -> Path:
    """``root/<YYYY-mm-dd_HH-MM-SS>`` (``_2``, ``_3``... if taken), with ``root/latest`` to it."""
    root.mkdir(parents=True, exist_ok=True)
    stamp = dt.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    folder, k = root / stamp, 1
    while True:
        try:
            folder.mkdir()
            break
        except FileExistsError:
            k += 1
            folder = root / f"{stamp}_{k}"
    link, tmp = root / "latest", root / f".latest.{os.getpid()}"
    try:
        if tmp.is_symlink():
            tmp.unlink()
        os.symlink(folder.name, tmp)
        os.replace(tmp, link)
    except OSError as exc:
        log.warning("could not point %s at %s: %s", link, folder, exc)
    return folder


def _plot(
    folder: Path,
    seq: SequenceInfo,
    gt: Trajectory,
    runs: list[RunRecord],
    cfg: SuiteConfig,
) -> None:
    """One PNG per sequence: each method's run nearest its median ATE, aligned, over the GT.

    On a static camera the estimate is shifted so that its first pose is the ground truth's
    (no rotation): the plot then shows the fake motion that success is judged on.
    """
    estimates: dict[str, np.ndarray] = {}
    missing: list[str] = []
    for m in cfg.methods:
        valid = [r for r in runs if r.method == m.name and r.ate_m is not None]
        if not valid:
            missing.append(m.name)
            continue
        med = float(np.median([r.ate_m for r in valid if r.ate_m is not None]))
        best = min(valid, key=lambda r: abs((r.ate_m or 0.0) - med))
        est = read_tum(best.trajectory)
        if seq.static_camera:
            label = f"{m.name} (run {best.run}, max displacement {best.max_displacement_m:.4f} m)"
            estimates[label] = est.positions - est.positions[0] + gt.positions[0]
            continue
        res = metrics.ate_rmse(
            gt, est, m.align, cfg.params["max_diff_s"], int(cfg.params["min_poses"])
        )
        label = f"{m.name} (run {best.run}, ATE {res.rmse_m:.4f} m)"
        estimates[label] = res.alignment.apply(est.positions)
    (folder / "plots").mkdir(exist_ok=True)
    title = f"{seq.name}" + (" (static camera)" if seq.static_camera else "")
    report.plot_sequence(
        folder / "plots" / f"{seq.name}.png", title, gt.positions, estimates, missing
    )


def run_suite(cfg: SuiteConfig) -> Path:
    """Run every method on every sequence ``cfg.runs`` times; returns the results folder."""
    from tqdm import tqdm
    from tqdm.contrib.logging import logging_redirect_tqdm

    loaded = [load_sequence(p, cfg.params["max_diff_s"]) for p in cfg.sequences]
    names = [s.name for s, _ in loaded]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise InputError(None, f"two sequences share the name {sorted(dup)[0]!r}: rename one")
    folder = make_results_dir(cfg.out)
    report.write_text_atomic(folder / "config.yaml", cfg.to_yaml())
    seqs = [s for s, _ in loaded]
    methods = [m.name for m in cfg.methods]
    started = dt.datetime.now().isoformat(timespec="seconds")
    runs: list[RunRecord] = []

    def save(finished: str | None) -> None:
        data = report.results_json(
            seqs, methods, runs, cfg.params, started=started, finished=finished
        )
        report.write_json_atomic(folder / "results.json", data)
        table = report.build_table(seqs, methods, runs, cfg.params["tau"])
        md = report.render_markdown(
            seqs, methods, table, report.summarize(table, methods, runs), cfg.params
        )
        report.write_text_atomic(folder / "results.md", md)

    total = len(seqs) * len(cfg.methods) * cfg.runs
    save(None)
    with logging_redirect_tqdm(), tqdm(total=total, unit="run", file=sys.stderr) as bar:
        for seq, gt in loaded:
            for m in cfg.methods:
                for k in range(cfg.runs):
                    bar.set_description(f"{m.name} on {seq.name} #{k}")
                    runs.append(_one_run(folder, seq, gt, m, k=k, cfg=cfg))
                    if runs[-1].reason:
                        log.warning(
                            "%s on %s run %d invalid: %s", m.name, seq.name, k, runs[-1].reason
                        )
                    save(None)
                    bar.update(1)
            try:
                _plot(folder, seq, gt, [r for r in runs if r.sequence == seq.name], cfg)
            except EdgeError as exc:
                log.warning("no plot for %s: %s", seq.name, exc)
    save(dt.datetime.now().isoformat(timespec="seconds"))
    return folder


def _one_run(
    folder: Path, seq: SequenceInfo, gt: Trajectory, m: Method, *, k: int, cfg: SuiteConfig
) -> RunRecord:
    traj = folder / "trajectories" / m.name / seq.name / f"run{k}.txt"
    logs = folder / "logs" / m.name / seq.name
    traj.parent.mkdir(parents=True, exist_ok=True)
    logs.mkdir(parents=True, exist_ok=True)
    values = {
        "sequence": seq.path,
        "output": str(traj),
        "run": str(k),
        "name": seq.name,
        "method": m.name,
        "python": sys.executable,
    }
    argv = m.argv(values)
    out, err = logs / f"run{k}.stdout.txt", logs / f"run{k}.stderr.txt"
    log.debug("run: %s", shlex.join(argv))
    rc, wall, reason = execute(argv, out, err, cfg.timeout_s)
    if reason is not None and reason.startswith("exit status"):
        reason += _last_line(err)
    rec = RunRecord(
        m.name,
        seq.name,
        k,
        rc,
        wall,
        reason=reason,
        trajectory=str(traj),
        stdout=str(out),
        stderr=str(err),
    )
    return evaluate_run(rec, seq=seq, gt=gt, trajectory=traj, align=m.align, params=cfg.params)


def _last_line(path: Path) -> str:
    """``": <last non-empty line of the file>"`` (at most 160 characters), or ``""``."""
    try:
        lines = [x for x in path.read_text(errors="replace").splitlines() if x.strip()]
    except OSError:
        return ""
    return f": {lines[-1].strip()[:160]}" if lines else ""


def register(subparsers: Any) -> None:
    """Add the ``run`` subcommand to ``edge-bench``'s subparsers."""
    p = subparsers.add_parser(
        "run",
        help="run methods over sequences N times and report the paper's metrics",
        description="Run a suite (YAML config, see bench/suites/example.yaml) and write "
        "results.md, results.json and plots into a timestamped results folder.",
    )
    p.add_argument("config", type=Path, metavar="CONFIG.yaml", help="suite config")
    p.add_argument("--methods", nargs="+", metavar="NAME", help="only these methods")
    p.add_argument("--sequences", nargs="+", metavar="DIR", help="these sequences instead")
    p.add_argument("--runs", type=int, metavar="N", help="runs per method and sequence")
    p.add_argument("--out", type=Path, metavar="DIR", help="results root (default: results)")
    p.add_argument("--timeout", type=float, metavar="S", help="seconds per run")
    p.set_defaults(func=_cli)


def _cli(args: argparse.Namespace) -> int:
    cfg = load_config(
        args.config,
        methods=args.methods,
        sequences=args.sequences,
        runs=args.runs,
        out=args.out,
        timeout_s=args.timeout,
    )
    folder = run_suite(cfg)
    print((folder / "results.md").read_text(encoding="utf-8"), end="")
    print(f"results: {folder}")
    return 0
