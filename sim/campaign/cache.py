"""The campaign cache: keys, the code version, atomic stores, the index, the results.

A task's key is a hash of its complete scenario (every value, defaults included) and of
the code version (:func:`code_version`), so a change of code gives new keys, never a mix
of versions. A campaign folder ``DIR`` holds ``DIR/campaign.json`` (the index: the tasks
and every invocation's summary) and, in ``DIR/runs/``, per task:

- ``<key>.metrics.json``: the metrics of :mod:`sim.metrics` plus the task's labels,
  written last and atomically, so its presence means the run is complete;
- ``<key>.trace.npz``: the 100 Hz series the report plots
  (:data:`sim.campaign.executors.TRACE_SERIES`);
- ``<key>.rrd``: the run's Rerun log, with ``rrd = true``;
- ``<key>.error.txt``: the traceback of a task that raised (retried on the next
  invocation, removed when it completes).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import json
import os
import platform
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from coex_ctrl.models import MODELS

if TYPE_CHECKING:
    from sim.campaign.spec import CampaignSpec, Task

REPO = Path(__file__).resolve().parents[2]
# The simulator's modules and folders around a run, not in it (the campaign machinery,
# the threshold bisection and the fault grid, the CLI, statistics, report and validation):
# they do not enter the code version (paths relative to REPO).
_NOT_RUN = {
    Path("sim", name)
    for name in (
        "campaign",
        "cli.py",
        "fault_grid.py",
        "report.py",
        "stats.py",
        "threshold.py",
        "validate.py",
    )
}
# The libraries whose versions enter the code version.
_LIBRARIES = ("mujoco", "numpy", "numba", "daqp", "qpsolvers", "osqp", "proxsuite", "scipy")


def _executed(path: Path) -> bool:
    relative = path.relative_to(REPO)
    return _NOT_RUN.isdisjoint((relative, *relative.parents))


def _source_files() -> Iterator[Path]:
    """What a run executes, in a fixed order: the controller's source, the simulator's
    (except :data:`_NOT_RUN`), and the model files."""
    yield from sorted((REPO / "coex_ctrl").rglob("*.py"))
    yield from sorted(p for p in (REPO / "sim").rglob("*.py") if _executed(p))
    yield from sorted(p for p in MODELS.iterdir() if p.is_file() and p.suffix != ".py")


def code_version() -> str:
    """A hash of what a run executes: the controller's and the simulator's source (not
    the campaign, statistics, report, validation and CLI modules), the model files, and
    the versions of the libraries the run calls (``none`` for an optional one that is not
    installed). 16 hex digits."""
    h = hashlib.sha256()
    for path in _source_files():
        h.update(str(path.relative_to(REPO)).encode())
        h.update(path.read_bytes())
    for lib in _LIBRARIES:
        try:
            version = importlib.metadata.version(lib)
        except importlib.metadata.PackageNotFoundError:
            version = "none"
        h.update(f"{lib}=={version}".encode())
    return h.hexdigest()[:16]


def task_key(scenario: dict, version: str) -> str:
    """The cache key of a scenario (plain data, as in :class:`~sim.campaign.spec.Task`)
    under a code version: 16 hex digits of a SHA-256 of both, keys sorted."""
    text = json.dumps({"scenario": scenario, "code": version}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``path`` through a hidden ``.partial`` file renamed over it: a reader sees
    the old file or the whole new one, never a part."""
    tmp = path.with_name(f".{path.name}.partial")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def complete(runs: Path, task: Task) -> bool:
    """Whether the task's run is in the cache folder ``runs`` (its metrics file is)."""
    return (runs / f"{task.key}.metrics.json").exists()


def store(runs: Path, task: Task, metrics: dict, npz: bytes, log: bytes | None) -> None:
    """Write a finished run's files, the metrics (the completion mark) last."""
    from sim.metrics import write_metrics

    write_atomic(runs / f"{task.key}.trace.npz", npz)
    if log is not None:
        write_atomic(runs / f"{task.key}.rrd", log)
    (runs / f"{task.key}.error.txt").unlink(missing_ok=True)
    write_metrics(runs / f"{task.key}.metrics.json", metrics | {"task": task.labels})


def store_error(runs: Path, task: Task, text: str) -> None:
    """Keep the traceback of a task that raised, as ``<key>.error.txt``."""
    write_atomic(runs / f"{task.key}.error.txt", text.encode())


def fell(metrics_path: Path) -> bool:
    """Whether the run of a metrics file fell or its controller failed."""
    outcome = json.loads(metrics_path.read_text())["outcome"]
    return bool(outcome["fell"] or outcome["error"])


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


def write_index(out: Path, spec: CampaignSpec, all_tasks: list[Task], extra: dict) -> None:
    """Write ``out/campaign.json``: the spec's summary, the tasks (key and labels) and
    ``extra`` (state, code version, invocations), atomically."""
    index = {
        "name": spec.name,
        "description": spec.description,
        "analysis": spec.analysis,
        "scenarios": [p.stem for p in spec.scenarios],
        "controllers": spec.controllers,
        "wearers": spec.wearers,
        "sweeps": [dataclasses.asdict(s) for s in spec.sweeps],
        "threshold": dataclasses.asdict(spec.threshold) if spec.threshold else None,
        "fault_grid": dataclasses.asdict(spec.fault_grid) if spec.fault_grid else None,
        "tasks": [{"key": t.key, "labels": t.labels} for t in all_tasks],
    } | extra
    write_atomic(out / "campaign.json", (json.dumps(index, indent=2) + "\n").encode())


def invocations(out: Path) -> list[dict]:
    """The earlier invocations recorded in ``out/campaign.json`` (none if absent)."""
    try:
        return list(json.loads((out / "campaign.json").read_text()).get("invocations", []))
    except (OSError, ValueError):
        return []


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
