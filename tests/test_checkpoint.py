"""Checkpoints: a run continued from a checkpoint is the run from the stance, bit for bit."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from same_run import assert_same_trace, untimed

from coex_ctrl.interface import Command, State
from coex_ctrl.wearer import study_wearer
from sim.disturbances import Push
from sim.experiment import scenario_checkpoint, simulate_scenario
from sim.runner import RunConfig, checkpoint, resume, run
from sim.scenario import load_scenario
from sim.trace import differences
from sim.world import build_world, standing_pose

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


class Counting:
    """Fixed torques, and the number of calls so far in the diagnostics: a controller
    with a state of its own."""

    def __init__(self, tau: np.ndarray) -> None:
        self.tau, self.calls = tau, 0

    def step(self, state: State) -> Command:
        self.calls += 1
        return Command(self.tau, {"calls": float(self.calls)})


def _standing_world():
    world = build_world(study_wearer(2))
    world.reset(standing_pose(world.robot))
    return world


def test_a_walk_resumed_with_a_push_is_the_pushed_walk_and_the_checkpoint_serves_again():
    """The paper's walk (ZIF) checkpointed unpushed at 3.3 s, resumed twice: with another
    push, then with the push of the straight run; the second is that run, sample for
    sample and metric for metric (the controller's timings aside)."""
    base = load_scenario(SCENARIOS / "paper_push.toml").replace(push_schedule="none", duration=4.0)

    def pushed(force: float):
        push = {"force": [force, 0.0, 0.0], "start": 3.5, "duration": 0.05, "body": "pelvis"}
        return base.replace(pushes=[push])

    straight, metrics, _ = simulate_scenario(pushed(300.0))
    start = scenario_checkpoint(pushed(300.0), 3.3)
    assert start.t == pytest.approx(3.3) and start.t <= 3.3
    other, _, _ = simulate_scenario(pushed(-300.0), start=start)
    assert not np.array_equal(other.trace.com, straight.trace.com)
    resumed, again, _ = simulate_scenario(pushed(300.0), start=start)
    assert resumed.outcome == straight.outcome
    assert_same_trace(straight.trace, resumed.trace)
    assert untimed(metrics) == untimed(again)


def test_a_run_that_falls_before_its_checkpoint_ends_the_same_resumed():
    world = _standing_world()
    straight = run(world, Counting(np.zeros(8)), RunConfig(duration=3.0))
    assert straight.outcome.fell
    start = checkpoint(_standing_world(), Counting(np.zeros(8)), RunConfig(duration=3.0), 2.5)
    resumed, _ = resume(start, RunConfig(duration=3.0))
    assert resumed.outcome == straight.outcome
    assert_same_trace(straight.trace, resumed.trace)


def test_a_controllers_own_state_goes_on_from_the_checkpoint():
    """The resumed run's controller is a copy of the checkpoint's: its call count goes on
    (and the checkpoint's stays where it was)."""
    start = checkpoint(_standing_world(), Counting(np.zeros(8)), RunConfig(duration=0.2), 0.1)
    first, _ = resume(start, RunConfig(duration=0.2))
    second, _ = resume(start, RunConfig(duration=0.2))
    np.testing.assert_array_equal(first.trace.diagnostics["calls"], np.arange(1, 200, 10))
    assert_same_trace(first.trace, second.trace)


@pytest.mark.parametrize(
    ("config", "pushes", "names"),
    [
        (RunConfig(duration=1.0, record_rate_hz=50.0), (), "record_rate_hz"),
        (RunConfig(duration=0.1), (), "ends before the checkpoint"),
        (RunConfig(duration=1.0), (Push("pelvis", (50.0, 0, 0), 0.1, 0.05),), "starts at 0.1 s"),
    ],
)
def test_a_run_the_checkpoint_cannot_continue_is_refused(config, pushes, names):
    start = checkpoint(_standing_world(), Counting(np.zeros(8)), RunConfig(duration=1.0), 0.2)
    with pytest.raises(ValueError, match=names):
        resume(start, config, pushes)


def test_a_checkpoint_of_another_scenario_is_refused():
    base = load_scenario(SCENARIOS / "paper_push.toml").replace(push_schedule="none", duration=0.3)
    start = scenario_checkpoint(base, 0.2)
    with pytest.raises(ValueError, match="not of this scenario"):
        simulate_scenario(base.replace(wearer=3), start=start)
    with pytest.raises(ValueError, match="pushes at 5.61 s"):
        scenario_checkpoint(base.replace(push_schedule="paper", duration=6.0), 5.7)


def test_differences_names_what_differs_and_leaves_the_timings_aside():
    result = run(_standing_world(), Counting(np.zeros(8)), RunConfig(duration=0.1))
    trace = result.trace
    assert differences(trace, trace) == []
    diagnostics = trace.diagnostics | {"solve_time": trace.diagnostics["calls"] * 0.5}
    changed = dataclasses.replace(
        trace,
        com=trace.com + np.where(np.arange(len(trace))[:, None] == 3, 1e-15, 0.0),
        diagnostics=diagnostics | {"calls": trace.diagnostics["calls"] + 1.0},
    )
    assert differences(trace, changed) == ["com", "diagnostics.calls"]


def test_a_resumed_runs_timings_are_its_own_ticks():
    start = checkpoint(_standing_world(), Counting(np.zeros(8)), RunConfig(duration=0.3), 0.2)
    resumed, _ = resume(start, RunConfig(duration=0.3))
    assert 0.0 < sum(resumed.timings.values()) <= resumed.wall_time
