"""Benchmark campaigns: many runs from one spec, cached, in a process pool or on Dask.

A campaign spec (TOML) names scenario files, wearers, controllers, seeds and sweeps;
every combination is one task (scenario x wearer x controller x sweep values x seed).
Example (``scenarios/campaign_paper.toml``)::

    name = "campaign_paper"
    analysis = "paper"                 # the report's statistics: "paper" or "none"
    scenarios = ["paper_free.toml", "paper_push.toml"]   # relative to this file
    wearers = "all"                    # the twelve study wearers, or a list of ids
    controllers = ["zif", "bac", "cmc"]
    seeds = [0]                        # sensors.seed of each run (matters with noise)
    rrd = false                        # also keep each run's Rerun log

    [set]                              # scenario keys set in every run (dotted names)
    duration = 20.0

    [[sweep]]                          # optional: a grid over scenario keys
    key = "gait.clearance"
    values = [0.02, 0.03]

The whole spec is checked before anything runs: every task's scenario is built and
validated (:mod:`sim.scenario`); a bad spec raises :class:`CampaignError`, whose message is
one line naming the file, the key and what was expected.

**Cache.** A task's key is a hash of its complete scenario (every value, defaults
included) and of the code version (:func:`code_version`: the source of everything a run
executes, the models, and the versions of the libraries it calls). Its files in
``DIR/runs/`` are ``<key>.metrics.json`` (the metrics of :mod:`sim.metrics` plus the
task's labels), ``<key>.trace.npz`` (the 100 Hz series the report plots) and, with
``rrd``, ``<key>.rrd``; the metrics file is written last and atomically, so its presence
means the run is complete. An interrupted campaign resumes where it stopped; a repeated
one runs nothing; a change of code gives new keys, never a mix of versions.

**Execution.** Tasks run in a local process pool (all cores by default) or, with a
scheduler address, on a Dask distributed cluster (:class:`dask.distributed.Client`).
Workers only compute: they return the metrics and the files' bytes, and this process
writes them, so the cluster's workers need no shared file system. A run that falls is a
result; a task that raises is a failure, its traceback kept in ``<key>.error.txt`` and
retried on the next invocation. The local pool's workers end with this process (on
Linux, the kernel signals them when it dies, however it is stopped): a killed campaign
leaves no worker running its task on, and resumes from the cache.
"""

from __future__ import annotations

import ctypes
import dataclasses
import hashlib
import importlib.metadata
import io
import itertools
import json
import os
import platform
import signal
import sys
import time
import traceback
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import as_completed as futures_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from coex_ctrl.models import MODELS
from coex_ctrl.wearer import study_wearers
from sim.scenario import ControllerSection, ScenarioError, parse_scenario, read_toml
from sim.threshold import (
    Search,
    ThresholdError,
    ThresholdSpec,
    next_force,
    parse_threshold,
    pushed,
    searches,
)

__all__ = [
    "CampaignError",
    "CampaignResult",
    "CampaignSpec",
    "Sweep",
    "Task",
    "code_version",
    "load_campaign",
    "load_results",
    "parse_campaign",
    "run_campaign",
    "tasks",
]

REPO = Path(__file__).resolve().parent.parent
ANALYSES = ("paper", "push_threshold", "none")
CONTROLLERS = tuple(dataclasses.fields(ControllerSection)[0].metadata["choices"])
# The sim modules a run never executes: they do not enter the code version.
_NOT_RUN = {"campaign.py", "cli.py", "report.py", "stats.py", "threshold.py", "validate.py"}
# The libraries whose versions enter the code version.
_LIBRARIES = ("mujoco", "numpy", "numba", "daqp", "qpsolvers", "osqp", "proxsuite", "scipy")
# The series of a run kept in its .trace.npz (100 Hz; sim.trace.Trace), and the
# controller's diagnostics kept with them when it publishes them.
TRACE_SERIES = ("t", "zmp", "zmp_ref", "com", "com_ref", "torso_pitch_rate", "push_force")
TRACE_DIAGNOSTICS = ("phase", "plan_offset", "landing_error")


