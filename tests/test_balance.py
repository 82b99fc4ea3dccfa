"""The balance controller on the task-priority stack, with the nominal wearer's model.

Standing and push tests run the closed loop; they use both cores (a process pool).
"""

from __future__ import annotations

import dataclasses
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from coex_ctrl import hqp
from coex_ctrl.controller import BalanceController, SafeStopError
from coex_ctrl.interface import FootSensor, State
from coex_ctrl.model import RobotModel
from coex_ctrl.wearer import coupled_spec, nominal_wearer, study_wearers
from sim import experiment
from sim.disturbances import Push
from sim.runner import run
from sim.scenario import load_scenario
from sim.world import standing_pose

BALANCE = Path(__file__).resolve().parent.parent / "scenarios" / "balance.toml"
WORKERS = min(2, os.cpu_count() or 1)


def _stand(wearer: int, duration: float = 10.0, push: tuple | None = None) -> dict:
    """One closed-loop run of scenarios/balance.toml; returns what the tests check."""
    scenario = load_scenario(BALANCE).replace(wearer=wearer, duration=duration)
    world = experiment.make_world(scenario)
    model = experiment.controller_model(scenario, world.wearer)
    controller = experiment.build_controller(scenario, model)
    pushes = [Push("pelvis", push, 1.0, 0.05, 0.01)] if push else []
    result = run(world, controller, experiment.run_config(scenario), pushes)
    status = result.trace.diagnostics["qp_status"]
    return {
        "fell": result.outcome.fell,
        "error": result.outcome.error,
        "t_end": result.outcome.t_end,
        "qp_failures": int(np.nansum(status)),
        "model_mass": model.total_mass,
        "true_mass": world.robot.total_mass,
    }


def test_balance_uses_the_nominal_wearer_model() -> None:
    scenario = load_scenario(BALANCE)
    assert scenario.controller.name == "balance"
    assert scenario.controller.model_wearer == "nominal"
    assert nominal_wearer().mass == 80.0 and nominal_wearer().height == 1.75


def test_all_twelve_wearers_stand_10_s_with_the_nominal_model() -> None:
    """Every study wearer (106 to 142 kg in all) stands 10 s, no fall and no QP failure,
    although the controller's model carries the 80 kg, 1.75 m nominal wearer."""
    ids = sorted(study_wearers())
    with ProcessPoolExecutor(WORKERS) as pool:
        results = dict(zip(ids, pool.map(_stand, ids), strict=True))
    for wearer, r in results.items():
        assert r["error"] is None, (wearer, r["error"])
        assert not r["fell"] and r["t_end"] == pytest.approx(10.0), (wearer, r)
        assert r["qp_failures"] == 0, (wearer, r)
        assert r["model_mass"] == pytest.approx(120.0)
    assert {round(r["true_mass"]) for r in results.values()} >= {106, 142}


@pytest.mark.parametrize("wearer", [2, 12])
def test_stance_survives_the_papers_10_Ns_push_in_every_direction(wearer: int) -> None:
    """The paper's pulse (200 N, 0.05 s, 10 ms edges: 10 N s) at the pelvis, forward,
    backward and to both sides, for the lightest and a heaviest wearer."""
    directions = [(200.0, 0, 0), (-200.0, 0, 0), (0, 200.0, 0), (0, -200.0, 0)]
    with ProcessPoolExecutor(WORKERS) as pool:
        results = list(pool.map(_stand, [wearer] * 4, [3.0] * 4, directions))
    for direction, r in zip(directions, results, strict=True):
        assert not r["fell"] and r["error"] is None, (direction, r)


@pytest.fixture(scope="module")
def controller() -> tuple[BalanceController, np.ndarray]:
    model = RobotModel.from_mujoco(coupled_spec(nominal_wearer()).compile())
    q = standing_pose(model)
    return BalanceController(model, q[7:]), q


def _state(q: np.ndarray, v: np.ndarray) -> State:
    foot = FootSensor(np.array([0, 0, 500.0, 0, 0, 0]), np.zeros(2), True)
    return State(0.0, q, v, {"l_sole": foot, "r_sole": foot}, np.zeros(3))


def test_nan_state_is_a_safe_stop_naming_the_entry(controller) -> None:
    ctrl, q = controller
    v = np.zeros(ctrl.model.nv)
    v[9] = np.nan
    with pytest.raises(SafeStopError, match=r"state\.v .*\[9\]"):
        ctrl.step(_state(q, v))


def test_failed_qp_gives_the_documented_safe_command(controller, monkeypatch) -> None:
    """A failed solve never raises: the command blends the last good torques towards
    gravity compensation (halving the blend each failure) and the failure is counted."""
    ctrl, q = controller
    v = np.zeros(ctrl.model.nv)
    good = ctrl.step(_state(q, v))
    assert good.diagnostics["qp_status"] == 0
    tau_g, _ = ctrl.fallback.gravity.gravity_torques(q, ["l_sole", "r_sole"])

    def failing(stacked, norms, dampings, solver="daqp", *budget_and_start):
        n = stacked[0].shape[1]
        return hqp.HQPResult(
            np.full(n, np.nan),
            [hqp.LevelResidual(0, 0)] * len(dampings),
            "failed on purpose",
            0.0,
            solver,
        )

    monkeypatch.setattr("coex_ctrl.wbc.hqp.solve_stacked", failing)
    first = ctrl.step(_state(q, v))
    second = ctrl.step(_state(q, v))
    np.testing.assert_allclose(first.tau, 0.5 * good.tau + 0.5 * tau_g)
    np.testing.assert_allclose(second.tau, 0.25 * good.tau + 0.75 * tau_g)
    assert first.diagnostics["qp_status"] == 1
    assert second.diagnostics["qp_failed"] == first.diagnostics["qp_failed"] + 1


@pytest.mark.parametrize("over", [True, False], ids=["over the budget", "infeasible"])
def test_a_result_with_a_level_left_out_is_applied_and_reported(
    controller, monkeypatch, over: bool
) -> None:
    """A usable solve that left a lower task level out, over its budget or reported
    infeasible, is still applied (qp_status 2, not the fallback), and the tick reports
    the budget hit (or not) and the skipped level."""
    ctrl, q = controller
    v = np.zeros(ctrl.model.nv)
    good = ctrl.step(_state(q, v))
    assert good.diagnostics["qp_budget_hit"] == 0 and good.diagnostics["qp_levels_skipped"] == 0
    assert good.diagnostics["qp_iterations"] >= 0
    solve = hqp.solve_stacked

    def over_budget(stacked, norms, dampings, *args, **kwargs):
        result = solve(stacked, norms, dampings, *args, **kwargs)
        k = len(dampings) - 2
        status = f"cascade:daqp skipped level {k}"
        if over:
            status += f" (over the budget from level {k})"
        return dataclasses.replace(
            result, status=status, skipped=(k,), over_budget=(k,) if over else (), budget_hit=over
        )

    monkeypatch.setattr("coex_ctrl.wbc.hqp.solve_stacked", over_budget)
    command = ctrl.step(_state(q, v))
    assert command.diagnostics["qp_status"] == 2
    assert command.diagnostics["qp_budget_hit"] == int(over)
    assert command.diagnostics["qp_levels_skipped"] == 1
    assert command.diagnostics["qp_failed"] == good.diagnostics["qp_failed"]
    np.testing.assert_allclose(command.tau, good.tau, atol=1e-9)
