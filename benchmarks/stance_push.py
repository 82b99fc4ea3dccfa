"""Largest push the balance controller survives in stance, by bisection on the force.

The paper's pulse shape (0.05 s, 10 ms edges) at the pelvis, scaled in force, at t = 1 s
of quiet stance, forward (+x), backward (-x) and sideways (+y, -y); a trial survives when
the run reaches 3 s without a fall. The controller's model is the nominal wearer
(scenarios/balance.toml). Prints the thresholds as impulses (N s) and runs the trials
in a process pool (all cores).

Usage: python benchmarks/stance_push.py [--wearers 2 12] [--iterations 6]
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from sim import experiment
from sim.disturbances import Push
from sim.runner import run
from sim.scenario import load_scenario

BALANCE = Path(__file__).resolve().parent.parent / "scenarios" / "balance.toml"
DURATION = 0.05  # s, the paper's pulse
DIRECTIONS = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0)}


def survives(wearer: int, direction: str, force: float) -> bool:
    """Does stance survive a pulse of ``force`` N for 0.05 s at t = 1 s?"""
    scenario = load_scenario(BALANCE).replace(wearer=wearer, duration=3.0)
    world = experiment.make_world(scenario)
    controller = experiment.build_controller(
        scenario, experiment.controller_model(scenario, world.wearer)
    )
    push = Push("pelvis", tuple(force * c for c in DIRECTIONS[direction]), 1.0, DURATION, 0.01)
    result = run(world, controller, experiment.run_config(scenario), [push])
    return not result.outcome.fell and result.outcome.error is None


def threshold(wearer: int, direction: str, iterations: int) -> tuple[float, float]:
    """(largest survived, smallest failed) force in N, bisected from [0, 4000] N."""
    low, high = 0.0, 4000.0
    if survives(wearer, direction, high):
        return high, float("inf")
    for _ in range(iterations):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if survives(wearer, direction, mid) else (low, mid)
    return low, high


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wearers", type=int, nargs="+", default=[2, 12])
    parser.add_argument("--iterations", type=int, default=6)
    args = parser.parse_args()
    jobs = [(w, d) for w in args.wearers for d in DIRECTIONS]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(os.cpu_count()) as pool:
        futures = [pool.submit(threshold, w, d, args.iterations) for w, d in jobs]
        results = [f.result() for f in futures]
    print(f"{'wearer':>6} {'dir':>4} {'survived N s':>13} {'failed N s':>11}")
    for (w, d), (low, high) in zip(jobs, results, strict=True):
        print(f"{w:>6} {d:>4} {low * DURATION:13.1f} {high * DURATION:11.1f}")
    print(f"wall time {time.perf_counter() - t0:.0f} s on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
