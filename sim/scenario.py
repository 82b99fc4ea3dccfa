"""Scenario files: TOML in, a validated :class:`Scenario` out, or one clear error.

A scenario says who walks (the wearer), with which controller, for how long, with which
pushes, sensors and logs. Every key is checked on load: an unknown key, a wrong type or an
out-of-range value raises :class:`ScenarioError` whose message names the file, the key and
what was expected; a key of an earlier version names its new key (:data:`RENAMED`) or
says why it went (:data:`REMOVED`). Nothing is run or written before the whole file is valid.

The schema is the dataclasses below; each field's metadata gives its unit and range.
Example (``scenarios/stand.toml``)::

    name = "stand"
    duration = 10.0          # s
    wearer = 2               # a study wearer id (coex_ctrl/models/wearers.toml), or "nominal"

    [controller]
    name = "pd"
    model_wearer = "nominal" # the controller's model: "simulated", "nominal", "estimated" or an id

    [gains]                  # balance and walking: the stack's gains (coex_ctrl.gains)
    kp_com = 100.0           # 1/s^2

    [log]
    rrd = true
    rate_hz = 100.0

A wearer who is not one of the study's is an inline table, for ``wearer`` and for
``controller.model_wearer``: ``wearer = { mass = 110.0, height = 1.95 }`` (kg, m), with an
optional ``breadth`` (m; by default the nominal wearer's scaled by height,
:func:`coex_ctrl.wearer.custom_wearer`).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from coex_ctrl.feedback import FEEDBACKS
from coex_ctrl.gains import DAMPED_SOLVERS, Gains
from coex_ctrl.gait import GaitParameters
from coex_ctrl.identification import IdentificationConfig
from coex_ctrl.walking import WalkingConfig
from coex_ctrl.walking.stepping import CAPTURE_MARGIN, MAX_CAPTURE_MARGIN
from coex_ctrl.wearer import BREADTH_RANGE, HEIGHT_RANGE, MASS_RANGE, study_wearers
from sim.disturbances import PAPER_PUSHES, Push
from sim.faults import KINDS, Fault, fault_targets
from sim.world import SOLE_SITES, robot_body_names, robot_motor_joints

__all__ = [
    "Scenario",
    "ScenarioError",
    "WearerSection",
    "load_scenario",
    "parse_scenario",
    "parse_wearer",
    "check_keys",
    "shown",
    "wearer_label",
]


def shown(value: Any, limit: int = 60) -> str:
    """``repr(value)`` for an error message, cut to about ``limit`` characters (a long
    list or string keeps its start and says how long it is)."""
    text = repr(value)
    if len(text) <= limit:
        return text
    size = f", {len(value)} items" if isinstance(value, list | dict) else ""
    return f"{text[:limit]}... ({len(text)} characters{size})"


def check_keys(entry: Any, keys: tuple[str, ...], where: str, error: type[ValueError]) -> None:
    """Raise ``error`` unless ``entry`` is a table of exactly ``keys``, naming ``where``
    and the first unknown or missing key."""
    if not isinstance(entry, dict):
        raise error(f"{where}: expected a table of {list(keys)}, got {shown(entry)}")
    unknown = [k for k in entry if k not in keys]
    if unknown:
        raise error(f"{where}: unknown key {shown(unknown[0])}; expected the keys {list(keys)}")
    missing = [k for k in keys if k not in entry]
    if missing:
        raise error(f"{where}: missing key {shown(missing[0])}")


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message is one line naming file and key."""


def _f(default: Any, help: str, lo: float | None = None, hi: float | None = None, **kw: Any):
    """A field with its help text and inclusive range."""
    meta = {"help": help, "min": lo, "max": hi} | kw
    if isinstance(default, list | dict):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    return field(default=default, metadata=meta)


_GAINS = Gains()
_WALKING = WalkingConfig()
# s: the walk's CoM starts towards the first step about this long before it
# (docs/experiments/029-wearer-identification.md)
ESTIMATION_LEAD = 1.0
_GAIT = GaitParameters()


@dataclass(frozen=True)
class WearerSection:
    """A wearer given by size, not one of the study's (:func:`coex_ctrl.wearer.custom_wearer`)."""

    mass: float = _f(dataclasses.MISSING, "body mass", *MASS_RANGE, unit="kg")
    height: float = _f(dataclasses.MISSING, "stature", *HEIGHT_RANGE, unit="m")
    breadth: float | None = _f(
        None,
        "shoulder breadth across the arms (default: the nominal wearer's, scaled by height)",
        *BREADTH_RANGE,
        unit="m",
    )


