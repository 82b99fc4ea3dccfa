"""What a controller receives every tick and what it returns.

The simulator (``sim.sensors``) or a real robot's drivers build a :class:`State`; any
object with ``step(state) -> Command`` is a controller (:class:`Controller`). Everything
is in the controller's conventions: ``q`` is MuJoCo's qpos layout, ``v`` has the base
twist in the base frame (see :mod:`coex_ctrl.kinematics`), SI units.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

__all__ = ["Command", "Controller", "FootSensor", "State"]


@dataclass(frozen=True)
class FootSensor:
    """What a 6-axis sensor under one sole measures.

    Attributes:
        wrench: (6,) ``[force; torque]`` the ground exerts on the foot, in the sole frame
            (the sole site: origin at the centre of the sole, z up), torque about the
            sole centre; N and N m.
        cop: (2,) centre of pressure ``(x, y)`` in the sole frame, m; NaN without contact.
        contact: True when the normal force exceeds the sensor's threshold.
    """

    wrench: np.ndarray
    cop: np.ndarray
    contact: bool


@dataclass(frozen=True)
class State:
    """The robot's state at one control tick.

    Attributes:
        t: time, s.
        q: (nq,) configuration (MuJoCo's qpos; base quaternion w x y z).
        v: (nv,) generalized velocity: base linear and angular velocity in the base frame
            (m/s, rad/s; Pinocchio's free-flyer convention), then joint rates (rad/s).
        feet: sole site name -> :class:`FootSensor`.
        zmp: (3,) measured ZMP (the CoP of all ground contacts) in world coordinates on
            the ground plane, m; NaN when no foot touches the ground.
        tau: (nv - 6,) joint torques the series-elastic actuators measure, N m, in the
            model's joint order: what the motors delivered over the last control period;
            None where the drivers do not measure them.
    """

    t: float
    q: np.ndarray
    v: np.ndarray
    feet: Mapping[str, FootSensor]
    zmp: np.ndarray
    tau: np.ndarray | None = None


@dataclass(frozen=True)
class Command:
    """A controller's output for one tick.

    Attributes:
        tau: (nv - 6,) joint torques, N m, in the model's joint order.
        diagnostics: named scalars or small arrays for logs and metrics (solve time in s,
            solver status, task errors, references such as ``"zmp_ref"``).
    """

    tau: np.ndarray
    diagnostics: Mapping[str, float | int | np.ndarray] = field(default_factory=dict)


class Controller(Protocol):
    """Anything the closed loop can run."""

    def step(self, state: State) -> Command:
        """The command for ``state``. Must not keep references to the state's arrays."""
        ...