class CampaignError(ValueError):
    """A campaign spec that cannot be used; the message is one line naming file and key."""


@dataclass(frozen=True)
class Sweep:
    """One swept scenario key (dotted, e.g. ``"gait.step_length"``) and its values."""

    key: str
    values: list[Any]


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign (see the module docstring).

    Attributes:
        name: campaign name (default: the spec file's stem).
        description: free text.
        analysis: the report's statistics, ``"paper"`` (the paper's ANOVA and pairwise
            tests) or ``"none"``.
        scenarios: scenario file path -> its parsed TOML data.
        wearers: study wearer ids (or ``"nominal"``).
        controllers: controller names (``"zif"``, ``"bac"``, ``"cmc"``, ...).
        seeds: ``sensors.seed`` of each run.
        rrd: keep each run's Rerun log.
        set: dotted scenario key -> value, applied to every run.
        sweeps: grid over scenario keys (their product).
        threshold: the push-threshold searches (:mod:`sim.threshold`), with
            ``analysis = "push_threshold"``; None otherwise.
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


@dataclass(frozen=True)
class Task:
    """One run of a campaign.

    Attributes:
        labels: what the run varies: ``scenario``, ``wearer``, ``controller``, ``seed``
            and each swept key.
        scenario: the full validated scenario as plain data (``dataclasses.asdict``).
        key: the cache key, 16 hex digits (see the module docstring).
    """

    labels: dict[str, Any]
    scenario: dict[str, Any]
    key: str


@dataclass(frozen=True)
class CampaignResult:
    """What one invocation of :func:`run_campaign` did.

    Attributes:
        tasks: all the campaign's tasks, in spec order.
        ran: keys of the tasks run now; cached: keys found complete in the cache.
        failed: key -> the exception's one-line summary, for tasks that raised.
        fell: keys of the completed runs that fell (or whose controller failed).
        wall_time: seconds this invocation took.
    """

    tasks: list[Task]
    ran: list[str]
    cached: list[str]
    failed: dict[str, str]
    fell: list[str]
    wall_time: float


# -- the spec --------------------------------------------------------------------------

_KEYS = {
    "name": "a string",
    "description": "a string",
    "analysis": f"one of {list(ANALYSES)}",
    "scenarios": "a non-empty list of scenario files",
    "wearers": '"all" or a non-empty list of study wearer ids',
    "controllers": f"a non-empty list of {list(CONTROLLERS)}",
    "seeds": "a non-empty list of integers",
    "rrd": "true or false",
    "set": "a table of scenario keys",
    "sweep": "a list of [[sweep]] tables with key and values",
    "threshold": 'the push-threshold table (with analysis = "push_threshold")',
}


def _non_empty_list(data: dict, key: str) -> list:
    value = data[key]
    if not isinstance(value, list) or not value:
        raise CampaignError(f"{key}: expected {_KEYS[key]}, got {value!r}")
    return value


def _wearers(data: dict) -> list[int | str]:
    ids = sorted(study_wearers())
    value = data.get("wearers", "all")
    if value == "all":
        return ids
    for k, w in enumerate(_non_empty_list(data, "wearers")):
        if w != "nominal" and (isinstance(w, bool) or w not in ids):
            raise CampaignError(
                f'wearers[{k}]: unknown wearer {w!r}; expected a study wearer id {ids} or "nominal"'
            )
    return list(value)


def _set_dotted(data: dict, key: str, value: Any) -> None:
    """``data["a"]["b"] = value`` for ``key`` "a.b", creating tables on the way."""
    *tables, last = key.split(".")
    node = data
    for name in tables:
        node = node.setdefault(name, {})
        if not isinstance(node, dict):
            raise ScenarioError(f"{key}: {name!r} is not a table")
    node[last] = value


