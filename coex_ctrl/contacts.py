"""Flat-foot contacts: four corner forces, friction pyramids, unilaterality, force ramps.

A sole in contact is held by four point forces at the corners of its rectangle. Each
force is a 3-vector in world axes, N. The corner ``k`` of a sole with frame ``(R, p)``
is at ``p + R c_k`` with ``c_k = (±half_length, ±half_width, 0)``, so its Jacobian is the
sole's ``J_lin - s(R c_k) J_ang`` (Table I, eq. 8 applied at the corner).

Constraints on a corner force ``f`` with the sole's normal ``n`` and tangents ``t1, t2``
(the sole frame's z, x, y axes):

* friction pyramid (inscribed in the cone of coefficient ``mu``):
  ``|t_i · f| <= (mu / sqrt(2)) n · f`` for i = 1, 2;
* unilateral normal force with bounds: ``f_min <= n · f <= weight * f_max``.

``weight`` in [0, 1] is the contact's ramp: adding a contact raises it from 0 to 1 over
``ramp_time`` seconds, removing one lowers it to 0, so the normal forces (and the
torques) change continuously. A sole being removed (``releasing``) keeps its bounded
forces, but the physics level no longer holds it still: with both soles flat the CoM
sits between them, outside the sole about to carry it alone, so the robot must start to
roll towards the swing side as the load leaves the other sole, which a fixed sole would
forbid. The controller holds a releasing sole with a task instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from coex_ctrl.kinematics import Kinematics
from coex_ctrl.spatial import skew

__all__ = ["FlatFootContact"]


@dataclass
class FlatFootContact:
    """A rectangular sole that may touch the ground.

    Attributes:
        frame: sole frame name (origin at the sole centre, z normal to the sole).
        half_length, half_width: half sizes of the sole rectangle, m.
        mu: friction coefficient of the cone the pyramid is inscribed in.
        f_min: minimum normal force per corner, N.
        f_max: maximum normal force per corner at full weight, N.
        ramp_time: time to add or remove the contact, s.
        weight: current ramp value in [0, 1] (1: fully in contact).
    """

    frame: str
    half_length: float = 0.125
    half_width: float = 0.07
    mu: float = 0.7
    f_min: float = 0.0
    f_max: float = 2000.0
    ramp_time: float = 0.05
    weight: float = 1.0
    _target: float = field(default=1.0, init=False, repr=False)

    n_forces = 12  # 4 corners x 3 components

    @property
    def corners(self) -> np.ndarray:
        """(4, 3) corner positions in the sole frame, m."""
        a, b = self.half_length, self.half_width
        return np.array([[a, b, 0.0], [a, -b, 0.0], [-a, -b, 0.0], [-a, b, 0.0]])

    @property
    def target(self) -> float:
        """The weight the ramp is heading for (0: being removed, 1: being added)."""
        return self._target

    @property
    def releasing(self) -> bool:
        """Ramping out: the sole still carries force but is no longer held by physics."""
        return self._target < self.weight

    def ramp_to(self, target: float) -> None:
        """Start ramping the weight towards ``target`` (0: remove, 1: add)."""
        self._target = min(max(float(target), 0.0), 1.0)

    def advance(self, dt: float) -> None:
        """Move the weight towards its target by ``dt / ramp_time``."""
        step = dt / self.ramp_time if self.ramp_time > 0 else 1.0
        change = min(max(self._target - self.weight, -step), step)
        self.weight = min(max(self.weight + change, 0.0), 1.0)

    def force_jacobian(self, kin: Kinematics) -> np.ndarray:
        """(12, nv) stacked corner Jacobians (world, linear): generalized force is ``Jᵀ f``."""
        return _corner_jacobians(kin.rot[self.frame], kin.J[self.frame], self.corners)

    def force_constraints(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(C, lower, upper)`` on the 12 corner forces: pyramid and normal bounds.

        Returns 5 rows per corner: two pyramid pairs as ``-inf <= (t ∓ k n) · f <= 0`` and
        ``f_min w <= n · f <= f_max w`` with ``k = mu / sqrt(2)`` and ``w`` the ramp weight.
        """
        return _pyramid_rows(
            kin.rot[self.frame],
            self.mu / np.sqrt(2.0),
            self.f_min * self.weight,
            self.f_max * self.weight,
        )


@njit(cache=True)
def _corner_jacobians(R: np.ndarray, J: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Rows ``J_lin - s(R c_k) J_ang`` of the four corners ``c_k`` (sole frame), stacked."""
    out = np.empty((12, J.shape[1]))
    for k in range(4):
        out[3 * k : 3 * k + 3] = J[:3] - skew(R @ corners[k]) @ J[3:]
    return out


@njit(cache=True)
def _pyramid_rows(R: np.ndarray, k: float, f_low: float, f_high: float):
    """The 20 rows of :meth:`FlatFootContact.force_constraints` for a sole with axes ``R``
    (tangents t1, t2 and normal n its columns) and ``k = mu / sqrt(2)``."""
    t1, t2, n = R[:, 0], R[:, 1], R[:, 2]
    block = np.empty((5, 3))
    block[0], block[1], block[2], block[3], block[4] = (
        t1 - k * n,
        -t1 - k * n,
        t2 - k * n,
        -t2 - k * n,
        n,
    )
    C = np.zeros((20, 12))
    lower, upper = np.full(20, -np.inf), np.zeros(20)
    for i in range(4):
        C[5 * i : 5 * i + 5, 3 * i : 3 * i + 3] = block
        lower[5 * i + 4], upper[5 * i + 4] = f_low, f_high
    return C, lower, upper
