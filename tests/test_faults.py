"""Injected faults (``[[faults]]``, sim.faults): validated like the rest of a scenario;
each kind changes exactly what it names, inside its window only, on the share of ticks
its severity gives; the run records when each acted."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from coex_ctrl.interface import Command, State
from sim.experiment import simulate_scenario
from sim.faults import Fault, FaultInjector
from sim.runner import RunConfig, run
from sim.scenario import ScenarioError, load_scenario, parse_scenario
from sim.sensors import SensorConfig, Sensors
from sim.world import robot_motor_joints, standing_pose

WALK = Path(__file__).resolve().parent.parent / "scenarios" / "walk.toml"


def _scenario(**fault) -> dict:
    return {"name": "f", "faults": [fault]}


def test_faults_are_checked_key_by_key() -> None:
    ok = {"kind": "ft_dropout", "target": "l_sole", "start": 1.0, "duration": 0.5}
    s = parse_scenario(_scenario(**ok))
    assert s.all_faults() == (Fault("ft_dropout", "l_sole", 1.0, 0.5, 1.0),)
    cases = {
        "faults[0].kind: expected one of": ok | {"kind": "sensor_fire"},
        "faults[0].target: 'l_knee' cannot have a ft_dropout fault; expected one of "
        "['l_sole', 'r_sole']": ok | {"target": "l_knee"},
        "faults[0].target: 'l_sole' cannot have a motor_weak fault": ok | {"kind": "motor_weak"},
        "faults[0].target: 'l_sole' cannot have a tick_overrun fault; expected one of "
        "['controller']": ok | {"kind": "tick_overrun"},
        "faults[0].severity: expected a value in [0, 1]": ok | {"severity": 1.5},
        "faults[0].duration: expected a value in [0.001, 10000]": ok | {"duration": 0.0},
        "faults[0]: missing key 'start'": {k: v for k, v in ok.items() if k != "start"},
        "unknown key 'faults[0].sole'": ok | {"sole": "l_sole"},
    }
    for message, fault in cases.items():
        with pytest.raises(ScenarioError, match=message.replace("[", r"\[").replace("]", r"\]")):
            parse_scenario(_scenario(**fault))
    joint = robot_motor_joints()[0]
    assert parse_scenario(_scenario(**ok | {"kind": "encoder_freeze", "target": joint}))


def _injector(world, *faults: Fault, seed: int = 0) -> FaultInjector:
    return FaultInjector(faults, world.model, list(world.foot_geoms), seed)


def _read(world, injector: FaultInjector | None, t: float) -> State:
    sensors = Sensors(world.model, world.foot_geoms, world.sole_sites, SensorConfig())
    if injector is not None:
        injector.tick(t)
    return sensors.read(world.data, injector)


def test_a_dead_foot_sensor_reads_zeros_and_the_zmp_is_the_other_soles(settled) -> None:
    exact = _read(settled, None, 0.0)
    dead = _injector(settled, Fault("ft_dropout", "l_sole", 0.0, 1.0, 1.0))
    state = _read(settled, dead, 0.5)
    left, right = state.feet["l_sole"], state.feet["r_sole"]
    np.testing.assert_array_equal(left.wrench, np.zeros(6))
    assert not left.contact and np.isnan(left.cop).all()
    np.testing.assert_array_equal(right.wrench, exact.feet["r_sole"].wrench)
    np.testing.assert_array_equal(state.q, exact.q)
    # the ZMP of the right sole alone: its CoP in world on the ground
    d, site = settled.data, settled.sole_sites["r_sole"]
    R = d.site_xmat[site].reshape(3, 3)
    cop = d.site_xpos[site] + R @ np.array([*right.cop, 0.0])
    np.testing.assert_allclose(state.zmp[:2], cop[:2], atol=1e-4)  # the sole a hair off z=0
    # outside the window the reading is the exact one, to the bit
    state = _read(settled, dead, 1.0)
    np.testing.assert_array_equal(state.feet["l_sole"].wrench, exact.feet["l_sole"].wrench)
    np.testing.assert_array_equal(state.zmp, exact.zmp)


def test_frozen_sensors_repeat_the_last_delivered_reading(settled) -> None:
    m, d = settled.model, mujoco.MjData(settled.model)
    d.qpos[:], d.qvel[:] = settled.data.qpos, settled.data.qvel
    joint = "l_knee"
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)
    qa, da = m.jnt_qposadr[j], m.jnt_dofadr[j]
    injector = FaultInjector(
        [
            Fault("ft_freeze", "r_sole", 0.0095, 1.0, 1.0),
            Fault("encoder_freeze", joint, 0.0095, 1.0, 1.0),
        ],
        m,
        list(settled.foot_geoms),
        0,
    )
    sensors = Sensors(m, settled.foot_geoms, settled.sole_sites, SensorConfig())
    readings = []
    for _ in range(30):  # zero torques: the legs fold, every reading moves
        injector.tick(d.time)
        readings.append(sensors.read(d, injector))
        mujoco.mj_step(m, d)
    before, frozen = readings[9], readings[10:]  # the window opens at the 11th tick
    for state in frozen:
        np.testing.assert_array_equal(state.feet["r_sole"].wrench, before.feet["r_sole"].wrench)
        assert state.q[qa] == before.q[qa] and state.v[da] == 0.0
    assert d.qpos[qa] != before.q[qa]  # the joint itself moved meanwhile
    assert not np.array_equal(frozen[-1].feet["l_sole"].wrench, before.feet["l_sole"].wrench)
    assert list(injector.ticks) == [20, 20]


def test_severity_is_the_share_of_ticks_acted_on_and_seeded(settled) -> None:
    fault = Fault("ft_dropout", "l_sole", 0.0, 10.0, 0.3)
    acted = []
    for seed in (0, 0, 1):
        injector = _injector(settled, fault, seed=seed)
        flags = []
        for k in range(2000):
            injector.tick(k * 1e-3)
            flags.append(bool(injector.acting[0]))
        acted.append(flags)
    assert acted[0] == acted[1] and acted[0] != acted[2]
    share = np.mean(acted[0])
    assert abs(share - 0.3) < 4 * np.sqrt(0.3 * 0.7 / 2000)  # binomial, 4 SD


class Ramp:
    """Commands torque k (N m) on every joint at tick k."""

    def __init__(self) -> None:
        self.k = 0

    def step(self, state: State) -> Command:
        self.k += 1
        return Command(np.full(8, float(self.k)))


class Recording(Ramp):
    """A :class:`Ramp` that keeps every measured joint torque."""

    def __init__(self) -> None:
        super().__init__()
        self.measured: list[np.ndarray] = []

    def step(self, state: State) -> Command:
        self.measured.append(state.tau.copy())
        return super().step(state)


def test_the_torque_sensors_read_what_the_motors_delivered(settled) -> None:
    world = settled
    world.reset(standing_pose(world.robot))
    joints = robot_motor_joints()
    faults = (
        Fault("motor_weak", joints[0], 0.0, 1.0, 0.75),
        Fault("torque_dropout", joints[2], 0.02, 0.03, 1.0),
    )
    controller = Recording()
    result = run(world, controller, RunConfig(duration=0.1, record_rate_hz=1000.0, faults=faults))
    trace = result.trace
    measured = np.array(controller.measured)  # tick k reads what tick k - 1's command gave
    dropped = (trace.t[1:] >= 0.02 - 1e-9) & (trace.t[1:] < 0.05 - 1e-9)
    delivered = trace.tau[:-1].copy()
    delivered[dropped, trace.joint_names.index(joints[2])] = 0.0
    np.testing.assert_allclose(measured[1:], delivered, atol=1e-9)
    j0 = trace.joint_names.index(joints[0])
    assert measured[-1, j0] < trace.tau_cmd[-2, j0]  # the weak motor's torque, not the command


def test_weak_motors_and_overrunning_ticks(settled) -> None:
    world = settled
    world.reset(standing_pose(world.robot))
    joints = robot_motor_joints()
    faults = (
        Fault("motor_weak", joints[0], 0.0, 1.0, 0.75),
        Fault("motor_weak", joints[1], 0.0, 1.0, 1.0),
        Fault("tick_overrun", "controller", 0.05, 0.05, 1.0),
    )
    config = RunConfig(duration=0.2, record_rate_hz=1000.0, faults=faults)
    result = run(world, Ramp(), config)
    trace, m = result.trace, world.model
    limits = {
        mujoco.mj_id2name(
            m, mujoco.mjtObj.mjOBJ_JOINT, m.actuator_trnid[a, 0]
        ): m.actuator_ctrlrange[a]
        for a in range(m.nu)
    }
    scale = {joints[0]: 0.25, joints[1]: 0.0}
    late = (trace.t >= 0.05 - 1e-9) & (trace.t < 0.1 - 1e-9)
    # in the overrun window the motors get the previous tick's command; outside, this one's
    sent = trace.tau_cmd - late[:, None]
    for j, joint in enumerate(trace.joint_names):
        low, high = scale.get(joint, 1.0) * limits[joint]
        np.testing.assert_array_equal(trace.tau[:, j], np.clip(sent[:, j], low, high))
    j0 = trace.joint_names.index(joints[0])
    assert trace.tau_cmd[:, j0].max() > 0.25 * limits[joints[0]][1]  # the weak limit acted
    assert trace.fault_names == [f.name for f in faults]
    np.testing.assert_array_equal(trace.faults[:, 2], late.astype(float))
    assert list(result.fault_ticks) == [200, 200, 50]


# In the first step's single support of scenarios/walk.toml (the left sole swings from
# 3.02 to 3.35 s, the right one stands): what the walk rides out (a limp stance knee
# buckles the stance leg: that is the controlled stop's to answer, below).
RIDDEN_OUT = {
    "the stance sole's sensor dead": ("ft_dropout", "r_sole", 1.0, 1.0),
    "the swing sole's sensor dead through its touchdown and after": (
        "ft_dropout",
        "l_sole",
        1.0,
        1.0,
    ),
    "the stance sole's sensor frozen": ("ft_freeze", "r_sole", 0.5, 1.0),
    "the stance knee's encoder frozen": ("encoder_freeze", "r_knee", 0.3, 1.0),
    "the stance knee at half its torque": ("motor_weak", "r_knee", 0.3, 0.5),
    "every command a tick late": ("tick_overrun", "controller", 0.5, 1.0),
}
# How soon after a dead sensor's window opens the controller suspects it, s: the stance
# sole's at once (sensor_ticks, within a 10 ms sample), the swing sole's at its touchdown,
# forced after max_delay (0.15 s) past the planned one (3.35 s).
DETECTED_WITHIN = {"ft_dropout r_sole": 0.01, "ft_dropout l_sole": 3.35 + 0.15 + 0.01 - 3.05}


@pytest.mark.parametrize("case", list(RIDDEN_OUT))
def test_the_walk_rides_out_each_kind_of_fault(case: str) -> None:
    kind, target, duration, severity = RIDDEN_OUT[case]
    scenario = load_scenario(WALK).replace(
        duration=5.0,
        faults=[
            {"kind": kind, "target": target, "start": 3.05, "duration": duration,
             "severity": severity}
        ],
    )  # fmt: skip
    result, metrics, _ = simulate_scenario(scenario)
    assert metrics["outcome"]["error"] is None and not metrics["outcome"]["fell"]
    (fault,) = metrics["faults"]
    assert fault["ticks_acted"] == round(duration * 1000)  # every tick of the window
    assert result.trace.faults[:, 0].sum() == round(duration * 100)  # the 100 Hz samples
    assert metrics["diagnostics"]["steps_done"]["max"] >= 3  # walks on
    assert metrics["diagnostics"]["qp_failed"]["max"] == 0
    if kind == "ft_dropout":
        assert 0.0 <= fault["detected_after"] <= DETECTED_WITHIN[f"{kind} {target}"]


# Where the walk cannot go on: the stance knee limp from early in single support (the
# walk falls at 3.45 s without the stop), or from the double support before it; the
# knee's torque sensor dead, which the controller cannot tell from a limp motor.
STOPPED = {
    "the stance knee limp in single support": ("motor_weak", "r_knee", 3.05),
    "the knee limp in double support": ("motor_weak", "r_knee", 2.85),
    "the stance knee's torque sensor dead": ("torque_dropout", "r_knee", 3.05),
}


@pytest.mark.parametrize("case", list(STOPPED))
def test_a_motor_the_walk_cannot_go_on_with_ends_in_a_controlled_stop(case: str) -> None:
    """Found within the monitor's ticks, no further step (the swing sole straight down),
    then both soles flat, the pelvis up and the CoM still for 1 s: never a fall or an
    exception."""
    kind, target, start = STOPPED[case]
    fault = {"kind": kind, "target": target, "start": start, "duration": 3.0}
    result, metrics, _ = simulate_scenario(
        load_scenario(WALK).replace(duration=start + 1.9, faults=[fault])
    )
    assert metrics["outcome"]["error"] is None and not metrics["outcome"]["fell"]
    assert 0.0 <= metrics["faults"][0]["detected_after"] <= 0.01  # 5 ticks, a 10 ms sample
    stop = metrics["stop"]
    assert stop["stopped"] and stop["held_for"] >= 1.0
    assert start < stop["stopping_at"] <= start + 0.01
    assert metrics["diagnostics"]["steps_done"]["max"] <= 1  # the swing of 3.02 s at most
    trace = result.trace
    after = trace.t >= stop["held_from"]
    assert trace.foot_contact[after].all()
