"""Reference tests of ``coex_ctrl.kinematics`` against Pinocchio and MuJoCo.

Every comparison runs on both models of ``conftest.case`` (Co-Ex and a random tree) over
the same ``N_STATES`` random states; a failure names the quantity, the model, the state
index and the frame. Each test's name states the property it asserts.
"""

from __future__ import annotations

import numpy as np
from reference import (
    Case,
    Worst,
    assert_close,
    integrate,
    mj_frame_names,
)

FD_EPS = 1e-6  # central finite difference step along the motion
FD_RTOL = 1e-5


# ------------------------------------------------------- the references themselves


def test_references_agree_kinematics(case: Case) -> None:
    """Pinocchio and MuJoCo agree, through reference.py's conversions, on every frame's
    placement, Jacobian and J̇v, and on the CoM and its Jacobian: this proves the adaptors
    (quaternion order, v = T^-1 qvel, Tdot v, site/body lookup) before ours is compared."""
    names = sorted(mj_frame_names(case.mj))
    checks = {k: Worst(f"pinocchio vs mujoco {k}", 1e-11) for k in ("pos", "rot", "J", "Jdv")}
    com, jcom = Worst("pinocchio vs mujoco com", 1e-11), Worst("pinocchio vs mujoco J_com", 1e-11)
    for i, (q, v, _) in enumerate(case.states[:50]):
        for name in names:
            where = case.label(i, name)
            p_pin, R_pin = case.pin.placement(q, name)
            p_mj, R_mj = case.mjref.placement(q, name)
            checks["pos"].add(p_pin, p_mj, where)
            checks["rot"].add(R_pin, R_mj, where)
            checks["J"].add(case.pin.frame_J(q, name), case.mjref.frame_J(q, name), where)
            checks["Jdv"].add(
                case.pin.frame_Jdot_v(q, v, name), case.mjref.frame_Jdot_v(q, v, name), where
            )
        com.add(case.pin.com(q), case.mjref.com(q), case.label(i))
        jcom.add(case.pin.J_com(q), case.mjref.J_com(q), case.label(i))
    for w in (*checks.values(), com, jcom):
        w.check()
    assert abs(case.pin.total_mass() - case.mjref.total_mass()) <= 1e-12 * case.mjref.total_mass()


# ------------------------------------------------------------------- the model


def test_model_sizes_names_and_frames_match_references(case: Case) -> None:
    """nq, nv, the joint order (v order = Pinocchio's), the frame set (every site and every
    body of the floating tree), total mass, gravity, qpos0 and joint ranges match."""
    model = case.ours
    assert (model.nq, model.nv) == (case.mj.nq, case.mj.nv) == (case.pin.model.nq, case.pin.nv)
    assert list(model.joint_names) == case.pin.joint_names
    assert set(model.frame_names) == mj_frame_names(case.mj)
    assert_close(model.total_mass, case.mjref.total_mass(), 1e-12, "total mass")
    assert_close(model.gravity, case.mj.opt.gravity, 1e-15, "gravity")
    assert_close(model.q_neutral(), case.mj.qpos0, 1e-15, "q_neutral")
    jnt = [j for j in range(case.mj.njnt) if case.mj.jnt_type[j] != 0]  # skip the free joint
    lo = np.where(case.mj.jnt_limited[jnt], case.mj.jnt_range[jnt, 0], -np.inf)
    hi = np.where(case.mj.jnt_limited[jnt], case.mj.jnt_range[jnt, 1], np.inf)
    np.testing.assert_array_equal(model.q_lower, lo)
    np.testing.assert_array_equal(model.q_upper, hi)


# ------------------------------------------------------------------ frames


def test_frame_placement_matches_pinocchio(case: Case) -> None:
    """kin.pos and kin.rot of every frame equal Pinocchio's oMf (sites of welded bodies too)."""
    pos, rot = Worst("frame position"), Worst("frame rotation")
    for i, (q, _, _) in enumerate(case.states):
        kin = case.kin(i)
        for name in case.ours.frame_names:
            p_ref, R_ref = case.pin.placement(q, name)
            pos.add(kin.pos[name], p_ref, case.label(i, name))
            rot.add(kin.rot[name], R_ref, case.label(i, name))
    pos.check()
    rot.check()


