"""The MJCF models: coex.xml (the exo alone) and scene.xml (exo + floor) of coex_ctrl.models.

These tests hold the numbers documented in docs/model.md: if a number changes in the
XML, change it there and here.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from coex_ctrl.models import EXO_XML as COEX
from coex_ctrl.models import SCENE_XML as SCENE

JOINTS = [
    "l_hip_aa", "l_hip_fe", "l_knee", "l_ankle",
    "r_hip_aa", "r_hip_fe", "r_knee", "r_ankle",
]  # fmt: skip
TORQUE_LIMIT = {"hip_aa": 200.0, "hip_fe": 300.0, "knee": 250.0, "ankle": 200.0}
RANGE = {
    "hip_aa": (-0.35, 0.35),
    "hip_fe": (-1.75, 0.52),
    "knee": (-0.05, 2.0),
    "ankle": (-0.45, 0.60),
}
AXIS = {"hip_aa": (1, 0, 0), "hip_fe": (0, 1, 0), "knee": (0, 1, 0), "ankle": (0, 1, 0)}
# Joint body -> the body holding that joint.
JOINT_BODY = {"hip_aa": "hip_aa", "hip_fe": "thigh", "knee": "shank", "ankle": "foot"}

S = 1800.0 / 1950.0  # 195 cm script wearer -> 1.80 m nominal wearer
THIGH = round(0.570 * S, 4)
SHANK = round(0.430 * S, 4)
HIP_OFFSET = round(0.119 * S, 4)
HALF_HIP_WIDTH = round(0.276 * S / 2, 4)
ANKLE_HEIGHT = 0.060
FOOT_Y = 0.088

SEA = 2.85
# Body masses as written in coex.xml (jointless bodies included).
BODY_MASS = {
    "pelvis": 2 * 1.566,
    "trunk_brace": 5.82,
    "l_sea_hip_aa": SEA,
    "r_sea_hip_aa": SEA,
}
for _s in "lr":
    BODY_MASS |= {
        f"{_s}_hip_aa": 0.957,
        f"{_s}_sea_hip_fe": SEA,
        f"{_s}_sea_knee": SEA,
        f"{_s}_sea_ankle": SEA,
        f"{_s}_thigh": 1.582,
        f"{_s}_shank": 1.096,
        f"{_s}_foot": 0.489,
    }


@pytest.fixture(scope="module")
def coex() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(COEX))


@pytest.fixture(scope="module")
def scene() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(SCENE))


def _forward(m: mujoco.MjModel, qpos: np.ndarray | None = None) -> mujoco.MjData:
    d = mujoco.MjData(m)
    if qpos is not None:
        d.qpos[:] = qpos
    mujoco.mj_forward(m, d)
    return d


def test_both_files_load(coex: mujoco.MjModel, scene: mujoco.MjModel) -> None:
    assert coex.nbody == scene.nbody
    # The exo alone has no floor and no light; the scene adds both.
    assert coex.ngeom == scene.ngeom - 1
    assert coex.nlight == 0
    assert scene.nlight >= 1
    assert mujoco.mj_name2id(scene, mujoco.mjtObj.mjOBJ_GEOM, "floor") >= 0


def test_scene_options(scene: mujoco.MjModel) -> None:
    assert scene.opt.timestep == pytest.approx(0.001)
    assert scene.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert scene.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert scene.opt.impratio == pytest.approx(10.0)
    np.testing.assert_allclose(scene.opt.gravity, [0, 0, -9.81])


@pytest.mark.parametrize("which", ["coex", "scene"])
def test_dimensions_and_total_mass(which: str, request: pytest.FixtureRequest) -> None:
    m = request.getfixturevalue(which)
    assert (m.nq, m.nv, m.nu) == (15, 14, 8)
    total = float(np.sum(m.body_mass))
    assert 39.5 <= total <= 40.5
    assert total == pytest.approx(40.0, abs=1e-9)


def test_joint_order_and_names(coex: mujoco.MjModel) -> None:
    names = [coex.joint(i).name for i in range(coex.njnt)]
    assert names == ["root", *JOINTS]
    assert coex.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert coex.body(coex.jnt_bodyid[0]).name == "pelvis"
    assert all(coex.jnt_type[1:] == mujoco.mjtJoint.mjJNT_HINGE)
    # qpos/qvel addresses follow the joint order (7 + i, 6 + i).
    np.testing.assert_array_equal(coex.jnt_qposadr[1:], 7 + np.arange(8))
    np.testing.assert_array_equal(coex.jnt_dofadr[1:], 6 + np.arange(8))


def test_joint_bodies_axes_ranges(coex: mujoco.MjModel) -> None:
    for name in JOINTS:
        side, kind = name[0], name[2:]
        j = coex.joint(name)
        assert coex.body(j.bodyid[0]).name == f"{side}_{JOINT_BODY[kind]}"
        np.testing.assert_array_equal(j.pos, 0.0)  # the joint sits at its body origin
        np.testing.assert_array_equal(j.axis, AXIS[kind])
        assert coex.jnt_limited[j.id]
        np.testing.assert_allclose(j.range, RANGE[kind])


def test_one_joint_per_body(coex: mujoco.MjModel) -> None:
    assert coex.body_jntnum.max() == 1
    with_joint = {coex.body(i).name for i in range(coex.nbody) if coex.body_jntnum[i] == 1}
    expected = {"pelvis"} | {f"{s}_{b}" for s in "lr" for b in JOINT_BODY.values()}
    assert with_joint == expected


def test_every_body_has_explicit_inertial() -> None:
    root = ET.parse(COEX).getroot()
    assert root.get("model") == "coex"
    compiler = root.find("compiler")
    assert compiler is not None
    assert compiler.get("angle") == "radian"
    assert compiler.get("autolimits") == "true"
    assert root.find("option") is None  # options belong to the scene
    bodies = list(root.iter("body"))
    assert len(bodies) == len(BODY_MASS)
    for body in bodies:
        inertial = body.find("inertial")
        assert inertial is not None, body.get("name")
        assert float(inertial.get("mass")) == pytest.approx(BODY_MASS[body.get("name")])
        assert inertial.get("diaginertia") is not None


def test_body_masses_match_the_xml(coex: mujoco.MjModel) -> None:
    assert coex.body_mass[0] == 0.0
    for name, mass in BODY_MASS.items():
        assert coex.body(name).mass[0] == pytest.approx(mass, abs=1e-12), name
    sea = [f"{s}_sea_{j}" for s in "lr" for j in ("hip_aa", "hip_fe", "knee", "ankle")]
    for name in sea:
        inertia = np.sort(coex.body(name).inertia)
        np.testing.assert_allclose(inertia, [0.003, 0.004, 0.004])
        assert coex.body_jntnum[coex.body(name).id] == 0


def test_pelvis_sea_and_hip_sea_positions(coex: mujoco.MjModel) -> None:
    d = _forward(coex)
    for s, sign in (("l", 1.0), ("r", -1.0)):
        np.testing.assert_allclose(
            d.body(f"{s}_sea_hip_aa").xpos - d.body("pelvis").xpos,
            [0, sign * HALF_HIP_WIDTH, 0],
            atol=1e-12,
        )
        for j in ("hip_fe", "knee", "ankle"):
            np.testing.assert_allclose(
                d.body(f"{s}_sea_{j}").xpos - d.body("pelvis").xpos,
                [-HIP_OFFSET, sign * (FOOT_Y + HIP_OFFSET), 0],
                atol=1e-12,
            )


def test_foot_geoms(coex: mujoco.MjModel) -> None:
    for s in "lr":
        g = coex.geom(f"{s}_foot")
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_BOX
        np.testing.assert_allclose(g.size, [0.125, 0.07, 0.011])
        assert coex.body(g.bodyid[0]).name == f"{s}_foot"
        np.testing.assert_allclose(g.pos, [0, 0, -ANKLE_HEIGHT + 0.011], atol=1e-12)
        assert g.friction[0] == pytest.approx(1.0)
        assert g.condim[0] == 3
        np.testing.assert_allclose(g.solref, [0.004, 1.0])


def test_sites(coex: mujoco.MjModel) -> None:
    for name in ("l_sole", "r_sole", "torso"):
        assert mujoco.mj_name2id(coex, mujoco.mjtObj.mjOBJ_SITE, name) >= 0
    assert coex.body(coex.site("torso").bodyid[0]).name == "pelvis"
    np.testing.assert_array_equal(coex.site("torso").pos, 0.0)
    d = _forward(coex)
    for s, sign in (("l", 1.0), ("r", -1.0)):
        assert coex.body(coex.site(f"{s}_sole").bodyid[0]).name == f"{s}_foot"
        pos = d.site(f"{s}_sole").xpos
        assert pos[1] == pytest.approx(sign * FOOT_Y, abs=1e-12)
        assert pos[0] == pytest.approx(0.0, abs=1e-12)


def test_actuators(coex: mujoco.MjModel) -> None:
    assert [coex.actuator(i).name for i in range(coex.nu)] == JOINTS
    for i, name in enumerate(JOINTS):
        a = coex.actuator(i)
        assert coex.joint(a.trnid[0]).name == name
        assert a.gear[0] == 1.0
        assert coex.actuator_ctrllimited[i]
        limit = TORQUE_LIMIT[name[2:]]
        np.testing.assert_allclose(a.ctrlrange, [-limit, limit])


def test_armature_and_damping(coex: mujoco.MjModel) -> None:
    np.testing.assert_array_equal(coex.dof_armature[:6], 0.0)
    np.testing.assert_allclose(coex.dof_armature[6:], 0.05)
    np.testing.assert_array_equal(coex.dof_damping, 0.0)


def test_collision_bits(scene: mujoco.MjModel) -> None:
    floor = scene.geom("floor")
    assert (floor.contype[0], floor.conaffinity[0]) == (1, 3)
    for i in range(scene.ngeom):
        g = scene.geom(i)
        if g.name == "floor":
            continue
        bits = (g.contype[0], g.conaffinity[0])
        if g.name in ("l_foot", "r_foot"):
            assert bits == (1, 0)
        elif bits != (0, 0):  # (0, 0): visual only
            assert bits == (2, 0), g.name
        else:
            assert g.group[0] == 1, g.name


def test_standing_pose_is_flat_on_the_floor(scene: mujoco.MjModel) -> None:
    np.testing.assert_allclose(scene.qpos0[:3], [0, 0, THIGH + SHANK + ANKLE_HEIGHT])
    np.testing.assert_array_equal(scene.qpos0[3:7], [1, 0, 0, 0])
    np.testing.assert_array_equal(scene.qpos0[7:], 0.0)
    d = _forward(scene, scene.qpos0)
    for s in "lr":
        assert d.site(f"{s}_sole").xpos[2] == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(d.site(f"{s}_sole").xmat.reshape(3, 3), np.eye(3), atol=1e-12)
    # Both soles rest on the floor: 4 corner contacts each, no other geom touches.
    touching = {scene.geom(c.geom[1]).name for c in d.contact[: d.ncon]} | {
        scene.geom(c.geom[0]).name for c in d.contact[: d.ncon]
    }
    assert touching == {"floor", "l_foot", "r_foot"}
    assert d.ncon == 8
    for c in d.contact[: d.ncon]:
        np.testing.assert_allclose(c.solref, [0.004, 1.0])  # the foot has priority


def test_two_seconds_without_control_stay_finite(scene: mujoco.MjModel) -> None:
    d = mujoco.MjData(scene)
    mujoco.mj_step(scene, d, nstep=2000)
    assert np.all(np.isfinite(d.qpos))
    assert np.all(np.isfinite(d.qvel))
    assert d.qpos[2] > 0.0  # it collapses, but the floor holds it


def _pin_q(q: np.ndarray) -> np.ndarray:
    """MuJoCo qpos (quaternion w x y z) -> Pinocchio q (quaternion x y z w)."""
    return np.concatenate([q[0:3], q[4:7], q[3:4], q[7:]])


def test_pinocchio_reads_the_same_model(coex: mujoco.MjModel) -> None:
    pin = pytest.importorskip("pinocchio")
    pm = pin.buildModelFromMJCF(str(COEX))
    assert (pm.nq, pm.nv) == (15, 14)
    assert list(pm.names)[2:] == JOINTS
    assert pin.computeTotalMass(pm) == pytest.approx(float(np.sum(coex.body_mass)), abs=1e-9)
    np.testing.assert_allclose(pm.armature, coex.dof_armature)

    # Same kinematics and the same mass matrix at a random configuration.
    rng = np.random.default_rng(7)
    q = coex.qpos0.copy()
    q[:3] += rng.uniform(-0.2, 0.2, 3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = rng.uniform(-0.3, 0.3, 8)
    d = _forward(coex, q)
    pd = pm.createData()
    pin.framesForwardKinematics(pm, pd, _pin_q(q))
    for site in ("l_sole", "r_sole", "torso"):
        f = pd.oMf[pm.getFrameId(site)]
        np.testing.assert_allclose(f.translation, d.site(site).xpos, atol=1e-12)
        np.testing.assert_allclose(f.rotation, d.site(site).xmat.reshape(3, 3), atol=1e-12)
    M_mj = np.zeros((coex.nv, coex.nv))
    mujoco.mj_fullM(coex, d, M_mj)
    T = np.eye(coex.nv)
    T[:3, :3] = d.body("pelvis").xmat.reshape(3, 3)
    M_pin = pin.crba(pm, pd, _pin_q(q))
    M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
    np.testing.assert_allclose(M_pin, T.T @ M_mj @ T, atol=1e-12)
