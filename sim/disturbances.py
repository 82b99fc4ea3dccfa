"""External pushes on a body of the simulated robot (the paper's disturbance scenario).

A push is a rectangular force pulse seen through a first-order lag of time constant
``edge`` at both edges, as the paper's smoothed 200 N x 0.05 s pulses: for a pulse of
force ``F`` from ``start`` for ``duration`` T,

    f(t) = F (1 - exp(-(t - start) / edge))                     start <= t < start + T
    f(t) = F (1 - exp(-T / edge)) exp(-(t - start - T) / edge)  t >= start + T

A first-order lag preserves the area, so the impulse is exactly ``F T`` (10 N s for the
paper's pushes). The force acts at the body's CoM, world axes (MuJoCo's ``xfrc_applied``).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["PAPER_PUSHES", "Push", "PushSchedule"]


@dataclass(frozen=True)
class Push:
    """One push.

    Attributes:
        body: MuJoCo body name it acts on (at its CoM).
        force: (3,) peak force of the underlying pulse, world axes, N.
        start: s. duration: pulse length T, s. edge: lag time constant, s (0: sharp).
    """

    body: str
    force: tuple[float, float, float]
    start: float
    duration: float
    edge: float = 0.01

    def __post_init__(self) -> None:
        if len(self.force) != 3 or not np.all(np.isfinite(self.force)):
            raise ValueError(f"push force must be 3 finite numbers (N); got {self.force}")
        if self.start < 0 or self.duration <= 0 or self.edge < 0:
            raise ValueError(
                f"push needs start >= 0, duration > 0 and edge >= 0 (s); got start "
                f"{self.start}, duration {self.duration}, edge {self.edge}"
            )

    @property
    def impulse(self) -> np.ndarray:
        """(3,) impulse delivered over all time, N s."""
        return np.asarray(self.force) * self.duration

    def mean_force(self, t0: float, t1: float) -> np.ndarray:
        """(3,) mean force over [t0, t1]: held over that step it delivers the exact impulse."""
        F = np.asarray(self.force, dtype=float)
        return F * (self._area(t1) - self._area(t0)) / (t1 - t0)

    def _area(self, t: float) -> float:
        """∫ of the unit-force profile from -∞ to t, s."""
        s = t - self.start
        T, tau = self.duration, self.edge
        if s <= 0:
            return 0.0
        if tau == 0:
            return min(s, T)
        if s < T:
            return s - tau * (1.0 - np.exp(-s / tau))
        tail = (1.0 - np.exp(-T / tau)) * tau * (1.0 - np.exp(-(s - T) / tau))
        return T - tau * (1.0 - np.exp(-T / tau)) + tail


class PushSchedule:
    """Applies a list of pushes through ``xfrc_applied`` at every physics step."""

    def __init__(self, m: mujoco.MjModel, pushes: list[Push]) -> None:
        self.pushes = list(pushes)
        self._bodies = []
        for p in self.pushes:
            body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, p.body)
            if body < 0:
                raise ValueError(f"push on unknown body {p.body!r}")
            self._bodies.append(body)

    def apply(self, d: mujoco.MjData, t0: float, t1: float) -> np.ndarray:
        """Set the pushes' average force over the coming step [t0, t1]; returns the total (3,)."""
        total = np.zeros(3)
        for body in set(self._bodies):
            d.xfrc_applied[body, :3] = 0.0
        for p, body in zip(self.pushes, self._bodies, strict=True):
            f = p.mean_force(t0, t1)
            d.xfrc_applied[body, :3] += f
            total += f
        return total

    def point(self, d: mujoco.MjData, force: np.ndarray) -> np.ndarray:
        """(3,) where the first push acts (its body's CoM), for logs; NaN while ``force``
        (the total of the last :meth:`apply`) is zero, so a run's samples before its pushes
        do not depend on them."""
        if not self._bodies or not np.any(force):
            return np.full(3, np.nan)
        return np.array(d.xipos[self._bodies[0]])


# The paper's four pushes at the hip: 200 N for 0.05 s with 10 ms edges (10 N s each).
PAPER_PUSHES: tuple[Push, ...] = (
    Push("pelvis", (200.0, 0.0, 0.0), 5.61, 0.05, 0.01),
    Push("pelvis", (0.0, -200.0, 0.0), 7.41, 0.05, 0.01),
    Push("pelvis", (-200.0, 0.0, 0.0), 10.61, 0.05, 0.01),
    Push("pelvis", (0.0, 200.0, 0.0), 12.41, 0.05, 0.01),
)
