"""Where a campaign's tasks run: a local process pool or a Dask distributed cluster.

Workers only compute (:func:`run_task`): they return the metrics and the files' bytes,
and the campaign's process writes them (:mod:`sim.campaign.cache`), so a cluster's
workers need no shared file system. A task that raises comes back as its exception, a
failure of that task only. The local pool's workers end with the campaign's process: on
Linux the kernel signals them when it dies, however it is stopped, so a killed campaign
leaves no worker running its task on.
"""

from __future__ import annotations

import ctypes
import io
import json
import os
import signal
import sys
from collections import OrderedDict
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import as_completed as futures_completed
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.runner import Checkpoint
from sim.scenario import Scenario, parse_scenario

if TYPE_CHECKING:
    from sim.campaign.spec import Task

# The series of a run kept in its .trace.npz (100 Hz; sim.trace.Trace), and the
# controller's diagnostics kept with them when it publishes them.
TRACE_SERIES = ("t", "zmp", "zmp_ref", "com", "com_ref", "torso_pitch_rate", "push_force")
TRACE_DIAGNOSTICS = ("phase", "plan_offset", "landing_error")


# A worker's checkpoints (sim.runner.Checkpoint), by unpushed scenario and time: the
# runs of a push-threshold campaign's task continue one walk (sim.threshold).
_CHECKPOINTS: OrderedDict[str, Checkpoint] = OrderedDict()
CHECKPOINTS_KEPT = 32


def _checkpoint(scenario: dict, parsed: Scenario, fork: float) -> Checkpoint:
    """The worker's checkpoint of ``scenario`` at ``fork`` s, walked on first use; the
    least recently used goes beyond :data:`CHECKPOINTS_KEPT`."""
    from sim.experiment import scenario_checkpoint

    unpushed = {k: v for k, v in scenario.items() if k not in ("pushes", "duration")}
    key = json.dumps([unpushed, fork], sort_keys=True)
    if key in _CHECKPOINTS:
        _CHECKPOINTS.move_to_end(key)
    else:
        _CHECKPOINTS[key] = scenario_checkpoint(parsed, fork)
        while len(_CHECKPOINTS) > CHECKPOINTS_KEPT:
            _CHECKPOINTS.popitem(last=False)
    return _CHECKPOINTS[key]


def run_task(
    scenario: dict, rrd: bool, fork: float | None = None
) -> tuple[dict, bytes, bytes | None]:
    """Run one task's scenario in memory (in a worker process), continuing the worker's
    checkpoint at ``fork`` s (:class:`~sim.campaign.spec.Task`) when given.

    Returns:
        The metrics dict, the ``.npz`` bytes of the :data:`TRACE_SERIES` (and of the
        :data:`TRACE_DIAGNOSTICS` the controller published), and the ``.rrd`` bytes
        (None without ``rrd``).
    """
    import tempfile

    from sim.experiment import simulate_scenario
    from sim.log import write_rrd

    parsed = parse_scenario(scenario, scenario["name"])
    start = None if fork is None else _checkpoint(scenario, parsed, fork)
    result, metrics, world = simulate_scenario(parsed, start=start)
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


class Executor:
    """The local process pool (``workers`` processes, default all cores) or, with a
    ``scheduler`` address, a Dask client; started on the first tasks to run and kept for
    the campaign's rounds until :meth:`close`."""

    def __init__(self, workers: int | None, scheduler: str | None, rrd: bool) -> None:
        self.workers, self.scheduler, self.rrd = workers, scheduler, rrd
        self._pool = self._client = None

    def describe(self) -> str:
        """One line naming the executor, as the campaign's index records it."""
        if self.scheduler:
            return f"Dask scheduler {self.scheduler}"
        return f"local process pool of {self.workers or os.cpu_count()}"

    def run(self, pending: list[Task]) -> Iterator[tuple[Task, Any]]:
        """(task, :func:`run_task`'s result or the exception it raised) as the tasks
        finish."""
        if not pending:
            return
        if self.scheduler:
            from dask.distributed import Client, as_completed

            if self._client is None:
                self._client = Client(self.scheduler)
            futures = {
                self._client.submit(
                    run_task, t.scenario, self.rrd, t.fork, key=f"coex-run-{t.key}", pure=False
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
            futures = {
                self._pool.submit(run_task, t.scenario, self.rrd, t.fork): t for t in pending
            }
            done = futures_completed(futures)
        for future in done:
            try:
                yield futures[future], future.result()
            except Exception as err:  # the task failed: reported, not fatal to the campaign
                yield futures[future], err

    def close(self) -> None:
        """Shut the pool down (cancelling what has not started) or close the client."""
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
        if self._client is not None:
            self._client.close()
