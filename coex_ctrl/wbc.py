"""The whole-body formulation: physics at level 0, the tasks below, torques out.

Decision variables ``x = [v̇ (nv); w / U (6 per active sole)]``: the generalized
acceleration and each sole's contact wrench ``w = (f, τ)`` (about the sole centre, in the
sole's own axes, :mod:`coex_ctrl.contacts`), in units ``U`` of ``FORCE_UNIT`` = 1 kN for
the forces and ``MOMENT_UNIT`` = 100 N m (1 kN at 0.1 m, about the sole's half sizes) for
the moments, so that the tasks' damping acts on accelerations rather than on forces of
hundreds of newtons and the wrench regularisation weighs a sole's force and its centre
of pressure alike. ``v̇`` follows the generalized velocity's convention (base linear
and angular acceleration in the base frame, then the joints;
:mod:`coex_ctrl.kinematics`). With ``M`` (joint armature included), ``h = C(q, v) v +
G(q)`` from the MNE (Table IV) and the soles' wrench Jacobians ``J_w`` of Table I, level 0
holds the physics:

* floating-base rows of the equations of motion, ``M_b v̇ + h_b = J_w,bᵀ w`` (6 rows);
* held soles do not accelerate: ``J_s v̇ = -J̇_s v - K J_s v`` (world-aligned; ``K``
  damps what velocity a sole still has after touchdown), 6 rows for one sole and 10 for
  two (:func:`stance_rows`); a sole being released keeps its wrench but not these rows;
* the wrench cones and normal-force bounds (:mod:`coex_ctrl.contacts`);
* torque limits, ``-τ_max <= M_a v̇ + h_a - J_w,aᵀ w <= τ_max``;
* joint limits as acceleration bounds: ``q̈`` such that ``q + q̇ T + ½ q̈ T²`` stays in
  range over the horizon ``T``.

The equalities are independent by construction (16 in double support, 12 in single
support or while a sole is released), so they are solved once per tick without a rank
decision, ``x = x0 + Z z`` (:func:`reduce`, one QR): ``x0`` their minimum-norm solution and ``Z``
an orthonormal basis of their null space, 10 columns in double support, 8 in single
support and 14 while a sole is released. Level 0's inequalities and every task level
are posed in ``z``, their rows keeping the lengths they have in ``x``
(:attr:`coex_ctrl.hqp.Level.a_norms`), so that the hierarchy in ``z`` is the one in
``x``. Then one level per list of tasks, in priority order (feet, CoM or momentum,
torso, posture, wrenches). The joint torques follow from the solution,
``τ = M_a v̇ + h_a - J_w,aᵀ w``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numba import njit

from coex_ctrl import dynamics, hqp, kinematics
from coex_ctrl.contacts import WRENCH_CONE_ROWS, FlatFootContact, sole_constraints
from coex_ctrl.model import RobotModel
from coex_ctrl.tasks import TaskContext, wrench_units

__all__ = [
    "FORCE_UNIT",
    "MOMENT_UNIT",
    "Task",
    "TaskLevel",
    "WBCResult",
    "WholeBodyQP",
    "reduce",
    "stance_rows",
]

FORCE_UNIT = 1000.0  # N per unit of a wrench's force variable
MOMENT_UNIT = 100.0  # N m per unit of a wrench's moment variable


class Task(Protocol):
    """Anything that gives equality rows on ``x`` (:mod:`coex_ctrl.tasks`)."""

    def equations(self, ctx: TaskContext) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)``: rows ``A x = b``, ``A`` with ``nv + ctx.n_wrench`` columns."""
        ...


@dataclass(frozen=True)
class TaskLevel:
    """One priority level of tasks.

    Attributes:
        name: shown in diagnostics.
        tasks: stacked at this level.
        damping: λ of the level's damped least squares (:class:`coex_ctrl.hqp.Level`),
            for tasks near a singular direction (a torso roll that two flat soles block
            at second order); 0 for the exact least squares.
    """

    name: str
    tasks: list[Task]
    damping: float = 0.0


