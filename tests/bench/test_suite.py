"""``edge-bench run``: fake methods over fake sequences; table, JSON, plots and the numbers."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from bench import suite
from edge.trajectory import Trajectory, write_tum
from tests.bench.test_ate_cmd import bench_main

T0 = 1_700_000_000_000_000_000
DT = 50_000_000
N_FRAMES = 20
N_GT_MOVING = 18  # the moving sequence has ground truth for its first 18 frames: r_gt = 0.9

# A fake method: copies the sequence's ground truth, changed by MODE; keeps timestamps as text.
FAKE_METHOD = """
import sys
gt, out, run, mode = sys.argv[1:5]
rows = [r.split() for r in open(gt) if r.strip() and not r.startswith("#")]
if mode == "fail" and run == "0" or mode == "flaky" and run == "1":
    sys.exit(3)
if mode == "fail":
    open(out, "w").close()
    sys.exit(0)
lines = []
for i, r in enumerate(rows):
    x = float(r[1])
    x += {"offset": 0.03, "flaky": 0.05, "drift": 0.02 * i}.get(mode, 0.0)
    if mode == "skip2" and i < 2:
        continue
    lines.append(" ".join([r[0], repr(x), *r[2:]]))
open(out, "w").write("\\n".join(lines) + "\\n")
print("wrote", len(lines), "poses")
"""

METHODS = {"exact": "skip2", "offset": "offset", "flaky": "flaky", "drift": "drift", "fail": "fail"}


def _make_sequence(root: Path, name: str, static: bool) -> Path:
    d = root / name
    d.mkdir()
    t = T0 + np.arange(N_FRAMES, dtype=np.int64) * DT
    rows = [f"{ti},{i * 100},100" for i, ti in enumerate(t)]
    (d / "frames.csv").write_text("t_ns,offset,size\n" + "\n".join(rows) + "\n")
    (d / "frames.bin").write_bytes(bytes(N_FRAMES * 100))
    category = "staticcam" if static else "easy"
    (d / "recording.yaml").write_text(
        yaml.safe_dump({"metadata": {"scene": {"category": category}}})
    )
    n = N_FRAMES if static else N_GT_MOVING
    if static:
        p = np.tile([1.0, 0.0, 2.0], (n, 1))
    else:
        s = np.linspace(0, 2, n)
        p = np.stack([np.cos(s), 0.1 * s, np.sin(s) + s], axis=1)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    write_tum(d / "groundtruth.txt", Trajectory(t[:n], p, q))
    return d


def _config(tmp_path: Path, runs: int = 2) -> Path:
    script = tmp_path / "fake_method.py"
    script.write_text(FAKE_METHOD)
    methods: dict[str, Any] = {
        name: {
            "command": f"{{python}} {script} {{sequence}}/groundtruth.txt {{output}} {{run}} "
            "{mode}",
            "align": "none",
            "vars": {"mode": mode},
        }
        for name, mode in METHODS.items()
    }
    methods["exact"]["align"] = "se3"
    cfg = {
        "runs": runs,
        "timeout_s": 60,
        "out": str(tmp_path / "results"),
        "methods": methods,
        "sequences": [str(tmp_path / "seqs" / "moving"), str(tmp_path / "seqs" / "still")],
    }
    path = tmp_path / "suite.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    (tmp_path / "seqs").mkdir()
    _make_sequence(tmp_path / "seqs", "moving", static=False)
    _make_sequence(tmp_path / "seqs", "still", static=True)
    return path


def _rms_of_drift(n: int) -> float:
    return 0.02 * math.sqrt(sum(i * i for i in range(n)) / n)


def test_suite_writes_table_json_plots_with_known_numbers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = bench_main(["run", str(_config(tmp_path))])
    out, err = capsys.readouterr()
    assert rc == 0, err
    folder = (tmp_path / "results" / "latest").resolve()
    assert folder.parent == tmp_path / "results" and folder.name[:2] == "20"
    assert f"results: {folder}" in out
    data = json.loads((folder / "results.json").read_text())
    assert data["finished"] is not None and len(data["runs"]) == 5 * 2 * 2
    seqs = {s["name"]: s for s in data["sequences"]}
    assert seqs["moving"]["gt_fraction"] == pytest.approx(0.9)
    assert not seqs["moving"]["static_camera"] and seqs["still"]["static_camera"]
    mv, st = data["table"]["moving"], data["table"]["still"]

    assert mv["exact"]["ate_m"] == pytest.approx(0.0, abs=1e-9)
    assert mv["exact"]["tracking_rate"] == pytest.approx(16 / 20)
    assert mv["exact"]["success_rate"] == 1.0
    assert mv["offset"]["ate_m"] == pytest.approx(0.03, abs=1e-9)
    assert mv["offset"]["penalized_ate_m"] == pytest.approx(0.03, abs=1e-9)
    drift_mv = _rms_of_drift(N_GT_MOVING)
    assert mv["drift"]["ate_m"] == pytest.approx(drift_mv, abs=1e-9)
    assert mv["drift"]["success_rate"] == 0.0  # ATE > 10 cm
    # flaky: run 0 valid (0.05), run 1 fails -> penalty 1.1 * max of the others' medians
    assert mv["flaky"]["ate_m"] == pytest.approx(0.05, abs=1e-9)
    assert (mv["flaky"]["n_valid"], mv["flaky"]["n_runs"]) == (1, 2)
    assert mv["flaky"]["penalized_ate_m"] == pytest.approx((0.05 + 1.1 * drift_mv) / 2, abs=1e-9)
    assert mv["flaky"]["success_rate"] == 0.5
    assert mv["flaky"]["tracking_rate"] == pytest.approx((0.9 + 0.0) / 2)
    # fail: exit 3, then an empty trajectory: no ATE, penalized with the worst other method
    assert mv["fail"]["ate_m"] is None
    assert mv["fail"]["penalized_ate_m"] == pytest.approx(1.1 * drift_mv, abs=1e-9)
    assert mv["fail"]["success_rate"] == 0.0
    reasons = [r["reason"] for r in data["runs"] if r["method"] == "fail"]
    assert any(r == "exit status 3" for r in reasons)  # it wrote nothing to stderr
    assert any("trajectory is empty" in r for r in reasons)

    # static camera: success = no fake motion; drift moves 0.02 m per frame
    assert st["exact"]["success_rate"] == 1.0 and st["exact"]["max_displacement_m"] == 0.0
    assert st["offset"]["success_rate"] == 1.0  # a constant offset is no motion
    assert st["drift"]["success_rate"] == 0.0
    assert st["drift"]["path_length_m"] == pytest.approx(0.02 * (N_FRAMES - 1), abs=1e-9)
    assert st["drift"]["max_displacement_m"] == pytest.approx(0.02 * (N_FRAMES - 1), abs=1e-9)
    assert st["fail"]["penalized_ate_m"] == pytest.approx(1.1 * _rms_of_drift(N_FRAMES), abs=1e-9)

    summary = data["summary"]
    assert summary["offset"]["success_rate"] == 1.0
    assert summary["flaky"]["success_rate"] == 0.5
    assert summary["offset"]["ate_m"] == pytest.approx(0.03, abs=1e-9)

    md = (folder / "results.md").read_text()
    assert "| moving | 90.0% |" in md and "still (static cam)" in md and "**summary**" in md
    assert "| exact ATE | exact TR | exact P-ATE | exact SR |" in md
    assert "0.0500 (1/2)" in md  # flaky's ATE with its valid-run count
    assert "Static-camera sequences" in md
    for seq in ("moving", "still"):
        png = (folder / "plots" / f"{seq}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    assert (
        "wrote 16 poses" in (folder / "logs" / "exact" / "moving" / "run0.stdout.txt").read_text()
    )
    used = yaml.safe_load((folder / "config.yaml").read_text())
    assert used["runs"] == 2 and set(used["methods"]) == set(METHODS)
    assert not list(folder.rglob("*.tmp*"))


def test_cli_overrides_and_interrupted_suite_leaves_valid_partial_results(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = _config(tmp_path)
    real = suite.execute
    calls: list[int] = []

    def interrupt_third(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(suite, "execute", interrupt_third)
    other = tmp_path / "other"
    argv = ["run", str(cfg), "--methods", "offset", "exact", "--sequences"]
    argv += [str(tmp_path / "seqs" / "moving"), "--runs", "3", "--out", str(other)]
    assert bench_main(argv) == 130
    data = json.loads(((other / "latest") / "results.json").read_text())
    assert data["finished"] is None
    assert data["methods"] == ["exact", "offset"]  # config order, only the chosen ones
    assert [s["name"] for s in data["sequences"]] == ["moving"]
    assert len(data["runs"]) == 2 and data["table"]["moving"]["exact"]["n_runs"] == 2
    capsys.readouterr()


def test_execute_kills_a_command_that_runs_too_long(tmp_path: Path) -> None:
    argv = [sys.executable, "-c", "import time; time.sleep(30)"]
    rc, wall, reason = suite.execute(argv, tmp_path / "o", tmp_path / "e", timeout_s=0.5)
    assert rc is None and reason == "timed out after 0.5 s" and wall < 10
    rc, _, reason = suite.execute(["/nonexistent/cmd"], tmp_path / "o", tmp_path / "e", 5)
    assert rc is None and reason is not None and "cannot start" in reason


@pytest.mark.parametrize(
    "case",
    [
        ("methods: [a]\nsequences: [x]\n", "'methods' must map method names"),
        ("methods: {a: 'run {sequnce}'}\nsequences: [x]\n", "unknown placeholder {sequnce}"),
        ("methods: {a: 'run'}\nsequences: []\n", "'sequences' must be a non-empty list"),
        ("methods: {a: {command: run, align: se2}}\nsequences: [x]\n", "align must be one of"),
        ("methods: {a: 'run'}\nsequences: [x]\nruns: 0\n", "runs must be >= 1"),
        ("methods: {a: 'run'\n", "not valid YAML"),
    ],
)
def test_bad_config_is_one_line_naming_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: tuple[str, str]
) -> None:
    text, message = case
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    assert bench_main(["run", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"edge-bench: error: {path}: ")
    assert message in err[0]


def test_bad_sequence_is_one_line_naming_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = _config(tmp_path)
    (tmp_path / "seqs" / "moving" / "groundtruth.txt").unlink()
    assert bench_main(["run", str(cfg), "--methods", "nope"]) == 2
    assert "no method named 'nope'" in capsys.readouterr().err
    assert bench_main(["run", str(cfg)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [
        f"edge-bench: error: {tmp_path}/seqs/moving/groundtruth.txt: no such trajectory file"
    ]
    (tmp_path / "seqs" / "still" / "frames.csv").write_text("t_ns,offset,size\n5,0,1\n4,1,1\n")
    assert bench_main(["run", str(cfg), "--sequences", str(tmp_path / "seqs" / "still")]) == 2
    err = capsys.readouterr().err
    assert "still/frames.csv: row 3: t_ns 4 is not after the previous row's 5" in err
    assert not (tmp_path / "results").exists()  # nothing is run before every input is checked


def test_placeholders_expand_words_and_keep_literal_braces() -> None:
    m = suite.Method("m", ["{python}", "-c", "d={{1: 2}}", "{flags}", "--out={output}"], "se3",
                     {"flags": "--mono --fast"})  # fmt: skip
    argv = m.argv({"python": "py", "output": "o.txt", "sequence": "s", "run": "0"})
    assert argv == ["py", "-c", "d={1: 2}", "--mono", "--fast", "--out=o.txt"]
    empty = suite.Method("m", ["x", "{flags}", "y"], "se3", {"flags": ""})
    assert empty.argv({}) == ["x", "y"]
