"""The ``coex-sim validate`` job: our dynamics against MuJoCo's, as ``make run`` prints it."""

from __future__ import annotations

from pathlib import Path

import pytest
from random_tree import write_random_tree

from coex_ctrl.models import EXO_XML
from sim.cli import main
from sim.validate import validate


def test_validate_reports_agreement_with_mujoco_on_coex() -> None:
    """M, C v + G and the three site Jacobians of coex.xml agree with MuJoCo to 1e-12."""
    report = validate(EXO_XML, n_states=20)
    assert set(report.errors) == {"M", "C v + G", "J l_sole", "J r_sole", "J torso"}
    assert report.ok(1e-12), report.table()


def test_validate_cli_exit_status(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Exit status 0 and a table on a valid tree; a tolerance below round-off fails with 1."""
    path = write_random_tree(tmp_path, seed=3)
    assert main(["validate", "--model", str(path), "--states", "5"]) == 0
    assert "C v + G" in capsys.readouterr().out
    assert main(["validate", "--model", str(path), "--states", "5", "--tol", "0"]) == 1
