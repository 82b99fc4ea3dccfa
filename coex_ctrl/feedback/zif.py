"""ZIF, ZMP impedance feedback: the CoM reference yields to the force the ZMP reveals.

The paper did not publish its equations; this is the design. In the linear inverted
pendulum the horizontal ground force is ``m ω² (c - p)``; the stack's last solution asked
for the CoM acceleration ``c̈_s``. Their difference is the horizontal force that neither
the model nor the plan accounts for (a push, a wearer heavier or lighter than the
model), estimated from the measured ZMP ``p`` per horizontal axis::

    F̂ = m c̈_s - m ω² (c - p)                                   (N)

A virtual mass-spring-damper driven by that force shifts the CoM reference the stack
tracks::

    M_v δ̈ + D_v δ̇ + K_v δ = F̂,            c_ref' = c_ref + δ   (and its rates)

A push from behind (``F̂ > 0``) moves the CoM reference forward: the robot yields like a
compliant body instead of holding the planned CoM with the ZMP driven to the toe, and the
spring brings the reference back once the force is gone. Since ``F̂`` is computed from the
acceleration the stack commanded, the shift does not feed back on itself through the
tracking (which a law driven by ``p - p_ref`` would: moving the CoM moves the ZMP).

Tuning (per axis, default): ``M_v = m`` (the model's mass), natural frequency
``sqrt(K_v / M_v)`` = 2π·0.5 rad/s, damping ratio 1, so a steady 50 N shifts the reference
by ``50 / K_v`` = 4.2 mm for a 120 kg model; the shift is bounded to ±0.05 m. The estimate
is zero while no ZMP is measured. In double support only the x shift is tracked (the CoM
task keeps y in single support only).
"""

from __future__ import annotations

import numpy as np

from coex_ctrl.feedback.base import CentroidalCommand, FeedbackSignals, com_task
from coex_ctrl.tasks import ComTask

__all__ = ["ZmpImpedanceFeedback"]


class ZmpImpedanceFeedback:
    """ZMP impedance feedback (see the module docstring).

    Args:
        mass: the model's mass m, kg.
        kp_com (1/s²), kd_com (1/s): gains of the CoM task.
        frequency: natural frequency of the virtual impedance, Hz.
        damping_ratio: its damping ratio.
        max_shift: bound on the CoM reference shift, m.
    """

    needs_centroidal = False

    def __init__(
        self,
        mass: float,
        kp_com: float = 100.0,
        kd_com: float = 20.0,
        frequency: float = 0.5,
        damping_ratio: float = 1.0,
        max_shift: float = 0.05,
    ) -> None:
        self.mass = mass
        self.M_v = mass  # kg
        w = 2.0 * np.pi * frequency
        self.K_v = self.M_v * w**2  # N/m
        self.D_v = 2.0 * damping_ratio * np.sqrt(self.K_v * self.M_v)  # N s/m
        self.max_shift = max_shift
        self.delta = np.zeros(2)
        self.rate = np.zeros(2)
        self.task = ComTask(kp=kp_com, kd=kd_com)

    def force_estimate(self, s: FeedbackSignals) -> np.ndarray:
        """(2,) unexplained horizontal force F̂, N (zero without a measured ZMP)."""
        if not np.all(np.isfinite(s.zmp)):
            return np.zeros(2)
        m = self.mass
        return m * s.com_acceleration[:2] - m * s.omega**2 * (s.com[:2] - s.zmp)

    def update(self, s: FeedbackSignals) -> CentroidalCommand:
        force = self.force_estimate(s)
        accel = (force - self.D_v * self.rate - self.K_v * self.delta) / self.M_v
        self.rate = self.rate + s.dt * accel
        self.delta = np.clip(self.delta + s.dt * self.rate, -self.max_shift, self.max_shift)
        level = com_task(self.task, s, self.delta, self.rate, accel)
        return CentroidalCommand(
            [level],
            self.task.position.copy(),
            diagnostics={"zif_shift": self.delta.copy(), "zif_force": force},
        )
