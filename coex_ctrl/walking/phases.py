"""The walking phase machine: which soles the stack holds, which one swings, and when.

Double support, left support, right support, on a footstep plan run in *plan time*
``τ = t - origin - delay``, where ``origin`` is the clock at the plan's time 0 and
``delay`` grows while a late touchdown is awaited.

- **Liftoff.** A sole leaves the problem through its contact ramp: its normal-force bound
  falls from its sensed load to zero over ``ramp_time`` before the plan's liftoff (a sole
  being released keeps its bounded wrench but leaves the physics level's stance rows,
  :mod:`coex_ctrl.contacts`), then it swings along a quintic path
  (:func:`coex_ctrl.gait.swing_trajectory`) from where it really lifted off to its
  footprint on the ground, the last ``landing_time`` of it a straight descent at
  ``landing_speed`` that passes the ground ``landing_lead`` before the planned touchdown
  (docs/experiments/031-slow-landing.md).
- **Touchdown.** Detected by the sole's sensor once half of the swing has passed and the
  sole is within ``touchdown_radius`` of its footprint (early touchdown: the swing ends
  there; a contact further away is a scuff and the swing goes on,
  docs/experiments/005-touchdown-radius.md), or, at the planned time without contact,
  after waiting at most ``max_delay`` (late touchdown: the plan waits, the swing target
  held at its planned-time value, just below the ground, still moving down at
  ``landing_speed``; a contact then counts wherever it is).
- **A retimed touchdown.** The step adaptation sets :attr:`PhaseMachine.rate`, how fast
  plan time runs through the rest of a swing (above 1 the touchdown comes earlier, below
  later); everything planned in plan time (the ZMP, the CoM, the swing path) keeps its
  shape and is run faster or slower, and the swing's velocity and acceleration targets
  are scaled to the clock (:meth:`PhaseMachine.swing_target`). The rate is back to 1 at
  the touchdown.
- **A lost stance sole.** A planned stance sole that its sensor sees off the ground for
  ``sensor_ticks`` ticks is released, brought back down level and taken back when it
  touches again; it keeps its horizontal place meanwhile
  (docs/experiments/016-sole-release.md).
- **A suspect sensor.** When that happens while no sole's sensor reports contact, the
  sensors cannot all be right (nothing would carry the robot): the sole is held and its
  sensor is suspect (:attr:`PhaseMachine.suspect`), and a suspect sensor is not believed
  off the ground until it has reported contact for ``TRUST_TIME`` without a break (a
  sensor that drops readings now and then stays suspect through the double support that
  follows, where the other sole's contact would otherwise let its sole be released). So
  is the sensor of a swing sole whose touchdown was forced after ``max_delay`` with the
  sole, by the kinematics, within ``SUSPECT_HEIGHT`` of the floor
  (docs/experiments/041-dead-foot-sensor.md).
- **A stop.** :meth:`PhaseMachine.stop` ends the walk where it is: no further liftoff (a
  sole being released for one is taken back), and a swinging sole comes straight down
  from where it is at ``descent_speed``, its first contact its touchdown
  (docs/experiments/042-controlled-stop.md).

Frames: world (z up, x forward); positions m, times s.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from coex_ctrl.contacts import FlatFootContact
from coex_ctrl.gait import FootstepPlan, swing_trajectory
from coex_ctrl.gait.swing import SwingSample, SwingTrajectory
from coex_ctrl.interface import State
from coex_ctrl.kinematics import Kinematics

__all__ = ["PHASES", "SOLE", "PhaseMachine", "PhaseTiming", "swing_path"]

SOLE = {"left": "l_sole", "right": "r_sole"}
SUSPECT_HEIGHT = 0.005  # m: a forced touchdown this close to the floor suspects the sensor
TRUST_TIME = 0.05  # s of unbroken contact readings that clear a suspect sensor
STOP_DEPTH = 0.01  # m: how far below the floor a stopping swing's target comes to rest
PHASES = {"double": 0, "left": 1, "right": 2}  # the "phase" diagnostic's values


class PhaseTiming(Protocol):
    """What the phase machine reads of the walking configuration (s, m, m/s)."""

    ramp_time: float
    clearance: float
    landing_time: float
    landing_speed: float
    landing_lead: float
    touchdown_radius: float
    max_delay: float
    descent_speed: float
    sensor_ticks: int
    dt: float


def swing_path(
    config: PhaseTiming, p0: np.ndarray, p1: np.ndarray, t0: float, t1: float
) -> SwingTrajectory:
    """The swing from ``p0`` at ``t0`` to the footprint ``p1`` at ``t1`` (world, m; plan
    times, s): :func:`coex_ctrl.gait.swing_trajectory` with the configuration's clearance
    and landing."""
    cfg = config
    return swing_trajectory(
        p0, p1, t0, t1, cfg.clearance, cfg.landing_time, cfg.landing_speed, cfg.landing_lead
    )


class PhaseMachine:
    """Contacts and swing of a walk on ``plan``.

    Args:
        plan: the footstep plan (world, m and s); the step adaptation replaces it when
            it moves a footprint.
        contacts: the two soles' contacts, keyed by sole frame; the machine ramps them.
        ground: height of the floor under the initial soles, m.
        config: the walking configuration (:class:`PhaseTiming`'s fields).
        origin: the clock at the plan's time 0, s.

    Attributes:
        delay: how far plan time lags the clock, s.
        rate: plan time's rate against the clock in this swing (module docstring).
        tau: the plan time of the last :meth:`update`, s.
        step_index: the next step to take (or the one swinging).
        swinging: the side in the air, or None.
        swing_path: the swing's path, a function of plan time, or None.
        landed: step index -> (3,) sole position at its touchdown, m.
        landing_error: horizontal distance of the last touchdown from its footprint, m.
        suspect: sole frame -> whether its sensor is suspect (module docstring).
        stopped: whether :meth:`stop` has ended the walk.
    """

    def __init__(
        self,
        plan: FootstepPlan,
        contacts: dict[str, FlatFootContact],
        ground: float,
        config: PhaseTiming,
        origin: float = 0.0,
    ) -> None:
        self.plan = plan
        self.origin = origin
        self.contacts = contacts
        self.ground = ground
        self.config = config
        self.delay = 0.0
        self.waiting_since: float | None = None  # the clock when a late touchdown's wait began
        self.rate = 1.0
        self.tau = -np.inf
        self.step_index = 0
        self.swinging: str | None = None
        self.swing_path: SwingTrajectory | None = None
        self.disagree = dict.fromkeys(SOLE.values(), 0)  # ticks the sensor contradicts
        self.suspect = dict.fromkeys(SOLE.values(), False)
        self.agree = dict.fromkeys(SOLE.values(), 0)  # consecutive ticks the sensor read contact
        self.landed: dict[int, np.ndarray] = {}
        self.landing_error = np.nan
        self.stopped = False
        self._descent: tuple[np.ndarray, float] | None = None  # a stopping swing's start

    def update(
        self,
        t: float,
        state: State,
        kin: Kinematics,
    ) -> float:
        """Switch contacts and swing at time ``t`` (s); returns the plan time."""
        cfg = self.config
        self.delay += (1.0 - self.rate) * cfg.dt
        tau = t - self.origin - self.delay
        steps = self.plan.steps
        if self.swinging is None and self.step_index < len(steps) and not self.stopped:
            step = steps[self.step_index]
            contact = self.contacts[SOLE[step.side]]
            t_lift = step.t_liftoff
            if tau >= t_lift - cfg.ramp_time:  # a suspect sensor's load is not believed
                sole = SOLE[step.side]
                contact.ramp_to(0.0, None if self.suspect[sole] else state.feet[sole].wrench[2])
            if contact.weight == 0.0 and tau >= t_lift:
                self.swinging = step.side
                p0 = kin.pos[SOLE[step.side]].copy()
                p1 = np.array([*step.position, self.ground])
                self.swing_path = swing_path(cfg, p0, p1, t_lift, step.t_touchdown)
        elif self.swinging is not None:
            step = steps[self.step_index]
            sole = SOLE[step.side]
            half = tau >= 0.5 * (step.t_liftoff + step.t_touchdown)
            late = tau >= step.t_touchdown
            if late and self.waiting_since is None:
                self.waiting_since = t
            waited = 0.0 if self.waiting_since is None else t - self.waiting_since
            if late and not state.feet[sole].contact and waited < cfg.max_delay - 1e-12:
                self.rate = 1.0
                self.delay += cfg.dt  # the plan waits for the foot
                tau = t - self.origin - self.delay
            near = np.linalg.norm(kin.pos[sole][:2] - step.position) <= cfg.touchdown_radius
            landed = state.feet[sole].contact and (late or (half and near) or self.stopped)
            if landed or (late and waited >= cfg.max_delay):
                if not landed and kin.pos[sole][2] - self.ground <= SUSPECT_HEIGHT:
                    self.suspect[sole] = True
                self.contacts[sole].ramp_to(1.0)
                self.landed[self.step_index] = kin.pos[sole].copy()
                self.landing_error = float(np.linalg.norm(kin.pos[sole][:2] - step.position))
                self.swinging = None
                self.swing_path = None
                self._descent = None
                self.rate = 1.0
                self.waiting_since = None
                self.step_index += 1
        self.tau = tau
        self._follow_sensors(state)
        for c in self.contacts.values():
            c.advance(cfg.dt)
        return tau

    def swing_target(self, tau: float) -> SwingSample:
        """The swing path at plan time ``tau``: position (m), and velocity (m/s) and
        acceleration (m/s²) on the clock, at :attr:`rate`; after a stop, the descent."""
        if self._descent is not None:
            start, tau0 = self._descent
            speed = self.config.descent_speed
            pos = start.copy()
            pos[2] = max(start[2] - speed * (tau - tau0), self.ground - STOP_DEPTH)
            vel = np.array([0.0, 0.0, -speed if pos[2] > self.ground - STOP_DEPTH else 0.0])
            return pos, vel, np.zeros(3)
        pos, vel, acc = self.swing_path(tau)
        return pos, self.rate * vel, self.rate**2 * acc

    def stop(self, kin: Kinematics) -> None:
        """End the walk here (module docstring): no further liftoff, a sole being
        released for one taken back, a swinging sole brought straight down from its
        position in ``kin``."""
        self.stopped = True
        self.rate = 1.0
        if self.swinging is not None:
            self._descent = (kin.pos[SOLE[self.swinging]].copy(), self.tau)
        elif self.step_index < len(self.plan.steps):
            self.contacts[SOLE[self.plan.steps[self.step_index].side]].ramp_to(1.0)

    def lifting(self, sole: str) -> bool:
        """The sole is being released for its planned liftoff and not yet swinging (its
        ramp may already have reached zero a tick before the swing starts)."""
        if self.swinging is not None or self.step_index >= len(self.plan.steps) or self.stopped:
            return False
        step = self.plan.steps[self.step_index]
        return SOLE[step.side] == sole and self.tau >= step.t_liftoff - self.config.ramp_time

    def _follow_sensors(self, state: State) -> None:
        """Release a planned stance sole its sensor sees off the ground, and take it back
        once it touches again; each change needs ``sensor_ticks`` consecutive readings.
        A sensor that would release a sole while no sole reports contact is suspect, and
        its sole held, until it has reported contact for ``TRUST_TIME`` (module docstring)."""
        unloaded = not any(f.contact for f in state.feet.values())
        for sole in SOLE.values():
            self.agree[sole] = self.agree[sole] + 1 if state.feet[sole].contact else 0
            if self.agree[sole] * self.config.dt >= TRUST_TIME - 1e-12:
                self.suspect[sole] = False
        for side, sole in SOLE.items():
            if side == self.swinging or self.lifting(sole):
                self.disagree[sole] = 0
                continue
            contact = self.contacts[sole]
            held = contact.target > 0.0
            if state.feet[sole].contact != held:
                self.disagree[sole] += 1
            else:
                self.disagree[sole] = 0
            if self.disagree[sole] >= self.config.sensor_ticks:
                if held and (unloaded or self.suspect[sole]):
                    self.suspect[sole] = True
                else:
                    contact.ramp_to(0.0 if held else 1.0, state.feet[sole].wrench[2])
                self.disagree[sole] = 0

    def holds(self, sole: str) -> bool:
        """The physics level holds this sole still (in contact, not being released)."""
        contact = self.contacts[sole]
        return contact.weight > 0.0 and not contact.releasing

    def swinging_sole(self) -> str | None:
        """The frame of the sole in the air, or None."""
        return SOLE.get(self.swinging)

    def phase(self) -> str:
        """ "double", or the side of the single support."""
        if self.swinging is None:
            return "double"
        return "left" if self.swinging == "right" else "right"
