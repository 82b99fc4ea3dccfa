"""Quiet stance that steps: the walking controller standing on a plan of no steps, and,
when a push carries the capture point out of the soles fore or aft, recovery steps, after
which it stands again where it landed.

- **When.** Every tick of a stance (no step planned or under way), the capture point of
  the linear inverted pendulum, ``ξ = c + ċ / ω`` with ``ω = √(g / h)`` (``h`` the
  CoM's height above the soles), is compared along x with the soles in contact: beyond
  their front edges less ``capture_margin``, or behind their back edges plus it, the
  ankles cannot bring the CoM back (Pratt et al., "Capture point", Humanoids 2006) and
  the robot steps.
- **How.** A walk of ``RECOVERY_STEPS`` steps planned in place from the soles where they
  stand (step length 0, the plan's clock started at that tick), the less loaded sole
  first, with the step adaptation on (:mod:`coex_ctrl.gait.step_adaptation`): the pushed
  DCM's error against the walk's servo, which starts at rest, moves the first footprint
  forwards or backwards within ``max_step`` of the stance sole and retimes its
  touchdown; the closing step lands beside it, or further if the DCM still asks. The
  gait's step period and double-support ratio are the recovery's: short, so that the
  first foot lands soon (docs/experiments/043-stepping-in-stance.md).
- **Back to stance.** Once its steps have landed the recovery walk stands on its final
  footprints, as a walk does after its plan; a capture point still outside starts the
  next recovery.
- **Sideways.** Co-Ex has no hip rotation and its step width is the hips' spacing: a
  sideways push is met in the stance alone (the pelvis roll, the hips' abduction
  torques), without a step.

The stance and the recovery walks are made once, at construction (their planned
momentum takes a second or so each), and copied when they start.

Frames: world (z up, x forward); positions m, times s.
"""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np

from coex_ctrl import kinematics
from coex_ctrl.controller import check_state
from coex_ctrl.interface import Command, State
from coex_ctrl.model import RobotModel

from .controller import WalkingConfig, WalkingController
from .phases import SOLE

__all__ = [
    "CAPTURE_MARGIN",
    "MAX_CAPTURE_MARGIN",
    "RECOVERY_STEPS",
    "SteppingController",
    "capture_point",
]

RECOVERY_STEPS = 2  # the step out and the closing step
CAPTURE_MARGIN = 0.02  # m: the capture point this far inside the soles' ends starts a step
MAX_CAPTURE_MARGIN = 0.1  # m


def capture_point(kin: kinematics.Kinematics, v: np.ndarray, ground: float, g: float) -> np.ndarray:
    """(2,) the linear inverted pendulum's capture point ``c + ċ / ω`` (world x, y, m),
    ``ω = √(g / (c_z - ground))``; ``v`` the generalized velocity, ``g`` > 0 in m/s².

    Raises:
        ValueError: the CoM at or below ``ground`` (no pendulum: a fallen robot).
    """
    height = kin.com[2] - ground
    if not height > 0.0:
        raise ValueError(
            f"capture point: the CoM is {height:.3f} m above the ground at {ground:.3f} m; "
            "expected a height above zero"
        )
    omega = np.sqrt(g / height)
    return kin.com[:2] + (kin.J_com[:2] @ v) / omega


