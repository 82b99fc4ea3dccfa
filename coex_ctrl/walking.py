"""The walking controller: gait, phase machine and feedback on the task-priority stack.

Every tick (plan time ``τ = t - delay``, where ``delay`` grows while a late touchdown is
awaited):

1. **Phase machine** (double support, left support, right support). A foot leaves the
   problem through its contact ramp: its normal-force bound falls to zero over
   ``ramp_time`` before liftoff (a sole being released keeps its bounded forces but leaves
   the physics level's stance rows, see :mod:`coex_ctrl.contacts`), then the swing task
   takes it. The liftoff time is the lateral timing of :meth:`WalkingController.
   _liftoff_time`. The foot comes back at touchdown, detected by its sensor once half of
   the swing has passed (early touchdown: the swing ends there) or, at the planned time
   without contact, after the foot keeps descending at ``descent_speed`` for at most
   ``max_delay`` (late touchdown: the plan waits). A stance sole that its sensor sees off
   the ground for ``sensor_ticks`` ticks (a touchdown that rolled the robot onto the new
   foot) is released too, and taken back when it touches again.
2. **References**: the ZMP reference of the footstep plan (:mod:`coex_ctrl.gait.zmp`)
   and the sagittal CoM reference of the Kajita 2003 preview servo stepped online from
   the plan (:mod:`coex_ctrl.gait.preview`); the lateral CoM is the rocking of
   :meth:`WalkingController._lateral`, since the CoM cannot sway sideways in double
   support; the swing foot follows a quintic path (:mod:`coex_ctrl.gait.swing`) from
   where it really lifted off to its footprint, 5 mm below the ground.
3. **Feedback** (:mod:`coex_ctrl.feedback`): ZIF, BAC or CMC turns the references and the
   measured ZMP, CoM and momentum into the CoM task's reference or momentum-rate tasks.
4. **Stack** (level 0 is physics, :mod:`coex_ctrl.wbc`):

   1. feet: the swing sole's x, y, z and pitch (its yaw is the stance foot's: no hip
      yaw), and a released sole's motion damped out;
   2. CoM (ZIF, BAC) or centroidal momentum rate (CMC): x and z always, y only while one
      sole is held, where pelvis roll about the stance hip A/A moves it;
   3. the swing sole's roll, level: above the CoM (or with the swing y below it) it left
      the CoM's lateral acceleration out of reach (measured on the QP of a walking tick:
      any frontal-plane row of the swing leg at the feet level takes the freedom the
      lateral CoM needs, with the stance sole's inner edge loaded);
   4. torso: pelvis roll and pitch upright (damped), below the CoM so the roll gives;
   5. posture (and CMC's angular momentum damping just above it); 6. contact forces.

Frames: world (z up, x forward); the plan walks along +x from the initial feet. The feet
land on the lines they start on: with flat soles the step width is fixed by the hip A/A
spacing (``docs/PROTOCOL.md``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from coex_ctrl import kinematics
from coex_ctrl.contacts import FlatFootContact
from coex_ctrl.controller import SafeFallback, SafeStopError, check_state
from coex_ctrl.feedback import Feedback, FeedbackSignals, make_feedback
from coex_ctrl.gait import (
    FootstepPlan,
    GaitParameters,
    PreviewController,
    plan_footsteps,
    swing_trajectory,
    zmp_reference,
)
from coex_ctrl.interface import Command, State
from coex_ctrl.model import RobotModel
from coex_ctrl.tasks import ForceRegularizationTask, FramePoseTask, PostureTask
from coex_ctrl.wbc import TaskLevel, WholeBodyQP

__all__ = ["PHASES", "SafeStopError", "WalkingConfig", "WalkingController"]

SOLE = {"left": "l_sole", "right": "r_sole"}
PHASES = {"double": 0, "left": 1, "right": 2}  # the "phase" diagnostic's values


@dataclass(frozen=True)
class WalkingConfig:
    """Gait, gains (1/s², 1/s) and options of the walking controller.

    Attributes:
        gait: footstep plan parameters (the step width is replaced by the measured
            distance between the initial sole lines, see the module docstring).
        feedback: "zif", "bac" or "cmc" (:mod:`coex_ctrl.feedback`).
        clearance: swing-foot height at mid-swing, m.
        kp_swing, kd_swing: swing-foot position and orientation task.
        kp_com, kd_com: CoM task (or the CMC's linear momentum PD, per unit mass).
        kp_torso, kd_torso: torso orientation task.
        kp_posture, kd_posture: joint posture task.
        torso_damping: damping of the torso level (see :class:`BalanceConfig`).
        ramp_time: contact force ramp, s.
        descent_speed: how fast a late swing foot keeps descending, m/s.
        touchdown_depth: the swing path ends this far below the ground, m, so that the
            sole lands (and its sensor reports contact) by the planned time.
        sensor_ticks: consecutive ticks a foot sensor must contradict a stance contact
            before it is released (or taken back).
        min_single_support, max_single_support, min_double_support: bounds of the
            lateral liftoff timing (:meth:`WalkingController._liftoff_time`), s.
        sole_damping: velocity damping of the stance-sole rows, 1/s (see WholeBodyQP).
        lateral_cop: nominal lateral CoP in single support, m from the stance sole centre
            towards the walk's centre line (the sole's inner edge is at its half width).
        lateral_cop_reach: farthest the commanded lateral CoP goes from the inner edge, m.
        max_delay: longest wait for a late touchdown before the contact is forced, s.
        preview_time: preview horizon of the CoM servo, s.
        mu: friction coefficient of the contacts.
        solver: HQP back-end (a cascade: the torso level is damped).
        dt: control period, s.
    """

    gait: GaitParameters = field(default_factory=GaitParameters)
    feedback: str = "zif"
    clearance: float = 0.04
    kp_swing: float = 400.0
    kd_swing: float = 40.0
    kp_com: float = 200.0
    kd_com: float = 28.0
    kp_torso: float = 100.0
    kd_torso: float = 20.0
    kp_posture: float = 25.0
    kd_posture: float = 10.0
    torso_damping: float = 0.05
    ramp_time: float = 0.05
    descent_speed: float = 0.2
    touchdown_depth: float = 0.005
    sensor_ticks: int = 2
    min_single_support: float = 0.22
    max_single_support: float = 0.45
    min_double_support: float = 0.08
    sole_damping: float = 20.0
    lateral_cop: float = 0.063
    lateral_cop_reach: float = 0.03
    max_delay: float = 0.15
    preview_time: float = 1.6
    mu: float = 0.7
    solver: str = "cascade:daqp"
    dt: float = 0.001


class WalkingController:
    """Walks a footstep plan on the task-priority stack.

    Args:
        model: the controller's model (the nominal wearer's, typically).
        q_posture: (nv - 6,) joint posture, rad.
        config: gait, gains and options.
    """

    def __init__(
        self, model: RobotModel, q_posture: np.ndarray, config: WalkingConfig | None = None
    ) -> None:
        self.model = model
        self.config = cfg = config or WalkingConfig()
        if cfg.solver == "daqp" and cfg.torso_damping > 0:
            raise ValueError(
                "WalkingConfig: the torso level is damped; DAQP's native hierarchy has no "
                "damping: use a cascade back-end (cascade:daqp, cascade:osqp, cascade:proxqp)"
            )
        self.feedback: Feedback = make_feedback(
            cfg.feedback, model.total_mass, cfg.kp_com, cfg.kd_com
        )
        self.contacts = {
            f: FlatFootContact(f, mu=cfg.mu, ramp_time=cfg.ramp_time) for f in SOLE.values()
        }
        self.wbc = WholeBodyQP(
            model,
            self.contacts,
            frames=("torso",),
            solver=cfg.solver,
            with_centroidal=self.feedback.needs_centroidal,
            sole_damping=cfg.sole_damping,
        )
        self.swing_mask = (True, True, True, False, True, False)
        self.swing = FramePoseTask(
            "l_sole",
            kp_position=cfg.kp_swing,
            kd_position=cfg.kd_swing,
            kp_orientation=cfg.kp_swing,
            kd_orientation=cfg.kd_swing,
            mask=self.swing_mask,
        )
        self.swing_roll = FramePoseTask(
            "l_sole",
            kp_orientation=cfg.kp_swing,
            kd_orientation=cfg.kd_swing,
            mask=(False, False, False, True, False, False),
        )
        # A sole out of the physics level but not swinging (being released before liftoff,
        # or lost by its sensor) has its motion damped out.
        self.release = {
            f: FramePoseTask(f, kp_position=0.0, kp_orientation=0.0) for f in SOLE.values()
        }
        self.torso = FramePoseTask(
            "torso",
            kp_orientation=cfg.kp_torso,
            kd_orientation=cfg.kd_torso,
            mask=(False, False, False, True, True, False),
        )
        self.posture = PostureTask(np.asarray(q_posture, float), cfg.kp_posture, cfg.kd_posture)
        self.forces = ForceRegularizationTask()
        self.fallback = SafeFallback(model, q_posture)
        self.plan: FootstepPlan | None = None
        self.preview = None
        self.delay = 0.0
        self.step_index = 0  # the next step to take
        self.swinging: str | None = None  # side in the air
        self.swing_path = None
        self.liftoff: dict[int, float] = {}  # step index -> liftoff plan time, once fixed
        self.next_liftoff = 0.0
        self.disagree = dict.fromkeys(SOLE.values(), 0)  # ticks the sensor contradicts
        self.landed: dict[int, np.ndarray] = {}  # step index -> (3,) sole at touchdown, m
        self.landing_error = np.nan  # of the last touchdown, m
        self.failures = 0
        self.skips = 0

    # -- set-up -------------------------------------------------------------------------

    def _start(self, kin: kinematics.Kinematics) -> None:
        """Plan from the initial feet; start the preview servo at the measured CoM."""
        cfg = self.config
        left, right = kin.pos["l_sole"], kin.pos["r_sole"]
        width = float(np.linalg.norm((left - right)[:2]))
        self.plan = plan_footsteps(replace(cfg.gait, step_width=width), left[:2], right[:2])
        self.y_mid = 0.5 * (left[1] + right[1])
        self.half_width = 0.5 * width
        self.ground = 0.5 * (left[2] + right[2])
        self.com_height = float(kin.com[2])
        R = kin.rot["l_sole"]
        yaw = np.arctan2(R[1, 0], R[0, 0])
        c, s = np.cos(yaw), np.sin(yaw)
        self.heading = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        self.torso.rotation = self.heading
        self.swing.rotation = self.heading
        self.swing_roll.rotation = self.heading
        self.omega = float(np.sqrt(-self.model.gravity[2] / (self.com_height - self.ground)))
        self.preview = PreviewController(
            self.com_height - self.ground, cfg.dt, preview_time=cfg.preview_time
        )
        n = round((self.plan.duration + cfg.preview_time) / cfg.dt) + 2
        self.zmp_table = zmp_reference(self.plan, np.arange(n) * cfg.dt)
        self.servo = np.zeros((3, 2))
        self.servo[0] = kin.com[:2]
        self.servo_error = np.zeros(2)

    def _zmp_window(self, tau: float) -> tuple[np.ndarray, np.ndarray]:
        """The ZMP reference now and over the preview horizon (plan time ``tau``)."""
        k = min(round(tau / self.config.dt), len(self.zmp_table) - 1)
        n = self.preview.G_p.size
        window = self.zmp_table[k + 1 : k + 1 + n]
        if len(window) < n:
            window = np.vstack([window, np.repeat(self.zmp_table[-1:], n - len(window), 0)])
        return self.zmp_table[k], window

    def _advance_servo(self, zmp_now: np.ndarray, window: np.ndarray) -> None:
        """One step of the preview servo (:class:`PreviewController`), both axes."""
        p = self.preview
        self.servo_error += p.C @ self.servo - zmp_now
        jerk = -p.K_i * self.servo_error - p.K_x @ self.servo - p.G_p @ window
        self.servo = p.A @ self.servo + np.outer(p.B, jerk)

    # -- phase machine ------------------------------------------------------------------

    def _update_phase(self, t: float, state: State, kin: kinematics.Kinematics) -> float:
        """Switch contacts and swing; returns the plan time."""
        cfg, plan = self.config, self.plan
        tau = t - self.delay
        steps = plan.steps
        if self.swinging is None and self.step_index < len(steps):
            step = steps[self.step_index]
            contact = self.contacts[SOLE[step.side]]
            if self.step_index not in self.liftoff:
                t_lift = self._liftoff_time(step, kin.com[1], kin.J_com[1] @ state.v)
                if tau < t_lift - cfg.ramp_time:
                    self.next_liftoff = t_lift
                else:  # the ramp starts: the liftoff time is fixed
                    self.liftoff[self.step_index] = self.next_liftoff = t_lift
            t_lift = self._t_liftoff(self.step_index)
            if tau >= t_lift - cfg.ramp_time:
                contact.ramp_to(0.0)
            if contact.weight == 0.0 and tau >= t_lift:
                self.swinging = step.side
                p0 = kin.pos[SOLE[step.side]].copy()
                p1 = np.array([*step.position, self.ground - cfg.touchdown_depth])
                self.swing_path = swing_trajectory(p0, p1, t_lift, step.t_touchdown, cfg.clearance)
                self.swing.frame = self.swing_roll.frame = SOLE[step.side]
        elif self.swinging is not None:
            step = steps[self.step_index]
            sole = SOLE[step.side]
            half = tau >= 0.5 * (step.t_liftoff + step.t_touchdown)
            late = tau >= step.t_touchdown
            waited = t - (step.t_touchdown + self.delay)
            if late and not state.feet[sole].contact and waited < cfg.max_delay - 1e-12:
                self.delay += cfg.dt  # the plan waits for the foot
                tau = t - self.delay
            if (half and state.feet[sole].contact) or (late and waited >= cfg.max_delay):
                self.contacts[sole].ramp_to(1.0)
                self.landed[self.step_index] = kin.pos[sole].copy()
                self.landing_error = float(np.linalg.norm(kin.pos[sole][:2] - step.position))
                self.swinging = None
                self.swing_path = None
                self.step_index += 1
        self._follow_sensors(state, tau)
        for c in self.contacts.values():
            c.advance(cfg.dt)
        return tau

    def _t_liftoff(self, k: int) -> float:
        """Plan time of step k's liftoff: fixed once its ramp has started, else the
        latest estimate (the plan's own for steps not reached yet)."""
        if k in self.liftoff:
            return self.liftoff[k]
        return self.next_liftoff if k == self.step_index else self.plan.steps[k].t_liftoff

    def _liftoff_time(self, step, y: float, yd: float) -> float:
        """When to lift the swing foot, plan time: the lateral timing of the rocking.

        In double support the CoM cannot move sideways, so the lateral state at liftoff
        is the one the last touchdown left. With the CoP near the stance sole's inner
        edge (``p``, from the centre line), the pendulum reaches the mirror image ``-a``
        of the nominal start (see :meth:`_lateral`) after ``T`` with
        ``p + (u - p) cosh ωT + (u̇ / ω) sinh ωT = -a``. The foot lifts ``T`` before the
        planned touchdown: a CoM already far on the swing side (the first step starts
        from the centre line) gets a short single support, one over the stance sole a
        long one. ``T`` is kept within [``min_single_support``, ``max_single_support``]
        and the double support at least ``min_double_support``.
        """
        cfg = self.config
        stance = "left" if step.side == "right" else "right"
        sign = 1.0 if stance == "left" else -1.0
        w = self.omega
        a = self._orbit(step)
        p = self.half_width - self.contacts["l_sole"].half_width + 0.005
        u, ud = sign * (y - self.y_mid), sign * yd
        # cosh ωT (u - p) + sinh ωT u̇ / ω = -a - p, solved for T on a grid (monotone).
        T = np.linspace(cfg.min_single_support, cfg.max_single_support, 64)
        reach = p + (u - p) * np.cosh(w * T) + (ud / w) * np.sinh(w * T)
        hit = np.flatnonzero(reach <= -a)
        T_ss = T[hit[0]] if hit.size else T[-1]
        start = step.t_liftoff - self.plan.params.double_support_time
        return float(max(step.t_touchdown - T_ss, start + cfg.min_double_support))

    def _orbit(self, step) -> float:
        """``a``: the nominal lateral CoM offset at liftoff of the symmetric rocking, m."""
        p0 = self.half_width - self.config.lateral_cop
        c_s = np.cosh(self.omega * (step.t_touchdown - step.t_liftoff))
        return float(p0 * (c_s - 1.0) / (c_s + 1.0))

    def _follow_sensors(self, state: State, tau: float) -> None:
        """A planned stance sole that its sensor sees off the ground (a touchdown that
        rolled the robot onto the new foot) is released, and taken back once it touches
        again; each change needs ``sensor_ticks`` consecutive readings."""
        plan = self.plan
        upcoming = plan.steps[self.step_index] if self.step_index < len(plan.steps) else None
        for side, sole in SOLE.items():
            planned_release = (
                upcoming is not None
                and upcoming.side == side
                and tau >= self._t_liftoff(self.step_index) - self.config.ramp_time
            )
            if side == self.swinging or planned_release:
                self.disagree[sole] = 0
                continue
            contact = self.contacts[sole]
            held = contact.target > 0.0
            if state.feet[sole].contact != held:
                self.disagree[sole] += 1
            else:
                self.disagree[sole] = 0
            if self.disagree[sole] >= self.config.sensor_ticks:
                contact.ramp_to(0.0 if held else 1.0)
                self.disagree[sole] = 0

    def _lateral(
        self, tau: float, stance: str, y: float, yd: float
    ) -> tuple[float, float, float, float]:
        """Lateral CoM reference in single support: (y, ẏ, ÿ, CoP y), m, m/s, m/s².

        With both soles flat the CoM cannot move sideways, so each single support starts
        with the CoM near the centre line, medial of the stance sole's inner edge, and it
        falls towards the swing side until the swing foot lands (a lateral rocking, not a
        sway). In the coordinate ``u`` from the centre line towards the stance foot, the
        linear inverted pendulum with the CoP at ``p`` gives, after the remaining swing
        time ``T``, ``u(T) = p + (u - p) cosh ωT + (u̇ / ω) sinh ωT``. The CoP ``p`` is chosen
        each tick so that ``u(T) = -a``, the mirror image of the nominal start ``a`` of the
        symmetric gait whose CoP sits at ``p_0`` (``lateral_cop`` inside the sole centre):
        ``a = p_0 (cosh ωT_s - 1) / (cosh ωT_s + 1)`` for the single-support time ``T_s``.
        ``p`` is kept within the stance sole (2 mm inside its inner edge) and the CoM
        task gets the pendulum's acceleration ``ω² (u - p)``, its PD terms zero.
        """
        step = self.plan.steps[self.step_index]
        sign = 1.0 if stance == "left" else -1.0
        w = self.omega
        a = self._orbit(step)
        u, ud = sign * (y - self.y_mid), sign * yd
        T = max(step.t_touchdown - tau, 0.02)
        c, s = np.cosh(w * T), np.sinh(w * T)
        p = (-a - u * c - ud * s / w) / (1.0 - c)
        inner = self.half_width - self.contacts["l_sole"].half_width
        p = float(np.clip(p, inner + 0.002, inner + self.config.lateral_cop_reach))
        udd = w**2 * (u - p)
        return y, yd, sign * udd, self.y_mid + sign * p

    def _holds(self, sole: str) -> bool:
        """The physics level holds this sole still (in contact, not being released)."""
        contact = self.contacts[sole]
        return contact.weight > 0.0 and not contact.releasing

    def phase(self) -> str:
        """ "double", or the side of the single support."""
        if self.swinging is None:
            return "double"
        return "left" if self.swinging == "right" else "right"

    # -- the tick -----------------------------------------------------------------------

    def step(self, state: State) -> Command:
        check_state(state, self.model)
        cfg = self.config
        t0 = time.perf_counter()
        kin = kinematics.compute(self.model, state.q, state.v, list(self.wbc.frames))
        kinematics_time = time.perf_counter() - t0
        if self.plan is None:
            self._start(kin)
        tau_plan = self._update_phase(state.t, state, kin)
        zmp_now, window = self._zmp_window(tau_plan)
        self._advance_servo(zmp_now, window)
        phase = self.phase()
        levels: list[TaskLevel] = []
        swinging = SOLE.get(self.swinging)
        feet = []
        for f, c in self.contacts.items():
            if c.target == 0.0 and f != swinging:
                task = self.release[f]
                if c.weight == 0.0:  # lost by its sensor: brought back down, sagittally
                    task.velocity = np.array([0.0, 0.0, -cfg.descent_speed, 0.0, 0.0, 0.0])
                    task.mask = (False, False, True, False, True, False)
                else:  # still loaded: its motion damped out
                    task.velocity = np.zeros(6)
                    task.mask = None
                feet.append(task)
        if self.swinging is not None:
            pos, vel, acc = self.swing_path(tau_plan)
            if tau_plan > self.plan.steps[self.step_index].t_touchdown:
                overtime = tau_plan - self.plan.steps[self.step_index].t_touchdown
                pos = pos - np.array([0.0, 0.0, cfg.descent_speed * overtime])
                vel = np.array([0.0, 0.0, -cfg.descent_speed])
            for task in (self.swing, self.swing_roll):
                task.position = pos
                task.velocity = np.concatenate((vel, np.zeros(3)))
                task.acceleration = np.concatenate((acc, np.zeros(3)))
            feet.append(self.swing)
        if feet:
            levels.append(TaskLevel("feet", feet))
        com_ref = np.array([*self.servo[0], self.com_height])
        com_vel = np.array([*self.servo[1], 0.0])
        com_acc = np.array([*self.servo[2], 0.0])
        com_velocity = kin.J_com @ state.v
        lateral_cop = np.nan
        loaded = [side for side, f in SOLE.items() if self._holds(f)]
        single = len(loaded) == 1
        if single:
            stance = loaded[0]
            upcoming = self.plan.steps[min(self.step_index, len(self.plan.steps) - 1)]
            if phase != "double" or (
                upcoming.side != stance
                and self.step_index < len(self.plan.steps)
                and tau_plan >= self._t_liftoff(self.step_index) - cfg.ramp_time
            ):
                com_ref[1], com_vel[1], com_acc[1], lateral_cop = self._lateral(
                    tau_plan, stance, kin.com[1], com_velocity[1]
                )
            else:  # a stance sole lost contact: damp the sideways motion out
                com_ref[1], com_vel[1], com_acc[1] = kin.com[1], 0.0, 0.0
        signals = FeedbackSignals(
            t=state.t,
            dt=cfg.dt,
            com=kin.com,
            com_velocity=com_velocity,
            zmp=state.zmp[:2],
            zmp_ref=zmp_now,
            com_ref=com_ref,
            com_velocity_ref=com_vel,
            com_acceleration_ref=com_acc,
            single_support=single,
            omega=self.omega,
            soles=np.array([kin.pos["l_sole"][:2], kin.pos["r_sole"][:2]]),
        )
        centroidal = self.feedback.update(signals)
        levels += centroidal.levels
        if self.swinging is not None:
            levels.append(TaskLevel("swing_roll", [self.swing_roll]))
        levels.append(TaskLevel("torso", [self.torso], damping=cfg.torso_damping))
        levels += centroidal.lower_levels
        levels.append(TaskLevel("posture", [self.posture]))
        levels.append(TaskLevel("forces", [self.forces]))
        self.forces.reference = self._force_reference(centroidal.force_share)
        result = self.wbc.solve(state.q, state.v, levels, kin=kin)
        ok = result.hqp.usable and np.all(np.isfinite(result.tau))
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
            "phase": PHASES[phase],
            "plan_delay": self.delay,
            "steps_done": self.step_index,
            "landing_error": self.landing_error,
            "solve_time": result.timings["solve"],
            "kinematics_time": kinematics_time,
            "model_time": result.timings["model"],
            "build_time": result.timings["build"],
            "com_ref": centroidal.com_ref,
            "zmp_ref": np.array([*zmp_now, self.ground]),
            "com_error": centroidal.com_ref - kin.com,
            "torso_error": self.torso.error(kin)[3:],
            "lateral_cop": lateral_cop,
            **centroidal.diagnostics,
        }
        for name, r in zip(result.level_names, result.hqp.residuals, strict=True):
            diagnostics[f"residual_{name}"] = r.equality
        return Command(tau, diagnostics)

    def _force_reference(self, share: float | None) -> np.ndarray | None:
        """Corner-force reference (N, world) splitting the weight ``share`` : 1 - share
        between the left and right soles in contact, or None for an even share."""
        active = [f for f, c in self.contacts.items() if c.weight > 0.0]
        if share is None or len(active) < 2:
            self.forces.n_corners = 4 * len(active)
            return None
        weight = self.model.total_mass * -self.model.gravity[2]
        split = {"l_sole": share, "r_sole": 1.0 - share}
        return np.concatenate([np.tile([0.0, 0.0, weight * split[f] / 4], 4) for f in active])