@dataclass(frozen=True)
class ControllerSection:
    name: str = _f(
        "pd",
        'controller: "pd", "balance", or a walking feedback "zif", "bac", "cmc"',
        choices=("pd", "balance", "zif", "bac", "cmc"),
    )
    model_wearer: str | int | WearerSection = _f(
        "simulated",
        'wearer of the controller\'s model: "simulated", "nominal", "estimated" (identified'
        " in the stance before the walk, coex_ctrl.identification), a study id or a table"
        " { mass, height, breadth }",
    )
    kp: float = _f(3000.0, "pd: joint stiffness, N m/rad", 0.0, 1e5)
    kd: float = _f(100.0, "pd: joint damping, N m s/rad", 0.0, 1e4)
    solver: str = _f(_WALKING.solver, "balance, walking: HQP back-end", choices=DAMPED_SOLVERS)
    mu: float = _f(
        _WALKING.mu, "balance, walking: friction coefficient the controller assumes", 0.05, 3.0
    )
    stepping: bool = _f(
        False,
        "zif, bac, cmc with gait.n_steps = 0: a stance that steps when a push carries the"
        " capture point out of the soles fore or aft (coex_ctrl.walking.stepping)",
    )
    capture_margin: float = _f(
        CAPTURE_MARGIN,
        "stepping: how far inside the soles' front and back edges the capture point may"
        " reach before a step, m",
        0.0,
        MAX_CAPTURE_MARGIN,
    )


@dataclass(frozen=True)
class GainsSection:
    """The stack's shared gains, :class:`coex_ctrl.gains.Gains` field by field."""

    kp_com: float = _f(_GAINS.kp_com, "CoM stiffness, 1/s^2", 0.0, 1e4)
    kd_com: float = _f(_GAINS.kd_com, "CoM damping, 1/s", 0.0, 1e3)
    kp_torso: float = _f(_GAINS.kp_torso, "torso orientation stiffness, 1/s^2", 0.0, 1e4)
    kd_torso: float = _f(_GAINS.kd_torso, "torso orientation damping, 1/s", 0.0, 1e3)
    kp_posture: float = _f(_GAINS.kp_posture, "joint posture stiffness, 1/s^2", 0.0, 1e4)
    kd_posture: float = _f(_GAINS.kd_posture, "joint posture damping, 1/s", 0.0, 1e3)
    torso_damping: float = _f(
        _GAINS.torso_damping, "damping of the torso-roll level, rad/s^2", 0.0, 10.0
    )


@dataclass(frozen=True)
class GaitSection:
    """The walk: :class:`coex_ctrl.gait.GaitParameters` and the gait fields of
    :class:`coex_ctrl.walking.WalkingConfig`, by the same names."""

    step_length: float = _f(_GAIT.step_length, "forward distance between footprints, m", 0.0, 0.6)
    step_period: float = _f(_GAIT.step_period, "double support + swing, s", 0.2, 5.0)
    double_support_ratio: float = _f(
        _GAIT.double_support_ratio, "fraction of the step period in double support", 0.05, 0.95
    )
    n_steps: int = _f(_GAIT.n_steps, "number of steps (0: a stance)", 0, 1000)
    t_start: float = _f(_GAIT.t_start, "quiet double stance before the first step, s", 0.0, 100.0)
    first_swing: str = _f("left", "the foot that swings first", choices=("left", "right"))
    clearance: float = _f(_WALKING.clearance, "swing-foot height at mid-swing, m", 0.0, 0.2)
    landing_time: float = _f(
        _WALKING.landing_time,
        "the swing's last part, a straight descent over the footprint, s",
        0.0,
        0.2,
    )
    landing_speed: float = _f(_WALKING.landing_speed, "the speed of that descent, m/s", 0.0, 1.0)
    landing_lead: float = _f(
        _WALKING.landing_lead,
        "how long before the planned touchdown the descent passes the ground, s",
        0.0,
        0.2,
    )
    com_dip: float = _f(
        _WALKING.com_dip, "how far the CoM height comes down in each double support, m", 0.0, 0.1
    )
    step_adaptation: bool = _f(
        _WALKING.step_adaptation, "adapt the swing's footprint and touchdown time to the DCM"
    )
    adaptation_dead_band: float = _f(
        _WALKING.adaptation_dead_band,
        "the DCM error the step adaptation leaves to the feedback law, m",
        0.0,
        0.2,
    )
    max_step: float = _f(
        _WALKING.max_step, "farthest footprint from the stance sole along x, m", 0.05, 0.6
    )
    swing_min: float = _f(_WALKING.swing_min, "shortest adapted swing, s", 0.05, 5.0)
    swing_max: float = _f(_WALKING.swing_max, "longest adapted swing, s", 0.05, 5.0)


