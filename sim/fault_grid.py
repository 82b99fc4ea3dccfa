"""Fault campaigns: every fault of a grid injected at a phase of the walk, each run
ending as a walk that rides it out, a controlled stop or a fall.

A campaign with a ``[fault_grid]`` table (``analysis = "faults"``) turns each of its tasks
(scenario x wearer x controller x seed, :mod:`sim.campaign`) into one run per phase,
fault and severity (``docs/campaigns.md``)::

    [fault_grid]
    step = 2                        # the step whose phases the faults start in (0: first)
    phases = ["early_single", "double"]
    duration = 1.0                  # s, each fault's window
    after = 2.5                     # s simulated after the window opens

    [[fault_grid.faults]]           # repeatable: a kind, its target, its severities
    kind = "motor_weak"
    target = "r_knee"
    severities = [0.5, 0.8, 1.0]

A fault starts at the nominal plan's time of its phase (:func:`sim.threshold.phase_start`:
25 % into the step's single support, or the middle of the double support after its
touchdown). Each run's verdict (:func:`verdict`): ``"rides out"`` (it neither fell nor
stopped), ``"stops"`` (a controlled stop held, :func:`sim.stops.controlled_stop`),
``"unsettled"`` (the controller stopped but the stop did not hold for
:data:`sim.stops.HOLD` by the run's end), ``"falls"`` (or the controller raised).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sim.faults import KINDS, fault_targets  # noqa: E402
from sim.scenario import check_keys, shown  # noqa: E402
from sim.threshold import PHASES, phase_start  # noqa: E402
from sim.world import SOLE_SITES, robot_motor_joints  # noqa: E402

__all__ = [
    "VERDICTS",
    "FaultCase",
    "FaultGrid",
    "FaultGridError",
    "fault_runs",
    "fault_section",
    "parse_fault_grid",
    "verdict",
]

VERDICTS = ("rides out", "stops", "unsettled", "falls")
_COLOURS = ("#4daf4a", "#377eb8", "#ff7f00", "#e41a1c")


@dataclass(frozen=True)
class FaultCase:
    """One fault of the grid: its kind, its target and the severities it is run at."""

    kind: str
    target: str
    severities: list[float]


@dataclass(frozen=True)
class FaultGrid:
    """A validated ``[fault_grid]`` table (module docstring)."""

    phases: list[str]
    faults: list[FaultCase]
    step: int = 2
    duration: float = 1.0
    after: float = 2.5

    @property
    def runs_per_task(self) -> int:
        """The runs each campaign task becomes."""
        return len(self.phases) * sum(len(f.severities) for f in self.faults)

    @staticmethod
    def from_dict(data: dict) -> FaultGrid:
        """The grid of a campaign index (``dataclasses.asdict`` of one)."""
        return FaultGrid(**data | {"faults": [FaultCase(**f) for f in data["faults"]]})


class FaultGridError(ValueError):
    """A ``[fault_grid]`` table that cannot be used (the message names the key)."""


def _number(value: Any, name: str, lo: float, hi: float, unit: str = "") -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not lo <= value <= hi:
        raise FaultGridError(
            f"{name}: expected a number in [{lo:g}, {hi:g}]{unit}, got {shown(value)}"
        )
    return float(value)


def parse_fault_grid(table: Any) -> FaultGrid:
    """Validate the ``[fault_grid]`` table (the targets are checked with each run's
    scenario, :mod:`sim.scenario`).

    Raises:
        FaultGridError: naming the key (``fault_grid.<key>``) and what was expected.
    """
    if not isinstance(table, dict):
        raise FaultGridError(f"fault_grid: expected a table, got {shown(table)}")
    known = ("phases", "faults", "step", "duration", "after")
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise FaultGridError(
            f"unknown key {shown('fault_grid.' + unknown[0])}; expected one of {sorted(known)}"
        )
    for key in ("phases", "faults"):
        if not isinstance(table.get(key), list) or not table[key]:
            raise FaultGridError(
                f"fault_grid.{key}: expected a non-empty list, got {shown(table.get(key))}"
            )
    for k, phase in enumerate(table["phases"]):
        if phase not in PHASES:
            raise FaultGridError(
                f"fault_grid.phases[{k}]: expected one of {list(PHASES)}, got {shown(phase)}"
            )
    cases = []
    for k, f in enumerate(table["faults"]):
        where = f"fault_grid.faults[{k}]"
        check_keys(f, ("kind", "severities", "target"), where, FaultGridError)
        if f["kind"] not in KINDS:
            raise FaultGridError(
                f"{where}.kind: expected one of {list(KINDS)}, got {shown(f['kind'])}"
            )
        targets = fault_targets(f["kind"], SOLE_SITES, robot_motor_joints())
        if f["target"] not in targets:
            raise FaultGridError(
                f"{where}.target: {shown(f['target'])} cannot have a {f['kind']} fault; "
                f"expected one of {targets}"
            )
        if not isinstance(f["severities"], list) or not f["severities"]:
            raise FaultGridError(
                f"{where}.severities: expected a non-empty list, got {shown(f['severities'])}"
            )
        severities = [
            _number(s, f"{where}.severities[{j}]", 0.0, 1.0) for j, s in enumerate(f["severities"])
        ]
        cases.append(FaultCase(f["kind"], f["target"], severities))
    step = table.get("step", 2)
    if isinstance(step, bool) or not isinstance(step, int) or not 0 <= step <= 1000:
        raise FaultGridError(
            f"fault_grid.step: expected an integer in [0, 1000], got {shown(step)}"
        )
    return FaultGrid(
        phases=list(table["phases"]),
        faults=cases,
        step=step,
        duration=_number(table.get("duration", 1.0), "fault_grid.duration", 0.001, 60.0, " s"),
        after=_number(table.get("after", 2.5), "fault_grid.after", 0.1, 60.0, " s"),
    )


def fault_runs(grid: FaultGrid, labels: dict, scenario: dict, gait: Any) -> list[tuple[dict, dict]]:
    """The runs of one campaign task, ``(scenario data, labels)`` in grid order (phase,
    fault, severity); the labels add ``phase``, ``fault`` (its kind), ``target`` and
    ``severity``.

    Raises:
        ValueError: the plan has no such step for a phase (naming ``fault_grid.step``).
    """
    out = []
    for phase in grid.phases:
        start = phase_start(gait, grid.step, phase, "fault_grid.step")
        for case in grid.faults:
            for severity in case.severities:
                data = dict(scenario)
                data["faults"] = [
                    {
                        "kind": case.kind,
                        "target": case.target,
                        "start": start,
                        "duration": grid.duration,
                        "severity": severity,
                    }
                ]
                data["duration"] = start + grid.after
                extra = {"phase": phase, "fault": case.kind, "target": case.target}
                out.append((data, labels | extra | {"severity": severity}))
    return out


def verdict(metrics: dict) -> str:
    """How a fault run ended, one of :data:`VERDICTS` (module docstring)."""
    outcome = metrics["outcome"]
    if outcome["fell"] or outcome["error"]:
        return "falls"
    stop = metrics.get("stop") or {}
    if stop.get("stopping_at") is None:
        return "rides out"
    return "stops" if stop.get("stopped") else "unsettled"


def fault_section(index: dict, rows: list[dict], figures: Path) -> list[str]:
    """The report's section: per fault and severity, each controller's verdicts over the
    wearers and seeds, per phase; how soon the controller flagged the fault (median,
    s); ``figures/faults.png``, every run's verdict."""
    grid = FaultGrid.from_dict(index["fault_grid"])
    controllers = index["controllers"]
    runs: dict[tuple, list[dict]] = {}
    for m in rows:
        t = m["task"]
        runs.setdefault(
            (t["phase"], t["fault"], t["target"], t["severity"], t["controller"]), []
        ).append(m)
    lines = [
        "## Faults",
        "",
        f"Each fault for {grid.duration:g} s from the nominal plan's time of its phase of "
        f"step {grid.step}, {grid.after:g} s simulated from its start. Verdicts over the "
        "wearers and seeds: R rides it out (no fall, no stop), S a controlled stop held "
        "for 1 s (both soles flat, pelvis above 0.5 m, CoM slower than 0.05 m/s), "
        "U stopped but not yet held at the run's end, F a fall. Detected: the median "
        "time from the fault's start to the controller's flag (a suspect foot sensor, a "
        "failed motor), s; '-' where it was never flagged.",
        "",
    ]
    letters = dict(zip(VERDICTS, "RSUF", strict=True))
    for phase in grid.phases:
        lines += [
            f"### {phase.replace('_', ' ')}",
            "",
            "| fault | target | severity | "
            + " | ".join(f"{c.upper()} | detected" for c in controllers)
            + " |",
            "|---|---|---" + "|---|---" * len(controllers) + "|",
        ]
        for case in grid.faults:
            for s in case.severities:
                cells = [case.kind, case.target, f"{s:g}"]
                for c in controllers:
                    group = runs.get((phase, case.kind, case.target, s, c), [])
                    counts = {v: sum(verdict(m) == v for m in group) for v in VERDICTS}
                    cells.append(
                        " ".join(f"{n}{letters[v]}" for v, n in counts.items() if n) or "-"
                    )
                    after = [
                        f["detected_after"]
                        for m in group
                        for f in m.get("faults", [])
                        if f.get("detected_after") is not None
                    ]
                    cells.append(f"{np.median(after):.3f}" if after else "-")
                lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    totals = {v: sum(verdict(m) == v for m in rows) for v in VERDICTS}
    lines += [
        "In all: " + ", ".join(f"{n} {v}" for v, n in totals.items()) + f" of {len(rows)} runs.",
        "",
    ]
    _figure(grid, controllers, runs, figures / "faults.png")
    return [*lines, "![every fault run's verdict](figures/faults.png)", ""]


