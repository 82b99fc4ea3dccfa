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

Back-ends, chosen by name in :func:`solve` (:data:`SOLVERS`):

* ``"cascade:<solver>"``: one QP per level, by DAQP (called directly) or by OSQP or
  ProxQP through ``qpsolvers``. Level k is solved in the null space of the rows the
  higher levels fixed, ``x = x* + Z z``: their equality rows and their violated
  inequality rows (the optimal violations are unique, so those rows' values are fixed).
  Their other inequality rows stay as constraints, relaxed by any violation below
  ``FIX_TOL``. A level whose least-squares step meets every inequality solves no QP. A
  level's QP is posed in the basis of the level's singular vectors, where the Hessian is
  diagonal: DAQP's semi-proximal iterations then act on its zero entries only (the
  freedom the level leaves), within the one call (one SVD per level: the pivoted-LQ
  alternatives were rejected, docs/experiments/013-compiled-floor-lq.md). A level whose
  inequalities can all hold on its least-squares set (the physics level, nearly always)
  is assumed met and solves no QP: the next level's QP holds its rows, and the cascade
  goes back to solve it only if that QP is infeasible
  (docs/experiments/012-physics-level-assumed-met.md). The levels' linear algebra (SVDs,
  null spaces, the rows held from above) is compiled by numba (``njit``, cached on disk
  after the first call); the QPs are the solvers' own. Only the cascades support damped
  levels (:attr:`Level.damping`).
* ``"daqp"``: DAQP's native hierarchy (one call, levels marked by break points, every
  level soft; Arnström, Bemporad and Axehill 2022). No damped levels.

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
(qpsolvers, OSQP, ProxSuite).

A failed solve never raises: the result carries ``status`` and the best ``x`` found
(NaN if none). :func:`solve` raises ValueError only on malformed input, an unknown
back-end, or damped levels given to ``"daqp"``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import daqp
import numpy as np
from numba import njit

if TYPE_CHECKING:
    import qpsolvers

__all__ = ["SOLVERS", "HQPResult", "Level", "LevelResidual", "solve"]

SOLVERS = ("daqp", "cascade:daqp", "cascade:osqp", "cascade:proxqp")
INF = 1e30  # DAQP's infinity
RANK_TOL = 1e-4  # relative singular-value threshold of the null-space basis
FIX_TOL = 1e-6  # a row violated by more than this has its value fixed for the levels below
HOLD_TOL = 1e-9  # slack added when holding a higher level's inequality rows
ROW_TOL = 1e-12  # rows shorter than this are constant: they cannot change the solution
# Held rows get this much more room in the QP of a solver that is accurate only to about
# its tolerance (OSQP, ProxQP): otherwise an active held row makes them report infeasible.
_MARGIN = {"osqp": 1e-8, "proxqp": 1e-8, "daqp": 0.0}
_HELD_RETRY = (1e-8, 1e-7)  # held-row margins tried after a level's QP is reported infeasible
# OSQP's and ProxQP's settings on a level's QP: tolerances well below FIX_TOL.
_TIGHT = {
    "osqp": {
        "eps_abs": 1e-9,
        "eps_rel": 1e-9,
        "eps_prim_inf": 1e-12,
        "eps_dual_inf": 1e-12,
        "polish": True,
        "max_iter": 100000,
    },
    "proxqp": {
        "eps_abs": 1e-9,
        "eps_rel": 0.0,
        "check_duality_gap": True,
        "eps_duality_gap_abs": 1e-9,
        "eps_duality_gap_rel": 0.0,
        "max_iter": 10000,
    },
}
# DAQP on a level's QP, each setting tried in turn until one solves it (see _daqp).
# Its semi-proximal iterations act on the Hessian's zero diagonal entries and stop when a
# step moves x by less than eta_prox / eps_prox (eps_prox 1e-6 by default): first 1e-7,
# as far as the physics level's equalities need; then 1e-6, where a level's round-off
# keeps the iterations from reaching 1e-7; then, for a false infeasibility at a
# degenerate vertex (see _qp), the looser primal tolerance, and that with proximal
# iterations on every variable (a positive eps_prox). Why each gets the iteration limit
# it has: docs/experiments/014-daqp-retries.md.
_DAQP_SETTINGS = (
    {"primal_tol": 1e-9, "eta_prox": 1e-13, "iter_limit": 1000},
    {"primal_tol": 1e-9, "eta_prox": 1e-12, "iter_limit": 5000},
    {"primal_tol": 1e-7, "eta_prox": 1e-12, "iter_limit": 1000},
    {"primal_tol": 1e-7, "eta_prox": 1e-12, "eps_prox": 1e-6, "iter_limit": 1000},
)
# The outer proximal loop's strictly convex QPs (see _proximal_qp), with the same retries.
_DAQP_CONVEX_SETTINGS = (
    {"primal_tol": 1e-9},
    {"primal_tol": 1e-7},
    {"primal_tol": 1e-7, "eps_prox": 1e-6},
)
_DAQP_ITERATION_LIMIT = -4  # DAQP's exit flag
PROX_RHO = 1e-6  # first proximal weight of the outer loop (relative to unit rows)
PROX_RHO_MIN = 1e-9  # its smallest
PROX_ITERATIONS = 30  # most iterations of the outer loop
PROX_TOL = 1e-12  # relative step at which the outer loop has converged
PROX_FLOOR = 1e-7  # relative step below which a step that no longer halves is QP noise


