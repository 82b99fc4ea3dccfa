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
from coex_ctrl.spatial import cross, quat_to_rot
from sim.faults import FaultInjector

__all__ = [
    "ContactReading",
    "SensorConfig",
    "Sensors",
    "foot_contacts",
    "measured_zmp",
    "zmp_on_ground",
]


@dataclass(frozen=True)
class SensorConfig:
    """Sensor options.

    Attributes:
        contact_threshold: normal force above which a foot is in contact, N.
        noise_q: standard deviation of joint-angle noise, rad (base pose exact).
        noise_v: standard deviation of generalized-velocity noise, m/s or rad/s.
        noise_force: standard deviation of foot force noise, N (torques: this times 0.1 m).
        noise_tau: standard deviation of the joint torque sensors' noise, N m.
        delay_ticks: the controller sees the state of this many ticks ago.
        seed: seed of the noise generator.
    """

    contact_threshold: float = 10.0
    noise_q: float = 0.0
    noise_v: float = 0.0
    noise_force: float = 0.0
    noise_tau: float = 0.0
    delay_ticks: int = 0
    seed: int = 0


@dataclass(frozen=True)
class ContactReading:
    """Ground reaction on one foot from MuJoCo's contacts (exact, before sensor noise).

    Attributes:
        force_world: (3,) total force of the ground on the foot, world axes, N.
        wrench_sole: (6,) ``[force; torque]`` in the sole frame about the sole centre.
        n_points: number of MuJoCo contacts summed (one excluded from the constraints,
            ``efc_address < 0``, counts with zero force).
    """

    force_world: np.ndarray
    wrench_sole: np.ndarray
    n_points: int


def _feet_layout(foot_geoms: dict[str, int], sole_sites: dict[str, int], ngeom: int) -> np.ndarray:
    """The feet as :func:`_read_kernel` takes them: their number, each foot's sole site id
    (``foot_geoms``' order), then for each of the model's ``ngeom`` geoms the index of its
    foot, -1 for the geoms of no foot."""
    foot_of_geom = np.full(ngeom, -1, dtype=np.int64)
    for k, geom in enumerate(foot_geoms.values()):
        foot_of_geom[geom] = k
    sites = [sole_sites[f] for f in foot_geoms]
    return np.concatenate((np.array([len(sites), *sites], dtype=np.int64), foot_of_geom))


_PYRAMIDAL = int(mujoco.mjtCone.mjCONE_PYRAMIDAL)
_NO_NOISE = np.zeros((0, 6))
# Columns of _read_kernel's per-foot rows.
_FORCE, _WRENCH, _MEASURED, _COP = slice(0, 3), slice(3, 9), slice(9, 15), slice(15, 17)
_N_POINTS, _CONTACT, _COLUMNS = 17, 18, 19


def _contact_forces(m: mujoco.MjModel, d: mujoco.MjData, contact) -> tuple[np.ndarray, ...]:
    """Where the contact-frame force of each contact is: ``(forces, address, dim)``, contact
    ``i``'s force ``forces[address[i] : address[i] + dim[i]]`` (none when ``address[i] < 0``).

    With elliptic cones that is MuJoCo's own ``efc_force`` at the contact's ``efc_address``
    (what ``mj_contactForce`` copies). With pyramidal cones ``efc_force`` holds the pyramid's
    edge forces, so each contact's force is decoded by ``mj_contactForce`` (one call per
    contact from Python: slower, the same readings).
    """
    if m.opt.cone != _PYRAMIDAL:
        return d.efc_force, contact.efc_address, contact.dim
    n = len(contact.dim)
    forces, local = np.zeros((n, 3)), np.zeros(6)
    for i in range(n):
        mujoco.mj_contactForce(m, d, i, local)
        forces[i] = local[:3]
    return forces.ravel(), np.arange(0, 3 * n, 3, dtype=np.int32), np.full(n, 3, dtype=np.int32)


