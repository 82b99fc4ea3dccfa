"""A strict, lexicographic hierarchy of least-squares problems (a hierarchical QP).

Each :class:`Level` holds equality tasks ``A x = b`` (in the least-squares sense) and
inequalities ``lower <= C x <= upper``. Levels are solved in order; a level's optimum is
the least sum of squared row residuals and inequality violations over the set where every
higher level keeps its own optimum (Escande, Mansard and Wieber, "Hierarchical quadratic
programming", IJRR 2014). Inequalities that cannot all hold are therefore violated as
little as possible at their own level, and held to that violation below.

Rows are normalised, as DAQP does internally: each row's residual is measured as the
distance of ``x`` to the row's hyperplane (or half-space), ``(a_i x - b_i) / ‖a_i‖``.
A level therefore does not depend on the units or scale of its rows; to make one task
yield to another, put it on a lower level. Reported residuals are in the rows' own units.
No frames here: ``x`` and the rows are in whatever units and axes the caller chose; every
matrix has ``n`` columns, one per entry of ``x``. A level reduced from other variables
(``x = x0 + Z z``, ``Z`` orthonormal) keeps its rows' lengths in those
(:attr:`Level.a_norms`, :attr:`Level.c_norms`), so that it weighs its rows as before.

Back-ends, chosen by name in :func:`solve` (:data:`SOLVERS`):

* ``"cascade:<solver>"``: one QP per level, by DAQP (called directly) or by OSQP or
  ProxQP through ``qpsolvers``, each level in the null space of the rows the higher levels
  fixed (:mod:`coex_ctrl.hqp.cascade`). Only the cascades support damped levels
  (:attr:`Level.damping`).
* ``"daqp"``: DAQP's native hierarchy (one call, levels marked by break points, every
  level soft; Arnström, Bemporad and Axehill 2022; :mod:`coex_ctrl.hqp.native`). No
  damped levels.

Their accuracy and speed, against an independent brute-force cascade on random
hierarchies of 3 to 5 levels and on synthetic whole-body-sized ones of 40 variables
(docs/experiments/010-hqp-back-ends.md):

* ``"cascade:daqp"``, the default and the back-end the controllers use: every solve
  optimal on both sets, residuals within 1.7e-8 (random) and 2.8e-7 (whole-body size) of
  the reference's (relative), at two to three times native DAQP's median time and a p99
  under three times its own median. In closed loop it reports some degenerate vertices
  (an unloaded sole: held rows active, no freedom left) as infeasible and skips that
  level (:attr:`HQPResult.usable`).
* ``"daqp"``: on both sets the fastest and the most accurate (within 1.4e-8 and 9.7e-9,
  every solve optimal); but it cannot express the controllers' damped torso level, and on
  hierarchies captured from a walk (their damping removed) it was no faster than the
  DAQP cascade and ended some solves far from a strict hierarchy's solution.
* ``"cascade:osqp"``: first-order accurate (within 4.1e-7 and 6.9e-6) and not strict to
  1e-8; 3 of 300 random solves and 51 of 114 whole-body-sized ones not optimal, and on
  the latter about 800 times native DAQP's median time.
* ``"cascade:proxqp"``: first-order accurate and not strict to 1e-8; 18 of 300 random
  solves and 102 of 114 whole-body-sized ones not optimal, residual errors up to 0.28 and
  43, and a p99 time nearly two orders of magnitude above its median.

The controllers use the DAQP cascade for their damped torso level, and because the OSQP
and ProxQP cascades also report a held, active constraint as infeasible at times. Those
two stay available, with the accuracy above; they need the ``solvers`` extra
(qpsolvers, OSQP, ProxSuite), imported only when one of them is asked for.

A failed solve never raises: the result carries ``status`` and the best ``x`` found
(NaN if none). :func:`solve` raises ValueError only on malformed input, an unknown
back-end, or damped levels given to ``"daqp"``, and ImportError (naming the extra) when
an OSQP or ProxQP cascade is asked for without qpsolvers.

Modules:

* :mod:`coex_ctrl.hqp.levels`: the level algebra: :class:`Level`,
  :class:`LevelResidual`, :class:`HQPResult`; the levels stacked with row offsets, unit
  rows, residuals, well-formedness, fixed rows, null spaces and row spaces, and the
  tolerances they use (``RANK_TOL``, ``FIX_TOL``, ``HOLD_TOL``, ``ROW_TOL``, ``INF``);
* :mod:`coex_ctrl.hqp.cascade`: the cascade of level QPs: each level's least-squares
  step and QP, the levels assumed met, DAQP's settings and retries, the outer proximal
  loop (``PROX_*``), the OSQP and ProxQP path through qpsolvers;
* :mod:`coex_ctrl.hqp.native`: DAQP's native hierarchy;
* this module: :func:`solve` (input checks, the back-end chosen by name, the result).
"""

from __future__ import annotations

import sys
import time

import daqp  # noqa: F401 (re-exported: tests replace hqp.daqp.solve)
import numpy as np

