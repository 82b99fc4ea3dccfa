"""The ``coex-sim`` command line: help and the wearers listing."""

from __future__ import annotations

from pathlib import Path

import mujoco
import pytest

from sim.cli import main


def test_wearers_lists_twelve_with_system_mass(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["wearers"]) == 0
    rows = capsys.readouterr().out.strip().splitlines()[1:]
    assert len(rows) == 13  # twelve study wearers and the nominal one
    first = rows[0].split()
    assert first[0] == "1" and float(first[1]) == 89.0 and float(first[4]) == 129.0


def test_wearers_mjcf_export_loads_in_mujoco(tmp_path: Path) -> None:
    assert main(["wearers", "--mjcf", str(tmp_path)]) == 0
    files = sorted(tmp_path.glob("coex_wearer_*.xml"))
    assert len(files) == 13
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "coex_wearer_12.xml"))
    assert sum(m.body_mass) == pytest.approx(142.0)


def test_help_documents_every_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    for word in ("run", "wearers", "validate", "Exit status"):
        assert word in out
