"""The closed loop: a controller against the MuJoCo world, with pushes, fall detection and a trace.

Every control tick (1 kHz by default): the sensors build a ``State``; the controller returns
a ``Command``; its torques go to the motors, which saturate them at their ``ctrlrange``
exactly as MuJoCo's motors do; the physics advances ``1 / rate`` seconds (one or more
MuJoCo steps, torques held), the pushes applied at every step. The faults
(:mod:`sim.faults`) act on the sensors' readings, the motors' limits and the command's
arrival, tick by tick. A sample is recorded every
``1 / record_rate`` seconds; the touchdowns are logged every tick (:mod:`sim.touchdowns`).
The run stops at the requested duration, at a fall (the pelvis below a height, or any geom
other than a foot touching the floor), or when the controller raises or returns an invalid
command: the run then ends, the reason is reported in the outcome, and the trace so far is
kept.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from coex_ctrl.interface import Command, Controller, State
from sim.disturbances import Push, PushSchedule
from sim.faults import Fault, FaultInjector
from sim.metrics import RunOutcome
from sim.sensors import SensorConfig, Sensors
from sim.touchdowns import TouchdownLog
from sim.trace import FOOT_SITES, Recorder, Sample, Trace
from sim.world import World

__all__ = ["RunConfig", "RunResult", "run"]

REFERENCE_KEYS = ("com_ref", "zmp_ref")


@dataclass(frozen=True)
class RunConfig:
    """Closed-loop settings.

    Attributes:
        duration: simulated time, s.
        control_rate_hz: controller ticks per second; the physics timestep must divide
            the control period.
        record_rate_hz: trace samples per second; must divide the control rate.
        fall_height: the run counts as a fall when the pelvis origin drops below this, m.
        sensors: sensor options (noise, delay, contact threshold; its seed also draws
            the faults' ticks).
        faults: the faults injected (:mod:`sim.faults`), targets already checked.
    """

    duration: float = 10.0
    control_rate_hz: float = 1000.0
    record_rate_hz: float = 100.0
    fall_height: float = 0.5
    sensors: SensorConfig = field(default_factory=SensorConfig)
    faults: tuple[Fault, ...] = ()


@dataclass(frozen=True)
class RunResult:
    """What a run produced: its trace, how it ended and how long it took.

    Attributes:
        wall_time: wall time of the loop, s.
        timings: where it went, s in all: "sensors" (the state read from MuJoCo),
            "controller" (its ``step``), "simulation" (torques applied, pushes, ``mj_step``,
            the fall check) and "recording" (the trace's samples).
        fault_ticks: (K,) the ticks each of the config's faults acted on.
    """

    trace: Trace
    outcome: RunOutcome
    wall_time: float
    timings: dict[str, float] = field(default_factory=dict)
    fault_ticks: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))


def _ratio(numerator: float, denominator: float, what: str) -> int:
    ratio = numerator / denominator
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9:
        raise ValueError(f"{what}: {numerator:g} / {denominator:g} must be a positive integer")
    return n


class _Loop:
    """State of one run; ``run`` drives it."""

    def __init__(self, world: World, config: RunConfig, pushes: Sequence[Push]) -> None:
        self.world, self.config = world, config
        m = world.model
        self.m, self.d = m, world.data
        self.steps_per_tick = _ratio(
            1.0 / config.control_rate_hz, m.opt.timestep, "control period / timestep"
        )
        self.ticks_per_sample = _ratio(
            config.control_rate_hz, config.record_rate_hz, "control rate / record rate"
        )
        self.sensors = Sensors(m, world.foot_geoms, world.sole_sites, config.sensors)
        self.faults = FaultInjector(config.faults, m, list(world.foot_geoms), config.sensors.seed)
        self._previous: np.ndarray | None = None  # the last tick's command, motor order
        self.pushes = PushSchedule(m, list(pushes))
        self.push_force = np.zeros(3)
        # Motor order -> joint order: ctrl[a] drives joint dof_of[a] - 6 of the controller.
        self.joint_of_actuator = np.array(
            [m.jnt_dofadr[m.actuator_trnid[a, 0]] - 6 for a in range(m.nu)]
        )
        self.ctrl_low = m.actuator_ctrlrange[:, 0].copy()
        self.ctrl_high = m.actuator_ctrlrange[:, 1].copy()
        self.feet_geoms = set(world.foot_geoms.values())
        joint_names = [
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, m.actuator_trnid[a, 0])
            for a in range(m.nu)
        ]
        self.joint_names = [joint_names[list(self.joint_of_actuator).index(k)] for k in range(m.nu)]
        self.recorder = Recorder(
            config.record_rate_hz,
            self.joint_names,
            world.body_names,
            world.foot_half_size,
            [f.name for f in config.faults],
        )
        self.touchdowns = TouchdownLog(len(FOOT_SITES))
        self._sole_sites = [world.sole_sites[f] for f in FOOT_SITES]
        self._velocity = np.zeros((len(FOOT_SITES), 3))
        self._twist = np.zeros(6)

    def observe(self, state: State) -> None:
        """Feed the touchdown log this tick's sensed contacts, the soles' velocities and
        their sensed normal forces."""
        for k, site in enumerate(self._sole_sites):
            mujoco.mj_objectVelocity(self.m, self.d, mujoco.mjtObj.mjOBJ_SITE, site, self._twist, 0)
            self._velocity[k] = self._twist[3:]  # [angular; linear], world axes
        feet = [state.feet[f] for f in FOOT_SITES]
        self.touchdowns.update(
            state.t,
            np.array([f.contact for f in feet]),
            self._velocity,
            np.array([f.wrench[2] for f in feet]),
        )

    def apply(self, command: Command) -> tuple[np.ndarray, np.ndarray]:
        """Send the command to the motors (the previous one if this tick overruns, within
        the faults' torque limits); returns (commanded, applied) torques in joint order."""
        tau_cmd = np.asarray(command.tau, dtype=float)
        if tau_cmd.shape != (self.m.nu,) or not np.all(np.isfinite(tau_cmd)):
            raise ValueError(
                f"controller returned tau of shape {tau_cmd.shape} with values {tau_cmd}; "
                f"expected {self.m.nu} finite joint torques"
            )
        ctrl = tau_cmd[self.joint_of_actuator]
        previous, self._previous = self._previous, ctrl
        if previous is not None and self.faults.late():
            ctrl = previous
        low, high = self.faults.limits(self.ctrl_low, self.ctrl_high)
        applied = np.clip(ctrl, low, high)
        self.d.ctrl[:] = ctrl if low is self.ctrl_low else applied
        tau = np.empty(self.m.nu)
        tau[self.joint_of_actuator] = applied
        return tau_cmd, tau

    def advance(self) -> None:
        dt = self.m.opt.timestep
        for _ in range(self.steps_per_tick):
            t0 = self.d.time
            self.push_force = self.pushes.apply(self.d, t0, t0 + dt)
            mujoco.mj_step(self.m, self.d)

    def fall(self) -> str | None:
        """Why the robot has fallen, or None."""
        z = self.d.xpos[self.world.pelvis_body][2]
        if z < self.config.fall_height:
            return f"pelvis at {z:.3f} m, below {self.config.fall_height} m"
        floor = self.world.floor_geom
        for i in range(self.d.ncon):
            c = self.d.contact[i]
            other = c.geom2 if c.geom1 == floor else c.geom1 if c.geom2 == floor else None
            if other is not None and other not in self.feet_geoms:
                name = mujoco.mj_id2name(self.m, mujoco.mjtObj.mjOBJ_GEOM, other)
                return f"geom {name or other!r} touched the floor"
        return None

    def record(self, state: State, command: Command, tau_cmd: np.ndarray, tau: np.ndarray) -> None:
        d = self.d
        contacts = self.sensors.last_contacts
        sole_pos = np.array([d.site_xpos[self.world.sole_sites[f]] for f in FOOT_SITES])
        sole_rot = np.array(
            [d.site_xmat[self.world.sole_sites[f]].reshape(3, 3) for f in FOOT_SITES]
        )
        foot_force = np.array([contacts[f].force_world for f in FOOT_SITES])
        foot_cop = np.full((2, 3), np.nan)
        for k, f in enumerate(FOOT_SITES):
            w = contacts[f].wrench_sole
            if w[2] > 1e-6:
                foot_cop[k] = sole_pos[k] + sole_rot[k] @ np.array([-w[4] / w[2], w[3] / w[2], 0])
        diagnostics = {
            key: value
            for key, value in command.diagnostics.items()
            if key not in REFERENCE_KEYS and np.issubdtype(np.asarray(value).dtype, np.number)
        }
        pelvis = self.world.pelvis_body
        omega_world = d.xmat[pelvis].reshape(3, 3) @ d.qvel[3:6]
        self.recorder.append(
            Sample(
                t=state.t,
                q=np.array(d.qpos),
                v=state.v,
                body_pos=np.array(d.xpos),
                body_quat=np.array(d.xquat),
                com=np.array(d.subtree_com[pelvis]),
                com_ref=_reference(command, "com_ref"),
                zmp=state.zmp,
                zmp_ref=_reference(command, "zmp_ref"),
                sole_pos=sole_pos,
                sole_rot=sole_rot,
                foot_force=foot_force,
                foot_cop=foot_cop,
                foot_contact=np.array([state.feet[f].contact for f in FOOT_SITES]),
                tau_cmd=tau_cmd,
                tau=tau,
                push_force=self.push_force.copy(),
                push_point=self.pushes.point(d),
                torso_pitch_rate=float(omega_world[1]),
                faults=self.faults.acting.astype(float),
                diagnostics=diagnostics,
            )
        )


def _reference(command: Command, key: str) -> np.ndarray:
    value = command.diagnostics.get(key)
    return np.full(3, np.nan) if value is None else np.asarray(value, dtype=float).reshape(3)


def run(
    world: World,
    controller: Controller,
    config: RunConfig,
    pushes: Sequence[Push] = (),
    progress: Callable[[float], None] | None = None,
) -> RunResult:
    """Run ``controller`` on ``world`` from its current state (call ``world.reset`` first).

    Args:
        progress: called with the simulated time about every 0.1 s (for a progress bar).

    Returns:
        The trace, the outcome (fall, error) and the wall time. A controller exception
        (or a command that is not ``nu`` finite joint torques) ends the run; its traceback
        is in ``outcome.error``.

    Raises:
        ValueError: the timestep does not divide the control period, or the record rate
            does not divide the control rate.
    """
    loop = _Loop(world, config, pushes)
    n_ticks = round(config.duration * config.control_rate_hz)
    progress_every = max(1, round(0.1 * config.control_rate_hz))
    fell_reason, error = None, None
    t_fall = None
    spent = dict.fromkeys(("sensors", "controller", "simulation", "recording"), 0.0)
    clock = time.perf_counter
    wall0 = clock()
    mujoco.mj_forward(loop.m, loop.d)
    for k in range(n_ticks):
        t0 = clock()
        loop.faults.tick(float(loop.d.time))
        state = loop.sensors.read(loop.d, loop.faults)
        loop.observe(state)
        t1 = clock()
        try:
            command = controller.step(state)
            t2 = clock()
            tau_cmd, tau = loop.apply(command)
        except Exception:  # reported in the outcome, never hidden
            error = f"at t = {state.t:.3f} s: {traceback.format_exc()}"
            nan = np.full(loop.m.nu, np.nan)
            loop.record(state, Command(nan), nan, nan)  # the state it failed on
            break
        t3 = clock()
        if k % loop.ticks_per_sample == 0:
            loop.record(state, command, tau_cmd, tau)
        t4 = clock()
        loop.advance()
        fell_reason = loop.fall()
        t5 = clock()
        spent["sensors"] += t1 - t0
        spent["controller"] += t2 - t1
        spent["simulation"] += t3 - t2 + t5 - t4
        spent["recording"] += t4 - t3
        if fell_reason:
            t_fall = float(loop.d.time)
            break
        if progress and k % progress_every == 0:
            progress(float(loop.d.time))
    if progress:
        progress(float(loop.d.time))
    outcome = RunOutcome(
        duration=config.duration,
        t_end=float(loop.d.time),
        fell=fell_reason is not None,
        t_fall=t_fall,
        fall_reason=fell_reason,
        error=error,
    )
    trace = loop.recorder.trace(loop.touchdowns.events(), loop.touchdowns.recontacts)
    return RunResult(trace, outcome, clock() - wall0, spent, loop.faults.ticks.copy())
