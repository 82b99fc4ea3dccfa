"""Spatial (6D) vector algebra in Featherstone's notation, as the seed's Tables III and IV use it.

Inside the recursive algorithms a spatial motion vector is ``[angular; linear]`` and a
spatial force vector is ``[torque; force]`` (Featherstone, *Rigid Body Dynamics
Algorithms*, 2008, chapter 2). The public API of :mod:`coex_ctrl.kinematics` and
:mod:`coex_ctrl.dynamics` converts to Pinocchio's ``[linear; angular]`` at its boundary.

A Plücker transform ``X = plucker(E, r)`` maps motion vectors from frame A to frame B,
where ``E`` is the 3 x 3 coordinate rotation from A to B (B's axes expressed in A,
transposed) and ``r`` is the position of B's origin in A coordinates. Force vectors
transform with ``X^* = X^{-T}``; a force in B coordinates maps back to A with ``X^T``
(Featherstone's ``^{λ(i)}X_i^* = ^iX_{λ(i)}^T``, seed Table III line 6).

The operators the recursions call (``skew`` to ``crf``) are compiled by numba
(``njit``), so that the compiled recursions of :mod:`coex_ctrl.kinematics` and
:mod:`coex_ctrl.dynamics` can call them; from Python they are called as they read.
``rotation_log``, which the pose tasks call every tick, is compiled too.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "cross",
    "crf",
    "crm",
    "plucker",
    "plucker_inverse",
    "quat_to_rot",
    "rotation_about",
    "rotation_log",
    "skew",
    "spatial_inertia",
]


@njit(cache=True)
def skew(r: np.ndarray) -> np.ndarray:
    """The 3 x 3 matrix ``s(r)`` with ``s(r) @ x == np.cross(r, x)`` (the seed's ``s(·)``)."""
    S = np.empty((3, 3))
    S[0, 0], S[0, 1], S[0, 2] = 0.0, -r[2], r[1]
    S[1, 0], S[1, 1], S[1, 2] = r[2], 0.0, -r[0]
    S[2, 0], S[2, 1], S[2, 2] = -r[1], r[0], 0.0
    return S


@njit(cache=True)
def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a × b`` of two 3-vectors (``np.cross`` costs several times more on 3-vectors)."""
    c = np.empty(3)
    c[0] = a[1] * b[2] - a[2] * b[1]
    c[1] = a[2] * b[0] - a[0] * b[2]
    c[2] = a[0] * b[1] - a[1] * b[0]
    return c


@njit(cache=True)
def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of a right-hand rotation by ``angle`` (rad) about the unit ``axis``.

    Rodrigues' formula ``c 1 + s [u]× + (1 - c) u uᵀ``, written out; the result maps
    vectors of the rotated frame into the fixed one.
    """
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    t = 1.0 - c
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = c + t * x * x, t * x * y - s * z, t * x * z + s * y
    R[1, 0], R[1, 1], R[1, 2] = t * x * y + s * z, c + t * y * y, t * y * z - s * x
    R[2, 0], R[2, 1], R[2, 2] = t * x * z - s * y, t * y * z + s * x, c + t * z * z
    return R


@njit(cache=True)
def rotation_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector ``θ u`` (rad) of a rotation matrix: ``rotation_about(u, θ) == R``.

    Accurate near 0 and near π (where the axis is taken from the symmetric part).
    """
    cos = min(max((np.trace(R) - 1.0) / 2.0, -1.0), 1.0)
    angle = np.arccos(cos)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-6:
        return 0.5 * w  # sin θ ≈ θ
    if np.pi - angle < 1e-4:
        B = (R + np.eye(3)) / 2.0  # u uᵀ near θ = π
        u = B[np.argmax(np.diag(B))]
        u = u / np.linalg.norm(u)
        return angle * (u if u @ w >= 0 else -u)
    return angle / (2.0 * np.sin(angle)) * w


@njit(cache=True)
def quat_to_rot(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix (world <- body) of a unit quaternion in MuJoCo's order ``w x y z``."""
    w, x, y, z = quat
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    R[1, 0], R[1, 1], R[1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    R[2, 0], R[2, 1], R[2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return R


@njit(cache=True)
def plucker(E: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Motion transform ``X = rot(E) xlt(r)`` from frame A to frame B (6 x 6).

    Args:
        E: 3 x 3 coordinate rotation from A to B.
        r: position of B's origin in A coordinates, m.
    """
    X = np.zeros((6, 6))
    X[:3, :3] = E
    X[3:, 3:] = E
    X[3:, :3] = -E @ skew(r)
    return X


def plucker_inverse(X: np.ndarray) -> np.ndarray:
    """Inverse of a motion transform (from B back to A), without a general 6 x 6 inverse."""
    E = X[:3, :3]
    Xi = np.zeros((6, 6))
    Xi[:3, :3] = E.T
    Xi[3:, 3:] = E.T
    Xi[3:, :3] = X[3:, :3].T
    return Xi


@njit(cache=True)
def crm(v: np.ndarray) -> np.ndarray:
    """Motion cross product matrix: ``crm(v) @ m == v × m`` for spatial motion vectors."""
    w, u = v[:3], v[3:]
    X = np.zeros((6, 6))
    X[:3, :3] = skew(w)
    X[3:, 3:] = X[:3, :3]
    X[3:, :3] = skew(u)
    return X


@njit(cache=True)
def crf(v: np.ndarray) -> np.ndarray:
    """Force cross product matrix: ``crf(v) @ f == v ×* f`` (equals ``-crm(v).T``)."""
    return -crm(v).T


def spatial_inertia(mass: float, com: np.ndarray, inertia_com: np.ndarray) -> np.ndarray:
    """6 x 6 spatial inertia about a frame's origin, in that frame's coordinates.

    Args:
        mass: kg.
        com: centre of mass in the frame, m.
        inertia_com: 3 x 3 rotational inertia about the CoM, frame axes, kg m^2.
    """
    C = skew(com)
    I = np.zeros((6, 6))
    I[:3, :3] = inertia_com + mass * C @ C.T
    I[:3, 3:] = mass * C
    I[3:, :3] = mass * C.T
    I[3:, 3:] = mass * np.eye(3)
    return I
