"""The planned walk's angular momentum in the ZMP reference: what the cart-table model
leaves out.

About the ZMP ``p`` on the ground, the moment balance of the whole body is (world axes,
CoM ``c`` at height ``h`` above the ground, mass ``M``, centroidal angular momentum
``L``, gravity ``g``)::

    p_x = c_x - (h c̈_x + L̇_y / M) / (g + c̈_z),    p_y = c_y - (h c̈_y - L̇_x / M) / (g + c̈_z)

The preview servo plans the cart-table part, ``c - h c̈ / g``; with ``L̇ = 0`` the CoM it
plans puts the ZMP on the reference. The walk it plans is not ``L̇ = 0``: the swing leg
brought forward in a third of a second, the stance leg and the pelvis rolling over the
stance hip move the ZMP by ``(L̇_y, -L̇_x) / (M g)``, about as far as the sole is long
(docs/experiments/032-liftoff-and-leg-momentum.md). The servo is given the cart-table ZMP
that puts the real one on the reference, ``p_ref + (L̇_y, -L̇_x) / (M g)``, with ``L̇``
the planned walk's: the model walked through the plan, every ``SAMPLE_TIME``, by inverse
kinematics on Table I's Jacobians (the soles on their footprints and swing paths, the CoM
on the servo's plan and the height path, the torso upright). At each sample the same
weighted rows give the velocity ``v`` from the targets' velocities and the acceleration
``v̇`` from their accelerations less ``J̇ v``, and ``L̇ = A_G v̇ + Ȧ_G v`` from the
centroidal map: differences of the samples spread the swing's onset over 20 ms either
side of the liftoff (docs/experiments/035-liftoff-onset.md). They remain where the walk
does not meet its rows or a knee is nearly straight (the leg's singularity), where the
rows' rates are not the walk's. The servo's CoM depends on the shift it is given, so
the two are iterated from the plain reference until a pass moves the servo's CoM by less
than ``CONVERGED`` (at most ``MAX_PASSES``): a sideways CoM off the walk's by a few
millimetres is a pelvis roll off by a few hundredths of a radian (the legs are rigid in
the frontal plane), whose swing leg then moves the x ZMP by centimetres
(docs/experiments/036-converged-passes.md). A prediction that moves
the pelvis with the servo's CoM, rolls it over the stance hip and bends the stance leg as
the walk does, where a swing leg alone under a pelvis carried at the standing height did
not (docs/experiments/033-planned-momentum.md).

Done once per model, for the plan's steps as the standing model would take them (same
gait, so the same steps and timing as the walk's plan, wherever it starts).

Frames: world (z up, x forward); positions m, times s (plan time).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numba import njit

from coex_ctrl import kinematics
from coex_ctrl.dynamics import _all_terms
from coex_ctrl.gait import FootstepPlan
from coex_ctrl.gait.swing import SwingSample
from coex_ctrl.kinematics import _kinematics
from coex_ctrl.model import RobotModel
from coex_ctrl.spatial import quat_to_rot, rotation_log

__all__ = ["CONVERGED", "MAX_PASSES", "SAMPLE_TIME", "PlannedMomentum"]

SAMPLE_TIME = 0.01  # s, the walk's samples for L and its rate
CONVERGED = 1e-3  # m: a pass moving the servo's CoM less ends the iteration
MAX_PASSES = 12  # servo and momentum iterated at most (docs/experiments/036-converged-passes.md)
_SOLES = ("l_sole", "r_sole")
_SIDE = {"left": "l_sole", "right": "r_sole"}
# Weights of the inverse kinematics' rows (_weights): the soles held, the CoM and the
# torso's pitch, the swing sole's roll.
_W_SOLE, _W_COM, _W_ROLL = 100.0, 10.0, 1.0
_DAMPING = 1e-8  # of the Gauss-Newton steps
_MAX_STEP = 0.1  # rad (or m): the largest change of a coordinate in one step
_ITERATIONS = 20
_TOLERANCE = 1e-6  # rad (or m): a step this small ends the iterations
_REACHED = 1e-4  # m (or rad): a sample whose held rows are met this closely has their rates
_STRAIGHT = 0.1  # rad: a knee bent less is near the leg's singularity (_walk_kernel)
SwingPath = Callable[[np.ndarray, np.ndarray, float, float], Callable[[float], SwingSample]]
ZmpOffset = Callable[[FootstepPlan, np.ndarray], np.ndarray]
ComPlan = Callable[[ZmpOffset | None], Callable[[float], SwingSample]]


class PlannedMomentum:
    """The ZMP shift ``(L̇_y, -L̇_x) / (M g)`` of the planned walk (module docstring).

    Args:
        model: the controller's model.
        q: (nq,) a standing configuration of it, both soles flat on the ground.
        plan: the footstep plan from the soles of ``q``.
        swing_path: ``(p0, p1, t0, t1) -> path``, the swing path the phase machine makes
            for a sole from ``p0`` to ``p1`` (world, m; plan times, s;
            :func:`coex_ctrl.walking.phases.swing_path`).
        com_plan: ``offset -> com``: the CoM reference (a function of plan time: the
            (3,) world CoM, its velocity and acceleration, m, m/s, m/s²) of the walk the
            references plan on ``plan`` from the CoM of ``q``
            when the servo's ZMP is shifted by ``offset`` (None: not shifted;
            :meth:`coex_ctrl.walking.references.GaitReferences.com_plan`).

    Attributes:
        times: (n,) the sample times, from 0 to the plan's end, s.
        com: (n, 3) the CoM of the walk planned in the last pass, world, m.
        passes: how many passes were made.
        pass_change: how far the last pass moved the servo's CoM (horizontal, largest
            over the samples), m: below ``CONVERGED`` unless ``MAX_PASSES`` ran out.
        q: (n, nq) the model's configurations along the planned walk.
        v: (n, nv) its generalized velocities (base part in the base frame).
        a: (n, nv) its generalized accelerations ``v̇``.
        L: (n, 3) its angular momentum about the CoM, world axes, N m s.
        rate: (n, 3) the rate of ``L``, N m (zero at either end).
        fit_error: the largest distance of a sole from its pose and of the CoM from the
            plan over the samples (m, and rad): non-zero where the model's legs cannot
            reach them (a knee at its limit), the momentum then that of the legs
            stretched towards them.
    """

    def __init__(
        self,
        model: RobotModel,
        q: np.ndarray,
        plan: FootstepPlan,
        swing_path: SwingPath,
        com_plan: ComPlan,
    ) -> None:
        self.model = model
        self.n_steps = len(plan.steps)
        self.weight = model.total_mass * -model.gravity[2]
        q = model.check_q(q)
        start = kinematics.compute(model, q, np.zeros(model.nv), list(_SOLES))
        self.times = np.arange(round(plan.duration / SAMPLE_TIME) + 1) * SAMPLE_TIME
        soles, swinging = _sole_targets(plan, start, swing_path, self.times)
        rotations = {f: start.rot[f] for f in _SOLES}
        offset: ZmpOffset | None = None
        self.com = None
        self.pass_change = np.inf
        self.passes = 0
        while self.pass_change >= CONVERGED and self.passes < MAX_PASSES:
            com = com_plan(offset)
            com_path = np.array([np.stack(com(t)) for t in self.times])
            if self.com is not None:
                self.pass_change = float(np.abs(com_path[:, 0, :2] - self.com[:, :2]).max())
            self.com = com_path[:, 0]
            walk = _walk(model, q, soles, rotations, swinging, com_path, SAMPLE_TIME)
            self.q, self.v, self.a, self.L, self.rate, self.fit_error = walk
            self.rate[[0, -1]] = 0.0
            self.passes += 1
            offset = self.zmp_offset

    def zmp_offset(self, plan: FootstepPlan, times: np.ndarray) -> np.ndarray:
        """(len(times), 2) the shift at the plan times ``times`` (s), m; zero outside the
        plan. ``plan`` is the walk's plan (the steps of the one given at
        construction, placed and timed as it places and times them).

        Raises:
            ValueError: a plan with another number of steps.
        """
        if len(plan.steps) != self.n_steps:
            raise ValueError(
                f"plan has {len(plan.steps)} steps, the planned momentum was made for "
                f"{self.n_steps}"
            )
        rate_x = np.interp(times, self.times, self.rate[:, 0], left=0.0, right=0.0)
        rate_y = np.interp(times, self.times, self.rate[:, 1], left=0.0, right=0.0)
        return np.column_stack((rate_y, -rate_x)) / self.weight


def _sole_targets(
    plan: FootstepPlan,
    start: kinematics.Kinematics,
    swing_path: SwingPath,
    times: np.ndarray,
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Sole frame -> (n, 3, 3) its planned position, velocity and acceleration at
    ``times`` (m, m/s, m/s²): at rest on its footprint, or on its swing path between
    liftoff and touchdown; and (n,) the index in ``_SOLES`` of the sole in the air, or
    -1."""
    ground = 0.5 * (start.pos["l_sole"][2] + start.pos["r_sole"][2])
    out = {f: np.zeros((len(times), 3, 3)) for f in _SOLES}
    for f in _SOLES:
        out[f][:, 0] = start.pos[f]
    swinging = np.full(len(times), -1)
    for step in plan.steps:
        sole = _SIDE[step.side]
        p0 = np.array([*step.start, ground])
        p1 = np.array([*step.position, ground])
        path = swing_path(p0, p1, step.t_liftoff, step.t_touchdown)
        in_air = (times > step.t_liftoff) & (times < step.t_touchdown)
        out[sole][in_air] = [np.stack(path(t)) for t in times[in_air]] or np.zeros((0, 3, 3))
        out[sole][times >= step.t_touchdown] = [p1, np.zeros(3), np.zeros(3)]
        swinging[in_air] = _SOLES.index(sole)
    return out, swinging


