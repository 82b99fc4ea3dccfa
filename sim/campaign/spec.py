"""Campaign specs: parsing, validation, and the tasks a spec stands for.

A spec's keys and an example are in ``docs/campaigns.md``. Every check happens before
anything runs: :func:`parse_campaign` builds and validates every task's scenario
(:mod:`sim.scenario`) and, for a push-threshold campaign, every search
(:mod:`sim.threshold`), for a fault campaign every fault run (:mod:`sim.fault_grid`); a
problem raises :class:`CampaignError` with one line naming the
key and what was expected.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from coex_ctrl.wearer import study_wearers
from sim.campaign.cache import code_version, task_key
from sim.fault_grid import FaultGrid, FaultGridError, fault_runs, parse_fault_grid
from sim.scenario import (
    ControllerSection,
    ScenarioError,
    SensorsSection,
    check_keys,
    parse_scenario,
    read_toml,
    shown,
)
from sim.threshold import Search, ThresholdError, ThresholdSpec, parse_threshold, searches

ANALYSES = ("paper", "push_threshold", "faults", "none")
MAX_TASKS = 100_000  # runs one spec may make (each is a simulation of seconds to minutes)
CONTROLLERS = tuple(dataclasses.fields(ControllerSection)[0].metadata["choices"])
_SEED = {f.name: f for f in dataclasses.fields(SensorsSection)}["seed"].metadata
SEED_RANGE = (_SEED["min"], _SEED["max"])  # sensors.seed's


class CampaignError(ValueError):
    """A campaign spec that cannot be used; the message is one line naming file and key."""


@dataclass(frozen=True)
class Sweep:
    """One swept scenario key (dotted, e.g. ``"gait.step_length"``) and its values."""

    key: str
    values: list[Any]


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign (its keys: ``docs/campaigns.md``).

    Attributes:
        name: campaign name (default: the spec file's stem).
        description: free text.
        analysis: the report's statistics, ``"paper"`` (the paper's ANOVA and pairwise
            tests), ``"push_threshold"`` (the threshold searches), ``"faults"`` (the
            fault grid's verdicts) or ``"none"``.
        scenarios: scenario file path -> its parsed TOML data.
        wearers: study wearer ids (or ``"nominal"``).
        controllers: controller names (``"zif"``, ``"bac"``, ``"cmc"``, ...).
        seeds: ``sensors.seed`` of each run.
        rrd: keep each run's Rerun log.
        set: dotted scenario key -> value, applied to every run.
        sweeps: grid over scenario keys (their product).
        threshold: the push-threshold searches (:mod:`sim.threshold`), with
            ``analysis = "push_threshold"``; None otherwise.
        fault_grid: the fault runs (:mod:`sim.fault_grid`), with ``analysis = "faults"``;
            None otherwise.
    """

    name: str
    description: str
    analysis: str
    scenarios: dict[Path, dict]
    wearers: list[int | str]
    controllers: list[str]
    seeds: list[int] = field(default_factory=lambda: [0])
    rrd: bool = False
    set: dict[str, Any] = field(default_factory=dict)
    sweeps: list[Sweep] = field(default_factory=list)
    threshold: ThresholdSpec | None = None
    fault_grid: FaultGrid | None = None


@dataclass(frozen=True)
class Task:
    """One run of a campaign.

    Attributes:
        labels: what the run varies: ``scenario``, ``wearer``, ``controller``, ``seed``
            and each swept key.
        scenario: the full validated scenario as plain data (``dataclasses.asdict``).
        key: the cache key, 16 hex digits (:func:`sim.campaign.cache.task_key`).
        fork: when the run may continue a checkpoint of its scenario unpushed (s; None:
            run from the stance); a way of running it, not part of its key.
    """

    labels: dict[str, Any]
    scenario: dict[str, Any]
    key: str
    fork: float | None = None


_KEYS = {
    "name": "a string",
    "description": "a string",
    "analysis": f"one of {list(ANALYSES)}",
    "scenarios": "a non-empty list of scenario files",
    "wearers": '"all" or a non-empty list of study wearer ids',
    "controllers": f"a non-empty list of {list(CONTROLLERS)}",
    "seeds": f"a non-empty list of integers in {list(SEED_RANGE)}",
    "rrd": "true or false",
    "set": "a table of scenario keys",
    "sweep": "a list of [[sweep]] tables with key and values",
    "threshold": 'the push-threshold table (with analysis = "push_threshold")',
    "fault_grid": 'the fault grid table (with analysis = "faults")',
}


def _non_empty_list(data: dict, key: str) -> list:
    value = data[key]
    if not isinstance(value, list) or not value:
        raise CampaignError(f"{key}: expected {_KEYS[key]}, got {shown(value)}")
    return value


