"""The task-priority stack's gains, shared by the balance and walking controllers.

Each motion task asks for ``a_des = a_ref + kp e + kd (ẋ_ref - ẋ)`` (:mod:`coex_ctrl.tasks`):
stiffness ``kp`` in 1/s², damping ``kd`` in 1/s; ``kd = 2 sqrt(kp)`` is critically
damped. A scenario's ``[gains]`` section sets these fields by the same names.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from coex_ctrl.hqp import SOLVERS

__all__ = ["DAMPED_SOLVERS", "Gains", "check_solver"]

# The HQP back-ends that take a damped level: the cascades, not DAQP's native hierarchy.
DAMPED_SOLVERS = tuple(s for s in SOLVERS if s.startswith("cascade:"))


@dataclass(frozen=True)
class Gains:
    """Gains of the stack's shared tasks.

    Attributes:
        kp_com, kd_com: the CoM task (or CMC's linear momentum PD, per unit mass).
        kp_torso, kd_torso: the torso (pelvis) orientation task.
        kp_posture, kd_posture: the joint posture task.
        torso_damping: damping λ of the torso's roll level (normalised rows, rad/s²): its
            roll row meets the roll mode that two flat soles block at second order, where
            an undamped least squares asks for large pitch motions for a tiny roll
            (docs/experiments/009-stance-balance.md).

    Raises:
        ValueError: a negative or non-finite field, naming it.
    """

    kp_com: float = 100.0
    kd_com: float = 20.0
    kp_torso: float = 100.0
    kd_torso: float = 20.0
    kp_posture: float = 25.0
    kd_posture: float = 10.0
    torso_damping: float = 0.05

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, int | float) and 0.0 <= value < float("inf")):
                raise ValueError(f"Gains.{f.name} must be a finite number >= 0, got {value!r}")


def check_solver(solver: str, gains: Gains, owner: str) -> None:
    """Refuse a back-end that cannot solve the stack's damped torso level.

    Raises:
        ValueError: ``solver`` is DAQP's native hierarchy while ``gains.torso_damping``
            is positive, naming ``owner`` (the config class) and the back-ends that work.
    """
    if solver in SOLVERS and solver not in DAMPED_SOLVERS and gains.torso_damping > 0:
        raise ValueError(
            f"{owner}: the torso level is damped (torso_damping = {gains.torso_damping}); "
            f"DAQP's native hierarchy ({solver!r}) has no damping: use a cascade back-end "
            f"({', '.join(DAMPED_SOLVERS)})"
        )
