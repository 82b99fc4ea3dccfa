"""The CoM height reference: lower in double support, where the legs are spread.

Frames and units: world z (up), m; velocities m/s, accelerations m/s², times s.

At a constant CoM height the legs of a long step run out of reach: the trailing leg is
straight at its liftoff, when the CoM is 0.13 to 0.15 m ahead of its foot, and the
stance knee straightens through the swing, at its motor's torque limit
(docs/experiments/003-bent-knees-com-dip.md).
The height here comes down by ``dip`` around each double support and back up around each
single support, as a walking human's does: its knots are the plan's phase midpoints,

* ``z0`` at the middle of every single support (``(t_liftoff + t_touchdown) / 2``),
* ``z0 - dip`` at the middle of every double support between two steps,

joined by the quintic ``q(s) = 10 s³ - 15 s⁴ + 6 s⁵`` (zero velocity and acceleration at
every knot, peak acceleration ``5.77 dip / T²`` over a half step period ``T``), and
``z0`` before the first swing's middle and after the last one's: standing, and the first
and last steps, keep the constant height.

Over the regular steps of a plan this is close to a sinusoid of the step period: the
vertical acceleration is upwards in double support, where two legs share the load, and
downwards in single support, where it unloads the stance knee. The ZMP of the cart-table
model, ``x - z ẍ / (g + z̈)`` (z above the ground), moves by ``z ẍ z̈ / (g (g + z̈))``
against the constant-height model the preview servo plans with: 4 mm for a z̈ of 1 m/s²
at an ẍ of 0.5 m/s² (the CoM 5 cm from the ZMP) and z 0.9 m. The feedback takes it up.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from coex_ctrl.gait.footsteps import FootstepPlan
from coex_ctrl.gait.swing import minimum_jerk

__all__ = ["com_height"]

HeightSample = tuple[float, float, float]


def com_height(plan: FootstepPlan, z0: float, dip: float) -> Callable[[float], HeightSample]:
    """The CoM height reference of ``plan`` (module docstring).

    Args:
        plan: the footstep plan (its step times).
        z0: CoM height while standing and at every single support's middle, m (world z).
        dip: how far the CoM comes down at each double support's middle, m (>= 0; 0 is a
            constant height).

    Returns:
        A function of the plan time t (s) giving the height (m) and its first two time
        derivatives (m/s, m/s²).
    """
    if not np.isfinite(dip) or dip < 0.0:
        raise ValueError(f"com_height: dip must be a finite height >= 0 m, got {dip}")
    steps = plan.steps
    times, heights = [], []
    for i, step in enumerate(steps):
        if i > 0:
            times.append(0.5 * (steps[i - 1].t_touchdown + step.t_liftoff))
            heights.append(z0 - dip)
        times.append(0.5 * (step.t_liftoff + step.t_touchdown))
        heights.append(z0)
    knots, values = np.array(times), np.array(heights)

    def sample(t: float) -> HeightSample:
        k = int(np.searchsorted(knots, t, side="right"))
        if k == 0 or k == len(knots):
            return z0, 0.0, 0.0
        t0, t1 = knots[k - 1], knots[k]
        h0, h1 = values[k - 1], values[k]
        T = t1 - t0
        q, dq, ddq = minimum_jerk((t - t0) / T)
        return h0 + q * (h1 - h0), dq * (h1 - h0) / T, ddq * (h1 - h0) / T**2

    return sample
