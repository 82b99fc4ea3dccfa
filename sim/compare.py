"""Two campaign folders side by side, run by run: ``coex-sim compare BEFORE AFTER``.

Runs are matched by their labels (scenario, wearer, controller, seed and any other grid
label of the spec). For each run the table gives, before and after: whether it walked to
the end (or when it fell), the largest landing error, the paper's three scores, the QP
failures and skipped levels; after the table, a summary per scenario and controller (runs
that walk, the largest landing error, the mean of each score) and the campaigns' wall
times. Runs that only one folder has are listed as such. Nothing is re-run.

Two push-threshold campaigns (``analysis = "push_threshold"``, :mod:`sim.threshold`) are
compared search by search instead: each cell's largest survived impulse and its DCM jump
over the half-foot size, before and after, and the gain; then per controller the cells
that gained, held or lost and the weakest cell; and per wearer, pulse, phase and
direction the best controller's ratio and the weakest controller's, the two figures a
stepping target is stated in.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.campaign import load_results
from sim.threshold import ThresholdSpec
from sim.threshold import results as threshold_results

__all__ = ["SCORES", "compare_campaigns", "compare_thresholds"]

SCORES = (
    ("zmp_x_p2p", "x_ZMP p2p m"),
    ("zmp_y_p2p", "y_ZMP p2p m"),
    ("pitch_rate_p2p", "pitch rate p2p rad/s"),
)


def _label(task: dict) -> tuple:
    return tuple(sorted((k, str(v)) for k, v in task.items()))


def _walk(m: dict) -> str:
    outcome = m["outcome"]
    if outcome.get("error"):
        return "error"
    return f"fell {outcome['t_fall']:.1f} s" if outcome["fell"] else "walks"


def _diag(m: dict, name: str, stat: str = "max") -> float:
    value = m.get("diagnostics", {}).get(name, {}).get(stat)
    return float("nan") if value is None else float(value)


def _cells(m: dict | None) -> list[str]:
    if m is None:
        return ["-"] * 7
    landing = 1000.0 * _diag(m, "landing_error")
    scores = [f"{m['scores'][key]:.3f}" for key, _ in SCORES]
    fails = f"{_diag(m, 'qp_failed'):.0f} / {_diag(m, 'qp_skipped'):.0f}"
    return [_walk(m), f"{landing:.1f}", *scores, fails]


def _wall(index: dict) -> str:
    """The last invocation's wall time, commit and executor, from the campaign index."""
    runs = index.get("invocations") or [{}]
    last = runs[-1]
    if "wall_time_s" not in last:
        return "not recorded"
    return (
        f"{float(last['wall_time_s']) / 60.0:.1f} min ({last.get('ran', '?')} runs, "
        f"commit {last.get('commit', '?')}, {last.get('executor', '?')})"
    )


def compare_campaigns(before: str | Path, after: str | Path) -> str:
    """The Markdown comparison of two campaign folders (module docstring).

    Raises:
        FileNotFoundError: a folder has no ``campaign.json``.
        ValueError: the folders have no run in common.
    """
    (index_a, rows_a), (index_b, rows_b) = load_results(before), load_results(after)
    if index_a.get("threshold") and index_b.get("threshold"):
        return compare_thresholds(before, after)
    a = {_label(m["task"]): m for m in rows_a}
    b = {_label(m["task"]): m for m in rows_b}
    common = [k for k in a if k in b]
    if not common:
        raise ValueError(f"{before} and {after} have no run in common")
    present = {k for k, _ in common[0]}
    names = [n for n in ("scenario", "wearer", "controller") if n in present]
    head = ["walk", "landing mm", *(label for _, label in SCORES), "QP failed / skipped"]
    lines = [
        f"# {Path(before).name} against {Path(after).name}",
        "",
        f"{len(common)} runs in both; before: `{before}`, after: `{after}`.",
        "",
        "| " + " | ".join(names) + " | " + " | ".join(f"{h}, before | after" for h in head) + " |",
        "|" + "---|" * (len(names) + 2 * len(head)),
    ]
    for key in common:
        labels = dict(key)
        pairs = zip(_cells(a[key]), _cells(b[key]), strict=True)
        cells = [f"{x} | {y}" for x, y in pairs]
        lines.append("| " + " | ".join(labels[n] for n in names) + " | " + " | ".join(cells) + " |")
    only = [k for k in a if k not in b] + [k for k in b if k not in a]
    if only:
        lines += ["", "In one folder only: " + "; ".join(str(dict(k)) for k in only)]
    lines += ["", "## Summary", "", "| scenario | controller | runs that walk, before → after "
              "| largest landing mm | " + " | ".join(f"mean {label}" for _, label in SCORES) + " |",
              "|---|---|---|---|" + "---|" * len(SCORES)]  # fmt: skip
    groups: dict[tuple[str, str], list[tuple]] = {}
    for key in common:
        labels = dict(key)
        groups.setdefault((labels.get("scenario", ""), labels.get("controller", "")), []).append(
            key
        )
    for (scenario, controller), keys in sorted(groups.items()):
        cells = []
        for side in (a, b):
            runs = [side[k] for k in keys]
            walks = sum(not m["outcome"]["fell"] and not m["outcome"].get("error") for m in runs)
            landing = max(1000.0 * _diag(m, "landing_error") for m in runs)
            means = [np.mean([m["scores"][s] for m in runs]) for s, _ in SCORES]
            cells.append(
                (f"{walks} of {len(runs)}", f"{landing:.1f}", *(f"{x:.3f}" for x in means))
            )
        joined = [f"{x} → {y}" for x, y in zip(*cells, strict=True)]
        lines.append(f"| {scenario} | {controller} | " + " | ".join(joined) + " |")
    lines += [
        "",
        f"Wall time of the last invocation: before {_wall(index_a)}; after {_wall(index_b)}.",
        "",
    ]
    return "\n".join(lines)


