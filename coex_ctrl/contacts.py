"""Flat-foot contacts: one six-axis wrench per sole, its contact wrench cone, force ramps.

A sole in contact exerts the wrench ``w = (f, τ)`` on the robot: the force ``f`` (N) and
the moment ``τ`` (N m) about the sole centre, both in the sole's own axes (x forward
along the sole, z its normal). Its generalized force is ``J_wᵀ w`` with
``J_w = blockdiag(Rᵀ, Rᵀ) J`` (:meth:`FlatFootContact.wrench_jacobian`), ``J`` the sole
frame's world-aligned Jacobian of Table I and ``R`` the sole's rotation.

The wrench is held in the contact wrench cone of the rectangular sole, the set of
wrenches that four corner forces inside their friction pyramids can exert (Caron, Pham
and Nakamura, "Stability of surface contacts for humanoid robots: closed-form formulae
of the contact wrench cone for rectangular support areas", ICRA 2015). With the sole's
half sizes ``X`` (length) and ``Y`` (width) and the pyramid coefficient ``μ = mu / √2``
(the pyramid inscribed in the friction cone of coefficient ``mu``), its 16 rows are

* friction, ``|f_x| <= μ f_z`` and ``|f_y| <= μ f_z``;
* the centre of pressure inside the sole, ``|τ_x| <= Y f_z`` and ``|τ_y| <= X f_z``;
* the yaw moment, ``τ_min <= τ_z <= τ_max`` with
  ``τ_min = -μ (X + Y) f_z + |Y f_x - μ τ_x| + |X f_y - μ τ_y|`` and
  ``τ_max = μ (X + Y) f_z - |Y f_x + μ τ_x| - |X f_y + μ τ_y|``, each absolute value
  split into its two signs (eight rows).

Below them, the normal force is bounded, ``f_min <= f_z <= weight * f_max``. ``weight``
in [0, 1] is the contact's ramp: adding a contact raises it from 0 to 1 over
``ramp_time`` seconds, removing one lowers it to 0, so that the sole's load comes and
goes continuously; a sole with weight 0 has no wrench variables at all (an unloaded sole
is the cone's apex, a degenerate vertex where all 16 rows meet). A sole being removed
(``releasing``) is bounded by ``weight * load`` as well, ``load`` its normal force when
the removal began: ``f_max`` is a few body weights, and without that bound the sole could
drop its load in the first ticks of the ramp and the other take it as a kick
(docs/experiments/032-liftoff-and-leg-momentum.md). It keeps its bounded wrench, but the
physics level no longer holds it still: with both soles flat the CoM sits between them,
outside the sole about to carry it alone, so the robot must start to roll towards the
swing side as the load leaves the other sole, which a fixed sole would forbid. The
controller holds a releasing sole with a task instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from coex_ctrl.kinematics import Kinematics

__all__ = ["WRENCH_CONE_ROWS", "FlatFootContact", "sole_constraints", "wrench_cone"]

WRENCH_CONE_ROWS = 16  # rows of the closed-form cone of a rectangular sole


@dataclass
class FlatFootContact:
    """A rectangular sole that may touch the ground.

    Attributes:
        frame: sole frame name (origin at the sole centre, z normal to the sole).
        half_length, half_width: half sizes of the sole rectangle, m.
        mu: friction coefficient of the cone the corners' pyramids are inscribed in.
        f_min: minimum normal force of the sole, N.
        f_max: maximum normal force of the sole at full weight, N: the ramp scales it,
            so that it bounds the sole's load while the sole is added or removed.
        ramp_time: time to add or remove the contact, s.
        weight: current ramp value in [0, 1] (1: fully in contact).
        load: the normal force when the current removal began, N (infinite when it was
            not given): a releasing sole carries at most ``weight * load``.
    """

    frame: str
    half_length: float = 0.125
    half_width: float = 0.07
    mu: float = 0.7
    f_min: float = 0.0
    f_max: float = 8000.0
    ramp_time: float = 0.05
    weight: float = 1.0
    load: float = math.inf
    _target: float = field(default=1.0, init=False, repr=False)

    n_wrench = 6  # [f; τ] in the sole's axes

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

    def ramp_to(self, target: float, load: float | None = None) -> None:
        """Start ramping the weight towards ``target`` (0: remove, 1: add).

        ``load``: the sole's normal force now, N (its sensor's); a removal that starts
        here keeps the sole's force under ``weight * load`` (None: no such bound).
        """
        target = min(max(float(target), 0.0), 1.0)
        if target < self._target:
            self.load = math.inf if load is None else max(float(load), 0.0)
        self._target = target

    def advance(self, dt: float) -> None:
        """Move the weight towards its target by ``dt / ramp_time``."""
        step = dt / self.ramp_time if self.ramp_time > 0 else 1.0
        change = min(max(self._target - self.weight, -step), step)
        self.weight = min(max(self.weight + change, 0.0), 1.0)

    def wrench_jacobian(self, kin: Kinematics) -> np.ndarray:
        """(6, nv) ``J_w``: the sole's Jacobian in its own axes, [linear; angular], so that
        the generalized force of the sole wrench ``w`` (sole axes, about the sole centre)
        is ``J_wᵀ w``."""
        return _in_sole_axes(kin.rot[self.frame], kin.J[self.frame])

    def wrench_constraints(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(C, lower, upper)`` on the sole wrench ``[f; τ]`` (sole axes, N and N m):
        the 16 cone rows of :func:`wrench_cone` as ``-inf <= C w <= 0``, then the normal
        force ``f_min <= f_z <= weight * f_max`` (and ``<= weight * load`` while
        releasing). Constant in the sole's axes but for the ramp."""
        return sole_constraints(self.parameters())

    def parameters(self) -> np.ndarray:
        """(5,) what :func:`sole_constraints` takes: half length, half width (m), ``mu``,
        ``f_min`` and the normal force's upper bound (N): ``weight * f_max``, and at most
        ``weight * load`` while releasing (but never below ``f_min``)."""
        f_upper = self.weight * self.f_max
        if self.releasing:
            f_upper = max(min(f_upper, self.weight * self.load), self.f_min)
        return np.array([self.half_length, self.half_width, self.mu, self.f_min, f_upper])