def test_frame_jacobian_matches_pinocchio_local_world_aligned(case: Case) -> None:
    """kin.J[name] == Pinocchio's frame Jacobian in LOCAL_WORLD_ALIGNED, [linear; angular]."""
    worst = Worst("frame J vs pinocchio")
    for i, (q, _, _) in enumerate(case.states):
        kin = case.kin(i)
        for name in case.ours.frame_names:
            worst.add(kin.J[name], case.pin.frame_J(q, name), case.label(i, name))
    worst.check()


def test_frame_jacobian_matches_mujoco(case: Case) -> None:
    """kin.J[name] == [jacp; jacr] T from mj_jacSite / mj_jacBody."""
    worst = Worst("frame J vs mujoco")
    for i, (q, _, _) in enumerate(case.states):
        kin = case.kin(i)
        for name in case.ours.frame_names:
            worst.add(kin.J[name], case.mjref.frame_J(q, name), case.label(i, name))
    worst.check()


def test_frame_Jdot_v_matches_pinocchio_classical_acceleration(case: Case) -> None:
    """kin.Jdot_v[name] == Pinocchio's classical frame acceleration at vdot = 0, world axes."""
    worst = Worst("frame Jdot_v vs pinocchio")
    for i, (q, v, _) in enumerate(case.states):
        kin = case.kin(i)
        for name in case.ours.frame_names:
            worst.add(kin.Jdot_v[name], case.pin.frame_Jdot_v(q, v, name), case.label(i, name))
    worst.check()


def test_frame_Jdot_v_is_the_derivative_of_J_along_v(case: Case) -> None:
    """Jdot_v == (J(q(+eps)) - J(q(-eps))) v / (2 eps) with q(t) = integratePos(q, T v, t):
    our own J̇v is the time derivative of our own J along any curve with tangent v."""
    from coex_ctrl import kinematics

    worst = Worst("frame Jdot_v vs finite difference of J", FD_RTOL)
    for i, (q, v, _) in enumerate(case.states):
        kin = case.kin(i)
        kp = kinematics.compute(case.ours, integrate(case.mj, q, v, FD_EPS), v)
        km = kinematics.compute(case.ours, integrate(case.mj, q, v, -FD_EPS), v)
        for name in case.ours.frame_names:
            fd = (kp.J[name] - km.J[name]) @ v / (2 * FD_EPS)
            worst.add(kin.Jdot_v[name], fd, case.label(i, name))
    worst.check()


def test_frame_jacobian_maps_v_to_the_frame_velocity(case: Case) -> None:
    """J[:3] v is the derivative of the frame position and J[3:] v the angular velocity
    (vee of Rdot R^T), by central differences of our own kin.pos / kin.rot."""
    from coex_ctrl import kinematics

    worst = Worst("J v vs finite difference of the placement", FD_RTOL)
    for i, (q, v, _) in enumerate(case.states):
        kin = case.kin(i)
        kp = kinematics.compute(case.ours, integrate(case.mj, q, v, FD_EPS), v)
        km = kinematics.compute(case.ours, integrate(case.mj, q, v, -FD_EPS), v)
        for name in case.ours.frame_names:
            pdot = (kp.pos[name] - km.pos[name]) / (2 * FD_EPS)
            W = (kp.rot[name] - km.rot[name]) / (2 * FD_EPS) @ kin.rot[name].T
            omega = 0.5 * np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]])
            worst.add(kin.J[name] @ v, np.concatenate([pdot, omega]), case.label(i, name))
    worst.check()


def test_compute_with_a_frame_subset_returns_those_frames_unchanged(case: Case) -> None:
    """compute(q, v, frames=[a, b]) returns exactly a and b, equal to the all-frames result."""
    from coex_ctrl import kinematics

    names = case.ours.frame_names
    subset = [names[-1], names[0]]
    for i in range(5):
        q, v, _ = case.states[i]
        kin, full = kinematics.compute(case.ours, q, v, frames=subset), case.kin(i)
        for attr in ("pos", "rot", "J", "Jdot_v"):
            assert set(getattr(kin, attr)) == set(subset), attr
            for name in subset:
                assert_close(getattr(kin, attr)[name], getattr(full, attr)[name], 1e-14, attr)
        assert_close(kin.com, full.com, 1e-14, "com")