def _figure(grid: FaultGrid, controllers: list[str], runs: dict, path: Path) -> None:
    """A grid of verdicts: a row per fault and severity, a column block per phase and
    controller, a cell per run (wearer, seed)."""
    rows = [(case, s) for case in grid.faults for s in case.severities]
    width = max((len(g) for g in runs.values()), default=1)
    columns = [(p, c) for p in grid.phases for c in controllers]
    image = np.full((len(rows), len(columns) * (width + 1)), np.nan)
    for i, (case, s) in enumerate(rows):
        for j, (p, c) in enumerate(columns):
            for k, m in enumerate(runs.get((p, case.kind, case.target, s, c), [])):
                image[i, j * (width + 1) + k] = VERDICTS.index(verdict(m))
    fig, ax = plt.subplots(figsize=(1.0 + 0.25 * image.shape[1], 1.0 + 0.3 * len(rows)))
    cmap = matplotlib.colors.ListedColormap(_COLOURS).with_extremes(bad="white")
    ax.imshow(
        np.ma.masked_invalid(image), cmap=cmap, vmin=-0.5, vmax=len(VERDICTS) - 0.5, aspect="auto"
    )
    ax.set_yticks(range(len(rows)), [f"{c.kind} {c.target} {s:g}" for c, s in rows], fontsize=7)
    ax.set_xticks(
        [j * (width + 1) + (width - 1) / 2 for j in range(len(columns))],
        [f"{c.upper()}\n" + "\n".join(p.split("_")) for p, c in columns],
        fontsize=7,
    )
    handles = [
        matplotlib.patches.Patch(color=col, label=v)
        for v, col in zip(VERDICTS, _COLOURS, strict=True)
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7)
    ax.set_title("fault runs: one cell per wearer and seed", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
