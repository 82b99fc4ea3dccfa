"""The MuJoCo world: the exo with its wearer, on a floor, and a standing pose to start from.

:func:`build_world` loads ``scene.xml`` (:mod:`coex_ctrl.models`) through
:func:`coex_ctrl.wearer.coupled_spec`. The scene includes ``coex.xml``, so one spec holds
the exo (adjusted to the wearer), the wearer's segments and the scene (floor, light,
visual settings, ``<option>``: ``implicitfast``, elliptic cones, impratio 10); nothing of
the scene is restated here, and the configured timestep and floor friction are set on
that spec before compiling.

Frames and units: world z up, x forward, y left, floor at z = 0; SI units, radians.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.optimize import brentq

from coex_ctrl import kinematics
from coex_ctrl.model import RobotModel
from coex_ctrl.models import SCENE_XML
from coex_ctrl.wearer import SIDES, Wearer, coupled_spec, nominal_wearer

__all__ = [
    "SOLE_SITES",
    "World",
    "WorldConfig",
    "build_world",
    "robot_body_names",
    "robot_motor_joints",
    "standing_pose",
]

SOLE_SITES = ("l_sole", "r_sole")
FRICTION_RANGE = (0.05, 3.0)
TIMESTEP_RANGE = (1e-4, 5e-3)  # s
THIGH_BRACKET = (-0.5, 0.5)  # rad, where standing_pose looks for the hip F/E angle


@dataclass(frozen=True)
class WorldConfig:
    """Settings of the simulated world.

    Attributes:
        floor_friction: sliding friction coefficient between the soles and the floor, in
            [0.05, 3].
        timestep: simulation step, s, in [1e-4, 5e-3]. The feet's contact time constant is
            4 ms (``coex.xml``), so steps above 2 ms soften the contact.

    Raises:
        ValueError: a field out of its range, naming the field and the range.
    """

    floor_friction: float = 1.0
    timestep: float = 0.001

    def __post_init__(self) -> None:
        for name, (low, high) in (
            ("floor_friction", FRICTION_RANGE),
            ("timestep", TIMESTEP_RANGE),
        ):
            value = getattr(self, name)
            if not low <= value <= high:
                raise ValueError(f"WorldConfig {name} must be in [{low}, {high}]; got {value}")


@dataclass(frozen=True, eq=False)
class World:
    """A compiled world and the ids the simulator uses.

    Attributes:
        model, data: MuJoCo's model and its (mutable) state.
        wearer, config: what it was built from.
        pelvis_body: body id of ``pelvis`` (the floating base; pushes land on it).
        foot_geoms: sole site name -> geom id of that foot's box (``l_sole`` -> ``l_foot``).
        sole_sites: sole site name -> site id.
        floor_geom: geom id of the floor.
        foot_half_size: (2,) half length (x) and half width (y) of the foot box, m.
        body_names: name of every body, by body id (0 is the world).
        robot: the controller's model of this same system (the floor is ignored).
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    wearer: Wearer
    config: WorldConfig
    pelvis_body: int
    foot_geoms: dict[str, int]
    sole_sites: dict[str, int]
    floor_geom: int
    foot_half_size: np.ndarray
    body_names: list[str]
    robot: RobotModel

    def reset(self, q: np.ndarray) -> None:
        """Reset to rest at configuration ``q`` (qpos layout) and run a forward pass.

        Everything else starts from MuJoCo's reset (``mj_resetData``): zero velocity,
        control, applied forces and time.
        """
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = q
        mujoco.mj_forward(self.model, self.data)


def build_world(
    wearer: Wearer,
    config: WorldConfig = WorldConfig(),
    upper_body_shift: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> World:
    """The exo with ``wearer`` on the floor of ``scene.xml`` (the wearer's upper body
    moved by ``upper_body_shift``, m, pelvis axes: :func:`coex_ctrl.wearer.coupled_spec`).

    The friction is set on the floor *and* on both foot geoms: the feet have
    ``priority="1"`` in ``coex.xml``, so a foot-floor contact takes the foot's friction.
    """
    spec = coupled_spec(wearer, SCENE_XML, upper_body_shift=upper_body_shift)
    spec.option.timestep = config.timestep
    for name in ("floor", *(f"{side}_foot" for side in SIDES)):
        geom = spec.geom(name)
        geom.friction = [config.floor_friction, *geom.friction[1:]]
    model = spec.compile()

    def geom_id(name: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)

    foot_geoms = {site: geom_id(f"{site[0]}_foot") for site in SOLE_SITES}
    return World(
        model=model,
        data=mujoco.MjData(model),
        wearer=wearer,
        config=config,
        pelvis_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "pelvis"),
        foot_geoms=foot_geoms,
        sole_sites={s: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in SOLE_SITES},
        floor_geom=geom_id("floor"),
        foot_half_size=np.array(model.geom_size[foot_geoms["l_sole"], :2]),
        body_names=[
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(model.nbody)
        ],
        robot=RobotModel.from_mujoco(model),
    )


