"""Swing-foot trajectory between liftoff and touchdown.

Frames and units: world frame (z up, x forward, y left); positions in m, velocities in m/s,
accelerations in m/s^2, times in s.

With the normalised time ``s = (t - t0) / (t1 - t0)`` and the quintic
``q(s) = 10 s^3 - 15 s^4 + 6 s^5`` (zero velocity and acceleration at s = 0 and 1):

* horizontal: ``(x, y) = p0 + q(s_h) (p1 - p0)`` with ``s_h = min(s / e, 1)``: the foot's
  horizontal travel is done by the fraction ``e`` (``horizontal_end``) of the swing, and
  the rest of it is a vertical descent onto the footprint (``e = 1``: the whole swing);
* height: ``z = z0 + q(s) (z1 - z0) + h 64 s^3 (1 - s)^3`` with the clearance ``h``; the bump
  has zero velocity and acceleration at both ends and its peak ``h`` at mid-swing.

Outside [t0, t1] the foot rests at the nearer endpoint (zero velocity and acceleration).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["swing_trajectory"]

SwingSample = tuple[np.ndarray, np.ndarray, np.ndarray]


def swing_trajectory(
    p0: np.ndarray,
    p1: np.ndarray,
    t0: float,
    t1: float,
    clearance: float = 0.05,
    horizontal_end: float = 1.0,
) -> Callable[[float], SwingSample]:
    """Swing-foot trajectory from ``p0`` at ``t0`` to ``p1`` at ``t1``.

    Args:
        p0, p1: (3,) world liftoff and touchdown positions of the foot, m.
        t0, t1: liftoff and touchdown times, s (t1 > t0).
        clearance: height of the bump above the straight line at mid-swing, m (>= 0).
        horizontal_end: fraction of the swing by which the horizontal travel is done, in
            (0, 1]; a foot that lands early then lands on its footprint, at the price of a
            horizontal acceleration ``1 / horizontal_end²`` times higher.

    Returns:
        A function of the time t (s) giving the foot's (3,) position (m), velocity (m/s) and
        acceleration (m/s^2), clamped outside [t0, t1].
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
    if not 0.0 < horizontal_end <= 1.0:
        raise ValueError(f"horizontal_end must be in (0, 1], got {horizontal_end}")
    duration = t1 - t0
    delta = p1 - p0
    up = np.array([0.0, 0.0, 1.0])
    horizontal = np.array([1.0, 1.0, 0.0])

    def quintic(s: float) -> tuple[float, float, float]:
        """q(s) and its first two derivatives in s."""
        return (
            s**3 * (10.0 - 15.0 * s + 6.0 * s**2),
            30.0 * s**2 * (1.0 - s) ** 2,
            60.0 * s * (1.0 - s) * (1.0 - 2.0 * s),
        )

    def sample(t: float) -> SwingSample:
        """Position (m), velocity (m/s) and acceleration (m/s^2) of the foot at ``t`` (s)."""
        if t <= t0 or t >= t1:
            return (p0 if t <= t0 else p1).copy(), np.zeros(3), np.zeros(3)
        s = (t - t0) / duration
        q, dq, ddq = quintic(s)
        qh, dqh, ddqh = quintic(min(s / horizontal_end, 1.0))
        # per-axis progress along delta: the horizontal axes on their own clock
        w = horizontal * qh + up * q
        dw = horizontal * dqh / horizontal_end + up * dq
        ddw = horizontal * ddqh / horizontal_end**2 + up * ddq
        u = s * (1.0 - s)
        bump = 64.0 * clearance * u**3
        dbump = 192.0 * clearance * u**2 * (1.0 - 2.0 * s)
        ddbump = 384.0 * clearance * u * ((1.0 - 2.0 * s) ** 2 - u)
        pos = p0 + w * delta + bump * up
        vel = (dw * delta + dbump * up) / duration
        acc = (ddw * delta + ddbump * up) / duration**2
        return pos, vel, acc

    return sample