@njit(cache=True)
def sole_constraints(parameters: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`FlatFootContact.wrench_constraints` from the sole's
    :meth:`~FlatFootContact.parameters`: ``(C, lower, upper)``, (17, 6), (17,), (17,)."""
    half_length, half_width, mu, f_min, f_max = parameters
    C = np.zeros((WRENCH_CONE_ROWS + 1, 6))
    C[:WRENCH_CONE_ROWS] = wrench_cone(half_length, half_width, mu)
    C[WRENCH_CONE_ROWS, 2] = 1.0
    lower = np.full(WRENCH_CONE_ROWS + 1, -np.inf)
    upper = np.zeros(WRENCH_CONE_ROWS + 1)
    lower[-1], upper[-1] = f_min, f_max
    return C, lower, upper


@njit(cache=True)
def _in_sole_axes(R: np.ndarray, J: np.ndarray) -> np.ndarray:
    """``blockdiag(Rᵀ, Rᵀ) J`` for a world-aligned [linear; angular] Jacobian ``J``."""
    out = np.empty_like(J)
    out[:3] = R.T @ J[:3]
    out[3:] = R.T @ J[3:]
    return out


@njit(cache=True)
def wrench_cone(half_length: float, half_width: float, mu: float) -> np.ndarray:
    """(16, 6) rows ``W`` of the contact wrench cone ``W [f; τ] <= 0`` of a rectangular
    sole (module docstring; Caron, Pham and Nakamura 2015), wrench in the sole's axes
    about its centre, the corners' pyramids inscribed in the cone of coefficient ``mu``.
    """
    X, Y, m = half_length, half_width, mu / np.sqrt(2.0)
    W = np.zeros((WRENCH_CONE_ROWS, 6))
    # |f_x| <= μ f_z, |f_y| <= μ f_z.
    W[0, 0], W[0, 2] = 1.0, -m
    W[1, 0], W[1, 2] = -1.0, -m
    W[2, 1], W[2, 2] = 1.0, -m
    W[3, 1], W[3, 2] = -1.0, -m
    # |τ_x| <= Y f_z, |τ_y| <= X f_z: the centre of pressure inside the sole.
    W[4, 3], W[4, 2] = 1.0, -Y
    W[5, 3], W[5, 2] = -1.0, -Y
    W[6, 4], W[6, 2] = 1.0, -X
    W[7, 4], W[7, 2] = -1.0, -X
    # τ_min <= τ_z <= τ_max, the absolute values split into both signs (s1, s2):
    # -τ_z - μ(X + Y) f_z + s1 (Y f_x - μ τ_x) + s2 (X f_y - μ τ_y) <= 0 and
    #  τ_z - μ(X + Y) f_z + s1 (Y f_x + μ τ_x) + s2 (X f_y + μ τ_y) <= 0.
    k = 8
    for side in (-1.0, 1.0):
        for s1 in (-1.0, 1.0):
            for s2 in (-1.0, 1.0):
                W[k, 0], W[k, 1] = s1 * Y, s2 * X
                W[k, 2] = -m * (X + Y)
                W[k, 3], W[k, 4] = side * s1 * m, side * s2 * m
                W[k, 5] = side
                k += 1
    return W
