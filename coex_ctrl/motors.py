"""Motor faults, detected from the series-elastic actuators' torques.

Each tick the controller compares the torque each joint's actuator measured
(:attr:`coex_ctrl.interface.State.tau`) with the torques it commanded over the last
``lag + 1`` ticks, within the motor's limit, since the measurement may be that much older
than the last command (a sensor delay, a command that arrived late). A motor that
delivers less than every one of them asked, in the command's direction, by more than
``share`` of the command plus ``floor``, on ``ticks`` consecutive ticks, has failed; what
it can still deliver is the largest torque it measured over those ticks. A torque sensor
that reads nothing looks the same: the controller cannot tell a limp motor from a dead
sensor by the torque alone, and treats both as the motor's
(docs/experiments/042-controlled-stop.md).
"""

from __future__ import annotations

from collections import deque

import numpy as np

__all__ = ["MotorMonitor"]


class MotorMonitor:
    """Which motors deliver less than commanded, and how much they still can.

    Args:
        tau_limit: (nj,) the motors' own torque limits, N m.
        ticks: consecutive short ticks that make a motor failed.
        share: the part of the command a motor may fall short by, in [0, 1).
        floor: the shortfall always allowed (sensor noise), N m.
        lag: how many ticks older than the last command the measurement may be.

    Raises:
        ValueError: ``ticks`` below 1, ``share`` outside [0, 1), a negative ``floor`` or
            ``lag``.

    Attributes:
        failed: (nj,) whether each motor has failed.
        capacity: (nj,) the torque each motor is known to deliver, N m: its limit, or,
            once failed, the largest it measured while short.
        detected_at: (nj,) when each motor was found failed, s (NaN: not).
    """

    def __init__(
        self,
        tau_limit: np.ndarray,
        ticks: int = 5,
        share: float = 0.2,
        floor: float = 5.0,
        lag: int = 2,
    ) -> None:
        if ticks < 1 or not 0.0 <= share < 1.0 or floor < 0.0 or lag < 0:
            raise ValueError(
                f"MotorMonitor: ticks {ticks}, share {share}, floor {floor}, lag {lag}; "
                "expected ticks >= 1, share in [0, 1), floor >= 0 and lag >= 0"
            )
        self.tau_limit = np.array(tau_limit, dtype=float)
        self.ticks, self.share, self.floor = ticks, share, floor
        self._commands: deque[np.ndarray] = deque(maxlen=lag + 1)
        n = len(self.tau_limit)
        self.failed = np.zeros(n, dtype=bool)
        self.capacity = self.tau_limit.copy()
        self.detected_at = np.full(n, np.nan)
        self._short = np.zeros(n, dtype=int)
        self._delivered = np.zeros(n)  # the largest |τ| measured over the current shortfall

    def update(self, t: float, commanded: np.ndarray | None, measured: np.ndarray | None) -> bool:
        """Compare the torques ``measured`` (N m, joint order) at time ``t`` (s) with the
        last ``lag + 1`` commands, ``commanded`` the last (None: nothing yet); returns
        whether a motor failed on this tick."""
        if commanded is None or measured is None:
            return False
        self._commands.append(np.clip(commanded, -self.tau_limit, self.tau_limit))
        short = np.ones(len(self.tau_limit), dtype=bool)
        for asked in self._commands:
            missing = np.abs(asked) - np.sign(asked) * measured
            short &= missing > self.share * np.abs(asked) + self.floor
        self._short = np.where(short, self._short + 1, 0)
        self._delivered = np.where(short, np.maximum(self._delivered, np.abs(measured)), 0.0)
        new = (self._short >= self.ticks) & ~self.failed
        if new.any():
            self.failed |= new
            self.capacity[new] = self._delivered[new]
            self.detected_at[new] = t
        return bool(new.any())