def _sense(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    feet: np.ndarray,
    threshold: float,
    noise: np.ndarray = _NO_NOISE,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_read_kernel` on MjData's arrays (the contact array read once)."""
    contact = d.contact  # one view of MuJoCo's contact array (each access builds one)
    forces, address, dim = _contact_forces(m, d, contact)
    return _read_kernel(
        d.qpos,
        d.qvel,
        contact.geom,
        contact.frame,
        contact.pos,
        forces,
        address,
        dim,
        d.site_xpos,
        d.site_xmat,
        feet,
        threshold,
        noise,
    )


def foot_contacts(
    m: mujoco.MjModel, d: mujoco.MjData, foot_geoms: dict[str, int], sole_sites: dict[str, int]
) -> dict[str, ContactReading]:
    """Sum each foot's contact forces with anything (the floor) into a sole-frame wrench.

    A contact whose geom2 is a foot's geom pushes on that foot with its force; otherwise, if
    its geom1 is, with the opposite force. MuJoCo's contact-frame force (``mj_contactForce``:
    first axis the normal from geom1 to geom2, the force acting on geom2) is rotated to world
    axes by the contact frame and summed in the contact array's order.

    Args:
        foot_geoms: foot name -> the geom id of its sole. sole_sites: foot name -> the
            site id of its sole frame (origin the sole centre, z the sole's normal).

    Returns:
        Per foot (``foot_geoms``' order), its :class:`ContactReading`: the force in world
        axes, N, and ``[force; torque]`` in the sole site's axes about the sole centre, N
        and N m, and the number of contacts summed (those MuJoCo excluded from the
        constraint, ``efc_address < 0``, count with zero force).
    """
    rows = _sense(m, d, _feet_layout(foot_geoms, sole_sites, m.ngeom), 0.0)[2]
    return _readings(foot_geoms, rows)


def _readings(names, rows: np.ndarray) -> dict[str, ContactReading]:
    return {
        name: ContactReading(rows[k, _FORCE], rows[k, _WRENCH], int(rows[k, _N_POINTS]))
        for k, name in enumerate(names)
    }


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


@njit(cache=True)
def _matrix(row: np.ndarray) -> np.ndarray:
    """A 3 x 3 matrix (C order) of a row of 9 (MuJoCo's ``xmat`` and contact frames)."""
    out = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            out[r, c] = row[3 * r + c]
    return out


@njit(cache=True)
def _read_kernel(
    qpos: np.ndarray,
    qvel: np.ndarray,
    geom: np.ndarray,
    frame: np.ndarray,
    pos: np.ndarray,
    forces: np.ndarray,
    address: np.ndarray,
    dim: np.ndarray,
    site_xpos: np.ndarray,
    site_xmat: np.ndarray,
    feet: np.ndarray,
    threshold: float,
    noise: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The exact sensor readings from MjData's arrays, in one call.

    Args:
        qpos, qvel: MuJoCo's.
        geom, frame, pos: the contacts' ``(geom1, geom2)``, frames (rows: the normal and the
            tangents, world axes) and points (world), as in ``d.contact``.
        forces, address, dim: contact ``i``'s force in its frame is
            ``forces[address[i] : address[i] + dim[i]]`` (its first 3 entries; zero when
            ``address[i] < 0``): :func:`_contact_forces`.
        site_xpos, site_xmat: MuJoCo's. feet: :func:`_feet_layout`.
        threshold: normal force above which a foot is in contact, N.
        noise: (n_feet, 6) added to each measured wrench, or (0, 6) for none.

    Returns:
        ``(q, v, rows, zmp)``: ``q`` a copy of ``qpos``; ``v`` what
        :func:`sim.convention.v_from_qvel` gives, with the same arithmetic, bit for bit (the
        base's linear velocity rotated into the base frame); one row per foot: the exact
        world force (columns 0-2, N), the exact sole-frame wrench ``[force; torque]`` about
        the sole centre (3-8, N and N m), the measured wrench (exact plus noise, 9-14), its
        CoP ``(x, y)`` in the sole frame (15-16, m; NaN without contact), the number of
        contacts (17) and the contact flag (18: 1.0 when the measured normal force is above
        ``threshold``); the ZMP of the feet in contact on ``z = 0`` (world, m; NaN when
        none is).
    """
    q = qpos.copy()
    v = qvel.copy()
    quat = q[3:7]
    R_base = quat_to_rot(quat / np.sqrt(np.dot(quat, quat)))  # np.linalg.norm's arithmetic
    v[0:3] = R_base.T @ v[0:3]
    n_feet, n_con = feet[0], len(geom)
    sites, foot_of_geom = feet[1 : 1 + n_feet], feet[1 + n_feet :]
    foot, sign = np.full(n_con, -1), np.ones(n_con)
    for i in range(n_con):
        g1, g2 = geom[i, 0], geom[i, 1]
        if g2 >= 0 and foot_of_geom[g2] >= 0:  # the force acts on geom2
            foot[i] = foot_of_geom[g2]
        elif g1 >= 0 and foot_of_geom[g1] >= 0:  # its opposite on geom1
            foot[i], sign[i] = foot_of_geom[g1], -1.0
    rows = np.empty((n_feet, _COLUMNS))
    for f in range(n_feet):
        ids = np.nonzero(foot == f)[0]
        n = len(ids)
        f_local, frames = np.zeros((n, 3)), np.empty((n, 3, 3))
        for k in range(n):
            i = ids[k]
            frames[k] = _matrix(frame[i])
            if address[i] >= 0:
                for j in range(min(dim[i], 3)):
                    f_local[k, j] = forces[address[i] + j]
        s = sites[f]
        force, wrench = _sole_wrench(
            sign[ids], frames, f_local, pos[ids], site_xpos[s], _matrix(site_xmat[s])
        )
        rows[f, 0:3], rows[f, 3:9], rows[f, 17] = force, wrench, n
        rows[f, 9:15] = wrench + noise[f] if len(noise) else wrench
    return q, v, rows, measured_zmp(rows, sites, site_xpos, site_xmat, threshold)


@njit(cache=True)
def measured_zmp(
    rows: np.ndarray,
    sites: np.ndarray,
    site_xpos: np.ndarray,
    site_xmat: np.ndarray,
    threshold: float,
) -> np.ndarray:
    """From the measured wrenches of :func:`_read_kernel`'s rows (columns 9-14), each
    foot's CoP and contact flag (columns 15-16 and 18, written in place) and the ZMP of
    the feet in contact on ``z = 0`` (world, m; NaN when none is); ``sites``: the feet's
    sole site ids."""
    F, tau, any_contact = np.zeros(3), np.zeros(3), False
    for f in range(len(sites)):
        w = rows[f, 9:15].copy()
        fz = w[2]
        rows[f, 15:17], rows[f, 18] = np.nan, 0.0
        if fz > threshold:
            rows[f, 15], rows[f, 16], rows[f, 18] = -w[4] / fz, w[3] / fz, 1.0
            s = sites[f]
            R, o = _matrix(site_xmat[s]), site_xpos[s].copy()
            f_world = R @ w[:3]
            torque = R @ w[3:] + cross(o, f_world)
            if any_contact:
                F += f_world
                tau += torque
            else:
                F[:], tau[:], any_contact = f_world, torque, True
    zmp = np.full(3, np.nan)
    if any_contact and not F[2] <= 1e-9:  # as zmp_on_ground (a NaN force gives x, y NaN)
        ground_z = 0.0  # the same arithmetic as zmp_on_ground
        zmp[0] = (-tau[1] + ground_z * F[0]) / F[2]
        zmp[1] = (tau[0] + ground_z * F[1]) / F[2]
        zmp[2] = ground_z
    return zmp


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
        self._rows: np.ndarray | None = None  # the last read's, for last_contacts
        self._last_contacts: dict[str, ContactReading] = {}
        self._feet = _feet_layout(self.foot_geoms, self.sole_sites, m.ngeom)

    @property
    def last_contacts(self) -> dict[str, ContactReading]:
        """The exact readings (before noise) of the last :meth:`read` (of the current tick,
        whatever the delay), per foot: :func:`foot_contacts`; empty before the first read."""
        if self._rows is not None:  # built when asked for: the loop records every few ticks
            self._last_contacts, self._rows = _readings(self.foot_geoms, self._rows), None
        return self._last_contacts

    def read(self, d: mujoco.MjData, faults: FaultInjector | None = None) -> State:
        """The (possibly delayed, noisy and faulty) state; ``last_contacts`` keeps the exact
        readings.

        Per foot (``foot_geoms``' order) the :class:`FootSensor` holds the wrench of
        :func:`foot_contacts` plus the force noise (``[force; torque]`` in the sole site's
        axes about the sole centre, N and N m), its CoP ``(x, y)`` in the sole frame, m, and
        the contact flag (normal force above ``contact_threshold``); the ZMP is that of the
        feet in contact, world coordinates on ``z = 0``, NaN when none is. The joint torques
        are the series-elastic actuators': what the motors delivered in the last physics
        step (``qfrc_actuator``, within their limits) plus ``noise_tau``. All contact forces
        are read in one compiled call (:func:`_read_kernel`); with pyramidal friction cones
        (``<option cone="pyramidal"/>``) each contact's force is first decoded by
        ``mj_contactForce``, slower but the same readings. ``faults``' sensor faults
        (:meth:`sim.faults.FaultInjector.sense`, its :meth:`~sim.faults.FaultInjector.tick`
        drawn for this tick) act on the noisy readings before the delay; a changed wrench
        makes its CoP, its contact flag and the ZMP again.
        """
        cfg, rng, n_feet = self.config, self._rng, len(self.foot_geoms)
        # The noise is drawn in this order: joint angles, velocities, foot by foot, torques.
        noise_q = rng.normal(0.0, cfg.noise_q, self.m.nq - 7) if cfg.noise_q > 0 else None
        noise_v = rng.normal(0.0, cfg.noise_v, self.m.nv) if cfg.noise_v > 0 else None
        noise = _NO_NOISE
        if cfg.noise_force > 0:  # force then torque
            noise = np.empty((n_feet, 6))
            for k in range(n_feet):
                noise[k, :3] = rng.normal(0.0, cfg.noise_force, 3)
                noise[k, 3:] = rng.normal(0.0, 0.1 * cfg.noise_force, 3)
        q, v, rows, zmp = _sense(self.m, d, self._feet, cfg.contact_threshold, noise)
        tau = d.qfrc_actuator[6:].copy()
        if noise_q is not None:
            q[7:] += noise_q
        if noise_v is not None:
            v += noise_v
        if cfg.noise_tau > 0:
            tau += rng.normal(0.0, cfg.noise_tau, len(tau))
        if faults is not None and faults.sense(q, v, rows[:, _MEASURED], tau):
            sites = self._feet[1 : 1 + n_feet]
            zmp = measured_zmp(rows, sites, d.site_xpos, d.site_xmat, cfg.contact_threshold)
        self._rows = rows
        flags = rows[:, _CONTACT].tolist()
        feet = {
            name: FootSensor(rows[k, _MEASURED], rows[k, _COP], flags[k] == 1.0)
            for k, name in enumerate(self.foot_geoms)
        }
        self._buffer.append(State(float(d.time), q, v, feet, zmp, tau))
        return self._buffer[0]
