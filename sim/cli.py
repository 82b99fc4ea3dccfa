"""``coex-sim``: run scenarios, list wearers, validate the dynamics.

Subcommands:
    run SCENARIO   run a scenario file headless; write its .rrd log and metrics JSON
    wearers        list the twelve study wearers and their total system mass, or one
                   (--wearer mass=KG,height=M[,breadth=M]); --mjcf DIR also writes each
                   coupled exo + wearer model
    validate       check our kinematics and dynamics against MuJoCo on random states
    campaign SPEC  run a benchmark campaign (cached; local process pool or Dask cluster)
    check FILE...  validate scenario files or campaign specs without running anything
    report DIR     write a campaign's Markdown report with its statistics and plots

Exit status: 0 success, 1 the run fell or the controller failed (files still written) or,
for a campaign, some task raised (the others are kept), 2 bad input (scenario or campaign
file, option), nothing run or written.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from dataclasses import replace
from pathlib import Path

from coex_ctrl.models import EXO_XML
from coex_ctrl.wearer import nominal_wearer, study_wearers, system_mass, write_coupled_mjcf
from sim.scenario import ScenarioError, load_scenario, parse_wearer, read_toml, wearer_label
from sim.validate import validate


def _run(args: argparse.Namespace) -> int:
    from sim.experiment import run_scenario

    try:
        scenario = load_scenario(args.scenario)
        changes = {}
        if args.wearer is not None:
            changes["wearer"] = parse_wearer(args.wearer)
        if args.duration is not None:
            changes["duration"] = args.duration
        if args.controller is not None:
            changes["controller"] = replace(scenario.controller, name=args.controller)
        if changes:
            scenario = scenario.replace(**changes)
    except (ScenarioError, ValueError) as err:
        print(f"coex-sim run: {err}", file=sys.stderr)
        return 2
    label = wearer_label(scenario.wearer)
    out = Path(args.log) if args.log else Path("out") / f"{scenario.name}_w{label}"
    from tqdm import tqdm

    bar = tqdm(
        total=round(scenario.duration, 3),
        # The first tick loads the controller's numba kernels from their disk cache, or
        # compiles them (about a minute) after an install or a change of their code.
        desc="first tick: loading (or compiling) the kernels",
        unit="sim s",
        bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]",
        disable=None if not args.quiet else True,
        file=sys.stderr,
    )

    def progress(t: float) -> None:
        if bar.n == 0:
            bar.set_description_str(scenario.name, refresh=False)
        bar.update(min(t, bar.total) - bar.n)

    result, metrics, outputs = run_scenario(
        scenario, out, rrd=False if args.no_rrd else None, progress=progress
    )
    bar.close()
    _summary(metrics, outputs, label)
    if result.outcome.error:
        print(f"controller failed {result.outcome.error}", file=sys.stderr)
    return 1 if result.outcome.fell or result.outcome.error else 0


def _summary(metrics: dict, outputs, wearer: str) -> None:
    o, s = metrics["outcome"], metrics["scores"]
    rows = [
        ("scenario", metrics["info"]["scenario"]),
        ("wearer", wearer),
        ("controller", metrics["info"]["controller"]),
        ("simulated", f"{o['t_end']:.2f} s of {o['duration']:.2f} s"),
        ("fell", f"at {o['t_fall']:.2f} s: {o['fall_reason']}" if o["fell"] else "no"),
        *_fault_rows(metrics),
        ("x_ZMP p2p", _fmt(s["zmp_x_p2p"], "m")),
        ("y_ZMP p2p", _fmt(s["zmp_y_p2p"], "m")),
        ("pitch rate p2p", _fmt(s["pitch_rate_p2p"], "rad/s")),
        ("min ZMP margin", _fmt(metrics["zmp_margin_min"], "m")),
        ("wall time", f"{metrics['info']['wall_time_s']:.1f} s"),
        ("metrics", str(outputs.metrics)),
        ("log", str(outputs.rrd) if outputs.rrd else "-"),
    ]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")


def _fault_rows(metrics: dict) -> list[tuple[str, str]]:
    """The summary's rows of each fault (when the controller flagged it), the stop and
    the stance's recovery steps."""
    rows = []
    for f in metrics.get("faults", []):
        flagged = f["detected_after"]
        when = "never flagged" if flagged is None else f"flagged after {flagged:.3f} s"
        rows.append((f"{f['kind']} {f['target']}", f"from {f['start']:g} s, {when}"))
    stop = metrics.get("stop")
    if stop and stop["stopping_at"] is not None:
        held = f"held {stop['held_for']:.2f} s" if stop["held_from"] is not None else "not held"
        verdict = "a controlled stop" if stop["stopped"] else "not settled"
        rows.append(("stop", f"from {stop['stopping_at']:.2f} s, {held}: {verdict}"))
    stepping = metrics.get("stepping")
    if stepping:
        n, first = stepping["recoveries"], stepping["first_at"]
        plural = "recovery" if n == 1 else "recoveries"
        steps = "no step" if not n else f"{n} {plural}, the first from {first:.2f} s"
        again = "standing again" if stepping["standing_again"] else "not standing again"
        rows.append(("stepping", f"{steps}; {again}"))
    return rows