@dataclass(frozen=True)
class Level:
    """One priority level: least-squares tasks ``A x = b`` and inequalities on ``C x``.

    Any part may be absent. ``lower``/``upper`` may hold ``±inf`` for one-sided rows.
    Parts are converted to float arrays; ``A`` is (m, n) with ``b`` of m entries, ``C`` is
    (p, n) with ``lower`` and ``upper`` of p entries each (either may be absent: no bound
    on that side). Construction raises ValueError on any other shape, on ``A`` without
    ``b`` (or the reverse), and on bounds without ``C``.

    ``damping`` λ (in the units of the normalised rows, 0 by default) makes the level a
    damped least-squares problem, ``‖A x - b‖² + λ² ‖x - x*‖²`` over the freedom the
    higher levels leave: directions along which the level's rows are nearly singular
    (singular value well below λ) are then not used, by this level nor by the levels
    below. Robot tasks near a singular configuration need it (Nakamura and Hanafusa
    1986); with λ > 0 the level's residual is no longer the least possible one. Only the
    cascade back-ends support it.
    """

    A: np.ndarray | None = None
    b: np.ndarray | None = None
    C: np.ndarray | None = None
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    name: str = ""
    damping: float = 0.0

    def __post_init__(self) -> None:
        for part in ("A", "b", "C", "lower", "upper"):  # float arrays from here on
            value = getattr(self, part)
            if value is not None and not (
                isinstance(value, np.ndarray) and value.dtype == np.float64
            ):
                object.__setattr__(self, part, np.asarray(value, dtype=float))
        A, C = self.A, self.C
        if (A is None) != (self.b is None):
            raise ValueError(f"level {self.name!r}: give both A and b, or neither")
        if A is not None and (A.ndim != 2 or A.shape[0] != self.b.size):
            raise ValueError(
                f"level {self.name!r}: A has shape {A.shape}, b has {self.b.size} entries: "
                "expected A of shape (m, n) and b of m entries"
            )
        if C is None and (self.lower is not None or self.upper is not None):
            raise ValueError(f"level {self.name!r}: bounds given without C")
        if C is not None:
            if C.ndim != 2:
                raise ValueError(f"level {self.name!r}: C has shape {C.shape}, not (m, n)")
            for side in ("lower", "upper"):
                bound = getattr(self, side)
                if bound is not None and bound.size != C.shape[0]:
                    raise ValueError(
                        f"level {self.name!r}: C has {C.shape[0]} rows but {side} has {bound.size}"
                    )


@dataclass(frozen=True)
class LevelResidual:
    """How well a level is met at the solution.

    Attributes:
        equality: ``‖A x - b‖`` (0 without tasks).
        inequality: largest violation of ``lower <= C x <= upper`` (0 when all hold).
    """

    equality: float
    inequality: float


@dataclass(frozen=True)
class HQPResult:
    """The hierarchy's solution.

    Attributes:
        x: the solution (NaN when the solver returned nothing).
        residuals: one :class:`LevelResidual` per level, in order.
        status: ``"optimal"``, ``"cascade:<solver> skipped level k"`` (see ``usable``) or a
            description of the failure.
        solve_time: wall time of the solve, s.
        solver: the back-end used.
        active: per level, the indices of its inequality rows at a bound (within 1e-9).
    """

    x: np.ndarray
    residuals: list[LevelResidual]
    status: str
    solve_time: float
    solver: str
    active: list[np.ndarray] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.status == "optimal"

    @property
    def usable(self) -> bool:
        """Level 0 was solved (and so every level not skipped): ``x`` can be applied.

        A cascade whose QP at some lower level is reported infeasible leaves that level
        out (status ``"cascade:… skipped level k"``) and goes on below; its solution
        still meets every level it did not skip as a strict hierarchy would.
        """
        return bool(np.all(np.isfinite(self.x))) and (self.ok or " skipped level " in self.status)


