"""The swing leg's momentum in the ZMP reference, against MuJoCo's kinematics and its
subtree angular momentum, and against the moment balance about the ZMP."""

from __future__ import annotations

import functools

import mujoco
import numpy as np
import pytest

from coex_ctrl.gait import GaitParameters, plan_footsteps
from coex_ctrl.model import RobotModel
from coex_ctrl.walking import WalkingConfig
from coex_ctrl.walking.leg_momentum import SAMPLE_TIME, LegMomentum
from coex_ctrl.walking.phases import swing_path
from coex_ctrl.wearer import coupled_spec, study_wearer
from sim.world import standing_pose


@pytest.fixture(scope="module")
def walk():
    """Wearer 8's coupled model standing, the paper's plan from its soles, the momentum."""
    m = coupled_spec(study_wearer(8)).compile()
    model = RobotModel.from_mujoco(m)
    q = standing_pose(model, knee=0.4)  # the paper scenarios' stance
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    left, right = (d.site(name).xpos.copy() for name in ("l_sole", "r_sole"))
    gait = GaitParameters(step_width=float(np.linalg.norm((left - right)[:2])))
    plan = plan_footsteps(gait, left[:2], right[:2])
    legs = LegMomentum(model, q, plan, functools.partial(swing_path, WalkingConfig()))
    return m, model, plan, legs, (left, right)


def test_the_swing_sole_follows_its_path_relative_to_the_pelvis(walk) -> None:
    """MuJoCo's sole site over a steady swing: flat (pitch within 1e-8 rad), at the
    path's height, and moved forwards by half the step's travel relative to the fixed
    pelvis (the other half is the pelvis's own), the other sole not moving; every swing
    within reach (the paper's stance, knees at 0.4 rad)."""
    m, _, plan, legs, soles = walk
    assert max(swing.reach_error for swing in legs.swings) < 1e-9
    k = 4  # a steady step
    step, swing = plan.steps[k], legs.swings[k]
    sole, other = ("l_sole", "r_sole") if step.side == "left" else ("r_sole", "l_sole")
    d = mujoco.MjData(m)
    T = step.t_touchdown - step.t_liftoff
    path = swing_path(WalkingConfig(), np.zeros(3), np.array([0.3, 0.0, 0.0]), 0.0, T)
    ground = soles[0][2]
    positions = []
    for q, t in zip(swing.q, swing.times, strict=True):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        R = d.site(sole).xmat.reshape(3, 3)
        assert abs(np.arctan2(R[0, 2], R[2, 2])) < 1e-8
        assert d.site(sole).xpos[2] - ground == pytest.approx(
            path(min(max(t, 0.0), T))[0][2], abs=1e-8
        )
        assert np.allclose(d.site(other).xpos, soles[0 if other == "l_sole" else 1], atol=1e-12)
        positions.append(d.site(sole).xpos.copy())
    start = np.flatnonzero(np.isclose(swing.times, 0.0))[0]
    end = np.flatnonzero(np.isclose(swing.times, round(T / SAMPLE_TIME) * SAMPLE_TIME))[0]
    travel = positions[end][0] - positions[start][0]
    assert travel == pytest.approx(0.5 * (step.position[0] - step.start[0]), abs=0.5 * 1e-3)


def test_the_leg_momentum_is_mujocos_subtree_angular_momentum(walk) -> None:
    """``L`` of every sample equals MuJoCo's angular momentum of the whole body about its
    CoM (``mj_subtreeVel``, world axes) at that configuration and velocity, to 1e-9."""
    m, _, _, legs, _ = walk
    d = mujoco.MjData(m)
    swing = legs.swings[4]
    assert np.abs(swing.L).max() > 1.0  # N m s: the leg does swing
    for q, v, L in zip(swing.q, swing.v, swing.L, strict=True):
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        mujoco.mj_subtreeVel(m, d)
        assert np.allclose(d.subtree_angmom[0][:2], L, atol=1e-9)


def test_the_offset_is_the_zmp_shift_of_mujocos_inverse_dynamics(walk) -> None:
    """For the model's pelvis held while the leg swings, MuJoCo's inverse dynamics gives
    the wrench the floor and the pelvis's support exert; about the CoM its moment is
    ``L̇``, so the ZMP of that wrench against gravity alone, ``x = L̇_y / (M g)``, is the
    offset (to 1 mm over the swing, the rate of a 5 ms central difference), and the offset
    is zero outside the swings."""
    m, model, plan, legs, _ = walk
    k = 4
    step, swing = plan.steps[k], legs.swings[k]
    d = mujoco.MjData(m)
    m.opt.gravity[:] = 0.0  # the leg's momentum alone
    rates = []
    for i in range(2, len(swing.times) - 2):
        d.qpos[:], d.qvel[:] = swing.q[i], swing.v[i]
        d.qacc[:] = (swing.v[i + 1] - swing.v[i - 1]) / (2.0 * SAMPLE_TIME)
        mujoco.mj_inverse(m, d)
        # The free joint's generalized force: world force, body-frame torque at the pelvis
        # origin; its moment about the CoM is L̇ (no gravity, no other external force).
        force = d.qfrc_inverse[:3]
        torque = d.xmat[1].reshape(3, 3) @ d.qfrc_inverse[3:6]
        mujoco.mj_subtreeVel(m, d)
        com = d.subtree_com[0]
        rates.append(torque + np.cross(d.xpos[1] - com, force))
    weight = model.total_mass * -model.gravity[2]
    times = step.t_liftoff + swing.times[2:-2]
    inside = (times >= step.t_liftoff) & (times <= step.t_touchdown)
    offset = legs.zmp_offset(plan, times)
    expected = np.array([[r[1], -r[0]] for r in rates]) / weight
    assert np.abs(offset[inside] - expected[inside]).max() < 1e-3
    assert np.abs(offset[inside, 0]).max() > 0.05  # m: the shift is a sole's length
    gaps = np.arange(0.0, plan.duration, 0.01)
    in_swing = np.any([(gaps >= s.t_liftoff) & (gaps <= s.t_touchdown) for s in plan.steps], axis=0)
    assert np.all(legs.zmp_offset(plan, gaps)[~in_swing] == 0.0)


def test_a_plan_of_other_steps_is_refused(walk) -> None:
    _, _, plan, legs, soles = walk
    other = plan_footsteps(GaitParameters(n_steps=3), soles[0][:2], soles[1][:2])
    with pytest.raises(ValueError, match="plan has 3 steps"):
        legs.zmp_offset(other, np.zeros(1))
