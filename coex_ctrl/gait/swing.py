"""Swing-foot trajectory between liftoff and touchdown.

Frames and units: world frame (z up, x forward, y left); positions in m, velocities in m/s,
accelerations in m/s^2, times in s.

With the normalised time ``s = (t - t0) / (t1 - t0)``:

* horizontal: ``(x, y) = p0 + g(s_h) (p1 - p0)`` with ``s_h = min(s / e, 1)``: the foot's
  horizontal travel is done by the fraction ``e`` (``horizontal_end``) of the swing, and
  the rest of it is a vertical descent onto the footprint (``e = 1``: the whole swing).
  The profile ``g`` is rest to rest (zero velocity and acceleration at 0 and 1), either
  the quintic ``q`` below (minimum jerk; peak acceleration 5.77 d / T² over a distance d
  in a time T) or, with a ramp fraction ``r`` (``horizontal_ramp``), a trapezoidal
  acceleration: the jerk is ``±4 / (r (1 - 2 r))`` on [0, r], [1/2 - r, 1/2 + r] and
  [1 - r, 1] and zero between, so the acceleration ramps to ``4 / (1 - 2 r)`` d / T², holds,
  and reverses (Biagiotti and Melchiorri, "Trajectory Planning for Automatic Machines and
  Robots", 2008, the double-S profile). ``r = 0.05``: peak 4.44 d / T², 23 % below the
  quintic's, with a peak jerk 89 d / T³ against the quintic's 60.
* height: ``z = z0 + q(s) (z1 - z0) + h 64 s^3 (1 - s)^3`` with the quintic
  ``q(s) = 10 s^3 - 15 s^4 + 6 s^5`` and the clearance ``h``; the bump has zero velocity
  and acceleration at both ends and its peak ``h`` at mid-swing.
* aimed at the ground (``ground`` given, above ``z1``: a path that ends below the ground
  so that the sole lands by ``t1``): the height path comes down through the ground at
  ``s_g < 1``, where the horizontal profile has covered only ``g(s_g)`` of the travel, and
  a sole that lands there lands short (5 % of the travel for ``h`` = 25 mm and ``z1``
  5 mm below the ground). The horizontal travel is then stretched to
  ``(p1 - p0) / g(s_g)``: the foot is over its footprint when its height path reaches the
  ground, for a peak horizontal acceleration ``1 / g(s_g)`` times higher (where
  ``horizontal_end`` = ``s_g`` would finish the travel there at rest, at ``1 / s_g²``).

Outside [t0, t1] the foot rests at the nearer endpoint (zero velocity and acceleration).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.optimize import brentq

__all__ = ["minimum_jerk", "swing_trajectory", "trapezoidal_acceleration"]

SwingSample = tuple[np.ndarray, np.ndarray, np.ndarray]
Profile = Callable[[float], tuple[float, float, float]]


def minimum_jerk(s: float) -> tuple[float, float, float]:
    """The quintic ``q(s) = 10 s^3 - 15 s^4 + 6 s^5`` and its first two derivatives in s."""
    return (
        s**3 * (10.0 - 15.0 * s + 6.0 * s**2),
        30.0 * s**2 * (1.0 - s) ** 2,
        60.0 * s * (1.0 - s) * (1.0 - 2.0 * s),
    )


def trapezoidal_acceleration(ramp: float) -> Profile:
    """The rest-to-rest profile from 0 to 1 on s in [0, 1] with a trapezoidal acceleration.

    Args:
        ramp: fraction r of the unit time over which the acceleration ramps up (and
            down), in (0, 1/4]; the peak acceleration is ``4 / (1 - 2 r)``.

    Returns:
        A function of s giving the profile and its first two derivatives in s, clamped
        outside [0, 1].
    """
    if not 0.0 < ramp <= 0.25:
        raise ValueError(f"horizontal_ramp must be in (0, 0.25], got {ramp}")
    jerk = 4.0 / (ramp * (1.0 - 2.0 * ramp))
    breaks = (0.0, ramp, 0.5 - ramp, 0.5 + ramp, 1.0 - ramp, 1.0)
    jerks = (jerk, 0.0, -jerk, 0.0, jerk)

    def advance(state: tuple[float, float, float], j: float, h: float):
        g, dg, ddg = state
        return (
            g + dg * h + ddg * h**2 / 2.0 + j * h**3 / 6.0,
            dg + ddg * h + j * h**2 / 2.0,
            ddg + j * h,
        )

    starts = [(0.0, 0.0, 0.0)]  # the state at each segment's start, integrated once
    for k, j in enumerate(jerks[:-1]):
        starts.append(advance(starts[-1], j, breaks[k + 1] - breaks[k]))

    def profile(s: float) -> tuple[float, float, float]:
        if s <= 0.0 or s >= 1.0:
            return (0.0 if s <= 0.0 else 1.0), 0.0, 0.0
        k = min(int(np.searchsorted(breaks, s, side="right")) - 1, len(jerks) - 1)
        return advance(starts[k], jerks[k], s - breaks[k])

    return profile


def swing_trajectory(
    p0: np.ndarray,
    p1: np.ndarray,
    t0: float,
    t1: float,
    clearance: float = 0.05,
    horizontal_end: float = 1.0,
    horizontal_ramp: float | None = None,
    ground: float | None = None,
) -> Callable[[float], SwingSample]:
    """Swing-foot trajectory from ``p0`` at ``t0`` to ``p1`` at ``t1``.

    Args:
        p0, p1: (3,) world liftoff and touchdown positions of the foot, m.
        t0, t1: liftoff and touchdown times, s (t1 > t0).
        clearance: height of the bump above the straight line at mid-swing, m (>= 0).
        horizontal_end: fraction of the swing by which the horizontal travel is done, in
            (0, 1]; a foot that lands early then lands on its footprint, at the price of a
            horizontal acceleration ``1 / horizontal_end²`` times higher.
        horizontal_ramp: None for the quintic horizontal profile, or the ramp fraction of
            a trapezoidal acceleration (:func:`trapezoidal_acceleration`).
        ground: None, or the height of the ground, m: with ``p1`` below it, the
            horizontal travel is stretched so that the foot is over ``p1`` where its
            height path comes down through the ground (module docstring).

    Returns:
        A function of the time t (s) giving the foot's (3,) position (m), velocity (m/s) and
        acceleration (m/s^2), clamped outside [t0, t1] (at ``p1``, or past it along the
        stretched horizontal travel when aimed at the ground).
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
    along = minimum_jerk if horizontal_ramp is None else trapezoidal_acceleration(horizontal_ramp)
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
        delta = delta * (up + horizontal / along(min(s_ground / horizontal_end, 1.0))[0])
        end = p0 + delta

    def sample(t: float) -> SwingSample:
        """Position (m), velocity (m/s) and acceleration (m/s^2) of the foot at ``t`` (s)."""
        if t <= t0 or t >= t1:
            return (p0 if t <= t0 else end).copy(), np.zeros(3), np.zeros(3)
        s = (t - t0) / duration
        q, dq, ddq = minimum_jerk(s)
        qh, dqh, ddqh = along(min(s / horizontal_end, 1.0))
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
