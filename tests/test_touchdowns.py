"""The touchdown log (rises of the sensed contact flags, the sole's speed before, the
impact) and how a walk's soles come down and leave the floor."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from sim import experiment
from sim.scenario import load_scenario
from sim.touchdowns import TOUCHDOWN_COLUMNS, TouchdownLog, touchdown_summary

FREE = Path(__file__).resolve().parent.parent / "scenarios" / "paper_free.toml"


def test_log_counts_touchdowns_recontacts_speeds_and_impacts():
    """Foot 0 stands throughout; foot 1 lifts at 0.1 s, lands at 0.5 s coming down at
    0.2 m/s and 0.5 m/s forwards, bounces off for 20 ms at 0.53 s (a re-contact), and its
    force peaks at 900 N 30 ms after landing, 1500 N only after the 50 ms window."""
    log = TouchdownLog(2, gap=0.1, impact_window=0.05)
    for k in range(800):
        t = 0.001 * k
        airborne = 0.1 <= t < 0.5 or 0.53 <= t < 0.55
        contact = np.array([True, not airborne])
        velocity = np.zeros((2, 3))
        if 0.1 <= t < 0.5:
            velocity[1] = [0.5, 0.0, -0.2]
        force = np.array([600.0, 0.0 if airborne else 400.0])
        if abs(t - 0.53) < 5e-4:
            force[1] = 900.0
        if abs(t - 0.56) < 5e-4:
            force[1] = 1500.0
        log.update(t, contact, velocity, force)
    events = log.events()
    assert events.shape == (1, len(TOUCHDOWN_COLUMNS))
    t, foot, down, along, impact = events[0]
    assert t == pytest.approx(0.5) and foot == 1
    assert down == pytest.approx(0.2) and along == pytest.approx(0.5)
    assert impact == 900.0
    assert log.recontacts == 1
    summary = touchdown_summary(events, log.recontacts)
    assert summary["count"] == 1 and summary["recontacts"] == 1
    assert summary["impact"] == {"median": 900.0, "max": 900.0}
    assert touchdown_summary(events, 0, t_start=1.0)["speed_down"] is None


def test_the_first_tick_is_no_touchdown():
    log = TouchdownLog(2)
    log.update(0.0, np.array([True, True]), np.zeros((2, 3)), np.full(2, 500.0))
    log.update(0.001, np.array([True, True]), np.zeros((2, 3)), np.full(2, 500.0))
    assert log.events().shape == (0, 5) and log.recontacts == 0


@pytest.fixture(scope="module")
def free_walk():
    """The paper's free walk, wearer 8, 5 s, traced at 1 kHz."""
    scenario = load_scenario(FREE)
    scenario = scenario.replace(
        wearer=8, duration=5.0, log=dataclasses.replace(scenario.log, rate_hz=1000.0)
    )
    result, metrics, world = experiment.simulate_scenario(scenario)
    return result.trace, metrics, float(world.model.body_subtreemass[0]) * 9.81


def test_a_walk_logs_one_touchdown_a_step_with_the_soles_speed_before_it(free_walk):
    """One touchdown a step taken; each one's speeds match a backward difference of the
    traced sole positions over the tick before the contact (to 0.03 m/s; the log's are
    MuJoCo's site velocities), and its impact is the largest normal force the trace has
    for that sole in the 50 ms after (to 10 %; the log reads the sensor, the trace
    MuJoCo's contact force). The soles land slowly: at most 0.05 m/s down and 0.02 m/s
    along the floor at the first sensed contact (the walking-quality targets; 0.041 and
    0.005 at most here), with an impact under two weights."""
    trace, metrics, weight = free_walk
    events = trace.touchdowns
    assert len(events) == metrics["diagnostics"]["steps_done"]["max"] > 0
    assert metrics["touchdowns"]["count"] == len(events)
    for t, foot, down, along, impact in events:
        i = int(np.flatnonzero(np.isclose(trace.t, t))[0])
        assert trace.foot_contact[i, int(foot)] and not trace.foot_contact[i - 1, int(foot)]
        v = (trace.sole_pos[i - 1, int(foot)] - trace.sole_pos[i - 2, int(foot)]) / 0.001
        assert down == pytest.approx(-v[2], abs=0.03)
        assert along == pytest.approx(np.hypot(v[0], v[1]), abs=0.03)
        window = trace.foot_force[i : i + 51, int(foot), 2]
        assert impact == pytest.approx(window.max(), rel=0.1)
        assert down <= 0.05 and along <= 0.02, (t, down, along)
        assert impact < 2.0 * weight, (t, impact)


def test_a_liftoff_hands_the_load_over_along_the_ramp(free_walk):
    """Over the 50 ms release ramp before each liftoff, the trailing sole's normal force
    stays under its ramp, the force it had when the ramp began scaled down linearly to
    zero (within 0.1 weights; 66 N at most here), and the two soles together carry 0.85 to
    1.2 weights (0.95 to 1.13 here): no kick. Before the release bound and axes of
    docs/experiments/032-liftoff-and-leg-momentum.md the trailing sole dropped its load
    in the first 10 ms of the ramp and the soles carried up to 1.6 weights. The ramp's
    last 3 ticks are left out: the floor's contact compliance lags there."""
    trace, _, weight = free_walk
    ramp = 50
    phase = trace.diagnostics["phase"]
    liftoffs = [i for i in np.flatnonzero(np.diff(phase) != 0) + 1 if phase[i] > 0]
    assert len(liftoffs) >= 4
    for i in liftoffs:
        trailing = 1 if phase[i] == 1 else 0  # left support: the right sole lifts off
        force = trace.foot_force[i - ramp : i - 2, :, 2]
        bound = force[0, trailing] * (1.0 - np.arange(len(force)) / ramp)
        assert (force[:, trailing] - bound).max() < 0.1 * weight, trace.t[i]
        total = force.sum(axis=1) / weight
        assert total.min() >= 0.85 and total.max() <= 1.2, (trace.t[i], total.min(), total.max())
