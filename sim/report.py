"""A campaign's report: ``DIR/report.md`` with its tables and ``DIR/figures/*.png``.

What it holds:

- for each scenario (and each combination of swept values, with ``analysis = "paper"``
  or without sweeps): the runs that walked to the end and those that fell; the mean ± SD
  of the paper's three scores per controller over the wearers; with ``analysis =
  "paper"`` the repeated-measures ANOVA, the Bonferroni-corrected pairwise tests
  (:mod:`sim.stats`) and the verdict on the paper's claim; the landings per controller
  (sole speeds at the first contact, landing error, the x ZMP error after each touchdown
  and its peak-to-peak, the runs within 3 cm and 1.1); ``scores_<scenario>.png``
  (each score per controller, one point per wearer, the same wearer's points joined: the
  repeated measures the ANOVA compares) and ``trace_<scenario>.png`` (the measured ZMP,
  x and y, and torso pitch rate of a representative run, the first controller's wearer
  with the median x_ZMP score, against the ZMP reference over the scored window);
- with sweeps: per scenario, the runs that walk at each swept value per controller,
  where each controller starts to fail along the first swept key, and
  ``sweep_<scenario>.png`` (the share of runs walking against the first key, a line per
  value of the second);
- with ``analysis = "push_threshold"`` (:mod:`sim.threshold`): the largest push survived
  per controller, pulse, phase and direction (mean ± SD over the wearers, N s, and the
  DCM jump over the half-foot size) and ``thresholds_<pulse>s.png``, polar plots;
- with ``analysis = "faults"`` (:mod:`sim.fault_grid`): per phase, fault and severity,
  each controller's verdicts (rides it out, a controlled stop, a fall) and how soon it
  flagged the fault, and ``faults.png``, every run's verdict;
- the campaign's invocations: machine, executor, runs and wall time of each;
- every run's row (labels, fall, scores).

Plots are written with matplotlib's Agg backend (no display needed).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from sim.campaign import load_results  # noqa: E402
from sim.fault_grid import fault_section  # noqa: E402
from sim.stats import SCORES, ScenarioAnalysis, analyse, frame  # noqa: E402
from sim.threshold import ThresholdSpec  # noqa: E402
from sim.threshold import results as threshold_results  # noqa: E402

__all__ = ["write_report"]

# The stretch of a run the trace figure shows: three strides from 5 s (the scoring starts
# at 4 s, sim.metrics.paper_scores; the pushed walk's first two pushes fall in it).
TRACE_WINDOW = (5.0, 8.6)  # s


def _num(x: float | None, spec: str = ".4f") -> str:
    return "-" if x is None or not math.isfinite(x) else format(x, spec)


def _p(p: float) -> str:
    if not math.isfinite(p):
        return "-"
    return "< 0.0001" if p < 1e-4 else f"{p:.4f}"


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_")


def _analysis_section(a: ScenarioAnalysis, paper: bool) -> list[str]:
    lines = [f"## {a.scenario}", ""]
    walked = a.runs - len(a.falls)
    lines.append(f"{walked} of {a.runs} runs walk to the end.")
    if a.falls:
        falls = ", ".join(
            f"{c.upper()} wearer {w} ({'controller error' if t is None else f'{t:.2f} s'})"
            for c, w, t in a.falls
        )
        lines.append(f"Fell: {falls}.")
    lines += ["", "Mean ± SD over the wearers (lower is more robust):", ""]
    header = "| controller | " + " | ".join(f"{n} {u}" for n, u in SCORES.values()) + " |"
    lines += [header, "|---" * (len(SCORES) + 1) + "|"]
    for c in a.controllers:
        cells = []
        for s in a.scores:
            mean, sd, n = s.summary[c]
            cells.append(f"{_num(mean)} ± {_num(sd)} (n {n})")
        lines.append(f"| {c.upper()} | " + " | ".join(cells) + " |")
    if not paper:
        return [*lines, ""]
    lines += [
        "",
        f"Repeated-measures ANOVA (wearers as subjects, controller within; alpha {a.alpha:g}):",
        "",
        "| score | wearers | F | df | p | significant |",
        "|---|---|---|---|---|---|",
    ]
    for s in a.scores:
        df = f"{_num(s.df_num, '.0f')}, {_num(s.df_den, '.0f')}"
        lines.append(
            f"| {SCORES[s.score][0]} | {len(s.wearers)} | {_num(s.F, '.2f')} | {df} | "
            f"{_p(s.p)} | {'yes' if s.significant else 'no'} |"
        )
    n_pairs = max((len(s.pairs) for s in a.scores), default=0)
    lines += [
        "",
        f"Paired t-tests, Bonferroni-corrected over the {n_pairs} pairs "
        f"(significant: corrected p < {a.alpha:g}, i.e. raw p < {a.alpha / max(n_pairs, 1):.4f}):",
        "",
        "| score | pair | mean difference | t | p | corrected p | significant |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in a.scores:
        for pr in s.pairs:
            lines.append(
                f"| {SCORES[s.score][0]} | {pr.a.upper()} - {pr.b.upper()} | "
                f"{_num(pr.mean_difference)} | {_num(pr.t, '.2f')} | {_p(pr.p)} | "
                f"{_p(pr.p_corrected)} | {'yes' if pr.significant else 'no'} |"
            )
    lines += ["", f"**Verdict.** {a.verdict()}", ""]
    return lines


def _median_range(x: np.ndarray, spec: str = ".3f") -> str:
    x = x[np.isfinite(x)]
    if not len(x):
        return "-"
    return f"{np.median(x):{spec}} ({x.min():{spec}} to {x.max():{spec}})"


def _quality_section(rows: list[dict], controllers: list[str]) -> list[str]:
    """The walks' landings per controller, from each run's metrics (sim.metrics): the
    sole's speed at the first sensed contact, the largest landing error, the x ZMP error
    from 50 ms after each touchdown (:func:`sim.metrics.zmp_settling`; outside the pushed
    steps too where a run was pushed) and its peak-to-peak over the reference's, with the
    runs within 3 cm and within 1.1."""
    settling = [m["zmp_settling"] for m in rows]
    unpushed = [z.get("x_error_max_unpushed", math.nan) for z in settling]
    pushed = any(
        math.isfinite(u) and u != z["x_error_max"] for u, z in zip(unpushed, settling, strict=True)
    )
    head = "| controller | runs | sole down m/s, max | sole along m/s, max | landing mm, max "
    head += "| x ZMP error m, median (range) | within 3 cm "
    if pushed:
        head += "| outside pushed steps m | within 3 cm "
    head += "| p2p / reference | within 1.1 |"
    lines = [
        "Landings (the sole at its first sensed contact; the x ZMP error from 50 ms after "
        "each touchdown; counts are runs):",
        "",
        head,
        "|---" * (head.count("|") - 1) + "|",
    ]
    for c in controllers:
        runs = [m for m in rows if m["task"]["controller"] == c]
        if not runs:
            continue

        def col(f, runs=runs) -> np.ndarray:
            return np.array([f(m) for m in runs], dtype=float)

        down = col(lambda m: m["touchdowns"]["speed_down"]["max"])
        along = col(lambda m: m["touchdowns"]["speed_along"]["max"])
        landing = col(lambda m: m["diagnostics"].get("landing_error", {}).get("max", math.nan))
        error = col(lambda m: m["zmp_settling"]["x_error_max"])
        ratio = col(lambda m: m["zmp_settling"]["x_p2p_ratio"])
        cells = [
            c.upper(),
            str(len(runs)),
            _num(np.nanmax(down), ".3f"),
            _num(np.nanmax(along), ".3f"),
            _num(1000.0 * np.nanmax(landing), ".1f"),
            _median_range(error),
            str(int(np.sum(error <= 0.03))),
        ]
        if pushed:
            unpushed = col(lambda m: m["zmp_settling"].get("x_error_max_unpushed", math.nan))
            cells += [_median_range(unpushed), str(int(np.sum(unpushed <= 0.03)))]
        cells += [_median_range(ratio), str(int(np.sum(ratio <= 1.1)))]
        lines.append("| " + " | ".join(cells) + " |")
    return [*lines, ""]


def _scores_figure(df, a: ScenarioAnalysis, path: Path) -> None:
    fig, axes = plt.subplots(1, len(SCORES), figsize=(4.2 * len(SCORES), 3.6))
    xs = np.arange(len(a.controllers))
    for ax, (key, (name, unit)) in zip(axes, SCORES.items(), strict=True):
        means = df.groupby(["wearer", "controller"])[key].mean().unstack("controller")
        means = means.reindex(columns=a.controllers)
        for _, row in means.iterrows():
            ax.plot(xs, row.to_numpy(), color="0.75", lw=0.8, zorder=1)
        data = [means[c].dropna().to_numpy() for c in a.controllers]
        ax.boxplot(data, positions=xs, widths=0.45, showfliers=False, zorder=2)
        for x, d in zip(xs, data, strict=True):
            ax.scatter(np.full(len(d), x), d, s=14, zorder=3)
        ax.set_xticks(xs, [c.upper() for c in a.controllers])
        ax.set_title(name)
        ax.set_ylabel(unit)
    fig.suptitle(f"{a.scenario}: one point per wearer, lines join a wearer's runs")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _representative(df, a: ScenarioAnalysis) -> dict | None:
    """The run of the first controller whose x_ZMP score is the median over its wearers."""
    runs = df[(df.controller == a.controllers[0])].dropna(subset=["zmp_x_p2p"])
    if runs.empty:
        return None
    median = runs.zmp_x_p2p.median()
    return runs.iloc[int(np.argmin(np.abs(runs.zmp_x_p2p.to_numpy() - median)))].to_dict()


def _trace_figure(npz: Path, run: dict, scenario: str, path: Path) -> None:
    data = np.load(npz)
    t = data["t"]
    keep = (t >= TRACE_WINDOW[0]) & (t <= TRACE_WINDOW[1])
    fig, axes = plt.subplots(3, 1, figsize=(9, 6.6), sharex=True)
    for ax, axis, label in ((axes[0], 0, "x"), (axes[1], 1, "y")):
        ax.plot(t[keep], data["zmp"][keep, axis], lw=0.9, label="measured ZMP")
        ax.plot(t[keep], data["zmp_ref"][keep, axis], lw=0.9, ls="--", label="reference ZMP")
        ax.set_ylabel(f"{label}_ZMP, m")
        ax.legend(loc="upper left", fontsize=8)
    axes[2].plot(t[keep], data["torso_pitch_rate"][keep], lw=0.9, label="torso pitch rate")
    axes[2].axhline(0.0, color="k", lw=0.6, ls="--", label="reference (upright)")
    axes[2].set_ylabel("pitch rate, rad/s")
    if "push_force" in data.files:  # shade the pushes
        pushing = np.linalg.norm(data["push_force"], axis=1) > 1.0
        for ax in axes:
            ax.fill_between(
                t[keep],
                0,
                1,
                where=pushing[keep],
                transform=ax.get_xaxis_transform(),
                color="0.85",
                label=None,
            )
    axes[2].set_xlabel("t, s")
    axes[2].legend(loc="upper left", fontsize=8)
    fig.suptitle(
        f"{scenario}: {run['controller'].upper()}, wearer {run['wearer']} "
        f"(x_ZMP p2p {run['zmp_x_p2p']:.4f} m, the median of its wearers)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _invocations(index: dict) -> list[str]:
    lines = [
        "## Invocations",
        "",
        "| finished | commit | machine | executor | ran | cached | failed | wall time |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for inv in index.get("invocations", []):
        lines.append(
            f"| {inv['finished']} | {inv.get('commit', '-')} | {inv['machine']} | "
            f"{inv['executor']} | {inv['ran']} | "
            f"{inv['cached']} | {len(inv['failed'])} | {inv['wall_time_s'] / 60:.1f} min |"
        )
    return [*lines, ""]


def _runs_table(df) -> list[str]:
    labels = [c for c in df.columns if c not in ("fell", "t_fall", "error", "key", *SCORES)]
    lines = [
        "## Every run",
        "",
        "| " + " | ".join(labels) + " | fall | " + " | ".join(n for n, _ in SCORES.values()) + " |",
        "|---" * (len(labels) + 1 + len(SCORES)) + "|",
    ]
    for r in df.to_dict("records"):
        fall = "no"
        if r["fell"]:
            fall = "controller error" if r["error"] else f"at {r['t_fall']:.2f} s"
        cells = [str(r[c]) for c in labels] + [fall] + [_num(r[k]) for k in SCORES]
        lines.append("| " + " | ".join(cells) + " |")
    return [*lines, ""]


def _score_sections(df, rows: list[dict], index: dict, out: Path, figures: Path) -> list[str]:
    """Per scenario (and swept values): the scores, the statistics, the two figures."""
    lines = []
    for a in analyse(rows, index["controllers"]):
        lines += _analysis_section(a, index["analysis"] == "paper")
        group = df.loc[(df[list(a.group)] == pd.Series(a.group)).all(axis=1)]
        keys = set(group["key"])
        lines += _quality_section([m for m in rows if m["key"] in keys], index["controllers"])
        slug = _slug(a.scenario)
        _scores_figure(group, a, figures / f"scores_{slug}.png")
        lines += [f"![scores](figures/scores_{slug}.png)", ""]
        run = _representative(group, a)
        npz = out / "runs" / f"{run['key']}.trace.npz" if run is not None else None
        if npz is not None and npz.exists():
            _trace_figure(npz, run, a.scenario, figures / f"trace_{slug}.png")
            lines += [f"![trace](figures/trace_{slug}.png)", ""]
    return lines


def _sweep_section(df, index: dict, figures: Path) -> list[str]:
    """Per scenario: the runs that walk to the end at each swept value, per controller,
    and where each controller starts to fail; a plot of the share of wearers walking."""
    keys = [s["key"] for s in index["sweeps"]]
    controllers = index["controllers"]
    lines = ["## Sweep", ""]
    for scenario, group in df.groupby("scenario", sort=False):
        lines += [
            f"### {scenario}",
            "",
            "Runs that walk to the end (of the wearers and seeds), and the mean fall time:",
            "",
            "| " + " | ".join(keys) + " | " + " | ".join(c.upper() for c in controllers) + " |",
            "|---" * (len(keys) + len(controllers)) + "|",
        ]
        for values, runs in group.groupby(keys, sort=False):
            values = values if isinstance(values, tuple) else (values,)
            cells = []
            for c in controllers:
                r = runs[runs.controller == c]
                falls = r.t_fall[r.fell].dropna()
                cell = f"{int((~r.fell).sum())} / {len(r)}"
                cells.append(cell + (f", falls at {falls.mean():.1f} s" if len(falls) else ""))
            lines.append("| " + " | ".join(map(str, values)) + " | " + " | ".join(cells) + " |")
        lines += ["", *_failure_onsets(group, keys[0], controllers), ""]
        slug = _slug(str(scenario))
        _sweep_figure(group, keys, controllers, str(scenario), figures / f"sweep_{slug}.png")
        lines += [f"![sweep](figures/sweep_{slug}.png)", ""]
    return lines


def _failure_onsets(group, key: str, controllers: list[str]) -> list[str]:
    """For each controller: the range of ``key``'s values over which every run walks
    (the other swept keys pooled), and the values where some run falls."""
    order = list(dict.fromkeys(group[key]))
    out = []
    for c in controllers:
        r = group[group.controller == c]
        falls = [v for v in order if r[r[key] == v].fell.any()]
        walking = [v for v in order if v not in falls]
        if not falls:
            text = f"every run walks over {key} = {order[0]} to {order[-1]}"
        elif not walking:
            text = f"some run falls at every {key}"
        else:
            text = f"every run walks at {key} = {', '.join(map(str, walking))}; falls at " + (
                ", ".join(map(str, falls))
            )
        out.append(f"- {c.upper()}: {text}.")
    return out


def _sweep_figure(group, keys: list[str], controllers: list[str], title: str, path: Path) -> None:
    x_key = keys[0]
    xs = list(dict.fromkeys(group[x_key]))
    lines_key = keys[1] if len(keys) > 1 else None
    fig, axes = plt.subplots(
        1, len(controllers), figsize=(4.2 * len(controllers), 3.4), sharey=True
    )
    axes = np.atleast_1d(axes)
    for ax, c in zip(axes, controllers, strict=True):
        r = group[group.controller == c]
        for value in list(dict.fromkeys(r[lines_key])) if lines_key else [None]:
            rr = r if value is None else r[r[lines_key] == value]
            share = [float((~rr[rr[x_key] == x].fell).mean()) for x in xs]
            ax.plot(range(len(xs)), share, marker="o", label=None if value is None else str(value))
        ax.set_xticks(range(len(xs)), [str(x) for x in xs], rotation=45, fontsize=8)
        ax.set_title(c.upper())
        ax.set_xlabel(x_key)
        ax.set_ylim(-0.05, 1.05)
        if lines_key:
            ax.legend(title=lines_key, fontsize=7, title_fontsize=7)
    axes[0].set_ylabel("share of runs walking to the end")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _threshold_section(index: dict, rows: list[dict], figures: Path) -> list[str]:
    """The largest push survived per controller, direction, phase and pulse (mean ± SD
    over the wearers, N s, and as the DCM jump over the half-foot size); polar plots."""
    spec = ThresholdSpec(**index["threshold"])
    found = pd.DataFrame.from_records(threshold_results(spec, rows))
    lines = [
        "## Push thresholds",
        "",
        f"Bisection on the force of a pelvis push, {spec.iterations} forces per search"
        + (
            f" of {spec.runs_per_force} runs each, their pulses {spec.jitter * 1e3:g} ms apart"
            " (a force survived when every run survives)"
            if spec.runs_per_force > 1
            else ""
        )
        + ", bracket "
        f"0 to {spec.force_max:g} N (resolution {spec.force_max / 2**spec.iterations:.1f} N), "
        f"the phases of step {spec.step}, {spec.after:g} s simulated after the pulse. "
        "Impulse: the largest survived force times the pulse length; DCM: the jump that "
        "impulse gives the system's DCM over the half-foot size along the push. "
        "A search that never fell is counted at its largest force (marked ≥).",
        "",
    ]
    if found.empty:
        return [*lines, "No search has finished yet.", ""]
    lines += [
        "| controller | pulse s | phase | "
        + " | ".join(f"{d} N s (DCM / half foot)" for d in spec.directions)
        + " |",
        "|---" * (3 + len(spec.directions)) + "|",
    ]
    for c in index["controllers"]:
        for pulse in spec.pulses:
            for phase in spec.phases:
                cells = []
                for d in spec.directions:
                    r = found[
                        (found.controller == c)
                        & (found.pulse == pulse)
                        & (found.phase == phase)
                        & (found.direction == d)
                    ]
                    if r.empty:
                        cells.append("-")
                        continue
                    mark = "" if r.bounded.all() else "≥ "
                    sd = r.impulse.std(ddof=1) if len(r) > 1 else math.nan
                    cells.append(
                        f"{mark}{r.impulse.mean():.1f} ± {_num(sd, '.1f')} "
                        f"({r.dcm_over_half_foot.mean():.2f})"
                    )
                lines.append(f"| {c.upper()} | {pulse:g} | {phase} | " + " | ".join(cells) + " |")
    for pulse in spec.pulses:
        name = f"thresholds_{_slug(f'{pulse:g}')}s.png"
        _threshold_figure(
            found[found.pulse == pulse], index["controllers"], spec, pulse, figures / name
        )
        lines += ["", f"![push thresholds, {pulse:g} s pulse](figures/{name})"]
    return [*lines, ""]


def _threshold_figure(found, controllers: list[str], spec, pulse: float, path: Path) -> None:
    angle = {"+x": 0.0, "+y": 0.5 * np.pi, "-x": np.pi, "-y": 1.5 * np.pi}
    fig, axes = plt.subplots(
        1,
        len(controllers),
        figsize=(4.0 * len(controllers), 4.0),
        subplot_kw={"projection": "polar"},
    )
    axes = np.atleast_1d(axes)
    directions = sorted(spec.directions, key=angle.get)
    for ax, c in zip(axes, controllers, strict=True):
        for phase in spec.phases:
            r = found[(found.controller == c) & (found.phase == phase)]
            means = [r[r.direction == d].impulse.mean() for d in directions]
            th = [angle[d] for d in directions]
            ax.plot([*th, th[0]], [*means, means[0]], marker="o", label=phase)
        ax.set_xticks([angle[d] for d in directions], directions)
        ax.set_title(f"{c.upper()}, N s")
    axes[-1].legend(loc="lower left", bbox_to_anchor=(0.9, -0.1), fontsize=8)
    fig.suptitle(f"largest push survived, {pulse:g} s pulse, mean over the wearers")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(out: str | Path) -> Path:
    """Write ``out/report.md`` and its figures from the campaign folder ``out``.

    Returns:
        The report's path.

    Raises:
        FileNotFoundError: ``out`` is not a campaign folder.
        ValueError: the campaign has no completed run yet.
    """
    out = Path(out)
    index, rows = load_results(out)
    if not rows:
        raise ValueError(f"{out}: the campaign has no completed run yet")
    figures = out / "figures"
    figures.mkdir(exist_ok=True)
    df = frame(rows)
    lines = [f"# Campaign {index['name']}", ""]
    if index.get("description"):
        lines += [index["description"], ""]
    total = len(index["tasks"])
    lines += [
        f"{len(rows)} of {total} runs complete; code version {index.get('code_version', '-')}.",
        "",
    ]
    if index["analysis"] == "push_threshold":
        lines += _threshold_section(index, rows, figures)
    elif index["analysis"] == "faults":
        lines += fault_section(index, rows, figures)
    elif index["sweeps"]:
        lines += _sweep_section(df, index, figures)
    if index["analysis"] == "paper" or not (
        index["sweeps"] or index.get("threshold") or index.get("fault_grid")
    ):
        lines += _score_sections(df, rows, index, out, figures)
    lines += _invocations(index)
    lines += _runs_table(df)
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
