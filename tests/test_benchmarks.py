"""The benchmarks' own machinery (their timings are never asserted)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import daqp
import numpy as np
from numba.core.registry import CPUDispatcher

from coex_ctrl import hqp, spatial


def _controller_bench():
    path = Path(__file__).resolve().parent.parent / "benchmarks" / "controller.py"
    spec = importlib.util.spec_from_file_location("controller_bench", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_timed_compiled_calls_counts_kernel_and_daqp_calls_then_restores_them() -> None:
    """Inside the block, calls from Python into a controller kernel and into DAQP are
    counted; after it, the modules hold the original functions again."""
    bench = _controller_bench()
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
    bench = _controller_bench()
    scenario = bench.load_scenario(bench.ROOT / "scenarios" / "walk.toml")
    with bench.timed_compiled_calls() as spent:
        rows, states = bench.measure(scenario, 0.02, spent)
    assert len(rows["kernels"]) == len(rows["daqp"]) == len(rows["tick"]) == len(states) == 20
    assert np.all(rows["kernels"] > 0.0) and np.all(rows["daqp"] >= 0.0)
    assert rows["kernels"].sum() <= spent["kernels"][0] and rows["daqp"].sum() <= spent["daqp"][0]
    assert np.all(rows["kernels"] + rows["daqp"] < rows["tick"] + rows["sensors"])
