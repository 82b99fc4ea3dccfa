"""ZIF, ZMP impedance feedback: a virtual mass-spring-damper on the CoM reference.

The paper did not publish its equations; this is the design. The ZMP error
``e = p - p_ref`` (measured minus planned ZMP, m, per horizontal axis) stands for the
horizontal force ``m ω² e`` that the ground exerts beyond the plan. It drives a virtual
mass-spring-damper whose displacement ``δ`` shifts the CoM reference the stack tracks::

    M_v δ̈ + D_v δ̇ + K_v δ = G K_v e,            c_ref' = c_ref + δ   (and its rates)

so that a steady error shifts the reference by ``G e``. A ZMP ahead of plan (a push from
behind, a wearer heavier than the model leaning forward) moves the CoM reference forward:
the robot yields to the disturbance like a compliant body instead of holding its planned
CoM with the ZMP driven to the toe, and the spring returns the reference to the plan once
the error is gone.

Stability and tuning. Moving the CoM reference moves the ZMP: statically by the same
amount (a loop gain ``G``, so ``G < 1``), and transiently the other way (to accelerate
the CoM towards ``δ`` the ZMP must first move behind it), at a rate that grows with the
CoM task's damping ``k_d``: above the CoM task's bandwidth the loop behaves as an
integrator of gain ``G ω_v² k_d / ω²``. With ``G`` = 0.2, ``ω_v`` = 2π·0.3 rad/s, damping
ratio 1 and the walking CoM gains (``k_d`` = 20 1/s) that crossover is 1.4 rad/s, well
below the CoM task's 10 rad/s and the contact transients; a crossover above them
oscillates in quiet stance (docs/experiments/015-zif-gains.md). ``M_v = m`` (the
model's mass); ``|δ| <= 0.05`` m; ``e`` is zero while no ZMP is measured. The y shift is
tracked only while the CoM can move sideways (``FeedbackSignals.lateral``).
"""

from __future__ import annotations

import numpy as np

from coex_ctrl.feedback.base import CentroidalCommand, FeedbackSignals, com_task
from coex_ctrl.tasks import ComTask

__all__ = ["ZmpImpedanceFeedback"]


class ZmpImpedanceFeedback:
    """ZMP impedance feedback (see the module docstring).

    Args:
        mass: the model's mass m, kg (the virtual mass M_v).
        kp_com (1/s²), kd_com (1/s): gains of the CoM task.
        frequency: natural frequency of the virtual impedance, Hz.
        damping_ratio: its damping ratio.
        compliance: static CoM shift per unit ZMP error, G (dimensionless, < 1).
        max_shift: bound on the CoM reference shift, m.
    """

    needs_centroidal = False

    def __init__(
        self,
        mass: float,
        kp_com: float = 100.0,
        kd_com: float = 20.0,
        frequency: float = 0.3,
        damping_ratio: float = 1.0,
        compliance: float = 0.2,
        max_shift: float = 0.05,
    ) -> None:
        if not 0.0 <= compliance < 1.0:
            raise ValueError(f"compliance must be in [0, 1), got {compliance}")
        self.M_v = mass  # kg
        w = 2.0 * np.pi * frequency
        self.K_v = self.M_v * w**2  # N/m
        self.D_v = 2.0 * damping_ratio * np.sqrt(self.K_v * self.M_v)  # N s/m
        self.compliance = compliance
        self.max_shift = max_shift
        self.delta = np.zeros(2)
        self.rate = np.zeros(2)
        self.task = ComTask(kp=kp_com, kd=kd_com)

    def update(self, s: FeedbackSignals) -> CentroidalCommand:
        force = self.compliance * self.K_v * s.zmp_error()  # N
        accel = (force - self.D_v * self.rate - self.K_v * self.delta) / self.M_v
        self.rate = self.rate + s.dt * accel
        self.delta = np.clip(self.delta + s.dt * self.rate, -self.max_shift, self.max_shift)
        level = com_task(self.task, s, self.delta, self.rate, accel)
        return CentroidalCommand(
            [level], self.task.position.copy(), diagnostics={"zif_shift": self.delta.copy()}
        )
