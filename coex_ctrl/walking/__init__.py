"""Walking on the task-priority stack: the phase machine, the references, the stack and
the controller that ties them (:class:`WalkingController`).

Modules: :mod:`~coex_ctrl.walking.phases` (contacts, swing, touchdown detection),
:mod:`~coex_ctrl.walking.references` (ZMP, preview-servo CoM, CoM height, DCM step
adjustment), :mod:`~coex_ctrl.walking.stack` (phase and references to task levels),
:mod:`~coex_ctrl.walking.controller` (the tick), :mod:`~coex_ctrl.walking.stop` (a failed
motor, the controlled stop), :mod:`~coex_ctrl.walking.stepping` (a stance that steps when
pushed, :class:`SteppingController`).
"""

from coex_ctrl.controller import SafeStopError
from coex_ctrl.walking.controller import WalkingConfig, WalkingController
from coex_ctrl.walking.phases import PHASES
from coex_ctrl.walking.stepping import SteppingController

__all__ = ["PHASES", "SafeStopError", "SteppingController", "WalkingConfig", "WalkingController"]
