"""Tasks of the whole-body QP: each gives equality rows ``A x = b`` in ``x = [v̇; w]``.

``v̇`` (nv) is the generalized acceleration (base part in the base frame, see
:mod:`coex_ctrl.kinematics`), ``w`` the stacked contact wrenches (6 per sole in contact,
``[f; τ]`` about the sole centre in the sole's axes, in the units of
:class:`TaskContext`; :mod:`coex_ctrl.wbc`). A motion
task asks for a desired acceleration from a PD on its error plus a feed-forward,

    a_des = a_ref + K_p e + K_d (ẋ_ref - ẋ),      rows:  J v̇ = a_des - J̇ v,

with the Jacobian ``J`` and bias ``J̇ v`` of Table I. Gains are per task, in SI units:
stiffness ``kp`` in 1/s² and damping ``kd`` in 1/s (an acceleration per metre or radian
of error and per m/s or rad/s of velocity error): a critically damped task has
``kd = 2 sqrt(kp)``.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from coex_ctrl.kinematics import Kinematics
from coex_ctrl.model import RobotModel
from coex_ctrl.spatial import rotation_log

__all__ = [
    "ANGULAR_AXES",
    "COM_AXES",
    "POSE_AXES",
    "ComTask",
    "FramePoseTask",
    "MomentumRateTask",
    "PostureTask",
    "TaskContext",
    "WrenchRegularizationTask",
    "axis_mask",
    "wrench_units",
]


@dataclass(frozen=True)
class TaskContext:
    """What the tasks read at one tick.

    Attributes:
        model, q, v: the robot and its state.
        kin: Table I kinematics of the task frames and the CoM.
        n_wrench: number of wrench variables after ``v̇`` in ``x`` (6 per sole in contact).
        centroidal: ``(A_G, Ȧ_G v)`` when a momentum task needs it, else None.
        force_unit: newtons per unit of a wrench's force variable in ``x``.
        moment_unit: newton metres per unit of a wrench's moment variable in ``x``.
    """

    model: RobotModel
    q: np.ndarray
    v: np.ndarray
    kin: Kinematics
    n_wrench: int
    centroidal: tuple[np.ndarray, np.ndarray] | None = None
    force_unit: float = 1.0
    moment_unit: float = 1.0

    def motion_rows(self, J: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``[J 0] x = rhs``: rows acting on ``v̇`` only."""
        rows = np.zeros((J.shape[0], J.shape[1] + self.n_wrench))
        rows[:, : J.shape[1]] = J
        return rows, rhs


POSE_AXES = ("x", "y", "z", "roll", "pitch", "yaw")  # rows of a pose or momentum task
COM_AXES = ("x", "y", "z")
ANGULAR_AXES = ("roll", "pitch", "yaw")  # about the world x, y, z axes


def axis_mask(axes: Sequence[str] | None, names: tuple[str, ...]) -> np.ndarray:
    """The rows of ``names`` that ``axes`` keeps (all when ``axes`` is None), as booleans in
    the order of ``names`` whatever the order of ``axes``. The result is shared: do not
    modify it.

    Raises:
        ValueError: an axis not in ``names``, naming it and the valid ones.
    """
    return _axis_mask(None if axes is None else tuple(axes), names)


@functools.cache
def _axis_mask(axes: tuple[str, ...] | None, names: tuple[str, ...]) -> np.ndarray:
    if axes is None:
        return np.ones(len(names), dtype=bool)
    unknown = [a for a in axes if a not in names]
    if unknown:
        raise ValueError(f"unknown task axis {unknown[0]!r}; expected some of {list(names)}")
    return np.array([name in axes for name in names])


@dataclass
class FramePoseTask:
    """Pose of a frame: position and orientation, world-aligned, on the axes it names.

    Attributes:
        frame: frame name.
        kp_position (1/s²), kd_position (1/s): gains on the position error (m).
        kp_orientation (1/s²), kd_orientation (1/s): gains on the orientation error, the
            rotation vector of ``R_ref Rᵀ`` (rad, world axes).
        axes: the rows kept, named from :data:`POSE_AXES` (positions along, rotations
            about the world x, y, z axes), or None for all six: 4 joints per leg cannot
            do all 6, so a task keeps only what matters.
        position, rotation: reference pose (m; rotation world <- frame).
        velocity, acceleration: reference twist and its rate ``[linear; angular]``.
    """

    frame: str
    kp_position: float = 100.0
    kd_position: float = 20.0
    kp_orientation: float = 100.0
    kd_orientation: float = 20.0
    axes: tuple[str, ...] | None = None
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(6))
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros(6))

    def error(self, kin: Kinematics) -> np.ndarray:
        """(6,) pose error ``[p_ref - p; log(R_ref Rᵀ)]``, m and rad, world axes."""
        return _pose_error(self.position, self.rotation, kin.pos[self.frame], kin.rot[self.frame])

    def equations(self, ctx: TaskContext) -> tuple[np.ndarray, np.ndarray]:
        kin, f = ctx.kin, self.frame
        gains = np.array(
            [self.kp_position, self.kd_position, self.kp_orientation, self.kd_orientation]
        )
        return _pose_rows(
            kin.J[f],
            kin.Jdot_v[f],
            ctx.v,
            kin.pos[f],
            kin.rot[f],
            np.asarray(self.position, float),
            np.asarray(self.rotation, float),
            np.asarray(self.velocity, float),
            np.asarray(self.acceleration, float),
            gains,
            axis_mask(self.axes, POSE_AXES),
            ctx.n_wrench,
        )


