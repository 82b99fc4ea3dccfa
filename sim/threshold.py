"""Push-threshold sweeps: the largest push a walk survives, found by bisection on the force.

A campaign with a ``[threshold]`` table (``analysis = "push_threshold"``) turns each of
its tasks (scenario x wearer x controller x sweep values x seed, :mod:`sim.campaign`)
into searches, one per push direction, gait phase and pulse length (the table's keys,
with the campaign's: ``docs/campaigns.md``)::

    [threshold]
    directions = ["+x", "-x", "+y", "-y"]     # world axes; the walk goes along +x
    phases = ["early_single", "late_single", "double"]
    pulses = [0.05, 0.2]                      # pulse lengths T, s
    step = 4                                  # the step whose phases are pushed (0: first)
    force_max = 2000.0                        # N, the top of the bracket
    iterations = 6                            # bisection steps: bracket / 2^6
    after = 3.0                               # s simulated after the pulse's end
    edge = 0.01                               # s, the pulse's lag time constant
    runs_per_force = 3                        # perturbed runs of each force (default 1)
    jitter = 0.005                            # s between their pulses' starts

The push acts on the pelvis (at its CoM) as the paper's pulses do
(:mod:`sim.disturbances`), from the nominal plan's time of the phase of ``step``: 25 %
(early) or 75 % (late) into its single support, or the middle of the double support
after its touchdown (the plan's time: a late touchdown that the phase machine waited for
shifts the real phase by that delay). A run survives when it does not fall and its
controller does not fail before the pulse's end plus ``after``.

Each search bisects ``[0, force_max]``: the first force is ``force_max / 2``; a
survived force raises the lower bound, a fall lowers the upper one. The walks are
chaotic (docs/experiments/008-walk-chaos.md), so each force may be tried by
``runs_per_force`` slightly perturbed runs, run ``j``'s pulse starting
``(j - (runs_per_force - 1) / 2) * jitter`` after the phase's time (3 runs, 5 ms: -5, 0,
+5 ms): the force is survived when every one of them survives. Its result is the
largest survived force times ``T`` (the pulse's impulse, N s, exact for the lagged pulse)
and, as a capture measure, the jump of the DCM that impulse gives the whole system,
``Δξ = J / (M ω)`` with ``ω = sqrt(g / z_c)`` (M the system mass, z_c the mean CoM height
of the run), over the half-foot size along the push (half length for x, half width for
y). A search whose every run survived is reported as at least that impulse.

Every run is an ordinary cached task: the sequence of forces a search tries follows from
the outcomes already on disk, so an interrupted sweep replays its cache and goes on. The
runs of a task's searches all walk unpushed up to the earliest pulse, so a worker walks
that part once and continues a copy of it for each run (:mod:`sim.runner`'s checkpoints:
the same runs bit for bit, a fraction of the time; ``docs/experiments/044-checkpoints.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from coex_ctrl.gait import plan_footsteps
from sim.scenario import shown

__all__ = [
    "DIRECTIONS",
    "PHASES",
    "Search",
    "ThresholdSpec",
    "parse_threshold",
    "phase_start",
    "results",
    "searches",
    "summarize",
]

DIRECTIONS = {
    "+x": (1.0, 0.0, 0.0),
    "-x": (-1.0, 0.0, 0.0),
    "+y": (0.0, 1.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
}
PHASES = ("early_single", "late_single", "double")
GRAVITY = 9.81  # m/s^2


@dataclass(frozen=True)
class ThresholdSpec:
    """The ``[threshold]`` table (see the module docstring; units there)."""

    directions: list[str]
    phases: list[str]
    pulses: list[float]
    step: int = 4
    force_max: float = 2000.0
    iterations: int = 6
    after: float = 3.0
    edge: float = 0.01
    runs_per_force: int = 1
    jitter: float = 0.005

    def offset(self, run: int) -> float:
        """How much later than the phase's time run ``run`` of a force pushes, s."""
        return (run - 0.5 * (self.runs_per_force - 1)) * self.jitter


