"""coex_ctrl.wearer: the study wearers, de Leva segments, the exo adjusted and coupled to a wearer.

The de Leva fractions below are typed from docs/PROTOCOL.md, independently of
coex_ctrl/models/de_leva_male.toml, so a typo in either shows up here.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from coex_ctrl.model import RobotModel
from coex_ctrl.models import EXO_XML
from coex_ctrl.wearer import (
    UPPER_BODY,
    Wearer,
    coupled_spec,
    nominal_wearer,
    segments,
    standing_layout,
    study_wearer,
    study_wearers,
    system_mass,
    write_coupled_mjcf,
)

# PROTOCOL.md, "The wearers": id -> (mass kg, height m, breadth m).
STUDY = {
    1: (89, 1.87, 0.50), 2: (66, 1.81, 0.46), 3: (70, 1.70, 0.47), 4: (80, 1.70, 0.49),
    5: (87, 1.77, 0.50), 6: (75, 1.75, 0.47), 7: (80, 1.72, 0.49), 8: (81, 1.83, 0.49),
    9: (95, 1.83, 0.51), 10: (91, 1.80, 0.51), 11: (102, 1.85, 0.53), 12: (102, 1.90, 0.52),
}  # fmt: skip
# PROTOCOL.md, de Leva (1996) male: mass fraction, CoM fraction, r_sag, r_trans, r_long, L mm.
DE_LEVA = {
    "thigh": (0.1416, 0.4095, 0.329, 0.329, 0.149, 422.2),
    "shank": (0.0433, 0.4459, 0.255, 0.249, 0.103, 434.0),
    "foot": (0.0137, 0.4415, 0.257, 0.245, 0.124, 258.1),
    "lower_trunk": (0.1117, 0.6115, 0.615, 0.551, 0.587, 145.7),
    "middle_trunk": (0.1633, 0.4502, 0.482, 0.383, 0.468, 215.5),
    "upper_trunk": (0.1596, 0.2999, 0.716, 0.454, 0.659, 170.7),
    "head": (0.0694, 0.5976, 0.362, 0.376, 0.312, 203.3),
    "upper_arm": (0.0271, 0.5772, 0.285, 0.269, 0.158, 281.7),
    "forearm": (0.0162, 0.4574, 0.276, 0.265, 0.121, 268.9),
    "hand": (0.0061, 0.7900, 0.628, 0.513, 0.401, 86.2),
}
UPPER_BODY_FRACTION = 0.1633 + 0.1596 + 0.0694 + 2 * (0.0271 + 0.0162 + 0.0061)
WEARER_FRACTION = {
    **{f"{s}_{seg}_wearer": DE_LEVA[seg][0] for s in "lr" for seg in ("thigh", "shank", "foot")},
    "lower_trunk_wearer": 0.1117,
    "upper_body_wearer": UPPER_BODY_FRACTION,
}
JOINTS = [
    "l_hip_aa", "l_hip_fe", "l_knee", "l_ankle",
    "r_hip_aa", "r_hip_fe", "r_knee", "r_ankle",
]  # fmt: skip
THIGH, SHANK, ANKLE_HEIGHT = 0.5262, 0.3969, 0.060  # coex.xml at 1.80 m


def _names(m: mujoco.MjModel, obj: mujoco.mjtObj, n: int) -> list[str]:
    return [mujoco.mj_id2name(m, obj, i) for i in range(n)]


def _body_mass(m: mujoco.MjModel, name: str) -> float:
    return float(m.body_mass[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)])


@pytest.fixture(scope="module")
def models() -> dict[int, mujoco.MjModel]:
    return {i: coupled_spec(w).compile() for i, w in study_wearers().items()}


# ----------------------------------------------------------------- the wearers


def test_study_wearers_are_the_protocol_table() -> None:
    wearers = study_wearers()
    assert sorted(wearers) == list(range(1, 13))
    for i, (mass, height, breadth) in STUDY.items():
        assert wearers[i] == Wearer(mass, height, breadth, i)
        assert study_wearer(i) == wearers[i]
    assert nominal_wearer() == Wearer(80.0, 1.75, 0.49)


def test_wearer_validation_names_field_and_range() -> None:
    with pytest.raises(ValueError, match=r"mass must be in \[30.0, 200.0\] kg; got 20"):
        Wearer(20.0, 1.8, 0.5)
    with pytest.raises(ValueError, match=r"height must be in \[1.2, 2.2\] m; got 2.5"):
        Wearer(80.0, 2.5, 0.5)
    with pytest.raises(ValueError, match=r"breadth must be in"):
        Wearer(80.0, 1.8, 0.1)
    with pytest.raises(ValueError, match=r"valid ids are \[1, 2, .*, 12\]"):
        study_wearer(13)


def test_segments_scale_de_leva() -> None:
    w = Wearer(90.0, 1.90, 0.5)
    seg = segments(w)
    assert set(seg) == set(DE_LEVA)
    for name, (mass, com, r_sag, r_trans, r_long, length_mm) in DE_LEVA.items():
        s = seg[name]
        length = length_mm / 1000 * 1.90 / 1.741
        assert s.mass == pytest.approx(90.0 * mass, rel=1e-12)
        assert s.length == pytest.approx(length, rel=1e-12)
        assert s.com_fraction == com
        expected = 90.0 * mass * (np.array([r_sag, r_trans, r_long]) * length) ** 2
        np.testing.assert_allclose(s.inertia, expected, rtol=1e-12)
    total = sum(s.mass * (2 if n in ("thigh", "shank", "foot", "upper_arm", "forearm", "hand")
                          else 1) for n, s in seg.items())  # fmt: skip
    assert total == pytest.approx(90.0, abs=1e-9)


# ------------------------------------------------------------- coupled masses


def test_every_study_model_has_the_system_and_segment_masses(
    models: dict[int, mujoco.MjModel],
) -> None:
    for i, m in models.items():
        w = study_wearer(i)
        assert m.body_mass.sum() == pytest.approx(system_mass(w), abs=1e-9)
        assert system_mass(w) == 40.0 + STUDY[i][0]
        for body, fraction in WEARER_FRACTION.items():
            assert _body_mass(m, body) == pytest.approx(fraction * w.mass, rel=1e-12), body
        assert bytes(m.names).split(b"\0", 1)[0].decode() == f"coex_wearer_{i}"


def test_segment_inertial_axes_and_positions(models: dict[int, mujoco.MjModel]) -> None:
    """Sagittal radius -> x, transverse -> y, longitudinal -> z; the foot's long axis is x."""
    m = models[12]
    w = study_wearer(12)
    seg = segments(w)
    k = w.height / 1.80

    def body(name: str) -> int:
        return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)

    def principal(name: str) -> np.ndarray:
        s = seg[name]
        return s.mass * (np.array(s.radii) * s.length) ** 2

    for name, link in (("thigh", THIGH * k), ("shank", SHANK * k)):
        b = body(f"l_{name}_wearer")
        np.testing.assert_allclose(m.body_inertia[b], principal(name), rtol=1e-12)
        np.testing.assert_allclose(m.body_iquat[b], [1, 0, 0, 0], atol=1e-12)
        np.testing.assert_allclose(m.body_ipos[b], [0, 0, -DE_LEVA[name][1] * link], atol=1e-12)
    b = body("l_foot_wearer")
    np.testing.assert_allclose(m.body_inertia[b], principal("foot")[::-1], rtol=1e-12)
    np.testing.assert_allclose(m.body_ipos[b], [0, 0, -0.019], atol=1e-12)
    b = body("lower_trunk_wearer")
    np.testing.assert_allclose(m.body_inertia[b], principal("lower_trunk"), rtol=1e-12)
    lower = seg["lower_trunk"]
    np.testing.assert_allclose(
        m.body_ipos[b], [0, 0, (1 - lower.com_fraction) * lower.length], atol=1e-12
    )


