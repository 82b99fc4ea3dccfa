"""The walking controller: phase machine, swing, lateral rocking, on the closed loop.

The walk is not yet robust to the nominal wearer's model (see the README's walking
status); these tests pin down what already holds with the simulated wearer's own model.
"""

from __future__ import annotations

import numpy as np
import pytest

from coex_ctrl.gait import GaitParameters
from coex_ctrl.model import RobotModel
from coex_ctrl.walking import PHASES, WalkingConfig, WalkingController
from sim.runner import RunConfig, run
from sim.subjects import coupled_spec, study_wearer
from sim.world import WorldConfig, build_world, standing_pose

GAIT = GaitParameters(step_length=0.08, n_steps=10, first_swing="left")


@pytest.fixture(scope="module")
def first_steps() -> tuple[WalkingController, object]:
    """Wearer 2 takes its first three steps, the controller with wearer 2's own model."""
    wearer = study_wearer(2)
    world = build_world(wearer, WorldConfig())
    world.reset(standing_pose(world.robot))
    model = RobotModel.from_mujoco(coupled_spec(wearer).compile())
    controller = WalkingController(
        model, standing_pose(model)[7:], WalkingConfig(gait=GAIT, feedback="zif")
    )
    result = run(world, controller, RunConfig(duration=4.6))
    return controller, result


def test_first_steps_do_not_fall(first_steps) -> None:
    controller, result = first_steps
    assert not result.outcome.fell, result.outcome.fall_reason
    assert result.outcome.error is None
    assert controller.step_index >= 3


def test_swing_feet_land_within_a_centimetre_of_the_plan(first_steps) -> None:
    controller, _ = first_steps
    for k in (0, 1):
        landed, planned = controller.landed[k][:2], controller.plan.steps[k].position
        assert np.linalg.norm(landed - planned) < 0.01, (k, landed, planned)


def test_phases_follow_the_plan(first_steps) -> None:
    """Double stance, right support (the left foot swings first), double, left support."""
    _, result = first_steps
    phase = result.trace.diagnostics["phase"].astype(int)
    sequence = [int(p) for k, p in enumerate(phase) if k == 0 or p != phase[k - 1]]
    assert sequence[:4] == [PHASES["double"], PHASES["right"], PHASES["double"], PHASES["left"]]


def test_lateral_cop_stays_in_the_stance_sole(first_steps) -> None:
    """The lateral law asks for a CoP inside the stance sole (2 mm from its inner edge)."""
    controller, result = first_steps
    d = result.trace.diagnostics
    phase, cop = d["phase"].astype(int), d["lateral_cop"]
    half = controller.half_width
    for side, sign in (("left", 1.0), ("right", -1.0)):
        u = sign * (cop[phase == PHASES[side]] - controller.y_mid)
        assert u.size > 0
        assert np.all(u >= half - 0.07 + 0.002 - 1e-12) and np.all(u <= half + 1e-12)


def test_walking_refuses_native_daqp() -> None:
    model = RobotModel.from_mujoco(coupled_spec(study_wearer(2)).compile())
    with pytest.raises(ValueError, match="damped"):
        WalkingController(model, standing_pose(model)[7:], WalkingConfig(solver="daqp"))
