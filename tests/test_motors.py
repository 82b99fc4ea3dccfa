"""The motor monitor (coex_ctrl.motors): a motor is failed after ``ticks`` consecutive
ticks short of its commands by more than the share and floor, never on shorter or smaller
shortfalls or on a measurement as old as the lag, and its capacity is the largest torque
it delivered meanwhile."""

from __future__ import annotations

import numpy as np
import pytest

from coex_ctrl.motors import MotorMonitor

LIMIT = np.array([100.0, 200.0, 300.0])


def _run(monitor: MotorMonitor, commanded: np.ndarray, measured: np.ndarray, n: int) -> list[bool]:
    return [monitor.update(0.001 * k, commanded, measured) for k in range(n)]


def test_a_limp_motor_fails_after_its_ticks_with_no_capacity() -> None:
    monitor = MotorMonitor(LIMIT, ticks=5, share=0.2, floor=5.0)
    commanded = np.array([50.0, -80.0, 10.0])
    measured = np.array([50.0, 0.0, 10.0])  # the second motor delivers nothing
    assert _run(monitor, commanded, measured, 4) == [False] * 4
    assert not monitor.failed.any()
    assert monitor.update(0.004, commanded, measured)
    np.testing.assert_array_equal(monitor.failed, [False, True, False])
    np.testing.assert_array_equal(monitor.capacity, [100.0, 0.0, 300.0])
    assert monitor.detected_at[1] == pytest.approx(0.004)
    assert not monitor.update(0.005, commanded, measured)  # found once


def test_a_weak_motor_capacity_is_what_it_delivered() -> None:
    monitor = MotorMonitor(LIMIT, ticks=3, share=0.2, floor=5.0)
    delivered = [90.0, 95.0, 100.0]  # saturating at half of the 200 N m limit
    for k, d in enumerate(delivered):
        monitor.update(0.001 * k, np.array([0.0, -180.0, 0.0]), np.array([0.0, -d, 0.0]))
    assert monitor.failed[1] and monitor.capacity[1] == pytest.approx(100.0)


def test_no_failure_within_the_share_floor_or_beyond_the_limit() -> None:
    monitor = MotorMonitor(LIMIT, ticks=2, share=0.2, floor=5.0)
    commanded = np.array([50.0, 150.0, 1000.0])
    # 19 % short (+ the floor), more than asked, and the limit saturating a command above it
    measured = np.array([50.0 * 0.81 - 4.9, 160.0, 300.0])
    assert not any(_run(monitor, commanded, measured, 10))
    assert not monitor.failed.any()


def test_a_shortfall_must_last_its_ticks_in_a_row() -> None:
    monitor = MotorMonitor(LIMIT, ticks=3)
    commanded = np.array([60.0, 0.0, 0.0])
    for k in range(12):
        measured = np.array([0.0 if k % 3 else 60.0, 0.0, 0.0])  # two short, one right
        assert not monitor.update(0.001 * k, commanded, measured)
    # a torque of the other sign than the command's is short of it too
    assert _run(MotorMonitor(LIMIT, ticks=3), commanded, np.array([-10.0, 0.0, 0.0]), 3)[-1]


def test_a_measurement_as_old_as_the_lag_is_not_short() -> None:
    """A torque ramping up, measured two ticks late (a sensor delay): within ``lag`` = 2
    the measurement matches an earlier command; with no lag it is short."""
    commands = [np.array([2.0 * k, 0.0, 0.0]) for k in range(40)]
    for lag, fails in ((2, False), (0, True)):
        monitor = MotorMonitor(LIMIT, ticks=3, share=0.05, floor=1.0, lag=lag)
        for k in range(2, 40):
            monitor.update(0.001 * k, commands[k], commands[k - 2])
        assert monitor.failed[0] == fails


def test_nothing_to_compare_and_bad_settings() -> None:
    monitor = MotorMonitor(LIMIT)
    assert not monitor.update(0.0, None, np.zeros(3))
    assert not monitor.update(0.0, np.zeros(3), None)
    for bad in ({"ticks": 0}, {"share": 1.0}, {"share": -0.1}, {"floor": -1.0}, {"lag": -1}):
        with pytest.raises(ValueError, match="expected ticks >= 1"):
            MotorMonitor(LIMIT, **bad)
