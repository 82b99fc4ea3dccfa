"""The walking controller: gait, phase machine and feedback on the task-priority stack.

Every tick (plan time ``τ = t - delay``, where ``delay`` grows while a late touchdown is
awaited):

1. **Phase machine** (double support, left support, right support). A foot leaves the
   problem through its contact ramp: its normal-force bound falls to zero over
   ``ramp_time`` before the plan's liftoff (a sole being released keeps its bounded forces
   but leaves the physics level's stance rows, see :mod:`coex_ctrl.contacts`), then the
   swing task takes it. The foot comes back at touchdown, detected by its sensor once half
   of the swing has passed and the sole is within ``touchdown_radius`` of its footprint
   (early touchdown: the swing ends there; a contact further away is a scuff, and the
   swing goes on), or, at the planned time without contact, after the foot keeps
   descending at ``descent_speed`` for at most ``max_delay`` (late touchdown: the plan
   waits; a contact then counts wherever it is). A stance sole that its sensor sees off
   the ground for ``sensor_ticks`` ticks (a touchdown that rolled the robot onto the new
   foot) is released too, brought back down with its roll levelled, and taken back when
   it touches again; it keeps its horizontal place meanwhile (left free, the sole of a
   rolled robot slid inwards under it by 0.25 m and the robot fell onto that side).
   With ``step_adjustment_limit`` > 0, at each liftoff the footprint about to be taken,
   and the plan after it, move along x by the sagittal DCM error (``_adjust_footsteps``).
2. **References**: the ZMP reference of the footstep plan (:mod:`coex_ctrl.gait.zmp`),
   its single-support ZMP ``zmp_inset`` inside the sole centre lines, and the CoM of the
   Kajita 2003 preview servo stepped online from it (:mod:`coex_ctrl.gait.preview`), both
   axes, at a height that comes down by ``com_dip`` in each double support
   (:mod:`coex_ctrl.gait.height`, see "Bent knees" below); the swing foot follows a
   quintic path (:mod:`coex_ctrl.gait.swing`) from where it really lifted off to its
   footprint, 5 mm below the ground, its horizontal travel stretched so that the foot is
   over the footprint where the path meets the ground (``swing_aim``: the sole lands
   there, early; unaimed, 9 to 19 mm short).
3. **Feedback** (:mod:`coex_ctrl.feedback`): ZIF, BAC or CMC turns the references and the
   measured ZMP, CoM and momentum into the CoM task's reference or momentum-rate tasks.
4. **Stack** (level 0 is physics, :mod:`coex_ctrl.wbc`, with the soles' sideways spacing
   left free in double support, :func:`coex_ctrl.wbc.stance_rows`):

   1. feet: the swing sole's x, y, z and pitch (its yaw is the stance foot's: no hip
      yaw), a released sole's motion damped out, a lost one brought down; in single
      support the torso's pitch upright too;
   2. CoM (ZIF, BAC) or centroidal momentum rate (CMC), x, y and z, with the torso's
      pitch in double support: in single support pelvis roll about the stance hip A/A
      moves the CoM sideways, in double support the roll the soles' spacing slack allows;
   3. sole roll, level, of the swing sole and of a lost one: above the CoM (or with the
      swing y below it) it left the CoM's lateral acceleration out of reach (measured on
      the QP of a walking tick: any frontal-plane row of the swing leg at the feet level
      takes the freedom the lateral CoM needs);
   4. torso roll upright (damped), below the CoM so that it gives;
   5. posture (and CMC's angular momentum damping just above it); 6. contact forces.

**Lateral balance.** The legs are rigid in the frontal plane and the feet land on the
lines they start on (with flat soles the step width is the hip A/A spacing,
``docs/PROTOCOL.md``), so the CoM moves sideways only through pelvis roll: about the
stance hip in single support, and in double support by the first-order roll that the
soles' spacing slack leaves (the QP models the two soles' sideways distance as free; the
second-order change, 0.3 mm at the 3.5° of a 1 cm sway, is taken up by the soles rolling
on an edge and their compliance). A ZMP reference through the sole centres (±0.088 m)
asks the preview servo for a ±4 cm sway, a pelvis roll near the hip A/A limits; with the
rocking of a CoM kept between the soles (ZMP at the inner edges, no double-support
control) every touchdown came with a sideways velocity that the next steps ratcheted up.
``zmp_inset`` = 0.040 m (ZMP lines at ±0.048 m): the CoM sways towards each stance
sole's inner edge, where the CoP can start to hold it, with the pelvis roll within about
±10°. 0.026 m (±0.062 m) was the best of the first insets tried; with the later changes
to the stack it let CMC's heavier wearers overshoot outwards in single support, keep
that place through double support and miss the next stance sole (README, walking).

**Sagittal balance.** The CoM's x acceleration comes from the CoP, within the sole, and
from the angular momentum of the heavy upper body (the hip strategy). With the torso's
pitch on a level of its own below the CoM, the stack took from the pitch whatever the CoP
could not give, without bound: the pelvis pitched by 20 to 30° within the first steps of
the paper's free walk, and none of the 36 free walks lasted 20 s. In the CoM level the
least squares of the level's normalised rows trades the two (README, walking: 0 of 12
free walks stand with the pitch below, 5 of 12 with it in the CoM level, the rest equal).
In single support the pitch moves up, into the feet level: there the stance hip F/E
motor, which holds the upper body, also reacts the swing leg's acceleration, and where it
saturated (200 N m, in the swing's first third) the CoM level, the pitch in it, let the
pelvis pitch:
forwards by 5 to 6° within 0.1 s after the liftoffs at 10.85 and 12.05 s, from 2 to 12°
over 3 s and to 33° before the fall at 13.7 s (ZIF, wearer 12, the free paper walk). With
the swing foot, the pitch gives only what the swing takes, and the CoM level the rest
(README, walking: with the aimed swing and the touchdown radius, 34 of the 36 free paper
walks stand, 24 with neither of the three changes).

**Bent knees.** The walking scenarios start from a stance with the knees bent by 0.4 rad
(``[stance] knee``): the pelvis roll of the sway raises one hip by ``h sin φ`` (15 mm at
10°) and a step of 0.193 m needs both legs longer in double support, and from the
0.1 rad stance a leg has only 1.1 mm of length to give before the knee is straight. At a
straight knee the leg loses a direction: with the torso's pitch still below the CoM, the
stack pitched the pelvis by 20° in the double support before the first step (README,
walking). At a constant height the 0.193 m steps still ran the legs out of reach: the
trailing knee straight at liftoff and the stance knee straightening through the swing at
its 250 N m limit, and a swing foot that could not rise landed 1 to 6 cm short. A CoM
that comes down 2 cm in double support (``com_dip``, the paper scenarios) keeps both
knees bent: on the 36 free paper walks every touchdown lands within 8.9 mm of its
footprint and all 36 stand (README, walking), against single steps 12 to 58 mm off in 11
of 35 standing walks at a constant height.

Frames: world (z up, x forward); the plan walks along +x from the initial feet.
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
    com_height,
    plan_footsteps,
    shift_steps,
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
        clearance: swing-foot height at mid-swing, m (in 10 s of the pushed paper walk,
            four wearers x ZIF and CMC, 2 of 8 walks stood with 0.04 m, 6 of 8 with
            0.025 m).
        swing_horizontal_end: fraction of the swing by which the foot's horizontal travel
            is done (:func:`coex_ctrl.gait.swing_trajectory`). With the whole swing (1) the
            sole lands early, at about 82 % of the swing, 5 % short of its footprint (12.5 mm
            on every step of the pushed paper walk, CMC, wearer 7); with 0.85 the same walk
            lands within 1.2 mm, but the horizontal acceleration is 1.4 times higher where
            the hip motors already saturate (README, walking).
        swing_aim: stretch the swing's horizontal travel so that the foot is over its
            footprint where the swing path comes down through the ground
            (:func:`coex_ctrl.gait.swing_trajectory`, ``ground``): the early touchdown
            then lands on the footprint, for a peak horizontal acceleration 1.04 times
            higher.
        swing_ramp: None for the quintic horizontal swing path, or the ramp fraction of a
            trapezoidal acceleration (:func:`coex_ctrl.gait.trapezoidal_acceleration`;
            0.05: a peak acceleration 23 % lower; 23 of the 36 free paper walks stand
            with it, 25 with the quintic: README, walking).
        com_dip: how far the CoM height reference comes down in each double support, m
            (:func:`coex_ctrl.gait.com_height`; 0: the standing CoM height throughout).
        kp_swing, kd_swing: swing-foot position and orientation task.
        kp_com, kd_com: CoM task (or the CMC's linear momentum PD, per unit mass).
        kp_torso, kd_torso: torso orientation task.
        kp_posture, kd_posture: joint posture task.
        torso_damping: damping of the torso level (see :class:`BalanceConfig`).
        ramp_time: contact force ramp, s.
        zmp_inset: how far inside the sole centre lines the single-support ZMP reference
            lies, m (see the module docstring).
        descent_speed: how fast a late swing foot keeps descending, m/s.
        touchdown_depth: the swing path ends this far below the ground, m, so that the
            sole lands (and its sensor reports contact) by the planned time.
        step_adjustment_limit: largest move of the footprints along x by one DCM step
            adjustment, m (0: the plan's footprints; see ``_adjust_footsteps``). With
            0.08, 67 of the paper's 72 walks stand (61 without), on steps shortened by
            a phase-locked DCM lag: README, walking.
        touchdown_radius: how close to its footprint (horizontally, m) a swing sole must
            be for a contact before the planned touchdown to end the swing; further away
            it is a scuff and the swing goes on (on the 36 free paper walks, a scuff at
            mid-swing 0.19 m short of the footprint had ended BAC wearer 3's step there,
            and the walk fell a few such steps later: README, walking).
        sensor_ticks: consecutive ticks a foot sensor must contradict a stance contact
            before it is released (or taken back).
        sole_damping: velocity damping of the stance-sole rows, 1/s (see WholeBodyQP).
        max_delay: longest wait for a late touchdown before the contact is forced, s.
        preview_time: preview horizon of the CoM servo, s.
        mu: friction coefficient of the contacts.
        solver: HQP back-end (a cascade: the torso level is damped).
        dt: control period, s.
    """

    gait: GaitParameters = field(default_factory=GaitParameters)
    feedback: str = "zif"
    clearance: float = 0.025
    swing_horizontal_end: float = 1.0
    swing_ramp: float | None = None
    swing_aim: bool = True
    com_dip: float = 0.0
    kp_swing: float = 400.0
    kd_swing: float = 40.0
    kp_com: float = 100.0
    kd_com: float = 20.0
    kp_torso: float = 100.0
    kd_torso: float = 20.0
    kp_posture: float = 25.0
    kd_posture: float = 10.0
    torso_damping: float = 0.05
    ramp_time: float = 0.05
    zmp_inset: float = 0.040
    descent_speed: float = 0.2
    touchdown_depth: float = 0.005
    step_adjustment_limit: float = 0.0
    touchdown_radius: float = 0.06
    sensor_ticks: int = 2
    sole_damping: float = 20.0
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
            sole_spacing_slack=True,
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
        # The roll of the swing sole, and of a stance sole its sensor lost, kept level.
        self.sole_roll = {
            f: FramePoseTask(
                f,
                kp_orientation=cfg.kp_swing,
                kd_orientation=cfg.kd_swing,
                mask=(False, False, False, True, False, False),
            )
            for f in SOLE.values()
        }
        # A sole out of the physics level but not swinging (being released before liftoff,
        # or lost by its sensor) has its motion damped out.
        self.release = {
            f: FramePoseTask(f, kp_position=0.0, kp_orientation=0.0) for f in SOLE.values()
        }
        # The torso upright: its pitch in the CoM level, its roll below (module docstring).
        self.torso_pitch = FramePoseTask(
            "torso",
            kp_orientation=cfg.kp_torso,
            kd_orientation=cfg.kd_torso,
            mask=(False, False, False, False, True, False),
        )
        self.torso = FramePoseTask(
            "torso",
            kp_orientation=cfg.kp_torso,
            kd_orientation=cfg.kd_torso,
            mask=(False, False, False, True, False, False),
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
        self.disagree = dict.fromkeys(SOLE.values(), 0)  # ticks the sensor contradicts
        self.landed: dict[int, np.ndarray] = {}  # step index -> (3,) sole at touchdown, m
        self.plan_offset = 0.0  # how far the step adjustments moved the footprints along x, m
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
        self.torso_pitch.rotation = self.heading
        self.swing.rotation = self.heading
        for task in self.sole_roll.values():
            task.rotation = self.heading
        self.omega = float(np.sqrt(-self.model.gravity[2] / (self.com_height - self.ground)))
        self.preview = PreviewController(
            self.com_height - self.ground, cfg.dt, preview_time=cfg.preview_time
        )
        self.zmp_table = self._zmp_reference()
        self.height = com_height(self.plan, self.com_height, cfg.com_dip)
        self.servo = np.zeros((3, 2))
        self.servo[0] = kin.com[:2]
        self.servo_error = np.zeros(2)

    def _zmp_reference(self) -> np.ndarray:
        """(N, 2) ZMP reference of the plan, m, sampled every tick from plan time 0 to
        the preview horizon past the plan's end."""
        cfg = self.config
        n = round((self.plan.duration + cfg.preview_time) / cfg.dt) + 2
        table = zmp_reference(self.plan, np.arange(n) * cfg.dt)
        # The sideways ZMP pulled zmp_inset inside the sole lines (the straight plan's
        # lines are y_mid ± half_width), double-support transfers scaled alike.
        inset = 1.0 - cfg.zmp_inset / self.half_width
        table[:, 1] = self.y_mid + inset * (table[:, 1] - self.y_mid)
        return table

    def _adjust_footsteps(self, state: State, kin: kinematics.Kinematics) -> None:
        """Move the next footprint, and those after it, by the sagittal DCM error.

        The divergent component of motion ``ξ = c + ċ / ω`` (x, m; c the model's CoM)
        moves away from the ZMP as ``ξ̇ = ω (ξ - p)``: an error ``e = ξ - ξ_ref`` against
        the preview servo's CoM at liftoff grows to ``e exp(ω T)`` by the touchdown a
        swing of ``T`` later, and the footprint moved by that much puts the next support
        under the DCM the robot really has (the capture point of Pratt et al. 2006; step
        location adjustment as in Griffin et al. 2017). Bounded by
        ``step_adjustment_limit``; the ZMP reference, and with it the servo's CoM, follows
        the moved footprints.

        The later footprints move too, keeping the step length from the moved one: the
        plan is re-anchored where the robot is, and a robot that keeps lagging its plan
        takes shorter steps and walks less far (README, walking). Moving the next
        footprint only, the plan's later ones kept, left the servo's CoM running ahead of
        the robot: 4 of the 11 free walks that fell without adjustment stood, against 9.
        """
        cfg = self.config
        step = self.plan.steps[self.step_index]
        xi = kin.com[0] + (kin.J_com[0] @ state.v) / self.omega
        xi_ref = self.servo[0, 0] + self.servo[1, 0] / self.omega
        growth = np.exp(self.omega * (step.t_touchdown - step.t_liftoff))
        limit = cfg.step_adjustment_limit
        shift = float(np.clip(growth * (xi - xi_ref), -limit, limit))
        self.plan = shift_steps(self.plan, self.step_index, np.array([shift, 0.0]))
        self.zmp_table = self._zmp_reference()
        self.plan_offset += shift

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
            t_lift = step.t_liftoff
            if tau >= t_lift - cfg.ramp_time:
                contact.ramp_to(0.0)
            if contact.weight == 0.0 and tau >= t_lift:
                if cfg.step_adjustment_limit > 0.0:
                    self._adjust_footsteps(state, kin)
                    step = self.plan.steps[self.step_index]
                self.swinging = step.side
                p0 = kin.pos[SOLE[step.side]].copy()
                p1 = np.array([*step.position, self.ground - cfg.touchdown_depth])
                self.swing_path = swing_trajectory(
                    p0,
                    p1,
                    t_lift,
                    step.t_touchdown,
                    cfg.clearance,
                    cfg.swing_horizontal_end,
                    cfg.swing_ramp,
                    self.ground if cfg.swing_aim else None,
                )
                self.swing.frame = SOLE[step.side]
        elif self.swinging is not None:
            step = steps[self.step_index]
            sole = SOLE[step.side]
            half = tau >= 0.5 * (step.t_liftoff + step.t_touchdown)
            late = tau >= step.t_touchdown
            waited = t - (step.t_touchdown + self.delay)
            if late and not state.feet[sole].contact and waited < cfg.max_delay - 1e-12:
                self.delay += cfg.dt  # the plan waits for the foot
                tau = t - self.delay
            near = np.linalg.norm(kin.pos[sole][:2] - step.position) <= cfg.touchdown_radius
            landed = state.feet[sole].contact and (late or (half and near))
            if landed or (late and waited >= cfg.max_delay):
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
                and tau >= upcoming.t_liftoff - self.config.ramp_time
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
        t1 = time.perf_counter()
        if self.plan is None:
            self._start(kin)
        tau_plan = self._update_phase(state.t, state, kin)
        zmp_now, window = self._zmp_window(tau_plan)
        self._advance_servo(zmp_now, window)
        gait_time = time.perf_counter() - t1
        phase = self.phase()
        levels: list[TaskLevel] = []
        swinging = SOLE.get(self.swinging)
        feet = []
        rolls = [self.sole_roll[swinging]] if swinging else []
        for f, c in self.contacts.items():
            if c.target == 0.0 and f != swinging:
                task = self.release[f]
                if c.weight == 0.0:  # lost by its sensor: brought straight down, level
                    task.velocity = np.array([0.0, 0.0, -cfg.descent_speed, 0.0, 0.0, 0.0])
                    task.mask = (True, True, True, False, True, False)
                    rolls.append(self.sole_roll[f])
                else:  # still loaded: its motion damped out
                    task.velocity = np.zeros(6)
                    task.mask = None
                feet.append(task)
        if self.swinging is not None:
            t2 = time.perf_counter()
            pos, vel, acc = self.swing_path(tau_plan)
            gait_time += time.perf_counter() - t2
            if tau_plan > self.plan.steps[self.step_index].t_touchdown:
                overtime = tau_plan - self.plan.steps[self.step_index].t_touchdown
                pos = pos - np.array([0.0, 0.0, cfg.descent_speed * overtime])
                vel = np.array([0.0, 0.0, -cfg.descent_speed])
            self.swing.position = pos
            self.swing.velocity = np.concatenate((vel, np.zeros(3)))
            self.swing.acceleration = np.concatenate((acc, np.zeros(3)))
            feet.append(self.swing)
            feet.append(self.torso_pitch)  # in single support, above the CoM (docstring)
        if feet:
            levels.append(TaskLevel("feet", feet))
        z, dz, ddz = self.height(tau_plan)
        com_ref = np.array([*self.servo[0], z])
        com_vel = np.array([*self.servo[1], dz])
        com_acc = np.array([*self.servo[2], ddz])
        com_velocity = kin.J_com @ state.v
        held = sum(self._holds(f) for f in SOLE.values())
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
            single_support=held == 1,
            lateral=held >= 1,
            omega=self.omega,
            soles=np.array([kin.pos["l_sole"][:2], kin.pos["r_sole"][:2]]),
        )
        t3 = time.perf_counter()
        centroidal = self.feedback.update(signals)
        feedback_time = time.perf_counter() - t3
        com_level, *below_com = centroidal.levels
        if self.swinging is None:
            com_level = replace(com_level, tasks=[*com_level.tasks, self.torso_pitch])
        levels.append(com_level)
        levels += below_com
        if rolls:
            levels.append(TaskLevel("sole_roll", rolls))
        levels.append(TaskLevel("torso_roll", [self.torso], damping=cfg.torso_damping))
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
            "plan_offset": self.plan_offset,
            "solve_time": result.timings["solve"],
            "kinematics_time": t1 - t0,
            "gait_time": gait_time,
            "feedback_time": feedback_time,
            "model_time": result.timings["model"],
            "build_time": result.timings["build"],
            "com_ref": centroidal.com_ref,
            "zmp_ref": np.array([*zmp_now, self.ground]),
            "com_error": centroidal.com_ref - kin.com,
            "torso_error": self.torso.error(kin)[3:],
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