def _wearers(data: dict) -> list[int | str]:
    ids = sorted(study_wearers())
    value = data.get("wearers", "all")
    if value == "all":
        return ids
    for k, w in enumerate(_non_empty_list(data, "wearers")):
        if w != "nominal" and (isinstance(w, bool) or w not in ids):
            raise CampaignError(
                f"wearers[{k}]: unknown wearer {shown(w)}"
                f'; expected a study wearer id {ids} or "nominal"'
            )
    return list(value)


def _set_dotted(data: dict, key: str, value: Any) -> None:
    """``data["a"]["b"] = value`` for ``key`` "a.b", creating tables on the way."""
    *tables, last = key.split(".")
    node = data
    for name in tables:
        node = node.setdefault(name, {})
        if not isinstance(node, dict):
            raise ScenarioError(f"{shown(key)}: {shown(name)} is not a table")
    node[last] = value


def _sweeps(data: dict) -> list[Sweep]:
    sweeps = []
    raw = data.get("sweep", [])
    if not isinstance(raw, list):
        raise CampaignError(f"sweep: expected {_KEYS['sweep']}, got {shown(raw)}")
    for k, s in enumerate(raw):
        check_keys(s, ("key", "values"), f"sweep[{k}]", CampaignError)
        if not isinstance(s["key"], str) or not s["key"]:
            raise CampaignError(
                f"sweep[{k}].key: expected a dotted scenario key, got {shown(s['key'])}"
            )
        if not isinstance(s["values"], list) or not s["values"]:
            raise CampaignError(
                f"sweep[{k}].values: expected a non-empty list, got {shown(s['values'])}"
            )
        sweeps.append(Sweep(s["key"], list(s["values"])))
    return sweeps


def parse_campaign(data: dict, base: Path, name: str = "campaign") -> CampaignSpec:
    """Validate a campaign given as a dict (a parsed TOML document).

    Args:
        base: the folder the scenario paths are relative to.
        name: the default name.

    Raises:
        CampaignError: the first problem found, in one line.
    """
    unknown = sorted(set(data) - set(_KEYS))
    if unknown:
        raise CampaignError(f"unknown key {shown(unknown[0])}; expected one of {sorted(_KEYS)}")
    for key in ("scenarios", "controllers"):
        if key not in data:
            raise CampaignError(f"{key}: missing; expected {_KEYS[key]}")
    analysis = data.get("analysis", "none")
    if analysis not in ANALYSES:
        raise CampaignError(f"analysis: expected one of {list(ANALYSES)}, got {shown(analysis)}")
    scenarios = {}
    for k, file in enumerate(_non_empty_list(data, "scenarios")):
        if not isinstance(file, str) or not file.isprintable():
            raise CampaignError(
                f"scenarios[{k}]: expected a scenario file name (printable text), got {shown(file)}"
            )
        path = base / file
        try:
            scenarios[path] = read_toml(path, CampaignError, "scenario")
        except CampaignError as err:
            raise CampaignError(f"scenarios[{k}]: {err}") from None
    controllers = _non_empty_list(data, "controllers")
    for k, c in enumerate(controllers):
        if c not in CONTROLLERS:
            raise CampaignError(
                f"controllers[{k}]: unknown controller {shown(c)}"
                f"; expected one of {list(CONTROLLERS)}"
            )
    seeds = data.get("seeds", [0])
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
    ):
        raise CampaignError(f"seeds: expected {_KEYS['seeds']}, got {shown(seeds)}")
    for k, seed in enumerate(seeds):
        if not SEED_RANGE[0] <= seed <= SEED_RANGE[1]:
            raise CampaignError(
                f"seeds[{k}]: expected an integer in {list(SEED_RANGE)}, got {seed}"
            )
    sets = data.get("set", {})
    if not isinstance(sets, dict):
        raise CampaignError(f"set: expected {_KEYS['set']}, got {shown(sets)}")
    rrd = data.get("rrd", False)
    if not isinstance(rrd, bool):
        raise CampaignError(f"rrd: expected true or false, got {shown(rrd)}")
    if (analysis == "push_threshold") != ("threshold" in data):
        raise CampaignError(
            'threshold: a [threshold] table goes with analysis = "push_threshold", and only there'
        )
    if (analysis == "faults") != ("fault_grid" in data):
        raise CampaignError(
            'fault_grid: a [fault_grid] table goes with analysis = "faults", and only there'
        )
    try:
        threshold = parse_threshold(data["threshold"]) if "threshold" in data else None
        grid = parse_fault_grid(data["fault_grid"]) if "fault_grid" in data else None
    except (ThresholdError, FaultGridError) as err:
        raise CampaignError(str(err)) from None
    spec = CampaignSpec(
        name=str(data.get("name", name)),
        description=str(data.get("description", "")),
        analysis=analysis,
        scenarios=scenarios,
        wearers=_wearers(data),
        controllers=list(controllers),
        seeds=list(seeds),
        rrd=rrd,
        set=_flatten(sets),
        sweeps=_sweeps(data),
        threshold=threshold,
        fault_grid=grid,
    )
    count = len(scenarios) * len(spec.controllers) * len(spec.wearers) * len(spec.seeds)
    count *= 1 if grid is None else grid.runs_per_task
    for sweep in spec.sweeps:
        count *= len(sweep.values)
    if count > MAX_TASKS:
        raise CampaignError(
            f"the spec makes {count} runs (scenarios x sweep values x controllers x wearers "
            f"x seeds, x fault runs); expected at most {MAX_TASKS}"
        )
    base = tasks(spec)  # every task's scenario must be valid before anything runs
    if threshold is not None:
        threshold_searches(spec, base)  # and every search's push time
    if grid is not None:
        fault_tasks(spec, base)  # and every fault run's scenario
    return spec


