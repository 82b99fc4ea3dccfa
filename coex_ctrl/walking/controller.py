"""The walking controller: a footstep plan walked on the task-priority stack.

Every tick: the kinematics of the stack's frames (Table I); the phase machine
(:mod:`coex_ctrl.walking.phases`) switches contacts and swing in plan time; the references
(:mod:`coex_ctrl.walking.references`) step the preview servo; the feedback law
(:mod:`coex_ctrl.feedback`: ZIF, BAC or CMC) turns them and the measured ZMP, CoM and
momentum into the CoM level; the stack (:mod:`coex_ctrl.walking.stack`) orders the levels
and :class:`coex_ctrl.wbc.WholeBodyQP` solves them for the torques.

Frames: world (z up, x forward); the plan walks along +x from the initial feet, its step
width the measured distance between the initial sole lines.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field, replace

import numpy as np

from coex_ctrl import hqp, kinematics
from coex_ctrl.contacts import FlatFootContact
from coex_ctrl.controller import SafeFallback, check_state
from coex_ctrl.feedback import Feedback, FeedbackSignals, make_feedback
from coex_ctrl.gains import Gains, check_solver
from coex_ctrl.gait import (
    FootstepPlan,
    GaitParameters,
    StepBounds,
    adapt_step,
    plan_footsteps,
    shift_steps,
)
from coex_ctrl.interface import Command, State
from coex_ctrl.model import RobotModel
from coex_ctrl.wbc import WholeBodyQP

from .phases import PHASES, SOLE, PhaseMachine, swing_path
from .planned_momentum import PlannedMomentum
from .references import GaitReferences
from .stack import Support, WalkingTasks, walking_levels
from .stop import ControlledStop

__all__ = ["WalkingConfig", "WalkingController"]


REACH_TOLERANCE = 0.01  # m: the planned walk's largest sole or CoM error the legs may leave
SHORTENING = 0.95  # each try's step length over the last one's, where they leave more
MAX_SHORTENINGS = 6
FREEZE = 0.03  # s: the step adaptation's last change this long before the swing's travel ends
MAX_RATE = 1.2  # plan time at most this much faster than the clock in an adapted swing


@dataclass(frozen=True)
class WalkingConfig:
    """Gait, gains and options of the walking controller.

    Attributes:
        gait: footstep plan parameters (the step width is replaced by the measured
            distance between the initial sole lines).
        feedback: "zif", "bac" or "cmc" (:mod:`coex_ctrl.feedback`).
        gains: the stack's shared gains (:class:`coex_ctrl.gains.Gains`).
        clearance: swing-foot height at mid-swing, m
            (docs/experiments/004-swing-path.md).
        com_dip: how far the CoM height reference comes down in each double support, m
            (0: the standing CoM height throughout;
            docs/experiments/003-bent-knees-com-dip.md).
        landing_time: the swing's last part, a straight descent over the footprint, s
            (:func:`coex_ctrl.gait.swing_trajectory`;
            docs/experiments/031-slow-landing.md).
        landing_speed: the speed of that descent, m/s.
        landing_lead: how long before the planned touchdown the descent passes the
            ground, s, so that the sole lands (and its sensor reports contact) by then.
        step_adaptation: adapt the swing's footprint along x and its touchdown time to the
            measured DCM (:mod:`coex_ctrl.gait.step_adaptation`; off: the plan's).
        adaptation_dead_band: the DCM error, against the servo's, that the adaptation
            leaves to the feedback law, m: it answers only the part beyond
            (docs/experiments/039-step-adaptation.md).
        max_step: the farthest a footprint may land from the stance sole along x, m.
        swing_min, swing_max: the shortest and longest swing, liftoff to touchdown, s.
        kp_swing, kd_swing: swing-sole position and orientation task, 1/s², 1/s: stiff
            enough that the sole follows its slow landing on a model whose legs are not
            the wearer's (docs/experiments/031-slow-landing.md).
        ramp_time: contact force ramp at liftoff and touchdown, s.
        sole_load: the largest normal force of a sole in full contact, in the model's
            weights ``m g``; the ramps scale it, so that a sole being added carries at
            most that share of it, and a sole being released at most its ramp weight
            times the load it had when its release began
            (:class:`coex_ctrl.contacts.FlatFootContact`;
            docs/experiments/032-liftoff-and-leg-momentum.md).
        zmp_inset: how far inside the sole centre lines the single-support ZMP reference
            lies, m (docs/experiments/002-zmp-inset.md).
        descent_speed: how fast a lost stance sole is brought back down, m/s.
        touchdown_radius: how close to its footprint (horizontally, m) a swing sole must be
            for a contact before the planned touchdown to end the swing
            (docs/experiments/005-touchdown-radius.md).
        sensor_ticks: consecutive ticks a foot sensor must contradict a stance contact
            before it is released (or taken back).
        sole_damping: velocity damping of the stance-sole rows, 1/s
            (:class:`coex_ctrl.wbc.WholeBodyQP`).
        joint_limit_horizon: the horizon of the joint-limit acceleration bounds, s
            (:class:`coex_ctrl.wbc.WholeBodyQP`): at 0.1 s the trailing knee's bound, as it
            straightens at the liftoff, took the CoM level's freedom in single support
            (docs/experiments/033-planned-momentum.md).
        max_delay: longest wait for a late touchdown before the contact is forced, s.
        motor_ticks, motor_share, motor_floor, motor_lag: a motor that delivers less than
            each of its last ``motor_lag + 1`` commands by more than ``motor_share`` of it
            plus ``motor_floor`` (N m) on ``motor_ticks`` consecutive ticks has failed
            (:class:`coex_ctrl.motors.MotorMonitor`); the stack then keeps to what it
            still delivers.
        motor_stop: a failed motor that delivers less than this share of its limit stops
            the walk: no further liftoff, the swing sole (if any) lands, and from the tick
            both soles report contact the balance controller holds the robot in double
            support (:class:`coex_ctrl.controller.BalanceController`, the posture and
            gains of the walk; docs/experiments/042-controlled-stop.md).
        preview_time: preview horizon of the CoM servo, s.
        mu: friction coefficient of the contacts.
        solver: HQP back-end; a cascade (:data:`coex_ctrl.gains.DAMPED_SOLVERS`), since the
            torso's roll level is damped.
        dt: control period, s.
        budget: the solver work of a tick's solve (:class:`coex_ctrl.hqp.Budget`; its
            wall time, if set, counts from the start of :meth:`WalkingController.step`).
            Each tick's diagnostics say whether it was hit (``qp_budget_hit``, 0 or 1),
            how many levels were skipped (``qp_levels_skipped``, infeasible or over the
            budget) and how many DAQP iterations the solve took (``qp_iterations``).
    """

    gait: GaitParameters = field(default_factory=GaitParameters)
    feedback: str = "zif"
    gains: Gains = field(default_factory=Gains)
    clearance: float = 0.025
    com_dip: float = 0.0
    step_adaptation: bool = False
    adaptation_dead_band: float = 0.02
    max_step: float = 0.25
    swing_min: float = 0.2
    swing_max: float = 0.5
    kp_swing: float = 1600.0
    kd_swing: float = 80.0
    ramp_time: float = 0.05
    sole_load: float = 2.5
    zmp_inset: float = 0.040
    landing_time: float = 0.03
    landing_speed: float = 0.04
    landing_lead: float = 0.015
    descent_speed: float = 0.2
    touchdown_radius: float = 0.06
    sensor_ticks: int = 2
    sole_damping: float = 20.0
    joint_limit_horizon: float = 0.05
    max_delay: float = 0.15
    motor_ticks: int = 5
    motor_share: float = 0.2
    motor_floor: float = 5.0
    motor_lag: int = 2
    motor_stop: float = 0.25
    preview_time: float = 1.6
    mu: float = 0.7
    solver: str = "cascade:daqp"
    dt: float = 0.001
    budget: hqp.Budget = hqp.DEFAULT_BUDGET


class WalkingController:
    """Walks a footstep plan on the task-priority stack.

    The plan, the references and the tasks are made at the first tick, from the measured
    soles and CoM, the CoM's height that of ``q_posture``; the planned walk's angular
    momentum (:class:`coex_ctrl.walking.planned_momentum.PlannedMomentum`, for the preview
    servo's reference) at construction, from the model standing in ``q_posture``. Where
    the model's legs cannot walk that plan (its soles or CoM left more than
    ``REACH_TOLERANCE`` from their paths: a knee or an ankle at its limit), the steps are
    shortened by ``SHORTENING`` until they can, at most ``MAX_SHORTENINGS`` times
    (docs/experiments/034-planned-height-and-hip-torque.md).

    The motors are watched every tick: a failed motor's limit in the stack becomes what it
    still delivers, and one that delivers less than ``motor_stop`` of its own stops the
    walk (:class:`coex_ctrl.walking.stop.ControlledStop`; the diagnostics
    ``motor_failed`` and ``stopping`` say so).

    Args:
        model: the controller's model (of the exo and the wearer it assumes).
        q_posture: (nv - 6,) joint posture, rad: a standing pose, both soles flat.
        config: gait, gains and options.

    Raises:
        ValueError: a back-end that cannot solve the damped torso level.

    Attributes:
        gait: the footstep parameters walked: ``config.gait``, its step length shortened
            where the legs could not reach.
        stance_height: the CoM's height above the soles the walk is planned at (the
            posture's), m.
        momentum: the planned walk's momentum.
        stop: the motors watched and the controlled stop.
        origin: the clock at the plan's time 0, s (0: the plan's clock is the run's);
            read at the first tick.
    """

    def __init__(
        self, model: RobotModel, q_posture: np.ndarray, config: WalkingConfig | None = None
    ) -> None:
        self.model = model
        self.config = cfg = config or WalkingConfig()
        check_solver(cfg.solver, cfg.gains, "WalkingConfig")
        self.q_posture = np.asarray(q_posture, float)
        self.feedback: Feedback = make_feedback(
            cfg.feedback, model.total_mass, cfg.gains.kp_com, cfg.gains.kd_com
        )
        weight = model.total_mass * -model.gravity[2]
        self.contacts = {
            f: FlatFootContact(
                f,
                mu=cfg.mu,
                f_max=cfg.sole_load * weight,
                ramp_time=cfg.ramp_time,
            )
            for f in SOLE.values()
        }
        self.wbc = WholeBodyQP(
            model,
            self.contacts,
            frames=("torso",),
            solver=cfg.solver,
            with_centroidal=self.feedback.needs_centroidal,
            sole_damping=cfg.sole_damping,
            joint_limit_horizon=cfg.joint_limit_horizon,
            budget=cfg.budget,
        )
        self.fallback = SafeFallback(model, q_posture)
        self.stop = ControlledStop(model, self.q_posture, cfg)
        q_standing = np.concatenate(([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], self.q_posture))
        standing = kinematics.compute(model, q_standing, np.zeros(model.nv), list(SOLE.values()))
        self.stance_height = float(
            standing.com[2] - 0.5 * (standing.pos["l_sole"][2] + standing.pos["r_sole"][2])
        )
        self.gait = cfg.gait
        for _ in range(MAX_SHORTENINGS + 1):
            plan = self._plan(standing.pos["l_sole"], standing.pos["r_sole"])
            self.momentum = PlannedMomentum(
                model,
                q_standing,
                plan,
                functools.partial(swing_path, cfg),
                lambda offset, plan=plan: GaitReferences(
                    plan, standing, model.gravity, cfg, offset
                ).com_plan(),
            )
            if self.momentum.fit_error <= REACH_TOLERANCE:
                break
            self.gait = replace(self.gait, step_length=self.gait.step_length * SHORTENING)
        self.origin = 0.0
        self.phases: PhaseMachine | None = None
        self.references: GaitReferences | None = None
        self.tasks: WalkingTasks | None = None
        self.failures = 0
        self.skips = 0
        self._swing: tuple[int, np.ndarray, float] | None = None  # index, footprint, liftoff

    @property
    def plan(self) -> FootstepPlan | None:
        """The footstep plan being walked (None before the first tick)."""
        return None if self.phases is None else self.phases.plan

    def _start(self, kin: kinematics.Kinematics) -> None:
        """Plan from the initial soles; start the references at the measured CoM."""
        cfg = self.config
        left, right = kin.pos["l_sole"], kin.pos["r_sole"]
        plan = self._plan(left, right)
        self.references = GaitReferences(
            plan, kin, self.model.gravity, cfg, self.momentum.zmp_offset, self.stance_height
        )
        self.phases = PhaseMachine(plan, self.contacts, self.references.ground, cfg, self.origin)
        R = kin.rot["l_sole"]
        yaw = np.arctan2(R[1, 0], R[0, 0])
        c, s = np.cos(yaw), np.sin(yaw)
        heading = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        self.tasks = WalkingTasks(self.q_posture, heading, cfg.gains, cfg.kp_swing, cfg.kd_swing)

    def _plan(self, left: np.ndarray, right: np.ndarray) -> FootstepPlan:
        """The footstep plan from the soles ``left`` and ``right`` (world, m), its step
        width the distance between their lines along x (a staggered stance's too)."""
        width = abs(float(left[1] - right[1]))
        return plan_footsteps(replace(self.gait, step_width=width), left[:2], right[:2])

    def _adapt_step(self, state: State, kin: kinematics.Kinematics, tau: float) -> None:
        """Move the swing's footprint along x and retime its touchdown by the measured DCM
        (:func:`coex_ctrl.gait.step_adaptation.adapt_step`), the part of its error against
        the servo's beyond ``adaptation_dead_band``; the plan's footprint and its DCM
        offset (the servo's DCM carried to the touchdown on the pendulum) are those of the
        swing's liftoff. Not in the swing's last ``FREEZE`` before its horizontal travel
        ends."""
        cfg, phases, references = self.config, self.phases, self.references
        path, index = phases.swing_path, phases.step_index
        step = phases.plan.steps[index]
        if self._swing is None or self._swing[0] != index:
            self._swing = (index, step.position.copy(), state.t)
        _, u0, t_lift = self._swing
        if tau >= path.t_a - FREEZE:
            return
        omega = references.omega
        xi = kin.com[:2] + (kin.J_com[:2] @ state.v) / omega
        xi_ref = references.xi()
        error = xi - xi_ref
        size = float(np.linalg.norm(error))
        beyond = max(0.0, 1.0 - cfg.adaptation_dead_band / size) if size > 0.0 else 0.0
        moved = step.position[0] != u0[0]
        if beyond == 0.0 and not moved and phases.rate == 1.0:
            return
        p = references.cart_zmp(tau)
        stance = kin.pos[SOLE["left" if step.side == "right" else "right"]][:2]
        remaining = step.t_touchdown - tau  # at the plan's rate
        elapsed = state.t - t_lift
        shortest = max(cfg.swing_min - elapsed, remaining / MAX_RATE)
        bounds = StepBounds(cfg.max_step, shortest, max(cfg.swing_max - elapsed, shortest))
        offset = p + (xi_ref - p) * np.exp(omega * remaining) - u0
        answer = adapt_step(
            xi_ref + beyond * error, p, stance, u0, remaining, offset, omega, bounds
        )
        dx = answer.footprint[0] - step.position[0]
        if abs(dx) > 1e-5:
            phases.plan = shift_steps(phases.plan, index, np.array([dx, 0.0]))
            path.retarget(tau, answer.footprint)
        phases.rate = remaining / answer.remaining

    def _support(self, tau: float) -> Support:
        """The phase machine's soles and the swing reference at plan time ``tau``."""
        phases = self.phases
        swinging = phases.swinging_sole()
        released = {
            f: c.weight != 0.0 or phases.lifting(f)
            for f, c in self.contacts.items()
            if c.target == 0.0 and f != swinging
        }
        swing = None
        if swinging is not None:
            swing = phases.swing_target(tau)
        return Support(swinging, released, swing)

    def _wrench_reference(self, share: float | None) -> np.ndarray | None:
        """Wrench reference (sole axes, N and N m) splitting the weight ``share`` :
        1 - share between the left and right soles in contact as their normal forces, or
        None for an even share."""
        active = [f for f, c in self.contacts.items() if c.weight > 0.0]
        if share is None or len(active) < 2:
            return None
        weight = self.model.total_mass * -self.model.gravity[2]
        split = {"l_sole": share, "r_sole": 1.0 - share}
        return np.concatenate([[0.0, 0.0, weight * split[f], 0.0, 0.0, 0.0] for f in active])

    def step(self, state: State) -> Command:
        """One control tick: the torques for ``state`` and the diagnostics.

        Never raises on a failed solve (the command is then :class:`SafeFallback`'s);
        raises :class:`coex_ctrl.controller.SafeStopError` on a non-finite state.
        """
        check_state(state, self.model)
        self.stop.watch(state, self.wbc)
        if self.stop.holding(state, self.phases):
            return self.stop.hold(state, self.wbc, self.phases)
        cfg = self.config
        t0 = time.perf_counter()
        kin = kinematics.compute(self.model, state.q, state.v, list(self.wbc.frames))
        t1 = time.perf_counter()
        if self.phases is None:
            self._start(kin)
        phases, references = self.phases, self.references
        tau_plan = phases.update(state.t, state, kin)
        if self._swing is not None and phases.step_index > self._swing[0]:
            index, u0, _ = self._swing  # landed: the references follow a moved footprint
            dx = float(phases.plan.steps[index].position[0] - u0[0])
            if dx != 0.0:
                references.move_footprints(phases.plan, dx)
            self._swing = None
        if self.stop.at is not None and not phases.stopped:
            phases.stop(kin)
        if cfg.step_adaptation and phases.swinging is not None and not phases.stopped:
            self._adapt_step(state, kin, tau_plan)
        zmp_now = references.advance(tau_plan)
        support = self._support(tau_plan)
        gait_time = time.perf_counter() - t1
        com_ref, com_vel, com_acc = references.com(tau_plan)
        held = sum(phases.holds(f) for f in SOLE.values())
        signals = FeedbackSignals(
            t=state.t,
            dt=cfg.dt,
            com=kin.com,
            com_velocity=kin.J_com @ state.v,
            zmp=state.zmp[:2],
            zmp_ref=zmp_now,
            com_ref=com_ref,
            com_velocity_ref=com_vel,
            com_acceleration_ref=com_acc,
            single_support=held == 1,
            lateral=held >= 1,
            omega=references.omega,
            soles=np.array([kin.pos["l_sole"][:2], kin.pos["r_sole"][:2]]),
        )
        t3 = time.perf_counter()
        centroidal = self.feedback.update(signals)
        feedback_time = time.perf_counter() - t3
        levels = walking_levels(
            self.tasks, support, centroidal, cfg.descent_speed, cfg.gains.torso_damping
        )
        self.tasks.wrenches.reference = self._wrench_reference(centroidal.force_share)
        result = self.wbc.solve(state.q, state.v, levels, kin=kin, start=t0)
        ok = result.hqp.usable and np.isfinite(result.tau).all()
        if ok:
            tau = result.tau
            self.fallback.good(tau)
            self.skips += not result.hqp.ok
        else:
            self.failures += 1
            in_contact = [f for f in SOLE.values() if state.feet[f].contact]
            tau = self.fallback.torques(state.q, in_contact)
        diagnostics = {
            "qp_status": 0 if result.hqp.ok else 2 if ok else 1,
            "qp_failed": self.failures,
            "qp_skipped": self.skips,
            "qp_budget_hit": int(result.hqp.budget_hit),
            "qp_levels_skipped": len(result.hqp.skipped),
            "qp_iterations": result.hqp.iterations,
            "phase": PHASES[phases.phase()],
            "plan_delay": phases.delay,
            "steps_done": phases.step_index,
            "step_length": self.gait.step_length,
            "landing_error": phases.landing_error,
            "plan_offset": references.plan_offset,
            "plan_rate": phases.rate,
            "ft_suspect": np.array([float(phases.suspect[f]) for f in SOLE.values()]),
            **self.stop.diagnostics(),
            "dcm_error": kin.com[:2]
            + (kin.J_com[:2] @ state.v) / references.omega
            - references.xi(),
            "solve_time": result.timings["solve"],
            "kinematics_time": t1 - t0,
            "gait_time": gait_time,
            "feedback_time": feedback_time,
            "model_time": result.timings["model"],
            "build_time": result.timings["build"],
            "com_ref": centroidal.com_ref,
            "zmp_ref": np.array([*zmp_now, references.ground]),
            "com_error": centroidal.com_ref - kin.com,
            "torso_error": self.tasks.torso_roll.error(kin)[3:],
            **centroidal.diagnostics,
        }
        for name, r in zip(result.level_names, result.hqp.residuals, strict=True):
            diagnostics[f"residual_{name}"] = r.equality
        self.stop.sent(tau)
        return Command(tau, diagnostics)
