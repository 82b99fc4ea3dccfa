"""What the exoskeleton's sensors measure, read from MuJoCo into a controller ``State``.

Joint encoders and the pelvis IMU give ``q`` and ``v`` (converted to the controller's
velocity convention, :mod:`sim.convention`). Under each sole a 6-axis force/torque sensor
measures the ground reaction wrench: here the sum of MuJoCo's contact forces between the
floor and that foot, expressed in the sole site frame about the sole centre. The CoP of a
foot and the total ZMP follow from those wrenches, as they would on the robot.

Optional noise (Gaussian, seeded) and a delay of whole control ticks are off by default.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from coex_ctrl.interface import FootSensor, State
from coex_ctrl.spatial import cross
from sim.convention import v_from_qvel

__all__ = ["ContactReading", "SensorConfig", "Sensors", "foot_contacts", "zmp_on_ground"]


@dataclass(frozen=True)
class SensorConfig:
    """Sensor options.

    Attributes:
        contact_threshold: normal force above which a foot is in contact, N.
        noise_q: standard deviation of joint-angle noise, rad (base pose exact).
        noise_v: standard deviation of generalized-velocity noise, m/s or rad/s.
        noise_force: standard deviation of foot force noise, N (torques: this times 0.1 m).
        delay_ticks: the controller sees the state of this many ticks ago.
        seed: seed of the noise generator.
    """

    contact_threshold: float = 10.0
    noise_q: float = 0.0
    noise_v: float = 0.0
    noise_force: float = 0.0
    delay_ticks: int = 0
    seed: int = 0


@dataclass(frozen=True)
class ContactReading:
    """Ground reaction on one foot from MuJoCo's contacts (exact, before sensor noise).

    Attributes:
        force_world: (3,) total force of the ground on the foot, world axes, N.
        wrench_sole: (6,) ``[force; torque]`` in the sole frame about the sole centre.
        n_points: number of active contact points.
    """

    force_world: np.ndarray
    wrench_sole: np.ndarray
    n_points: int


def foot_contacts(
    m: mujoco.MjModel, d: mujoco.MjData, foot_geoms: dict[str, int], sole_sites: dict[str, int]
) -> dict[str, ContactReading]:
    """Sum each foot's contact forces with anything (the floor) into a sole-frame wrench.

    ``mj_contactForce`` gives the force in the contact frame whose first axis is the
    normal pointing from geom1 to geom2; that force acts on geom2 (and its opposite on
    geom1).
    """
    geom_to_foot = {g: name for name, g in foot_geoms.items()}
    ids: dict[str, list[int]] = {name: [] for name in foot_geoms}
    signs: dict[str, list[float]] = {name: [] for name in foot_geoms}
    contact = d.contact  # one view of MuJoCo's contact array (each access builds one)
    for i, (g1, g2) in enumerate(zip(contact.geom1.tolist(), contact.geom2.tolist(), strict=True)):
        if g2 in geom_to_foot:  # the force acts on geom2
            ids[geom_to_foot[g2]].append(i)
            signs[geom_to_foot[g2]].append(1.0)
        elif g1 in geom_to_foot:  # its opposite on geom1
            ids[geom_to_foot[g1]].append(i)
            signs[geom_to_foot[g1]].append(-1.0)
    local, out = np.zeros(6), {}
    for name in foot_geoms:
        f_local = np.empty((len(ids[name]), 3))
        for k, i in enumerate(ids[name]):
            mujoco.mj_contactForce(m, d, i, local)
            f_local[k] = local[:3]
        site = sole_sites[name]
        force, wrench = _sole_wrench(
            np.array(signs[name]),
            contact.frame[ids[name]].reshape(-1, 3, 3),
            f_local,
            contact.pos[ids[name]],
            d.site_xpos[site],
            d.site_xmat[site].reshape(3, 3),
        )
        out[name] = ContactReading(force, wrench, len(ids[name]))
    return out


@njit(cache=True)
def _sole_wrench(
    sign: np.ndarray,
    frame: np.ndarray,
    f_local: np.ndarray,
    pos: np.ndarray,
    origin: np.ndarray,
    R: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The world force and the sole-frame wrench ``[force; torque]`` about ``origin`` of
    contact forces ``sign_k frame_kᵀ f_local_k`` (contact frames: rows the normal and
    tangents, world axes) applied at ``pos_k``; R: sole axes in world."""
    force, torque = np.zeros(3), np.zeros(3)
    for k in range(len(sign)):
        f_world = sign[k] * (frame[k].T @ f_local[k])
        force += f_world
        torque += cross(pos[k] - origin, f_world)
    return force, np.concatenate((R.T @ force, R.T @ torque))


