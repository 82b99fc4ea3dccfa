"""Locomotion feedback on top of the task-priority stack: ZIF, BAC and CMC.

Each module holds one controller; all three read the same :class:`FeedbackSignals` every
tick and return a :class:`CentroidalCommand`: the levels that take the place of the stack's
CoM level (a CoM task for ZIF and BAC, momentum-rate tasks for CMC), plus the CoM
reference they ended up tracking and their own diagnostics.

* ``zif`` (:mod:`coex_ctrl.feedback.zif`): ZMP impedance feedback, a virtual
  mass-spring-damper driven by the ZMP error that shifts the CoM reference.
* ``bac`` (:mod:`coex_ctrl.feedback.bac`): admittance control, DCM feedback to a desired
  ZMP and a CoM admittance on the measured ZMP error, plus the double-support force split.
* ``cmc`` (:mod:`coex_ctrl.feedback.cmc`): centroidal momentum control, desired linear and
  angular momentum rates through the centroidal momentum matrix.
"""

from coex_ctrl.feedback.bac import AdmittanceFeedback
from coex_ctrl.feedback.base import CentroidalCommand, Feedback, FeedbackSignals, com_task
from coex_ctrl.feedback.cmc import MomentumFeedback
from coex_ctrl.feedback.zif import ZmpImpedanceFeedback

__all__ = [
    "FEEDBACKS",
    "AdmittanceFeedback",
    "CentroidalCommand",
    "Feedback",
    "FeedbackSignals",
    "MomentumFeedback",
    "ZmpImpedanceFeedback",
    "com_task",
    "make_feedback",
]

FEEDBACKS = {"zif": ZmpImpedanceFeedback, "bac": AdmittanceFeedback, "cmc": MomentumFeedback}


def make_feedback(name: str, mass: float, kp_com: float, kd_com: float) -> Feedback:
    """The feedback controller called ``name`` for a robot of ``mass`` kg.

    Args:
        kp_com (1/s²), kd_com (1/s): gains of the CoM task (ZIF, BAC) or of the linear
            momentum PD per unit mass (CMC).
    """
    if name not in FEEDBACKS:
        raise ValueError(f"unknown feedback {name!r}; expected one of {sorted(FEEDBACKS)}")
    return FEEDBACKS[name](mass=mass, kp_com=kp_com, kd_com=kd_com)
