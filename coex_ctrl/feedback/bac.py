"""BAC, admittance control: DCM feedback to a desired ZMP, then a CoM admittance.

In the spirit of Kajita et al. 2010 ("Biped walking stabilization based on linear inverted
pendulum tracking", IROS) and Caron et al. 2019 ("Stair climbing stabilization of the HRP-4
humanoid robot using whole-body admittance control", ICRA). With the divergent component
of motion (DCM) ``ξ = c + ċ / ω`` on the ground plane:

1. DCM feedback: the ZMP that would bring the DCM back to its reference,
   ``p_d = p_ref + (1 + k_ξ / ω) (ξ - ξ_ref)``;
2. CoM admittance, along x: the measured ZMP ``p`` is driven to ``p_d`` by moving the CoM
   reference, ``δ̇ = A (p_x - p_d,x) - δ / T_l``, ``c_ref,x' = c_ref,x + δ``: a ZMP behind
   the desired one slows the CoM reference, which moves the ZMP forward
   (``p = c - c̈ / ω²``). The leak ``T_l`` returns ``δ`` to zero once the errors are gone.
   Only the position reference moves: with ``δ̇`` in the velocity reference too, the CoM
   task's ``K_d`` would turn the measured ZMP error straight into CoM acceleration, a
   loop of gain ``K_d A / ω²`` (about 5.7) closed within one tick, which holds the ZMP on
   a sole edge in quiet stance (docs/experiments/019-bac-admittance.md);
3. force distribution (the "foot force difference" of Kajita 2010): in double support the
   weight share of each sole follows where ``p_d`` lies between them, as the reference of
   the stack's force level (the internal forces the higher levels leave free).

Sideways only the force split acts, in double support; there is no sideways admittance.
Co-Ex has no ankle roll: in single support the sideways CoM is the pelvis roll over the
rigid stance leg, and a CoM reference moved by the lateral ZMP error rolled the pelvis off
the planned walk's, the swing leg moving the x ZMP by 2 to 4 cm; without it the pushed
walks' lateral ZMP swings less and every push is still ridden out
(docs/experiments/037-bac-without-sideways-admittance.md).

Tuning (default): ``k_ξ`` = 2.0 1/s (DCM convergence beyond the pendulum's own ω),
``A`` = 2.0 1/s (CoM admittance), ``T_l`` = 1.0 s, ``|δ| <= 0.05`` m. The y axis of the CoM
is tracked when it can move (``FeedbackSignals.lateral``).
"""

from __future__ import annotations

import numpy as np

from coex_ctrl.feedback.base import CentroidalCommand, FeedbackSignals, com_task
from coex_ctrl.tasks import ComTask

__all__ = ["AdmittanceFeedback"]


class AdmittanceFeedback:
    """DCM feedback and CoM admittance (see the module docstring).

    Args:
        mass: the robot's mass, kg (unused by the law; kept for a uniform constructor).
        kp_com (1/s²), kd_com (1/s): gains of the CoM task.
        k_dcm: DCM feedback gain k_ξ, 1/s.
        admittance: CoM admittance A along x, 1/s (m/s of CoM reference per m of ZMP
            error).
        leak_time: time constant T_l of the shift's return to zero, s.
        max_shift: bound on the CoM reference shift, m.

    Attributes:
        delta: the CoM reference's shift along x, m.
    """

    needs_centroidal = False

    def __init__(
        self,
        mass: float,
        kp_com: float = 100.0,
        kd_com: float = 20.0,
        k_dcm: float = 2.0,
        admittance: float = 2.0,
        leak_time: float = 1.0,
        max_shift: float = 0.05,
    ) -> None:
        self.k_dcm, self.admittance, self.leak_time = k_dcm, admittance, leak_time
        self.max_shift = max_shift
        self.delta = 0.0
        self.task = ComTask(kp=kp_com, kd=kd_com)

    def update(self, s: FeedbackSignals) -> CentroidalCommand:
        w = s.omega
        xi = s.com[:2] + s.com_velocity[:2] / w
        xi_ref = s.com_ref[:2] + s.com_velocity_ref[:2] / w
        p_d = s.zmp_ref + (1.0 + self.k_dcm / w) * (xi - xi_ref)
        error = s.zmp[0] - p_d[0] if np.isfinite(s.zmp[0]) else 0.0
        rate = self.admittance * error - self.delta / self.leak_time
        self.delta = float(np.clip(self.delta + s.dt * rate, -self.max_shift, self.max_shift))
        offset = np.array([self.delta, 0.0])
        level = com_task(self.task, s, offset, np.zeros(2), np.zeros(2))  # 2. above
        share = None
        if not s.single_support:
            left, right = s.soles
            d = left - right
            share = float(np.clip((p_d - right) @ d / (d @ d), 0.0, 1.0))
        return CentroidalCommand(
            [level],
            self.task.position.copy(),
            force_share=share,
            diagnostics={"bac_shift": self.delta, "bac_zmp_desired": p_d},
        )
