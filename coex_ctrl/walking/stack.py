"""The walking stack: from the phase and the references to the task levels.

Level 0, physics, is :mod:`coex_ctrl.wbc`'s (with the soles' sideways spacing left free in
double support, :func:`coex_ctrl.wbc.stance_rows`). Below it, highest first:

1. **feet**: the swing sole's x, y, z and pitch (its yaw is the stance foot's: no hip
   yaw), a released sole's motion damped out (along x and z, in roll and pitch), a lost
   one brought down; in single support
   the torso's pitch upright too;
2. **CoM** (ZIF, BAC) or centroidal momentum rate (CMC), with the torso's pitch in double
   support: the torso's pitch shares a level with what moves the CoM
   (docs/experiments/001-torso-pitch-level.md);
3. **sole roll**, level, of the swing sole and of a lost one: above the CoM it took the
   freedom the CoM's lateral acceleration needs (docs/experiments/018-stack-level-order.md);
4. **torso roll** upright, damped, below the CoM so that it gives;
5. **posture** (CMC's angular-momentum damping just above it); 6. **contact wrenches**.

Lateral balance: the legs are rigid in the frontal plane and with flat soles the step
width is the hip A/A spacing (docs/PROTOCOL.md), so the CoM moves sideways only through
pelvis roll: about the stance hip in single support, and in double support by the
first-order roll that the soles' spacing slack leaves (docs/experiments/020-lateral-sway.md).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from coex_ctrl.feedback import CentroidalCommand
from coex_ctrl.gains import Gains
from coex_ctrl.tasks import FramePoseTask, PostureTask, WrenchRegularizationTask
from coex_ctrl.wbc import TaskLevel

from .phases import SOLE

__all__ = ["RELEASE_AXES", "SWING_AXES", "WalkingTasks", "walking_levels"]

# The swing sole's rows: no hip yaw, and its roll on a level of its own below the CoM.
SWING_AXES = ("x", "y", "z", "pitch")
# A released sole that still carries load: the rows a held pair of flat soles keeps. Its
# sideways distance from the stance sole (blocked at second order only) and its yaw
# (blocked entirely) are what :func:`coex_ctrl.wbc.stance_rows` leaves out; damping them
# too asked the nearly singular rows for motion, and the CoM level gave way at every
# liftoff (docs/experiments/032-liftoff-and-leg-momentum.md).
RELEASE_AXES = ("x", "z", "roll", "pitch")


class WalkingTasks:
    """The task objects of the walking stack, made once and re-aimed every tick.

    Args:
        q_posture: (nv - 6,) joint posture, rad.
        heading: (3, 3) the walk's heading (world <- heading frame, a rotation about z).
        gains: the shared stack gains.
        kp_swing, kd_swing: the swing sole's gains, 1/s², 1/s.
    """

    def __init__(
        self,
        q_posture: np.ndarray,
        heading: np.ndarray,
        gains: Gains,
        kp_swing: float,
        kd_swing: float,
    ) -> None:
        self.swing = FramePoseTask(
            "l_sole",
            kp_position=kp_swing,
            kd_position=kd_swing,
            kp_orientation=kp_swing,
            kd_orientation=kd_swing,
            axes=SWING_AXES,
            rotation=heading,
        )
        # The roll of the swing sole, and of a stance sole its sensor lost, kept level.
        self.sole_roll = {
            f: FramePoseTask(
                f,
                kp_orientation=kp_swing,
                kd_orientation=kd_swing,
                axes=("roll",),
                rotation=heading,
            )
            for f in SOLE.values()
        }
        # A sole out of the physics level but not swinging (being released before liftoff,
        # or lost by its sensor) has its motion damped out.
        self.release = {
            f: FramePoseTask(f, kp_position=0.0, kp_orientation=0.0) for f in SOLE.values()
        }
        # The torso upright: its pitch and its roll on different levels (walking_levels).
        self.torso_pitch, self.torso_roll = (
            FramePoseTask(
                "torso",
                kp_orientation=gains.kp_torso,
                kd_orientation=gains.kd_torso,
                axes=(axis,),
                rotation=heading,
            )
            for axis in ("pitch", "roll")
        )
        self.posture = PostureTask(np.asarray(q_posture, float), gains.kp_posture, gains.kd_posture)
        self.wrenches = WrenchRegularizationTask()


@dataclass(frozen=True)
class Support:
    """The phase machine's answer at one tick, as the stack needs it.

    Attributes:
        swinging: the frame of the sole in the air, or None.
        released: sole frame -> whether it is held where it is (it still carries load,
            or awaits its planned liftoff) rather than brought down (lost by its sensor),
            for each sole out of the physics level that is not swinging.
        swing: the swing sole's (position, velocity, acceleration) reference, world,
            m, m/s, m/s², or None.
    """

    swinging: str | None
    released: dict[str, bool]
    swing: tuple[np.ndarray, np.ndarray, np.ndarray] | None


def walking_levels(
    tasks: WalkingTasks,
    support: Support,
    centroidal: CentroidalCommand,
    descent_speed: float,
    torso_damping: float,
) -> list[TaskLevel]:
    """The task levels below physics for one tick, highest first (module docstring).

    Args:
        tasks: the stack's tasks; their references are set here.
        support: which soles swing or are released, and the swing reference.
        centroidal: the feedback's CoM (or momentum) levels.
        descent_speed: how fast a lost sole is brought down, m/s.
        torso_damping: damping of the torso-roll level.
    """
    levels: list[TaskLevel] = []
    feet = []
    rolls = [tasks.sole_roll[support.swinging]] if support.swinging else []
    for f, held in support.released.items():
        task = tasks.release[f]
        if not held:  # lost by its sensor: brought straight down, level
            task.velocity = np.array([0.0, 0.0, -descent_speed, 0.0, 0.0, 0.0])
            task.axes = SWING_AXES
            rolls.append(tasks.sole_roll[f])
        else:  # its motion damped out, on the rows a held sole keeps
            task.velocity = np.zeros(6)
            task.axes = RELEASE_AXES
        feet.append(task)
    if support.swing is not None:
        pos, vel, acc = support.swing
        tasks.swing.frame = support.swinging
        tasks.swing.position = pos
        tasks.swing.velocity = np.concatenate((vel, np.zeros(3)))
        tasks.swing.acceleration = np.concatenate((acc, np.zeros(3)))
        feet.append(tasks.swing)
        feet.append(tasks.torso_pitch)  # in single support, above the CoM
    if feet:
        levels.append(TaskLevel("feet", feet))
    com_level, *below_com = centroidal.levels
    if support.swinging is None:
        com_level = replace(com_level, tasks=[*com_level.tasks, tasks.torso_pitch])
    levels.append(com_level)
    levels += below_com
    if rolls:
        levels.append(TaskLevel("sole_roll", rolls))
    levels.append(TaskLevel("torso_roll", [tasks.torso_roll], damping=torso_damping))
    levels += centroidal.lower_levels
    levels.append(TaskLevel("posture", [tasks.posture]))
    levels.append(TaskLevel("wrenches", [tasks.wrenches]))
    return levels
