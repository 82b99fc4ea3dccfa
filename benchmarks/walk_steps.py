"""First steps of the walking controller: falls, QP failures, landing errors, lateral sway.

Runs each given wearer for the given time on a straight walk (by default ten steps of
0.08 m, period 0.6 s, first swing left, from the walking scenarios' stance with the knees
bent by 0.4 rad, docs/experiments/003-bent-knees-com-dip.md) with each feedback law, the
controller's model either the wearer's own or the nominal wearer's, optionally pushed by
the paper's four pushes and with ``WalkingConfig`` or ``Gains`` fields overridden, in a
process pool (all cores), and prints one table row per run (with the median HQP solve
time in double and in single support, from the diagnostics) and the count of runs
without a fall.

Usage: python benchmarks/walk_steps.py [--wearers 2 12] [--duration 4.6] [--model own|nominal]
       [--feedbacks zif bac cmc] [--step-length 0.08] [--steps 10] [--pushes]
       [--knee 0.4] [--set clearance=0.04 ...]
"""

from __future__ import annotations

import argparse
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from coex_ctrl.gains import Gains
from coex_ctrl.gait import GaitParameters
from coex_ctrl.model import RobotModel
from coex_ctrl.walking import PHASES, WalkingConfig, WalkingController
from coex_ctrl.wearer import coupled_spec, nominal_wearer, study_wearer
from sim.disturbances import PAPER_PUSHES
from sim.runner import RunConfig, run
from sim.world import WorldConfig, build_world, standing_pose

GAINS_FIELDS = set(Gains.__dataclass_fields__)


def walk(
    wearer_id: int,
    own_model: bool,
    duration: float,
    feedback: str,
    gait: GaitParameters,
    pushes: bool,
    knee: float,
    overrides: dict[str, float],
) -> tuple[str, bool]:
    """One run; its table row and whether it fell."""
    wearer = study_wearer(wearer_id)
    world = build_world(wearer, WorldConfig())
    world.reset(standing_pose(world.robot, knee))
    modelled = wearer if own_model else nominal_wearer()
    model = RobotModel.from_mujoco(coupled_spec(modelled, exo_height=wearer.height).compile())
    gains = {k: v for k, v in overrides.items() if k in GAINS_FIELDS}
    walking = {k: v for k, v in overrides.items() if k not in GAINS_FIELDS}
    config = WalkingConfig(gait=gait, feedback=feedback, gains=Gains(**gains), **walking)
    ctrl = WalkingController(model, standing_pose(model, knee)[7:], config)
    result = run(world, ctrl, RunConfig(duration=duration), PAPER_PUSHES if pushes else [])
    trace, outcome = result.trace, result.outcome
    w, x, y, z = trace.q[:, 3:7].T
    roll = np.degrees(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    walking = trace.t > gait.t_start
    landing = " / ".join(
        f"{1000 * np.linalg.norm(ctrl.phases.landed[k][:2] - ctrl.plan.steps[k].position):.1f}"
        for k in sorted(ctrl.phases.landed)
    )
    fall = f"at {outcome.t_fall:.2f} s" if outcome.fell else "no"
    com_y = 1000 * trace.com[walking, 1]
    solve, phase = 1000 * trace.diagnostics["solve_time"], trace.diagnostics["phase"]
    double = np.median(solve[walking & (phase == PHASES["double"])])
    single = np.median(solve[walking & (phase != PHASES["double"])])
    row = (
        f"| {wearer_id} | {'own' if own_model else 'nominal'} | {feedback} | {fall} | "
        f"{ctrl.failures} | "
        f"{landing} mm | {com_y.min():.0f} to {com_y.max():.0f} mm | "
        f"{roll[walking].min():.1f} to {roll[walking].max():.1f} deg | "
        f"{double:.2f} / {single:.2f} |"
    )
    return row, outcome.fell


def _override(text: str) -> tuple[str, float]:
    """``name=value`` of a WalkingConfig or Gains field (a float)."""
    name, _, value = text.partition("=")
    walking = set(WalkingConfig.__dataclass_fields__) - {"gait", "feedback", "gains"}
    if name not in walking | GAINS_FIELDS:
        raise argparse.ArgumentTypeError(
            f"--set {text!r}: no WalkingConfig or Gains field {name!r}"
        )
    try:
        return name, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--set {text!r}: {value!r} is not a number") from None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wearers", type=int, nargs="+", default=[2])
    parser.add_argument("--duration", type=float, default=4.6, help="s")
    parser.add_argument("--model", choices=("own", "nominal"), default="own")
    parser.add_argument("--feedbacks", nargs="+", default=["zif", "bac", "cmc"])
    parser.add_argument("--step-length", type=float, default=0.08, help="m")
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--pushes", action="store_true", help="the paper's four pushes")
    parser.add_argument("--knee", type=float, default=0.4, help="stance knee flexion, rad")
    parser.add_argument("--set", type=_override, nargs="*", default=[], metavar="NAME=VALUE")
    args = parser.parse_args()
    gait = GaitParameters(step_length=args.step_length, n_steps=args.steps, first_swing="left")
    overrides = dict(args.set)
    jobs = [(w, fb) for w in args.wearers for fb in args.feedbacks]
    n = len(jobs)
    with ProcessPoolExecutor(os.cpu_count()) as pool:
        results = list(
            pool.map(
                walk,
                [w for w, _ in jobs],
                [args.model == "own"] * n,
                [args.duration] * n,
                [fb for _, fb in jobs],
                [gait] * n,
                [args.pushes] * n,
                [args.knee] * n,
                [overrides] * n,
            )
        )
        pushed = ", the paper's pushes" if args.pushes else ""
        print(
            f"{args.duration} s, {args.steps} steps of {args.step_length} m{pushed}, "
            f"knee {args.knee} rad {overrides}"
        )
        print(
            "| wearer | model | feedback | fall | QP failures | landing errors | CoM y "
            "| pelvis roll | solve ms, double / single support (median) |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        for row, _ in results:
            print(row, flush=True)
        print(f"{sum(not fell for _, fell in results)} of {n} runs without a fall")


if __name__ == "__main__":
    main()
