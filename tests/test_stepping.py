"""The stance that steps (coex_ctrl.walking.stepping): the capture point, the trigger, and
closed-loop runs of scenarios/stance_stepping.toml: a quiet stance never steps, a forward
push that fells the stance alone is answered by steps after which the robot stands
again, a sideways push is met without a step."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from coex_ctrl import kinematics
from coex_ctrl.walking import WalkingController
from coex_ctrl.walking.stepping import SteppingController, capture_point
from sim import experiment
from sim.disturbances import Push
from sim.runner import run
from sim.scenario import ScenarioError, load_scenario, parse_scenario
from sim.stops import HOLD, held

SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "stance_stepping.toml"


@pytest.fixture(scope="module")
def model():
    """The scenario's controller model (the exo and the nominal wearer)."""
    s = load_scenario(SCENARIO)
    return experiment.controller_model(s, experiment.make_world(s).wearer)


def test_the_capture_point_of_a_translating_robot_is_ahead_by_its_speed_over_omega(model) -> None:
    """A base translating at ``u`` (base axes) with the joints still: the CoM moves at
    ``R u``, and the capture point is ``c + R u / ω`` with ``ω = √(g / (c_z - ground))``."""
    rng = np.random.default_rng(3)
    q = np.zeros(model.nq)
    q[2] = 0.95
    axis = rng.normal(size=3)
    angle = 0.3
    q[3:7] = [np.cos(angle / 2), *(np.sin(angle / 2) * axis / np.linalg.norm(axis))]
    q[7:] = rng.uniform(-0.2, 0.2, model.nv - 6)
    u = np.array([0.4, -0.2, 0.1])
    v = np.concatenate((u, np.zeros(model.nv - 3)))
    kin = kinematics.compute(model, q, v)
    w, x, y, z = q[3:7]
    R = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip
    ground, g = 0.02, 9.81
    omega = np.sqrt(g / (kin.com[2] - ground))
    expected = kin.com[:2] + (R @ u)[:2] / omega
    np.testing.assert_allclose(capture_point(kin, v, ground, g), expected, atol=1e-12)
    with pytest.raises(ValueError, match="expected a height above zero"):
        capture_point(kin, v, kin.com[2] + 0.01, g)  # a CoM below its soles: no pendulum


def _run(push: tuple[float, float, float] | None, stepping: bool = True, duration: float = 5.0):
    """The scenario for ``duration`` s, wearer 2, with a 0.05 s pulse of ``push`` N s at
    the pelvis at 1 s (None: no push); ``stepping`` off: the same stance without steps."""
    s = load_scenario(SCENARIO)
    s = replace(s, pushes=[], controller=replace(s.controller, stepping=stepping))
    s = s.replace(duration=duration)
    world = experiment.make_world(s)
    controller = experiment.build_controller(s, experiment.controller_model(s, world.wearer))
    pushes = [] if push is None else [Push("pelvis", tuple(np.array(push) / 0.05), 1.0, 0.05, 0.01)]
    result = run(world, controller, experiment.run_config(s), pushes)
    return controller, result


def _stands_at_the_end(result) -> bool:
    """Both soles flat and loaded, the pelvis up and the CoM still for the last second."""
    trace = result.trace
    last = trace.t >= trace.t[-1] - HOLD
    return bool(held(trace)[last].all())


def test_a_quiet_stance_never_steps_and_its_soles_stay() -> None:
    controller, result = _run(None, duration=3.0)
    assert isinstance(controller, SteppingController)
    assert not result.outcome.fell and result.outcome.error is None
    assert controller.recoveries == 0 and controller.standing()
    soles = result.trace.sole_pos
    assert np.abs(soles[-1, :, :2] - soles[0, :, :2]).max() < 1e-3
    assert _stands_at_the_end(result)


def test_a_forward_push_that_fells_the_stance_is_answered_by_steps_then_stance() -> None:
    """The scenario as shipped: 60 N s forward at 1 s, beyond what the stance rides out
    for this wearer."""
    stance, alone = _run((60.0, 0.0, 0.0), stepping=False, duration=3.0)
    assert isinstance(stance, WalkingController) and alone.outcome.fell
    result, metrics, _ = experiment.simulate_scenario(load_scenario(SCENARIO))
    assert not result.outcome.fell and result.outcome.error is None
    stepping = metrics["stepping"]
    assert stepping["recoveries"] >= 1 and 1.0 <= stepping["first_at"] < 1.1
    assert stepping["standing_again"] and _stands_at_the_end(result)
    soles = result.trace.sole_pos
    assert soles[-1, :, 0].max() - soles[0, :, 0].max() > 0.1  # a step forward
    assert result.trace.diagnostics["stepping"].max() == 1.0
    assert result.trace.diagnostics["stepping"][-1] == 0.0  # standing at the end


def test_a_sideways_push_is_met_without_a_step() -> None:
    controller, result = _run((0.0, 30.0, 0.0), duration=3.0)
    assert not result.outcome.fell
    assert controller.recoveries == 0


def test_a_stepping_scenario_needs_a_walking_feedback_on_a_plan_of_no_steps() -> None:
    with pytest.raises(ScenarioError, match="gait.n_steps = 0"):
        parse_scenario({"controller": {"name": "zif", "stepping": True}})
    with pytest.raises(ScenarioError, match="controller.name 'balance'"):
        parse_scenario({"controller": {"name": "balance", "stepping": True},
                        "gait": {"n_steps": 0}})  # fmt: skip
    with pytest.raises(ScenarioError, match="controller.capture_margin"):
        parse_scenario({"controller": {"name": "zif", "stepping": True, "capture_margin": 0.5},
                        "gait": {"n_steps": 0}})  # fmt: skip


def test_a_capture_margin_out_of_range_is_refused(model) -> None:
    with pytest.raises(ValueError, match="capture_margin must be in"):
        SteppingController(model, np.zeros(model.nv - 6), capture_margin=-0.01)