def test_upper_body_lump_is_exact() -> None:
    """The lumped upper body has the spatial inertia of its nine segments as separate bodies."""
    w = study_wearer(12)
    spec = coupled_spec(w)
    lumped = RobotModel.from_mujoco(spec.compile())
    hip_height = float(spec.body("pelvis").pos[2])
    spec.delete(spec.body("upper_body_wearer"))
    for name in UPPER_BODY:
        p = standing_layout(w, hip_height)[name]
        b = spec.body("pelvis").add_body(name=name)
        b.explicitinertial = True
        b.mass, b.ipos, b.inertia = p.segment.mass, p.com, p.segment.inertia
    separate = RobotModel.from_mujoco(spec.compile())
    np.testing.assert_allclose(lumped.inertia[0], separate.inertia[0], rtol=0, atol=1e-12)
    assert lumped.total_mass == pytest.approx(separate.total_mass, abs=1e-12)


def test_standing_layout() -> None:
    w = study_wearer(2)
    layout = standing_layout(w, hip_height=0.99)
    seg = segments(w)
    assert set(layout) == {"lower_trunk", *UPPER_BODY}
    np.testing.assert_allclose(layout["lower_trunk"].distal, 0.0, atol=1e-15)  # mid hip
    for below, above in (("lower_trunk", "middle_trunk"), ("middle_trunk", "upper_trunk")):
        np.testing.assert_allclose(layout[below].proximal, layout[above].distal, atol=1e-15)
    np.testing.assert_allclose(layout["head"].proximal, [0, 0, 1.81 - 0.99], atol=1e-15)
    assert layout["head"].distal[2] > layout["upper_trunk"].proximal[2]  # a neck
    arm_y = 0.46 / 2 - seg["upper_arm"].radius
    for side, sign in (("l", 1), ("r", -1)):
        shoulder = layout[f"{side}_upper_arm"].proximal
        np.testing.assert_allclose(shoulder, [0, sign * arm_y, layout["upper_trunk"].proximal[2]])
        np.testing.assert_allclose(
            layout[f"{side}_forearm"].proximal, layout[f"{side}_upper_arm"].distal
        )
        np.testing.assert_allclose(
            layout[f"{side}_hand"].proximal, layout[f"{side}_forearm"].distal
        )


