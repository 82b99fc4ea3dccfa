"""Swing-foot trajectory between liftoff and touchdown: a slow landing.

Frames and units: world frame (z up, x forward, y left); positions in m, velocities in m/s,
accelerations in m/s^2, times in s.

The swing from ``p0`` (liftoff, ``t0``) to the footprint ``p1`` on the ground (touchdown,
``t1``) ends in a *landing* of ``T_d = landing_time``: the horizontal travel is over at
``t_a = t1 - T_d`` and the sole comes straight down at ``v = landing_speed`` from there,
through the ground ``lead = landing_lead`` before ``t1`` (so that it lands by the planned
time), and on below it if it has not landed (docs/experiments/031-slow-landing.md). With
the normalised time ``s = (t - t0) / (t_a - t0)`` on ``[t0, t_a]``:

* horizontal: ``(x, y) = p0 + q(s) (p1 - p0)`` with the quintic
  ``q(s) = 10 s^3 - 15 s^4 + 6 s^5`` (minimum jerk, rest to rest);
* height: ``z = z0 + D q(s) + V r(s) + h 64 s^3 (1 - s)^3``, where
  ``r(s) = -s^3 (1 - s) (4 - 3 s)`` is the quintic with ``r(1) = r''(1) = 0``,
  ``r'(1) = 1`` (zero at ``s = 0`` to the second derivative, like ``q``),
  ``D = z1 + h_d - z0`` with the landing height ``h_d = v (T_d - lead)``, and
  ``V = -v (t_a - t0)``: the height path arrives ``h_d`` above the ground moving down at
  ``v`` with zero acceleration. The clearance bump ``h`` has zero velocity and
  acceleration at both ends and its peak ``h`` at ``s = 1/2``;
* from ``t_a`` on: ``z = z1 + h_d - v (t - t_a)``, at rest horizontally over ``p1``.

Before ``t0`` the foot rests at ``p0``. ``T_d = v = 0`` is the plain quintic, ending at
rest on ``p1`` at ``t1``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SwingTrajectory", "minimum_jerk", "swing_trajectory"]

SwingSample = tuple[np.ndarray, np.ndarray, np.ndarray]


def minimum_jerk(s: float) -> tuple[float, float, float]:
    """The quintic ``q(s) = 10 s^3 - 15 s^4 + 6 s^5`` and its first two derivatives in s."""
    return (
        s**3 * (10.0 - 15.0 * s + 6.0 * s**2),
        30.0 * s**2 * (1.0 - s) ** 2,
        60.0 * s * (1.0 - s) * (1.0 - 2.0 * s),
    )


def unit_arrival_velocity(s: float) -> tuple[float, float, float]:
    """The quintic ``r(s) = -4 s^3 + 7 s^4 - 3 s^5`` (``r(1) = r''(1) = 0``, ``r'(1) = 1``)
    and its first two derivatives in s."""
    return (
        s**3 * (-4.0 + 7.0 * s - 3.0 * s**2),
        s**2 * (-12.0 + 28.0 * s - 15.0 * s**2),
        s * (-24.0 + 84.0 * s - 60.0 * s**2),
    )


def swing_trajectory(
    p0: np.ndarray,
    p1: np.ndarray,
    t0: float,
    t1: float,
    clearance: float = 0.025,
    landing_time: float = 0.0,
    landing_speed: float = 0.0,
    landing_lead: float = 0.0,
) -> SwingTrajectory:
    """Swing-foot trajectory from ``p0`` at ``t0`` to the footprint ``p1`` at ``t1``.

    Args:
        p0, p1: (3,) world liftoff position of the foot and its footprint (on the ground),
            m.
        t0, t1: liftoff and planned touchdown times, s (t1 > t0).
        clearance: height of the bump above the path at mid-travel, m (>= 0).
        landing_time: ``T_d``, how long before ``t1`` the horizontal travel ends and the
            straight descent starts, s (``0 <= T_d < t1 - t0``).
        landing_speed: ``v``, the speed of that descent, m/s (>= 0).
        landing_lead: how long before ``t1`` the descent passes ``p1``'s height, s
            (``0 <= lead <= T_d``).

    Returns:
        The path (:class:`SwingTrajectory`), a function of the time t (s) giving the foot's
        (3,) position (m), velocity (m/s) and acceleration (m/s^2): at rest on ``p0``
        before ``t0``, descending at ``v`` over ``p1`` after ``t1 - T_d`` (module
        docstring).

    Raises:
        ValueError: a position that is not a finite 3-vector, ``t1 <= t0``, or a clearance
            or landing parameter outside its range, naming the argument.
    """
    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    for name, p in (("p0", p0), ("p1", p1)):
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"{name} must be a finite (3,) position, got {p!r}")
    if not t1 > t0:
        raise ValueError(f"t1 must be > t0, got t0 = {t0} s, t1 = {t1} s")
    for name, value in (
        ("clearance", clearance),
        ("landing_time", landing_time),
        ("landing_speed", landing_speed),
    ):
        if not (np.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name} must be finite and >= 0, got {value}")
    if not landing_time < t1 - t0:
        raise ValueError(
            f"landing_time must be shorter than the swing's {t1 - t0:g} s, got {landing_time} s"
        )
    if not 0.0 <= landing_lead <= landing_time:
        raise ValueError(
            f"landing_lead must be in [0, landing_time = {landing_time:g}] s, got {landing_lead}"
        )
    return SwingTrajectory(
        p0,
        p1,
        t0,
        t1 - landing_time,
        clearance,
        landing_speed,
        landing_speed * (landing_time - landing_lead),
    )


class SwingTrajectory:
    """The swing of :func:`swing_trajectory`, called with the time t (s) for the foot's (3,)
    position (m), velocity (m/s) and acceleration (m/s^2), and moved to a new footprint
    mid-swing by :meth:`retarget`.

    Attributes:
        footprint: (3,) where the foot lands now (the last retarget's), m.
    """

    def __init__(
        self,
        p0: np.ndarray,
        p1: np.ndarray,
        t0: float,
        t_a: float,
        clearance: float,
        landing_speed: float,
        h_d: float,
    ) -> None:
        self.p0, self.t0, self.t_a = p0, t0, t_a
        self.footprint = p1.copy()
        self.duration = t_a - t0
        self.clearance = clearance
        self.landing_speed = landing_speed
        self.h_d = h_d
        self.travel = (p1 - p0) * np.array([1.0, 1.0, 0.0])
        # the retargets' horizontal terms: p0 + q(s) (travel + A) - B (retarget's docstring)
        self.A = np.zeros(3)
        self.B = np.zeros(3)

    def _s(self, t: float) -> float:
        return (t - self.t0) / self.duration

    def retarget(self, t: float, footprint: np.ndarray) -> None:
        """Land on ``footprint`` ((2,) or (3,) world, m; the height stays the path's)
        instead, from the time ``t`` (s) on.

        The rest of the horizontal travel is stretched to the new footprint: with
        ``q_t = q(s(t))``, the path adds ``(q(s) - q_t) / (1 - q_t) Δ`` to the old one
        (``Δ`` the footprint's move), so that the position is continuous at ``t`` and
        ends on the new footprint, at rest, at the same time. Successive retargets sum
        into ``q(s) A - B``. The height path is unchanged.

        Raises:
            ValueError: at or after the end of the horizontal travel (nothing is left to
                stretch), or a non-finite footprint.
        """
        target = np.asarray(footprint, dtype=float)[:2]
        if target.shape != (2,) or not np.all(np.isfinite(target)):
            raise ValueError(f"retarget: footprint must be finite (x, y), got {footprint!r}")
        q_t = minimum_jerk(min(max(self._s(t), 0.0), 1.0))[0]
        if q_t >= 1.0 - 1e-9:
            raise ValueError(
                f"retarget: the horizontal travel is over at t = {self.t_a:g} s, asked at {t:g}"
            )
        delta = np.zeros(3)
        delta[:2] = target - self.footprint[:2]
        self.A += delta / (1.0 - q_t)
        self.B += q_t * delta / (1.0 - q_t)
        self.footprint[:2] = target

    def __call__(self, t: float) -> SwingSample:
        """Position (m), velocity (m/s) and acceleration (m/s^2) of the foot at ``t`` (s)."""
        p0, p1, v = self.p0, self.footprint, self.landing_speed
        if t <= self.t0:
            return p0.copy(), np.zeros(3), np.zeros(3)
        if t >= self.t_a:
            z = p1[2] + self.h_d - v * (t - self.t_a)
            return np.array([p1[0], p1[1], z]), np.array([0.0, 0.0, -v]), np.zeros(3)
        T = self.duration
        s = self._s(t)
        q, dq, ddq = minimum_jerk(s)
        r, dr, ddr = unit_arrival_velocity(s)
        u = s * (1.0 - s)
        h = self.clearance
        bump = 64.0 * h * u**3
        dbump = 192.0 * h * u**2 * (1.0 - 2.0 * s)
        ddbump = 384.0 * h * u * ((1.0 - 2.0 * s) ** 2 - u)
        travel = self.travel + self.A
        pos = p0 + q * travel - self.B
        vel = dq * travel / T
        acc = ddq * travel / T**2
        D = p1[2] + self.h_d - p0[2]
        V = -v * T
        pos[2] = p0[2] + D * q + V * r + bump
        vel[2] = (D * dq + V * dr + dbump) / T
        acc[2] = (D * ddq + V * ddr + ddbump) / T**2
        return pos, vel, acc
