"""The paper-shaped tables, the long suite's cache and the mask-quality numbers."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench import paper_tables
from bench.mask_quality import measure
from bench.scenes import long_suite
from tests.edge.slam.recording_fixture import render


def _run(method: str, seq: str, success: bool, n: int = 50, disp: float | None = 0.0) -> dict:
    return {"method": method, "sequence": seq, "run": 0, "returncode": 0, "success": success,
            "n_matched": n, "max_displacement_m": disp}


def _cell(p: float | None) -> dict:
    return {"penalized_ate_m": p}


def _results(runs: list[dict]) -> dict:
    return {
        "methods": ["none", "gt"],
        "params": {"l_max_m": 0.1, "min_poses": 3},
        "sequences": [{"name": "hard", "static_camera": False},
                      {"name": "vh", "static_camera": False},
                      {"name": "cam", "static_camera": True}],
        "table": {"hard": {"none": _cell(0.08), "gt": _cell(0.004)},
                  "vh": {"none": _cell(0.2), "gt": _cell(0.01)},
                  "cam": {"none": _cell(0.05), "gt": _cell(0.001)}},
        "runs": runs,
    }


def test_tables_average_the_moving_sequences_and_count_false_starts() -> None:
    stereo = _results([_run("none", "hard", True), _run("none", "vh", False),
                       _run("gt", "hard", True), _run("gt", "vh", True),
                       _run("none", "cam", False, disp=0.15), _run("gt", "cam", True, disp=0.01)])
    mono = _results([_run("none", "hard", False), _run("none", "vh", False),
                     _run("gt", "hard", True), _run("gt", "vh", True),
                     _run("none", "cam", True, n=200), _run("gt", "cam", False, n=0)])
    assert paper_tables.penalized_ate(stereo, "none") == pytest.approx(0.14)
    assert paper_tables.success_rate(stereo, "none") == 0.5
    assert paper_tables.success_rate(mono, "gt") == 1.0
    assert paper_tables.false_starts(stereo, "none", mono=False) == (1, 1)
    assert paper_tables.false_starts(mono, "none", mono=True) == (1, 1)
    assert paper_tables.false_starts(mono, "gt", mono=True) == (0, 1)
    text = paper_tables.tables({"stereo": stereo, "mono": mono})
    a, b = dict(stereo), dict(stereo)
    a["sequences"], b["sequences"] = stereo["sequences"][:1], stereo["sequences"][1:]
    a["runs"] = [r for r in stereo["runs"] if r["sequence"] == "hard"]
    b["runs"] = [r for r in stereo["runs"] if r["sequence"] != "hard"]
    merged = paper_tables.merge([a, b])
    assert paper_tables.penalized_ate(merged, "none") == pytest.approx(0.14)
    assert paper_tables.success_rate(merged, "none") == 0.5
    with pytest.raises(ValueError, match="in two parts"):
        paper_tables.merge([stereo, stereo])
    assert "| none | 0.1400 | 0.1400 |" in text
    assert "| none | 50.0% | 0.0% |" in text and "| gt | 0/1 | 0/1 |" in text


def test_long_suite_renders_once_then_keeps_what_is_there(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(long_suite, "LONG_SEQUENCES", (("easy_dragon", "640x360", 3),))
    first = long_suite.render_long_suite(tmp_path)
    assert [(p.name, new) for p, new in first] == [("easy_dragon_640x360_3", True)]
    stamp = (first[0][0] / "frames.bin").stat().st_mtime_ns
    again = long_suite.render_long_suite(tmp_path)
    assert [new for _, new in again] == [False]
    assert (again[0][0] / "frames.bin").stat().st_mtime_ns == stamp
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_mask_quality_of_the_ground_truth_and_of_no_mask(tmp_path: Path) -> None:
    rec = render(tmp_path / "hard_dragon", name="hard_dragon", frames=4)
    gt = measure(rec, "gt")
    assert gt.frames == 4 and gt.iou == 1.0 and gt.fp_area == 0.0
    none = measure(rec, "none")
    assert none.iou == 0.0 and none.fp_area == 0.0 and none.model_id == "none"