@njit(cache=True)
def _pose_error(p_ref: np.ndarray, R_ref: np.ndarray, p: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``[p_ref - p; log(R_ref Rᵀ)]`` (m, rad, world axes)."""
    e = np.empty(6)
    e[:3] = p_ref - p
    e[3:] = rotation_log(R_ref @ R.T)
    return e


@njit(cache=True)
def _pose_rows(
    J: np.ndarray,
    Jdot_v: np.ndarray,
    v: np.ndarray,
    p: np.ndarray,
    R: np.ndarray,
    p_ref: np.ndarray,
    R_ref: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    gains: np.ndarray,
    mask: np.ndarray,
    n_wrench: int,
) -> tuple[np.ndarray, np.ndarray]:
    """The rows ``[J 0] x = a_des - J̇ v`` of :class:`FramePoseTask` kept by ``mask``, with
    ``a_des = a_ref + K_p e + K_d (ẋ_ref - J v)``; ``gains`` = (kp, kd) of the position,
    then of the orientation."""
    e = _pose_error(p_ref, R_ref, p, R)
    twist = J @ v
    keep = np.flatnonzero(mask)
    rows = np.zeros((len(keep), J.shape[1] + n_wrench))
    rhs = np.empty(len(keep))
    for r, i in enumerate(keep):
        kp, kd = (gains[0], gains[1]) if i < 3 else (gains[2], gains[3])
        rows[r, : J.shape[1]] = J[i]
        rhs[r] = acceleration[i] + kp * e[i] + kd * (velocity[i] - twist[i]) - Jdot_v[i]
    return rows, rhs


@dataclass
class ComTask:
    """Centre of mass position (world), on the axes it names.

    Attributes:
        kp (1/s²), kd (1/s): gains on the CoM error (m) and its velocity error (m/s).
        axes: the rows kept, named from :data:`COM_AXES`, or None for all three.
        position, velocity, acceleration: the CoM reference (m, m/s, m/s²).
    """

    kp: float = 100.0
    kd: float = 20.0
    axes: tuple[str, ...] | None = None
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def error(self, kin: Kinematics) -> np.ndarray:
        return self.position - kin.com

    def equations(self, ctx: TaskContext) -> tuple[np.ndarray, np.ndarray]:
        kin = ctx.kin
        a_des = (
            self.acceleration
            + self.kp * self.error(kin)
            + self.kd * (self.velocity - kin.J_com @ ctx.v)
        )
        m = axis_mask(self.axes, COM_AXES)
        return ctx.motion_rows(kin.J_com[m], (a_des - kin.Jdot_v_com)[m])


@dataclass
class PostureTask:
    """Joint posture: ``q̈_j = K_p (q_ref - q) - K_d q̇`` for every joint.

    Attributes:
        q_ref: (nv - 6,) joint positions, rad.
        kp (1/s²), kd (1/s): gains.
    """

    q_ref: np.ndarray
    kp: float = 25.0
    kd: float = 10.0

    def equations(self, ctx: TaskContext) -> tuple[np.ndarray, np.ndarray]:
        n_j = ctx.model.nv - 6
        rhs = self.kp * (self.q_ref - ctx.q[7:]) - self.kd * ctx.v[6:]
        return np.eye(n_j, ctx.model.nv + ctx.n_wrench, k=6), rhs


@dataclass
class WrenchRegularizationTask:
    """Contact wrenches close to a reference (by default an even share of the weight).

    ``w = w_ref`` on every wrench variable. As the lowest level it only picks among the
    wrench distributions the higher levels leave free (in double support, how the load
    and the moments are shared between the soles).

    Attributes:
        reference: (n_wrench,) wrenches ``[f; τ]`` per sole in contact (sole axes, N and
            N m), or None for each sole's even share of ``m g`` as its normal force, its
            centre of pressure at the sole centre.
    """

    reference: np.ndarray | None = None

    def equations(self, ctx: TaskContext) -> tuple[np.ndarray, np.ndarray]:
        n_w = ctx.n_wrench
        A = np.eye(n_w, ctx.model.nv + n_w, k=ctx.model.nv)
        units = wrench_units(n_w // 6, ctx.force_unit, ctx.moment_unit)
        if self.reference is not None:
            return A, np.asarray(self.reference, dtype=float) / units
        even = np.zeros(n_w)
        even[2::6] = ctx.model.total_mass * -ctx.model.gravity[2] / max(n_w // 6, 1)
        return A, even / units


@functools.cache
def wrench_units(n_soles: int, force_unit: float, moment_unit: float) -> np.ndarray:
    """The units of ``n_soles`` wrenches' variables, ``[force_unit] * 3 + [moment_unit] *
    3`` each (shared and read-only)."""
    units = np.tile([force_unit] * 3 + [moment_unit] * 3, n_soles)
    units.flags.writeable = False
    return units


@dataclass
class MomentumRateTask:
    """Rate of centroidal momentum: ``A_G v̇ = ḣ_des - Ȧ_G v`` (Lee and Goswami 2012).

    Attributes:
        rate: (6,) desired ``[ṗ; L̇_G]``: linear momentum rate (N) and angular momentum
            rate about the CoM (N m), world axes.
        axes: the rows kept, named from :data:`POSE_AXES` (the linear momentum along x,
            y, z; the angular momentum about x, y, z as roll, pitch, yaw), or None for all.
    """

    rate: np.ndarray = field(default_factory=lambda: np.zeros(6))
    axes: tuple[str, ...] | None = None

    def equations(self, ctx: TaskContext) -> tuple[np.ndarray, np.ndarray]:
        if ctx.centroidal is None:
            raise ValueError("MomentumRateTask needs the centroidal map in the TaskContext")
        A_G, Adot_v = ctx.centroidal
        m = axis_mask(self.axes, POSE_AXES)
        return ctx.motion_rows(A_G[m], (self.rate - Adot_v)[m])
