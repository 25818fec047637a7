"""bench.trainer_eval's command line: a bad recording or manifest is one error line."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench import trainer_eval

MODEL = Path(__file__).resolve().parents[2] / "models" / "dynamic.json"


def test_a_file_given_as_a_recording_is_one_error_line(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "notes.txt"
    bad.write_text("not a recording")
    assert trainer_eval.main(["--model", str(MODEL), str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "not a folder" in err[0], err


def test_a_missing_manifest_is_one_error_line(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "none.json"
    assert trainer_eval.main(["--model", str(missing)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(missing) in err[0], err
