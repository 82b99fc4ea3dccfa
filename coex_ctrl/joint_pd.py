"""A baseline controller: joint-space PD about a posture, with gravity compensation.

For a floating base standing on its feet, gravity is not held by the joints alone: the
ground carries the weight. The feed-forward is therefore the contact-consistent static
torque: with the feet in contact stacked in ``J_c`` (6 rows per foot, world-aligned at the
sole, Table I), the foot wrenches ``w`` that balance gravity on the unactuated base,
``J_c,bᵀ w = G_b`` (least norm), and the joint torques that hold the rest,
``τ_g = G_j - J_c,jᵀ w``, with ``G`` from the MNE (Table IV). Then

    τ = τ_g + K_p (q_ref - q) - K_d q̇.

Without a foot in contact the feed-forward is the joint part of ``G`` alone.
"""

from __future__ import annotations

import numpy as np

from coex_ctrl import dynamics, kinematics
from coex_ctrl.interface import Command, State
from coex_ctrl.model import RobotModel

__all__ = ["JointPDController"]


class JointPDController:
    """Joint PD plus contact-consistent gravity compensation.

    Args:
        model: the controller's model of the robot (and wearer).
        q_ref: (nv - 6,) joint posture to hold, rad.
        kp: proportional gain, N m/rad (scalar or per joint).
        kd: damping gain, N m s/rad (scalar or per joint).
        feet: sole frame names whose contact sensors decide the gravity distribution.

    Raises:
        ValueError: ``q_ref`` of the wrong size or not finite, or a foot frame the model
            lacks.
    """

    def __init__(
        self,
        model: RobotModel,
        q_ref: np.ndarray,
        kp: float | np.ndarray = 3000.0,
        kd: float | np.ndarray = 100.0,
        feet: tuple[str, ...] = ("l_sole", "r_sole"),
    ) -> None:
        self.model = model
        self.q_ref = model.check_vector(q_ref, "q_ref", model.nv - 6)
        self.kp = np.broadcast_to(np.asarray(kp, dtype=float), self.q_ref.shape).copy()
        self.kd = np.broadcast_to(np.asarray(kd, dtype=float), self.q_ref.shape).copy()
        for name in feet:
            model.frame(name)
        self.feet = feet

    def gravity_torques(
        self, q: np.ndarray, in_contact: list[str]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Static joint torques (N m) and the foot wrenches ``w`` that hold ``q``.

        ``w`` stacks the ground's wrench on each foot of ``in_contact``, ``[force;
        torque]`` in world axes, torque about the sole origin (N, N m): the least-norm
        wrenches that balance gravity on the base. Empty without contact.
        """
        G = dynamics.generalized_gravity(self.model, q)
        if not in_contact:
            return G[6:], np.zeros(0)
        kin = kinematics.compute(self.model, q, np.zeros(self.model.nv), in_contact)
        Jc = np.vstack([kin.J[name] for name in in_contact])
        w = np.linalg.lstsq(Jc[:, :6].T, G[:6], rcond=None)[0]
        return G[6:] - Jc[:, 6:].T @ w, w

    def step(self, state: State) -> Command:
        """The torques for ``state``, with diagnostics ``n_contacts`` and
        ``posture_error`` (``q - q_ref``, rad)."""
        q, v = state.q, state.v
        in_contact = [name for name in self.feet if state.feet[name].contact]
        tau_g, w = self.gravity_torques(q, in_contact)
        tau = tau_g + self.kp * (self.q_ref - q[7:]) - self.kd * v[6:]
        return Command(tau, {"n_contacts": len(in_contact), "posture_error": q[7:] - self.q_ref})
