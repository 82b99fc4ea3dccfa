"""MuJoCo's velocity layout and the controller's, converted in one place.

MuJoCo's free-joint ``qvel`` holds the base linear velocity in world axes and the angular
velocity in the base frame; the controller's ``v`` (Pinocchio's free-flyer convention)
holds both in the base frame. So ``qvel = T v`` with ``T = blockdiag(R_base, I, I)``, and
generalized forces map as ``f_ours = Tᵀ f_mujoco``. ``q`` is the same in both (qpos).
"""

from __future__ import annotations

import numpy as np

from coex_ctrl.spatial import quat_to_rot

__all__ = ["base_rotation", "force_to_ours", "qvel_from_v", "v_from_qvel"]


def base_rotation(qpos: np.ndarray) -> np.ndarray:
    """Rotation world <- base of the free joint's quaternion (w x y z) in ``qpos[3:7]``."""
    return quat_to_rot(qpos[3:7] / np.linalg.norm(qpos[3:7]))


def v_from_qvel(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """The controller's ``v`` from MuJoCo's ``qvel`` (base linear velocity to the base frame)."""
    v = np.array(qvel, dtype=float)
    v[0:3] = base_rotation(qpos).T @ qvel[0:3]
    return v


def qvel_from_v(qpos: np.ndarray, v: np.ndarray) -> np.ndarray:
    """MuJoCo's ``qvel`` from the controller's ``v``."""
    qvel = np.array(v, dtype=float)
    qvel[0:3] = base_rotation(qpos) @ v[0:3]
    return qvel


def force_to_ours(qpos: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Generalized force (or the rows of a matrix) from MuJoCo's layout to ``v``'s: ``Tᵀ f``."""
    out = np.array(f, dtype=float)
    out[0:3] = base_rotation(qpos).T @ f[0:3]
    return out
