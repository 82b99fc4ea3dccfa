"""Swing-foot trajectory between liftoff and touchdown.

Frames and units: world frame (z up, x forward, y left); positions in m, velocities in m/s,
accelerations in m/s^2, times in s.

With the normalised time ``s = (t - t0) / (t1 - t0)``:

* horizontal: ``(x, y) = p0 + q(s) (p1 - p0)`` with the quintic
  ``q(s) = 10 s^3 - 15 s^4 + 6 s^5`` (minimum jerk, rest to rest; peak acceleration
  5.77 d / T² over a distance d in a time T);
* height: ``z = z0 + q(s) (z1 - z0) + h 64 s^3 (1 - s)^3`` with the clearance ``h``; the
  bump has zero velocity and acceleration at both ends and its peak ``h`` at mid-swing.
* aimed at the ground (``ground`` given, above ``z1``: a path that ends below the ground
  so that the sole lands by ``t1``): the height path comes down through the ground at
  ``s_g < 1``, where the horizontal profile has covered only ``q(s_g)`` of the travel, and
  a sole that lands there lands short (5 % of the travel for ``h`` = 25 mm and ``z1``
  5 mm below the ground). The horizontal travel is then stretched to
  ``(p1 - p0) / q(s_g)``: the foot is over its footprint when its height path reaches the
  ground, for a peak horizontal acceleration ``1 / q(s_g)`` times higher. The walking
  controller always aims its swing (docs/experiments/004-swing-path.md).

Outside [t0, t1] the foot rests at the nearer endpoint (zero velocity and acceleration).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.optimize import brentq

__all__ = ["minimum_jerk", "swing_trajectory"]

SwingSample = tuple[np.ndarray, np.ndarray, np.ndarray]


def minimum_jerk(s: float) -> tuple[float, float, float]:
    """The quintic ``q(s) = 10 s^3 - 15 s^4 + 6 s^5`` and its first two derivatives in s."""
    return (
        s**3 * (10.0 - 15.0 * s + 6.0 * s**2),
        30.0 * s**2 * (1.0 - s) ** 2,
        60.0 * s * (1.0 - s) * (1.0 - 2.0 * s),
    )


def swing_trajectory(
    p0: np.ndarray,
    p1: np.ndarray,
    t0: float,
    t1: float,
    clearance: float = 0.05,
    ground: float | None = None,
) -> Callable[[float], SwingSample]:
    """Swing-foot trajectory from ``p0`` at ``t0`` to ``p1`` at ``t1``.

    Args:
        p0, p1: (3,) world liftoff and touchdown positions of the foot, m.
        t0, t1: liftoff and touchdown times, s (t1 > t0).
        clearance: height of the bump above the straight line at mid-swing, m (>= 0).
        ground: None, or the height of the ground, m: with ``p1`` below it, the
            horizontal travel is stretched so that the foot is over ``p1`` where its
            height path comes down through the ground (module docstring).

    Returns:
        A function of the time t (s) giving the foot's (3,) position (m), velocity (m/s) and
        acceleration (m/s^2), clamped outside [t0, t1] (at ``p1``, or past it along the
        stretched horizontal travel when aimed at the ground).

    Raises:
        ValueError: a position that is not a finite 3-vector, ``t1 <= t0``, or a negative
            or non-finite clearance, naming the argument.
    """
    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    for name, p in (("p0", p0), ("p1", p1)):
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"{name} must be a finite (3,) position, got {p!r}")
    if not t1 > t0:
        raise ValueError(f"t1 must be > t0, got t0 = {t0} s, t1 = {t1} s")
    if not (np.isfinite(clearance) and clearance >= 0.0):
        raise ValueError(f"clearance must be finite and >= 0 m, got {clearance}")
    duration = t1 - t0
    delta = p1 - p0
    up = np.array([0.0, 0.0, 1.0])
    horizontal = np.array([1.0, 1.0, 0.0])

    def height(s: float) -> float:
        return p0[2] + minimum_jerk(s)[0] * delta[2] + 64.0 * clearance * (s * (1.0 - s)) ** 3

    end = p1
    if ground is not None and height(0.5) > ground > p1[2]:
        # The height path falls monotonically through the ground on (1/2, 1).
        s_ground = brentq(lambda s: height(s) - ground, 0.5, 1.0, xtol=1e-12)
        delta = delta * (up + horizontal / minimum_jerk(s_ground)[0])
        end = p0 + delta

    def sample(t: float) -> SwingSample:
        """Position (m), velocity (m/s) and acceleration (m/s^2) of the foot at ``t`` (s)."""
        if t <= t0 or t >= t1:
            return (p0 if t <= t0 else end).copy(), np.zeros(3), np.zeros(3)
        s = (t - t0) / duration
        q, dq, ddq = minimum_jerk(s)
        u = s * (1.0 - s)
        bump = 64.0 * clearance * u**3
        dbump = 192.0 * clearance * u**2 * (1.0 - 2.0 * s)
        ddbump = 384.0 * clearance * u * ((1.0 - 2.0 * s) ** 2 - u)
        pos = p0 + q * delta + bump * up
        vel = (dq * delta + dbump * up) / duration
        acc = (ddq * delta + ddbump * up) / duration**2
        return pos, vel, acc

    return sample