# Keys of earlier versions: the new key, or why the key went.
RENAMED = {
    **{
        f"controller.{k}": f"gains.{k}"
        for k in ("kp_com", "kd_com", "kp_torso", "kd_torso", "kp_posture", "kd_posture")
    },  # fmt: skip
}
REMOVED = {
    **{
        k: "the DCM step adjustment gave way to the step adaptation, gait.step_adaptation"
        " (docs/experiments/039-step-adaptation.md)"
        for k in ("gait.step_adjustment", "gait.step_adjustment_limit")
    },
    "gait.horizontal_end": "the swing's horizontal path is always the quintic"
    " (docs/experiments/004-swing-path.md)",
    "gait.swing_ramp": "the swing's horizontal path is always the quintic"
    " (docs/experiments/004-swing-path.md)",
    "gait.aim_touchdown": "the swing ends in a straight descent over its footprint"
    " (docs/experiments/031-slow-landing.md)",
    "gait.touchdown_depth": "the swing ends in a straight descent through the ground,"
    " gait.landing_lead before the planned touchdown (docs/experiments/031-slow-landing.md)",
}


@dataclass(frozen=True)
class WorldSection:
    floor_friction: float = _f(1.0, "Coulomb friction of sole on floor", 0.05, 3.0)
    timestep: float = _f(0.001, "physics timestep, s", 1e-4, 5e-3)


@dataclass(frozen=True)
class ControlSection:
    rate_hz: float = _f(1000.0, "controller ticks per second", 50.0, 10000.0)


@dataclass(frozen=True)
class SensorsSection:
    contact_threshold: float = _f(10.0, "normal force for contact, N", 0.0, 1000.0)
    noise_q: float = _f(0.0, "joint angle noise SD, rad", 0.0, 0.1)
    noise_v: float = _f(0.0, "velocity noise SD, m/s or rad/s", 0.0, 1.0)
    noise_force: float = _f(0.0, "foot force noise SD, N", 0.0, 100.0)
    noise_tau: float = _f(0.0, "joint torque sensor noise SD, N m", 0.0, 100.0)
    delay_ticks: int = _f(0, "sensor delay, control ticks", 0, 100)
    seed: int = _f(0, "noise seed", 0, 2**31 - 1)


@dataclass(frozen=True)
class LogSection:
    rrd: bool = _f(True, "write a Rerun .rrd log")
    rate_hz: float = _f(
        100.0, "recorded samples per second (100 Hz for the paper's scores)", 100.0, 1000.0
    )


@dataclass(frozen=True)
class StanceSection:
    knee: float = _f(0.10, "knee flexion of the initial standing pose, rad", 0.0, 0.8)


@dataclass(frozen=True)
class UncertaintySection:
    mass_scale: float = _f(
        1.0,
        "the simulated wearer's mass times this (segments by de Leva; the exo and the"
        " controller's model unchanged)",
        0.5,
        2.0,
    )
    upper_body_shift: list[float] = _f(
        [0.0, 0.0, 0.0],
        "the simulated wearer's trunk, head and arms moved by this, pelvis axes, m"
        " (each within 0.2 m; the controller's model unchanged)",
        length=3,
    )


@dataclass(frozen=True)
class PushSection:
    force: list[float] = _f([0.0, 0.0, 0.0], "peak force, world axes, N", length=3)
    start: float = _f(0.0, "start time, s", 0.0, 1e4)
    duration: float = _f(0.05, "pulse length, s", 1e-4, 10.0)
    edge: float = _f(0.01, "first-order lag time constant of the edges, s", 0.0, 1.0)
    body: str = _f("pelvis", "body pushed (at its CoM)")


