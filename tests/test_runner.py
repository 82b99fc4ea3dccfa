"""The closed loop: motor saturation, fall detection, and controller failures never hidden."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from coex_ctrl.interface import Command, State
from coex_ctrl.wearer import study_wearer
from sim.log import write_rrd
from sim.metrics import compute_metrics, write_metrics
from sim.runner import RunConfig, run
from sim.world import build_world, standing_pose


@pytest.fixture(scope="module")
def world():
    return build_world(study_wearer(2))


def _reset(world) -> None:
    world.reset(standing_pose(world.robot))


class Constant:
    """Commands fixed torques; raises or returns NaN after ``fail_at`` s if asked."""

    def __init__(self, tau: np.ndarray, fail_at: float | None = None, how: str = "raise"):
        self.tau, self.fail_at, self.how = tau, fail_at, how
        self.calls = 0

    def step(self, state: State) -> Command:
        self.calls += 1
        if self.fail_at is not None and state.t >= self.fail_at:
            if self.how == "raise":
                raise RuntimeError("solver exploded")
            return Command(np.full(8, np.nan))
        return Command(self.tau, {"calls": float(self.calls)})


def test_motors_saturate_at_their_torque_limits(world) -> None:
    """Commanded ±1000 N m reach MuJoCo as ±ctrlrange; the trace keeps both."""
    _reset(world)
    tau = np.array([1000.0, -1000.0] * 4)
    result = run(world, Constant(tau), RunConfig(duration=0.02, record_rate_hz=1000.0))
    limits = world.model.actuator_ctrlrange[:, 1]
    np.testing.assert_allclose(result.trace.tau_cmd[0], tau)
    np.testing.assert_allclose(np.abs(result.trace.tau[0]), limits)
    np.testing.assert_allclose(np.abs(world.data.actuator_force), limits)


def test_zero_torque_falls_and_reports_when_and_why(world) -> None:
    _reset(world)
    result = run(world, Constant(np.zeros(8)), RunConfig(duration=5.0))
    o = result.outcome
    assert o.fell and 0.0 < o.t_fall < 5.0
    assert "floor" in o.fall_reason or "pelvis" in o.fall_reason
    assert result.trace.t[-1] <= o.t_fall


@pytest.mark.parametrize("how", ["raise", "nan"])
def test_controller_failure_ends_the_run_reported_with_the_trace_so_far(
    world, how: str, tmp_path: Path
) -> None:
    """An exception (or NaN torques) at 0.3 s ends the run there; the error and its traceback
    are in the outcome and the metrics; the log and metrics of the first 0.3 s are written."""
    _reset(world)
    hold = standing_pose(world.robot)
    result = run(world, Constant(np.zeros(8), fail_at=0.3, how=how), RunConfig(duration=2.0))
    o = result.outcome
    assert not o.fell and o.t_end == pytest.approx(0.3, abs=2e-3)
    assert ("solver exploded" if how == "raise" else "finite") in o.error
    assert "Traceback" in o.error and "0.300 s" in o.error
    assert result.trace.t[-1] == pytest.approx(0.3, abs=2e-3)
    assert hold.shape == result.trace.q[0].shape
    metrics = compute_metrics(result.trace, o)
    assert metrics["outcome"]["error"] == o.error
    write_metrics(tmp_path / "m.json", metrics)
    write_rrd(tmp_path / "r.rrd", result.trace, world.model)
    assert (tmp_path / "m.json").exists() and (tmp_path / "r.rrd").exists()


def test_control_rate_holds_commands_between_ticks(world) -> None:
    """At 500 Hz the controller is called half as often as the 1 kHz physics steps."""
    _reset(world)
    controller = Constant(np.zeros(8))
    run(world, controller, RunConfig(duration=0.1, control_rate_hz=500.0))
    assert controller.calls == 50


def test_rates_that_do_not_divide_are_refused(world) -> None:
    _reset(world)
    with pytest.raises(ValueError, match="record rate"):
        run(world, Constant(np.zeros(8)), RunConfig(duration=0.1, record_rate_hz=300.0))


def test_the_loops_wall_time_is_split_into_its_parts(world) -> None:
    """``timings`` has the sensors, controller, simulation and recording, each spent
    (positive), and together no more than the loop's wall time; a slow controller shows."""

    class Slow(Constant):
        def step(self, state: State) -> Command:
            t0 = time.perf_counter()
            while time.perf_counter() - t0 < 1e-3:  # 1 ms of work per tick
                pass
            return super().step(state)

    _reset(world)
    result = run(world, Slow(np.zeros(8)), RunConfig(duration=0.1))
    spent = result.timings
    assert set(spent) == {"sensors", "controller", "simulation", "recording"}
    assert all(v > 0.0 for v in spent.values())
    assert sum(spent.values()) <= result.wall_time
    assert spent["controller"] >= 0.1  # 100 ticks of at least 1 ms
