"""The paper's 72 runs: 12 wearers x 3 controllers (ZIF, BAC, CMC) x free and pushed walks.

Each run is ``scenarios/paper_free.toml`` or ``scenarios/paper_push.toml`` (20 s; the
controller's model is the nominal wearer) for one study wearer and one controller, run
as a campaign (:mod:`sim.campaign`: a local process pool, all cores by default, and its
cache under ``--out``: a repeated invocation re-runs nothing). Prints one row per run
(fall or not, QP failures and skipped levels, the paper's three scores, the share of
samples with the ZMP inside the support polygon, the largest landing error, the CoM's
forward travel against the plan's before any step adjustment) and a summary per
controller and walk. The campaign command gives the same runs with the paper's
statistics: ``coex-sim campaign scenarios/campaign_paper.toml --report``.

Usage: python benchmarks/paper_runs.py [--wearers 1 2 ...] [--controllers zif bac cmc]
       [--walks free push] [--duration 20] [--workers N] [--out out/paper_runs]
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from coex_ctrl.wearer import study_wearers
from sim.campaign import load_results, parse_campaign, run_campaign

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
WALKS = {"free": "paper_free", "push": "paper_push"}


def row(metrics: dict, series: np.lib.npyio.NpzFile) -> dict:
    """One run's values, from its metrics and its saved series."""
    d = metrics["diagnostics"]
    counts = d.get("qp_status_counts", {})
    offset = series["plan_offset"][-1] if "plan_offset" in series.files else 0.0
    zmp_ref, com = series["zmp_ref"], series["com"]
    return {
        "walk": {v: k for k, v in WALKS.items()}[metrics["task"]["scenario"]],
        "wearer": metrics["task"]["wearer"],
        "controller": metrics["task"]["controller"],
        "fell": metrics["outcome"]["t_fall"] if metrics["outcome"]["fell"] else None,
        "error": metrics["outcome"]["error"] is not None,
        "qp_failed": counts.get("1", 0),
        "qp_skipped": counts.get("2", 0),
        "scores": metrics["scores"],
        "inside": metrics["zmp_inside_fraction"],
        "landing": d.get("landing_error", {}).get("max"),
        # the CoM's forward travel, and the plan's before the step adjustments moved it
        "distance": float(com[-1, 0] - com[0, 0]),
        "planned": float(zmp_ref[-1, 0] - zmp_ref[0, 0] - offset),
    }


def run(
    walks: list[str],
    wearers: list[int],
    controllers: list[str],
    duration: float,
    workers: int | None,
    out: str | Path,
) -> list[dict]:
    """Run (or find in the cache under ``out``) the walks; one :func:`row` per run."""
    spec = parse_campaign(
        {
            "name": "paper_runs",
            "scenarios": [f"{WALKS[w]}.toml" for w in walks],
            "wearers": wearers,
            "controllers": controllers,
            "set": {"duration": duration},
        },
        SCENARIOS,
    )
    run_campaign(spec, out, workers)
    _, results = load_results(out)
    runs = Path(out) / "runs"
    return [row(m, np.load(runs / f"{m['key']}.trace.npz")) for m in results]


def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None or not np.isfinite(value) else format(value, spec)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wearers", type=int, nargs="+", default=sorted(study_wearers()))
    parser.add_argument("--controllers", nargs="+", default=["zif", "bac", "cmc"])
    parser.add_argument("--walks", nargs="+", choices=sorted(WALKS), default=["free", "push"])
    parser.add_argument("--duration", type=float, default=20.0, help="s")
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    parser.add_argument("--out", default="out/paper_runs")
    args = parser.parse_args()
    rows = run(args.walks, args.wearers, args.controllers, args.duration, args.workers, args.out)
    rows.sort(key=lambda r: (r["walk"], r["controller"], r["wearer"]))
    print(
        "| walk | controller | wearer | fall | QP failed / skipped ticks | x_ZMP p2p m "
        "| y_ZMP p2p m | pitch rate p2p rad/s | ZMP inside | max landing error m "
        "| CoM travel / plan m |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        s = r["scores"]
        fall = f"at {r['fell']:.2f} s" if r["fell"] is not None else "no"
        print(
            f"| {r['walk']} | {r['controller']} | {r['wearer']} | {fall} | "
            f"{r['qp_failed']} / {r['qp_skipped']} | {_fmt(s['zmp_x_p2p'], '.4f')} | "
            f"{_fmt(s['zmp_y_p2p'], '.4f')} | {_fmt(s['pitch_rate_p2p'], '.3f')} | "
            f"{_fmt(r['inside'], '.3f')} | {_fmt(r['landing'], '.4f')} | "
            f"{r['distance']:.2f} / {r['planned']:.2f} |"
        )
    print()
    summary(rows, args.walks, args.controllers)


def summary(rows: list[dict], walks: list[str], controllers: list[str]) -> None:
    """Per walk and controller: runs without a fall, the mean fall time, the paper's
    scores (mean ± SD over the wearers, a fallen run scored up to its fall), the lowest
    share of ZMP samples inside the support polygon, and the standing runs' largest
    landing errors (median and largest over the runs)."""
    print(
        "| walk | controller | runs without a fall | mean fall time s | x_ZMP p2p m "
        "| y_ZMP p2p m | pitch rate p2p rad/s | ZMP inside, lowest "
        "| landing error, median / largest of the standing runs mm |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for walk in walks:
        for controller in controllers:
            group = [r for r in rows if r["walk"] == walk and r["controller"] == controller]
            if not group:
                continue
            falls = [r["fell"] for r in group if r["fell"] is not None]
            landings = [
                1000.0 * r["landing"]
                for r in group
                if r["fell"] is None and r["landing"] is not None
            ]
            cells = [walk, controller, f"{len(group) - len(falls)} / {len(group)}"]
            cells.append(_fmt(np.mean(falls) if falls else None, ".2f"))
            scores = (("zmp_x_p2p", ".3f"), ("zmp_y_p2p", ".3f"), ("pitch_rate_p2p", ".2f"))
            for key, spec in scores:
                values = np.array([r["scores"][key] for r in group], dtype=float)
                sd = np.std(values, ddof=1) if len(values) > 1 else np.nan
                cells.append(f"{_fmt(np.mean(values), spec)} ± {_fmt(sd, spec)}")
            cells.append(_fmt(min(r["inside"] for r in group), ".3f"))
            cells.append(f"{np.median(landings):.1f} / {max(landings):.1f}" if landings else "-")
            print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
