"""The campaign driver: the rounds of tasks, the cache checks, the index and the summary.

A grid campaign runs all its tasks in one round; a push-threshold campaign runs one
bisection step of every search per round (:mod:`sim.threshold`), each search replayed
from the runs on disk, so an interrupted campaign resumes where it stopped and a repeated
one runs nothing.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, replace
from pathlib import Path

from tqdm import tqdm

from sim.campaign import cache
from sim.campaign.executors import Executor
from sim.campaign.spec import CampaignSpec, Task, _task, fault_tasks, tasks, threshold_searches
from sim.threshold import Search, next_force, pushed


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
        self.searches = threshold_searches(spec, base)
        self.total = len(self.searches) * self.spec.iterations * self.spec.runs_per_force

    def tasks(self, search: Search, force: float) -> list[Task]:
        """The runs of ``force`` in ``search``: ``runs_per_force`` perturbed ones."""
        out = []
        for run in range(self.spec.runs_per_force):
            data, labels = pushed(self.spec, search, force, run)
            task = _task(labels, data, self.version, f"{search.labels}")
            out.append(replace(task, fork=search.fork))
        return out

    def history(self, search: Search, runs: Path) -> tuple[list[Task], list[Task]]:
        """The search's tasks found complete, in order, and the next force's runs not
        complete yet (none: the search is done). A force is survived when every one of
        its runs is."""
        done, outcomes = [], []
        while (force := next_force(self.spec, outcomes)[2]) is not None:
            tasks = self.tasks(search, force)
            paths = [runs / f"{task.key}.metrics.json" for task in tasks]
            missing = [t for t, path in zip(tasks, paths, strict=True) if not path.exists()]
            done += [t for t, path in zip(tasks, paths, strict=True) if path.exists()]
            if missing:
                return done, missing
            outcomes.append(not any(cache.fell(path) for path in paths))
        return done, []

    def round(self, runs: Path, failed: set[str]) -> list[Task]:
        out = []
        for search in self.searches:
            done, following = self.history(search, runs)
            out += done + [task for task in following if task.key not in failed]
        return out


def run_campaign(
    spec: CampaignSpec,
    out: str | Path,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
) -> CampaignResult:
    """Run the campaign's tasks that are not in the cache under ``out``.

    A task that raises is a failure, not the campaign's: its traceback is kept in
    ``<key>.error.txt`` (:mod:`sim.campaign.cache`) and it is retried on the next
    invocation; a run that falls is a result.

    Args:
        out: the campaign folder: ``campaign.json`` (the tasks and every invocation's
            summary) and ``runs/`` (:mod:`sim.campaign.cache`).
        workers: processes of the local pool (default: all cores).
        scheduler: a Dask scheduler address (``tcp://host:8786``); the tasks then run on
            that cluster instead of the local pool.
        progress: show a progress bar (runs done, fell, failed, remaining, ETA) on stderr.
    """
    t0 = time.perf_counter()
    out = Path(out)
    runs = out / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    version = cache.code_version()
    base = tasks(spec, version)
    if spec.fault_grid is not None:
        base = fault_tasks(spec, base, version)
    plan = _Bisection(spec, base, version) if spec.threshold else _Grid(spec, base)
    history = cache.invocations(out)
    commit = cache.source_commit()  # the code that runs, not the tree at the end
    seen: dict[str, Task] = {}  # every task of the campaign so far, in order
    ran, cached, fell, failed = [], [], [], {}
    executor = Executor(workers, scheduler, spec.rrd)
    bar = tqdm(
        total=plan.total,
        unit="run",
        desc=spec.name,
        disable=None if progress else True,  # None: off when stderr is not a terminal
        dynamic_ncols=True,
    )

    def count(key: str) -> None:
        if cache.fell(runs / f"{key}.metrics.json"):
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
                if cache.complete(runs, task):
                    cached.append(task.key)
                    count(task.key)
                else:
                    pending.append(task)
            state = {"state": "running", "invocations": history}
            cache.write_index(out, spec, list(seen.values()), state)
            for task, result in executor.run(pending):
                if isinstance(result, Exception):
                    failed[task.key] = f"{type(result).__name__}: {result}".splitlines()[0]
                    cache.store_error(runs, task, "".join(traceback.format_exception(result)))
                    bar.set_postfix(fell=len(fell), failed=len(failed))
                else:
                    cache.store(runs, task, *result)
                    ran.append(task.key)
                    count(task.key)
    finally:
        executor.close()
        bar.close()
    wall = time.perf_counter() - t0
    invocation = {
        "finished": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "machine": cache.machine(),
        "commit": commit,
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
    cache.write_index(out, spec, list(seen.values()), extra)
    return CampaignResult(list(seen.values()), ran, cached, failed, fell, wall)