from coex_ctrl.hqp.budget import DEFAULT_BUDGET, Budget, _Work
from coex_ctrl.hqp.cascade import (  # noqa: F401 (PROX_*, re-exported)
    PROX_FLOOR,
    PROX_ITERATIONS,
    PROX_RHO,
    PROX_RHO_MIN,
    PROX_TOL,
    _qp,
    _qpsolvers,
    _solve_cascade,
)
from coex_ctrl.hqp.levels import (  # noqa: F401 (the tolerances, re-exported)
    FIX_TOL,
    HOLD_TOL,
    INF,
    RANK_TOL,
    ROW_TOL,
    HQPResult,
    Level,
    LevelResidual,
    _residuals,
    _row_norms,
    _split,
    _stacked,
    _unit_rows,
    _well_formed,
)
from coex_ctrl.hqp.native import _solve_daqp_native

__all__ = [
    "DEFAULT_BUDGET",
    "SOLVERS",
    "Budget",
    "HQPResult",
    "Level",
    "LevelResidual",
    "solve",
    "solve_stacked",
]

SOLVERS = ("daqp", "cascade:daqp", "cascade:osqp", "cascade:proxqp")


def _solve_errors() -> tuple[type[Exception], ...]:
    """The errors a failed solve may raise: NumPy's, and qpsolvers' SolverError once
    qpsolvers is imported (by the OSQP and ProxQP cascades, or by the caller)."""
    qpsolvers = sys.modules.get("qpsolvers")
    solver_error = () if qpsolvers is None else (qpsolvers.SolverError,)
    return (ValueError, np.linalg.LinAlgError, *solver_error)


def solve(
    levels: list[Level],
    solver: str = "cascade:daqp",
    budget: Budget = DEFAULT_BUDGET,
    start: float | None = None,
) -> HQPResult:
    """Solve the hierarchy ``levels`` (highest priority first).

    Args:
        levels: at least one level; all matrices have the same number of columns ``n``
            (the variables ``x``, in whatever units the caller chose: rows are
            normalised).
        solver: one of :data:`SOLVERS`; by default the DAQP cascade, the back-end the
            controllers use (module docstring).
        budget: the most DAQP iterations the solve may take (:class:`Budget`; units:
            iterations, so a result does not depend on the machine's speed or load). The
            DAQP cascade's task levels that the budget does not reach are not solved as
            QPs: they take only the last (regularisation) level's least-squares step in
            the freedom the levels above left (kept if it meets those levels' rows) and
            are reported in ``skipped`` and ``over_budget`` of a usable result; level 0
            has its own bound, and a level 0 not solved within it gives a result that is
            not usable (:func:`coex_ctrl.hqp.cascade._solve_cascade`). It bounds the DAQP
            cascade only: native DAQP's one call (whose hierarchical mode does not stop
            at its iteration limit) and the OSQP and ProxQP cascades keep their own
            limits. A budget hit never raises.
        start: the ``time.perf_counter()`` from which ``budget.wall_time`` counts (by
            default, now); ignored without a wall time.

    Returns:
        The solution ``x`` (n,), per-level residuals (in the rows' own units), status, solve time
        (wall, s), each level's active inequality rows, the levels skipped and over budget,
        and the DAQP iterations taken. A solver that raises or finds no solution gives a
        status saying so and ``x`` NaN (or the cascade's last point).

    Raises:
        ValueError: an unknown ``solver``; no level, or none with a matrix; matrices
            whose column counts differ; non-finite A, b or C, or NaN bounds; a damped
            level given to ``"daqp"``. (A :class:`Level` checks its own shapes.)
        ImportError: ``"cascade:osqp"`` or ``"cascade:proxqp"`` without qpsolvers
            installed, naming the extra that installs it.
    """
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; expected one of {list(SOLVERS)}")
    if not levels:
        raise ValueError("solve needs at least one level")
    n = next((M.shape[1] for lv in levels for M in (lv.A, lv.C) if M is not None), None)
    if n is None:
        raise ValueError("no level has a matrix: the number of variables is unknown")
    stacked = _stacked(levels, n)
    if not _well_formed(*stacked[:5]):
        parts = _split(stacked)
        bad = next(lv for lv, p in zip(levels, parts, strict=True) if not _well_formed(*p))
        raise ValueError(f"level {bad.name!r}: A, b and C must be finite, bounds not NaN")
    dampings = np.array([level.damping for level in levels], dtype=float)
    if solver == "daqp" and np.any(dampings > 0):
        raise ValueError("damped levels need a cascade back-end (cascade:daqp, ...)")
    return _solve(stacked, _row_norms(levels, stacked), dampings, solver, budget, start)


