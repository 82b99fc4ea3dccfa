"""Floating-base dynamics: the NE of the seed's Table III, the MNE of Table IV, M and A_G.

The recursions run in link coordinates with Featherstone's spatial vectors
(``[angular; linear]``, :mod:`coex_ctrl.spatial`). Everything public uses the controller's
generalized velocity ``v = [base linear velocity (base frame), base angular velocity (base
frame), joint rates]`` (Pinocchio's free-flyer convention) and the matching generalized
forces ``[base force (base frame); base torque (base frame); joint torques]``.

The floating base enters through ``J_0`` (Table IV line 2). The seed takes ``J_0 = 1`` for
a base velocity ordered ``[angular; linear]``; with ``v``'s base block ordered
``[linear; angular]``, ``J_0`` is the block swap ``[[0, 1], [1, 0]]``, and the base rows
of every result are ``J_0ᵀ f_0``, the same rule as ``τ_i = s_iᵀ f_i`` for a joint.

The recursions a control tick runs (the forward pass, the sums towards the base, the
MNE's products, M and A_G) are compiled by numba (``njit``, cached on disk after the first
call) and take the model's arrays; the public functions check their input and call them.
They raise ValueError on a ``q`` or ``v`` of the wrong size, with a non-finite entry or a
zero base quaternion (:meth:`RobotModel.check_q`), and on an external wrench on an
unknown frame.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numba import njit

from coex_ctrl.kinematics import _jcalc, link_placements, tree
from coex_ctrl.model import HINGE, RobotModel
from coex_ctrl.spatial import crf, crm, cross, plucker, quat_to_rot, skew

__all__ = [
    "AllTerms",
    "centroidal_map",
    "compute_all_terms",
    "floating_base_inverse_dynamics",
    "generalized_gravity",
    "inverse_dynamics",
    "mass_and_mne",
    "mass_matrix",
    "mne",
]


@dataclass(frozen=True)
class _ForwardPass:
    """Per-link quantities of the forward recursion (Table IV lines 1-11)."""

    Xup: np.ndarray  # (n, 6, 6) ^iX_λ(i), motion transform parent -> link (row 0 unused)
    S: np.ndarray  # (n, 6) joint motion subspace s_i in link coordinates (row 0 unused)
    J: np.ndarray  # (n, 6, nv) J_i: link spatial velocity v_i = J_i v, link coordinates
    g: np.ndarray  # (n, 6) g_i: the gravity field as a fictitious acceleration (a_0 = -g)
    vel: np.ndarray | None  # (n, 6) v_i, when velocities were given
    Jdot: np.ndarray | None  # (n, 6, nv) J̇_i with a_i = J_i v̇ + J̇_i v


@njit(cache=True)
def _J0(nv: int) -> np.ndarray:
    """``J_0`` (6 x nv): the base's spatial velocity [ω; v] from v's base block [v; ω]."""
    J0 = np.zeros((6, nv))
    J0[0:3, 3:6] = np.eye(3)
    J0[3:6, 0:3] = np.eye(3)
    return J0


@njit(cache=True)
def _motion_subspace(joint_type: int, axis: np.ndarray) -> np.ndarray:
    """``s_i`` of jcalc (Table III/IV line 4): [axis; 0] for a hinge, [0; axis] for a slide."""
    s = np.zeros(6)
    if joint_type == HINGE:
        s[:3] = axis
    else:
        s[3:] = axis
    return s


def _forward(model: RobotModel, q: np.ndarray, v: np.ndarray | None) -> _ForwardPass:
    """Table IV lines 1-11 (without the forces): transforms, J_i, J̇_i, v_i and g_i."""
    with_velocity = v is not None
    Xup, S, J, g, vel, Jdot = _forward_pass(
        tree(model), model.gravity, q, v if with_velocity else np.zeros(model.nv), with_velocity
    )
    if not with_velocity:
        return _ForwardPass(Xup, S, J, g, None, None)
    return _ForwardPass(Xup, S, J, g, vel, Jdot)


@njit(cache=True)
def _forward_pass(
    tree: tuple, gravity: np.ndarray, q: np.ndarray, v: np.ndarray, with_velocity: bool
) -> tuple:
    """:func:`_forward`'s recursion; ``vel`` and ``Jdot`` are zero without velocities."""
    parent, joint_type, axis = tree[0], tree[1], tree[2]
    n, nv = len(parent), len(v)
    Xup = np.zeros((n, 6, 6))
    S = np.zeros((n, 6))
    J = np.zeros((n, 6, nv))
    g = np.zeros((n, 6))
    vel = np.zeros((n, 6))
    Jdot = np.zeros((n, 6, nv))  # line 2: J̇_0 = 0
    R0 = quat_to_rot(q[3:7])
    J[0] = _J0(nv)  # line 2: J_0
    g[0, 3:] = -R0.T @ gravity  # line 2: g_0 = -g, in base coordinates
    if with_velocity:
        vel[0] = J[0] @ v  # line 1: v_0 = v_fb
    for i in range(1, n):
        lam, k = parent[i], 5 + i
        E, r = _jcalc(tree, i, q[6 + i])  # line 4
        X = plucker(E.T.copy(), r)  # line 5: ^iX_λ(i) = X_J X_T(i)
        Xup[i] = X
        S[i] = s = _motion_subspace(joint_type[i], axis[i])
        J[i] = X @ J[lam]  # line 8: J_i = [^iX_λ J_λ  s_i]
        J[i][:, k] = s
        g[i] = X @ g[lam]  # line 9: g_i = ^iX_λ g_λ
        if with_velocity:
            vel[i] = X @ vel[lam] + s * v[k]  # line 7
            Jdot[i] = X @ Jdot[lam]  # line 9: J̇_i = [^iX_λ J̇_λ  v_i × s_i]
            Jdot[i][:, k] = crm(vel[i]) @ s
    return Xup, S, J, g, vel, Jdot


