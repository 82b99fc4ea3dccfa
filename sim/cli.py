"""``coex-sim``: the project's command line.

Subcommands:
    validate   check our kinematics and dynamics against MuJoCo on random states
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sim.validate import validate

MODELS = Path(__file__).resolve().parent.parent / "models"


def _validate(args: argparse.Namespace) -> int:
    report = validate(args.model, n_states=args.states, seed=args.seed)
    print(f"{args.model}: {report.n_states} random states, ours against MuJoCo")
    print(report.table())
    if report.ok(args.tol):
        print(f"all quantities agree to {args.tol:g}")
        return 0
    print(f"FAILED: some quantity differs by more than {args.tol:g}", file=sys.stderr)
    return 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="coex-sim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("validate", help="check kinematics and dynamics against MuJoCo")
    p.add_argument("--model", type=Path, default=MODELS / "coex.xml", help="MJCF file")
    p.add_argument("--states", type=int, default=200, help="number of random states")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tol", type=float, default=1e-9, help="largest relative error allowed")
    p.set_defaults(run=_validate)
    args = parser.parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
