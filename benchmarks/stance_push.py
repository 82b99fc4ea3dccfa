"""Largest push survived in quiet stance, by bisection on the force, per controller.

The paper's pulse shape (0.05 s, 10 ms edges) at the pelvis, scaled in force, at t = 1 s
of quiet stance, forward (+x), backward (-x) and sideways (+y, -y). A trial survives when
the run reaches 5 s without a fall and the robot stands still again over its last second
(both soles flat and loaded, the pelvis up, the CoM slower than 0.05 m/s: ``sim.stops``'s
held stance). The controllers:

- ``balance``: the balance controller (``scenarios/balance.toml``, the stance-push table
  of docs/experiments/009-stance-balance.md);
- ``stance``: the walking controller standing on a plan of no steps
  (``scenarios/stance_stepping.toml`` without stepping);
- ``stepping``: the same stance, stepping when the capture point leaves the soles fore or
  aft (``scenarios/stance_stepping.toml``, docs/experiments/043-stepping-in-stance.md).

The controller's model is the nominal wearer's. Prints the thresholds as impulses (N s),
the stepping's over the balance's, and runs the trials in a process pool (all cores).

Usage: python benchmarks/stance_push.py [--controllers balance stance stepping]
       [--wearers 2 12] [--iterations 6] [--feedback zif]
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

from sim import experiment
from sim.disturbances import Push
from sim.runner import run
from sim.scenario import Scenario, load_scenario
from sim.stops import HOLD, held

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
CONTROLLERS = ("balance", "stance", "stepping")
PULSE = 0.05  # s, the paper's pulse
DURATION = 5.0  # s of each trial
DIRECTIONS = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0)}
HIGH = 4000.0  # N: the bisection's upper bracket (200 N s)


def scenario(controller: str, wearer: int, feedback: str) -> Scenario:
    """The trial's scenario for ``controller`` (module docstring), without its pushes."""
    if controller == "balance":
        s = load_scenario(SCENARIOS / "balance.toml")
    else:
        s = load_scenario(SCENARIOS / "stance_stepping.toml")
        c = replace(s.controller, name=feedback, stepping=controller == "stepping")
        s = replace(s, controller=c, pushes=[])
    return s.replace(wearer=wearer, duration=DURATION, push_schedule="none")


def survives(controller: str, wearer: int, direction: str, force: float, feedback: str) -> bool:
    """Does ``controller`` survive a pulse of ``force`` N for 0.05 s at t = 1 s and stand
    still again by the end?"""
    s = scenario(controller, wearer, feedback)
    world = experiment.make_world(s)
    built = experiment.build_controller(s, experiment.controller_model(s, world.wearer))
    push = Push("pelvis", tuple(force * c for c in DIRECTIONS[direction]), 1.0, PULSE, 0.01)
    result = run(world, built, experiment.run_config(s), [push])
    if result.outcome.fell or result.outcome.error is not None:
        return False
    trace = result.trace
    return bool(held(trace)[trace.t >= trace.t[-1] - HOLD].all())


def threshold(
    controller: str, wearer: int, direction: str, iterations: int, feedback: str
) -> tuple[float, float]:
    """(largest survived, smallest failed) force in N, bisected from [0, HIGH] N."""
    low, high = 0.0, HIGH
    if survives(controller, wearer, direction, high, feedback):
        return high, float("inf")
    for _ in range(iterations):
        mid = 0.5 * (low + high)
        ok = survives(controller, wearer, direction, mid, feedback)
        low, high = (mid, high) if ok else (low, mid)
    return low, high


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controllers", nargs="+", choices=CONTROLLERS, default=CONTROLLERS)
    parser.add_argument("--wearers", type=int, nargs="+", default=[2, 12])
    parser.add_argument("--iterations", type=int, default=6)
    parser.add_argument("--feedback", choices=("zif", "bac", "cmc"), default="zif")
    args = parser.parse_args()
    cells = [(w, d) for w in args.wearers for d in DIRECTIONS]
    jobs = [(c, w, d) for c in args.controllers for w, d in cells]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(os.cpu_count()) as pool:
        futures = {
            job: pool.submit(threshold, *job, args.iterations, args.feedback) for job in jobs
        }
        results = {job: f.result() for job, f in futures.items()}
    ratio = "stepping" in args.controllers and "balance" in args.controllers
    header = "".join(f" {c + ' N s':>18}" for c in args.controllers)
    print(f"{'wearer':>6} {'dir':>4}{header}" + (f" {'stepping/balance':>17}" if ratio else ""))
    for w, d in cells:
        row = ""
        for c in args.controllers:
            low, high = results[(c, w, d)]
            row += f" {low * PULSE:8.1f} ({high * PULSE:6.1f})"
        if ratio:
            balance = results[("balance", w, d)][0]
            stepping = results[("stepping", w, d)][0]
            row += f" {stepping / balance if balance else float('nan'):17.2f}"
        print(f"{w:>6} {d:>4}{row}")
    resolution = HIGH * PULSE / 2**args.iterations
    print(f"(survived (failed)); feedback {args.feedback}; resolution {resolution:.1f} N s")
    print(f"wall time {time.perf_counter() - t0:.0f} s on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