def _flatten(table: dict, prefix: str = "") -> dict[str, Any]:
    """``{"gait": {"clearance": 0.03}}`` -> ``{"gait.clearance": 0.03}``."""
    flat = {}
    for key, value in table.items():
        if isinstance(value, dict):
            flat |= _flatten(value, f"{prefix}{key}.")
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def load_campaign(path: str | Path) -> CampaignSpec:
    """Read and validate a campaign spec file.

    Raises:
        CampaignError: with a one-line message ``"<file>: <key>: <what was expected>"``.
    """
    path = Path(path)
    data = read_toml(path, CampaignError, "campaign")
    try:
        return parse_campaign(data, path.parent, path.stem)
    except CampaignError as err:
        raise CampaignError(f"{path}: {err}") from None


def tasks(spec: CampaignSpec, version: str | None = None) -> list[Task]:
    """Every task of the campaign, validated, in spec order (scenario, sweep values,
    controller, wearer, seed).

    Raises:
        CampaignError: a task whose scenario is not valid, naming the task.
    """
    version = code_version() if version is None else version
    grid = list(itertools.product(*(s.values for s in spec.sweeps)))
    out = []
    for path, base in spec.scenarios.items():
        for values, controller, wearer, seed in itertools.product(
            grid, spec.controllers, spec.wearers, spec.seeds
        ):
            data = json.loads(json.dumps(base))  # a deep copy of plain TOML data
            data.setdefault("name", path.stem)
            swept = dict(zip((s.key for s in spec.sweeps), values, strict=True))
            where = f"{path.name}" + "".join(f", {k} = {shown(v)}" for k, v in swept.items())
            try:
                for key, value in (spec.set | swept).items():
                    _set_dotted(data, key, value)
                _set_dotted(data, "wearer", wearer)
                _set_dotted(data, "controller.name", controller)
                _set_dotted(data, "sensors.seed", seed)
            except ScenarioError as err:
                raise CampaignError(f"{where}: {err}") from None
            labels = {"scenario": data["name"], "wearer": wearer, "controller": controller}
            out.append(_task(labels | {"seed": seed} | swept, data, version, where))
    return out


def _task(labels: dict, data: dict, version: str, where: str) -> Task:
    """A task from its labels and scenario data, validated and keyed."""
    try:
        scenario = dataclasses.asdict(parse_scenario(data, str(data.get("name", "scenario"))))
    except ScenarioError as err:
        raise CampaignError(f"{where}: {err}") from None
    return Task(labels, scenario, task_key(scenario, version))


def threshold_searches(spec: CampaignSpec, base: list[Task]) -> list[Search]:
    """Every push-threshold search of the campaign (its tasks x directions x phases x
    pulses)."""
    from sim.experiment import gait_parameters

    out = []
    for task in base:
        gait = gait_parameters(parse_scenario(task.scenario, task.scenario["name"]))
        try:
            out += searches(spec.threshold, task.labels, task.scenario, gait)
        except ValueError as err:
            raise CampaignError(f"{task.labels['scenario']}: {err}") from None
    return out


def fault_tasks(spec: CampaignSpec, base: list[Task], version: str | None = None) -> list[Task]:
    """Every run of a fault campaign: each task's runs of the fault grid
    (:func:`sim.fault_grid.fault_runs`), validated.

    Raises:
        CampaignError: a run whose scenario is not valid (a target the robot lacks), or a
            step the plan does not have, naming the task.
    """
    from sim.experiment import gait_parameters

    version = code_version() if version is None else version
    out = []
    for task in base:
        where = ", ".join(f"{k} = {shown(v)}" for k, v in task.labels.items())
        gait = gait_parameters(parse_scenario(task.scenario, task.scenario["name"]))
        try:
            runs = fault_runs(spec.fault_grid, task.labels, task.scenario, gait)
        except ValueError as err:
            raise CampaignError(f"{where}: {err}") from None
        for k, (data, labels) in enumerate(runs):
            out.append(_task(labels, data, version, f"{where}, fault run {k}"))
    return out
