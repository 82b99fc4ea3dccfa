"""One scenario, one run: build the world and the controller, run, write metrics and log.

The controller gets a model of its own, built for ``controller.model_wearer`` (the
simulated wearer, the nominal one, or another study wearer): model uncertainty is a
choice of the scenario, never an accident of sharing objects with the simulator.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from coex_ctrl.controller import BalanceConfig, BalanceController
from coex_ctrl.feedback import FEEDBACKS
from coex_ctrl.gains import Gains
from coex_ctrl.gait import GaitParameters
from coex_ctrl.identification import IdentificationConfig, IdentifyingController, wearer_model
from coex_ctrl.interface import Controller
from coex_ctrl.joint_pd import JointPDController
from coex_ctrl.model import RobotModel
from coex_ctrl.walking import SteppingController, WalkingConfig, WalkingController
from coex_ctrl.wearer import Wearer, custom_wearer, nominal_wearer, study_wearer
from sim.faults import fault_metrics
from sim.log import write_rrd
from sim.metrics import compute_metrics, identification_metrics, write_metrics
from sim.runner import Checkpoint, RunConfig, RunResult, checkpoint, resume, run
from sim.scenario import Scenario, WearerSection
from sim.sensors import SensorConfig
from sim.stops import controlled_stop, recoveries
from sim.world import World, WorldConfig, build_world, standing_pose

__all__ = [
    "Outputs",
    "build_controller",
    "make_controller",
    "resolve_wearer",
    "run_scenario",
    "scenario_checkpoint",
    "simulate_scenario",
]

# The [gait] keys that are footstep-plan parameters; the others are WalkingConfig fields.
GAIT_PLAN_FIELDS = frozenset(f.name for f in fields(GaitParameters))


@dataclass(frozen=True)
class Outputs:
    """Where a run's files went (None when not written)."""

    metrics: Path
    rrd: Path | None


def resolve_wearer(spec: str | int | WearerSection, simulated: Wearer | None = None) -> Wearer:
    """A wearer from a scenario value: a study id, "nominal", "simulated" or a table of
    mass, height and breadth."""
    if isinstance(spec, WearerSection):
        return custom_wearer(spec.mass, spec.height, spec.breadth)
    if spec == "simulated":
        if simulated is None:
            raise ValueError('"simulated" names the simulated wearer, which is not given here')
        return simulated
    if spec == "nominal":
        return nominal_wearer()
    return study_wearer(int(spec))


def controller_model(scenario: Scenario, simulated: Wearer) -> RobotModel:
    """The controller's own rigid-body model of the exo and its (assumed) wearer.

    The exo's geometry is the one really fitted (adjusted to the simulated wearer's
    height: the controller knows its own hardware); the wearer's segments are those of
    ``controller.model_wearer``, whose mass and height may differ from the simulated one
    (``"estimated"``: the nominal wearer's, until the controller has identified its own).
    """
    spec = scenario.controller.model_wearer
    wearer = resolve_wearer("nominal" if spec == "estimated" else spec, simulated)
    return wearer_model(wearer, exo_height=simulated.height)


def make_controller(scenario: Scenario, simulated: Wearer) -> Controller:
    """The scenario's controller on its own model (:func:`controller_model`); with
    ``controller.model_wearer = "estimated"`` wrapped in
    :class:`coex_ctrl.identification.IdentifyingController`, which rebuilds it on the wearer
    it identifies in the stance before the walk."""
    model = controller_model(scenario, simulated)
    if scenario.controller.model_wearer != "estimated":
        return build_controller(scenario, model)
    return IdentifyingController(
        model,
        lambda m: build_controller(scenario, m),
        IdentificationConfig(exo_height=simulated.height),
    )


def gait_parameters(scenario: Scenario) -> GaitParameters:
    """The footstep-plan parameters of the scenario's ``[gait]`` section."""
    gait = asdict(scenario.gait)
    return GaitParameters(**{k: gait[k] for k in GAIT_PLAN_FIELDS if k in gait})


def build_controller(scenario: Scenario, model: RobotModel) -> Controller:
    """The controller named by the scenario, built on ``model``; every scenario key of
    ``[controller]``, ``[gains]`` and ``[gait]`` goes to the config field of its name."""
    c = scenario.controller
    q_ref = standing_pose(model, scenario.stance.knee)[7:]
    if c.name == "pd":
        return JointPDController(model, q_ref, kp=c.kp, kd=c.kd)
    common = {
        "gains": Gains(**asdict(scenario.gains)),
        "mu": c.mu,
        "solver": c.solver,
        "dt": 1.0 / scenario.control.rate_hz,
    }
    if c.name == "balance":
        return BalanceController(model, q_ref, BalanceConfig(**common))
    if c.name in FEEDBACKS:
        walking = {k: v for k, v in asdict(scenario.gait).items() if k not in GAIT_PLAN_FIELDS}
        config = WalkingConfig(gait=gait_parameters(scenario), feedback=c.name, **walking, **common)
        if c.stepping:
            return SteppingController(model, q_ref, config, c.capture_margin)
        return WalkingController(model, q_ref, config)
    raise ValueError(f"unknown controller {c.name!r}")


def make_world(scenario: Scenario) -> World:
    """The simulated world for the scenario's wearer, changed by its ``[uncertainty]``
    (mass scale, upper body moved), reset to the standing pose."""
    wearer = resolve_wearer(scenario.wearer)
    u = scenario.uncertainty
    world = build_world(
        replace(wearer, mass=wearer.mass * u.mass_scale),
        WorldConfig(floor_friction=scenario.world.floor_friction, timestep=scenario.world.timestep),
        upper_body_shift=tuple(u.upper_body_shift),
    )
    world.reset(standing_pose(world.robot, scenario.stance.knee))
    return world


