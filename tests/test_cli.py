"""The ``coex-sim`` command line: help, the wearers listing and the run's progress bar."""

from __future__ import annotations

import io
import json
import sys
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


def test_wearers_lists_a_custom_wearer(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["wearers", "--wearer", "mass=110,height=1.95"]) == 0
    header, row = capsys.readouterr().out.strip().splitlines()
    assert header.split()[0] == "id"
    label, mass, height, breadth, system = row.split()
    assert label == "110kg_1.95m" and float(mass) == 110.0 and float(height) == 1.95
    assert float(breadth) == pytest.approx(0.49 * 1.95 / 1.75, abs=0.005)
    assert float(system) == 150.0


def test_wearers_refuses_a_bad_custom_wearer(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["wearers", "--wearer", "mass=-5,height=1.95"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "wearer.mass" in err, err


def test_run_with_a_custom_wearer(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A 110 kg, 1.95 m wearer runs from the command line; the default output name and
    the metrics say who it was."""
    monkeypatch.chdir(tmp_path)
    scenario = Path(__file__).resolve().parents[1] / "scenarios" / "stand.toml"
    argv = ["run", str(scenario), "--wearer", "mass=110,height=1.95", "--controller", "pd"]
    assert main([*argv, "--duration", "0.05", "--no-rrd", "--quiet"]) == 0
    metrics = json.loads((tmp_path / "out" / "stand_w110kg_1.95m.metrics.json").read_text())
    wearer = metrics["info"]["wearer"]
    assert (wearer["mass"], wearer["height"]) == (110.0, 1.95)
    assert wearer["breadth"] == pytest.approx(0.49 * 1.95 / 1.75)
    assert metrics["info"]["system_mass_kg"] == pytest.approx(150.0)
    assert "110kg_1.95m" in capsys.readouterr().out


def test_help_documents_every_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    for word in ("run", "wearers", "validate", "Exit status"):
        assert word in out


class _Terminal(io.StringIO):
    """A stderr that says it is a terminal, so the progress bar draws."""

    def isatty(self) -> bool:
        return True


def test_run_bar_names_the_kernels_until_the_first_tick(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The bar says the first tick loads or compiles the kernels (a minute on a fresh
    install), then names the scenario once the simulation has started."""
    err = _Terminal()
    monkeypatch.setattr(sys, "stderr", err)
    log = tmp_path / "walk.rrd"
    assert (
        main(
            [
                "run",
                str(Path(__file__).resolve().parents[1] / "scenarios" / "walk.toml"),
                "--duration",
                "0.2",
                "--no-rrd",
                "--log",
                str(log),
            ]
        )
        == 0
    )
    frames = [f for f in err.getvalue().split("\r") if "%|" in f]
    assert frames[0].startswith("first tick: loading (or compiling) the kernels:   0%|")
    assert frames[-1].startswith("walk: 100%|")
