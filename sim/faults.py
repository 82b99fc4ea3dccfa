"""Faults a real exoskeleton meets, injected into the closed loop (``[[faults]]``).

A fault names its kind, its target, its window ``[start, start + duration)`` of
simulated time and its severity in [0, 1]:

=================  ===================  ==================================================
kind               target               in the window
=================  ===================  ==================================================
``ft_dropout``     a sole site          the sole's force/torque sensor reads zeros (no
                   (``l_sole``,         wrench, no CoP, no contact); the ZMP is that of
                   ``r_sole``)          the other sole. Severity: the share of ticks
                                        dropped (1: a dead sensor).
``ft_freeze``      a sole site          the sensor repeats the reading it last delivered
                                        (stale packets). Severity: the share of ticks
                                        stale (1: frozen at the window's start).
``encoder_freeze`` an actuated joint    the joint's angle repeats the one last delivered
                                        and its rate reads zero. Severity: the share of
                                        ticks stale.
``torque_dropout`` an actuated joint    the joint's series-elastic torque sensor reads
                                        zero. Severity: the share of ticks dropped.
``motor_weak``     an actuated joint    the motor's torque limit (its ``ctrlrange``) is
                                        ``1 - severity`` of its own: severity the share
                                        lost (1: a limp motor, no torque).
``tick_overrun``   ``"controller"``     a tick overruns: its command reaches the motors a
                                        control period late, and they hold the previous
                                        command through it. Severity: the share of ticks
                                        that overrun (1: every command a period late).
=================  ===================  ==================================================

Which ticks of a window a fault acts on is drawn tick by tick (severity the
probability), from a generator seeded by the scenario's ``sensors.seed`` and the fault's
index, so a run is reproducible. The controller is not told: it sees the faulty
``State`` and what the motors do. The trace records, per sample, which faults acted on
that tick (:attr:`sim.trace.Trace.faults`), the metrics each fault's window, the ticks it
acted on and when the controller flagged it (:func:`fault_metrics`): a controller that
suspects a sole's sensor publishes the diagnostic ``ft_suspect``, (2,) in the order of
:data:`sim.trace.FOOT_SITES`, 1 where it does.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from sim.trace import FOOT_SITES, Trace

__all__ = [
    "KINDS",
    "Fault",
    "FaultInjector",
    "fault_metrics",
    "fault_targets",
    "flagged_by_controller",
]

SENSOR_KINDS = ("ft_dropout", "ft_freeze")
JOINT_KINDS = ("encoder_freeze", "torque_dropout", "motor_weak")
KINDS = (*SENSOR_KINDS, *JOINT_KINDS, "tick_overrun")
MOTOR_FLAGGED = ("torque_dropout", "motor_weak")  # kinds a failed motor flag answers
CONTROLLER = "controller"  # the target of a tick overrun


@dataclass(frozen=True)
class Fault:
    """One fault (module docstring): ``kind`` of :data:`KINDS`, its ``target``, its
    window from ``start`` for ``duration`` (s) and its ``severity`` in [0, 1]."""

    kind: str
    target: str
    start: float
    duration: float
    severity: float

    @property
    def name(self) -> str:
        """``"<kind> <target>"``, how the trace, the metrics and the log name it."""
        return f"{self.kind} {self.target}"


def fault_targets(kind: str, soles: Sequence[str], joints: Sequence[str]) -> list[str]:
    """The targets a fault of ``kind`` may name: the sole sites, the actuated joints, or
    the controller."""
    if kind in SENSOR_KINDS:
        return list(soles)
    if kind in JOINT_KINDS:
        return list(joints)
    return [CONTROLLER]


class FaultInjector:
    """Applies a run's faults, tick by tick: :meth:`tick` first, then the sensors'
    :meth:`sense`, the motors' :meth:`limits` and :meth:`late`.

    Args:
        faults: the run's faults, targets checked (:func:`fault_targets`).
        m: the simulated model (the joints' qpos and dof addresses, the motors).
        soles: the sensors' feet, in the order of their rows.
        seed: the generator's seed (with each fault's index).

    Attributes:
        acting: (K,) whether each fault acts on this tick.
        ticks: (K,) the ticks each fault has acted on so far.
    """

    def __init__(
        self, faults: Sequence[Fault], m: mujoco.MjModel, soles: Sequence[str], seed: int
    ) -> None:
        self.faults = list(faults)
        self._rng = [np.random.default_rng([seed, k]) for k in range(len(self.faults))]
        self.acting = np.zeros(len(self.faults), dtype=bool)
        self.ticks = np.zeros(len(self.faults), dtype=int)
        self._index: list[int] = []  # the sole's row, the joint's motor, or -1
        self._qpos: list[int] = []
        self._dof: list[int] = []
        motor_of_joint = {int(m.actuator_trnid[a, 0]): a for a in range(m.nu)}
        for f in self.faults:
            if f.kind in SENSOR_KINDS:
                self._index.append(list(soles).index(f.target))
                self._qpos.append(-1)
                self._dof.append(-1)
            elif f.kind in JOINT_KINDS:
                j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f.target)
                self._index.append(motor_of_joint[j])
                self._qpos.append(int(m.jnt_qposadr[j]))
                self._dof.append(int(m.jnt_dofadr[j]))
            else:
                self._index.append(-1)
                self._qpos.append(-1)
                self._dof.append(-1)
        self._held: list[np.ndarray | None] = [None] * len(self.faults)

    def tick(self, t: float) -> None:
        """Draw which faults act on the tick at time ``t`` (s)."""
        for k, f in enumerate(self.faults):
            inside = f.start <= t < f.start + f.duration
            if not inside:
                self.acting[k] = False
            elif f.kind == "motor_weak":
                self.acting[k] = True
            else:
                self.acting[k] = self._rng[k].random() < f.severity
            self.ticks[k] += self.acting[k]

    def sense(self, q: np.ndarray, v: np.ndarray, wrenches: np.ndarray, tau: np.ndarray) -> bool:
        """Apply this tick's sensor faults in place to the measured ``q``, ``v`` (the
        controller's convention), the (n_feet, 6) sole wrenches and the joint torques
        ``tau`` (joint order); returns whether a wrench was changed (its CoP, contact and
        the ZMP are then to be made again)."""
        changed = False
        for k, f in enumerate(self.faults):
            i = self._index[k]
            if f.kind in SENSOR_KINDS:
                if self.acting[k]:
                    changed = True
                    if f.kind == "ft_dropout":
                        wrenches[i] = 0.0
                    elif self._held[k] is not None:
                        wrenches[i] = self._held[k]
                self._held[k] = wrenches[i].copy()
            elif f.kind == "encoder_freeze":
                qa, da = self._qpos[k], self._dof[k]
                if self.acting[k] and self._held[k] is not None:
                    q[qa] = self._held[k][0]
                    v[da] = 0.0
                self._held[k] = np.array([q[qa]])
            elif f.kind == "torque_dropout" and self.acting[k]:
                tau[self._dof[k] - 6] = 0.0
        return changed

    def limits(self, low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The motors' torque limits this tick (actuator order, N m) from their own."""
        weak = [k for k, f in enumerate(self.faults) if f.kind == "motor_weak" and self.acting[k]]
        if not weak:
            return low, high
        scale = np.ones(len(low))
        for k in weak:
            a = self._index[k]
            scale[a] = min(scale[a], 1.0 - self.faults[k].severity)
        return low * scale, high * scale

    def late(self) -> bool:
        """This tick's command overruns: the motors hold the previous one."""
        return any(self.acting[k] for k, f in enumerate(self.faults) if f.kind == "tick_overrun")