def test_stacked_frame_arrays_hold_the_named_frames_in_order(case: Case) -> None:
    """``names``, ``J_frames``, ``Jdot_v_frames`` and ``rot_frames``: frame k of the
    stacked arrays is the dicts' entry for ``names[k]``, bit for bit."""
    from coex_ctrl import kinematics

    names = case.ours.frame_names
    subset = [names[-1], names[0]]
    q, v, _ = case.states[0]
    kin = kinematics.compute(case.ours, q, v, frames=subset)
    assert kin.names == tuple(subset)
    for k, name in enumerate(subset):
        np.testing.assert_array_equal(kin.J_frames[k], kin.J[name])
        np.testing.assert_array_equal(kin.Jdot_v_frames[k], kin.Jdot_v[name])
        np.testing.assert_array_equal(kin.rot_frames[k], kin.rot[name])


# -------------------------------------------------------------------- CoM


def test_com_matches_pinocchio(case: Case) -> None:
    """kin.com == pinocchio.centerOfMass (world, m)."""
    worst = Worst("com vs pinocchio")
    for i, (q, _, _) in enumerate(case.states):
        worst.add(case.kin(i).com, case.pin.com(q), case.label(i))
    worst.check()


def test_J_com_matches_pinocchio(case: Case) -> None:
    """kin.J_com == pinocchio.jacobianCenterOfMass."""
    worst = Worst("J_com vs pinocchio")
    for i, (q, _, _) in enumerate(case.states):
        worst.add(case.kin(i).J_com, case.pin.J_com(q), case.label(i))
    worst.check()


def test_J_com_matches_mujoco_subtree_com_jacobian(case: Case) -> None:
    """kin.J_com == mj_jacSubtreeCom(free body) T."""
    worst = Worst("J_com vs mujoco")
    for i, (q, _, _) in enumerate(case.states):
        worst.add(case.kin(i).J_com, case.mjref.J_com(q), case.label(i))
    worst.check()


def test_Jdot_v_com_matches_pinocchio_acom_at_zero_acceleration(case: Case) -> None:
    """kin.Jdot_v_com == Pinocchio's acom from centerOfMass(q, v, 0)."""
    worst = Worst("Jdot_v_com vs pinocchio")
    for i, (q, v, _) in enumerate(case.states):
        worst.add(case.kin(i).Jdot_v_com, case.pin.Jdot_v_com(q, v), case.label(i))
    worst.check()


def test_Jdot_v_com_is_the_derivative_of_J_com_along_v(case: Case) -> None:
    """Jdot_v_com == (J_com(q(+eps)) - J_com(q(-eps))) v / (2 eps), q(t) = integratePos."""
    from coex_ctrl import kinematics

    worst = Worst("Jdot_v_com vs finite difference of J_com", FD_RTOL)
    frames = case.ours.frame_names[:1]
    for i, (q, v, _) in enumerate(case.states):
        kp = kinematics.compute(case.ours, integrate(case.mj, q, v, FD_EPS), v, frames=frames)
        km = kinematics.compute(case.ours, integrate(case.mj, q, v, -FD_EPS), v, frames=frames)
        fd = (kp.J_com - km.J_com) @ v / (2 * FD_EPS)
        worst.add(case.kin(i).Jdot_v_com, fd, case.label(i))
    worst.check()


def test_J_com_maps_v_to_the_com_velocity(case: Case) -> None:
    """J_com v == d(com)/dt along v (central difference of our own kin.com)."""
    from coex_ctrl import kinematics

    worst = Worst("J_com v vs finite difference of com", FD_RTOL)
    frames = case.ours.frame_names[:1]
    for i, (q, v, _) in enumerate(case.states):
        kp = kinematics.compute(case.ours, integrate(case.mj, q, v, FD_EPS), v, frames=frames)
        km = kinematics.compute(case.ours, integrate(case.mj, q, v, -FD_EPS), v, frames=frames)
        worst.add(case.kin(i).J_com @ v, (kp.com - km.com) / (2 * FD_EPS), case.label(i))
    worst.check()