def _sweeps(data: dict) -> list[Sweep]:
    sweeps = []
    raw = data.get("sweep", [])
    if not isinstance(raw, list):
        raise CampaignError(f"sweep: expected {_KEYS['sweep']}, got {raw!r}")
    for k, s in enumerate(raw):
        if not isinstance(s, dict) or set(s) != {"key", "values"}:
            got = sorted(s) if isinstance(s, dict) else s
            raise CampaignError(f"sweep[{k}]: expected the keys ['key', 'values'], got {got!r}")
        if not isinstance(s["key"], str) or not s["key"]:
            raise CampaignError(f"sweep[{k}].key: expected a dotted scenario key, got {s['key']!r}")
        if not isinstance(s["values"], list) or not s["values"]:
            raise CampaignError(
                f"sweep[{k}].values: expected a non-empty list, got {s['values']!r}"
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
        raise CampaignError(f"unknown key {unknown[0]!r}; expected one of {sorted(_KEYS)}")
    for key in ("scenarios", "controllers"):
        if key not in data:
            raise CampaignError(f"{key}: missing; expected {_KEYS[key]}")
    analysis = data.get("analysis", "none")
    if analysis not in ANALYSES:
        raise CampaignError(f"analysis: expected one of {list(ANALYSES)}, got {analysis!r}")
    scenarios = {}
    for k, file in enumerate(_non_empty_list(data, "scenarios")):
        path = base / str(file)
        try:
            scenarios[path] = read_toml(path, CampaignError, "scenario")
        except CampaignError as err:
            raise CampaignError(f"scenarios[{k}]: {err}") from None
    controllers = _non_empty_list(data, "controllers")
    for k, c in enumerate(controllers):
        if c not in CONTROLLERS:
            raise CampaignError(
                f"controllers[{k}]: unknown controller {c!r}; expected one of {list(CONTROLLERS)}"
            )
    seeds = data.get("seeds", [0])
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
    ):
        raise CampaignError(f"seeds: expected {_KEYS['seeds']}, got {seeds!r}")
    sets = data.get("set", {})
    if not isinstance(sets, dict):
        raise CampaignError(f"set: expected {_KEYS['set']}, got {sets!r}")
    rrd = data.get("rrd", False)
    if not isinstance(rrd, bool):
        raise CampaignError(f"rrd: expected true or false, got {rrd!r}")
    if (analysis == "push_threshold") != ("threshold" in data):
        raise CampaignError(
            'threshold: a [threshold] table goes with analysis = "push_threshold", and only there'
        )
    try:
        threshold = parse_threshold(data["threshold"]) if "threshold" in data else None
    except ThresholdError as err:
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
    )
    base = tasks(spec)  # every task's scenario must be valid before anything runs
    if threshold is not None:
        _threshold_searches(spec, base)  # and every search's push time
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


# -- tasks and their keys --------------------------------------------------------------


def _source_files() -> Iterator[Path]:
    yield from sorted((REPO / "coex_ctrl").rglob("*.py"))
    yield from sorted(p for p in (REPO / "sim").rglob("*.py") if p.name not in _NOT_RUN)
    yield from sorted(p for p in MODELS.iterdir() if p.is_file() and p.suffix != ".py")


def code_version() -> str:
    """A hash of what a run executes: the controller's and the simulator's source (not
    the campaign, statistics, report and CLI modules), the model files, and the versions
    of the libraries the run calls. 16 hex digits."""
    h = hashlib.sha256()
    for path in _source_files():
        h.update(str(path.relative_to(REPO)).encode())
        h.update(path.read_bytes())
    for lib in _LIBRARIES:
        h.update(f"{lib}=={importlib.metadata.version(lib)}".encode())
    return h.hexdigest()[:16]


