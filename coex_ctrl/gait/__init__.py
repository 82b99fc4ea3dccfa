"""Gait generation: footstep plan, ZMP reference, CoM by preview control, swing-foot paths.

Modules: :mod:`coex_ctrl.gait.footsteps` (gait parameters, footsteps and support phases),
:mod:`coex_ctrl.gait.zmp` (the ZMP reference), :mod:`coex_ctrl.gait.preview` (Kajita 2003
preview control of the cart-table model), :mod:`coex_ctrl.gait.swing` (swing-foot
trajectories), :mod:`coex_ctrl.gait.height` (the CoM height, lower in double support),
:mod:`coex_ctrl.gait.step_adaptation` (where and when the swing foot lands, from the DCM).
World frame: z up, x forward, y left; SI units.
"""

from coex_ctrl.gait.footsteps import (
    Footstep,
    FootstepPlan,
    GaitParameters,
    Phase,
    plan_footsteps,
    shift_steps,
)
from coex_ctrl.gait.height import com_height
from coex_ctrl.gait.preview import PreviewController
from coex_ctrl.gait.step_adaptation import StepAdaptation, StepBounds, StepWeights, adapt_step
from coex_ctrl.gait.swing import SwingTrajectory, minimum_jerk, swing_trajectory
from coex_ctrl.gait.zmp import zmp_reference

__all__ = [
    "Footstep",
    "FootstepPlan",
    "GaitParameters",
    "Phase",
    "PreviewController",
    "StepAdaptation",
    "StepBounds",
    "StepWeights",
    "SwingTrajectory",
    "adapt_step",
    "com_height",
    "minimum_jerk",
    "plan_footsteps",
    "shift_steps",
    "swing_trajectory",
    "zmp_reference",
]