def run_config(scenario: Scenario) -> RunConfig:
    return RunConfig(
        duration=scenario.duration,
        control_rate_hz=scenario.control.rate_hz,
        record_rate_hz=scenario.log.rate_hz,
        fall_height=scenario.fall_height,
        sensors=SensorConfig(**asdict(scenario.sensors)),
        faults=scenario.all_faults(),
    )


def scenario_checkpoint(scenario: Scenario, t: float) -> Checkpoint:
    """The scenario's run up to ``t`` without its pushes (:func:`sim.runner.checkpoint`),
    for :func:`simulate_scenario` to continue with the pushes of any run that differs from
    it only in pushes starting at ``t`` or later and in its duration.

    Raises:
        ValueError: a push of the scenario starts before ``t``, or ``t`` is past its
            duration.
    """
    early = [p.start for p in scenario.all_pushes() if p.start < t]
    if early:
        raise ValueError(f"checkpoint at {t:g} s: the scenario pushes at {early[0]:g} s")
    world = make_world(scenario)
    controller = make_controller(scenario, resolve_wearer(scenario.wearer))
    start = checkpoint(world, controller, run_config(scenario), t)
    return replace(start, source=_unpushed(scenario))


def _unpushed(scenario: Scenario) -> Scenario:
    """The scenario without its pushes and duration: what a checkpoint of it depends on."""
    return replace(scenario, pushes=[], push_schedule="none", duration=0.01)


def simulate_scenario(
    scenario: Scenario,
    progress: Callable[[float], None] | None = None,
    start: Checkpoint | None = None,
) -> tuple[RunResult, dict, World]:
    """Run a scenario in memory: the run result, its metrics dict and the world it ran in.

    A controller exception does not raise: it is in the metrics' outcome. With faults
    the metrics have ``"faults"`` (:func:`sim.faults.fault_metrics`) and ``"stop"``
    (:func:`sim.stops.controlled_stop`); with ``controller.stepping``, ``"stepping"``
    (:func:`sim.stops.recoveries`). With
    ``controller.model_wearer = "estimated"`` the metrics have ``"identification"``
    (:func:`sim.metrics.identification_metrics`).

    Args:
        start: a :func:`scenario_checkpoint` of this scenario (the same but for its pushes
            and duration) to continue instead of running from the stance: the same result
            but for the wall time, which counts the ticks after it.

    Raises:
        ValueError: ``start`` is not this scenario's (:func:`sim.runner.resume`).
    """
    if start is None:
        world = make_world(scenario)
        # the controller's model knows the wearer as listed, not the [uncertainty] changes
        listed = resolve_wearer(scenario.wearer)
        controller = make_controller(scenario, listed)
        result = run(world, controller, run_config(scenario), scenario.all_pushes(), progress)
    else:
        if start.source != _unpushed(scenario):
            raise ValueError(
                "simulate_scenario: the checkpoint is not of this scenario (it differs in "
                "more than its pushes and duration)"
            )
        result, world = resume(start, run_config(scenario), scenario.all_pushes(), progress)
    info = {
        "scenario": scenario.name,
        "wearer": _wearer_info(scenario.wearer),
        "controller": scenario.controller.name,
        "controller_model_wearer": _wearer_info(scenario.controller.model_wearer),
        "system_mass_kg": world.robot.total_mass,
        "wall_time_s": result.wall_time,
    }
    metrics = compute_metrics(result.trace, result.outcome, info)
    if scenario.faults:
        dt = 1.0 / scenario.control.rate_hz
        metrics["faults"] = fault_metrics(
            scenario.all_faults(), result.fault_ticks, dt, result.trace
        )
        metrics["stop"] = controlled_stop(result.trace, result.outcome.fell)
    if scenario.controller.stepping:
        metrics["stepping"] = recoveries(result.trace, result.outcome.fell)
    if scenario.controller.model_wearer == "estimated" and len(result.trace):
        metrics["identification"] = identification_metrics(
            result.trace, world.robot.total_mass, tuple(scenario.uncertainty.upper_body_shift)
        )
    return result, metrics, world


def _wearer_info(spec: str | int | WearerSection) -> str | int | dict:
    """A scenario's wearer value for the metrics: as given, or for a table the wearer it
    makes (mass kg, height m, breadth m: the default breadth filled in)."""
    if isinstance(spec, WearerSection):
        w = resolve_wearer(spec)
        return {"mass": w.mass, "height": w.height, "breadth": w.breadth}
    return spec


def run_scenario(
    scenario: Scenario,
    out: Path,
    rrd: bool | None = None,
    progress: Callable[[float], None] | None = None,
) -> tuple[RunResult, dict, Outputs]:
    """Run a scenario and write ``<out>.metrics.json`` and (if logging) ``<out>.rrd``.

    Args:
        out: output path without suffix (a ``.rrd`` suffix is accepted and dropped).
        rrd: override the scenario's ``log.rrd``.

    Returns:
        The run result, the metrics dict and the written paths. A controller exception
        does not raise: it is in the metrics' outcome, and the files are still written.
    """
    out = Path(out)
    if out.suffix == ".rrd":
        out = out.with_suffix("")
    result, metrics, world = simulate_scenario(scenario, progress)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_rrd_now = scenario.log.rrd if rrd is None else rrd
    # Suffixes appended, not substituted: "knee_0.45" keeps its ".45".
    rrd_path = (
        write_rrd(out.with_name(out.name + ".rrd"), result.trace, world.model)
        if write_rrd_now
        else None
    )
    metrics_path = write_metrics(out.with_name(out.name + ".metrics.json"), metrics)
    return result, metrics, Outputs(metrics_path, rrd_path)
