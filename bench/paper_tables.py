"""The paper's tables from ``edge-bench run`` results (one results.json per mode).

    python -m bench.paper_tables stereo=results/A/results.json mono=results/B/results.json

A mode may be given several times (suites run in parts over different sequences): its results
are merged (sequences, runs and table rows; each sequence must be in one part only).

Prints, in the shape of the paper's tables (methods as rows, modes as columns):

1. **Penalized ATE RMSE** (m): the mean over the sequences with a moving camera of each
   sequence's Penalized ATE (the median ATE over runs; a method with no valid run gets
   ``(1 + tau)`` times the worst other ATE);
2. **Success Rate**: the fraction of those sequences a method processes successfully (its
   median ATE is known and below l_max, its tracking rate at least r_gt - margin), counted per
   run and averaged;
3. **False starts** on the static-camera sequences: a monocular SLAM must not initialise when
   the camera never moves (any trajectory it makes is fake), so a run that produced poses is a
   false start; a stereo SLAM always initialises, so its false start is fake motion: a largest
   displacement from the first pose of l_max or more.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any


def _load(path: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(path.read_text())
    return data


def merge(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """One results object from parts over disjoint sequences (the first part's params)."""
    out: dict[str, Any] = {"methods": [], "params": parts[0]["params"], "sequences": [],
                           "table": {}, "runs": []}
    for part in parts:
        out["methods"] += [m for m in part["methods"] if m not in out["methods"]]
        for seq in part["sequences"]:
            if seq["name"] in out["table"]:
                raise ValueError(f"sequence {seq['name']} is in two parts")
            out["sequences"].append(seq)
            out["table"][seq["name"]] = part["table"][seq["name"]]
        out["runs"] += part["runs"]
    return out


def _dynamic(res: dict[str, Any]) -> list[str]:
    return [s["name"] for s in res["sequences"] if not s.get("static_camera")]


def _static(res: dict[str, Any]) -> list[str]:
    return [s["name"] for s in res["sequences"] if s.get("static_camera")]


def penalized_ate(res: dict[str, Any], method: str) -> float | None:
    """Mean Penalized ATE over the moving-camera sequences (None if any is unknown)."""
    vals = [res["table"][s][method]["penalized_ate_m"] for s in _dynamic(res)]
    return None if not vals or any(v is None for v in vals) else sum(vals) / len(vals)


def success_rate(res: dict[str, Any], method: str) -> float | None:
    """Fraction of successful runs over the moving-camera sequences."""
    names = set(_dynamic(res))
    runs = [r for r in res["runs"] if r["method"] == method and r["sequence"] in names]
    return None if not runs else sum(bool(r["success"]) for r in runs) / len(runs)


def false_starts(res: dict[str, Any], method: str, mono: bool) -> tuple[int, int]:
    """``(false starts, runs)`` over the static-camera sequences."""
    names = set(_static(res))
    l_max = float(res["params"]["l_max_m"])
    min_poses = int(res["params"].get("min_poses", 3))
    runs = [r for r in res["runs"] if r["method"] == method and r["sequence"] in names]
    bad = 0
    for r in runs:
        if mono:
            bad += int(r["returncode"] == 0 and r["n_matched"] >= min_poses)
        else:
            d = r.get("max_displacement_m")
            bad += int(d is None or d >= l_max)
    return bad, len(runs)


def _fmt(v: float | None, pct: bool = False) -> str:
    if v is None:
        return "—"
    return f"{100 * v:.1f}%" if pct else f"{v:.4f}"


def tables(results: dict[str, dict[str, Any]]) -> str:
    """The three tables as Markdown (``results``: mode -> results.json contents)."""
    modes = list(results)
    methods: list[str] = []
    for res in results.values():
        methods += [m for m in res["methods"] if m not in methods]
    head = "| method | " + " | ".join(modes) + " |\n|---|" + "---|" * len(modes)
    out = ["Penalized ATE RMSE (m), mean over the moving-camera sequences:", "", head]
    for m in methods:
        out.append(f"| {m} | " + " | ".join(
            _fmt(penalized_ate(r, m)) if m in r["methods"] else "—"
            for r in results.values()) + " |")
    out += ["", "Success Rate over the moving-camera sequences (all runs):", "", head]
    for m in methods:
        out.append(f"| {m} | " + " | ".join(
            _fmt(success_rate(r, m), pct=True) if m in r["methods"] else "—"
            for r in results.values()) + " |")
    out += ["", "False starts on the static-camera sequences (runs with a false start / runs; "
            "mono: initialised at all, stereo: fake displacement >= l_max):", "", head]
    for m in methods:
        cells = []
        for mode, r in results.items():
            if m not in r["methods"]:
                cells.append("—")
                continue
            bad, n = false_starts(r, m, mono=mode.startswith("mono"))
            cells.append(f"{bad}/{n}" if n else "—")
        out.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if not args:
        print(__doc__.strip().split("\n\n")[1], file=sys.stderr)
        return 2
    parts: dict[str, list[dict[str, Any]]] = {}
    for a in args:
        mode, sep, path = a.partition("=")
        if not sep:
            print(f"paper_tables: error: {a}: expected MODE=results.json", file=sys.stderr)
            return 2
        p = Path(path)
        if p.is_dir():
            p = p / "results.json"
        try:
            parts.setdefault(mode, []).append(_load(p))
        except (OSError, json.JSONDecodeError, KeyError) as e:
            print(f"paper_tables: error: {p}: cannot read results ({e})", file=sys.stderr)
            return 2
    try:
        results = {mode: merge(ps) for mode, ps in parts.items()}
    except (ValueError, KeyError) as e:
        print(f"paper_tables: error: {e}", file=sys.stderr)
        return 2
    print(tables(results), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