@njit(cache=True)
def _violation(C: np.ndarray, lower: np.ndarray, upper: np.ndarray, x: np.ndarray) -> np.ndarray:
    y = C @ x
    return np.maximum(0.0, np.maximum(lower - y, y - upper))


def _stacked(levels: list[Level], n: int) -> tuple:
    """The levels' rows stacked as float arrays with ``n`` columns, with row offsets:
    ``(A, b, C, lower, upper, a_rows, c_rows)``, level k's equality rows
    ``a_rows[k]:a_rows[k + 1]`` and inequality rows ``c_rows[k]:c_rows[k + 1]`` (one
    compiled signature for any number of levels); absent bounds are ``∓inf``."""
    for level in levels:
        for what, M in (("A", level.A), ("C", level.C)):
            if M is not None and M.shape[1] != n:
                raise ValueError(f"level {level.name!r}: {what} has {M.shape[1]} columns, not {n}")
    with_A = [level for level in levels if level.A is not None]
    with_C = [level for level in levels if level.C is not None]
    a_rows = np.cumsum([0] + [0 if level.A is None else level.b.size for level in levels])
    c_rows = np.cumsum([0] + [0 if level.C is None else len(level.C) for level in levels])
    A = np.concatenate([level.A for level in with_A]) if with_A else np.empty((0, n))
    b = np.concatenate([level.b.ravel() for level in with_A]) if with_A else np.empty(0)
    if not with_C:
        return A, b, np.empty((0, n)), np.empty(0), np.empty(0), a_rows, c_rows
    C = np.concatenate([level.C for level in with_C])
    lower = np.concatenate(
        [np.full(len(lv.C), -np.inf) if lv.lower is None else lv.lower.ravel() for lv in with_C]
    )
    upper = np.concatenate(
        [np.full(len(lv.C), np.inf) if lv.upper is None else lv.upper.ravel() for lv in with_C]
    )
    return A, b, C, lower, upper, a_rows, c_rows


def _level_rows(stacked: tuple, k: int) -> tuple:
    """Level ``k`` of :func:`_stacked`'s levels: ``(A, b, C, lower, upper)`` (views)."""
    A, b, C, lower, upper, a_rows, c_rows = stacked
    a0, a1, c0, c1 = a_rows[k], a_rows[k + 1], c_rows[k], c_rows[k + 1]
    return A[a0:a1], b[a0:a1], C[c0:c1], lower[c0:c1], upper[c0:c1]


def _split(stacked: tuple) -> list:
    """:func:`_stacked`'s levels again, one ``(A, b, C, lower, upper)`` per level."""
    return [_level_rows(stacked, k) for k in range(len(stacked[5]) - 1)]


@njit(cache=True)
def _residuals(stacked: tuple, x: np.ndarray) -> tuple:
    """Every level (stacked by :func:`_stacked`) at ``x``: ``‖A x - b‖``, the largest
    inequality violation, and the inequality rows at a bound (within 1e-9, relative), as
    indices within their level, ``counts[k]`` of them level k's."""
    A, b, C, lower, upper, a_rows, c_rows = stacked
    n_levels = len(a_rows) - 1
    r = A @ x - b
    viol = _violation(C, lower, upper, x)
    y = C @ x
    tol = 1e-9 * (1.0 + np.abs(y))
    at_bound = (np.abs(y - lower) <= tol) | (np.abs(y - upper) <= tol)
    eq, ineq = np.zeros(n_levels), np.zeros(n_levels)
    active, counts = np.empty(len(y), dtype=np.int64), np.zeros(n_levels, dtype=np.int64)
    m = 0
    for k in range(n_levels):
        a0, a1, c0, c1 = a_rows[k], a_rows[k + 1], c_rows[k], c_rows[k + 1]
        if a1 > a0:
            eq[k] = np.sqrt(np.sum(r[a0:a1] ** 2))
        if c1 > c0:
            ineq[k] = viol[c0:c1].max()
        for i in range(c0, c1):
            if at_bound[i]:
                active[m] = i - c0
                m += 1
                counts[k] += 1
    return eq, ineq, active[:m], counts


@njit(cache=True)
def _unit_rows(stacked: tuple) -> tuple:
    """The stacked levels' rows (:func:`_stacked`) scaled to unit length, zero rows
    (constants) dropped, with the new row offsets."""
    A, b, C, lower, upper, a_rows, c_rows = stacked
    na, nc = np.sqrt(np.sum(A * A, axis=1)), np.sqrt(np.sum(C * C, axis=1))
    keep_a, keep_c = na > ROW_TOL, nc > ROW_TOL
    ka, kc = np.flatnonzero(keep_a), np.flatnonzero(keep_c)
    new_a, new_c = np.zeros_like(a_rows), np.zeros_like(c_rows)
    for k in range(len(a_rows) - 1):
        new_a[k + 1] = new_a[k] + np.sum(keep_a[a_rows[k] : a_rows[k + 1]])
        new_c[k + 1] = new_c[k] + np.sum(keep_c[c_rows[k] : c_rows[k + 1]])
    na, nc = na[ka], nc[kc]
    return (
        A[ka] / np.expand_dims(na, 1),
        b[ka] / na,
        C[kc] / np.expand_dims(nc, 1),
        lower[kc] / nc,
        upper[kc] / nc,
        new_a,
        new_c,
    )


