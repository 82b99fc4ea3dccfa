"""The benchmarks' own machinery (their timings are never asserted)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import daqp
import numpy as np
from numba.core.registry import CPUDispatcher

from coex_ctrl import hqp, spatial
from coex_ctrl.hqp import cascade
from sim import experiment


def _bench(name: str):
    path = Path(__file__).resolve().parent.parent / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"{name}_bench", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_timed_compiled_calls_counts_kernel_and_daqp_calls_then_restores_them() -> None:
    """Inside the block, calls from Python into a controller kernel and into DAQP are
    counted; after it, the modules hold the original functions again."""
    bench = _bench("controller")
    original_cross, original_solve = spatial.cross, daqp.solve
    with bench.timed_compiled_calls() as spent:
        spatial.cross(np.ones(3), np.arange(3.0))
        spatial.cross(np.ones(3), np.ones(3))
        hqp.solve([hqp.Level(C=np.eye(2), upper=[-1.0, 1.0]), hqp.Level(np.eye(2), [2.0, 2.0])])
    assert spent["kernels"][1] >= 2 and spent["kernels"][0] > 0.0
    assert spent["daqp"][1] >= 1
    assert spatial.cross is original_cross and isinstance(spatial.cross, CPUDispatcher)
    assert daqp.solve is original_solve


def test_measure_splits_the_compiled_time_by_tick() -> None:
    """Given the timers' totals, the closed-loop measurement records each tick's time in
    the kernels and in DAQP: one entry a tick, every tick in the kernels (Table I at
    least), and no more than the timers counted in all."""
    bench = _bench("controller")
    scenario = bench.load_scenario(bench.ROOT / "scenarios" / "walk.toml")
    bench.measure(scenario, 0.002)  # untimed first: a kernel compiled inside sees the timers
    with bench.timed_compiled_calls() as spent:
        rows, states = bench.measure(scenario, 0.02, spent)
    assert len(rows["kernels"]) == len(rows["daqp"]) == len(rows["tick"]) == len(states) == 20
    assert np.all(rows["kernels"] > 0.0) and np.all(rows["daqp"] >= 0.0)
    assert rows["kernels"].sum() <= spent["kernels"][0] and rows["daqp"].sum() <= spent["daqp"][0]
    assert np.all(rows["kernels"] + rows["daqp"] < rows["tick"] + rows["sensors"])


def test_counting_counts_level_qps_and_daqp_first_attempts_then_restores_them() -> None:
    """Inside the block, each cascade solve and each level QP is counted with its size and
    the first DAQP setting's exit flag; after it, the modules hold the original functions."""
    bench = _bench("daqp_attempts")
    originals = (daqp.solve, cascade._daqp, cascade._proximal_qp, hqp._solve_cascade)
    build = experiment.build_controller
    with bench.counting() as counts:
        hqp.solve([hqp.Level(C=np.eye(2), upper=[-1.0, 1.0]), hqp.Level(np.eye(2), [2.0, 2.0])])
    assert [row[1:] for row in counts.solves] == [(2, 2, 0, False)]
    assert counts.qps and all(row[1] == 2 and row[3] in (1, 2) for row in counts.qps)
    assert counts.qps[-1][4] == 1  # solved by DAQP's first settings
    assert (daqp.solve, cascade._daqp, cascade._proximal_qp, hqp._solve_cascade) == originals
    assert experiment.build_controller is build


def test_skipped_levels_reads_the_cascade_status() -> None:
    """The levels a status names as skipped are counted, with or without the budget's note."""
    bench = _bench("daqp_attempts")
    assert bench.skipped_levels("optimal") == 0
    assert bench.skipped_levels("cascade:daqp skipped level 3") == 1
    assert (
        bench.skipped_levels("cascade:daqp skipped level 2, 4 (over the budget from level 4)") == 2
    )


def test_runs_count_every_tick_of_the_closed_loop() -> None:
    """A short walk run as coex-sim runs it: one tick a controller step, every tick a
    cascade solve of the reduced hierarchy, and no more first-attempt failures than QPs."""
    bench = _bench("daqp_attempts")
    runs = bench.runs(bench.ROOT / "scenarios" / "paper_free.toml", 0.02, ["zif"])
    s = runs["zif"]
    assert s["ticks"] == 20 and not s["fell"] and s["solves"] >= 20
    assert s["first_failed"] + s["no_call"] <= s["qps"] and sum(s["solved_by"]) <= s["qps"]
