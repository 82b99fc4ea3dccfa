"""Quiet stance in closed loop: the baseline controller, the sensors and the written outputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_log import Content

from sim.cli import main
from sim.experiment import run_scenario
from sim.scenario import load_scenario

STAND = Path(__file__).resolve().parent.parent / "scenarios" / "stand.toml"
G = 9.81


@pytest.fixture(scope="module")
def stand_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[int, tuple]:
    """10 s of stance for the lightest (2, 66 kg) and a heaviest (12, 102 kg) wearer."""
    out = tmp_path_factory.mktemp("stand")
    runs = {}
    for wearer in (2, 12):
        scenario = load_scenario(STAND).replace(wearer=wearer)
        runs[wearer] = run_scenario(scenario, out / f"w{wearer}", rrd=wearer == 2)
    return runs


@pytest.mark.parametrize("wearer", [2, 12])
def test_stands_10_s_without_a_fall(stand_runs: dict, wearer: int) -> None:
    result, metrics, outputs = stand_runs[wearer]
    assert not result.outcome.fell and result.outcome.error is None
    assert result.outcome.t_end == pytest.approx(10.0)
    assert metrics["zmp_margin_min"] > 0.05  # the ZMP stays well inside the feet
    assert json.loads(outputs.metrics.read_text())["outcome"]["fell"] is False


@pytest.mark.parametrize("wearer", [2, 12])
def test_quiet_stance_zmp_is_com_projection_and_feet_carry_the_weight(
    stand_runs: dict, wearer: int
) -> None:
    """After 1 s of settling: measured ZMP within 5 mm of the CoM's ground projection, and the
    two feet's normal forces sum to the total weight within 1 %."""
    result, metrics, _ = stand_runs[wearer]
    trace = result.trace
    settled = trace.t > 1.0
    offset = np.linalg.norm(trace.zmp[settled, :2] - trace.com[settled, :2], axis=1)
    assert offset.max() < 0.005, offset.max()
    weight = metrics["info"]["system_mass_kg"] * G
    normal = trace.foot_force[settled, :, 2].sum(axis=1)
    np.testing.assert_allclose(normal, weight, rtol=0.01)
    assert trace.foot_contact[settled].all()


def test_run_writes_a_readable_rrd_and_metrics(stand_runs: dict) -> None:
    """The .rrd next to the metrics reads back: exo and wearer bodies, 10 s at 100 Hz."""
    _, metrics, outputs = stand_runs[2]
    assert outputs.rrd is not None
    assert outputs.metrics == outputs.rrd.with_suffix(".metrics.json")
    content = Content(outputs.rrd)
    assert content.rows["/world/bodies/pelvis"] == 1000 == metrics["samples"]
    assert content.rows["/world/bodies/upper_body_wearer"] == 1000
    assert content.rows["/plots/tau/l_knee/tau"] == 1000


def test_cli_run_stands_and_exits_0(tmp_path: Path) -> None:
    """`coex-sim run scenarios/stand.toml --log out.rrd` writes out.rrd and its metrics."""
    out = tmp_path / "out.rrd"
    assert main(["run", str(STAND), "--duration", "1.0", "--log", str(out), "--quiet"]) == 0
    assert out.exists() and out.with_suffix(".metrics.json").exists()


def test_same_scenario_twice_gives_identical_metrics(tmp_path: Path) -> None:
    """Everything but the wall time is identical between two runs of one scenario."""
    scenario = load_scenario(STAND).replace(duration=1.5, push_schedule="none")
    first = run_scenario(scenario, tmp_path / "a", rrd=False)[1]
    second = run_scenario(scenario, tmp_path / "b", rrd=False)[1]
    for metrics in (first, second):
        metrics["info"].pop("wall_time_s")
    assert json.dumps(first, sort_keys=True) == json.dumps(second, sort_keys=True)


def test_an_output_name_with_a_dot_keeps_it(tmp_path: Path) -> None:
    """``--log knee_0.45.rrd`` writes knee_0.45.rrd and knee_0.45.metrics.json (not
    knee_0.metrics.json): two runs named 0.45 and 0.40 do not overwrite each other."""
    for name in ("knee_0.45", "knee_0.40"):
        out = tmp_path / f"{name}.rrd"
        assert main(["run", str(STAND), "--duration", "0.2", "--log", str(out), "--quiet"]) == 0
        assert out.exists() and (tmp_path / f"{name}.metrics.json").exists()
    assert not (tmp_path / "knee_0.metrics.json").exists()