def _key(scenario: dict, version: str) -> str:
    text = json.dumps({"scenario": scenario, "code": version}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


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
            where = f"{path.name}" + "".join(f", {k} = {v!r}" for k, v in swept.items())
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
    return Task(labels, scenario, _key(scenario, version))


def _threshold_searches(spec: CampaignSpec, base: list[Task]) -> list[Search]:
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


# -- one run (in a worker) -------------------------------------------------------------


def run_task(scenario: dict, rrd: bool) -> tuple[dict, bytes, bytes | None]:
    """Run one task's scenario in memory (in a worker process).

    Returns:
        The metrics dict, the ``.npz`` bytes of the :data:`TRACE_SERIES` (and of the
        :data:`TRACE_DIAGNOSTICS` the controller published), and the ``.rrd`` bytes
        (None without ``rrd``).
    """
    import tempfile

    from sim.experiment import simulate_scenario
    from sim.log import write_rrd

    result, metrics, world = simulate_scenario(parse_scenario(scenario, scenario["name"]))
    trace = result.trace
    buffer = io.BytesIO()
    series = {name: getattr(trace, name) for name in TRACE_SERIES}
    series |= {
        name: trace.diagnostics[name] for name in TRACE_DIAGNOSTICS if name in trace.diagnostics
    }
    np.savez_compressed(buffer, **series)
    log = None
    if rrd:
        with tempfile.TemporaryDirectory() as tmp:
            log = write_rrd(Path(tmp) / "run.rrd", trace, world.model).read_bytes()
    return metrics, buffer.getvalue(), log


# -- files ------------------------------------------------------------------------------


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.partial")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _complete(runs: Path, task: Task) -> bool:
    return (runs / f"{task.key}.metrics.json").exists()


def _store(runs: Path, task: Task, metrics: dict, npz: bytes, log: bytes | None) -> None:
    """Write a finished run's files, the metrics (the completion mark) last."""
    from sim.metrics import write_metrics

    _write_atomic(runs / f"{task.key}.trace.npz", npz)
    if log is not None:
        _write_atomic(runs / f"{task.key}.rrd", log)
    (runs / f"{task.key}.error.txt").unlink(missing_ok=True)
    write_metrics(runs / f"{task.key}.metrics.json", metrics | {"task": task.labels})


def machine() -> str:
    """A one-line description of this machine (CPU model, cores, OS, Python)."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{model}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
        f"Python {platform.python_version()}"
    )


def source_commit() -> str:
    """The git commit of the source tree (``"+ changes"`` when it has uncommitted ones),
    or ``"-"`` outside a git checkout."""
    import subprocess

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(REPO), *args], capture_output=True, text=True, check=True
        ).stdout.strip()

    try:
        commit = git("rev-parse", "--short", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.CalledProcessError):
        return "-"
    return f"{commit} + changes" if dirty else commit


def _write_index(out: Path, spec: CampaignSpec, all_tasks: list[Task], extra: dict) -> None:
    index = {
        "name": spec.name,
        "description": spec.description,
        "analysis": spec.analysis,
        "scenarios": [p.stem for p in spec.scenarios],
        "controllers": spec.controllers,
        "wearers": spec.wearers,
        "sweeps": [dataclasses.asdict(s) for s in spec.sweeps],
        "threshold": dataclasses.asdict(spec.threshold) if spec.threshold else None,
        "tasks": [{"key": t.key, "labels": t.labels} for t in all_tasks],
    } | extra
    _write_atomic(out / "campaign.json", (json.dumps(index, indent=2) + "\n").encode())


def _invocations(out: Path) -> list[dict]:
    """The earlier invocations recorded in ``out/campaign.json`` (none if absent)."""
    try:
        return list(json.loads((out / "campaign.json").read_text()).get("invocations", []))
    except (OSError, ValueError):
        return []


# -- execution ----------------------------------------------------------------------------


_PR_SET_PDEATHSIG = 1  # prctl(2) option: the signal this process gets when its parent dies


def _end_with_parent(parent: int) -> None:
    """Pool worker initializer: on Linux, have the kernel send this worker SIGTERM when
    the campaign's process ``parent`` dies (a worker otherwise finishes its task as an
    orphan, and its result is lost anyway)."""
    if not sys.platform.startswith("linux"):
        return
    ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    if os.getppid() != parent:  # the parent died before the prctl call
        os._exit(1)


class _Executor:
    """The local process pool or a Dask client, started on the first tasks to run and
    kept for the campaign's rounds."""

    def __init__(self, workers: int | None, scheduler: str | None, rrd: bool) -> None:
        self.workers, self.scheduler, self.rrd = workers, scheduler, rrd
        self._pool = self._client = None

    def describe(self) -> str:
        if self.scheduler:
            return f"Dask scheduler {self.scheduler}"
        return f"local process pool of {self.workers or os.cpu_count()}"

    def run(self, pending: list[Task]) -> Iterator[tuple[Task, Any]]:
        """(task, result or exception) as the tasks finish."""
        if not pending:
            return
        if self.scheduler:
            from dask.distributed import Client, as_completed

            if self._client is None:
                self._client = Client(self.scheduler)
            futures = {
                self._client.submit(
                    run_task, t.scenario, self.rrd, key=f"coex-run-{t.key}", pure=False
                ): t
                for t in pending
            }
            done = as_completed(futures)
        else:
            if self._pool is None:
                context = get_context("spawn")  # no fork of a process holding threads
                self._pool = ProcessPoolExecutor(
                    self.workers or os.cpu_count(),
                    mp_context=context,
                    initializer=_end_with_parent,
                    initargs=(os.getpid(),),
                )
            futures = {self._pool.submit(run_task, t.scenario, self.rrd): t for t in pending}
            done = futures_completed(futures)
        for future in done:
            try:
                yield futures[future], future.result()
            except Exception as err:  # the task failed: reported, not fatal to the campaign
                yield futures[future], err

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
        if self._client is not None:
            self._client.close()


