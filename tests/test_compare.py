"""``coex-sim compare``: two campaign folders side by side, run by run or search by search."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sim.cli import main
from sim.compare import compare_campaigns, compare_thresholds


def _folder(root: Path, runs: dict[tuple[str, int, str], tuple[bool, float, float]]) -> Path:
    """A campaign folder with one metrics file per run: (fell, landing error m, x_ZMP p2p)."""
    (root / "runs").mkdir(parents=True)
    tasks = []
    for k, ((scenario, wearer, controller), (fell, landing, zmp_x)) in enumerate(runs.items()):
        key = f"{k:016x}"
        labels = {"scenario": scenario, "wearer": wearer, "controller": controller, "seed": 0}
        tasks.append({"key": key, "labels": labels})
        metrics = {
            "outcome": {"fell": fell, "t_fall": 7.25 if fell else None, "error": None},
            "scores": {"zmp_x_p2p": zmp_x, "zmp_y_p2p": 0.3, "pitch_rate_p2p": 0.1},
            "diagnostics": {
                "landing_error": {"max": landing},
                "qp_failed": {"max": 0.0},
                "qp_skipped": {"max": 2.0},
            },
        }
        (root / "runs" / f"{key}.metrics.json").write_text(json.dumps(metrics))
    index = {"tasks": tasks, "invocations": [{"wall_time_s": 600.0, "ran": len(runs)}]}
    (root / "campaign.json").write_text(json.dumps(index))
    return root


def test_runs_are_matched_by_labels_and_summarised(tmp_path: Path) -> None:
    before = _folder(
        tmp_path / "before",
        {("free", 2, "zif"): (False, 0.005, 0.60), ("free", 3, "zif"): (True, 0.012, 0.70)},
    )
    after = _folder(
        tmp_path / "after",
        {("free", 3, "zif"): (False, 0.004, 0.50), ("free", 2, "zif"): (False, 0.006, 0.55)},
    )
    text = compare_campaigns(before, after)
    assert "| free | 3 | zif | fell 7.2 s | walks | 12.0 | 4.0 | 0.700 | 0.500 |" in text
    assert "| free | 2 | zif | walks | walks | 5.0 | 6.0 | 0.600 | 0.550 |" in text
    assert "| free | zif | 1 of 2 → 2 of 2 | 12.0 → 6.0 | 0.650 → 0.525 |" in text
    assert "before 10.0 min (2 runs" in text


def test_cli_writes_the_file_and_refuses_folders_without_common_runs(
    tmp_path: Path, capsys
) -> None:
    before = _folder(tmp_path / "a", {("free", 2, "zif"): (False, 0.005, 0.6)})
    after = _folder(tmp_path / "b", {("free", 2, "bac"): (False, 0.005, 0.6)})
    assert main(["compare", str(before), str(after)]) == 2
    assert "have no run in common" in capsys.readouterr().err
    out = tmp_path / "cmp" / "comparison.md"
    assert main(["compare", str(before), str(before), "--out", str(out)]) == 0
    assert out.read_text().startswith("# a against a")
    with pytest.raises(FileNotFoundError, match="no campaign.json"):
        compare_campaigns(tmp_path / "missing", before)


def _threshold_folder(root: Path, falls: dict[tuple[str, str], list[bool]]) -> Path:
    """A push-threshold campaign folder (2 bisection steps, bracket 0 to 2000 N, 0.05 s
    pulse, wearer 8, +x early single support): per controller and direction, whether each
    run of its search fell."""
    (root / "runs").mkdir(parents=True)
    tasks = []
    for (controller, direction), fell in falls.items():
        forces = [1000.0]
        for f in fell[:-1]:
            forces.append(forces[-1] - 500.0 if f else forces[-1] + 500.0)
        for force, f in zip(forces, fell, strict=True):
            key = f"{len(tasks):016x}"
            labels = {"scenario": "paper_push", "wearer": 8, "controller": controller,
                      "seed": 0, "direction": direction, "phase": "early_single",
                      "pulse": 0.05, "force": force}  # fmt: skip
            tasks.append({"key": key, "labels": labels})
            metrics = {
                "outcome": {"fell": f, "t_fall": 7.0 if f else None, "error": None},
                "info": {"system_mass_kg": 100.0},
                "com_height_mean": 9.81,  # omega = 1 rad/s: the DCM jump is J / M
                "foot_half_size": [0.25, 0.05],
            }
            (root / "runs" / f"{key}.metrics.json").write_text(json.dumps(metrics))
    threshold = {"directions": ["+x", "+y"], "phases": ["early_single"], "pulses": [0.05],
                 "force_max": 2000.0, "iterations": 2}  # fmt: skip
    index = {"tasks": tasks, "analysis": "push_threshold", "threshold": threshold}
    (root / "campaign.json").write_text(json.dumps(index))
    return root


def test_threshold_campaigns_are_compared_search_by_search(tmp_path: Path) -> None:
    # before: ZIF +x survives 1000 N and falls at 1500 (50 N s), ZIF +y falls at 1000 and
    # 500 (0 N s), CMC +x falls at 1000, survives 500 (25 N s); after: ZIF +x survives
    # both (>= 75 N s), ZIF +y survives 500 (25 N s), CMC +x as before
    before = _threshold_folder(
        tmp_path / "off",
        {("zif", "+x"): [False, True], ("zif", "+y"): [True, True], ("cmc", "+x"): [True, False]},
    )
    after = _threshold_folder(
        tmp_path / "on",
        {("zif", "+x"): [False, False], ("zif", "+y"): [True, False], ("cmc", "+x"): [True, False]},
    )
    text = compare_campaigns(before, after)
    # DCM jump J / (M omega) over the half foot: 50 N s / 100 kg / 0.25 m = 2.0
    assert (
        "| paper_push | 8 | ZIF | 0 | 0.05 | early_single | +x | 50.0 (2.00) | ≥ 75.0 (3.00) "
        "| +25.0 |" in text
    )
    assert (
        "| paper_push | 8 | ZIF | 0 | 0.05 | early_single | +y | 0.0 (0.00) | 25.0 (5.00) | +25.0 |"
        in text
    )
    assert (
        "| paper_push | 8 | CMC | 0 | 0.05 | early_single | +x | 25.0 (1.00) | 25.0 (1.00) | +0.0 |"
        in text
    )
    assert "| ZIF | 2 / 0 / 0 | +25.0 | 0.00 → 3.00 |" in text
    assert "| CMC | 0 / 1 / 0 | +0.0 | 1.00 → 1.00 |" in text
    # over the controllers, +x: the best ZIF's 2.00 → 3.00, the weakest CMC's 1.00 → 1.00
    assert "| paper_push | 8 | 0 | 0.05 | early_single | +x | 2.00 → 3.00 | 1.00 → 1.00 |" in text
    with pytest.raises(ValueError, match="not a push-threshold campaign"):
        compare_thresholds(
            _folder(tmp_path / "plain", {("free", 2, "zif"): (False, 0.0, 0.6)}), after
        )
