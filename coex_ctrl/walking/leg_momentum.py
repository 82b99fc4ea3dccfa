"""The swing leg in the ZMP reference: the momentum the cart-table model leaves out.

About the ZMP ``p`` on the ground, the moment balance of the whole body is (world axes,
CoM ``c`` at height ``h`` above the ground, mass ``M``, centroidal angular momentum
``L``, gravity ``g``)::

    p_x = c_x - (h c̈_x + L̇_y / M) / (g + c̈_z),    p_y = c_y - (h c̈_y - L̇_x / M) / (g + c̈_z)

The preview servo plans the cart-table part, ``c - h c̈ / g``; with ``L̇ = 0`` the CoM it
plans puts the ZMP on the reference. A swing leg brought forward in a third of a second
is not ``L̇ = 0``: its angular momentum about the CoM moves the ZMP by ``L̇_y / (M g)``,
about as far as the sole is long, and with the swing above the CoM in the priorities the
CoM gives way and the centre of pressure ends at the toe and the heel
(docs/experiments/032-liftoff-and-leg-momentum.md). The servo is given the cart-table ZMP that puts
the real one on the reference, ``p_ref + (L̇_y, -L̇_x) / (M g)``, with ``L̇`` the planned
swing's: the model's swing leg walked along its planned path relative to a pelvis that
translates, from the midpoint of the soles at liftoff to their midpoint at touchdown, at
the standing height and attitude (the stance leg held: the pelvis's own motion is the
cart-table's), its joints from the sole's position and pitch by Newton steps on the
leg's Jacobian (Table I), ``L = A_G v`` from the centroidal map and ``L̇`` by central
differences. Done once per model, for the plan's steps as the standing model would take
them (same gait, so the same steps and timing as the walk's plan, wherever it starts).

Frames: world (z up, x forward); positions m, times s (plan time).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from coex_ctrl import dynamics, kinematics
from coex_ctrl.gait import FootstepPlan
from coex_ctrl.gait.swing import SwingSample
from coex_ctrl.model import RobotModel
from coex_ctrl.spatial import rotation_log

__all__ = ["LegMomentum", "SwingMomentum"]

SAMPLE_TIME = 0.005  # s, the swing's samples for L and its rate
_SOLE = {"left": "l_sole", "right": "r_sole"}
_ROWS = [0, 1, 2, 4]  # the sole's x, y, z and pitch: four joints per leg
_DAMPING = 1e-4  # of the Newton steps, m
SwingPath = Callable[[np.ndarray, np.ndarray, float, float], Callable[[float], SwingSample]]


@dataclass(frozen=True)
class SwingMomentum:
    """One swing of the model's leg, sampled every ``SAMPLE_TIME`` from just before its
    liftoff to just after its touchdown (the model's pelvis fixed, the swing leg moving).

    Attributes:
        times: (n,) sample times from the liftoff, s.
        q: (n, nq) the model's configurations.
        v: (n, nv) its generalized velocities (the swing leg's joints' only), central
            differences of ``q``; zero at the first and last sample.
        L: (n, 2) the angular momentum about the CoM, x and y (world), N m s.
        rate: (n, 2) its rate, N m (zero on the two samples at either end).
        reach_error: the largest distance of the sole from its path (m, and rad in
            pitch) over the samples: non-zero where the model's leg cannot reach it
            (knees nearly straight), its momentum then that of the leg stretched
            towards it.
    """

    times: np.ndarray
    q: np.ndarray
    v: np.ndarray
    L: np.ndarray
    rate: np.ndarray
    reach_error: float


class LegMomentum:
    """The ZMP shift ``(L̇_y, -L̇_x) / (M g)`` of each planned swing (module docstring).

    Args:
        model: the controller's model.
        q: (nq,) a standing configuration of it, both soles flat on the ground.
        plan: the footstep plan from the soles of ``q``.
        swing_path: ``(p0, p1, t0, t1) -> path``, the swing path the phase machine makes
            for a sole from ``p0`` to ``p1`` (world, m; plan times, s;
            :func:`coex_ctrl.walking.phases.swing_path`).

    Attributes:
        swings: per step of ``plan``, its :class:`SwingMomentum` (steps alike share one).

    """

    def __init__(
        self, model: RobotModel, q: np.ndarray, plan: FootstepPlan, swing_path: SwingPath
    ) -> None:
        q = model.check_q(q)
        start = kinematics.compute(model, q, np.zeros(model.nv), list(_SOLE.values()))
        mid = 0.5 * (start.pos["l_sole"][:2] + start.pos["r_sole"][:2])
        ground = 0.5 * (start.pos["l_sole"][2] + start.pos["r_sole"][2])
        self.weight = model.total_mass * -model.gravity[2]
        soles = {side: start.pos[f][:2].copy() for side, f in _SOLE.items()}
        shapes: dict[tuple, SwingMomentum] = {}
        self.swings: list[SwingMomentum] = []
        for step in plan.steps:
            stance = soles["left" if step.side == "right" else "right"]
            p0, p1 = soles[step.side] - stance, np.asarray(step.position, float) - stance
            soles[step.side] = np.asarray(step.position, float)
            T = step.t_touchdown - step.t_liftoff
            key = (step.side, *np.round(np.r_[p0, p1, T], 6))
            if key not in shapes:
                path = swing_path(np.array([*p0, ground]), np.array([*p1, ground]), 0.0, T)
                shapes[key] = _swing(model, q, start, mid, step.side, path, T)
            self.swings.append(shapes[key])

    def zmp_offset(self, plan: FootstepPlan, times: np.ndarray) -> np.ndarray:
        """(len(times), 2) the shift at the plan times ``times`` (s), m; zero outside the
        swings. ``plan`` is the walk's plan (the steps of the one given at construction,
        placed and timed as it places and times them).

        Raises:
            ValueError: a plan with another number of steps.
        """
        if len(plan.steps) != len(self.swings):
            raise ValueError(
                f"plan has {len(plan.steps)} steps, the leg momentum was made for "
                f"{len(self.swings)}"
            )
        out = np.zeros((len(times), 2))
        for step, swing in zip(plan.steps, self.swings, strict=True):
            inside = (times >= step.t_liftoff) & (times <= step.t_touchdown)
            local = times[inside] - step.t_liftoff
            out[inside, 0] = np.interp(local, swing.times, swing.rate[:, 1]) / self.weight
            out[inside, 1] = -np.interp(local, swing.times, swing.rate[:, 0]) / self.weight
        return out


def _swing(
    model: RobotModel,
    q_start: np.ndarray,
    start: kinematics.Kinematics,
    mid: np.ndarray,
    side: str,
    path: Callable[[float], SwingSample],
    T: float,
) -> SwingMomentum:
    """One swing: the model's pelvis fixed over ``mid``, the swing sole on ``path``
    (relative to the stance sole) minus the pelvis's travel, its joints by Newton steps
    from ``q_start``'s."""
    sole = _SOLE[side]
    joints = [i for i, n in enumerate(model.joint_names) if n.startswith(side[0] + "_")]
    iq, iv = [7 + i for i in joints], [6 + i for i in joints]
    R0 = start.rot[sole]
    s = np.arange(-2, round(T / SAMPLE_TIME) + 3) * SAMPLE_TIME
    # The pelvis over the soles' midpoint at liftoff, then at touchdown, moving on
    # through the ends so that L is continuous there.
    hip0, hip1 = 0.5 * path(0.0)[0][:2], 0.5 * path(T)[0][:2]
    q = q_start.copy()
    qs = np.empty((len(s), model.nq))
    zero = np.zeros(model.nv)
    reach = 0.0
    for k, t in enumerate(s):
        target = path(min(max(t, 0.0), T))[0].copy()
        target[:2] += mid - (hip0 + (t / T) * (hip1 - hip0))
        for _ in range(30):  # damped Newton steps: out of reach, the leg stretches towards it
            kin = kinematics.compute(model, q, zero, [sole])
            e = np.r_[target - kin.pos[sole], rotation_log(R0 @ kin.rot[sole].T)][_ROWS]
            if np.abs(e).max() < 1e-10:
                break
            J = kin.J[sole][_ROWS][:, iv]
            q[iq] += J.T @ np.linalg.solve(J @ J.T + _DAMPING**2 * np.eye(len(e)), e)
        reach = max(reach, float(np.abs(e).max()))
        qs[k] = q
    v = np.zeros((len(s), model.nv))
    v[1:-1, iv] = (qs[2:, iq] - qs[:-2, iq]) / (2.0 * SAMPLE_TIME)
    L = np.zeros((len(s), 2))
    for k in range(1, len(s) - 1):
        A_G, _ = dynamics.compute_all_terms(model, qs[k], v[k], centroidal=True).centroidal
        L[k] = A_G[3:5] @ v[k]
    rate = np.gradient(L, SAMPLE_TIME, axis=0)
    rate[:2] = rate[-2:] = 0.0
    return SwingMomentum(s, qs, v, L, rate, reach)