@dataclass(frozen=True)
class Search:
    """One bisection: a campaign task's scenario pushed in one direction, phase, pulse.

    Attributes:
        labels: the task's labels plus ``direction``, ``phase``, ``pulse`` (s).
        scenario: the task's scenario data (no push of this search yet).
        start: the pulse's start, s.
        fork: the earliest pulse start of all the task's searches, s: every run of them
            walks the same up to then, so they continue one checkpoint of the walk
            (:func:`sim.experiment.scenario_checkpoint`).
    """

    labels: dict[str, Any]
    scenario: dict[str, Any]
    start: float
    fork: float


class ThresholdError(ValueError):
    """A ``[threshold]`` table that cannot be used (the message names the key)."""


def parse_threshold(table: Any) -> ThresholdSpec:
    """Validate the ``[threshold]`` table.

    Raises:
        ThresholdError: naming the key (``threshold.<key>``) and what was expected.
    """
    if not isinstance(table, dict):
        raise ThresholdError(f"threshold: expected a table, got {shown(table)}")
    fields = ThresholdSpec.__dataclass_fields__
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ThresholdError(
            f"unknown key {shown('threshold.' + unknown[0])}; expected one of {sorted(fields)}"
        )
    for key in ("directions", "phases", "pulses"):
        if key not in table:
            raise ThresholdError(f"threshold.{key}: missing")
    choices = {"directions": list(DIRECTIONS), "phases": list(PHASES)}
    for key, allowed in choices.items():
        value = table[key]
        if not isinstance(value, list) or not value:
            raise ThresholdError(
                f"threshold.{key}: expected a non-empty list of {allowed}, got {shown(value)}"
            )
        for k, v in enumerate(value):
            if not isinstance(v, str) or v not in allowed:
                raise ThresholdError(
                    f"threshold.{key}[{k}]: expected one of {allowed}, got {shown(v)}"
                )
    ranges = {
        "pulses": (1e-3, 2.0, "s"),
        "force_max": (1.0, 1e5, "N"),
        "after": (0.1, 60.0, "s"),
        "edge": (0.0, 0.5, "s"),
        "jitter": (0.0, 0.1, "s"),
    }
    if not isinstance(table["pulses"], list) or not table["pulses"]:
        got = table["pulses"]
        raise ThresholdError(f"threshold.pulses: expected a non-empty list, got {shown(got)}")
    for key, (lo, hi, unit) in ranges.items():
        values = table.get(key, fields[key].default)
        named = (
            [(f"threshold.{key}[{k}]", v) for k, v in enumerate(values)]
            if key == "pulses"
            else [(f"threshold.{key}", values)]
        )
        for name, v in named:
            if isinstance(v, bool) or not isinstance(v, int | float) or not lo <= v <= hi:
                raise ThresholdError(
                    f"{name}: expected a number in [{lo:g}, {hi:g}] {unit}, got {shown(v)}"
                )
    for key, lo, hi in (("step", 0, 1000), ("iterations", 1, 30), ("runs_per_force", 1, 9)):
        v = table.get(key, fields[key].default)
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise ThresholdError(
                f"threshold.{key}: expected an integer in [{lo}, {hi}], got {shown(v)}"
            )
    return ThresholdSpec(**{k: (list(v) if isinstance(v, list) else v) for k, v in table.items()})


def phase_start(gait: Any, step: int, phase: str, key: str = "threshold.step") -> float:
    """When ``phase`` of ``step`` comes on the nominal plan (s): a push's or a fault's
    start.

    Args:
        gait: :class:`coex_ctrl.gait.GaitParameters` of the walk.
        step: the step index (0: the first step).
        phase: one of :data:`PHASES`.
        key: the spec key ``step`` came from, for the error.

    Raises:
        ValueError: the plan has no such step (or no step after it for "double").
    """
    plan = plan_footsteps(gait, (0.0, gait.step_width / 2), (0.0, -gait.step_width / 2))
    last = len(plan.steps) - (2 if phase == "double" else 1)
    if not 0 <= step <= last:
        raise ValueError(f"{key}: the plan has steps 0 to {last} for {shown(phase)}, got {step}")
    s = plan.steps[step]
    if phase == "early_single":
        return s.t_liftoff + 0.25 * (s.t_touchdown - s.t_liftoff)
    if phase == "late_single":
        return s.t_liftoff + 0.75 * (s.t_touchdown - s.t_liftoff)
    return 0.5 * (s.t_touchdown + plan.steps[step + 1].t_liftoff)