def _fmt(value: float | None, unit: str) -> str:
    return "-" if value is None else f"{value:.4f} {unit}"


def _wearers(args: argparse.Namespace) -> int:
    from sim.experiment import resolve_wearer

    if args.wearer is None:
        wearers = {str(k): w for k, w in study_wearers().items()} | {"nominal": nominal_wearer()}
    else:
        try:
            spec = parse_wearer(args.wearer)
            wearers = {wearer_label(spec): resolve_wearer(spec)}
        except ValueError as err:  # ScenarioError, or no such study wearer
            print(f"coex-sim wearers: {err}", file=sys.stderr)
            return 2
    width = max(7, *(len(label) for label in wearers))
    header = f"{'id':>{width}} {'mass kg':>8} {'height m':>9} {'breadth m':>10} {'system kg':>10}"
    print(header + ("  mjcf" if args.mjcf else ""))
    if args.mjcf:
        args.mjcf.mkdir(parents=True, exist_ok=True)
    for label, w in wearers.items():
        row = (
            f"{label:>{width}} {w.mass:8.1f} {w.height:9.2f} {w.breadth:10.2f}"
            f" {system_mass(w):10.1f}"
        )
        if args.mjcf:
            row += f"  {write_coupled_mjcf(w, args.mjcf / f'coex_wearer_{label}.xml')}"
        print(row)
    return 0


def _validate(args: argparse.Namespace) -> int:
    report = validate(args.model, n_states=args.states, seed=args.seed)
    print(f"{args.model}: {report.n_states} random states, ours against MuJoCo")
    print(report.table())
    if report.ok(args.tol):
        print(f"all quantities agree to {args.tol:g}")
        return 0
    print(f"FAILED: some quantity differs by more than {args.tol:g}", file=sys.stderr)
    return 1


def _campaign(args: argparse.Namespace) -> int:
    from sim.campaign import CampaignError, load_campaign, run_campaign

    try:
        spec = load_campaign(args.spec)
    except CampaignError as err:
        print(f"coex-sim campaign: {err}", file=sys.stderr)
        return 2
    if args.workers is not None and args.workers < 1:
        print(
            f"coex-sim campaign: --workers: expected at least 1, got {args.workers}",
            file=sys.stderr,
        )
        return 2
    out = args.out or Path("out") / spec.name
    result = run_campaign(spec, out, args.workers, args.scheduler, progress=not args.quiet)
    print(
        f"{spec.name}: {len(result.ran)} runs now, {len(result.cached)} from the cache, "
        f"{len(result.failed)} failed, {len(result.fell)} fell; {result.wall_time:.1f} s; "
        f"results in {out}"
    )
    for key, message in result.failed.items():
        print(f"failed {key}: {message} ({out / 'runs' / (key + '.error.txt')})", file=sys.stderr)
    if args.report:
        from sim.report import write_report

        print(f"report: {write_report(out)}")
    return 1 if result.failed else 0


def _check(args: argparse.Namespace) -> int:
    from sim.campaign import CampaignError, fault_tasks, load_campaign, tasks, threshold_searches

    status = 0
    for path in args.files:
        try:
            data = read_toml(path, ScenarioError, "scenario or campaign")
            if "scenarios" in data:  # a campaign spec names its scenario files
                spec = load_campaign(path)
                runs = tasks(spec)
                what = f"{len(runs)} runs"
                if spec.threshold is not None:
                    what = f"{len(threshold_searches(spec, runs))} push-threshold searches"
                if spec.fault_grid is not None:
                    what = f"{len(fault_tasks(spec, runs))} fault runs"
                print(f"{path}: a valid campaign, {spec.name!r}: {what}")
            else:
                s = load_scenario(path)
                print(
                    f"{path}: a valid scenario, {s.name!r}: {s.duration:g} s, wearer "
                    f"{wearer_label(s.wearer)}, controller {s.controller.name}, "
                    f"{len(s.all_pushes())} pushes"
                    + (f", faults: {len(s.all_faults())}" if s.faults else "")
                )
        except (ScenarioError, CampaignError) as err:
            print(f"coex-sim check: {err}", file=sys.stderr)
            status = 2
    return status