def flagged_by_controller(kind: str, target: str, trace: Trace) -> np.ndarray:
    """(N,) whether the controller flags ``target`` at each sample: its sole's sensor
    suspect (``ft_suspect``) for a sensor fault, its motor failed (``motor_failed``) for a
    weak motor or a dead torque sensor; all False for the other kinds or without the
    diagnostic (module docstring)."""
    flags, column = None, 0
    if kind in SENSOR_KINDS:
        flags, column = trace.diagnostics.get("ft_suspect"), FOOT_SITES.index(target)
    elif kind in MOTOR_FLAGGED:
        flags, column = trace.diagnostics.get("motor_failed"), trace.joint_names.index(target)
    if flags is None:
        return np.zeros(len(trace.t), dtype=bool)
    return flags[:, column] == 1.0


def fault_metrics(
    faults: Sequence[Fault], ticks: np.ndarray, dt: float, trace: Trace
) -> list[dict]:
    """Per fault: its kind, target, window (s), severity, the ticks it acted on
    (``ticks_acted``; ``time_acted`` s at the control period ``dt``) and
    ``detected_after``: how long after the window's start the controller first flagged
    the sole's sensor (``ft_suspect``) or the joint's motor (``motor_failed``, for a weak
    motor or a dead torque sensor; module docstring), s at the trace's samples; None if
    it never did or has no such flag for the kind."""
    out = []
    for f, n in zip(faults, ticks, strict=True):
        entry = {
            "kind": f.kind,
            "target": f.target,
            "start": f.start,
            "duration": f.duration,
            "severity": f.severity,
            "ticks_acted": int(n),
            "time_acted": float(n * dt),
        }
        flagged = flagged_by_controller(f.kind, f.target, trace) & (trace.t >= f.start - 1e-9)
        entry["detected_after"] = (
            float(trace.t[np.argmax(flagged)] - f.start) if flagged.any() else None
        )
        out.append(entry)
    return out
