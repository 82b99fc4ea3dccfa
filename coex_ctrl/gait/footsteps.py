"""Footstep plan: gait parameters, the footsteps and the support phases of a straight walk.

Frames and units: world frame (z up, x forward, y left); positions are the sole centres on
the ground, (x, y) in m; times in s.

The walk goes straight along world +x. Before ``t_start`` both feet stand still (quiet
double stance). Step ``k`` (k = 0 .. n_steps - 1) occupies ``[t_k, t_k + step_period)`` with
``t_k = t_start + k * step_period``: first a double-support part of
``double_support_ratio * step_period`` (the weight moves to the next stance foot), then the
swing, from liftoff to touchdown. The feet alternate, starting with ``first_swing``. After
the last touchdown both feet stand side by side in a final double stance of one step period.

Foot placement: the feet land on two lines ``step_width`` apart, centred on the initial
feet midpoint; ``x0`` is the initial feet midpoint along x. Footprint ``k < n_steps - 1``
lands at ``x0 + (k + 1) * step_length``, so successive footprints are always
``step_length`` apart. The first and last steps are half steps: their swing foot travels
``step_length`` instead of ``2 * step_length``, the last one landing beside the other foot.
The total forward distance of the feet midpoint is ``(n_steps - 1) * step_length``.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Footstep", "FootstepPlan", "GaitParameters", "Phase", "plan_footsteps", "shift_steps"]

SIDES = ("left", "right")


def _check_range(name: str, value: float, low: float, high: float, unit: str) -> None:
    """Raise ValueError unless ``low <= value <= high``."""
    if not low <= value <= high:
        raise ValueError(f"{name} must be in [{low}, {high}] {unit}, got {value}")


@dataclass(frozen=True)
class GaitParameters:
    """Parameters of a straight walk.

    Attributes:
        step_length: forward distance between successive footprints, m, in [0, 0.6].
        step_width: lateral distance between the left and right foot centre lines, m,
            in [0.05, 0.5].
        step_period: duration of one step (double support + swing), s, in [0.2, 5].
        double_support_ratio: fraction of the step period in double support, in [0.05, 0.95].
        n_steps: number of steps, in [0, 1000] (0: a quiet stance).
        t_start: duration of the initial quiet double stance, s, in [0, 100].
        first_swing: the foot that swings first, "left" or "right".
    """

    step_length: float = 0.193
    step_width: float = 0.176
    step_period: float = 0.6
    double_support_ratio: float = 0.45
    n_steps: int = 10
    t_start: float = 2.75
    first_swing: str = "right"

    def __post_init__(self) -> None:
        """Validate the parameters (ValueError naming the field and its range)."""
        _check_range("step_length", self.step_length, 0.0, 0.6, "m")
        _check_range("step_width", self.step_width, 0.05, 0.5, "m")
        _check_range("step_period", self.step_period, 0.2, 5.0, "s")
        _check_range("double_support_ratio", self.double_support_ratio, 0.05, 0.95, "")
        if not isinstance(self.n_steps, int | np.integer) or isinstance(self.n_steps, bool):
            raise ValueError(f"n_steps must be an integer in [0, 1000], got {self.n_steps!r}")
        _check_range("n_steps", self.n_steps, 0, 1000, "")
        _check_range("t_start", self.t_start, 0.0, 100.0, "s")
        if self.first_swing not in SIDES:
            raise ValueError(f"first_swing must be 'left' or 'right', got {self.first_swing!r}")

    @property
    def double_support_time(self) -> float:
        """Duration of the double-support part of a step, s."""
        return self.double_support_ratio * self.step_period


@dataclass(frozen=True, eq=False)
class Footstep:
    """One step of a foot.

    Attributes:
        side: the swinging foot, "left" or "right".
        position: (2,) world (x, y) of the sole centre at touchdown, m.
        start: (2,) world (x, y) of the sole centre before liftoff, m.
        t_liftoff: liftoff time, s.
        t_touchdown: touchdown time, s.
    """

    side: str
    position: np.ndarray
    start: np.ndarray
    t_liftoff: float
    t_touchdown: float


@dataclass(frozen=True, eq=False)
class Phase:
    """A support phase over ``[t_begin, t_end)``.

    Attributes:
        t_begin, t_end: phase bounds, s.
        kind: "double" (both feet down) or the single support foot, "left" or "right".
        feet: the feet on the ground, side -> (2,) world (x, y) sole centre, m.
    """

    t_begin: float
    t_end: float
    kind: str
    feet: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class FootstepPlan:
    """The footsteps and the contiguous support phases of a walk, from t = 0 to ``duration``.

    Attributes:
        params: the gait parameters.
        steps: the steps in time order.
        phases: the support phases in time order, covering [0, duration).
    """

    params: GaitParameters
    steps: tuple[Footstep, ...]
    phases: tuple[Phase, ...]

    @property
    def duration(self) -> float:
        """End time of the plan (end of the final double stance), s."""
        return self.phases[-1].t_end

    def phase_index_at(self, t: float) -> int:
        """Index of the phase containing time ``t`` (s), clamped to the first and last."""
        starts = [phase.t_begin for phase in self.phases]
        return max(bisect.bisect_right(starts, t) - 1, 0)

    def phase_at(self, t: float) -> Phase:
        """The phase containing time ``t`` (s), clamped to the first and last phases."""
        return self.phases[self.phase_index_at(t)]

    def support_feet_at(self, t: float) -> dict[str, np.ndarray]:
        """The feet on the ground at time ``t`` (s): side -> (2,) world sole centre, m."""
        return {side: pos.copy() for side, pos in self.phase_at(t).feet.items()}


def plan_footsteps(params: GaitParameters, left0: np.ndarray, right0: np.ndarray) -> FootstepPlan:
    """Plan a straight walk along world +x from the initial feet.

    Args:
        params: the gait parameters.
        left0, right0: (2,) initial world (x, y) sole centres of the left and right feet, m.

    Returns:
        The plan (see the module docstring for the timing and the placement).
    """
    feet = {"left": np.asarray(left0, dtype=float), "right": np.asarray(right0, dtype=float)}
    for side, pos in feet.items():
        if pos.shape != (2,) or not np.all(np.isfinite(pos)):
            raise ValueError(f"{side}0 must be a finite (2,) position, got {pos!r}")
    x0, y_mid = 0.5 * (feet["left"] + feet["right"])
    lateral = {"left": y_mid + 0.5 * params.step_width, "right": y_mid - 0.5 * params.step_width}
    targets = []
    swing = params.first_swing
    for k in range(params.n_steps):
        x = x0 + min(k + 1, params.n_steps - 1) * params.step_length
        targets.append(np.array([x, lateral[swing]]))
        swing = "left" if swing == "right" else "right"
    return _assemble(params, feet, targets)


def shift_steps(
    plan: FootstepPlan, first: int, offset: np.ndarray, count: int | None = None
) -> FootstepPlan:
    """The plan with ``count`` footprints from ``first`` on moved by ``offset``, timing
    unchanged.

    A footstep adjustment: the steps from a moved footprint start there, the phases'
    support feet follow, the other footprints stay.

    Args:
        plan: the plan to change.
        first: index of the first footprint to move, in [0, number of steps).
        offset: (2,) world (x, y) displacement, m.
        count: how many footprints to move (>= 1); None: all from ``first`` on.
    """
    offset = np.asarray(offset, dtype=float)
    if offset.shape != (2,) or not np.all(np.isfinite(offset)):
        raise ValueError(f"offset must be a finite (2,) displacement, got {offset!r}")
    if not 0 <= first < len(plan.steps):
        raise ValueError(f"first must be a step index in [0, {len(plan.steps)}), got {first}")
    if count is not None and count < 1:
        raise ValueError(f"count must be >= 1 or None, got {count}")
    last = len(plan.steps) if count is None else first + count
    targets = [
        step.position + (offset if first <= k < last else 0.0) for k, step in enumerate(plan.steps)
    ]
    return _assemble(plan.params, plan.phases[0].feet, targets)


def _assemble(
    params: GaitParameters, feet0: dict[str, np.ndarray], targets: list[np.ndarray]
) -> FootstepPlan:
    """Steps and support phases of the footprints ``targets`` (the feet alternate from
    ``params.first_swing``) from the initial feet ``feet0``, on the gait's clock."""
    feet = dict(feet0)
    t_ds, period = params.double_support_time, params.step_period
    phases = [Phase(0.0, params.t_start, "double", dict(feet))]
    steps = []
    swing = params.first_swing
    for k, target in enumerate(targets):
        stance = "left" if swing == "right" else "right"
        t_k = params.t_start + k * period
        steps.append(Footstep(swing, target, feet[swing], t_k + t_ds, t_k + period))
        phases.append(Phase(t_k, t_k + t_ds, "double", dict(feet)))
        phases.append(Phase(t_k + t_ds, t_k + period, stance, {stance: feet[stance]}))
        feet[swing] = target
        swing = stance
    t_end = params.t_start + len(targets) * period
    phases.append(Phase(t_end, t_end + period, "double", dict(feet)))
    if params.t_start == 0.0:
        phases.pop(0)
    return FootstepPlan(params, tuple(steps), tuple(phases))
