"""Forward kinematics and the recursive Jacobian algorithm of the seed's Table I.

One forward pass over the tree gives, for every requested frame, its world pose, its
6 x nv Jacobian and its acceleration bias ``J̇ v``, and the CoM with its Jacobian and
bias (seed eqs. 1-9, Table I). The recursion runs in world-aligned coordinates, as the
seed's does: ``ω_i = ω_λ(i) + ⁰R_i z_g q̇_i`` (eq. 1).

Conventions of the results (Pinocchio's ``LOCAL_WORLD_ALIGNED``):

* a frame Jacobian is 6 x nv, rows ``[linear; angular]``: the velocity of the frame
  origin and the angular velocity of the frame, both in world axes;
* ``J̇ v`` is the frame's classical acceleration when ``v̇ = 0`` (world axes,
  ``[linear; angular]``), so that ``[p̈; ω̇] = J v̇ + J̇ v``;
* columns follow the generalized velocity ``v = [base linear velocity (base frame), base
  angular velocity (base frame), joint rates]`` (Pinocchio's free-flyer convention);
* the CoM, its Jacobian (3 x nv) and ``J̇_com v`` are in world axes.

Table I's ``J̇`` matrices are exact only when multiplied by ``v`` (its line 24 drops the
term ``s(r_i) s(ω_i) J_ω``, which vanishes on ``v`` because ``J_ω v = ω``), so this module
carries the products ``J̇_ω v`` and ``J̇_v v`` as vectors: the same recursion, O(n)
vectors instead of matrices.

The recursion runs compiled (numba ``njit``, cached on disk after the first call): the
kernels take the model's tree as arrays (:func:`tree`) and read like the table.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np
from numba import njit

from coex_ctrl.model import HINGE, RobotModel
from coex_ctrl.spatial import cross, quat_to_rot, rotation_about, skew

__all__ = ["FrameMap", "Kinematics", "compute", "jcalc", "link_placements", "tree"]


class FrameMap(Mapping):
    """Frame name -> its row of an array stacked in the order of ``names`` (a view): what
    :class:`Kinematics` gives per frame, without a dict built every tick."""

    __slots__ = ("_array", "_index")

    def __init__(self, index: dict[str, int], array: np.ndarray) -> None:
        self._index, self._array = index, array

    def __getitem__(self, name: str) -> np.ndarray:
        return self._array[self._index[name]]

    def __iter__(self) -> Iterator[str]:
        return iter(self._index)

    def __len__(self) -> int:
        return len(self._index)


@functools.cache
def _frame_index(names: tuple[str, ...]) -> dict[str, int]:
    return {name: k for k, name in enumerate(names)}


@dataclass(frozen=True)
class Kinematics:
    """Kinematic quantities at one state; see the module docstring for conventions.

    Attributes:
        pos: frame name -> (3,) world position of the origin, m.
        rot: frame name -> (3, 3) rotation world <- frame.
        J: frame name -> (6, nv) world-aligned Jacobian at the origin, [linear; angular].
        Jdot_v: frame name -> (6,) ``J̇ v``, m/s^2 and rad/s^2, [linear; angular].
        com: (3,) centre of mass in world, m.
        J_com: (3, nv) CoM Jacobian, world axes.
        Jdot_v_com: (3,) ``J̇_com v``, world axes, m/s^2.
        names: the frames, in the order of ``J_frames`` and ``rot_frames``.
        J_frames: (k, 6, nv) the frames' Jacobians stacked (``J``'s entries are views of it).
        Jdot_v_frames: (k, 6) their ``J̇ v`` stacked (``Jdot_v``'s views).
        rot_frames: (k, 3, 3) their rotations stacked (``rot``'s views).
    """

    pos: Mapping[str, np.ndarray]
    rot: Mapping[str, np.ndarray]
    J: Mapping[str, np.ndarray]
    Jdot_v: Mapping[str, np.ndarray]
    com: np.ndarray
    J_com: np.ndarray
    Jdot_v_com: np.ndarray
    names: tuple[str, ...]
    J_frames: np.ndarray
    Jdot_v_frames: np.ndarray
    rot_frames: np.ndarray


def tree(model: RobotModel) -> tuple:
    """The model's tree as the compiled kernels take it: ``(parent, joint_type, axis,
    tree_rotation, tree_position, q_ref)``, one entry per link (see :class:`RobotModel`)."""
    return (
        model.parent,
        model.joint_type,
        model.axis,
        model.tree_rotation,
        model.tree_position,
        model.q_ref,
    )


def jcalc(model: RobotModel, i: int, qi: float) -> tuple[np.ndarray, np.ndarray]:
    """Placement of link ``i`` in its parent link at joint position ``qi``.

    The seed's ``X_J(i) X_T(i)`` (Table III/IV lines 4-5) as a rotation and a translation.

    Returns:
        ``(E, r)``: rotation parent link <- link ``i`` and the link origin in parent link
        coordinates (m).
    """
    return _jcalc(tree(model), i, float(qi))


@njit(cache=True)
def _jcalc(tree: tuple, i: int, qi: float) -> tuple[np.ndarray, np.ndarray]:
    _, joint_type, axis, tree_rotation, tree_position, q_ref = tree
    dq = qi - q_ref[i]
    if joint_type[i] == HINGE:
        return tree_rotation[i] @ rotation_about(axis[i], dq), tree_position[i].copy()
    return tree_rotation[i].copy(), tree_position[i] + tree_rotation[i] @ axis[i] * dq


def link_placements(model: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World placements of all link frames (forward kinematics).

    Args:
        q: (nq,) configuration, already validated (see ``RobotModel.check_q``).

    Returns:
        ``(R, p)``: (n_links, 3, 3) rotations world <- link and (n_links, 3) origins, m.
    """
    return _link_placements(tree(model), q)


@njit(cache=True)
def _link_placements(tree: tuple, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    parent = tree[0]
    n = len(parent)
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    R[0], p[0] = quat_to_rot(q[3:7]), q[:3]
    for i in range(1, n):
        lam = parent[i]
        E, r = _jcalc(tree, i, q[6 + i])
        R[i] = R[lam] @ E
        p[i] = p[lam] + R[lam] @ r
    return R, p


@njit(cache=True)
def _table_one(tree: tuple, q: np.ndarray, v: np.ndarray) -> tuple:
    """Table I lines 1-30 for every link: ``(R, p, J_ω, J_v, ω, J̇_ω v, J̇_v v)``."""
    parent, joint_type, axis = tree[0], tree[1], tree[2]
    n, nv = len(parent), len(v)
    R, p = _link_placements(tree, q)
    Jw = np.zeros((n, 3, nv))  # J_ω^i: angular Jacobian of link i
    Jv = np.zeros((n, 3, nv))  # J_v^i: Jacobian of the link origin's velocity
    w = np.empty((n, 3))  # ω_i
    Jdot_w_v = np.empty((n, 3))  # J̇_ω^i v
    Jdot_v_v = np.empty((n, 3))  # J̇_v^i v

    # Table I lines 1-16, the floating base. With the base twist in the base frame, the six
    # virtual joints act along and about the base axes ⁰R_i z_g = columns of R_0: three
    # prismatic ones (lines 3-7, J_ω column 0) and three revolute ones at the base origin
    # (lines 8-13, r = 0 so their J_v columns vanish).
    Jv[0][:, 0:3] = R[0]
    Jw[0][:, 3:6] = R[0]
    w[0] = R[0] @ v[3:6]
    Jdot_w_v[0] = 0.0  # line 11: s(ω) ⁰R z_g times the base angular rate gives ω × ω = 0
    Jdot_v_v[0] = cross(w[0], R[0] @ v[0:3])  # line 7: s(ω) ⁰R z_g times the linear rate

    # Table I lines 17-30: the joints, parents before children (any tree, not only legs).
    for i in range(1, n):
        lam, k = parent[i], 5 + i
        a = R[i] @ axis[i]  # ⁰R_i z_g, the joint axis in world
        r = p[i] - p[lam]  # from the parent's link origin to this joint's anchor
        # Lines 21-22 (eqs. 3-4). r_i runs from the parent's anchor, so the parent's
        # angular Jacobian carries the point; the seed writes the same with r_i measured
        # from joint i and J_ω^i, which differs only by the new column's a × 0 = 0.
        Jw[i] = Jw[lam]
        Jv[i] = Jv[lam] - skew(r) @ Jw[lam]
        # Lines 23-24 (eqs. 5-6) times v: d/dt(s(r) J_ω) v with ṙ = ω_λ × r.
        Jdot_w_v[i] = Jdot_w_v[lam]
        Jdot_v_v[i] = Jdot_v_v[lam] + cross(Jdot_w_v[lam], r) + cross(w[lam], cross(w[lam], r))
        qd = v[k]
        if joint_type[i] == HINGE:
            Jw[i][:, k] = a
            w[i] = w[lam] + a * qd  # eq. 1
            Jdot_w_v[i] += cross(w[lam], a) * qd  # the new column's s(ω_i) ⁰R_i z_g
        else:  # a slide joint adds a J_v column along its axis (derived, not in the seed)
            Jv[i][:, k] = a
            w[i] = w[lam]
            Jdot_v_v[i] += 2.0 * cross(w[lam], a) * qd
    return R, p, Jw, Jv, w, Jdot_w_v, Jdot_v_v


@njit(cache=True)
def _point(links: tuple, i: int, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jacobian (3 x nv) and J̇ v of the point at world offset r from link i's origin
    (eqs. 8-9), from :func:`_table_one`'s per-link results ``links``."""
    _, _, Jw, Jv, w, Jdot_w_v, Jdot_v_v = links
    J_point = Jv[i] - skew(r) @ Jw[i]
    bias = Jdot_v_v[i] + cross(Jdot_w_v[i], r) + cross(w[i], cross(w[i], r))
    return J_point, bias


@njit(cache=True)
def _com(links: tuple, mass: np.ndarray, com: np.ndarray) -> tuple:
    """Table I lines 25-32 (eqs. 7-9): the CoM, its Jacobian and J̇ v as mass-weighted
    sums over links."""
    R, p = links[0], links[1]
    nv = links[2].shape[2]
    c = np.zeros(3)
    J_com = np.zeros((3, nv))
    Jdot_v_com = np.zeros(3)
    for i in range(len(mass)):
        r = R[i] @ com[i]
        J_point, bias = _point(links, i, r)
        c += mass[i] * (p[i] + r)
        J_com += mass[i] * J_point
        Jdot_v_com += mass[i] * bias
    total = mass.sum()
    return c / total, J_com / total, Jdot_v_com / total


def compute(
    model: RobotModel, q: np.ndarray, v: np.ndarray, frames: list[str] | None = None
) -> Kinematics:
    """Frame poses, Jacobians and ``J̇ v``, CoM and its Jacobian: Table I in one pass.

    Args:
        model: the robot.
        q: (nq,) configuration, MuJoCo's qpos layout (quaternion w x y z); the
            quaternion need not be unit (it is normalised).
        v: (nv,) generalized velocity, base twist in the base frame, [linear; angular].
        frames: names of the frames to evaluate; ``None`` for all of ``model.frames``.

    Returns:
        The :class:`Kinematics` of ``frames`` and the CoM (conventions: module docstring).

    Raises:
        ValueError: bad shapes, non-finite values, a zero quaternion, an unknown frame.
    """
    q = model.check_q(q)
    v = model.check_vector(v, "v", model.nv)
    names = tuple(model.frames if frames is None else frames)
    pos, rot, J, Jdot_v, *com = _kinematics(
        tree(model), q, v, *model.frame_arrays(names), model.mass, model.com
    )
    index = _frame_index(names)
    return Kinematics(
        FrameMap(index, pos),
        FrameMap(index, rot),
        FrameMap(index, J),
        FrameMap(index, Jdot_v),
        *com,
        names,
        J,
        Jdot_v,
        rot,
    )


@njit(cache=True)
def _kinematics(
    tree: tuple,
    q: np.ndarray,
    v: np.ndarray,
    link: np.ndarray,
    rotation: np.ndarray,
    position: np.ndarray,
    mass: np.ndarray,
    com: np.ndarray,
) -> tuple:
    """:func:`compute` in one compiled call: Table I's pass (:func:`_table_one`), the
    frames (:func:`_frames`) and the CoM (:func:`_com`): ``(pos, rot, J, Jdot_v, com,
    J_com, Jdot_v_com)``."""
    links = _table_one(tree, q, v)
    pos, rot, J, Jdot_v = _frames(links, link, rotation, position)
    c, J_com, Jdot_v_com = _com(links, mass, com)
    return pos, rot, J, Jdot_v, c, J_com, Jdot_v_com


@njit(cache=True)
def _frames(links: tuple, link: np.ndarray, rotation: np.ndarray, position: np.ndarray):
    """Pose, Jacobian (6 x nv, [linear; angular]) and J̇ v of frames fixed on links
    (eqs. 8-9): frame k sits on link ``link[k]`` at ``position[k]``, axes ``rotation[k]``."""
    R, p, Jw, Jdot_w_v = links[0], links[1], links[2], links[5]
    nf, nv = len(link), Jw.shape[2]
    pos, rot = np.empty((nf, 3)), np.empty((nf, 3, 3))
    J, Jdot_v = np.empty((nf, 6, nv)), np.empty((nf, 6))
    for k in range(nf):
        i = link[k]
        rot[k] = R[i] @ rotation[k]
        r = R[i] @ position[k]
        pos[k] = p[i] + r
        J[k, :3], Jdot_v[k, :3] = _point(links, i, r)
        J[k, 3:], Jdot_v[k, 3:] = Jw[i], Jdot_w_v[i]
    return pos, rot, J, Jdot_v
