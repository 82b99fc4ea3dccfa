"""ZMP reference of a footstep plan.

Frames and units: world frame (z up, x forward, y left); the reference is the (x, y) of the
ZMP on the ground, m, at times in s.

* Single support: the ZMP stays at the stance sole centre.
* Double support inside a step: the ZMP moves from the previous stance foot (the feet
  midpoint for the first step) to the next stance foot, with the cubic smoothstep
  ``3 s^2 - 2 s^3`` of the phase's normalised time ``s``, so the reference is C1.
* Initial quiet double stance: the ZMP stays at the feet midpoint.
* Final double stance: the ZMP moves from the last stance foot to the feet midpoint during
  the first ``double_support_time`` of the phase (same smoothstep), then stays there.

Within a double support the ZMP lies on the segment joining two sole centres on the ground,
so it is always inside the support polygon.
"""

from __future__ import annotations

import numpy as np

from coex_ctrl.gait.footsteps import FootstepPlan, Phase

__all__ = ["zmp_reference"]


def _midpoint(phase: Phase) -> np.ndarray:
    """(2,) mean of the sole centres on the ground during ``phase``, m."""
    return np.mean(list(phase.feet.values()), axis=0)


def _single_support_foot(neighbour: Phase | None, phase: Phase) -> np.ndarray:
    """(2,) stance sole centre of a single-support ``neighbour`` of the double-support
    ``phase``, or the feet midpoint of ``phase`` when the neighbour is absent or double, m."""
    if neighbour is None or neighbour.kind == "double":
        return _midpoint(phase)
    return neighbour.feet[neighbour.kind]


def _smoothstep(s: np.ndarray) -> np.ndarray:
    """Cubic smoothstep ``3 s^2 - 2 s^3`` of ``s`` clamped to [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def zmp_reference(plan: FootstepPlan, t: np.ndarray) -> np.ndarray:
    """ZMP reference of ``plan`` at the times ``t``.

    Args:
        plan: the footstep plan.
        t: (N,) times, s; times outside [0, duration) take the first or last phase's value.

    Returns:
        (N, 2) world (x, y) ZMP reference, m.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    zmp = np.empty((t.size, 2))
    starts = np.array([phase.t_begin for phase in plan.phases])
    index = np.maximum(np.searchsorted(starts, t, side="right") - 1, 0)  # phase_index_at
    t_ds = plan.params.double_support_time
    phases = plan.phases
    for i, phase in enumerate(phases):
        mask = index == i
        if not mask.any():
            continue
        if phase.kind != "double":
            zmp[mask] = phase.feet[phase.kind]
            continue
        start = _single_support_foot(phases[i - 1] if i > 0 else None, phase)
        goal = _single_support_foot(phases[i + 1] if i + 1 < len(phases) else None, phase)
        blend = _smoothstep((t[mask] - phase.t_begin) / min(t_ds, phase.t_end - phase.t_begin))
        zmp[mask] = start + blend[:, None] * (goal - start)
    return zmp
