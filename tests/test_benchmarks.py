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
