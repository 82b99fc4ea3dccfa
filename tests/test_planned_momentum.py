"""The planned walk's angular momentum in the ZMP reference, against MuJoCo's kinematics,
its subtree angular momentum and its inverse dynamics."""

from __future__ import annotations

import functools
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

from coex_ctrl import kinematics
from coex_ctrl.gait import GaitParameters, plan_footsteps
from coex_ctrl.identification import wearer_model
from coex_ctrl.model import RobotModel
from coex_ctrl.spatial import quat_to_rot
from coex_ctrl.walking import WalkingConfig, WalkingController
from coex_ctrl.walking.controller import REACH_TOLERANCE, SHORTENING
from coex_ctrl.walking.phases import swing_path
from coex_ctrl.walking.planned_momentum import (
    CONVERGED,
    MAX_PASSES,
    SAMPLE_TIME,
    _bounded_step,
    _difference,
    _sole_targets,
    _walk,
)
from coex_ctrl.walking.references import GaitReferences
from coex_ctrl.wearer import coupled_spec, custom_wearer, nominal_wearer, study_wearer
from sim.experiment import build_controller, gait_parameters
from sim.scenario import load_scenario
from sim.world import standing_pose

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


@pytest.fixture(scope="module")
def walk():
    """Wearer 8's coupled model standing as the paper scenarios stand (knees at 0.4 rad),
    a walking controller of the paper's gait on it, and the plan from its soles."""
    return _walking(8)


def _walking(wearer: int):
    """The ``walk`` fixture's tuple for study wearer ``wearer``."""
    m = coupled_spec(study_wearer(wearer)).compile()
    model = RobotModel.from_mujoco(m)
    q = standing_pose(model, knee=0.4)
    gait = GaitParameters(step_length=0.193, step_period=0.6, n_steps=6, t_start=1.0)
    config = WalkingConfig(gait=gait, com_dip=0.02)
    controller = WalkingController(model, q[7:], config)
    q_standing = np.concatenate(([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], controller.q_posture))
    standing = kinematics.compute(model, q_standing, np.zeros(model.nv))
    plan = controller._plan(standing.pos["l_sole"], standing.pos["r_sole"])
    return m, model, controller, plan, standing


