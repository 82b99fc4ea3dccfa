"""Unit tests of the spatial-algebra helpers (Featherstone's identities, MuJoCo's quaternions)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from coex_ctrl import spatial

RNG = np.random.default_rng(11)
CASES = 50


def _rotation() -> np.ndarray:
    quat = RNG.normal(size=4)
    return spatial.quat_to_rot(quat / np.linalg.norm(quat))


def test_skew_and_cross_match_numpy_cross() -> None:
    """skew(a) @ b == cross(a, b) == np.cross(a, b)."""
    for _ in range(CASES):
        a, b = RNG.normal(size=3), RNG.normal(size=3)
        np.testing.assert_allclose(spatial.skew(a) @ b, np.cross(a, b), atol=1e-15)
        np.testing.assert_allclose(spatial.cross(a, b), np.cross(a, b), atol=1e-15)


def test_quat_to_rot_matches_mujoco() -> None:
    """quat_to_rot (w x y z) equals mju_quat2Mat."""
    for _ in range(CASES):
        quat = RNG.normal(size=4)
        quat /= np.linalg.norm(quat)
        ref = np.empty(9)
        mujoco.mju_quat2Mat(ref, quat)
        np.testing.assert_allclose(spatial.quat_to_rot(quat), ref.reshape(3, 3), atol=1e-15)


def test_rotation_about_matches_mujoco_axis_angle() -> None:
    """rotation_about(axis, angle) equals MuJoCo's axis-angle quaternion as a matrix."""
    for _ in range(CASES):
        axis = RNG.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = RNG.uniform(-np.pi, np.pi)
        quat = np.empty(4)
        mujoco.mju_axisAngle2Quat(quat, axis, angle)
        np.testing.assert_allclose(
            spatial.rotation_about(axis, angle), spatial.quat_to_rot(quat), atol=1e-14
        )


def test_plucker_maps_a_rigid_velocity_between_frames() -> None:
    """X = plucker(E, r) maps [ω; v_A] (v at A's origin, A axes) to [E ω; E (v_A + ω × r)]."""
    for _ in range(CASES):
        E, r = _rotation(), RNG.normal(size=3)
        w, v = RNG.normal(size=3), RNG.normal(size=3)
        mB = spatial.plucker(E, r) @ np.concatenate((w, v))
        np.testing.assert_allclose(mB[:3], E @ w, atol=1e-14)
        np.testing.assert_allclose(mB[3:], E @ (v + np.cross(w, r)), atol=1e-14)


def test_plucker_inverse_and_force_transform_conserve_power() -> None:
    """plucker_inverse(X) @ X == 1; with X^* = X^{-T}, power is frame-free: (X m)·(X^* f) = m·f."""
    for _ in range(CASES):
        X = spatial.plucker(_rotation(), RNG.normal(size=3))
        X_inv = spatial.plucker_inverse(X)
        np.testing.assert_allclose(X_inv @ X, np.eye(6), atol=1e-13)
        m, f = RNG.normal(size=6), RNG.normal(size=6)
        assert (X @ m) @ (X_inv.T @ f) == pytest.approx(m @ f, rel=1e-12, abs=1e-12)


def test_cross_products_are_dual_and_annihilate_their_argument() -> None:
    """crf(v) == -crm(v)^T, crm(v) v == 0, and power is conserved: (v × m)·f = -m·(v ×* f)."""
    for _ in range(CASES):
        v, m, f = RNG.normal(size=6), RNG.normal(size=6), RNG.normal(size=6)
        np.testing.assert_allclose(spatial.crf(v), -spatial.crm(v).T, atol=0)
        np.testing.assert_allclose(spatial.crm(v) @ v, np.zeros(6), atol=1e-14)
        assert (spatial.crm(v) @ m) @ f == pytest.approx(-m @ (spatial.crf(v) @ f), abs=1e-12)


def test_spatial_inertia_gives_the_kinetic_energy_of_a_rigid_body() -> None:
    """½ [ω; v]ᵀ I [ω; v] == ½ m |v + ω × c|² + ½ ωᵀ I_c ω (v at the frame origin)."""
    for _ in range(CASES):
        m, c = RNG.uniform(0.1, 5.0), RNG.normal(size=3)
        L = RNG.normal(size=(3, 3))
        I_c = L @ L.T
        w, v = RNG.normal(size=3), RNG.normal(size=3)
        I = spatial.spatial_inertia(m, c, I_c)
        twist = np.concatenate((w, v))
        v_com = v + np.cross(w, c)
        expected = 0.5 * m * v_com @ v_com + 0.5 * w @ I_c @ w
        assert 0.5 * twist @ I @ twist == pytest.approx(expected, rel=1e-12)
        np.testing.assert_allclose(I, I.T, atol=0)


def test_rotation_log_inverts_rotation_about() -> None:
    """rotation_log(rotation_about(u, θ)) == θ u for θ in (-π, π), also near 0 and near π."""
    angles = np.concatenate((RNG.uniform(-3.1, 3.1, CASES), [0.0, 1e-9, 1e-5, np.pi - 1e-6]))
    for angle in angles:
        axis = RNG.normal(size=3)
        axis /= np.linalg.norm(axis)
        w = spatial.rotation_log(spatial.rotation_about(axis, angle))
        np.testing.assert_allclose(w, angle * axis, atol=1e-6 if abs(angle) > 3 else 1e-12)