def _walk(
    model: RobotModel,
    q_start: np.ndarray,
    soles: dict[str, np.ndarray],
    rotations: dict[str, np.ndarray],
    swinging: np.ndarray,
    com: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """The walk with the soles on ``soles`` (rotated as ``rotations``), the CoM on
    ``com`` and the torso's pitch upright, sample by sample from ``q_start``
    (:func:`_walk_kernel`): its configurations, velocities, accelerations, angular
    momentum about the CoM and its rate; and the largest sole or CoM error left on the
    rows the stack holds.

    Args:
        soles: sole frame -> (n, 3, 3) its position, velocity and acceleration, at
            samples ``dt`` apart (s).
        swinging: (n,) per sample the index in ``_SOLES`` of the sole in the air, or -1.
        com: (n, 3, 3) the CoM, its velocity and acceleration.
    """
    link, rotation, position = model.frame_arrays((*_SOLES, "torso"))
    weights = np.array([_weights(side) for side in (-1, 0, 1)])
    knees = np.array([7 + j for j, name in enumerate(model.joint_names) if "knee" in name])
    return _walk_kernel(
        kinematics.tree(model),
        link,
        rotation,
        position,
        model.mass,
        model.com,
        model.gravity,
        model.inertia,
        model.armature,
        model.q_lower,
        model.q_upper,
        q_start,
        np.stack([soles[f] for f in _SOLES]),
        np.stack([rotations[f] for f in _SOLES]),
        swinging,
        com,
        weights,
        knees,
        dt,
    )


def _weights(swinging: int) -> np.ndarray:
    """(16,) the weights of the inverse kinematics' rows (each sole's position and
    rotation, the CoM, the torso's pitch) as the stack orders them
    (:mod:`coex_ctrl.walking.stack`): a sole on the ground held; the swing sole's
    position and pitch held, its roll below the CoM, its yaw left (it is the stance
    foot's: no hip yaw); with both soles down, their mean sideways position and yaw held
    (rows 1 and 5), their sideways distance nearly free (row 7: the physics level leaves
    it to the motion, :func:`coex_ctrl.wbc.stance_rows`, and it is what lets the pelvis
    roll) and their relative yaw left (row 11)."""
    w = np.r_[np.full(12, _W_SOLE), np.full(3, _W_COM), _W_COM]
    if swinging >= 0:
        w[6 * swinging + 3], w[6 * swinging + 5] = _W_ROLL, 0.0
    else:
        w[7], w[11] = _W_ROLL, 0.0
    return w


@njit(cache=True)
def _walk_kernel(
    tree: tuple,
    link: np.ndarray,
    rotation: np.ndarray,
    position: np.ndarray,
    mass: np.ndarray,
    com_local: np.ndarray,
    gravity: np.ndarray,
    inertia: np.ndarray,
    armature: np.ndarray,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    q_start: np.ndarray,
    soles: np.ndarray,
    rotations: np.ndarray,
    swinging: np.ndarray,
    com: np.ndarray,
    weights: np.ndarray,
    knees: np.ndarray,
    dt: float,
) -> tuple:
    """:func:`_walk` compiled, samples ``dt`` apart: per sample, from the previous
    samples' motion continued, damped Gauss-Newton steps on the weighted rows (soles,
    CoM, torso pitch: frames 0, 1 and 2) with the joints at their limits held
    (:func:`_bounded_step`), no coordinate moved by more than ``_MAX_STEP`` in a step, the
    joints clamped to their ranges. Where the rows are met (within ``_REACHED``) and
    the knees (coordinates ``knees`` of ``q``) are bent by at least ``_STRAIGHT``, on the
    same rows ``J v = ẋ`` and ``J v̇ = ẍ - J̇ v`` for the targets' rates (the sole
    rotations and the torso's pitch held still). Elsewhere ``v`` and ``v̇`` are central
    differences of the samples: legs stretched towards targets they cannot follow do
    not move at the targets' rates, and at a straight knee, the leg's singularity, the
    rows' answer is unbounded. Then ``L = A_G v`` and ``L̇ = A_G v̇ + Ȧ_G v`` (angular
    rows)."""
    nq, n = len(q_start), len(com)
    nv = nq - 1
    zero = np.zeros(nv)
    q = q_start.copy()
    qs, vs, accs = np.zeros((n, nq)), np.zeros((n, nv)), np.zeros((n, nv))
    L, rate = np.zeros((n, 3)), np.zeros((n, 3))
    reached = np.zeros(n, dtype=np.bool_)
    worst = 0.0
    e = np.empty(16)
    J = np.empty((16, nv))
    for k in range(n):
        if k >= 2:
            q = _integrate(q, _difference(qs[k - 2], qs[k - 1]), q_lower, q_upper)
        w = weights[swinging[k] + 1]
        for _ in range(_ITERATIONS):
            pos, rot, Jf, _, c, J_com, _ = _kinematics(
                tree, q, zero, link, rotation, position, mass, com_local
            )
            for i in range(2):
                e[6 * i : 6 * i + 3] = soles[i, k, 0] - pos[i]
                e[6 * i + 3 : 6 * i + 6] = rotation_log(rotations[i] @ rot[i].T)
            e[12:15] = com[k, 0] - c
            e[15] = rotation_log(rot[2].T)[1]
            _rows(J, Jf, J_com, e, swinging[k])
            dx = _bounded_step(J * np.expand_dims(w, 1), e * w, q, q_lower, q_upper)
            largest = np.abs(dx).max()
            if largest > _MAX_STEP:
                dx *= _MAX_STEP / largest
            q = _integrate(q, dx, q_lower, q_upper)
            if largest < _TOLERANCE:
                break
        error = 0.0
        for i in range(16):
            if w[i] >= _W_COM:
                error = max(error, abs(e[i]))
        worst = max(worst, error)
        qs[k] = q
        reached[k] = error <= _REACHED and np.abs(q[knees]).min() >= _STRAIGHT
        if not reached[k]:
            continue
        # The rates: the targets' velocities, then their accelerations less J̇ v.
        _, _, Jf, _, _, J_com, _ = _kinematics(
            tree, q, zero, link, rotation, position, mass, com_local
        )
        xd = np.zeros(16)
        for i in range(2):
            xd[6 * i : 6 * i + 3] = soles[i, k, 1]
        xd[12:15] = com[k, 1]
        _rows(J, Jf, J_com, xd, swinging[k])
        vs[k] = _bounded_step(J * np.expand_dims(w, 1), xd * w, q, q_lower, q_upper)
        _, _, _, Jdot_v, _, _, Jdot_v_com = _kinematics(
            tree, q, vs[k], link, rotation, position, mass, com_local
        )
        xdd = np.empty(16)
        for i in range(2):
            xdd[6 * i : 6 * i + 3] = soles[i, k, 2] - Jdot_v[i, :3]
            xdd[6 * i + 3 : 6 * i + 6] = -Jdot_v[i, 3:]
        xdd[12:15] = com[k, 2] - Jdot_v_com
        xdd[15] = -Jdot_v[2, 4]
        _rows(J, Jf, J_com, xdd, swinging[k])
        accs[k] = _bounded_step(J * np.expand_dims(w, 1), xdd * w, q, q_lower, q_upper)
    for k in range(1, n - 1):  # where the rows are not met: the samples' differences
        if not reached[k]:
            vs[k] = _difference(qs[k - 1], qs[k + 1]) / (2.0 * dt)
    for k in range(1, n - 1):
        if not reached[k]:
            accs[k] = (vs[k + 1] - vs[k - 1]) / (2.0 * dt)
    for k in range(n):
        A_G, Adot_v = _all_terms(tree, gravity, inertia, armature, qs[k], vs[k], True)[3:]
        L[k] = A_G[3:] @ vs[k]
        rate[k] = A_G[3:] @ accs[k] + Adot_v[3:]
    return qs, vs, accs, L, rate, worst


@njit(cache=True)
def _rows(J: np.ndarray, Jf: np.ndarray, J_com: np.ndarray, rhs: np.ndarray, swinging: int) -> None:
    """Fill ``J`` (16 x nv) with the inverse kinematics' rows (each sole's position and
    rotation, the CoM, the torso's pitch) and, with both soles down, turn the soles' y
    and yaw rows of ``J`` and ``rhs`` (16,) into their mean and half-difference
    (:func:`_weights`), in place."""
    for i in range(2):
        J[6 * i : 6 * i + 6] = Jf[i]
    J[12:15] = J_com
    J[15] = Jf[2, 4]
    if swinging < 0:  # both down: the mean and the difference of y, of yaw
        for a, b in ((1, 7), (5, 11)):
            rhs[a], rhs[b] = 0.5 * (rhs[a] + rhs[b]), 0.5 * (rhs[a] - rhs[b])
            mean, half = 0.5 * (J[a] + J[b]), 0.5 * (J[a] - J[b])
            J[a], J[b] = mean, half


@njit(cache=True)
def _bounded_step(
    A: np.ndarray, b: np.ndarray, q: np.ndarray, q_lower: np.ndarray, q_upper: np.ndarray
) -> np.ndarray:
    """The damped Gauss-Newton step ``A dx = b`` with the joints at a limit that the step
    would push through held (their columns out, a few rounds of the active set): a leg
    stretched to its knee's limit then reaches with its other joints, where the plain
    step, clamped afterwards, threw them to theirs."""
    nv = A.shape[1]
    free = np.ones(nv)
    dx = np.zeros(nv)
    for _ in range(4):
        Af = A * np.expand_dims(free, 0)
        dx = np.linalg.solve(Af.T @ Af + _DAMPING * np.eye(nv), Af.T @ b) * free
        held = False
        for j in range(6, nv):
            qj = q[j + 1]
            if free[j] > 0.0 and (
                (qj <= q_lower[j - 6] and dx[j] < 0.0) or (qj >= q_upper[j - 6] and dx[j] > 0.0)
            ):
                free[j] = 0.0
                held = True
        if not held:
            break
    return dx


@njit(cache=True)
def _integrate(
    q: np.ndarray, dx: np.ndarray, q_lower: np.ndarray, q_upper: np.ndarray
) -> np.ndarray:
    """``q`` moved by ``dx`` (base twist in the base frame, then the joints), the joints
    clamped to their ranges."""
    out = q.copy()
    out[:3] += quat_to_rot(q[3:7]) @ dx[:3]
    angle = np.sqrt(dx[3] ** 2 + dx[4] ** 2 + dx[5] ** 2)
    axis = dx[3:6] / angle if angle > 0.0 else np.zeros(3)
    c, s = np.cos(0.5 * angle), np.sin(0.5 * angle)
    w, u = q[3], q[4:7]
    out[3] = w * c - s * (u @ axis)
    out[4:7] = w * s * axis + c * u + s * np.cross(u, axis)
    out[3:7] /= np.sqrt(np.sum(out[3:7] ** 2))
    out[7:] = np.minimum(np.maximum(q[7:] + dx[6:], q_lower), q_upper)
    return out


@njit(cache=True)
def _difference(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """(nv,) the step from ``q0`` to ``q1`` as :func:`_integrate` takes it (the base's
    translation in ``q1``'s base frame)."""
    R0, R1 = quat_to_rot(q0[3:7]), quat_to_rot(q1[3:7])
    out = np.empty(len(q0) - 1)
    out[:3] = R1.T @ (q1[:3] - q0[:3])
    out[3:6] = rotation_log(R0.T @ R1)
    out[6:] = q1[7:] - q0[7:]
    return out