@njit(cache=True)
def _well_formed(
    A: np.ndarray, b: np.ndarray, C: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> bool:
    """A, b and C finite, the bounds not NaN."""
    finite = np.all(np.isfinite(A)) and np.all(np.isfinite(b)) and np.all(np.isfinite(C))
    return finite and not np.any(np.isnan(lower)) and not np.any(np.isnan(upper))


def _without_fixed_rows(parts: list, n: int) -> list:
    """Drop equality rows that the equality rows of higher levels already determine.

    Such a row's residual cannot change below its level (for example a torso yaw row
    when both feet are held flat). DAQP's hierarchy stops with "no freedom" on them;
    dropping them changes no level's optimum. Inequality rows they make constant are
    dropped too: DAQP counts such a row, once violated, as a used-up degree of freedom
    and skips the levels below.
    """
    Z = np.eye(n)
    out = []
    for A, b, C, lower, upper in parts:
        if Z.shape[1]:
            keep = np.linalg.norm(A @ Z, axis=1) > RANK_TOL
            free = np.linalg.norm(C @ Z, axis=1) > RANK_TOL  # inequality rows made constant
        else:
            keep, free = np.zeros(len(b), bool), np.zeros(len(lower), bool)
        out.append((A[keep], b[keep], C[free], lower[free], upper[free]))
        if len(b) and Z.shape[1]:
            Z = Z @ _null_space(A @ Z)
    return out


def _solve_daqp_native(parts: list, n: int) -> tuple[np.ndarray, str]:
    """All levels in one DAQP call; a leading empty level makes every level soft."""
    rows, lo, hi, sense, breaks = [], [], [], [], [0]
    for A, b, C, lower, upper in _without_fixed_rows(parts, n):
        rows += [A, C]
        lo += [b, np.maximum(lower, -INF)]
        hi += [b, np.minimum(upper, INF)]
        sense += [np.full(len(b), 5), np.zeros(len(lower))]
        breaks.append(breaks[-1] + len(b) + len(lower))
    x, _, exitflag, _ = daqp.solve(
        np.eye(n),
        np.zeros(n),
        np.vstack(rows),
        np.concatenate(hi),
        np.concatenate(lo),
        np.concatenate(sense).astype(np.int32),
        break_points=np.array(breaks, dtype=np.int32),
        primal_tol=1e-9,
    )
    if exitflag in (1, 2):  # 1: optimal, 2: optimal with soft constraints relaxed
        return np.asarray(x, dtype=float), "optimal"
    return np.full(n, np.nan), f"daqp exit flag {exitflag}"


@njit(cache=True)
def _null_space(M: np.ndarray) -> np.ndarray:
    """Orthonormal basis (columns) of the null space of M."""
    return _row_space(M)[3]


@njit(cache=True)
def _one_sided(
    M: np.ndarray, y: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``G z <= h`` for ``lower <= y + M z <= upper`` (infinite sides dropped)."""
    hi, lo = np.flatnonzero(np.isfinite(upper)), np.flatnonzero(np.isfinite(lower))
    G = np.empty((len(hi) + len(lo), M.shape[1]))
    h = np.empty(len(hi) + len(lo))
    for k, i in enumerate(hi):
        G[k], h[k] = M[i], upper[i] - y[i]
    for k, i in enumerate(lo):
        G[len(hi) + k], h[len(hi) + k] = -M[i], y[i] - lower[i]
    return G, h


def _qpsolvers():
    """The ``qpsolvers`` module, imported only by the OSQP and ProxQP cascades.

    Raises:
        ImportError: it is not installed, naming the extra that installs it.
    """
    try:
        import qpsolvers
    except ImportError as err:
        raise ImportError(
            "the cascade:osqp and cascade:proxqp back-ends need qpsolvers, OSQP and ProxQP: "
            "pip install coex-ctrl[solvers]"
        ) from err
    return qpsolvers


def _solve_errors() -> tuple[type[Exception], ...]:
    """The errors a failed solve may raise: NumPy's, and qpsolvers' SolverError once
    qpsolvers is imported (by the OSQP and ProxQP cascades, or by the caller)."""
    qpsolvers = sys.modules.get("qpsolvers")
    solver_error = () if qpsolvers is None else (qpsolvers.SolverError,)
    return (ValueError, np.linalg.LinAlgError, *solver_error)


def _found(solution: qpsolvers.Solution) -> bool:
    return bool(solution.found) and solution.x is not None and bool(np.all(np.isfinite(solution.x)))


@njit(cache=True)
def _row_space(M: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``M = U1 diag(s) V1ᵀ`` over the singular values kept by RANK_TOL, and an
    orthonormal basis ``N`` of the rest (M's numerical null space), from one SVD."""
    n = M.shape[1]
    if M.shape[0] == 0 or n == 0:
        return np.zeros((M.shape[0], 0)), np.zeros(0), np.zeros((n, 0)), np.eye(n)
    U, sv, Vt = np.linalg.svd(M)
    rank = int(np.sum(sv > RANK_TOL * max(1.0, sv[0])))
    V = np.ascontiguousarray(Vt.T)
    return (
        np.ascontiguousarray(U[:, :rank]),
        sv[:rank].copy(),
        np.ascontiguousarray(V[:, :rank]),
        np.ascontiguousarray(V[:, rank:]),
    )


@njit(cache=True)
def _level_qp(
    A: np.ndarray,
    b: np.ndarray,
    C: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    Z: np.ndarray,
    x: np.ndarray,
    G_held: np.ndarray,
    h_held: np.ndarray,
    damping: float,
):
    """One level of the cascade (see :func:`_solve_cascade`) at ``x``, in ``z``.

    Returns the minimum-norm (damped) least-squares step ``z``, the null space ``N`` of
    ``A Z`` and, when that step breaks an inequality (by more than HOLD_TOL) and the
    level has something to choose, the level's QP in the variables (y, w),
    ``z = V y``: the diagonal of its Hessian, its linear term, and its rows
    ``G (y, w) <= h``, the first ``len(h_own)`` the level's own, the others the held
    rows (``h_hz``, relative to ``x``); otherwise V is empty.
    """
    r, m = Z.shape[1], len(lower)
    AZ = A @ Z
    residual = b - A @ x
    # The level's cost in the basis of AZ's SVD, z = V y = V1 y1 + N y0:
    # ½‖AZ z - residual‖² + ½λ²‖z‖² = ½ Σ (s² + λ²) y1² - (s U1ᵀ residual)ᵀ y1 + ½λ²‖y0‖²,
    # a diagonal Hessian, zero on AZ's null space when the level is not damped.
    U1, s, V1, N = _row_space(AZ)
    c = s * (U1.T @ residual)
    z = V1 @ (c / (s**2 + damping**2))
    G_own, h_own = _one_sided(C @ Z, C @ x, lower, upper)
    G_hz, h_hz = G_held @ Z, h_held - G_held @ x
    feasible = np.all(G_own @ z <= h_own + HOLD_TOL) and np.all(G_hz @ z <= h_hz + HOLD_TOL)
    if feasible or (m == 0 and not np.any(AZ)):
        empty = np.zeros((0, 0))
        return z, N, empty, np.zeros(0), np.zeros(0), empty, np.zeros(0), np.zeros(0)
    rank = len(s)
    V = np.hstack((V1, N))
    hessian = np.empty(r + m)
    hessian[:rank] = s**2 + damping**2
    hessian[rank:r] = damping**2
    hessian[r:] = 1.0
    q = np.zeros(r + m)
    q[:rank] = -c
    n_own, n_held = len(h_own), len(h_hz)
    G = np.zeros((n_own + n_held, r + m))
    G[:n_own, :r] = G_own @ V
    G[n_own:, :r] = G_hz @ V
    k = 0  # the violations w: -w on each one-sided own row, in _one_sided's order
    for i in np.flatnonzero(np.isfinite(upper)):
        G[k, r + i] = -1.0
        k += 1
    for i in np.flatnonzero(np.isfinite(lower)):
        G[k, r + i] = -1.0
        k += 1
    return z, N, V, hessian, q, G, h_own, h_hz


@njit(cache=True)
def _fix_level(
    A: np.ndarray,
    C: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    Z: np.ndarray,
    N: np.ndarray,
    x: np.ndarray,
    G_held: np.ndarray,
    h_held: np.ndarray,
    met: bool,
):
    """Fix what a level decided at its solution ``x``: its equality rows and its
    violated rows (their optimal violations are unique) leave the null space ``Z``
    (``Z N`` when none is violated); its satisfied rows join the held rows
    ``G_held x <= h_held``, relaxed by their violation plus HOLD_TOL. With ``met``, every
    inequality row is taken as met (violation 0) whatever ``x`` (a level assumed met, see
    :func:`_solve_cascade`)."""
    viol = np.zeros(len(lower)) if met else _violation(C, lower, upper, x)
    violated = np.flatnonzero(viol > FIX_TOL)
    Z = Z @ _null_space(np.vstack((A, C[violated])) @ Z) if len(violated) else Z @ N
    keep = np.flatnonzero(viol <= FIX_TOL)
    slack = viol[keep] + HOLD_TOL
    G_new, h_new = _one_sided(
        C[keep], np.zeros(len(keep)), lower[keep] - slack, upper[keep] + slack
    )
    return Z, np.vstack((G_held, G_new)), np.concatenate((h_held, h_new))


def _daqp(P: np.ndarray, q: np.ndarray, G: np.ndarray, h: np.ndarray, attempts: tuple):
    """DAQP on ``argmin ½ yᵀ P y + qᵀ y`` s.t. ``G y <= h`` with each of ``attempts`` (its
    settings) in turn until one solves it; None if none does (or if one after the first
    stops at its iteration limit)."""
    lower, sense = np.full(len(h), -INF), np.zeros(len(h), dtype=np.int32)
    for k, settings in enumerate(attempts):
        x, _, exitflag, _ = daqp.solve(P, q, G, np.minimum(h, INF), lower, sense, **settings)
        if exitflag in (1, 2) and np.all(np.isfinite(x)):
            return np.asarray(x, dtype=float)
        if exitflag == _DAQP_ITERATION_LIMIT and k > 0:
            break  # past the first (tightest) attempt, looser primal tolerances do not help
    return None


def _proximal_qp(P: np.ndarray, q: np.ndarray, G: np.ndarray, h: np.ndarray) -> np.ndarray | None:
    """A minimiser of a convex QP with a diagonal Hessian ``P``, by an outer proximal loop.

    Proximal point iterations on the variables u where P is zero, ``y+ = argmin ½ yᵀ P y
    + qᵀ y + ½ ρ ‖u - u_j‖²``, each a strictly convex QP, converge to a minimiser at a
    rate ρ / (κ + ρ) per iteration, κ the curvature the constraints give the cost along
    u. Where the steps stop halving, ρ is divided by 10 (down to PROX_RHO_MIN); a step
    that no longer halves below PROX_FLOOR is the QPs' own round-off and ends the loop,
    and after PROX_ITERATIONS the last iterate is returned.
    """
    flat = np.flatnonzero(np.diag(P) == 0.0)
    rho, y, last = PROX_RHO, np.zeros(len(q)), np.inf
    for _ in range(PROX_ITERATIONS):
        P_rho = P.copy()
        P_rho[flat, flat] += rho
        q_rho = q.copy()
        q_rho[flat] -= rho * y[flat]
        solution = _daqp(P_rho, q_rho, G, h, _DAQP_CONVEX_SETTINGS)
        if solution is None:
            return None
        step = float(np.linalg.norm(solution[flat] - y[flat]))
        y = solution
        size = 1.0 + float(np.linalg.norm(y[flat]))
        if step <= PROX_TOL * size or (step > 0.5 * last and step <= PROX_FLOOR * size):
            break  # converged, or down to the QPs' own accuracy
        if step > 0.5 * last:
            rho = max(0.1 * rho, PROX_RHO_MIN)  # slow: the flat directions' pull is weak
        last = step
    return y


def _qp(P: np.ndarray, q: np.ndarray, G: np.ndarray, h: np.ndarray, solver: str):
    """``argmin ½ yᵀ P y + qᵀ y`` subject to ``G y <= h`` (None if not found).

    DAQP is called directly (the QPs are small and many: qpsolvers' conversions cost
    as much as DAQP's own solve here), with its own proximal iterations on P's zero
    diagonal entries and the settings of ``_DAQP_SETTINGS`` in turn: the proximal
    tolerance first, then, at a degenerate vertex (more active rows than free variables)
    where the held rows' accumulated round-off can exceed the tight primal tolerance,
    looser, then with proximal iterations on every variable. On the rare level where
    none of these converges (a flat, degenerate optimum: DAQP at its iteration limit),
    the outer proximal loop of :func:`_proximal_qp`. The other solvers through
    qpsolvers.
    """
    if solver == "daqp":
        y = _daqp(P, q, G, h, _DAQP_SETTINGS)
        if y is None and np.any(np.diag(P) == 0.0):
            y = _proximal_qp(P, q, G, h)
        return y
    qpsolvers = _qpsolvers()
    problem = qpsolvers.Problem(P, q, G if len(h) else None, h if len(h) else None)
    solution = qpsolvers.solve_problem(problem, solver=solver, **_TIGHT[solver])
    return solution.x if _found(solution) else None


@njit(cache=True)
def _levels_until_qp(
    stacked: tuple,
    dampings: np.ndarray,
    k: int,
    x: np.ndarray,
    Z: np.ndarray,
    G_held: np.ndarray,
    h_held: np.ndarray,
):
    """Levels ``k, k + 1, …`` of the cascade (:func:`_solve_cascade`; the levels stacked
    by :func:`_stacked`) for as long as each level's least-squares step meets every
    inequality, in one compiled call.

    Returns the index of the first level whose QP must be solved (the number of levels
    when none is left, or when no freedom is), the cascade's state ``(x, Z, G_held,
    h_held)`` after the levels before it, and that level's least-squares step, null
    space and QP (:func:`_level_qp`).
    """
    A, b, C, lower, upper, a_rows, c_rows = stacked
    n_levels = len(a_rows) - 1
    while k < n_levels and Z.shape[1] > 0:
        ea, eb, ca, cb = a_rows[k], a_rows[k + 1], c_rows[k], c_rows[k + 1]
        A_k, C_k = np.ascontiguousarray(A[ea:eb]), np.ascontiguousarray(C[ca:cb])
        lower_k, upper_k = lower[ca:cb].copy(), upper[ca:cb].copy()
        z, N, V, hessian, q, G, h_own, h_hz = _level_qp(
            A_k, b[ea:eb].copy(), C_k, lower_k, upper_k, Z, x, G_held, h_held, dampings[k]
        )
        if V.size:
            return k, x, Z, G_held, h_held, z, N, V, hessian, q, G, h_own, h_hz
        x = x + Z @ z
        Z, G_held, h_held = _fix_level(A_k, C_k, lower_k, upper_k, Z, N, x, G_held, h_held, False)
        k += 1
    empty, none = np.zeros((0, 0)), np.zeros(0)
    return n_levels, x, Z, G_held, h_held, none, empty, empty, none, none, empty, none, none


def _level_solution(
    hessian: np.ndarray,
    q: np.ndarray,
    G: np.ndarray,
    V: np.ndarray,
    h_own: np.ndarray,
    h_hz: np.ndarray,
    solver: str,
) -> np.ndarray | None:
    """A level's QP (:func:`_level_qp`) solved by ``solver``: its solution in (y, w), or
    None if it is reported infeasible with every held-row margin."""
    r = len(V)
    if solver == "daqp":  # in y: its proximal iterations act on the flat y0 only
        W, P = np.eye(len(q)), np.diag(hessian)
    else:  # in (z, w): OSQP and ProxQP converge better on the level's own axes
        W = np.eye(len(q))
        W[:r, :r] = V
        P, q, G = (W * hessian) @ W.T, W @ q, G @ W.T
    for margin in (_MARGIN[solver], *_HELD_RETRY):
        # Room for a first-order solver's accuracy; then, at a degenerate vertex where
        # the held rows' round-off makes the QP look infeasible, a little more (still
        # far below FIX_TOL).
        y = _qp(P, q, G, np.concatenate((h_own, h_hz + margin)), solver)
        if y is not None:
            return W.T @ y
    return None


def _solve_cascade(
    stacked: tuple, dampings: list[float], n: int, solver: str
) -> tuple[np.ndarray, str]:
    """One QP per level in the null space of the rows fixed above (module docstring).

    Level k in the variables (z, w), x = x* + Z z and w the violations of its m rows:
    minimise ½‖A Z z - (b - A x*)‖² + ½‖w‖² subject to ``lower - w <= C x <= upper + w``
    and the satisfied inequality rows of the levels above, posed in the basis of the
    level's singular vectors (:func:`_level_qp`), where its Hessian is diagonal, for every
    back-end. When the minimum-norm least-squares step already satisfies every
    inequality, it is a solution of that QP and no QP is solved: the levels run compiled
    up to the next one that needs its QP (:func:`_levels_until_qp`).

    A level whose least-squares step breaks only its own inequality rows (not damped, the
    held rows met) is first assumed met: if some point of its least-squares set meets all
    its rows, its optimum is that set with w = 0 (the cost is least there in y1 and in
    w, and flat in y0), and the level fixes its equality rows and holds all its
    inequality rows, which is what :func:`_fix_level` does with ``met``, from the
    least-squares step, without a QP. The next QP of the cascade holds those rows: if it
    is solved, or the cascade ends at a point that meets them, the assumption held; if
    not, the cascade goes back to the level and solves its QP. The physics level, whose
    inequalities (torque and joint limits, friction) can nearly always all hold, then
    costs no QP of its own: its QP has all the variables plus one violation per row,
    and a Hessian zero on its whole freedom, where DAQP's proximal iterations are slow
    (docs/experiments/012-physics-level-assumed-met.md).

    Returns ``(x, status)``: ``"optimal"``, ``"cascade:<solver> skipped level k, ..."``
    or ``"cascade:<solver> failed at level 0"`` (with the x reached so far).
    """
    dampings = np.asarray(dampings, dtype=float)
    x, Z = np.zeros(n), np.eye(n)
    G_held, h_held = np.zeros((0, n)), np.zeros(0)
    skipped: list[int] = []
    assumed = None  # (k, x, Z, G_held, h_held) before the level assumed met
    doubted: set[int] = set()  # levels whose assumption failed
    k = 0
    while True:
        k, x, Z, G_held, h_held, z, N, V, hessian, q, G, h_own, h_hz = _levels_until_qp(
            stacked, dampings, k, x, Z, G_held, h_held
        )
        r = Z.shape[1]
        if assumed is not None and np.all(G_held @ x <= h_held + HOLD_TOL):
            assumed = None  # x meets the assumed level's rows: the assumption held
        if (
            k < len(dampings)
            and assumed is None
            and k not in doubted
            and dampings[k] == 0.0
            and len(h_own)
            and np.all(G[len(h_own) :, :r] @ (V.T @ z) <= h_hz + HOLD_TOL)
        ):
            assumed = (k, x, Z, G_held, h_held)
            A, _, C, lower, upper = _level_rows(stacked, k)
            x = x + Z @ z
            Z, G_held, h_held = _fix_level(A, C, lower, upper, Z, N, x, G_held, h_held, True)
            k += 1
            continue
        # The least-squares step breaks an inequality and the level has something to
        # choose: solve its QP (none when the levels are done).
        y = None if k == len(dampings) else _level_solution(hessian, q, G, V, h_own, h_hz, solver)
        if y is None and assumed is not None:
            # The assumed level's rows cannot all hold (this QP is infeasible, or the
            # cascade ended without meeting them): go back and solve its QP.
            k, x, Z, G_held, h_held = assumed
            doubted.add(k)
            assumed = None
            continue
        if k == len(dampings):
            break
        if y is None:
            if k == 0:
                return x, f"cascade:{solver} failed at level 0"
            # This level's QP is reported infeasible although the levels above are
            # met (a degenerate vertex): leave the level out, keep what the levels
            # above decided, and let the levels below use the same freedom.
            skipped.append(k)
        else:
            A, _, C, lower, upper = _level_rows(stacked, k)
            x = x + Z @ (V @ y[:r])
            assumed = None  # this QP held the assumed level's rows: the assumption held
            Z, G_held, h_held = _fix_level(A, C, lower, upper, Z, N, x, G_held, h_held, False)
        k += 1
    if skipped:
        return x, f"cascade:{solver} skipped level {', '.join(map(str, skipped))}"
    return x, "optimal"


def solve(levels: list[Level], solver: str = "cascade:daqp") -> HQPResult:
    """Solve the hierarchy ``levels`` (highest priority first).

    Args:
        levels: at least one level; all matrices have the same number of columns (the
            variables ``x``, in whatever units the caller chose: rows are normalised).
        solver: one of :data:`SOLVERS`; by default the DAQP cascade, the back-end the
            controllers use (module docstring).

    Returns:
        The solution, per-level residuals (in the rows' own units), status, solve time
        (wall, s) and each level's active inequality rows. A solver that raises or finds
        no solution gives a status saying so and ``x`` NaN (or the cascade's last point).

    Raises:
        ValueError: an unknown ``solver``; no level, or none with a matrix; matrices
            whose column counts differ; non-finite A, b or C, or NaN bounds; a damped
            level given to ``"daqp"``. (A :class:`Level` checks its own shapes.)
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
    if solver == "daqp" and any(level.damping > 0 for level in levels):
        raise ValueError("damped levels need a cascade back-end (cascade:daqp, ...)")
    if solver in ("cascade:osqp", "cascade:proxqp"):
        _qpsolvers()  # an ImportError naming the extra now, not at the first level's QP
    t0 = time.perf_counter()
    try:
        unit = _unit_rows(stacked)
        if solver == "daqp":
            x, status = _solve_daqp_native(_split(unit), n)
        else:
            dampings = [level.damping for level in levels]
            x, status = _solve_cascade(unit, dampings, n, solver.split(":", 1)[1])
    except _solve_errors() as err:
        x, status = np.full(n, np.nan), f"{solver} raised {type(err).__name__}: {err}"
    elapsed = time.perf_counter() - t0
    eq, ineq, active, counts = _residuals(stacked, x)
    residuals = [LevelResidual(float(e), float(i)) for e, i in zip(eq, ineq, strict=True)]
    ends = np.cumsum(counts)
    active_rows = [active[end - count : end] for count, end in zip(counts, ends, strict=True)]
    return HQPResult(x, residuals, status, elapsed, solver, active_rows)