def searches(spec: ThresholdSpec, task_labels: dict, scenario: dict, gait: Any) -> list[Search]:
    """The searches of one campaign task, in spec order (direction, phase, pulse)."""
    starts = {phase: phase_start(gait, spec.step, phase) for phase in spec.phases}
    fork = max(0.0, min(starts.values()) + spec.offset(0))
    out = []
    for direction in spec.directions:
        for phase in spec.phases:
            for pulse in spec.pulses:
                labels = task_labels | {"direction": direction, "phase": phase, "pulse": pulse}
                out.append(Search(labels, scenario, starts[phase], fork))
    return out


def pushed(spec: ThresholdSpec, search: Search, force: float, run: int = 0) -> tuple[dict, dict]:
    """The scenario data and labels of ``search``'s run ``run`` (of ``runs_per_force``)
    with a pulse of ``force`` N; the labels have ``run`` when there is more than one."""
    T = search.labels["pulse"]
    start = search.start + spec.offset(run)
    data = dict(search.scenario)
    data["pushes"] = [
        {
            "force": [force * c for c in DIRECTIONS[search.labels["direction"]]],
            "start": start,
            "duration": T,
            "edge": spec.edge,
            "body": "pelvis",
        }
    ]
    data["push_schedule"] = "none"
    data["duration"] = start + T + spec.after
    labels = search.labels | {"force": force}
    return data, labels | {"run": run} if spec.runs_per_force > 1 else labels


def next_force(spec: ThresholdSpec, outcomes: list[bool]) -> tuple[float, float, float | None]:
    """The bracket after the outcomes of the forces so far (True: survived, by every run
    of the force) and the next force to try.

    Returns:
        ``(lo, hi, next)``: the largest survived and the smallest fallen force of the
        bracket, N, and the next force, or None when the iterations are done.
    """
    lo, hi = 0.0, spec.force_max
    for survived in outcomes:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if survived else (lo, mid)
    return lo, hi, 0.5 * (lo + hi) if len(outcomes) < spec.iterations else None


def summarize(spec: ThresholdSpec, labels: dict[str, Any], runs: list[dict]) -> dict[str, Any]:
    """A finished search's result from its labels and its runs' metrics (with their
    ``"task"`` labels, in the order they were run, ``runs_per_force`` for each force).

    Returns:
        The search's labels plus ``impulse`` (the largest survived impulse, N s),
        ``bounded`` (some force made it fall), ``force`` (N), ``dcm_jump`` (m) and
        ``dcm_over_half_foot`` (the jump over the half-foot size along the push).
    """
    forces: dict[float, bool] = {}  # each force tried, in order: did every run survive
    for m in runs:
        force = m["task"]["force"]
        forces[force] = forces.get(force, True) and _survived(m)
    lo, hi, _ = next_force(spec, list(forces.values()))
    impulse = lo * labels["pulse"]
    first = runs[0] if runs else {}
    mass = first.get("info", {}).get("system_mass_kg") or math.nan
    z = first.get("com_height_mean") or math.nan
    jump = impulse / (mass * math.sqrt(GRAVITY / z))
    axis = 0 if labels["direction"].endswith("x") else 1
    half = first.get("foot_half_size", [math.nan, math.nan])[axis]
    return labels | {
        "force": lo,
        "impulse": impulse,
        "bounded": hi < spec.force_max,
        "dcm_jump": jump,
        "dcm_over_half_foot": jump / half,
    }


def _survived(metrics: dict) -> bool:
    outcome = metrics["outcome"]
    return not (outcome["fell"] or outcome["error"])


def results(spec: ThresholdSpec, rows: list[dict]) -> list[dict[str, Any]]:
    """Every finished search's :func:`summarize` from a campaign's rows (metrics with
    their ``"task"`` labels, in the order they were run, as
    :func:`sim.campaign.load_results` gives them); searches still running are left out."""
    groups: dict[str, tuple[dict, list[dict]]] = {}
    for m in rows:
        labels = {k: v for k, v in m["task"].items() if k not in ("force", "run")}
        key = repr(sorted(labels.items()))
        groups.setdefault(key, (labels, []))[1].append(m)
    out = []
    for labels, runs in groups.values():
        if len(runs) < spec.iterations * spec.runs_per_force:
            continue
        out.append(summarize(spec, labels, runs))
    return out
