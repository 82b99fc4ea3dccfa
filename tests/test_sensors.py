"""Sensors: exact by default, seeded noise, whole-tick delay, the ZMP of the foot wrenches."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from coex_ctrl.wearer import study_wearer
from sim.convention import v_from_qvel
from sim.sensors import SensorConfig, Sensors, foot_contacts, zmp_on_ground
from sim.world import build_world, standing_pose


def _sensors(world, **cfg) -> Sensors:
    return Sensors(world.model, world.foot_geoms, world.sole_sites, SensorConfig(**cfg))


def test_default_sensors_are_exact(settled) -> None:
    d = settled.data
    state = _sensors(settled).read(d)
    np.testing.assert_array_equal(state.q, d.qpos)
    np.testing.assert_allclose(state.v, v_from_qvel(d.qpos, d.qvel))
    assert state.t == d.time
    assert all(foot.contact for foot in state.feet.values())


def test_foot_wrenches_match_mujocos_external_body_wrenches(settled) -> None:
    """Each foot's summed contact wrench equals MuJoCo's ``cfrc_ext`` of the foot body
    (``mj_rnePostConstraint``: [torque; force] in world axes about the subtree CoM of the
    body's root), moved to the sole site and rotated into its frame."""
    m, d = settled.model, mujoco.MjData(settled.model)
    d.qpos[:], d.qvel[:], d.ctrl[:] = settled.data.qpos, settled.data.qvel, settled.data.ctrl
    mujoco.mj_forward(m, d)
    mujoco.mj_rnePostConstraint(m, d)
    readings = foot_contacts(m, d, settled.foot_geoms, settled.sole_sites)
    for name, geom in settled.foot_geoms.items():
        body = m.geom_bodyid[geom]
        torque_c, force = d.cfrc_ext[body, :3], d.cfrc_ext[body, 3:]
        site = settled.sole_sites[name]
        centre = d.subtree_com[m.body_rootid[body]]
        torque = torque_c + np.cross(centre - d.site_xpos[site], force)
        R = d.site_xmat[site].reshape(3, 3)
        expected = np.concatenate((R.T @ force, R.T @ torque))
        assert readings[name].n_points > 0
        np.testing.assert_allclose(readings[name].force_world, force, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(readings[name].wrench_sole, expected, rtol=1e-9, atol=1e-9)


def test_foot_cop_lies_under_the_foot_and_zmp_between_the_feet(settled) -> None:
    state = _sensors(settled).read(settled.data)
    for foot in state.feet.values():
        assert abs(foot.cop[0]) < 0.125 and abs(foot.cop[1]) < 0.07
        assert foot.wrench[2] > 0  # the ground pushes up
    assert abs(state.zmp[1]) < 0.088 and state.zmp[2] == 0.0


def test_noise_is_seeded_and_delay_is_whole_ticks(settled) -> None:
    d = settled.data
    a = _sensors(settled, noise_q=0.01, noise_force=5.0, seed=3).read(d)
    b = _sensors(settled, noise_q=0.01, noise_force=5.0, seed=3).read(d)
    np.testing.assert_array_equal(a.q, b.q)
    assert not np.array_equal(a.q[7:], d.qpos[7:])
    np.testing.assert_array_equal(a.q[:7], d.qpos[:7])  # the base pose has no joint noise
    delayed = _sensors(settled, delay_ticks=2)
    times = []
    for _ in range(5):
        times.append(delayed.read(d).t)
        mujoco.mj_step(settled.model, d)
    t0 = times[0]
    assert times == pytest.approx([t0, t0, t0, t0 + 0.001, t0 + 0.002])


def test_zmp_of_a_point_force_is_its_ground_point() -> None:
    """One vertical force at (0.1, -0.2, 0): the ZMP is that point; no force gives NaN."""
    p, f = np.array([0.1, -0.2, 0.0]), np.array([0.0, 0.0, 500.0])
    np.testing.assert_allclose(zmp_on_ground([f], [np.cross(p, f)]), p, atol=1e-15)
    assert np.isnan(zmp_on_ground([np.zeros(3)], [np.zeros(3)])).all()


def _reference_wrenches(m, d, foot_geoms, sole_sites) -> dict[str, np.ndarray]:
    """Each foot's sole-frame wrench from MuJoCo's ``mj_contactForce``, contact by contact:
    the force acts on geom2 (the normal points from geom1 to geom2), its opposite on geom1."""
    local = np.zeros(6)
    out = {}
    for name, geom in foot_geoms.items():
        site = sole_sites[name]
        R, o = d.site_xmat[site].reshape(3, 3), d.site_xpos[site]
        force, torque = np.zeros(3), np.zeros(3)
        for i in range(d.ncon):
            c = d.contact[i]
            sign = 1.0 if c.geom2 == geom else -1.0 if c.geom1 == geom else 0.0
            if sign:
                mujoco.mj_contactForce(m, d, i, local)
                f = sign * (c.frame.reshape(3, 3).T @ local[:3])
                force, torque = force + f, torque + np.cross(c.pos - o, f)
        out[name] = np.concatenate((R.T @ force, R.T @ torque))
    return out


@pytest.mark.parametrize("cone", ["elliptic", "pyramidal"])
def test_read_equals_mj_contact_force_contact_by_contact(cone) -> None:
    """Standing still (elliptic cones, the scene's, read from ``efc_force``; pyramidal ones
    decoded by ``mj_contactForce``): each foot's wrench equals the sum of MuJoCo's own
    ``mj_contactForce`` over its contacts, to 1e-12 of its size, and the feet carry the
    system's weight (a dropped contact or a flipped sign fails both)."""
    world = build_world(study_wearer(2))
    m, d = world.model, world.data
    m.opt.cone = getattr(mujoco.mjtCone, f"mjCONE_{cone.upper()}")
    q0 = standing_pose(world.robot)
    world.reset(q0)
    for _ in range(1500):
        d.ctrl[:] = 3000.0 * (q0[7:] - d.qpos[7:]) - 100.0 * d.qvel[6:] + d.qfrc_bias[6:]
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    sensors = _sensors(world)
    state = sensors.read(d)
    expected = _reference_wrenches(m, d, world.foot_geoms, world.sole_sites)
    readings = foot_contacts(m, d, world.foot_geoms, world.sole_sites)
    assert d.ncon >= 8
    for name, wrench in expected.items():
        scale = max(1.0, np.abs(wrench).max())
        np.testing.assert_allclose(state.feet[name].wrench, wrench, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(readings[name].wrench_sole, wrench, rtol=0, atol=1e-12 * scale)
        assert readings[name].n_points == 4
    np.testing.assert_array_equal(state.v, v_from_qvel(d.qpos, d.qvel))  # the same arithmetic
    total = sum(
        d.site_xmat[world.sole_sites[n]].reshape(3, 3) @ s.wrench[:3] for n, s in state.feet.items()
    )
    weight = mujoco.mj_getTotalmass(m) * -m.opt.gravity[2]
    assert total[2] == pytest.approx(weight, rel=1e-3)  # one foot contact is about a quarter
    assert np.hypot(total[0], total[1]) < 0.01 * weight  # held by a PD: it still sways


def test_a_foot_named_geom1_takes_the_opposite_force(settled) -> None:
    """A contact whose geom1 is the foot pushes on it with minus MuJoCo's force: with every
    contact's geoms swapped in place, each foot's wrench is the opposite, and again the sum
    of ``mj_contactForce`` with that sign."""
    m, d = settled.model, mujoco.MjData(settled.model)
    d.qpos[:], d.qvel[:], d.ctrl[:] = settled.data.qpos, settled.data.qvel, settled.data.ctrl
    mujoco.mj_forward(m, d)
    before = foot_contacts(m, d, settled.foot_geoms, settled.sole_sites)
    contact = d.contact  # geom (MuJoCo's) and geom1, geom2 (its deprecated copies)
    swapped = contact.geom[:, ::-1].copy()
    contact.geom[:], contact.geom1[:], contact.geom2[:] = swapped, swapped[:, 0], swapped[:, 1]
    assert np.isin(d.contact.geom[:, 0], list(settled.foot_geoms.values())).all()
    after = foot_contacts(m, d, settled.foot_geoms, settled.sole_sites)
    expected = _reference_wrenches(m, d, settled.foot_geoms, settled.sole_sites)
    for name, wrench in expected.items():
        np.testing.assert_array_equal(after[name].wrench_sole, -before[name].wrench_sole)
        scale = np.abs(wrench).max()
        np.testing.assert_allclose(after[name].wrench_sole, wrench, rtol=0, atol=1e-12 * scale)