def _compare(args: argparse.Namespace) -> int:
    from sim.compare import compare_campaigns

    try:
        text = compare_campaigns(args.before, args.after)
    except (FileNotFoundError, ValueError) as err:
        print(f"coex-sim compare: {err}", file=sys.stderr)
        return 2
    if args.out is None:
        print(text)
    else:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        print(args.out)
    return 0


def _report(args: argparse.Namespace) -> int:
    from sim.report import write_report

    try:
        print(write_report(args.dir))
    except (FileNotFoundError, ValueError) as err:
        print(f"coex-sim report: {err}", file=sys.stderr)
        return 2
    return 0


# The modules of the simulator's own extra (pyproject.toml, "sim"), which a controller-only
# install lacks.
SIM_EXTRA = ("tqdm", "rerun")


def _installed(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ImportError:  # a finder that refuses the module
        return False


def main(argv: list[str] | None = None) -> int:
    """The ``coex-sim`` command; returns its exit status (module docstring)."""
    missing = [name for name in SIM_EXTRA if not _installed(name)]
    if missing:
        print(
            f"coex-sim: the simulator's dependencies are not installed ({', '.join(missing)}):"
            " pip install 'coex-ctrl[sim]'",
            file=sys.stderr,
        )
        return 2
    parser = argparse.ArgumentParser(
        prog="coex-sim",
        description="Co-Ex exoskeleton simulation: scenarios, wearers, validation.",
        epilog=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="run a scenario file (TOML) headless")
    p.add_argument("scenario", type=Path, help="scenario file, e.g. scenarios/stand.toml")
    p.add_argument(
        "--wearer",
        help='study wearer id (1-12), "nominal", or mass=KG,height=M[,breadth=M] (overrides '
        "the file)",
    )
    p.add_argument(
        "--controller", help="pd, balance, or a walking feedback zif, bac, cmc (overrides the file)"
    )
    p.add_argument("--duration", type=float, help="simulated time, s (overrides the file)")
    p.add_argument(
        "--log",
        help="output path of the .rrd log; the metrics go next to it as .metrics.json "
        "(default: out/<scenario>_w<wearer>)",
    )
    p.add_argument("--no-rrd", action="store_true", help="write only the metrics")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=_run)

    p = sub.add_parser("wearers", help="list the study wearers and total system masses")
    p.add_argument(
        "--wearer",
        help="list this wearer only: a study id, nominal, or mass=KG,height=M[,breadth=M]",
    )
    p.add_argument(
        "--mjcf", type=Path, help="also write each coupled exo + wearer model (MJCF) to this folder"
    )
    p.set_defaults(run=_wearers)

    p = sub.add_parser("validate", help="check kinematics and dynamics against MuJoCo")
    p.add_argument("--model", type=Path, default=EXO_XML, help="MJCF file")
    p.add_argument("--states", type=int, default=200, help="number of random states")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tol", type=float, default=1e-9, help="largest relative error allowed")
    p.set_defaults(run=_validate)

    p = sub.add_parser("campaign", help="run a benchmark campaign spec (TOML), cached")
    p.add_argument("spec", type=Path, help="campaign file, e.g. scenarios/campaign_paper.toml")
    p.add_argument("--out", type=Path, help="campaign folder (default: out/<campaign name>)")
    p.add_argument("--workers", type=int, help="local processes (default: all cores)")
    p.add_argument(
        "--scheduler", help="address of a Dask scheduler (tcp://host:8786): run the tasks there"
    )
    p.add_argument("--report", action="store_true", help="write the report when done")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=_campaign)

    p = sub.add_parser(
        "check", help="validate scenario files or campaign specs (TOML) without running them"
    )
    p.add_argument("files", type=Path, nargs="+", help="scenario or campaign files")
    p.set_defaults(run=_check)

    p = sub.add_parser("report", help="write a campaign folder's report (Markdown, PNG)")
    p.add_argument("dir", type=Path, help="the campaign folder (its --out)")
    p.set_defaults(run=_report)

    p = sub.add_parser("compare", help="two campaign folders side by side, run by run (Markdown)")
    p.add_argument("before", type=Path, help="the first campaign folder")
    p.add_argument("after", type=Path, help="the second campaign folder")
    p.add_argument("--out", type=Path, help="write the Markdown here instead of printing it")
    p.set_defaults(run=_compare)

    args = parser.parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
