"""Fault campaigns (sim.fault_grid): the [fault_grid] table checked key by key, its runs
the product of phases, faults and severities at the plan's phase times, each run's
verdict, and the report's table and figure on synthetic outcomes."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from coex_ctrl.gait import plan_footsteps
from sim.campaign import CampaignError, fault_tasks, load_campaign, tasks
from sim.experiment import gait_parameters
from sim.fault_grid import (
    FaultGrid,
    FaultGridError,
    fault_runs,
    fault_section,
    parse_fault_grid,
    verdict,
)
from sim.scenario import load_scenario
from sim.threshold import phase_start

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
GRID = {
    "step": 2,
    "phases": ["early_single", "double"],
    "duration": 0.5,
    "after": 2.0,
    "faults": [
        {"kind": "motor_weak", "target": "r_knee", "severities": [0.5, 1.0]},
        {"kind": "ft_dropout", "target": "r_sole", "severities": [1.0]},
    ],
}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"bogus": 1}, "unknown key 'fault_grid.bogus'"),
        ({"phases": []}, "fault_grid.phases: expected a non-empty list"),
        ({"phases": ["late"]}, "fault_grid.phases[0]: expected one of"),
        ({"faults": [{"kind": "fire", "target": "r_knee", "severities": [1]}]},
         "fault_grid.faults[0].kind: expected one of"),
        ({"faults": [{"kind": "motor_weak", "target": "r_knee"}]},
         "fault_grid.faults[0]: missing key 'severities'"),
        ({"faults": [{"kind": "motor_weak", "target": "r_knee", "severities": [1], "at": 2}]},
         "fault_grid.faults[0]: unknown key 'at'; expected the keys"),
        ({"faults": [{"kind": "motor_weak", "target": "r_knee", "severities": [0.5, 2.0]}]},
         "fault_grid.faults[0].severities[1]: expected a number in [0, 1]"),
        ({"step": -1}, "fault_grid.step: expected an integer in [0, 1000]"),
        ({"duration": 0.0}, "fault_grid.duration: expected a number in [0.001, 60] s"),
    ],
)  # fmt: skip
def test_a_bad_table_names_its_key(change: dict, message: str) -> None:
    with pytest.raises(FaultGridError) as err:
        parse_fault_grid(GRID | change)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_runs_are_the_grid_at_the_plans_phase_times() -> None:
    grid = parse_fault_grid(GRID)
    scenario = load_scenario(SCENARIOS / "walk.toml")
    gait = gait_parameters(scenario)
    data = dataclasses.asdict(scenario)
    runs = fault_runs(grid, {"wearer": 2}, data, gait)
    assert len(runs) == grid.runs_per_task == 2 * 3
    for (run, labels), (phase, kind, severity) in zip(
        runs,
        [(p, k, s) for p in GRID["phases"] for k, s in
         (("motor_weak", 0.5), ("motor_weak", 1.0), ("ft_dropout", 1.0))],
        strict=True,
    ):  # fmt: skip
        start = phase_start(gait, 2, phase)
        (fault,) = run["faults"]
        assert fault == {"kind": kind, "target": labels["target"], "start": start,
                         "duration": 0.5, "severity": severity}  # fmt: skip
        assert run["duration"] == pytest.approx(start + 2.0)
        assert labels == {"wearer": 2, "phase": phase, "fault": kind,
                          "target": labels["target"], "severity": severity}  # fmt: skip
    # 25 % into step 2's single support, and the middle of the double support after it
    s = plan_footsteps(gait, (0.0, gait.step_width / 2), (0.0, -gait.step_width / 2)).steps
    assert runs[0][0]["faults"][0]["start"] == pytest.approx(
        s[2].t_liftoff + 0.25 * (s[2].t_touchdown - s[2].t_liftoff)
    )
    assert runs[3][0]["faults"][0]["start"] == pytest.approx(
        0.5 * (s[2].t_touchdown + s[3].t_liftoff)
    )


def test_a_campaign_checks_every_runs_target_and_step(tmp_path: Path) -> None:
    text = (SCENARIOS / "campaign_faults.toml").read_text()
    text = text.replace(
        'scenarios = ["paper_free.toml"]', f'scenarios = ["{SCENARIOS / "paper_free.toml"}"]'
    )
    spec_path = tmp_path / "faults.toml"
    spec_path.write_text(text)
    spec = load_campaign(spec_path)
    assert len(fault_tasks(spec, tasks(spec))) == 6 * 3 * 2 * 2 * 3
    spec_path.write_text(text.replace('target = "r_knee"', 'target = "r_elbow"', 1))
    with pytest.raises(CampaignError, match=r"fault_grid.faults\[\d\].target: 'r_elbow' cannot"):
        load_campaign(spec_path)
    spec_path.write_text(text.replace("step = 4", "step = 400"))
    with pytest.raises(CampaignError, match=r"fault_grid.step: the plan has steps 0 to"):
        load_campaign(spec_path)
    spec_path.write_text(text.replace('analysis = "faults"', 'analysis = "none"'))
    with pytest.raises(
        CampaignError, match=r'a \[fault_grid\] table goes with analysis = "faults"'
    ):
        load_campaign(spec_path)


def _metrics(end: str, detected: float | None = 0.01) -> dict:
    fell = end == "falls"
    stop = {"stopping_at": None if end == "rides out" else 3.0, "stopped": end == "stops"}
    return {
        "outcome": {"fell": fell, "error": None},
        "stop": stop,
        "faults": [{"detected_after": detected}],
    }


def test_verdicts() -> None:
    for end in ("rides out", "stops", "unsettled", "falls"):
        assert verdict(_metrics(end)) == end
    assert verdict({"outcome": {"fell": False, "error": "boom"}}) == "falls"
    assert verdict({"outcome": {"fell": False, "error": None}}) == "rides out"  # no faults


def test_the_report_counts_each_controllers_verdicts(tmp_path: Path) -> None:
    grid = parse_fault_grid(GRID)
    index = {"fault_grid": dataclasses.asdict(grid), "controllers": ["zif", "cmc"]}
    assert FaultGrid.from_dict(index["fault_grid"]) == grid
    rows = []
    ends = {"zif": ("stops", "falls"), "cmc": ("rides out", "rides out")}
    for phase in grid.phases:
        for case in grid.faults:
            for s in case.severities:
                for c, (w2, w12) in ends.items():
                    for wearer, end in ((2, w2), (12, w12)):
                        labels = {"phase": phase, "fault": case.kind, "target": case.target,
                                  "severity": s, "controller": c, "wearer": wearer}  # fmt: skip
                        detected = 0.02 if c == "zif" else None
                        rows.append(_metrics(end, detected) | {"task": labels})
    lines = fault_section(index, rows, tmp_path)
    table = [line for line in lines if line.startswith("| motor_weak | r_knee | 1 |")]
    assert table == ["| motor_weak | r_knee | 1 | 1S 1F | 0.020 | 2R | - |"] * 2  # two phases
    assert "In all: 12 rides out, 6 stops, 0 unsettled, 6 falls of 24 runs." in lines
    assert (tmp_path / "faults.png").stat().st_size > 0
