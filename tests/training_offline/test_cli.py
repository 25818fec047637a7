"""edge-train must not pretend: until the trainer exists it says so and fails."""

from __future__ import annotations

import pytest

from training_offline.cli import main


def test_edge_train_refuses_honestly(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    err = capsys.readouterr().err
    assert "not implemented yet" in err
    assert err.count("\n") == 1
    assert "edge-slam --outlier-log" in err  # the log it needs exists: says where it comes from
