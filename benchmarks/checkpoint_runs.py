"""A push-threshold search's runs from the stance and from a checkpoint of the walk.

The runs of one search of a push-threshold campaign (its first forces, ``runs_per_force``
perturbed runs each, as the campaign would try them when every force falls or every one
is survived) are run twice in this process: from the stance, as a run alone does, and
continuing one checkpoint of the unpushed walk at the task's earliest pulse
(``sim.runner.checkpoint``, as the campaign's workers do). Prints each run's wall time
both ways, the ratio, the checkpoint's own cost, and whether each pair is the same run
(every series of the trace and the outcome; ``sim.trace.differences``).

Usage: python benchmarks/checkpoint_runs.py
       [--campaign scenarios/campaign_step_adaptation_thresholds.toml] [--wearer 8]
       [--controller zif] [--direction +x] [--phase double] [--forces 2]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from sim import experiment
from sim.campaign import load_campaign, tasks
from sim.campaign.cache import code_version
from sim.campaign.run import _Bisection
from sim.scenario import parse_scenario
from sim.trace import differences

REPO = Path(__file__).resolve().parent.parent


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--campaign", default=str(REPO / "scenarios/campaign_step_adaptation_thresholds.toml")
    )
    p.add_argument("--wearer", type=int, default=8)
    p.add_argument("--controller", default="zif")
    p.add_argument("--direction", default="+x")
    p.add_argument("--phase", default="double")
    p.add_argument(
        "--forces",
        type=int,
        default=2,
        help="the bisection's first forces, as if each were survived",
    )
    args = p.parse_args()

    spec = load_campaign(args.campaign)
    version = code_version()
    base = [
        t
        for t in tasks(spec, version)
        if t.labels["wearer"] == args.wearer and t.labels["controller"] == args.controller
    ]
    if not base:
        raise SystemExit(f"{args.campaign}: no task of wearer {args.wearer}, {args.controller}")
    plan = _Bisection(spec, base, version)
    found = [
        s
        for s in plan.searches
        if s.labels["direction"] == args.direction and s.labels["phase"] == args.phase
    ]
    if not found:
        raise SystemExit(f"no search {args.direction} {args.phase} in {args.campaign}")
    search = found[0]
    force_max = spec.threshold.force_max
    forces = [force_max * (1 - 0.5 ** (k + 1)) for k in range(args.forces)]
    runs = [task for force in forces for task in plan.tasks(search, force)]
    print(
        f"{Path(args.campaign).name}: wearer {args.wearer}, {args.controller.upper()}, "
        f"{args.direction} {args.phase}; {len(runs)} runs, forces {forces} N, "
        f"checkpoint at {search.fork:.3f} s"
    )

    t0 = time.perf_counter()
    start = experiment.scenario_checkpoint(parse_scenario(runs[0].scenario), search.fork)
    checkpoint_s = time.perf_counter() - t0
    print(f"checkpoint: {checkpoint_s:.1f} s wall for {start.t:.2f} s of walk")
    print(
        "| force N | run | simulated s | from the stance s | from the checkpoint s | ratio | same |"
    )
    print("|---|---|---|---|---|---|---|")
    straight_s, resumed_s, same = [], [], []
    for task in runs:
        scenario = parse_scenario(task.scenario)
        t0 = time.perf_counter()
        a, _, _ = experiment.simulate_scenario(scenario)
        t1 = time.perf_counter()
        b, _, _ = experiment.simulate_scenario(scenario, start=start)
        t2 = time.perf_counter()
        straight_s.append(t1 - t0)
        resumed_s.append(t2 - t1)
        same.append(a.outcome == b.outcome and differences(a.trace, b.trace) == [])
        print(
            f"| {task.labels['force']:.0f} | {task.labels.get('run', 0)} | "
            f"{a.outcome.t_end:.2f} | {t1 - t0:.2f} | {t2 - t1:.2f} | "
            f"{(t1 - t0) / (t2 - t1):.2f} | {'yes' if same[-1] else 'NO'} |"
        )
    total_straight = float(np.sum(straight_s))
    total_resumed = float(np.sum(resumed_s)) + checkpoint_s
    print(
        f"\n{sum(same)} of {len(runs)} the same run. Wall: {total_straight:.1f} s from the "
        f"stance, {total_resumed:.1f} s from the checkpoint (its {checkpoint_s:.1f} s "
        f"included): {total_straight / total_resumed:.2f}x; a run alone "
        f"{np.median(straight_s) / np.median(resumed_s):.2f}x (medians)"
    )


if __name__ == "__main__":
    main()