@dataclass(frozen=True)
class FaultSection:
    kind: str = _f(dataclasses.MISSING, "what fails (sim.faults)", choices=KINDS)
    target: str = _f(
        dataclasses.MISSING, 'a sole site, a motor\'s joint or "controller" (sim.faults)'
    )
    start: float = _f(dataclasses.MISSING, "window start, s", 0.0, 1e4)
    duration: float = _f(dataclasses.MISSING, "window length, s", 1e-3, 1e4)
    severity: float = _f(
        1.0, "the share of the window's ticks acted on (motor_weak: of the limit lost)", 0.0, 1.0
    )


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (see the module docstring)."""

    name: str = _f("", "scenario name (default: the file name)")
    description: str = _f("", "free text")
    duration: float = _f(10.0, "simulated time, s", 0.01, 3600.0)
    wearer: str | int | WearerSection = _f(
        2, 'study wearer id, "nominal" or a table { mass, height, breadth }'
    )
    fall_height: float = _f(0.5, "a fall when the pelvis drops below, m", 0.0, 2.0)
    push_schedule: str = _f("none", "ready-made pushes", choices=("none", "paper"))
    controller: ControllerSection = field(default_factory=ControllerSection)
    gains: GainsSection = field(default_factory=GainsSection)
    gait: GaitSection = field(default_factory=GaitSection)
    world: WorldSection = field(default_factory=WorldSection)
    control: ControlSection = field(default_factory=ControlSection)
    sensors: SensorsSection = field(default_factory=SensorsSection)
    log: LogSection = field(default_factory=LogSection)
    stance: StanceSection = field(default_factory=StanceSection)
    uncertainty: UncertaintySection = field(default_factory=UncertaintySection)
    pushes: list[PushSection] = field(default_factory=list, metadata={"help": "extra pushes"})
    faults: list[FaultSection] = field(
        default_factory=list, metadata={"help": "injected faults (sim.faults)"}
    )

    def all_pushes(self) -> list[Push]:
        """The schedule's pushes followed by the listed ones."""
        schedule = list(PAPER_PUSHES) if self.push_schedule == "paper" else []
        return schedule + [
            Push(p.body, tuple(p.force), p.start, p.duration, p.edge) for p in self.pushes
        ]

    def all_faults(self) -> tuple[Fault, ...]:
        """The listed faults."""
        return tuple(Fault(f.kind, f.target, f.start, f.duration, f.severity) for f in self.faults)

    def replace(self, **changes: Any) -> Scenario:
        """A copy with top-level fields changed (the CLI's --wearer, --duration...)."""
        plain = {
            key: dataclasses.asdict(value) if dataclasses.is_dataclass(value) else value
            for key, value in changes.items()
        }
        return parse_scenario(dataclasses.asdict(self) | plain, self.name or "scenario")


def _type_name(tp: Any) -> str:
    if typing.get_origin(tp) in (types.UnionType, typing.Union):
        return " or ".join(_type_name(t) for t in typing.get_args(tp) if t is not types.NoneType)
    if typing.get_origin(tp) is list:
        return f"a list of {_type_name(typing.get_args(tp)[0])}"
    return {float: "a number", int: "an integer", str: "a string", bool: "true or false"}.get(
        tp, f"a table [{getattr(tp, '__name__', tp)}]"
    )


def _check_scalar(tp: Any, value: Any) -> bool:
    if tp is bool:
        return isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if tp is float:
        return (
            isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
        )
    if tp is str:
        return isinstance(value, str)
    if tp is types.NoneType:  # an optional key left out (a parsed scenario written back)
        return value is None
    return False


def _convert(tp: Any, value: Any, key: str, meta: dict) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ScenarioError(f"{key}: expected {_type_name(tp)}, got {shown(value)}")
        return _build(tp, value, key)
    if origin is list:
        (item,) = typing.get_args(tp)
        if not isinstance(value, list):
            raise ScenarioError(f"{key}: expected {_type_name(tp)}, got {shown(value)}")
        if meta.get("length") is not None and len(value) != meta["length"]:
            raise ScenarioError(f"{key}: expected {meta['length']} values, got {len(value)}")
        return [_convert(item, v, f"{key}[{k}]", {}) for k, v in enumerate(value)]
    options = typing.get_args(tp) if origin in (types.UnionType, typing.Union) else (tp,)
    table = next((t for t in options if dataclasses.is_dataclass(t)), None)
    if table is not None and isinstance(value, dict):
        return _build(table, value, key)
    if not any(_check_scalar(t, value) for t in options):
        raise ScenarioError(f"{key}: expected {_type_name(tp)}, got {shown(value)}")
    lo, hi = meta.get("min"), meta.get("max")
    if (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and ((lo is not None and value < lo) or (hi is not None and value > hi))
    ):
        unit = f" {meta['unit']}" if meta.get("unit") else ""
        raise ScenarioError(
            f"{key}: expected a value in [{lo:g}, {hi:g}]{unit}, got {shown(value)}"
        )
    if meta.get("choices") and value not in meta["choices"]:
        raise ScenarioError(f"{key}: expected one of {list(meta['choices'])}, got {shown(value)}")
    return float(value) if float in options and isinstance(value, int) else value


