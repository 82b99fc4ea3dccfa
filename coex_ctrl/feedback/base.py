"""What the three feedback controllers share: their input, their output, the CoM task.

Frames and units: world (z up, x forward); positions m, velocities m/s, accelerations
m/s², ZMPs are (x, y) on the ground, m.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from coex_ctrl.tasks import ComTask
from coex_ctrl.wbc import TaskLevel

__all__ = ["CentroidalCommand", "Feedback", "FeedbackSignals", "com_task"]


@dataclass(frozen=True)
class FeedbackSignals:
    """One tick's measurements and references.

    Attributes:
        t, dt: time and control period, s.
        com, com_velocity: (3,) the model's CoM and its velocity at the measured state.
        zmp: (2,) measured ZMP (the sensors' CoP of all contacts); NaN without contact.
        zmp_ref: (2,) the plan's ZMP reference.
        com_ref, com_velocity_ref, com_acceleration_ref: (3,) the preview servo's CoM.
        single_support: one sole held by the stack.
        lateral: the CoM's y is controlled: in single support, where pelvis roll about the
            stance hip A/A moves it, and in double support when the stack leaves the soles'
            sideways spacing free (:func:`coex_ctrl.wbc.stance_rows`); otherwise the
            pelvis cannot translate sideways.
        omega: natural frequency of the linear inverted pendulum, sqrt(g / z), rad/s.
        soles: (2, 2) (x, y) of the left and right sole centres, m.
    """

    t: float
    dt: float
    com: np.ndarray
    com_velocity: np.ndarray
    zmp: np.ndarray
    zmp_ref: np.ndarray
    com_ref: np.ndarray
    com_velocity_ref: np.ndarray
    com_acceleration_ref: np.ndarray
    single_support: bool
    lateral: bool
    omega: float
    soles: np.ndarray

    def zmp_error(self) -> np.ndarray:
        """(2,) measured minus reference ZMP, m; zero when no ZMP is measured."""
        e = self.zmp - self.zmp_ref
        return np.where(np.isfinite(e), e, 0.0)


@dataclass(frozen=True)
class CentroidalCommand:
    """What a feedback controller hands to the stack.

    Attributes:
        levels: the levels that replace the CoM level, highest first.
        lower_levels: levels of the controller's below the torso level.
        com_ref: (3,) the CoM reference after feedback, m (logged).
        force_share: fraction of the weight the left sole should carry in double support
            (the force regularization's reference), or None for an even share.
        diagnostics: the controller's own named values.
    """

    levels: list[TaskLevel]
    com_ref: np.ndarray
    lower_levels: list[TaskLevel] = field(default_factory=list)
    force_share: float | None = None
    diagnostics: dict[str, float | np.ndarray] = field(default_factory=dict)


class Feedback(Protocol):
    """A locomotion feedback controller."""

    needs_centroidal: bool

    def update(self, s: FeedbackSignals) -> CentroidalCommand: ...


def com_task(
    task: ComTask, s: FeedbackSignals, offset: np.ndarray, rate: np.ndarray, accel: np.ndarray
) -> TaskLevel:
    """Set ``task`` to the preview CoM plus a horizontal feedback offset; one "com" level.

    Args:
        offset, rate, accel: (2,) the feedback's shift of the CoM reference (m) and its
            first and second time derivatives.

    The y row is kept only when ``s.lateral``: with both soles flat and rigidly spaced the
    pelvis cannot translate sideways, and asking for it would drive the blocked roll mode.
    """
    task.position = s.com_ref + np.array([*offset, 0.0])
    task.velocity = s.com_velocity_ref + np.array([*rate, 0.0])
    task.acceleration = s.com_acceleration_ref + np.array([*accel, 0.0])
    task.axes = ("x", "y", "z") if s.lateral else ("x", "z")
    return TaskLevel("com", [task])