def zmp_on_ground(
    forces: list[np.ndarray], torques_about_origin: list[np.ndarray], ground_z: float = 0.0
) -> np.ndarray:
    """ZMP of a set of wrenches on the plane ``z = ground_z``, world coordinates.

    Args:
        forces: world forces, N. torques_about_origin: their torques about the world
            origin, N m.

    Returns:
        (3,) the point on the plane about which the horizontal torque vanishes; NaN when
        the total normal force is not positive.
    """
    F = np.sum(forces, axis=0)
    tau = np.sum(torques_about_origin, axis=0)
    if F[2] <= 1e-9:
        return np.full(3, np.nan)
    # Torque about p = (x, y, h): tau - p x F; its x and y components vanish at the ZMP.
    x = (-tau[1] + ground_z * F[0]) / F[2]
    y = (tau[0] + ground_z * F[1]) / F[2]
    return np.array([x, y, ground_z])


class Sensors:
    """Builds the controller's :class:`State` from MuJoCo every control tick."""

    def __init__(
        self,
        m: mujoco.MjModel,
        foot_geoms: dict[str, int],
        sole_sites: dict[str, int],
        config: SensorConfig | None = None,
    ) -> None:
        self.m = m
        self.foot_geoms = dict(foot_geoms)
        self.sole_sites = dict(sole_sites)
        self.config = config or SensorConfig()
        self._rng = np.random.default_rng(self.config.seed)
        self._buffer: deque[State] = deque(maxlen=self.config.delay_ticks + 1)
        self.last_contacts: dict[str, ContactReading] = {}

    def read(self, d: mujoco.MjData) -> State:
        """The (possibly delayed and noisy) state; ``last_contacts`` keeps the exact readings."""
        cfg = self.config
        contacts = foot_contacts(self.m, d, self.foot_geoms, self.sole_sites)
        self.last_contacts = contacts
        q = np.array(d.qpos)
        v = v_from_qvel(d.qpos, d.qvel)
        if cfg.noise_q > 0:
            q[7:] += self._rng.normal(0.0, cfg.noise_q, q.size - 7)
        if cfg.noise_v > 0:
            v += self._rng.normal(0.0, cfg.noise_v, v.size)
        feet = {}
        forces, torques = [], []
        for name, reading in contacts.items():
            wrench = reading.wrench_sole.copy()
            if cfg.noise_force > 0:
                wrench[:3] += self._rng.normal(0.0, cfg.noise_force, 3)
                wrench[3:] += self._rng.normal(0.0, 0.1 * cfg.noise_force, 3)
            fz = wrench[2]
            contact = bool(fz > cfg.contact_threshold)
            cop = np.array([-wrench[4] / fz, wrench[3] / fz]) if contact else np.full(2, np.nan)
            feet[name] = FootSensor(wrench, cop, contact)
            if contact:
                site = self.sole_sites[name]
                R, o = d.site_xmat[site].reshape(3, 3), d.site_xpos[site]
                f_world = R @ wrench[:3]
                forces.append(f_world)
                torques.append(R @ wrench[3:] + cross(o, f_world))
        zmp = zmp_on_ground(forces, torques) if forces else np.full(3, np.nan)
        self._buffer.append(State(float(d.time), q, v, feet, zmp))
        return self._buffer[0]
