"""Time the balance controller's tick on the standing scenario, for every HQP back-end.

Runs scenarios/balance.toml (wearer 2, nominal-wearer model) in closed loop for a few
seconds per back-end and reports, per tick, the median and 99th percentile of:
kinematics (Table I), model (M and the MNE's C and G), QP build, solve, and the whole
tick; and how
many ticks the back-end failed (the controller then sends its safe command). Timings
are never pass/fail: the machine is noisy.

Usage: python benchmarks/controller.py [--duration 2.0]
"""

from __future__ import annotations

import argparse
import time
import warnings
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np

from coex_ctrl.hqp import SOLVERS
from sim import experiment
from sim.scenario import load_scenario
from sim.sensors import Sensors

BALANCE = Path(__file__).resolve().parent.parent / "scenarios" / "balance.toml"


def measure(solver: str, duration: float) -> dict[str, np.ndarray]:
    scenario = load_scenario(BALANCE)
    scenario = scenario.replace(controller=replace(scenario.controller, solver=solver))
    world = experiment.make_world(scenario)
    controller = experiment.build_controller(
        scenario, experiment.controller_model(scenario, world.wearer)
    )
    sensors = Sensors(world.model, world.foot_geoms, world.sole_sites)
    m, d = world.model, world.data
    rows = {"kinematics": [], "model": [], "build": [], "solve": [], "tick": [], "failed": []}
    for _ in range(round(duration / m.opt.timestep)):
        state = sensors.read(d)
        t0 = time.perf_counter()
        command = controller.step(state)
        rows["tick"].append(time.perf_counter() - t0)
        for key in ("kinematics", "model", "build", "solve"):
            rows[key].append(command.diagnostics[f"{key}_time"])
        rows["failed"].append(command.diagnostics["qp_status"])
        d.ctrl[:] = command.tau
        mujoco.mj_step(m, d)
    return {k: np.asarray(v) for k, v in rows.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0, help="simulated s per back-end")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    print(f"balance controller, wearer 2, {args.duration:g} s at 1 kHz per back-end (ms)")
    names = ("kinematics", "model", "build", "solve", "tick")
    print(f"{'back-end':15s} " + " ".join(f"{n:>13s}" for n in names) + " failed")
    print(f"{'':15s}" + " median   p99" * len(names))
    for solver in SOLVERS:
        try:
            r = measure(solver, args.duration)
        except ValueError as err:
            print(f"{solver:15s} not usable here: {err}")
            continue
        cells = [
            f"{1e3 * np.median(r[k]):6.3f} {1e3 * np.percentile(r[k], 99):6.3f}" for k in names
        ]
        print(f"{solver:15s} " + " ".join(cells) + f" {int(r['failed'].sum()):5d}")


if __name__ == "__main__":
    main()
