"""Time every back-end of the hierarchical QP and measure its error against the reference.

Two sets of instances, both kept by the well-posedness filter of ``tests/hqp_reference.py``
(the certified reference's residuals move by < 1e-7 relative when every right-hand side
moves by 1e-9):

* ``random``: the random hierarchies of the accuracy tests (3 to 5 levels, 6 to 15
  variables, conflicting and rank-deficient levels, then ``x = 0``);
* ``wbc``: hierarchies shaped like the whole-body controller's (40 variables: 6 + 12
  equality rows and 60 inequality rows at level 0, then levels of 6, 3, 3, 8 and 24
  equality rows; :func:`hqp_reference.wbc_hierarchy`).

Each back-end solves each instance ``--repeats`` times (in one forked worker, so a solve that
hangs is abandoned after ``--timeout`` s). The times are ``HQPResult.solve_time`` (the
solve proper, without input checks). Per set and back-end it prints the number of solves
not reported optimal, the median and 99th percentile solve time and the largest per-level
residual difference to the reference, ``|r - r_ref| / (1 + |r_ref|)``. A back-end is
*accurate* on a set when every solve is optimal and that difference stays below 1e-6 (the
accuracy tests' tolerance); the summary names the fastest back-end accurate on both sets.

Usage: python benchmarks/hqp.py [--random 100] [--wbc 40] [--repeats 3] [--timeout 5]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from hqp_reference import (  # noqa: E402
    Guarded,
    Instance,
    cascade_reference,
    is_well_posed,
    n_variables,
    relative_difference,
    wbc_hierarchy,
    well_posed_hierarchies,
)

from coex_ctrl import hqp  # noqa: E402

ACCURACY = 1e-6
SEED = 20240917


@dataclass
class Row:
    """One back-end on one set."""

    times_ms: list[float] = field(default_factory=list)
    not_optimal: int = 0
    max_error: float = 0.0
    solves: int = 0

    @property
    def accurate(self) -> bool:
        return self.not_optimal == 0 and self.max_error <= ACCURACY


def wbc_instances(count: int, seed: int) -> tuple[list[Instance], int]:
    """``count`` WBC-sized hierarchies drawn, the ones the filter keeps, and the rejected."""
    rng = np.random.default_rng(seed)
    kept = []
    for _ in range(count):
        levels = wbc_hierarchy(rng)
        ok, ref = is_well_posed(levels, cascade_reference, rng)
        if ok and ref is not None:
            kept.append(Instance(levels, n_variables(levels), ref))
    return kept, count - len(kept)


def measure(guard: Guarded, instances: list[Instance], backend: str, repeats: int) -> Row:
    """Solve every instance ``repeats`` times with one back-end."""
    row = Row()
    for inst in instances:
        for _ in range(repeats):
            row.solves += 1
            kind, result = guard(inst.levels, backend)
            if kind != "ok":
                row.not_optimal += 1
                row.max_error = np.inf
                continue
            row.times_ms.append(1e3 * result.solve_time)
            row.not_optimal += result.status != "optimal"
            got = np.array([[r.equality, r.inequality] for r in result.residuals])
            row.max_error = max(row.max_error, relative_difference(got, inst.reference).max())
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--random", type=int, default=100, help="random hierarchies")
    parser.add_argument("--wbc", type=int, default=40, help="WBC-sized hierarchies drawn")
    parser.add_argument("--repeats", type=int, default=3, help="solves per instance")
    parser.add_argument("--timeout", type=float, default=5.0, help="s per solve")
    args = parser.parse_args()

    random_set = well_posed_hierarchies(SEED + 1, args.random)
    wbc_set, wbc_rejected = wbc_instances(args.wbc, SEED + 5)
    sets = {"random": random_set.instances, "wbc": wbc_set}
    print(
        f"random: {len(random_set.instances)} hierarchies kept of {random_set.drawn} drawn; "
        f"wbc: {len(wbc_set)} kept of {args.wbc} drawn ({wbc_rejected} rejected by the filter)"
    )
    rows: dict[tuple[str, str], Row] = {}
    warmup = [(sets["random"][0].levels, backend) for backend in hqp.SOLVERS]  # compiles
    with Guarded(hqp.solve, args.timeout, warmup) as guard:
        for name, instances in sets.items():
            for backend in hqp.SOLVERS:
                rows[name, backend] = measure(guard, instances, backend, args.repeats)

    header = (
        f"{'set':7s} {'back-end':15s} {'solves':>7s} {'not opt.':>9s} {'median ms':>10s} "
        f"{'p99 ms':>9s} {'max err':>9s}  accurate"
    )
    print(header)
    print("-" * len(header))
    for (name, backend), row in rows.items():
        t = np.array(row.times_ms) if row.times_ms else np.array([np.nan])
        print(
            f"{name:7s} {backend:15s} {row.solves:7d} {row.not_optimal:9d} "
            f"{np.median(t):10.3f} {np.percentile(t, 99):9.3f} {row.max_error:9.1e}  "
            f"{'yes' if row.accurate else 'no'}"
        )
    accurate = [b for b in hqp.SOLVERS if all(rows[s, b].accurate for s in sets)]
    if not accurate:
        print("no back-end is accurate on both sets (every solve optimal, error <= 1e-6)")
        partly = [(s, b) for (s, b), row in rows.items() if row.accurate]
        for s in sets:
            ok = [b for (t, b) in partly if t == s]
            if ok:
                best = min(ok, key=lambda b, s=s: np.median(rows[s, b].times_ms))
                print(f"fastest accurate on {s}: {best} (of {', '.join(ok)})")
        return
    fastest = min(accurate, key=lambda b: np.median(rows["wbc", b].times_ms))
    print(
        f"fastest back-end accurate on both sets: {fastest} "
        f"(median {np.median(rows['wbc', fastest].times_ms):.3f} ms on wbc; "
        f"accurate: {', '.join(accurate)})"
    )


if __name__ == "__main__":
    main()