class _Grid:
    """A campaign's tasks, all in one round."""

    def __init__(self, spec: CampaignSpec, base: list[Task]) -> None:
        self.tasks, self.total, self._given = base, len({t.key for t in base}), False

    def round(self, runs: Path, failed: set[str]) -> list[Task]:
        if self._given:
            return []
        self._given = True
        return self.tasks


class _Bisection:
    """The push-threshold searches (:mod:`sim.threshold`): each round, the next force of
    every search not done, replayed from the runs on disk."""

    def __init__(self, spec: CampaignSpec, base: list[Task], version: str) -> None:
        self.spec, self.version = spec.threshold, version
        self.searches = _threshold_searches(spec, base)
        self.total = len(self.searches) * self.spec.iterations

    def task(self, search: Search, force: float) -> Task:
        data, labels = pushed(self.spec, search, force)
        return _task(labels, data, self.version, f"{search.labels}")

    def history(self, search: Search, runs: Path) -> tuple[list[Task], Task | None]:
        """The search's tasks found complete, in order, and the next one (None: done)."""
        done, outcomes = [], []
        while (force := next_force(self.spec, outcomes)[2]) is not None:
            task = self.task(search, force)
            path = runs / f"{task.key}.metrics.json"
            if not path.exists():
                return done, task
            done.append(task)
            outcomes.append(not _fell(path))
        return done, None

    def round(self, runs: Path, failed: set[str]) -> list[Task]:
        out = []
        for search in self.searches:
            done, following = self.history(search, runs)
            out += done
            if following is not None and following.key not in failed:
                out.append(following)
        return out