def _qvel(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """MuJoCo's qvel of the controller's ``v`` (the free joint's linear velocity in world
    axes, not the base frame; its angular velocity in the base frame in both)."""
    out = v.copy()
    out[:3] = quat_to_rot(q[3:7]) @ v[:3]
    return out


def _qacc(q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """MuJoCo's qacc of the controller's ``v̇`` at ``(q, v)``: the world-frame linear
    acceleration ``d(R v_b)/dt = R (v̇_b + ω_b × v_b)``."""
    out = a.copy()
    out[:3] = quat_to_rot(q[3:7]) @ (a[:3] + np.cross(v[3:6], v[:3]))
    return out


def _support(plan, t: float, ground: float) -> tuple[str | None, dict[str, np.ndarray]]:
    """The sole in the air at plan time ``t`` (or None) and each sole's footprint then
    (the one it left, for the swing sole), world, m."""
    feet = {"l_sole": None, "r_sole": None}
    swinging = None
    for step in plan.steps:
        sole = "l_sole" if step.side == "left" else "r_sole"
        if feet[sole] is None:
            feet[sole] = np.array([*step.start, ground])
        if t >= step.t_touchdown:
            feet[sole] = np.array([*step.position, ground])
        elif t > step.t_liftoff:
            swinging = (sole, step)
    return swinging, feet


def test_the_walk_keeps_the_soles_on_the_plan_and_the_com_on_the_servos(walk) -> None:
    """MuJoCo's sole sites and CoM along the planned walk, every third sample: a sole on
    the ground flat (roll and pitch within 1e-4 rad) on its footprint (x and z within
    1 mm; with both down, their mean y, the distance between them being left to the
    motion as the physics level leaves it); the swing sole on its path (within 1 mm), its
    pitch level (1e-4 rad) and its roll, on a level below the CoM, within 5e-3 rad; the
    CoM on the servo's plan within 5 mm."""
    m, _, controller, plan, standing = walk
    pm = controller.momentum
    assert pm.fit_error < 5e-3
    ground = 0.5 * (standing.pos["l_sole"][2] + standing.pos["r_sole"][2])
    d = mujoco.MjData(m)
    for k in range(0, len(pm.times), 3):
        d.qpos[:] = pm.q[k]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        swinging, feet = _support(plan, pm.times[k], ground)
        for f, footprint in feet.items():
            R = d.site(f).xmat.reshape(3, 3)
            roll, pitch = np.arctan2(R[2, 1], R[2, 2]), np.arctan2(-R[2, 0], R[2, 2])
            assert abs(pitch) < 1e-4
            if swinging is not None and swinging[0] == f:
                step = swinging[1]
                path = swing_path(
                    controller.config,
                    np.array([*step.start, ground]),
                    np.array([*step.position, ground]),
                    step.t_liftoff,
                    step.t_touchdown,
                )
                assert np.abs(d.site(f).xpos - path(pm.times[k])[0]).max() < 1e-3
                assert abs(roll) < 5e-3
            else:
                assert abs(roll) < 1e-4
                assert np.abs(d.site(f).xpos[[0, 2]] - footprint[[0, 2]]).max() < 1e-3
        if swinging is None:
            mean_y = 0.5 * (d.site("l_sole").xpos[1] + d.site("r_sole").xpos[1])
            assert abs(mean_y - 0.5 * (feet["l_sole"][1] + feet["r_sole"][1])) < 1e-3
        assert np.abs(d.subtree_com[0] - pm.com[k]).max() < 5e-3


def test_the_momentum_is_mujocos_subtree_angular_momentum(walk) -> None:
    """``L`` of every fifth sample equals MuJoCo's angular momentum of the whole body
    about its CoM (``mj_subtreeVel``, world axes) at that configuration and velocity, to
    1e-9 N m s; and the walk does move it (more than 5 N m s)."""
    m, _, controller, _, _ = walk
    pm = controller.momentum
    assert np.abs(pm.L).max() > 5.0
    d = mujoco.MjData(m)
    for k in range(0, len(pm.times), 5):
        d.qpos[:], d.qvel[:] = pm.q[k], _qvel(pm.q[k], pm.v[k])
        mujoco.mj_forward(m, d)
        mujoco.mj_subtreeVel(m, d)
        assert np.allclose(d.subtree_angmom[0], pm.L[k], atol=1e-9)


def _ground_zmp(m, d, q, v, a, ground: float) -> np.ndarray:
    """The ZMP on the ground of the wrench MuJoCo's inverse dynamics needs on the free
    base for the motion ``(q, v, a)`` (the controller's velocities): the soles' total."""
    d.qpos[:], d.qvel[:], d.qacc[:] = q, _qvel(q, v), _qacc(q, v, a)
    mujoco.mj_inverse(m, d)
    force = d.qfrc_inverse[:3]
    torque = d.xmat[1].reshape(3, 3) @ d.qfrc_inverse[3:6]
    origin = d.xpos[1]
    # The moment about the point (p, ground) vanishes horizontally: solve for p.
    moment_at_world = torque + np.cross(origin, force)
    x = (-moment_at_world[1] + ground * force[0]) / force[2]
    y = (moment_at_world[0] + ground * force[1]) / force[2]
    return np.array([x, y])


def test_the_planned_walk_puts_the_zmp_on_the_reference(walk) -> None:
    """The point of the shift: the whole body's ZMP of the planned walk (the ground
    wrench MuJoCo's inverse dynamics needs for its motion ``(q, v, v̇)``) is on the plan's
    ZMP reference within 1 cm rms on either axis over the steps, where its cart-table
    ZMP, the one the servo plans with the shift, is more than 5 cm away along x."""
    m, model, controller, plan, standing = walk
    pm = controller.momentum
    refs = GaitReferences(plan, standing, model.gravity, controller.config)
    d = mujoco.MjData(m)
    ground = 0.5 * (standing.pos["l_sole"][2] + standing.pos["r_sole"][2])
    walking = np.flatnonzero(
        (pm.times > plan.steps[0].t_liftoff) & (pm.times < plan.steps[-1].t_touchdown)
    )
    err_body, err_cart = [], []
    for k in walking:
        zmp = _ground_zmp(m, d, pm.q[k], pm.v[k], pm.a[k], ground)
        ref = refs.zmp_table[round(pm.times[k] / controller.config.dt)]
        c = pm.com[k]
        c_dd = (pm.com[k + 1] - 2 * c + pm.com[k - 1]) / SAMPLE_TIME**2
        cart = c[:2] - (c[2] - ground) * c_dd[:2] / (-model.gravity[2] + c_dd[2])
        err_body.append(zmp - ref)
        err_cart.append(cart - ref)
    rms_body = np.sqrt(np.mean(np.square(err_body), axis=0))
    rms_cart = np.sqrt(np.mean(np.square(err_cart), axis=0))
    assert np.all(rms_body < 0.01)
    assert rms_cart[0] > 0.05


def test_the_servo_on_the_planned_shift_walks_the_planned_com() -> None:
    """The iteration's fixed point, on wearer 3's model (light: its passes converge
    slowly, four of them left the next one 3.6 mm away): the servo given the planned
    walk's shift plans the CoM that walk was made on, within twice ``CONVERGED`` at
    every sample, after fewer than ``MAX_PASSES`` passes; the online references are this
    servo, so the CoM the controller follows is the one whose momentum the shift
    predicts."""
    _, model, controller, plan, standing = _walking(3)
    pm = controller.momentum
    assert pm.passes < MAX_PASSES
    assert pm.pass_change < CONVERGED
    com = GaitReferences(plan, standing, model.gravity, controller.config, pm.zmp_offset)
    servo = com.com_plan()
    planned = np.array([servo(t)[0] for t in pm.times])
    assert np.abs(planned[:, :2] - pm.com[:, :2]).max() < 2 * CONVERGED


@pytest.mark.parametrize("when", ["double support", "after liftoff", "mid-swing"])
def test_the_rates_are_the_derivatives_of_the_walk(walk, when: str) -> None:
    """``v``, ``v̇`` and ``L̇`` at a sample are the derivatives of the walk the inverse
    kinematics makes: central differences over ±1 ms of the same walk made at three
    times (from the sample's configuration) of ``q`` (to 1e-3 of the largest speed), of
    ``v`` (to 1e-2 of the largest acceleration) and of ``L`` (to 1e-2 of the largest
    rate, and within 1 N m)."""
    _, model, controller, plan, standing = walk
    pm = controller.momentum
    step = plan.steps[1]
    t = {
        "double support": step.t_liftoff - 0.05,
        "after liftoff": step.t_liftoff + 0.02,
        "mid-swing": 0.5 * (step.t_liftoff + step.t_touchdown),
    }[when]
    k = int(np.argmin(np.abs(pm.times - t)))
    h = 1e-3
    times = pm.times[k] + np.array([-h, 0.0, h])
    soles, swinging = _sole_targets(
        plan, standing, functools.partial(swing_path, controller.config), times
    )
    refs = GaitReferences(plan, standing, model.gravity, controller.config, pm.zmp_offset)
    com = np.array([np.stack(refs.com_plan()(tk)) for tk in times])
    rotations = {f: standing.rot[f] for f in soles}
    q, v, a, L, rate, _ = _walk(model, pm.q[k], soles, rotations, swinging, com, h)
    dq = _difference(q[0], q[2]) / (2 * h)
    assert np.abs(v[1] - dq).max() < 1e-3 * np.abs(v[1]).max()
    dv = (v[2] - v[0]) / (2 * h)
    assert np.abs(a[1] - dv).max() < 1e-2 * np.abs(a[1]).max()
    dL = (L[2] - L[0]) / (2 * h)
    assert np.abs(rate[1] - dL).max() < max(1e-2 * np.abs(rate[1]).max(), 1.0)


def test_the_offset_is_zero_outside_the_plan_and_a_plan_of_other_steps_is_refused(
    walk,
) -> None:
    _, _, controller, plan, standing = walk
    pm = controller.momentum
    outside = np.array([-1.0, plan.duration + 0.5])
    assert np.all(pm.zmp_offset(plan, outside) == 0.0)
    other = plan_footsteps(
        GaitParameters(n_steps=3), standing.pos["l_sole"][:2], standing.pos["r_sole"][:2]
    )
    with pytest.raises(ValueError, match="plan has 3 steps"):
        pm.zmp_offset(other, np.zeros(1))


def test_a_joint_at_its_limit_is_held_in_the_step() -> None:
    """The inverse kinematics' step with a joint at its lower limit that the plain
    least-squares step would push below it: that joint does not move, and the others take
    the least-squares step of the rows without it (a brute-force solve of the reduced
    problem); a joint inside its range is not held."""
    rng = np.random.default_rng(4)
    nv = 14
    A, b = rng.normal(size=(16, nv)), rng.normal(size=16)
    q = np.r_[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, np.zeros(nv - 6)]
    lower, upper = np.full(nv - 6, -1.0), np.full(nv - 6, 1.0)
    plain = np.linalg.lstsq(A, b, rcond=None)[0]
    j = 6 + int(np.argmin(plain[6:]))  # the joint the plain step moves down the most
    assert plain[j] < 0.0
    q[j + 1] = lower[j - 6]
    step = _bounded_step(A, b, q, lower, upper)
    assert step[j] == 0.0
    keep = [i for i in range(nv) if i != j]
    reduced = np.linalg.lstsq(A[:, keep], b, rcond=None)[0]
    assert np.allclose(step[keep], reduced, atol=1e-6)
    q[j + 1] = 0.0
    assert np.allclose(_bounded_step(A, b, q, lower, upper), plain, atol=1e-6)


@pytest.mark.parametrize("knee", [0.3, 0.55], ids=["risen", "sagged"])
def test_the_walk_starts_at_the_height_it_was_planned_at(walk, knee: float) -> None:
    """A stance that rose or sagged before the walk (knees at ``knee`` instead of the
    posture's 0.4 rad, the CoM 5 mm or more off the posture's height): the references
    start at the measured CoM horizontally and at the posture's CoM height above the
    soles, which is the height the planned momentum walked at."""
    _, model, _, _, standing = walk
    gait = GaitParameters(step_length=0.193, step_period=0.6, n_steps=6, t_start=1.0)
    controller = WalkingController(model, standing_pose(model, 0.4)[7:], WalkingConfig(gait=gait))
    q = standing_pose(model, knee)
    kin = kinematics.compute(model, q, np.zeros(model.nv), ["l_sole", "r_sole"])
    controller._start(kin)
    refs = controller.references
    ground = 0.5 * (standing.pos["l_sole"][2] + standing.pos["r_sole"][2])
    planned = standing.com[2] - ground
    assert abs((kin.com[2] - refs.ground) - planned) > 5e-3
    assert refs.com_height - refs.ground == pytest.approx(planned, abs=1e-12)
    com, _, _ = refs.com(0.0)
    assert com[2] == pytest.approx(refs.com_height, abs=1e-12)
    np.testing.assert_allclose(com[:2], kin.com[:2], atol=1e-12)
    assert controller.momentum.com[0, 2] - ground == pytest.approx(planned, abs=1e-9)


def test_steps_the_legs_cannot_take_are_shortened() -> None:
    """The lightest wearer of the uncertainty campaign (0.7 times the nominal mass) with
    the upper body 5 cm back (the campaign's go to 3) on the paper's free walk: on its
    0.193 m steps the planned walk leaves a sole or the CoM more than
    ``REACH_TOLERANCE`` off its path (the trailing ankle and knee at their limits); the
    controller shortens the steps until it is within it, the longest of its tries that
    is, and its footsteps are the shortened ones. A study wearer keeps the configured
    steps."""
    scenario = load_scenario(SCENARIOS / "paper_free.toml")
    gait = gait_parameters(scenario)
    nominal = nominal_wearer()
    light = custom_wearer(0.7 * nominal.mass, nominal.height)
    controller = build_controller(scenario, wearer_model(light, nominal.height, (-0.05, 0, 0)))
    step = controller.gait.step_length
    assert step < gait.step_length
    assert controller.momentum.fit_error <= REACH_TOLERANCE
    zeros = np.zeros(controller.model.nv)
    longer = replace(scenario.gait, step_length=step / SHORTENING)
    retried = build_controller(scenario.replace(gait=longer), controller.model)
    assert retried.gait.step_length < longer.step_length
    kin = kinematics.compute(controller.model, standing_pose(controller.model, 0.4), zeros)
    plan = controller._plan(kin.pos["l_sole"], kin.pos["r_sole"])
    np.testing.assert_allclose(plan.steps[2].position[0] - plan.steps[1].position[0], step)
    study = build_controller(scenario, wearer_model(study_wearer(8), study_wearer(8).height))
    assert study.gait == gait
