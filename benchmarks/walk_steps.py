"""First steps of the walking controller: falls, QP failures, landing errors, lateral sway.

Runs each given wearer for the given time on a straight walk (ten steps of 0.08 m, period
0.6 s, first swing left) with each feedback law, the controller's model either the
wearer's own or the nominal wearer's, in a process pool (all cores), and prints one table
row per run
(with the median HQP solve time in double and in single support, from the diagnostics).

Usage: python benchmarks/walk_steps.py [--wearers 2 12] [--duration 4.6] [--model own|nominal]
"""

from __future__ import annotations

import argparse
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from coex_ctrl.gait import GaitParameters
from coex_ctrl.model import RobotModel
from coex_ctrl.walking import PHASES, WalkingConfig, WalkingController
from sim.runner import RunConfig, run
from sim.subjects import coupled_spec, nominal_wearer, study_wearer
from sim.world import WorldConfig, build_world, standing_pose

GAIT = GaitParameters(step_length=0.08, n_steps=10, first_swing="left")


def walk(wearer_id: int, own_model: bool, duration: float, feedback: str) -> str:
    """One run; its table row."""
    wearer = study_wearer(wearer_id)
    world = build_world(wearer, WorldConfig())
    world.reset(standing_pose(world.robot))
    modelled = wearer if own_model else nominal_wearer()
    model = RobotModel.from_mujoco(coupled_spec(modelled, exo_height=wearer.height).compile())
    ctrl = WalkingController(
        model, standing_pose(model)[7:], WalkingConfig(gait=GAIT, feedback=feedback)
    )
    result = run(world, ctrl, RunConfig(duration=duration))
    trace, outcome = result.trace, result.outcome
    w, x, y, z = trace.q[:, 3:7].T
    roll = np.degrees(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    walking = trace.t > GAIT.t_start
    landing = " / ".join(
        f"{1000 * np.linalg.norm(ctrl.landed[k][:2] - ctrl.plan.steps[k].position):.1f}"
        for k in sorted(ctrl.landed)
    )
    fall = f"at {outcome.t_fall:.2f} s" if outcome.fell else "no"
    com_y = 1000 * trace.com[walking, 1]
    solve, phase = 1000 * trace.diagnostics["solve_time"], trace.diagnostics["phase"]
    double = np.median(solve[walking & (phase == PHASES["double"])])
    single = np.median(solve[walking & (phase != PHASES["double"])])
    return (
        f"| {wearer_id} | {'own' if own_model else 'nominal'} | {feedback} | {fall} | "
        f"{ctrl.failures} | "
        f"{landing} mm | {com_y.min():.0f} to {com_y.max():.0f} mm | "
        f"{roll[walking].min():.1f} to {roll[walking].max():.1f} deg | "
        f"{double:.2f} / {single:.2f} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wearers", type=int, nargs="+", default=[2])
    parser.add_argument("--duration", type=float, default=4.6, help="s")
    parser.add_argument("--model", choices=("own", "nominal"), default="own")
    args = parser.parse_args()
    jobs = [(w, fb) for w in args.wearers for fb in ("zif", "bac", "cmc")]
    with ProcessPoolExecutor(os.cpu_count()) as pool:
        rows = pool.map(
            walk,
            [w for w, _ in jobs],
            [args.model == "own"] * len(jobs),
            [args.duration] * len(jobs),
            [fb for _, fb in jobs],
        )
        print(f"{args.duration} s, step {GAIT.step_length} m")
        print(
            "| wearer | model | feedback | fall | QP failures | landing errors | CoM y "
            "| pelvis roll | solve ms, double / single support (median) |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        for row in rows:
            print(row, flush=True)


if __name__ == "__main__":
    main()
