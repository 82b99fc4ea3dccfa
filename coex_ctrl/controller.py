"""The standing (balance) controller: the task-priority stack in double support.

Levels, highest first (level 0, physics, is :mod:`coex_ctrl.wbc`'s):

1. CoM position over the feet (x and y at the midpoint of the soles in contact, z at its
   initial height);
2. torso (pelvis) orientation upright, heading kept;
3. joint posture (the standing pose);
4. contact wrenches near an even share of the weight.

With both soles flat the pelvis can move only in the sagittal plane, so the CoM's
lateral row and the torso's roll and yaw rows give way where physics forbids them, and
the hierarchy says which: the CoM first. The references follow the contacts the foot
sensors report; a foot that loses contact is ramped out of the problem.

Failure handling: an infeasible or failed QP never raises. The command is then the last
good torques blended towards contact-consistent gravity compensation
(:class:`coex_ctrl.joint_pd.JointPDController` without PD), with the blend weight
halving at every failed tick; failures are counted in the diagnostics
(``qp_failed``, ``qp_status``: 0 optimal, 1 failed, 2 applied with lower levels left
out, infeasible or over the budget; ``qp_budget_hit`` 0 or 1, ``qp_levels_skipped`` and
``qp_iterations``, each tick's). A state with NaN or infinite entries
raises :class:`SafeStopError` with the offending entries named, which ends a run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from coex_ctrl import hqp, kinematics
from coex_ctrl.contacts import FlatFootContact
from coex_ctrl.gains import Gains, check_solver
from coex_ctrl.interface import Command, State
from coex_ctrl.joint_pd import JointPDController
from coex_ctrl.kinematics import Kinematics
from coex_ctrl.model import RobotModel
from coex_ctrl.tasks import ComTask, FramePoseTask, PostureTask, WrenchRegularizationTask
from coex_ctrl.wbc import TaskLevel, WholeBodyQP

__all__ = ["BalanceConfig", "BalanceController", "SafeFallback", "SafeStopError"]

FEET = ("l_sole", "r_sole")


class SafeStopError(RuntimeError):
    """The controller refuses to act on this state (the message says why)."""


class SafeFallback:
    """The command when a solve fails: the last good torques blended towards
    contact-consistent gravity compensation, the blend weight halving per failed tick.

    Args:
        model: the controller's model.
        q_posture: (nv - 6,) joint posture, rad (unused by gravity compensation itself).
    """

    def __init__(self, model: RobotModel, q_posture: np.ndarray) -> None:
        self.gravity = JointPDController(model, q_posture, kp=0.0, kd=0.0)
        self.last_tau: np.ndarray | None = None
        self.blend = 1.0

    def good(self, tau: np.ndarray) -> None:
        """Remember the torques of a successful tick (N m)."""
        self.last_tau, self.blend = tau, 1.0

    def torques(self, q: np.ndarray, in_contact: list[str]) -> np.ndarray:
        """(nv - 6,) torques for a failed tick, N m; ``in_contact``: soles on the ground."""
        tau_g, _ = self.gravity.gravity_torques(q, in_contact)
        if self.last_tau is None:
            return tau_g
        self.blend *= 0.5
        return self.blend * self.last_tau + (1.0 - self.blend) * tau_g


@dataclass(frozen=True)
class BalanceConfig:
    """Gains and options of the balance controller.

    Attributes:
        gains: the stack's shared gains (:class:`coex_ctrl.gains.Gains`).
        mu: friction coefficient used by the contacts.
        solver: HQP back-end; a cascade (:data:`coex_ctrl.gains.DAMPED_SOLVERS`), since the
            torso level is damped.
        dt: control period, s (contact ramps advance by it).
        budget: the solver work of a tick's solve (:class:`coex_ctrl.hqp.Budget`; its
            wall time, if set, counts from the start of :meth:`BalanceController.step`).
    """

    gains: Gains = field(default_factory=Gains)
    mu: float = 0.7
    solver: str = "cascade:daqp"
    dt: float = 0.001
    budget: hqp.Budget = hqp.DEFAULT_BUDGET


def check_state(state: State, model: RobotModel) -> None:
    """Raise :class:`SafeStopError` naming non-finite entries of the state."""
    for name, x in (("q", state.q), ("v", state.v)):
        if not np.isfinite(x).all():
            bad = np.flatnonzero(~np.isfinite(x))
            raise SafeStopError(f"state.{name} has non-finite entries at {bad.tolist()}: safe stop")
    if len(state.q) != model.nq or len(state.v) != model.nv:
        raise SafeStopError(
            f"state has q of {len(state.q)} and v of {len(state.v)} entries; the model "
            f"expects {model.nq} and {model.nv}"
        )


class BalanceController:
    """Double-support balance on the task-priority stack.

    Args:
        model: the controller's model (for a nominal wearer, say).
        q_posture: (nv - 6,) standing joint posture, rad.
        config: gains and options.
    """

    def __init__(
        self, model: RobotModel, q_posture: np.ndarray, config: BalanceConfig | None = None
    ) -> None:
        self.model = model
        self.config = cfg = config or BalanceConfig()
        check_solver(cfg.solver, cfg.gains, "BalanceConfig")
        gains = cfg.gains
        self.contacts = {f: FlatFootContact(f, mu=cfg.mu) for f in FEET}
        self.wbc = WholeBodyQP(
            model, self.contacts, frames=("torso",), solver=cfg.solver, budget=cfg.budget
        )
        # With both soles flat the pelvis cannot translate sideways or yaw, and rolls only
        # at first order (docs/PROTOCOL.md): the CoM task keeps x and z, the torso task
        # roll and pitch. Asking for the lateral CoM would drive the blocked roll mode.
        self.com = ComTask(kp=gains.kp_com, kd=gains.kd_com, axes=("x", "z"))
        self.torso = FramePoseTask(
            "torso",
            kp_orientation=gains.kp_torso,
            kd_orientation=gains.kd_torso,
            axes=("roll", "pitch"),
        )
        self.posture = PostureTask(
            np.asarray(q_posture, dtype=float), gains.kp_posture, gains.kd_posture
        )
        self.wrenches = WrenchRegularizationTask()
        self.levels = [
            TaskLevel("com", [self.com]),
            TaskLevel("torso", [self.torso], damping=gains.torso_damping),
            TaskLevel("posture", [self.posture]),
            TaskLevel("wrenches", [self.wrenches]),
        ]
        self.fallback = SafeFallback(model, q_posture)
        self.com_height: float | None = None
        self.heading: np.ndarray | None = None
        self.failures = 0

    def _references(self, kin: Kinematics, in_contact: list[str]) -> None:
        """CoM over the soles in contact at its first height; torso upright, heading kept."""
        if self.com_height is None:
            self.com_height = float(kin.com[2])
            R = kin.rot["l_sole"]
            yaw = np.arctan2(R[1, 0], R[0, 0])
            c, s = np.cos(yaw), np.sin(yaw)
            self.heading = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        feet = in_contact or list(FEET)
        centre = np.mean([kin.pos[f] for f in feet], axis=0)
        self.com.position = np.array([centre[0], centre[1], self.com_height])
        self.torso.rotation = self.heading

    def step(self, state: State) -> Command:
        check_state(state, self.model)
        in_contact = [f for f in FEET if state.feet[f].contact]
        for f, c in self.contacts.items():
            c.ramp_to(1.0 if f in in_contact else 0.0)
            c.advance(self.config.dt)
        t0 = time.perf_counter()
        kin = kinematics.compute(self.model, state.q, state.v, list(self.wbc.frames))
        kinematics_time = time.perf_counter() - t0
        self._references(kin, in_contact)
        result = self.wbc.solve(state.q, state.v, self.levels, kin=kin, start=t0)
        solved = result.hqp
        # Applied whenever usable: a lower level left out (infeasible at a degenerate
        # vertex, or over the budget) keeps what the levels above decided (note 026).
        ok = solved.usable and np.isfinite(result.tau).all()
        if ok:
            tau = result.tau
            self.fallback.good(tau)
        else:
            self.failures += 1
            tau = self.fallback.torques(state.q, in_contact)
        com = result.kin.com
        diagnostics = {
            "qp_status": 0 if solved.ok else 2 if ok else 1,
            "qp_failed": self.failures,
            "qp_budget_hit": int(solved.budget_hit),
            "qp_levels_skipped": len(solved.skipped),
            "qp_iterations": solved.iterations,
            "solve_time": result.timings["solve"],
            "kinematics_time": kinematics_time,
            "model_time": result.timings["model"],
            "build_time": result.timings["build"],
            "com_ref": self.com.position.copy(),
            "zmp_ref": np.array([self.com.position[0], self.com.position[1], 0.0]),
            "com_error": self.com.position - com,
            "torso_error": self.torso.error(result.kin)[3:],
        }
        for name, r in zip(result.level_names, result.hqp.residuals, strict=True):
            diagnostics[f"residual_{name}"] = r.equality
        return Command(tau, diagnostics)