# ---------------------------------------------------------- exo adjustment


@pytest.mark.parametrize("height", [1.70, 1.90])
def test_exo_is_adjusted_to_the_stature(height: float) -> None:
    m = coupled_spec(Wearer(80.0, height, 0.5)).compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    k = height / 1.80
    for s in "lr":
        assert d.site(f"{s}_sole").xpos[2] == pytest.approx(0.0, abs=1e-12)
        assert -m.body(f"{s}_shank").pos[2] == pytest.approx(THIGH * k, abs=1e-12)
        assert -m.body(f"{s}_foot").pos[2] == pytest.approx(SHANK * k, abs=1e-12)
        assert m.body(f"{s}_thigh").ipos[2] == pytest.approx(-THIGH * k / 2, abs=1e-12)
        r = m.geom(f"{s}_thigh").size[0]
        assert m.geom(f"{s}_thigh").size[1] == pytest.approx(THIGH * k / 2, abs=1e-12)
        transverse = 1.582 * (3 * r**2 + (THIGH * k) ** 2) / 12
        np.testing.assert_allclose(m.body(f"{s}_thigh").inertia[:2], transverse, rtol=1e-12)
    assert m.body("pelvis").pos[2] == pytest.approx((THIGH + SHANK) * k + ANKLE_HEIGHT, abs=1e-12)


def test_geoms_collide_with_the_floor_only_and_the_wearer_foot_with_nothing(
    models: dict[int, mujoco.MjModel],
) -> None:
    m = models[2]
    wearer_geoms = [g for g in range(m.ngeom) if "wearer" in (m.geom(g).name or "")]
    assert len(wearer_geoms) == 2 * 3 + 1 + 2 + 1 + 6  # legs, lower trunk, trunk, head, arms
    for g in wearer_geoms:
        expected = (0, 0) if "foot" in m.geom(g).name else (2, 0)
        assert (m.geom_contype[g], m.geom_conaffinity[g]) == expected, m.geom(g).name
        assert m.geom_group[g] == 1


# --------------------------------------------------------- the written MJCF


@pytest.mark.parametrize("wearer_id", [2, 12])
def test_written_mjcf_loads_in_mujoco_robotmodel_and_pinocchio(
    tmp_path: Path, wearer_id: int
) -> None:
    w = study_wearer(wearer_id)
    path = write_coupled_mjcf(w, tmp_path / f"coex_wearer_{wearer_id}.xml")
    m = mujoco.MjModel.from_xml_path(str(path))
    robot = RobotModel.from_mjcf(path)
    pm = pin.buildModelFromMJCF(str(path))
    exo = mujoco.MjModel.from_xml_path(str(EXO_XML))

    assert m.nv == robot.nv == pm.nv == 14
    assert m.body_mass.sum() == pytest.approx(system_mass(w), abs=1e-9)
    assert robot.total_mass == pytest.approx(system_mass(w), abs=1e-9)
    assert pin.computeTotalMass(pm) == pytest.approx(system_mass(w), abs=1e-9)
    exo_joints = _names(exo, mujoco.mjtObj.mjOBJ_JOINT, exo.njnt)
    assert _names(m, mujoco.mjtObj.mjOBJ_JOINT, m.njnt) == exo_joints
    assert robot.joint_names == JOINTS == exo_joints[1:]
    assert [n for n in pm.names if n in JOINTS] == JOINTS

    # Same mass matrix in Pinocchio and MuJoCo (base upright, so the velocity conventions
    # coincide): the wearer's inertias are read the same way by both.
    rng = np.random.default_rng(3)
    q = m.qpos0.copy()
    q[7:] = rng.uniform(m.jnt_range[1:, 0], m.jnt_range[1:, 1])
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    M_mj = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M_mj)
    q_pin = np.concatenate([q[0:3], q[4:7], q[3:4], q[7:]])
    M_pin = pin.crba(pm, pm.createData(), q_pin)
    np.testing.assert_allclose(np.triu(M_pin), np.triu(M_mj), atol=1e-9)
