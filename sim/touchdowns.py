"""Touchdowns as the foot sensors see them: how fast the sole came down, how hard it hit.

A touchdown is a rise of a sole's contact flag (the ``State``'s, so what the controller
senses) at least ``gap`` after that sole's last sensed contact; a sooner rise is a
re-contact (a sole rocking on its edge) and is counted apart. Its speeds are the sole
site's (world axes, MuJoCo's) at the tick before the rise, the last one without contact:
``speed_down`` (m/s, positive downwards) and ``speed_along`` (m/s, horizontal). Its impact
is the largest normal force that sole's sensor reads from the rise to ``impact_window``
after it (N). The log runs every control tick, so a 100 Hz trace still has them exactly.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TOUCHDOWN_COLUMNS", "TouchdownLog", "touchdown_summary"]

# the columns of TouchdownLog.events()
TOUCHDOWN_COLUMNS = ("t", "foot", "speed_down", "speed_along", "impact")


class TouchdownLog:
    """Touchdowns and re-contacts of ``n_feet`` soles, fed once a control tick.

    Args:
        n_feet: number of soles (their order is the caller's, e.g. ``FOOT_SITES``).
        gap: shortest time without contact before a rise counts as a touchdown, s.
        impact_window: how long after the rise the impact is taken, s.
    """

    def __init__(self, n_feet: int, gap: float = 0.1, impact_window: float = 0.05) -> None:
        self.gap, self.impact_window = gap, impact_window
        self._contact: np.ndarray | None = None  # None before the first tick
        self._last_contact = np.full(n_feet, -np.inf)
        self._velocity = np.zeros((n_feet, 3))
        self._open: list[list[float]] = []  # events whose impact window is still open
        self._events: list[list[float]] = []
        self.recontacts = 0

    def update(
        self, t: float, contact: np.ndarray, velocity: np.ndarray, normal_force: np.ndarray
    ) -> None:
        """One tick: ``contact`` (n,) sensed flags, ``velocity`` (n, 3) the soles' linear
        velocities (world, m/s), ``normal_force`` (n,) the sensed normal forces (N). The
        first tick sets the flags without a touchdown (the soles start on the ground)."""
        contact = np.asarray(contact, bool)
        if self._contact is None:
            self._last_contact[contact] = t
            self._contact, self._velocity = contact, np.array(velocity, float)
            return
        for event in self._open:
            foot = int(event[1])
            if t - event[0] <= self.impact_window + 1e-12:
                event[4] = max(event[4], float(normal_force[foot]))
        self._events += [e for e in self._open if t - e[0] > self.impact_window + 1e-12]
        self._open = [e for e in self._open if t - e[0] <= self.impact_window + 1e-12]
        for foot in np.flatnonzero(contact & ~self._contact):
            if t - self._last_contact[foot] >= self.gap:
                v = self._velocity[foot]
                self._open.append(
                    [t, foot, -v[2], float(np.hypot(v[0], v[1])), float(normal_force[foot])]
                )
            else:
                self.recontacts += 1
        self._last_contact[contact] = t
        self._contact, self._velocity = contact, np.array(velocity, float)

    def events(self) -> np.ndarray:
        """(K, 5) the touchdowns so far, columns :data:`TOUCHDOWN_COLUMNS` (an event whose
        impact window had not closed when the log stopped has its impact so far)."""
        rows = self._events + self._open
        return np.array(rows, float).reshape(-1, len(TOUCHDOWN_COLUMNS))


def touchdown_summary(events: np.ndarray, recontacts: int, t_start: float = 0.0) -> dict:
    """Metrics of the touchdowns from ``t_start`` on (s): their count, the re-contacts of
    the whole run, and median and largest ``speed_down``, ``speed_along`` (m/s) and
    ``impact`` (N); the three are None without a touchdown."""
    events = np.asarray(events, float).reshape(-1, len(TOUCHDOWN_COLUMNS))
    events = events[events[:, 0] >= t_start]
    summary: dict[str, object] = {"count": len(events), "recontacts": int(recontacts)}
    for k, name in enumerate(TOUCHDOWN_COLUMNS[2:], start=2):
        column = events[:, k]
        summary[name] = (
            {"median": float(np.median(column)), "max": float(column.max())}
            if len(column)
            else None
        )
    return summary
