"""The results of a suite: per-run records, the per-sequence table, Markdown, JSON and plots.

The table has the paper's shape: one row per sequence, for every method its ATE RMSE (median over
its valid runs, metres), tracking rate (median over all runs), Penalized ATE RMSE and Success
Rate (fraction of its runs that succeeded), and a summary row: mean ATE over the sequences where
it is known, mean tracking rate, mean Penalized ATE (when known on every sequence) and the success
rate over all runs. Static-camera sequences get a second table of the estimate's path length and
largest displacement, which is what "no fake motion" is judged on (see
:func:`bench.metrics.run_succeeds`).
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bench.metrics import TAU, median_or_none, penalized_ates, success_rate
from edge.errors import EdgeError

log = logging.getLogger(__name__)

RESULTS_FORMAT = "edge.bench.results/1"


@dataclass(frozen=True)
class SequenceInfo:
    """A sequence of the suite: its directory, frame count and what its ground truth says.

    ``gt_fraction`` is r_gt, the fraction of the frames that have a ground-truth pose;
    ``t_frames_ns`` ``(n_frames,)`` int64 are the frames' timestamps (not written to JSON).
    """

    name: str
    path: str
    n_frames: int
    gt_fraction: float
    static_camera: bool
    gt_path_length_m: float
    t_frames_ns: NDArray[np.int64] = field(repr=False, compare=False)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        del d["t_frames_ns"]
        return d


@dataclass
class RunRecord:
    """One run of one method on one sequence; ``ate_m`` is ``None`` when the run is invalid."""

    method: str
    sequence: str
    run: int
    returncode: int | None
    wall_s: float
    ate_m: float | None = None
    reason: str | None = None
    n_matched: int = 0
    tracking_rate: float = 0.0
    path_length_m: float | None = None
    max_displacement_m: float | None = None
    success: bool = False
    trajectory: str = ""
    stdout: str = ""
    stderr: str = ""


@dataclass(frozen=True)
class Cell:
    """The table entry of one method on one sequence (or the summary when ``sequence == ''``)."""

    ate_m: float | None
    n_valid: int
    n_runs: int
    tracking_rate: float | None
    penalized_ate_m: float | None
    success_rate: float | None
    path_length_m: float | None = None
    max_displacement_m: float | None = None


Table = dict[str, dict[str, Cell]]


def build_table(
    sequences: Sequence[SequenceInfo],
    methods: Sequence[str],
    runs: Sequence[RunRecord],
    tau: float = TAU,
) -> Table:
    """``table[sequence][method]`` from the runs so far (methods without runs get empty cells)."""
    table: Table = {}
    for seq in sequences:
        here = [r for r in runs if r.sequence == seq.name]
        by_method = {m: [r for r in here if r.method == m] for m in methods}
        penalized = penalized_ates({m: [r.ate_m for r in rs] for m, rs in by_method.items()}, tau)
        row: dict[str, Cell] = {}
        for m, rs in by_method.items():
            row[m] = Cell(
                ate_m=median_or_none([r.ate_m for r in rs]),
                n_valid=sum(r.ate_m is not None for r in rs),
                n_runs=len(rs),
                tracking_rate=median_or_none([r.tracking_rate for r in rs]),
                penalized_ate_m=penalized[m],
                success_rate=success_rate([r.success for r in rs]),
                path_length_m=median_or_none([r.path_length_m for r in rs]),
                max_displacement_m=median_or_none([r.max_displacement_m for r in rs]),
            )
        table[seq.name] = row
    return table


def summarize(table: Table, methods: Sequence[str], runs: Sequence[RunRecord]) -> dict[str, Cell]:
    """The summary row: means over sequences, success over all runs (see the module docstring)."""
    out: dict[str, Cell] = {}
    for m in methods:
        cells = [row[m] for row in table.values()]
        ates = [c.ate_m for c in cells if c.ate_m is not None]
        rates = [c.tracking_rate for c in cells if c.tracking_rate is not None]
        pens = [c.penalized_ate_m for c in cells]
        out[m] = Cell(
            ate_m=float(np.mean(ates)) if ates else None,
            n_valid=len(ates),
            n_runs=len(cells),
            tracking_rate=float(np.mean(rates)) if rates else None,
            penalized_ate_m=(
                float(np.mean([p for p in pens if p is not None]))
                if pens and all(p is not None for p in pens)
                else None
            ),
            success_rate=success_rate([r.success for r in runs if r.method == m]),
        )
    return out


def _m(v: float | None) -> str:
    return "—" if v is None else f"{v:.4f}"


def _pct(v: float | None) -> str:
    return "—" if v is None else f"{100.0 * v:.1f}%"


def render_markdown(
    sequences: Sequence[SequenceInfo],
    methods: Sequence[str],
    table: Table,
    summary: Mapping[str, Cell],
    params: Mapping[str, Any],
) -> str:
    """The ``results.md`` text: the main table, the static-camera table, the parameters."""
    lines = [
        "# edge-bench results",
        "",
        "ATE RMSE and Penalized ATE RMSE in metres (median over runs; `(k/N)`: only k of N runs "
        "gave an ATE), TR = tracking rate (median), SR = success rate (fraction of runs). "
        f"l_max = {params['l_max_m']} m, tau = {params['tau']}, "
        f"tracking margin = {params['tracking_margin']}, max_diff = {params['max_diff_s']} s.",
        "",
    ]
    header = ["Sequence", "r_gt"]
    for m in methods:
        header += [f"{m} ATE", f"{m} TR", f"{m} P-ATE", f"{m} SR"]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for seq in sequences:
        row = [seq.name + (" (static cam)" if seq.static_camera else ""), _pct(seq.gt_fraction)]
        for m in methods:
            c = table[seq.name][m]
            ate = _m(c.ate_m)
            if c.n_valid < c.n_runs:
                ate += f" ({c.n_valid}/{c.n_runs})"
            row += [ate, _pct(c.tracking_rate), _m(c.penalized_ate_m), _pct(c.success_rate)]
        lines.append("| " + " | ".join(row) + " |")
    row = ["**summary**", ""]
    for m in methods:
        s = summary[m]
        ate = _m(s.ate_m) + ("" if s.n_valid == s.n_runs else f" ({s.n_valid}/{s.n_runs} seq)")
        row += [ate, _pct(s.tracking_rate), _m(s.penalized_ate_m), _pct(s.success_rate)]
    lines.append("| " + " | ".join(row) + " |")
    static = [s for s in sequences if s.static_camera]
    if static:
        lines += [
            "",
            "## Static-camera sequences: motion of the estimate (median over runs, metres)",
            "",
            "Success there means no fake motion: largest displacement from the first pose "
            f"< {params['l_max_m']} m.",
            "",
            "| Sequence | "
            + " | ".join(f"{m} path length | {m} max displacement" for m in methods)
            + " |",
            "|---|" + "---|---|" * len(methods),
        ]
        for seq in static:
            cells = [table[seq.name][m] for m in methods]
            lines.append(
                f"| {seq.name} | "
                + " | ".join(f"{_m(c.path_length_m)} | {_m(c.max_displacement_m)}" for c in cells)
                + " |"
            )
    return "\n".join(lines) + "\n"


def results_json(
    sequences: Sequence[SequenceInfo],
    methods: Sequence[str],
    runs: Sequence[RunRecord],
    params: Mapping[str, Any],
    *,
    started: str,
    finished: str | None,
) -> dict[str, Any]:
    """Everything in ``results.json``: parameters, sequences, every run, the table, the summary."""
    table = build_table(sequences, methods, runs, float(params["tau"]))
    summary = summarize(table, methods, runs)
    return {
        "format": RESULTS_FORMAT,
        "started": started,
        "finished": finished,
        "params": dict(params),
        "methods": list(methods),
        "sequences": [s.to_json() for s in sequences],
        "runs": [asdict(r) for r in runs],
        "table": {s: {m: asdict(c) for m, c in row.items()} for s, row in table.items()},
        "summary": {m: asdict(c) for m, c in summary.items()},
    }


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file and a rename (never a half-written file)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def write_json_atomic(path: Path, data: Mapping[str, Any]) -> None:
    write_text_atomic(path, json.dumps(data, indent=2, allow_nan=False) + "\n")


def plot_sequence(
    path: Path,
    title: str,
    gt_positions: NDArray[np.float64],
    estimates: Mapping[str, NDArray[np.float64]],
    missing: Sequence[str] = (),
) -> None:
    """Top-down plot (x right, z forward, camera convention) of the ground truth and estimates.

    ``gt_positions`` ``(n, 3)``; ``estimates`` maps a label to ``(m, 3)`` positions already
    aligned onto the ground truth; ``missing`` names methods with no valid run (listed in the
    legend). Written as PNG via a temporary file and a rename.
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise EdgeError(f"plotting needs matplotlib (pip install edge-slam[bench]): {exc}") from exc
    fig = Figure(figsize=(6.4, 5.6), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    gt = np.asarray(gt_positions).reshape(-1, 3)
    ax.plot(gt[:, 0], gt[:, 2], "k--", lw=1.5, label="ground truth", zorder=3)
    if len(gt):
        ax.plot(gt[:1, 0], gt[:1, 2], "ko", ms=5, zorder=3)
    for label, pos in estimates.items():
        p = np.asarray(pos).reshape(-1, 3)
        ax.plot(p[:, 0], p[:, 2], lw=1.2, label=label, zorder=2)
    for name in missing:
        ax.plot([], [], " ", label=f"{name}: no valid run")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_title(title)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, format="png")
    os.replace(tmp, path)
