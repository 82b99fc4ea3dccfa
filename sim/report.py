"""A campaign's report: ``DIR/report.md`` with its tables and ``DIR/figures/*.png``.

What it holds, for each scenario (and each combination of swept values):

- the runs that walked to the end and those that fell;
- the mean ± SD of the paper's three scores per controller over the wearers, the
  repeated-measures ANOVA and the Bonferroni-corrected pairwise tests
  (:mod:`sim.stats`), and the verdict on the paper's claim (with ``analysis = "paper"``);
- ``scores_<scenario>.png``: each score per controller, one point per wearer, the same
  wearer's points joined (the repeated measures the ANOVA compares);
- ``trace_<scenario>.png``: the measured ZMP (x, y) and torso pitch rate of a
  representative run (the first controller's wearer with the median x_ZMP score) against
  the ZMP reference, over the scored window;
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
from sim.stats import SCORES, ScenarioAnalysis, analyse, frame  # noqa: E402

__all__ = ["write_report"]

SCORED_FROM = 4.0  # s, the paper's scoring window starts here (sim.metrics.paper_scores)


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
    keep = t >= SCORED_FROM
    fig, axes = plt.subplots(3, 1, figsize=(9, 6.6), sharex=True)
    for ax, axis, label in ((axes[0], 0, "x"), (axes[1], 1, "y")):
        ax.plot(t[keep], data["zmp"][keep, axis], lw=0.9, label="measured ZMP")
        ax.plot(t[keep], data["zmp_ref"][keep, axis], lw=0.9, ls="--", label="reference ZMP")
        ax.set_ylabel(f"{label}_ZMP, m")
        ax.legend(loc="upper left", fontsize=8)
    axes[2].plot(t[keep], data["torso_pitch_rate"][keep], lw=0.9, label="torso pitch rate")
    axes[2].axhline(0.0, color="k", lw=0.6, ls="--", label="reference (upright)")
    axes[2].set_ylabel("pitch rate, rad/s")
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
        "| finished | machine | executor | ran | cached | failed | wall time |",
        "|---|---|---|---|---|---|---|",
    ]
    for inv in index.get("invocations", []):
        lines.append(
            f"| {inv['finished']} | {inv['machine']} | {inv['executor']} | {inv['ran']} | "
            f"{inv['cached']} | {len(inv['failed'])} | {inv['wall_time_s'] / 60:.1f} min |"
        )
    return [*lines, ""]


def _runs_table(df) -> list[str]:
    labels = [c for c in df.columns if c not in ("fell", "t_fall", "error", *SCORES)]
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
    keys = {r["key"]: r for r in rows}
    paper = index["analysis"] == "paper"
    lines = [f"# Campaign {index['name']}", ""]
    if index.get("description"):
        lines += [index["description"], ""]
    total = len(index["tasks"])
    lines += [
        f"{len(rows)} of {total} runs complete; code version {index.get('code_version', '-')}.",
        "",
    ]
    for a in analyse(rows, index["controllers"]):
        lines += _analysis_section(a, paper)
        group = df.loc[(df[list(a.group)] == pd.Series(a.group)).all(axis=1)]
        slug = _slug(a.scenario)
        _scores_figure(group, a, figures / f"scores_{slug}.png")
        lines += [f"![scores]({Path('figures') / f'scores_{slug}.png'})", ""]
        run = _representative(group, a)
        if run is not None:
            key = next(k for k, r in keys.items() if r["task"] == {c: run[c] for c in r["task"]})
            npz = out / "runs" / f"{key}.trace.npz"
            if npz.exists():
                _trace_figure(npz, run, a.scenario, figures / f"trace_{slug}.png")
                lines += [f"![trace]({Path('figures') / f'trace_{slug}.png'})", ""]
    lines += _invocations(index)
    lines += _runs_table(df)
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