@functools.cache
@functools.cache
def _nominal_world() -> mujoco.MjModel:
    return coupled_spec(nominal_wearer(), SCENE_XML).compile()


def robot_body_names() -> tuple[str, ...]:
    """The bodies of the simulated exo and wearer, which a push may name: the same for
    every wearer (the wearer's segments are welded to the same exo links whatever their
    size), MuJoCo's world body left out."""
    model = _nominal_world()
    names = (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(model.nbody))
    return tuple(name for name in names if name != "world")


def robot_motor_joints() -> tuple[str, ...]:
    """The joints the motors drive, which a joint fault may name (every wearer's), in
    the motors' order."""
    m = _nominal_world()
    return tuple(
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, m.actuator_trnid[a, 0]) for a in range(m.nu)
    )


def standing_pose(robot: RobotModel, knee: float = 0.10) -> np.ndarray:
    """A quiet double-stance configuration with the CoM over the middle of the feet.

    Both legs take the same angles: hip A/A 0, knee flexed by ``knee``, hip F/E ``θ`` and
    ankle ``-(θ + knee)``. All three sagittal joints turn about +y, so a foot's pitch is
    hip F/E + knee + ankle (hip extension, knee flexion and plantarflexion positive,
    docs/model.md) and this sum being 0 keeps the feet flat. ``θ`` is the root
    (``brentq`` in ±0.5 rad) of ``com_x - sole_midpoint_x`` with the whole-system CoM of
    ``kinematics.compute``. The pelvis is upright (identity quaternion) and placed so the
    sole centres are at (0, ±0.088, 0): soles flat on the floor, feet side by side.

    Args:
        robot: the model (exo with its wearer, or the exo alone).
        knee: knee flexion, rad, inside the knee's range.

    Returns:
        (nq,) configuration in MuJoCo's qpos layout.

    Raises:
        ValueError: ``knee`` outside the knee range, no hip angle in the bracket puts the
            CoM over the feet, or the resulting angles leave the joint ranges.
    """
    column = {name: 7 + i for i, name in enumerate(robot.joint_names)}
    k = column["l_knee"] - 7
    if not robot.q_lower[k] <= knee <= robot.q_upper[k]:
        raise ValueError(
            f"knee must be in [{robot.q_lower[k]}, {robot.q_upper[k]}] rad; got {knee}"
        )
    zero_v = np.zeros(robot.nv)

    def pose(theta: float) -> tuple[np.ndarray, kinematics.Kinematics]:
        q = np.zeros(robot.nq)  # hip A/A 0
        q[3] = 1.0
        for side in SIDES:
            q[column[f"{side}_hip_fe"]] = theta
            q[column[f"{side}_knee"]] = knee
            q[column[f"{side}_ankle"]] = -(theta + knee)
        return q, kinematics.compute(robot, q, zero_v, frames=list(SOLE_SITES))

    def offset(theta: float) -> float:
        _, kin = pose(theta)
        return kin.com[0] - (kin.pos["l_sole"][0] + kin.pos["r_sole"][0]) / 2

    low, high = THIGH_BRACKET
    if offset(low) * offset(high) > 0:
        raise ValueError(
            f"no hip F/E angle in [{low}, {high}] rad puts the CoM over the feet at knee {knee}"
        )
    theta = brentq(offset, low, high, xtol=1e-14)
    q, kin = pose(theta)
    q[0:3] -= (kin.pos["l_sole"] + kin.pos["r_sole"]) / 2
    joints = q[7:]
    if np.any(joints < robot.q_lower) or np.any(joints > robot.q_upper):
        raise ValueError(
            f"standing pose joint angles {joints.round(4).tolist()} leave the joint ranges"
        )
    return q
