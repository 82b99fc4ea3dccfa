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

from collections.abc import Callable

import numpy as np

__all__ = ["minimum_jerk", "swing_trajectory"]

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
) -> Callable[[float], SwingSample]:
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
        A function of the time t (s) giving the foot's (3,) position (m), velocity (m/s) and
        acceleration (m/s^2): at rest on ``p0`` before ``t0``, descending at ``v`` over
        ``p1`` after ``t1 - T_d`` (module docstring).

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
    t_a = t1 - landing_time
    duration = t_a - t0
    h_d = landing_speed * (landing_time - landing_lead)
    travel = (p1 - p0) * np.array([1.0, 1.0, 0.0])
    D = p1[2] + h_d - p0[2]
    V = -landing_speed * duration
    descent = np.array([0.0, 0.0, -landing_speed])

    def sample(t: float) -> SwingSample:
        """Position (m), velocity (m/s) and acceleration (m/s^2) of the foot at ``t`` (s)."""
        if t <= t0:
            return p0.copy(), np.zeros(3), np.zeros(3)
        if t >= t_a:
            z = p1[2] + h_d - landing_speed * (t - t_a)
            return np.array([p1[0], p1[1], z]), descent.copy(), np.zeros(3)
        s = (t - t0) / duration
        q, dq, ddq = minimum_jerk(s)
        r, dr, ddr = unit_arrival_velocity(s)
        u = s * (1.0 - s)
        bump = 64.0 * clearance * u**3
        dbump = 192.0 * clearance * u**2 * (1.0 - 2.0 * s)
        ddbump = 384.0 * clearance * u * ((1.0 - 2.0 * s) ** 2 - u)
        pos = p0 + q * travel
        vel = dq * travel / duration
        acc = ddq * travel / duration**2
        pos[2] = p0[2] + D * q + V * r + bump
        vel[2] = (D * dq + V * dr + dbump) / duration
        acc[2] = (D * ddq + V * ddr + ddbump) / duration**2
        return pos, vel, acc

    return sample