class SteppingController:
    """Stands, and steps when pushed out of the soles fore or aft.

    Args:
        model: the controller's model.
        q_posture: (nv - 6,) standing joint posture, rad, both soles flat.
        config: the walking configuration of the stance and of the recovery steps: its
            gait's step period, double-support ratio and the swing's fields are the
            recovery's; its step length, number of steps, start and first swing are not
            used (the stance has no step, a recovery ``RECOVERY_STEPS`` in place, at once,
            the less loaded sole first), and the step adaptation is on in a recovery.
        capture_margin: how far inside the soles' front and back edges the capture point
            may reach before the robot steps, m, in [0, ``MAX_CAPTURE_MARGIN``].

    Raises:
        ValueError: a capture margin out of range, or a back-end that cannot solve the damped
            torso level.

    Attributes:
        walk: the walking controller of the stance or of the recovery under way.
        recoveries: how many recoveries have started.
    """

    def __init__(
        self,
        model: RobotModel,
        q_posture: np.ndarray,
        config: WalkingConfig | None = None,
        capture_margin: float = CAPTURE_MARGIN,
    ) -> None:
        if not 0.0 <= capture_margin <= MAX_CAPTURE_MARGIN:
            raise ValueError(
                f"capture_margin must be in [0, {MAX_CAPTURE_MARGIN}] m, got {capture_margin}"
            )
        self.model, self.capture_margin = model, capture_margin
        cfg = config or WalkingConfig()
        q_posture = np.asarray(q_posture, dtype=float)
        gait = replace(cfg.gait, step_length=0.0, t_start=0.0)
        stance = replace(cfg, gait=replace(gait, n_steps=0))
        self._stance = WalkingController(model, q_posture, stance)
        self._recoveries = {
            side: WalkingController(
                model,
                q_posture,
                replace(
                    cfg,
                    gait=replace(gait, n_steps=RECOVERY_STEPS, first_swing=side),
                    step_adaptation=True,
                ),
            )
            for side in SOLE
        }
        self.walk = self._fresh(self._stance)
        self.recoveries = 0
        self._g = float(-model.gravity[2])

    def _fresh(self, template: WalkingController) -> WalkingController:
        """A copy of a walking controller as built, sharing the (read-only) model."""
        return copy.deepcopy(template, {id(self.model): self.model})

    def standing(self) -> bool:
        """No step is planned or under way: every step of the walk has landed and both
        soles are held."""
        phases = self.walk.phases
        if phases is None:
            return True
        return (
            phases.step_index >= len(phases.plan.steps)
            and phases.swinging is None
            and all(phases.holds(f) for f in SOLE.values())
        )

    def outside(self, state: State, kin: kinematics.Kinematics) -> bool:
        """Whether the capture point is beyond the soles in contact along x, front or
        back, less ``capture_margin`` (all soles when none reports contact); never for a
        CoM at or below the soles, which no step catches."""
        feet = [f for f in SOLE.values() if state.feet[f].contact] or list(SOLE.values())
        contact = self.walk.contacts[feet[0]]
        ends = [
            kin.pos[f][0]
            + kin.rot[f][0, 0] * sx * contact.half_length
            + kin.rot[f][0, 1] * sy * contact.half_width
            for f in feet
            for sx in (-1.0, 1.0)
            for sy in (-1.0, 1.0)
        ]  # the soles' corners along world x
        ground = float(np.mean([kin.pos[f][2] for f in feet]))
        try:
            xi = capture_point(kin, state.v, ground, self._g)
        except ValueError:  # the CoM at or below the soles
            return False
        margin = self.capture_margin
        return not min(ends) + margin <= xi[0] <= max(ends) - margin

    def step(self, state: State) -> Command:
        """One tick: the stance's, or the recovery's, walking controller's command.

        Raises :class:`coex_ctrl.controller.SafeStopError` on a non-finite state.
        """
        check_state(state, self.model)
        if self.standing() and all(state.feet[f].contact for f in SOLE.values()):
            kin = kinematics.compute(self.model, state.q, state.v, list(SOLE.values()))
            if self.outside(state, kin):
                loads = {side: state.feet[f].wrench[2] for side, f in SOLE.items()}
                self.walk = self._fresh(self._recoveries[min(loads, key=loads.get)])
                self.walk.origin = state.t
                self.recoveries += 1
        command = self.walk.step(state)
        diagnostics = {
            **command.diagnostics,
            "stepping": float(not self.standing()),
            "recoveries": self.recoveries,
        }
        return Command(command.tau, diagnostics)
