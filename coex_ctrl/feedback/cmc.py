"""CMC, centroidal momentum control (Lee and Goswami 2012).

Reference: S.-H. Lee and A. Goswami, "A momentum-based balance controller for humanoid
robots on non-level and non-stationary ground", Autonomous Robots 33, 2012.

The stack's CoM level becomes momentum-rate tasks through the centroidal momentum matrix,
``A_G v̇ = ḣ_des - Ȧ_G v`` (:class:`coex_ctrl.tasks.MomentumRateTask`):

* linear momentum rate (world axes, N), a PD on the preview CoM reference, in the CoM
  level's place::

      ṗ_des = m (c̈_ref + K_p (c_ref - c) + K_d (ċ_ref - ċ))

  x and z always, y when the CoM can move sideways (``FeedbackSignals.lateral``);
* angular momentum rate about the CoM (N m), a damper returning the angular momentum to
  zero, ``L̇_des = -K_L L`` with ``L = (A_G v)`` angular, on roll and pitch, at a level
  below the torso orientation: as in Lee and Goswami, where linear and angular momentum
  rates cannot both be met the linear one is kept, and here the upright torso too (yaw has
  no actuated freedom).
  On Co-Ex the levels above leave this one no freedom (the walk is the same to round-off
  without it, docs/experiments/030-cmc-angular-momentum.md): CMC acts through its linear
  momentum rate.

Tuning (default): K_p = 100 1/s², K_d = 20 1/s (the CoM task's), K_L = 10 1/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coex_ctrl.feedback.base import CentroidalCommand, FeedbackSignals
from coex_ctrl.tasks import ANGULAR_AXES, MomentumRateTask, TaskContext, axis_mask
from coex_ctrl.wbc import TaskLevel

__all__ = ["AngularMomentumDamping", "MomentumFeedback"]


@dataclass
class AngularMomentumDamping:
    """``L̇_G = -K_L L_G`` on the angular momentum's components it names.

    Attributes:
        k: damping K_L, 1/s.
        axes: components of L_G kept, named from
            :data:`coex_ctrl.tasks.ANGULAR_AXES` (about the world x, y, z axes).
    """

    k: float = 10.0
    axes: tuple[str, ...] = ("roll", "pitch")

    def equations(self, ctx: TaskContext) -> tuple[np.ndarray, np.ndarray]:
        if ctx.centroidal is None:
            raise ValueError("AngularMomentumDamping needs the centroidal map in the TaskContext")
        A_G, Adot_v = ctx.centroidal
        L = A_G[3:] @ ctx.v
        m = axis_mask(self.axes, ANGULAR_AXES)
        return ctx.motion_rows(A_G[3:][m], (-self.k * L - Adot_v[3:])[m])


class MomentumFeedback:
    """Centroidal momentum control (see the module docstring).

    Args:
        mass: the robot's mass m, kg.
        kp_com (1/s²), kd_com (1/s): PD of the linear momentum rate, per unit mass.
        k_angular: angular momentum damping K_L, 1/s.
    """

    needs_centroidal = True

    def __init__(
        self, mass: float, kp_com: float = 100.0, kd_com: float = 20.0, k_angular: float = 10.0
    ) -> None:
        self.mass, self.kp, self.kd = mass, kp_com, kd_com
        self.linear = MomentumRateTask()
        self.angular = AngularMomentumDamping(k_angular)

    def update(self, s: FeedbackSignals) -> CentroidalCommand:
        accel = (
            s.com_acceleration_ref
            + self.kp * (s.com_ref - s.com)
            + self.kd * (s.com_velocity_ref - s.com_velocity)
        )
        self.linear.rate = np.concatenate((self.mass * accel, np.zeros(3)))
        self.linear.axes = ("x", "y", "z") if s.lateral else ("x", "z")
        return CentroidalCommand(
            [TaskLevel("momentum", [self.linear])],
            s.com_ref.copy(),
            lower_levels=[TaskLevel("angular_momentum", [self.angular])],
        )
