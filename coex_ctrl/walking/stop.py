"""The walk's answer to a failed motor: the stack kept to what the motor delivers, and a
controlled stop where it delivers too little to walk on.

Every tick the motors are watched (:class:`coex_ctrl.motors.MotorMonitor`, the measured
joint torques against the last commands). A failed motor's torque bound in the whole-body
QP becomes what it still delivers; one that delivers less than ``motor_stop`` of its
limit stops the walk: the phase machine takes no further step and brings a swinging sole
straight down (:meth:`coex_ctrl.walking.phases.PhaseMachine.stop`), and from the tick
both soles report contact (or are held on a suspect sensor) the balance controller
(:class:`coex_ctrl.controller.BalanceController`, the walk's posture and gains, the same
torque bounds) holds the robot in double support
(docs/experiments/042-controlled-stop.md).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from coex_ctrl import hqp
from coex_ctrl.controller import BalanceConfig, BalanceController
from coex_ctrl.gains import Gains
from coex_ctrl.interface import Command, State
from coex_ctrl.model import RobotModel
from coex_ctrl.motors import MotorMonitor
from coex_ctrl.wbc import WholeBodyQP

from .phases import PHASES, SOLE, PhaseMachine

__all__ = ["ControlledStop", "StopConfig"]


class StopConfig(Protocol):
    """What the stop reads of the walking configuration."""

    motor_ticks: int
    motor_share: float
    motor_floor: float
    motor_lag: int
    motor_stop: float
    gains: Gains
    mu: float
    solver: str
    dt: float
    budget: hqp.Budget


class ControlledStop:
    """Watches the motors of a walk and, on one it cannot walk on, stops it.

    Args:
        model: the controller's model.
        q_posture: (nv - 6,) the walk's standing posture, rad, the balance's.
        config: the walking configuration (:class:`StopConfig`'s fields).

    Attributes:
        motors: the motor monitor.
        at: when the walk began to stop, s (None: it walks).
        balance: the controller holding the robot after the stop (None before).
    """

    def __init__(self, model: RobotModel, q_posture: np.ndarray, config: StopConfig) -> None:
        cfg = self.config = config
        self.model, self.q_posture = model, q_posture
        self.motors = MotorMonitor(
            model.tau_limit, cfg.motor_ticks, cfg.motor_share, cfg.motor_floor, cfg.motor_lag
        )
        self.at: float | None = None
        self.balance: BalanceController | None = None
        self._commanded: np.ndarray | None = None  # the last tick's torques

    def watch(self, state: State, wbc: WholeBodyQP) -> None:
        """Compare the measured torques with the last commands; a motor found failed
        bounds ``wbc``'s torques (and the balance's) by what it delivers, and one below
        ``motor_stop`` of its limit starts the stop."""
        motors = self.motors
        if not motors.update(state.t, self._commanded, state.tau):
            return
        wbc.tau_limit = np.minimum(wbc.tau_limit, motors.capacity)
        if self.balance is not None:
            self.balance.wbc.tau_limit = np.minimum(self.balance.wbc.tau_limit, motors.capacity)
        weak = motors.failed & (motors.capacity < self.config.motor_stop * motors.tau_limit)
        if self.at is None and weak.any():
            self.at = state.t

    def holding(self, state: State, phases: PhaseMachine | None) -> bool:
        """The walk has stopped and both soles are down: the balance's tick."""
        return self.at is not None and all(
            state.feet[f].contact or (phases is not None and phases.suspect[f])
            for f in SOLE.values()
        )

    def hold(self, state: State, wbc: WholeBodyQP, phases: PhaseMachine | None) -> Command:
        """The stopped walk's tick: the balance controller's command (made at the first
        such tick, its torque bounds ``wbc``'s), the walk's diagnostics of a stance."""
        cfg = self.config
        if self.balance is None:
            self.balance = BalanceController(
                self.model,
                self.q_posture,
                BalanceConfig(cfg.gains, cfg.mu, cfg.solver, cfg.dt, cfg.budget),
            )
            self.balance.wbc.tau_limit = wbc.tau_limit.copy()
        command = self.balance.step(state)
        self.sent(command.tau)
        diagnostics = {
            **command.diagnostics,
            **self.diagnostics(),
            "phase": PHASES["double"],
            "steps_done": 0 if phases is None else phases.step_index,
        }
        return Command(command.tau, diagnostics)

    def sent(self, tau: np.ndarray) -> None:
        """Remember the torques sent this tick (N m), for the next tick's comparison."""
        self._commanded = np.array(tau, dtype=float)

    def diagnostics(self) -> dict[str, float | np.ndarray]:
        """``motor_failed`` ((nv - 6,), 1 where a motor has failed) and ``stopping`` (1
        from the stop on)."""
        return {
            "motor_failed": self.motors.failed.astype(float),
            "stopping": float(self.at is not None),
        }