def run_campaign(
    spec: CampaignSpec,
    out: str | Path,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
) -> CampaignResult:
    """Run the campaign's tasks that are not in the cache under ``out``.

    A grid campaign runs its tasks in one round; a push-threshold campaign runs one
    bisection step of every search per round (:mod:`sim.threshold`).

    Args:
        out: the campaign folder: ``campaign.json`` (the tasks and every invocation's
            summary) and ``runs/`` (see the module docstring).
        workers: processes of the local pool (default: all cores).
        scheduler: a Dask scheduler address (``tcp://host:8786``); the tasks then run on
            that cluster instead of the local pool.
        progress: show a progress bar (runs done, fell, failed, remaining, ETA) on stderr.
    """
    t0 = time.perf_counter()
    out = Path(out)
    runs = out / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    version = code_version()
    base = tasks(spec, version)
    plan = _Bisection(spec, base, version) if spec.threshold else _Grid(spec, base)
    history = _invocations(out)
    seen: dict[str, Task] = {}  # every task of the campaign so far, in order
    ran, cached, fell, failed = [], [], [], {}
    executor = _Executor(workers, scheduler, spec.rrd)
    bar = tqdm(
        total=plan.total,
        unit="run",
        desc=spec.name,
        disable=None if progress else True,  # None: off when stderr is not a terminal
        dynamic_ncols=True,
    )

    def count(key: str) -> None:
        if _fell(runs / f"{key}.metrics.json"):
            fell.append(key)
        bar.update(1)
        bar.set_postfix(fell=len(fell), failed=len(failed), remaining=bar.total - bar.n)

    try:
        while True:
            batch = [t for t in plan.round(runs, set(failed)) if t.key not in seen]
            if not batch:
                break
            seen |= {t.key: t for t in batch}
            pending = []
            for task in batch:
                if _complete(runs, task):
                    cached.append(task.key)
                    count(task.key)
                else:
                    pending.append(task)
            state = {"state": "running", "invocations": history}
            _write_index(out, spec, list(seen.values()), state)
            for task, result in executor.run(pending):
                if isinstance(result, Exception):
                    failed[task.key] = f"{type(result).__name__}: {result}".splitlines()[0]
                    text = "".join(traceback.format_exception(result))
                    _write_atomic(runs / f"{task.key}.error.txt", text.encode())
                    bar.set_postfix(fell=len(fell), failed=len(failed))
                else:
                    _store(runs, task, *result)
                    ran.append(task.key)
                    count(task.key)
    finally:
        executor.close()
        bar.close()
    wall = time.perf_counter() - t0
    invocation = {
        "finished": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "machine": machine(),
        "commit": source_commit(),
        "executor": executor.describe(),
        "ran": len(ran),
        "cached": len(cached),
        "failed": failed,
        "wall_time_s": round(wall, 1),
    }
    extra = {
        "state": "incomplete" if failed else "complete",
        "code_version": version,
        "invocations": [*history, invocation],
    }
    _write_index(out, spec, list(seen.values()), extra)
    return CampaignResult(list(seen.values()), ran, cached, failed, fell, wall)


def _fell(metrics_path: Path) -> bool:
    outcome = json.loads(metrics_path.read_text())["outcome"]
    return bool(outcome["fell"] or outcome["error"])


def load_results(out: str | Path) -> tuple[dict, list[dict]]:
    """A campaign folder's index and the metrics of its completed tasks (each with its
    ``"task"`` labels and ``"key"``), in task order.

    Raises:
        FileNotFoundError: ``out`` has no ``campaign.json``.
    """
    out = Path(out)
    index_path = out / "campaign.json"
    if not index_path.exists():
        raise FileNotFoundError(f"{out}: no campaign.json (not a campaign folder)")
    index = json.loads(index_path.read_text())
    rows = []
    for entry in index["tasks"]:
        path = out / "runs" / f"{entry['key']}.metrics.json"
        if path.exists():
            metrics = json.loads(path.read_text())  # its "task" labels in spec order:
            rows.append(metrics | {"key": entry["key"], "task": entry["labels"]})
    return index, rows
