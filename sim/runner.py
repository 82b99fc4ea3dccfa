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

A :class:`Checkpoint` keeps the whole loop at a tick of a run without pushes;
:func:`resume` continues a copy of it with pushes that start from then on, the same run
as from the start, so runs that share their first seconds walk them once
(docs/experiments/044-checkpoints.md).
"""

from __future__ import annotations

import copy
import math
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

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

__all__ = ["Checkpoint", "RunConfig", "RunResult", "checkpoint", "resume", "run"]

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
    """The whole state of one run: the world, the controller, the sensors, faults and
    pushes, the trace so far and how the run has ended (if it has); ``run`` drives it,
    a :class:`Checkpoint` keeps a copy of it."""

    def __init__(
        self, world: World, controller: Controller, config: RunConfig, pushes: Sequence[Push]
    ) -> None:
        self.world, self.controller, self.config = world, controller, config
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
        self.ticks = 0  # control ticks done
        self.fell_reason: str | None = None
        self.t_fall: float | None = None
        self.error: str | None = None
        self.spent = dict.fromkeys(("sensors", "controller", "simulation", "recording"), 0.0)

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
                push_point=self.pushes.point(d, self.push_force),
                torso_pitch_rate=float(omega_world[1]),
                faults=self.faults.acting.astype(float),
                diagnostics=diagnostics,
            )
        )

    @property
    def ended(self) -> bool:
        return self.fell_reason is not None or self.error is not None

    def tick(self) -> None:
        """One control tick: sense, control, command, record, simulate, check for a fall."""
        clock = time.perf_counter
        t0 = clock()
        self.faults.tick(float(self.d.time))
        state = self.sensors.read(self.d, self.faults)
        self.observe(state)
        t1 = clock()
        try:
            command = self.controller.step(state)
            t2 = clock()
            tau_cmd, tau = self.apply(command)
        except Exception:  # reported in the outcome, never hidden
            self.error = f"at t = {state.t:.3f} s: {traceback.format_exc()}"
            nan = np.full(self.m.nu, np.nan)
            self.record(state, Command(nan), nan, nan)  # the state it failed on
            return
        t3 = clock()
        if self.ticks % self.ticks_per_sample == 0:
            self.record(state, command, tau_cmd, tau)
        t4 = clock()
        self.advance()
        self.fell_reason = self.fall()
        t5 = clock()
        self.ticks += 1
        self.spent["sensors"] += t1 - t0
        self.spent["controller"] += t2 - t1
        self.spent["simulation"] += t3 - t2 + t5 - t4
        self.spent["recording"] += t4 - t3
        if self.fell_reason:
            self.t_fall = float(self.d.time)

    def go(self, until: int, progress: Callable[[float], None] | None) -> float:
        """Tick until ``until`` ticks are done or the run ends; returns the wall time, s."""
        every = max(1, round(0.1 * self.config.control_rate_hz))
        wall0 = time.perf_counter()
        while self.ticks < until and not self.ended:
            self.tick()
            if progress and self.ticks % every == 1:
                progress(float(self.d.time))
        if progress:
            progress(float(self.d.time))
        return time.perf_counter() - wall0

    def result(self, wall_time: float) -> RunResult:
        outcome = RunOutcome(
            duration=self.config.duration,
            t_end=float(self.d.time),
            fell=self.fell_reason is not None,
            t_fall=self.t_fall,
            fall_reason=self.fell_reason,
            error=self.error,
        )
        trace = self.recorder.trace(self.touchdowns.events(), self.touchdowns.recontacts)
        return RunResult(trace, outcome, wall_time, dict(self.spent), self.faults.ticks.copy())

    def n_ticks(self) -> int:
        return round(self.config.duration * self.config.control_rate_hz)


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
    loop = _Loop(world, controller, config, pushes)
    mujoco.mj_forward(loop.m, loop.d)
    return loop.result(loop.go(loop.n_ticks(), progress))


@dataclass(frozen=True, eq=False)
class Checkpoint:
    """A run's whole state at a control tick, reached without pushes: the world, the
    controller, the sensors, the faults and the trace so far. :func:`resume` continues a
    copy of it, so one checkpoint serves any number of runs that differ only in their
    pushes (starting at ``t`` or later) and their duration.

    Attributes:
        t: the simulated time of the next tick, s.
        config: the settings it ran with (its duration: ``t``).
        wall_time: wall time of the loop up to here, s.
        source: what the caller built it from, for its own check
            (:func:`sim.experiment.scenario_checkpoint`: the scenario, but its pushes and
            duration).
    """

    t: float
    config: RunConfig
    wall_time: float
    _loop: _Loop
    source: Any = None


def checkpoint(world: World, controller: Controller, config: RunConfig, t: float) -> Checkpoint:
    """Run ``controller`` on ``world`` without pushes up to the last tick at or before
    ``t`` and keep that state (``world`` and ``controller`` are the checkpoint's from
    then on). A run that falls or fails before ``t`` is kept as it ended: its resumed runs
    end the same way.

    Raises:
        ValueError: ``t`` negative or past ``config.duration``, or the rates do not divide
            (as :func:`run`).
    """
    if not 0.0 <= t <= config.duration:
        raise ValueError(f"checkpoint time must be in [0, {config.duration:g}] s; got {t:g}")
    loop = _Loop(world, controller, config, ())
    mujoco.mj_forward(loop.m, loop.d)
    wall = loop.go(math.floor(t * config.control_rate_hz), None)
    return Checkpoint(float(loop.d.time), config, wall, loop)


def resume(
    start: Checkpoint,
    config: RunConfig,
    pushes: Sequence[Push] = (),
    progress: Callable[[float], None] | None = None,
) -> tuple[RunResult, World]:
    """Continue a copy of ``start`` with ``pushes`` to ``config.duration``: the same
    result, tick for tick and bit for bit, as :func:`run` from the start with those
    pushes (``tests/test_runner.py``), except the wall time and the timings, which count
    this call's ticks only.

    Returns:
        The run's result and the world it ended in (the checkpoint's copy).

    Raises:
        ValueError: ``config`` differs from the checkpoint's in more than the duration,
            the duration ends before the checkpoint, or a push starts before it.
    """
    same = replace(start.config, duration=config.duration)
    if config != same:
        differ = [
            f.name for f in fields(RunConfig) if getattr(config, f.name) != getattr(same, f.name)
        ]
        raise ValueError(f"resume: the run's config differs from the checkpoint's in {differ}")
    if config.duration < start.t:
        raise ValueError(
            f"resume: duration {config.duration:g} s ends before the checkpoint at {start.t:g} s"
        )
    early = [p for p in pushes if p.start < start.t]
    if early:
        raise ValueError(
            f"resume: a push starts at {early[0].start:g} s, before the checkpoint at {start.t:g} s"
        )
    loop = copy.deepcopy(start._loop)
    loop.config = config
    loop.spent = dict.fromkeys(loop.spent, 0.0)
    loop.pushes = PushSchedule(loop.m, list(pushes))
    return loop.result(loop.go(loop.n_ticks(), progress)), loop.world