@dataclass(frozen=True)
class WBCResult:
    """One solve of the whole-body QP.

    Attributes:
        tau: (nv - 6,) joint torques, N m (apply them only if ``hqp.usable``).
        vdot: (nv,) generalized acceleration (base part in the base frame,
            [linear; angular]), m/s^2 and rad/s^2.
        wrenches: sole frame name -> (6,) contact wrench ``[f; τ]`` on the robot, about
            the sole centre in the sole's axes, N and N m.
        hqp: the hierarchy's result, in the reduced variables ``z`` (status, per-level
            residuals, active rows).
        level_names: the name of each level, as in ``hqp.residuals``.
        timings: seconds spent in "model" (kinematics and dynamics), "build", "solve".
        kin: the kinematics of the tick (reused by callers for diagnostics).
        h: (nv,) ``C v + G``, generalized forces (base part: base-frame
            [force; torque]), N and N m.
    """

    tau: np.ndarray
    vdot: np.ndarray
    wrenches: dict[str, np.ndarray]
    hqp: hqp.HQPResult
    level_names: list[str]
    timings: dict[str, float]
    kin: kinematics.Kinematics
    h: np.ndarray


def stance_rows(
    J: list[np.ndarray], drift: list[np.ndarray], normals: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """The held soles' rows ``J_s`` and drifts ``J̇_s v`` (world-aligned Jacobians and
    biases, [linear; angular], 6 rows each), independent by construction.

    One sole: its 6 rows. Two soles: 10 rows, the soles' x and z, the mean of their
    world-y rows, the mean of their rotations, and their relative rotation about the two
    axes orthogonal to the soles' mean normal ``n`` (``normals``: each sole's z axis):

    * the sideways distance between the soles is left to the motion: it is what blocks
      the pelvis roll of a double support at second order (the hip A/A centres, 2h apart
      on the pelvis, sit over the sole lines: a roll θ brings them 2h (1 - cos θ) closer,
      1.3 mm at 7° for h = 0.088 m). A real sole takes that up by rolling onto an edge
      and in its compliance, so the roll, and with it the CoM's sideways motion, is there
      to first order in every double support (docs/experiments/020-lateral-sway.md);
    * the relative rotation about ``n`` is dropped: no leg has a hip yaw or an ankle roll,
      so a leg's joint axes span only the pelvis's x axis and the leg's pitch axis, and
      with both soles flat (the hips' abductions equal) the soles cannot rotate relative
      to each other about the normal at all. Its row is then zero, and near such a pose
      it is nearly so: a rank decided by a threshold there would change from tick to
      tick.
    """
    if len(J) == 1:
        return J[0], drift[0]
    T = _pair_combination(normals[0], normals[1])
    return T @ np.vstack(J), T @ np.concatenate(drift)


@njit(cache=True)
def _pair_combination(n1: np.ndarray, n2: np.ndarray) -> np.ndarray:
    """(10, 12) ``T``: two held soles' 10 independent rows ``T [J_1; J_2]`` of
    :func:`stance_rows`, for the soles' normals ``n1``, ``n2`` (world)."""
    n = n1 + n2
    n = n / np.linalg.norm(n)
    t1 = -n[0] * n
    t1[0] += 1.0
    t1 = t1 / np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    T = np.zeros((10, 12))
    T[0, 0], T[1, 2], T[2, 6], T[3, 8] = 1.0, 1.0, 1.0, 1.0  # x and z of each sole
    T[4, 1] = T[4, 7] = 0.5  # the soles' mean y
    for i in range(3):
        T[5 + i, 3 + i] = T[5 + i, 9 + i] = 0.5  # their mean rotation
        T[8, 3 + i], T[8, 9 + i] = -t1[i], t1[i]  # their relative rotation, but about n
        T[9, 3 + i], T[9, 9 + i] = -t2[i], t2[i]
    return T


@njit(cache=True)
def reduce(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``x0, Z`` with ``{x : A x = b} = {x0 + Z z}`` for rows ``A`` (m, n) of full row
    rank: ``x0`` the minimum-norm solution, ``Z`` an orthonormal basis (n, n - m) of the
    null space.

    One Householder QR of ``Aᵀ`` padded to a square matrix, so that ``Q`` is complete:
    its first m columns span the rows of ``A`` and the others, orthogonal to them, are
    ``Z``; ``x0 = Q_1 R_1⁻ᵀ b``. No rank is decided: the physics rows are independent by
    construction (:func:`stance_rows`).
    """
    m, n = A.shape
    padded = np.zeros((n, n))
    padded[:, :m] = A.T
    Q, R = np.linalg.qr(padded)
    y = np.linalg.solve(np.ascontiguousarray(R[:m, :m].T), b)
    return np.ascontiguousarray(Q[:, :m]) @ y, np.ascontiguousarray(Q[:, m:])


@njit(cache=True)
def _physics_rows(
    M: np.ndarray,
    h: np.ndarray,
    J_frames: np.ndarray,
    Jdot_v_frames: np.ndarray,
    rot_frames: np.ndarray,
    soles: np.ndarray,
    held: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    sole_damping: float,
    tau_limit: np.ndarray,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    horizon: float,
    parameters: np.ndarray,
):
    """Level 0's rows (module docstring) in ``x = [v̇; w / U]``: ``(A, b, C, lower,
    upper)``, and the stacked wrench Jacobian ``J_w`` (6 per active sole, nv).

    Args:
        J_frames, Jdot_v_frames, rot_frames: the tick's frames' world-aligned Jacobians
            (f, 6, nv), biases ``J̇ v`` (f, 6) and rotations (f, 3, 3)
            (:class:`~coex_ctrl.kinematics.Kinematics`).
        soles: (k,) the k active soles' indices among those frames.
        held: (k,) which of them physics holds still (not being released).
        q_lower, q_upper, horizon: the joint limits (rad) and the horizon ``T`` (s) of
            their acceleration bounds, ``q + q̇ T + ½ q̈ T²`` within range.
        parameters: (k, 5) each sole's
            :meth:`~coex_ctrl.contacts.FlatFootContact.parameters`, for its wrench cone and
            normal-force bound (:func:`~coex_ctrl.contacts.sole_constraints`).
    """
    J, Jdot_v, R = J_frames[soles], Jdot_v_frames[soles], rot_frames[soles]
    k, nv = J.shape[0], M.shape[0]
    nj, n_w, per = nv - 6, 6 * J.shape[0], WRENCH_CONE_ROWS + 1
    units = np.empty(n_w)
    Jw = np.empty((n_w, nv))
    for i in range(k):
        units[6 * i : 6 * i + 3], units[6 * i + 3 : 6 * i + 6] = FORCE_UNIT, MOMENT_UNIT
        Jw[6 * i : 6 * i + 3] = R[i].T @ J[i, :3]
        Jw[6 * i + 3 : 6 * i + 6] = R[i].T @ J[i, 3:]
    Jf = np.expand_dims(units, 1) * Jw  # generalized force per unit wrench variable
    # Held soles: J_s v̇ = -J̇_s v - K J_s v (stance_rows).
    index = np.flatnonzero(held)
    if len(index) == 2:
        a, c = index[0], index[1]
        T = _pair_combination(np.ascontiguousarray(R[a][:, 2]), np.ascontiguousarray(R[c][:, 2]))
        Js = T @ np.vstack((J[a], J[c]))
        drift = T @ np.concatenate((Jdot_v[a], Jdot_v[c]))
    elif len(index) == 1:
        Js, drift = J[index[0]].copy(), Jdot_v[index[0]].copy()
    else:
        Js, drift = np.zeros((0, nv)), np.zeros(0)
    A = np.zeros((6 + Js.shape[0], nv + n_w))
    b = np.empty(A.shape[0])
    # Equations of motion, floating-base rows: [M_b  -J_w,bᵀ] x = -h_b.
    A[:6, :nv] = M[:6]
    A[:6, nv:] = -Jf[:, :6].T
    b[:6] = -h[:6]
    A[6:, :nv] = Js
    b[6:] = -drift - sole_damping * (Js @ v)
    C = np.zeros((2 * nj + per * k, nv + n_w))
    lower, upper = np.empty(C.shape[0]), np.empty(C.shape[0])
    # Torque limits: τ = [M_a  -J_w,aᵀ] x + h_a.
    C[:nj, :nv] = M[6:]
    C[:nj, nv:] = -Jf[:, 6:].T
    lower[:nj], upper[:nj] = -tau_limit - h[6:], tau_limit - h[6:]
    # Joint limits over the horizon T: q + q̇ T + ½ q̈ T² within range.
    for i in range(nj):
        C[nj + i, 6 + i] = 1.0
    T, q_j, qd_j = horizon, q[7:], v[6:]
    lower[nj : 2 * nj] = 2.0 * (q_lower - q_j - qd_j * T) / T**2
    upper[nj : 2 * nj] = 2.0 * (q_upper - q_j - qd_j * T) / T**2
    # Wrench cones and normal-force bounds, each sole's on its own wrench.
    for i in range(k):
        rows = 2 * nj + per * i
        cone, cone_lower, cone_upper = sole_constraints(parameters[i])
        C[rows : rows + per, nv + 6 * i : nv + 6 * i + 6] = cone * units[:6]
        lower[rows : rows + per], upper[rows : rows + per] = cone_lower, cone_upper
    return A, b, C, lower, upper, Jw


@njit(cache=True)
def _level_zero(*physics):
    """Level 0 solved and posed in ``z`` in one call: its equalities' ``x = x0 + Z z``
    (:func:`reduce`), its inequalities ``lower <= C_z z <= upper`` with their rows'
    lengths in ``x``, and ``J_w``, from :func:`_physics_rows`'s arguments ``physics``:
    ``(x0, Z, C_z, lower, upper, c_norms, J_w)``."""
    A, b, C, lower, upper, Jw = _physics_rows(*physics)
    x0, Z = reduce(A, b)
    Cz, shift, c_norms = _reduced(C, np.zeros(len(C)), x0, Z)
    return x0, Z, Cz, lower + shift, upper + shift, c_norms, Jw


@njit(cache=True)
def _reduced(A: np.ndarray, b: np.ndarray, x0: np.ndarray, Z: np.ndarray):
    """Rows ``A x = b`` in ``z`` (``x = x0 + Z z``): ``(A Z, b - A x0, ‖rows of A‖)``."""
    return A @ Z, b - A @ x0, np.sqrt(np.sum(A * A, axis=1))


class WholeBodyQP:
    """Assembles and solves the prioritized whole-body problem every tick.

    Args:
        model: the controller's robot model.
        contacts: sole frame name -> contact; those with weight > 0 enter the problem.
        frames: task frames whose kinematics the tasks need (sole frames are added).
        solver: an :data:`coex_ctrl.hqp.SOLVERS` back-end (a cascade if a level is
            damped); by default the DAQP cascade, as :func:`coex_ctrl.hqp.solve`'s.
        joint_limit_horizon: T of the joint-limit acceleration bounds, s.
        with_centroidal: compute ``A_G`` and ``Ȧ_G v`` for momentum tasks.
        sole_damping: ``K`` of the stance rows ``J_s v̇ = -J̇_s v - K J_s v``, 1/s: a sole
            that lands still moving is brought to rest rather than kept sliding.
        budget: the solver work each solve may take (:class:`coex_ctrl.hqp.Budget`).

    Raises:
        ValueError: an unknown ``solver``, or a contact or task frame the model lacks.

    Attributes:
        tau_limit: (nv - 6,) the motors' torque limits the problem keeps to, N m: the
            model's, lowered where a motor is known to deliver less
            (:class:`coex_ctrl.motors.MotorMonitor`).
    """

    def __init__(
        self,
        model: RobotModel,
        contacts: dict[str, FlatFootContact],
        frames: tuple[str, ...] = ("torso",),
        solver: str = "cascade:daqp",
        joint_limit_horizon: float = 0.1,
        with_centroidal: bool = False,
        sole_damping: float = 0.0,
        budget: hqp.Budget = hqp.DEFAULT_BUDGET,
    ) -> None:
        if solver not in hqp.SOLVERS:
            raise ValueError(f"unknown solver {solver!r}; expected one of {list(hqp.SOLVERS)}")
        self.model = model
        self.contacts = contacts
        self.frames = tuple(dict.fromkeys((*contacts, *frames)))
        for name in self.frames:
            model.frame(name)
        self.solver = solver
        self.horizon = joint_limit_horizon
        self.with_centroidal = with_centroidal
        self.sole_damping = sole_damping
        self.budget = budget
        self.tau_limit = np.array(model.tau_limit, dtype=float)

    def physics_level(
        self,
        M: np.ndarray,
        h: np.ndarray,
        kin: kinematics.Kinematics,
        q: np.ndarray,
        v: np.ndarray,
        active: list[str],
    ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        """Level 0's rows in ``x``, ``(A, b, C, lower, upper)``, and the stacked wrench
        Jacobian ``J_w`` (6 per active sole, nv), in one compiled call."""
        *rows, Jw = _physics_rows(*self._physics_arguments(M, h, kin, q, v, active))
        return tuple(rows), Jw

    def _physics_arguments(
        self,
        M: np.ndarray,
        h: np.ndarray,
        kin: kinematics.Kinematics,
        q: np.ndarray,
        v: np.ndarray,
        active: list[str],
    ) -> tuple:
        """What :func:`_physics_rows` and :func:`_level_zero` take, for the soles
        ``active``."""
        contacts = [self.contacts[c] for c in active]
        model = self.model
        return (
            M,
            h,
            kin.J_frames,
            kin.Jdot_v_frames,
            kin.rot_frames,
            np.array([kin.names.index(c) for c in active], dtype=np.int64),
            np.array([not c.releasing for c in contacts], dtype=np.bool_),
            q,
            v,
            self.sole_damping,
            self.tau_limit,
            model.q_lower,
            model.q_upper,
            self.horizon,
            np.array([c.parameters() for c in contacts]).reshape(len(active), 5),
        )

    def solve(
        self,
        q: np.ndarray,
        v: np.ndarray,
        levels: list[TaskLevel],
        kin: kinematics.Kinematics | None = None,
        start: float | None = None,
    ) -> WBCResult:
        """Solve physics plus ``levels`` (highest first) at state (q, v).

        Args:
            kin: the tick's kinematics of ``self.frames`` if the caller has it already.
            start: the ``time.perf_counter()`` of the tick's start, from which the
                budget's wall time counts (:func:`coex_ctrl.hqp.solve`).

        Returns the torques and the solution; on a failed solve ``hqp.status`` says why,
        ``hqp.usable`` is False and ``tau`` is not to be applied (NaN when the solver
        returned nothing; the controller decides what to send instead). Raises
        ValueError on a malformed state (:func:`coex_ctrl.kinematics.compute`) and on a
        damped level with the ``"daqp"`` back-end.
        """
        t0 = time.perf_counter()
        model = self.model
        if kin is None:
            kin = kinematics.compute(model, q, v, list(self.frames))
        terms = dynamics.compute_all_terms(model, q, v, self.with_centroidal)
        M, centroidal = terms.M, terms.centroidal
        h = terms.C @ v + terms.G
        t1 = time.perf_counter()
        active = [name for name, c in self.contacts.items() if c.weight > 0.0]
        x0, Z, C0, lower0, upper0, c_norms, Jw = _level_zero(
            *self._physics_arguments(M, h, kin, q, v, active)
        )
        ctx = TaskContext(model, q, v, kin, 6 * len(active), centroidal, FORCE_UNIT, MOMENT_UNIT)
        rows = [task.equations(ctx) for level in levels for task in level.tasks]
        if rows:  # every task row reduced at once, then cut into the levels
            A, b = np.vstack([a for a, _ in rows]), np.concatenate([b for _, b in rows])
            Az, bz, a_norms = _reduced(A, b, x0, Z)
        else:
            Az, bz, a_norms = np.zeros((0, Z.shape[1])), np.zeros(0), np.zeros(0)
        # Level 0 holds the inequality rows, the task levels the equality rows.
        ends = np.cumsum([0] + [len(b) for _, b in rows])
        a_rows = np.concatenate(([0], ends[np.cumsum([0] + [len(lv.tasks) for lv in levels])]))
        c_rows = np.full(len(levels) + 2, len(C0))
        c_rows[0] = 0
        stacked = (Az, bz, C0, lower0, upper0, a_rows, c_rows)
        dampings = np.array([0.0] + [level.damping for level in levels])
        t2 = time.perf_counter()
        result = hqp.solve_stacked(
            stacked, (a_norms, c_norms), dampings, self.solver, self.budget, start
        )
        t3 = time.perf_counter()
        nv = model.nv
        x = x0 + Z @ result.x
        vdot = x[:nv]
        w = wrench_units(len(active), FORCE_UNIT, MOMENT_UNIT) * x[nv:]
        tau = M[6:] @ vdot + h[6:] - Jw[:, 6:].T @ w
        wrenches = {c: w[6 * k : 6 * (k + 1)] for k, c in enumerate(active)}
        return WBCResult(
            tau=tau,
            vdot=vdot,
            wrenches=wrenches,
            hqp=result,
            level_names=["physics"] + [level.name for level in levels],
            timings={"model": t1 - t0, "build": t2 - t1, "solve": t3 - t2},
            kin=kin,
            h=h,
        )
