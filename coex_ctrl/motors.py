"""Motor faults, detected from the series-elastic actuators' torques.

Each tick the controller compares the torque each joint's actuator measured over the last
control period (:attr:`coex_ctrl.interface.State.tau`) with the torque it commanded for
that period, within the motor's limit. A motor that delivers less than it was asked, in
the command's direction, by more than ``share`` of the command plus ``floor``, on
``ticks`` consecutive ticks, has failed; what it can still deliver is the largest torque
it measured over those ticks. A torque sensor that reads nothing looks the same: the
controller cannot tell a limp motor from a dead sensor by the torque alone, and treats
both as the motor's.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MotorMonitor"]


class MotorMonitor:
    """Which motors deliver less than commanded, and how much they still can.

    Args:
        tau_limit: (nj,) the motors' own torque limits, N m.
        ticks: consecutive short ticks that make a motor failed.
        share: the part of the command a motor may fall short by, in [0, 1).
        floor: the shortfall always allowed (sensor noise, the last period's change), N m.

    Raises:
        ValueError: ``ticks`` below 1, ``share`` outside [0, 1) or a negative ``floor``.

    Attributes:
        failed: (nj,) whether each motor has failed.
        capacity: (nj,) the torque each motor is known to deliver, N m: its limit, or,
            once failed, the largest it measured while short.
        detected_at: (nj,) when each motor was found failed, s (NaN: not).
    """

    def __init__(
        self, tau_limit: np.ndarray, ticks: int = 5, share: float = 0.2, floor: float = 5.0
    ) -> None:
        if ticks < 1 or not 0.0 <= share < 1.0 or floor < 0.0:
            raise ValueError(
                f"MotorMonitor: ticks {ticks}, share {share}, floor {floor}; expected "
                "ticks >= 1, share in [0, 1) and floor >= 0"
            )
        self.tau_limit = np.array(tau_limit, dtype=float)
        self.ticks, self.share, self.floor = ticks, share, floor
        n = len(self.tau_limit)
        self.failed = np.zeros(n, dtype=bool)
        self.capacity = self.tau_limit.copy()
        self.detected_at = np.full(n, np.nan)
        self._short = np.zeros(n, dtype=int)
        self._delivered = np.zeros(n)  # the largest |τ| measured over the current shortfall

    def update(self, t: float, commanded: np.ndarray | None, measured: np.ndarray | None) -> bool:
        """Compare the torques ``commanded`` for the last period with those ``measured``
        over it (N m, joint order; None: nothing to compare) at time ``t`` (s); returns
        whether a motor failed on this tick."""
        if commanded is None or measured is None:
            return False
        asked = np.clip(commanded, -self.tau_limit, self.tau_limit)
        missing = np.abs(asked) - np.sign(asked) * measured
        short = missing > self.share * np.abs(asked) + self.floor
        self._short = np.where(short, self._short + 1, 0)
        self._delivered = np.where(short, np.maximum(self._delivered, np.abs(measured)), 0.0)
        new = (self._short >= self.ticks) & ~self.failed
        if new.any():
            self.failed |= new
            self.capacity[new] = self._delivered[new]
            self.detected_at[new] = t
        return bool(new.any())