def solve_stacked(
    stacked: tuple,
    norms: tuple[np.ndarray, np.ndarray],
    dampings: np.ndarray,
    solver: str = "cascade:daqp",
    budget: Budget = DEFAULT_BUDGET,
    start: float | None = None,
) -> HQPResult:
    """:func:`solve` on levels already stacked in arrays, for a caller that assembles its
    rows every tick (:mod:`coex_ctrl.wbc`): no :class:`Level` is built.

    Args:
        stacked: ``(A, b, C, lower, upper, a_rows, c_rows)``: every level's equality rows
            ``A`` (m, n) with ``b`` (m,) and inequality rows ``C`` (p, n) with bounds
            ``lower``, ``upper`` (p,; ``±inf`` for no bound), float arrays, level k's rows
            ``a_rows[k]:a_rows[k + 1]`` and ``c_rows[k]:c_rows[k + 1]`` (int64 offsets,
            one more than the levels, from 0).
        norms: ``(a_norms, c_norms)``, the length each row is normalised by (m,) and (p,)
            (:attr:`Level.a_norms`; a row's own length for a level not reduced).
        dampings: (levels,) each level's λ (:attr:`Level.damping`).
        solver, budget, start: as in :func:`solve`.

    Returns:
        As :func:`solve`.

    Raises:
        ValueError: an unknown ``solver``; offsets, norms or dampings that do not match
            the rows (what was expected is in the message); non-finite A, b or C, or NaN
            bounds; a damped level given to ``"daqp"``.
        ImportError: as in :func:`solve`.
    """
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; expected one of {list(SOLVERS)}")
    A, b, C, lower, upper = (np.asarray(part, dtype=float) for part in stacked[:5])
    a_rows, c_rows = (np.asarray(part, dtype=np.int64) for part in stacked[5:])
    a_norms, c_norms = (np.asarray(part, dtype=float) for part in norms)
    dampings = np.asarray(dampings, dtype=float)
    stacked, norms = (A, b, C, lower, upper, a_rows, c_rows), (a_norms, c_norms)
    n_levels = len(a_rows) - 1
    if n_levels < 1 or len(c_rows) != n_levels + 1 or len(dampings) != n_levels:
        raise ValueError(
            f"a_rows has {len(a_rows)} offsets, c_rows {len(c_rows)}, dampings "
            f"{len(dampings)} entries: expected levels + 1, levels + 1 and levels (levels >= 1)"
        )
    offsets = (a_rows[0], a_rows[-1], c_rows[0], c_rows[-1])
    if A.ndim != 2 or C.ndim != 2 or A.shape[1] != C.shape[1] or offsets != (0, len(b), 0, len(C)):
        raise ValueError(
            f"A {A.shape}, b ({len(b)},), C {C.shape}, bounds ({len(lower)},): expected "
            "2-D A and C with the same columns, offsets from 0 to their row counts"
        )
    if (A.shape[0], len(upper), a_norms.shape, c_norms.shape) != (
        len(b), len(lower), (len(b),), (len(lower),)
    ):  # fmt: skip
        raise ValueError(
            f"A has {A.shape[0]} rows, b {len(b)}, lower {len(lower)}, upper {len(upper)}, "
            f"a_norms {a_norms.shape}, c_norms {c_norms.shape}: expected one per row"
        )
    if not _well_formed(A, b, C, lower, upper):
        bad = next(k for k, p in enumerate(_split(stacked)) if not _well_formed(*p))
        raise ValueError(f"level {bad}: A, b and C must be finite, bounds not NaN")
    if solver == "daqp" and np.any(dampings > 0):
        raise ValueError("damped levels need a cascade back-end (cascade:daqp, ...)")
    return _solve(stacked, norms, dampings, solver, budget, start)


def _solve(
    stacked: tuple,
    norms: tuple[np.ndarray, np.ndarray],
    dampings: np.ndarray,
    solver: str,
    budget: Budget,
    start: float | None,
) -> HQPResult:
    """The checked hierarchy solved by ``solver``: :func:`solve`'s result."""
    n = stacked[0].shape[1]
    if solver in ("cascade:osqp", "cascade:proxqp"):
        _qpsolvers()  # an ImportError naming the extra now, not at the first level's QP
    t0 = time.perf_counter()
    work = _Work(budget, t0 if start is None else start)
    skipped = over = ()
    try:
        unit = _unit_rows(stacked, *norms)
        if solver == "daqp":
            x, status = _solve_daqp_native(_split(unit), n)
        else:
            # _qp as this module holds it: tests replace hqp._qp to count or fail the QPs.
            x, status, skipped, over = _solve_cascade(
                unit, dampings, n, solver.split(":", 1)[1], _qp, work
            )
    except _solve_errors() as err:
        x, status = np.full(n, np.nan), f"{solver} raised {type(err).__name__}: {err}"
    elapsed = time.perf_counter() - t0
    eq, ineq, active, counts = _residuals(stacked, x)
    residuals = [LevelResidual(float(e), float(i)) for e, i in zip(eq, ineq, strict=True)]
    ends = np.cumsum(counts)
    active_rows = [active[end - count : end] for count, end in zip(counts, ends, strict=True)]
    return HQPResult(
        x, residuals, status, elapsed, solver, active_rows, skipped, over, work.hit, work.total
    )