CELL = ("scenario", "wearer", "controller", "seed", "pulse", "phase", "direction")


def _searches(out: str | Path) -> tuple[dict, dict[tuple, dict]]:
    """A threshold campaign's index and its finished searches keyed by :data:`CELL`."""
    index, rows = load_results(out)
    if not index.get("threshold"):
        raise ValueError(f"{out}: not a push-threshold campaign (no [threshold] table)")
    found = threshold_results(ThresholdSpec(**index["threshold"]), rows)
    return index, {tuple(r.get(k) for k in CELL): r for r in found}


def _threshold(r: dict) -> str:
    mark = "" if r["bounded"] else "≥ "
    return f"{mark}{r['impulse']:.1f} ({r['dcm_over_half_foot']:.2f})"


def compare_thresholds(before: str | Path, after: str | Path) -> str:
    """The Markdown comparison of two push-threshold campaign folders (module docstring).

    Raises:
        FileNotFoundError: a folder has no ``campaign.json``.
        ValueError: a folder is not a threshold campaign, or they share no finished search.
    """
    (index_a, a), (index_b, b) = _searches(before), _searches(after)
    common = [k for k in a if k in b]
    if not common:
        raise ValueError(f"{before} and {after} have no finished search in common")
    lines = [
        f"# {Path(before).name} against {Path(after).name}",
        "",
        f"{len(common)} searches in both; before: `{before}`, after: `{after}`. Each cell: the "
        "largest survived impulse, N s (the DCM jump over the half-foot size); ≥: never fell.",
        "",
        "| scenario | wearer | controller | seed | pulse s | phase | direction | before | after "
        "| gain N s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key in common:
        gain = b[key]["impulse"] - a[key]["impulse"]
        labels = " | ".join(str(v).upper() if n == "controller" else f"{v}" for n, v in
                            zip(CELL, key, strict=True))  # fmt: skip
        lines.append(f"| {labels} | {_threshold(a[key])} | {_threshold(b[key])} | {gain:+.1f} |")
    lines += [
        "",
        "## Per controller",
        "",
        "| controller | cells gained / held / lost | mean gain N s "
        "| weakest cell, before → after (DCM / half foot) |",
        "|---|---|---|---|",
    ]
    for controller in dict.fromkeys(k[2] for k in common):
        keys = [k for k in common if k[2] == controller]
        gains = np.array([b[k]["impulse"] - a[k]["impulse"] for k in keys])
        weakest = [min(side[k]["dcm_over_half_foot"] for k in keys) for side in (a, b)]
        lines.append(
            f"| {controller.upper()} | {(gains > 0).sum()} / {(gains == 0).sum()} / "
            f"{(gains < 0).sum()} | {gains.mean():+.1f} | {weakest[0]:.2f} → {weakest[1]:.2f} |"
        )
    lines += [
        "",
        "## Per cell, over the controllers",
        "",
        "| scenario | wearer | seed | pulse s | phase | direction "
        "| best controller, before → after | weakest controller, before → after |",
        "|---|---|---|---|---|---|---|---|",
    ]
    cells: dict[tuple, list[tuple]] = {}
    for key in common:
        cells.setdefault(key[:2] + key[3:], []).append(key)
    for cell, keys in cells.items():
        ratios = [[side[k]["dcm_over_half_foot"] for k in keys] for side in (a, b)]
        best = " → ".join(f"{max(r):.2f}" for r in ratios)
        worst = " → ".join(f"{min(r):.2f}" for r in ratios)
        lines.append("| " + " | ".join(str(v) for v in cell) + f" | {best} | {worst} |")
    lines += [
        "",
        f"Wall time of the last invocation: before {_wall(index_a)}; after {_wall(index_b)}.",
        "",
    ]
    return "\n".join(lines)
