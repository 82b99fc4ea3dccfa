"""sim.world: the scene settings, friction, the standing pose and a stable quiet stance."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from coex_ctrl.models import SCENE_XML
from coex_ctrl.wearer import study_wearer, system_mass
from sim.world import World, WorldConfig, build_world, standing_pose

FOOT_Y = 0.088


@pytest.fixture(scope="module")
def worlds() -> dict[int, World]:
    return {i: build_world(study_wearer(i)) for i in (2, 12)}


def _foot_contacts(world: World) -> dict[str, list[int]]:
    """Contact indices by sole site, for contacts between the floor and a foot."""
    d = world.data
    out: dict[str, list[int]] = {site: [] for site in world.foot_geoms}
    for i in range(d.ncon):
        pair = {int(d.contact[i].geom1), int(d.contact[i].geom2)}
        for site, geom in world.foot_geoms.items():
            if pair == {geom, world.floor_geom}:
                out[site].append(i)
    return out


def test_world_has_the_scene_of_scene_xml(worlds: dict[int, World]) -> None:
    scene = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    world = worlds[2]
    m = world.model
    assert m.opt.timestep == 0.001
    assert m.opt.integrator == scene.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.cone == scene.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert m.opt.impratio == scene.opt.impratio == 10.0
    f = world.floor_geom
    assert m.geom_type[f] == mujoco.mjtGeom.mjGEOM_PLANE
    assert (m.geom_contype[f], m.geom_conaffinity[f]) == (1, 3)
    assert m.nlight == scene.nlight == 1
    assert m.body_mass.sum() == pytest.approx(system_mass(world.wearer), abs=1e-9)
    assert world.robot.total_mass == pytest.approx(system_mass(world.wearer), abs=1e-9)
    assert world.body_names[world.pelvis_body] == "pelvis"
    assert {s: m.geom(g).name for s, g in world.foot_geoms.items()} == {
        "l_sole": "l_foot",
        "r_sole": "r_foot",
    }
    assert {s: m.site(i).name for s, i in world.sole_sites.items()} == {
        "l_sole": "l_sole",
        "r_sole": "r_sole",
    }
    np.testing.assert_array_equal(world.foot_half_size, [0.125, 0.07])
    assert len(world.body_names) == m.nbody


def test_world_config_validation() -> None:
    with pytest.raises(ValueError, match=r"floor_friction must be in \[0.05, 3.0\]; got 0.01"):
        WorldConfig(floor_friction=0.01)
    with pytest.raises(ValueError, match=r"timestep must be in \[0.0001, 0.005\]; got 0.01"):
        WorldConfig(timestep=0.01)


def test_floor_friction_reaches_the_contacts() -> None:
    world = build_world(study_wearer(2), WorldConfig(floor_friction=0.4, timestep=0.002))
    assert world.model.opt.timestep == 0.002
    q = standing_pose(world.robot)
    q[2] -= 1e-4  # soles 0.1 mm into the floor, so the forward pass has the contacts
    world.reset(q)
    contacts = _foot_contacts(world)
    found = [i for ids in contacts.values() for i in ids]
    assert len(found) == 8
    for i in found:
        assert world.data.contact[i].friction[0] == pytest.approx(0.4, abs=1e-12)


@pytest.mark.parametrize("wearer_id", [2, 12])
def test_standing_pose_is_flat_and_balanced(worlds: dict[int, World], wearer_id: int) -> None:
    world = worlds[wearer_id]
    q = standing_pose(world.robot, knee=0.10)
    world.reset(q)
    d = world.data
    np.testing.assert_array_equal(q[3:7], [1, 0, 0, 0])
    for side in "lr":
        hip_aa, hip_fe, knee, ankle = (q[world.model.joint(f"{side}_{j}").qposadr[0]]
                                       for j in ("hip_aa", "hip_fe", "knee", "ankle"))  # fmt: skip
        assert (hip_aa, knee) == (0.0, 0.10)
        assert hip_fe + knee + ankle == pytest.approx(0.0, abs=1e-15)
    soles = np.array([d.site_xpos[i] for i in world.sole_sites.values()])
    np.testing.assert_allclose(soles[:, 2], 0.0, atol=1e-9)
    np.testing.assert_allclose(soles[:, 1], [FOOT_Y, -FOOT_Y], atol=1e-9)
    assert soles[0, 0] == pytest.approx(soles[1, 0], abs=1e-12)
    for i in world.sole_sites.values():
        np.testing.assert_allclose(d.site_xmat[i].reshape(3, 3), np.eye(3), atol=1e-9)
    com = d.subtree_com[world.pelvis_body]  # MuJoCo's, independent of coex_ctrl
    assert com[0] == pytest.approx(soles[:, 0].mean(), abs=1e-3)
    assert 0.95 < com[2] < 1.10


def test_standing_pose_rejects_a_knee_out_of_range(worlds: dict[int, World]) -> None:
    with pytest.raises(ValueError, match="knee must be in"):
        standing_pose(worlds[2].robot, knee=2.5)


def test_quiet_stance_contact_is_stable(worlds: dict[int, World]) -> None:
    """2 s of joint PD hold (plus MuJoCo's bias forces) on the heaviest wearer, 142 kg."""
    world = worlds[12]
    m, d = world.model, world.data
    q_ref = standing_pose(world.robot)
    world.reset(q_ref)
    soles0 = np.array([d.site_xpos[i] for i in world.sole_sites.values()])
    kp, kd = 3000.0, 100.0
    for _ in range(round(2.0 / m.opt.timestep)):
        d.ctrl[:] = kp * (q_ref[7:] - d.qpos[7:]) - kd * d.qvel[6:] + d.qfrc_bias[6:]
        mujoco.mj_step(m, d)
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))

    contacts = _foot_contacts(world)
    assert {site: len(ids) for site, ids in contacts.items()} == {"l_sole": 4, "r_sole": 4}
    assert d.ncon == 8  # nothing but the feet touches the floor
    force = np.zeros(6)
    normal = 0.0
    for i in range(d.ncon):
        mujoco.mj_contactForce(m, d, i, force)
        normal += force[0]
    weight = m.body_mass.sum() * -m.opt.gravity[2]
    assert system_mass(world.wearer) == 142.0
    assert normal == pytest.approx(weight, rel=0.02)

    soles = np.array([d.site_xpos[i] for i in world.sole_sites.values()])
    assert np.abs(soles[:, :2] - soles0[:, :2]).max() < 1e-3  # no slip
    assert soles[:, 2].min() > -2e-3  # no sinking
