"""The controlled stop, and the stance regained after recovery steps, found in a run's
trace.

A controlled stop (the controller ended the walk on a fault and holds the robot) is held
at a sample when both soles are flat on the floor (each carries at least
``SOLE_LOAD`` of exact ground force, tilted at most ``SOLE_TILT`` from level, within
``SOLE_HEIGHT`` of the floor), the pelvis is above ``PELVIS_MIN`` and the CoM moves
slower than ``COM_SPEED``; it counts when it is held for ``HOLD`` or more up to the run's
end, with no contact but the soles' (any other ends the run as a fall, ``sim.runner``).
The controller says it is stopping by the diagnostic ``stopping`` (1 from the stop on).

A stance that steps (:mod:`coex_ctrl.walking.stepping`) counts its recoveries in the
diagnostic ``recoveries``; it stands again when it is held so over the run's last
``HOLD`` without a fall.
"""

from __future__ import annotations

import numpy as np

from sim.trace import Trace

__all__ = ["HOLD", "controlled_stop", "held", "recoveries"]

HOLD = 1.0  # s
PELVIS_MIN = 0.5  # m
COM_SPEED = 0.05  # m/s
SOLE_LOAD = 10.0  # N
SOLE_TILT = 0.05  # rad
SOLE_HEIGHT = 0.005  # m above the floor under the soles at the run's start


def held(trace: Trace) -> np.ndarray:
    """(N,) whether each sample meets every condition of a held stop (module docstring);
    the CoM speed is the central difference of the trace's CoM."""
    n = len(trace.t)
    if n < 2:
        return np.zeros(n, dtype=bool)
    speed = np.linalg.norm(np.gradient(np.asarray(trace.com, float), trace.t, axis=0), axis=1)
    ground = float(np.min(trace.sole_pos[0, :, 2]))
    level = trace.sole_rot[:, :, 2, 2] >= np.cos(SOLE_TILT)  # the sole's z axis, world z
    down = trace.sole_pos[:, :, 2] <= ground + SOLE_HEIGHT
    loaded = trace.foot_force[:, :, 2] >= SOLE_LOAD
    soles = np.all(level & down & loaded, axis=1)
    return soles & (trace.q[:, 2] > PELVIS_MIN) & (speed < COM_SPEED)


def controlled_stop(trace: Trace, fell: bool) -> dict:
    """The run's stop: ``stopping_at`` (s, when the controller began to stop; None if it
    never did), ``held_from`` (s, the start of the last stretch of held samples reaching
    the run's end; None without one), ``held_for`` (s) and ``stopped``: the controller
    stopped, did not fall and held the stop for at least ``HOLD``."""
    flags = trace.diagnostics.get("stopping")
    stopping = np.zeros(len(trace.t), dtype=bool) if flags is None else flags == 1.0
    ok = held(trace)
    start = len(ok) - int(np.argmin(ok[::-1])) if not ok.all() else 0
    held_from = float(trace.t[start]) if start < len(ok) else None
    held_for = 0.0 if held_from is None else float(trace.t[-1] - held_from + 1.0 / trace.rate_hz)
    return {
        "stopping_at": float(trace.t[np.argmax(stopping)]) if stopping.any() else None,
        "held_from": held_from,
        "held_for": held_for,
        "stopped": bool(stopping.any() and not fell and held_for >= HOLD - 1e-9),
    }


def recoveries(trace: Trace, fell: bool) -> dict:
    """The stance's steps: ``recoveries`` (how many started), ``first_at`` (s, the first
    sample of the first one; None without) and ``standing_again``: no fall, and held (as a
    stop is, :func:`held`) over the run's last ``HOLD``."""
    counts = trace.diagnostics.get("recoveries")
    n = 0 if counts is None or not np.isfinite(counts).any() else int(np.nanmax(counts))
    last = trace.t >= trace.t[-1] - HOLD + 1e-9 if len(trace.t) else np.zeros(0, dtype=bool)
    return {
        "recoveries": n,
        "first_at": float(trace.t[np.argmax(counts >= 1)]) if n else None,
        "standing_again": bool(not fell and len(trace.t) and held(trace)[last].all()),
    }