def _build(cls: type, data: dict, where: str) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        key = unknown[0] if cls is Scenario else f"{where}.{unknown[0]}"
        if key in RENAMED:
            raise ScenarioError(f"{key} is now {RENAMED[key]}: rename the key")
        if key in REMOVED:
            raise ScenarioError(f"{key} was removed: {REMOVED[key]}")
        raise ScenarioError(f"unknown key {shown(key)}; expected one of {sorted(fields)}")
    missing = [
        name
        for name, f in fields.items()
        if name not in data
        and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise ScenarioError(f"{where}: missing key {shown(missing[0])}")
    hints = typing.get_type_hints(cls)
    values = {}
    for name, value in data.items():
        key = name if cls is Scenario else f"{where}.{name}"
        values[name] = _convert(hints[name], value, key, dict(fields[name].metadata))
    return cls(**values)


def _is_multiple(a: float, b: float) -> bool:
    return abs(a / b - round(a / b)) < 1e-9 and round(a / b) >= 1


def _check_references(s: Scenario) -> None:
    """Cross-field checks: the wearer ids and the pushed bodies exist, the rates divide
    each other."""
    if not _is_multiple(1.0 / s.control.rate_hz, s.world.timestep):
        raise ScenarioError(
            f"control.rate_hz: the control period 1/{s.control.rate_hz:g} s must be a whole "
            f"number of world.timestep ({s.world.timestep:g} s)"
        )
    if not _is_multiple(s.control.rate_hz, s.log.rate_hz) or not _is_multiple(s.log.rate_hz, 100):
        raise ScenarioError(
            f"log.rate_hz: expected a multiple of 100 Hz that divides control.rate_hz "
            f"({s.control.rate_hz:g}), got {s.log.rate_hz:g}"
        )
    shift = s.uncertainty.upper_body_shift
    if max(abs(x) for x in shift) > 0.2:
        raise ScenarioError(
            f"uncertainty.upper_body_shift: expected each component within 0.2 m, got {shift}"
        )
    g = s.gait
    swing = g.step_period * (1.0 - g.double_support_ratio)
    if not g.landing_time < swing:
        raise ScenarioError(
            f"gait.landing_time: expected less than the swing's {swing:g} s "
            f"(gait.step_period x (1 - gait.double_support_ratio)), got {g.landing_time:g}"
        )
    if g.landing_lead > g.landing_time:
        raise ScenarioError(
            f"gait.landing_lead: expected at most gait.landing_time ({g.landing_time:g} s), "
            f"got {g.landing_lead:g}"
        )
    if g.swing_max < g.swing_min:
        raise ScenarioError(
            f"gait.swing_max: expected at least gait.swing_min ({g.swing_min:g} s), "
            f"got {g.swing_max:g}"
        )
    c = s.controller
    if c.stepping and (c.name not in FEEDBACKS or g.n_steps != 0):
        raise ScenarioError(
            f"controller.stepping: a stance that steps is a walking controller "
            f"{sorted(FEEDBACKS)} on a plan of no steps (gait.n_steps = 0; its steps are the "
            f"recovery's), got controller.name {shown(c.name)} and gait.n_steps {g.n_steps}"
        )
    bodies = robot_body_names()
    for k, push in enumerate(s.pushes):
        if push.body not in bodies:
            raise ScenarioError(
                f"pushes[{k}].body: unknown body {shown(push.body)}; expected one of {list(bodies)}"
            )
    for k, fault in enumerate(s.faults):
        targets = fault_targets(fault.kind, SOLE_SITES, robot_motor_joints())
        if fault.target not in targets:
            raise ScenarioError(
                f"faults[{k}].target: {shown(fault.target)} cannot have a {fault.kind} "
                f"fault; expected one of {targets}"
            )
    ids = sorted(study_wearers())
    for key, value in (
        ("wearer", s.wearer),
        ("controller.model_wearer", s.controller.model_wearer),
    ):
        allowed = ("nominal", "simulated", "estimated") if key != "wearer" else ("nominal",)
        if isinstance(value, str) and value not in allowed:
            raise ScenarioError(
                f"{key}: expected a study wearer id {ids} or one of {list(allowed)}"
                f", got {shown(value)}"
            )
        if isinstance(value, int) and value not in ids:
            raise ScenarioError(f"{key}: unknown wearer {value}; the study wearers are {ids}")
    end = IdentificationConfig.end  # the default window's end, s
    estimated = s.controller.model_wearer == "estimated"
    if estimated and s.controller.name in FEEDBACKS and s.gait.t_start < end + ESTIMATION_LEAD:
        raise ScenarioError(
            f'gait.t_start: controller.model_wearer = "estimated" identifies the wearer '
            f"in the stance until {end:g} s, before the CoM starts towards the first "
            f"step; expected t_start >= {end + ESTIMATION_LEAD:g} s, got {s.gait.t_start:g}"
        )


def parse_wearer(text: str) -> str | int | WearerSection:
    """A wearer as the command line gives it: a study id, a word such as ``nominal``, or
    ``mass=KG,height=M[,breadth=M]``, checked as the scenario's ``wearer`` table.

    Raises:
        ScenarioError: a malformed table or a value out of range, one line naming
            ``wearer`` or ``wearer.<key>``. An id or a word is checked where it is used
            (:func:`parse_scenario`).
    """
    text = text.strip()
    if "=" not in text:
        return int(text) if text.isdigit() else text
    data: dict[str, float] = {}
    for item in text.split(","):
        key, sep, value = (part.strip() for part in item.partition("="))
        if not sep or not key:
            raise ScenarioError(f"wearer: expected mass=KG,height=M[,breadth=M], got {shown(text)}")
        if key in data:
            raise ScenarioError(f"wearer.{key}: given twice in {shown(text)}")
        try:
            data[key] = float(value)
        except ValueError:
            raise ScenarioError(f"wearer.{key}: expected a number, got {shown(value)}") from None
    return _build(WearerSection, data, "wearer")


def wearer_label(wearer: str | int | WearerSection) -> str:
    """A short name of a scenario's wearer for file names and tables: the study id,
    ``nominal``, or mass and height (and breadth if given), e.g. ``110kg_1.95m``."""
    if not isinstance(wearer, WearerSection):
        return str(wearer)
    label = f"{wearer.mass:g}kg_{wearer.height:g}m"
    return label if wearer.breadth is None else f"{label}_{wearer.breadth:g}m"


def parse_scenario(data: dict, name: str = "scenario") -> Scenario:
    """Validate a scenario given as a dict (a parsed TOML document)."""
    scenario = _build(Scenario, data, name)
    if not scenario.name:
        scenario = dataclasses.replace(scenario, name=name)
    _check_references(scenario)
    return scenario


def read_toml(path: Path, error: type[ValueError], what: str) -> dict:
    """The parsed TOML file ``path``.

    Raises:
        error: with one line naming the file and what was expected: ``"<file>: no such
            <what> file"``, ``"<file>: cannot read the <what> file: ..."`` (a folder, no
            permission), ``"<file>: not a UTF-8 text file ..."`` or ``"<file>: not valid
            TOML: ..."``.
    """
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise error(f"{path}: no such {what} file") from None
    except OSError as err:
        raise error(f"{path}: cannot read the {what} file: {err.strerror or err}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise error(
            f"{path}: not a UTF-8 text file (a {what} file is TOML, UTF-8 encoded): byte "
            f"0x{raw[err.start]:02x} at position {err.start}"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        message = " ".join(str(err).split())
        raise error(f"{path}: not valid TOML: {message}") from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Raises:
        ScenarioError: with a one-line message ``"<file>: <key>: <what was expected>"``.
    """
    path = Path(path)
    data = read_toml(path, ScenarioError, "scenario")
    try:
        return parse_scenario(data, path.stem)
    except ScenarioError as err:
        raise ScenarioError(f"{path}: {err}") from None