def _backward(model: RobotModel, fw: _ForwardPass, per_link: np.ndarray) -> np.ndarray:
    """Sum per-link forces (or force matrices) towards the base: Table IV lines 13-21.

    ``per_link[λ(i)] += ^λ(i)X_i^* per_link[i]`` from the leaves to the base, with
    ``^λ(i)X_i^* = ^iX_λ(i)ᵀ`` (Table III line 6). Returns the accumulated copy.
    """
    if per_link.ndim == 2:
        return _sum_to_base(model.parent, fw.Xup, per_link[:, :, None])[:, :, 0]
    return _sum_to_base(model.parent, fw.Xup, per_link)


@njit(cache=True)
def _sum_to_base(parent: np.ndarray, Xup: np.ndarray, per_link: np.ndarray) -> np.ndarray:
    """:func:`_backward` on (n, 6, k) force matrices."""
    acc = per_link.copy()
    for i in range(len(parent) - 1, 0, -1):
        acc[parent[i]] += Xup[i].T @ acc[i]
    return acc


@njit(cache=True)
def _composite(parent: np.ndarray, Xup: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """Composite inertias, Table III lines 14 and 17: I_λ += ^λX_i^T I_i ^iX_λ, leaves first."""
    Ic = inertia.copy()
    for i in range(len(parent) - 1, 0, -1):
        Ic[parent[i]] += Xup[i].T @ Ic[i] @ Xup[i]
    return Ic


def _composite_inertias(model: RobotModel, fw: _ForwardPass) -> np.ndarray:
    """(n, 6, 6) composite inertias of every subtree, link coordinates (Table III)."""
    return _composite(model.parent, fw.Xup, model.inertia)


def _generalized(model: RobotModel, fw: _ForwardPass, f: np.ndarray) -> np.ndarray:
    """Project accumulated link forces onto the joints: Table IV lines 23-26.

    Joint rows are ``s_iᵀ f_i`` (line 23) and the base rows ``J_0ᵀ f_0`` (lines 25-26).
    ``f`` is (n, 6) for vectors or (n, 6, nv) for matrices.
    """
    if f.ndim == 2:
        return _project(fw.J[0], fw.S, f[:, :, None])[:, 0]
    return _project(fw.J[0], fw.S, f)


@njit(cache=True)
def _project(J0: np.ndarray, S: np.ndarray, f: np.ndarray) -> np.ndarray:
    """:func:`_generalized` on (n, 6, k) force matrices."""
    n, nv = len(S), J0.shape[1]
    out = np.empty((nv, f.shape[2]))
    out[:6] = np.ascontiguousarray(J0[:, :6].T) @ f[0]
    for i in range(1, n):
        out[5 + i] = S[i] @ f[i]
    return out


def mass_matrix(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Joint-space mass matrix ``M(q)`` (nv x nv, symmetric), joint armature included.

    ``M = Σ_i J_iᵀ I_i J_i + diag(armature)`` with the link Jacobians ``J_i`` of Table IV
    line 8 (the kinetic energy ``½ Σ v_iᵀ I_i v_i`` written in ``v``). The armature is the
    SEA rotors' reflected inertia: the motors really have it, and MuJoCo's ``mj_fullM`` and
    Pinocchio's ``crba`` include it too.
    """
    q = model.check_q(q)
    return _mass_matrix(model, _forward(model, q, None))


def _mass_matrix(model: RobotModel, fw: _ForwardPass) -> np.ndarray:
    """:func:`mass_matrix` on a forward pass."""
    return _kinetic_energy_matrix(model.inertia, fw.J, model.armature)


@njit(cache=True)
def _kinetic_energy_matrix(inertia: np.ndarray, J: np.ndarray, armature: np.ndarray):
    """``Σ_i J_iᵀ I_i J_i + diag(armature)``."""
    M = np.diag(armature)
    for i in range(len(inertia)):
        M += J[i].T @ (inertia[i] @ J[i])
    return M


@dataclass(frozen=True)
class AllTerms:
    """What a control tick needs of the dynamics, from one forward pass.

    Attributes:
        M: (nv, nv) mass matrix, armature included (:func:`mass_matrix`).
        C: (nv, nv) the MNE's velocity-product matrix, G: (nv,) gravity (:func:`mne`).
        centroidal: ``(A_G, Ȧ_G v)`` of :func:`centroidal_map` if asked for, else None.
    """

    M: np.ndarray
    C: np.ndarray
    G: np.ndarray
    centroidal: tuple[np.ndarray, np.ndarray] | None = None


def compute_all_terms(
    model: RobotModel, q: np.ndarray, v: np.ndarray, centroidal: bool = False
) -> AllTerms:
    """M, C, G (and the centroidal map) sharing one forward pass (Pinocchio's
    ``computeAllTerms``)."""
    q = model.check_q(q)
    v = model.check_vector(v, "v", model.nv)
    M, C, G, A_G, Adot_v = _all_terms(
        tree(model), model.gravity, model.inertia, model.armature, q, v, centroidal
    )
    return AllTerms(M, C, G, (A_G, Adot_v) if centroidal else None)


@njit(cache=True)
def _all_terms(
    tree: tuple,
    gravity: np.ndarray,
    inertia: np.ndarray,
    armature: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    centroidal: bool,
) -> tuple:
    """:func:`compute_all_terms` in one compiled call: ``(M, C, G, A_G, Ȧ_G v)``, the last
    two zero unless ``centroidal``."""
    parent = tree[0]
    Xup, S, J, g, vel, Jdot = _forward_pass(tree, gravity, q, v, True)
    C, G = _mne_terms(parent, inertia, Xup, S, J, g, vel, Jdot)
    M = _kinetic_energy_matrix(inertia, J, armature)
    if centroidal:
        A_G, Adot_v = _centroidal_momentum(parent, inertia, Xup, J, Jdot, vel, q, v)
    else:
        A_G, Adot_v = np.zeros((6, len(v))), np.zeros(6)
    return M, C, G, A_G, Adot_v


def mass_and_mne(
    model: RobotModel, q: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(M, C, G)`` of :func:`mass_matrix` and :func:`mne` from one forward pass."""
    terms = compute_all_terms(model, q, v)
    return terms.M, terms.C, terms.G


def mne(model: RobotModel, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The modified Newton-Euler algorithm (Table IV): ``C(q, v)`` and ``G(q)``.

    Returns:
        ``(C, G)``: the nv x nv Coriolis/centrifugal matrix and the nv gravity vector, so
        that ``M v̇ + C v + G`` are the generalized forces of the equations of motion
        (Pinocchio's ``rnea(q, v, v̇)``).

    ``C`` is the factorisation the recursion produces: each link's velocity-product force
    ``v_i ×* I_i v_i + I_i J̇_i v`` is written as ``M_1,i v`` with
    ``M_1,i = (v_i ×*) I_i J_i + I_i J̇_i`` (line 10). It is linear in ``v`` and
    ``C v`` is exact, but it is not the Christoffel-symbol ``C``: ``Ṁ - 2C`` is not
    skew-symmetric (tests/test_dynamics.py checks both facts).

    The composite inertias of lines 15 and 19 serve Table III's base-acceleration solve;
    ``C`` and ``G`` do not need them, so they are not formed here.
    """
    q = model.check_q(q)
    v = model.check_vector(v, "v", model.nv)
    return _mne(model, _forward(model, q, v))


def _mne(model: RobotModel, fw: _ForwardPass) -> tuple[np.ndarray, np.ndarray]:
    """Table IV lines 10-26 on a forward pass with velocities."""
    return _mne_terms(model.parent, model.inertia, fw.Xup, fw.S, fw.J, fw.g, fw.vel, fw.Jdot)


@njit(cache=True)
def _mne_terms(
    parent: np.ndarray,
    inertia: np.ndarray,
    Xup: np.ndarray,
    S: np.ndarray,
    J: np.ndarray,
    g: np.ndarray,
    vel: np.ndarray,
    Jdot: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_mne` on the forward pass's arrays."""
    # Line 10: M_1,i = (v_i ×* I_i J_i) + I_i J̇_i and f_g,i = I_i g_i (line 12 for the base).
    M1 = _velocity_product_matrices(inertia, J, Jdot, vel)
    # Lines 13-21: M_2,λ = M_1,λ + Σ ^λX_i^* M_2,i (f_g in _gravity_terms).
    M2 = _sum_to_base(parent, Xup, M1)
    # Lines 23-26: C = [k_fb; C_r], G = [f_fb,g; G_r].
    return _project(J[0], S, M2), _gravity_terms(parent, inertia, Xup, S, J, g)


@njit(cache=True)
def _velocity_product_matrices(
    inertia: np.ndarray, J: np.ndarray, Jdot: np.ndarray, vel: np.ndarray
) -> np.ndarray:
    """Table IV line 10 for every link: ``M_1,i = (v_i ×*) I_i J_i + I_i J̇_i``."""
    M1 = np.empty_like(J)
    for i in range(len(inertia)):
        M1[i] = crf(vel[i]) @ inertia[i] @ J[i] + inertia[i] @ Jdot[i]
    return M1


def _gravity(model: RobotModel, fw: _ForwardPass) -> np.ndarray:
    """:func:`generalized_gravity` on a forward pass."""
    return _gravity_terms(model.parent, model.inertia, fw.Xup, fw.S, fw.J, fw.g)


@njit(cache=True)
def _gravity_terms(
    parent: np.ndarray,
    inertia: np.ndarray,
    Xup: np.ndarray,
    S: np.ndarray,
    J: np.ndarray,
    g: np.ndarray,
) -> np.ndarray:
    """G of Table IV: f_g,i = I_i g_i (line 10), summed to the base (line 21), projected."""
    f_g = np.empty((len(parent), 6, 1))
    for i in range(len(parent)):
        f_g[i, :, 0] = inertia[i] @ g[i]
    return _project(J[0], S, _sum_to_base(parent, Xup, f_g))[:, 0]


def generalized_gravity(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """``G(q)`` alone (nv), the gravity part of :func:`mne` without its velocity terms."""
    q = model.check_q(q)
    return _gravity(model, _forward(model, q, None))


def _link_wrenches(
    model: RobotModel, q: np.ndarray, f_ext: Mapping[str, np.ndarray] | None
) -> np.ndarray:
    """External wrenches per link, Featherstone force vectors in link coordinates.

    Each ``f_ext[name]`` is ``[force; torque]`` (N, N m) on the frame's link, world axes,
    torque about the frame origin. Several frames on one link add up.
    """
    lam_e = np.zeros((model.n_links, 6))
    if not f_ext:
        return lam_e
    R, p = link_placements(model, q)
    for name, wrench in f_ext.items():
        w = model.check_vector(wrench, f"f_ext[{name!r}]", 6)
        if name not in model.frames:
            raise ValueError(f"f_ext names unknown frame {name!r}; known: {model.frame_names}")
        frame = model.frames[name]
        i = frame.link
        origin = p[i] + R[i] @ frame.position
        torque_at_link = w[3:] + cross(origin - p[i], w[:3])
        lam_e[i, :3] += R[i].T @ torque_at_link
        lam_e[i, 3:] += R[i].T @ w[:3]
    return lam_e


def _velocity_products(
    model: RobotModel, fw: _ForwardPass, v: np.ndarray, qdd: np.ndarray, a0: np.ndarray
) -> np.ndarray:
    """Table III lines 7-9 with a_0 given: a_i and f_i = I_i a_i + v_i ×* I_i v_i."""
    n = model.n_links
    a = np.zeros((n, 6))
    f = np.zeros((n, 6))
    a[0] = a0
    for i in range(n):
        if i > 0:
            k = 5 + i
            s = fw.S[i]
            # Line 8: a_i = ^iX_λ a_λ + s_i q̈_i + v_i × s_i q̇_i.
            a[i] = fw.Xup[i] @ a[model.parent[i]] + s * qdd[k] + crm(fw.vel[i]) @ s * v[k]
        Iv = model.inertia[i] @ fw.vel[i]
        f[i] = model.inertia[i] @ a[i] + crf(fw.vel[i]) @ Iv  # line 9; the caller subtracts λ_e
    return f


def inverse_dynamics(
    model: RobotModel,
    q: np.ndarray,
    v: np.ndarray,
    vdot: np.ndarray,
    f_ext: Mapping[str, np.ndarray] | None = None,
) -> np.ndarray:
    """Recursive Newton-Euler inverse dynamics (Table III) with the base acceleration given.

    Args:
        q: (nq,) configuration. v, vdot: (nv,) velocity and its time derivative.
        f_ext: frame name -> external wrench ``[force; torque]`` (N, N m) on that frame's
            link, world axes, torque about the frame origin.

    Returns:
        (nv,) generalized forces ``M v̇ + C v + G - Σ_k J_kᵀ w_k``: the base wrench that
        would produce ``v̇`` (base frame, [force; torque]) and the joint torques, the
        armature's ``armature * v̇`` included as in :func:`mass_matrix`.

    With ``a_fb`` known, Table III's last loop (lines 20-27) reduces to ``τ_i = s_iᵀ f_i``:
    the composite inertias and the base-acceleration solve are not needed (they are, in
    :func:`floating_base_inverse_dynamics`).
    """
    q = model.check_q(q)
    v = model.check_vector(v, "v", model.nv)
    vdot = model.check_vector(vdot, "vdot", model.nv)
    fw = _forward(model, q, v)
    a0 = fw.J[0] @ vdot + fw.g[0]  # line 2 with the base acceleration: a_0 = a_fb - g
    f = _velocity_products(model, fw, v, vdot, a0) - _link_wrenches(model, q, f_ext)
    tau = _generalized(model, fw, _backward(model, fw, f))  # lines 12-19, then τ = sᵀ f
    return tau + model.armature * vdot  # the rotors' reflected inertia, as in mass_matrix


def floating_base_inverse_dynamics(
    model: RobotModel,
    q: np.ndarray,
    v: np.ndarray,
    qdd: np.ndarray,
    f_ext: Mapping[str, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Table III in full: joint torques of a free-floating robot and its base acceleration.

    Given the joint accelerations, the unactuated base accelerates so that no wrench acts
    on it: ``a_fb = -I_fb^{-1} f_fb`` with the composite base inertia ``I_fb``.

    Args:
        qdd: (nv - 6,) joint accelerations.
        f_ext: as in :func:`inverse_dynamics`.

    Returns:
        ``(base_vdot, tau)``: (6,) base acceleration in ``v``'s convention (base frame,
        [linear; angular]) and (nv - 6,) joint torques; ``inverse_dynamics`` with
        ``vdot = [base_vdot, qdd]`` returns ``[0, tau]``.
    """
    q = model.check_q(q)
    v = model.check_vector(v, "v", model.nv)
    qdd = model.check_vector(qdd, "qdd", model.nv - 6)
    fw = _forward(model, q, v)
    vdot = np.concatenate((np.zeros(6), qdd))
    f = _velocity_products(model, fw, v, vdot, fw.g[0])  # lines 1-10, a_0 = -g
    f -= _link_wrenches(model, q, f_ext)
    # Lines 11-19: composite inertias and forces towards the base.
    Ic = _composite_inertias(model, fw)
    f = _backward(model, fw, f)
    # Line 20: the base acceleration that leaves the base free, a_fb = -I_fb^{-1} f_fb.
    a = np.zeros((model.n_links, 6))
    a[0] = -np.linalg.solve(Ic[0], f[0])
    tau = np.empty(model.nv - 6)
    for i in range(1, model.n_links):
        a[i] = fw.Xup[i] @ a[model.parent[i]]  # lines 21-26
        tau[i - 1] = fw.S[i] @ (Ic[i] @ a[i] + f[i])  # line 27
    return fw.J[0][:, :6].T @ a[0], tau + model.armature[6:] * qdd


def centroidal_map(
    model: RobotModel, q: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Centroidal momentum matrix ``A_G`` (6 x nv) and ``Ȧ_G v`` (6).

    ``h_G = A_G v`` is the centroidal momentum ``[linear; angular]``: linear momentum and
    angular momentum about the CoM, world axes (kg m/s, kg m^2/s), as Pinocchio's
    ``computeCentroidalMap``; ``ḣ_G = A_G v̇ + Ȧ_G v``.

    The link momenta ``I_i J_i`` and the velocity-product forces ``M_1,i v`` of the MNE
    (Table IV line 10) are summed to the base as the MNE sums its forces (lines 13-21);
    ``Ȧ_G v`` is the resulting base force with ``v̇ = 0`` and no gravity, since the rate of
    change of momentum about the moving CoM equals the net wrench about it.
    """
    q = model.check_q(q)
    v = model.check_vector(v, "v", model.nv)
    return _centroidal(model, _forward(model, q, v), q, v)


def _centroidal(
    model: RobotModel, fw: _ForwardPass, q: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`centroidal_map` on a forward pass with velocities."""
    return _centroidal_momentum(model.parent, model.inertia, fw.Xup, fw.J, fw.Jdot, fw.vel, q, v)


@njit(cache=True)
def _centroidal_momentum(
    parent: np.ndarray,
    inertia: np.ndarray,
    Xup: np.ndarray,
    J: np.ndarray,
    Jdot: np.ndarray,
    vel: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`centroidal_map` on the forward pass's arrays: the link momenta ``I_i J_i`` and
    rates ``v_i ×* I_i v_i + I_i J̇_i v`` summed to the base (Featherstone force vectors
    about the base origin, base coordinates), then moved to world axes about the CoM and
    reordered ``[linear; angular]``."""
    n = len(parent)
    link_momenta = np.empty_like(J)
    rate = np.empty((n, 6, 1))
    for i in range(n):
        link_momenta[i] = inertia[i] @ J[i]
        Iv = inertia[i] @ vel[i]
        rate[i, :, 0] = crf(vel[i]) @ Iv + inertia[i] @ (Jdot[i] @ v)
    momentum = _sum_to_base(parent, Xup, link_momenta)[0]
    rate_0 = np.ascontiguousarray(_sum_to_base(parent, Xup, rate)[0, :, 0])
    # Composite inertia of the whole robot about the base origin, for the CoM.
    Ic = _composite(parent, Xup, inertia)
    m = Ic[0][5, 5]
    mc = Ic[0][:3, 3:]  # m s(c), c the CoM in base coordinates
    c = np.array([mc[2, 1], mc[0, 2], mc[1, 0]]) / m
    # Base coordinates [n; f] about the base origin -> world axes [f; n] about the CoM.
    R0 = quat_to_rot(q[3:7])
    X = np.zeros((6, 6))
    X[:3, 3:] = R0
    X[3:, :3] = R0
    X[3:, 3:] = -R0 @ skew(c)
    return X @ momentum, X @ rate_0
