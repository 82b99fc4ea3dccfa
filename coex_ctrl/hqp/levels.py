"""The level algebra of the hierarchy: its input, its result, and the row operations the
back-ends share (:mod:`coex_ctrl.hqp`'s contract, in its docstring).

* :class:`Level` (the rows of one priority level, checked at construction),
  :class:`LevelResidual` and :class:`HQPResult` (what :func:`coex_ctrl.hqp.solve`
  returns).
* The levels stacked (:func:`_stacked`): every level's equality rows in one array and its
  inequality rows in another, with row offsets, so that a compiled kernel has one
  signature for any number of levels (a tuple of per-level arrays would compile once per
  length); :func:`_level_rows` and :func:`_split` take them apart again.
* Unit rows (:func:`_row_norms`, :func:`_unit_rows`): each row divided by its length (or
  by the length a reduced level gives, :attr:`Level.a_norms`), constant rows (shorter than
  ``ROW_TOL`` relative to it) dropped, so that a row's residual is its distance to its
  hyperplane or half-space; :func:`_well_formed` checks the input, :func:`_residuals` measures every
  level at a solution in the rows' own units.
* Fixed rows (:func:`_without_fixed_rows`): equality rows that higher levels' equality rows
  already determine, and inequality rows they make constant, dropped.
* Null spaces and row spaces from one SVD (:func:`_row_space`, :func:`_null_space`;
  singular values kept above ``RANK_TOL``, relative), and two-sided bounds written as
  one-sided rows ``G z <= h`` (:func:`_one_sided`).

The kernels are compiled by numba (``njit``, cached on disk after the first call).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit

INF = 1e30  # DAQP's infinity: both back-ends cap their bounds at it
RANK_TOL = 1e-4  # relative singular-value threshold of the null-space basis
FIX_TOL = 1e-6  # a row violated by more than this has its value fixed for the levels below
HOLD_TOL = 1e-9  # slack added when holding a higher level's inequality rows
ROW_TOL = 1e-12  # rows shorter than this are constant: they cannot change the solution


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

    ``a_norms`` and ``c_norms`` (one positive length per row of ``A`` and of ``C``) are
    for a level reduced from other variables, ``x = x0 + Z z`` with ``Z`` orthonormal
    (:mod:`coex_ctrl.wbc` eliminates its physics equalities so): the rows ``a Z`` are
    normalised by the length ``‖a‖`` they had in ``x`` rather than their own, so that the
    reduced hierarchy weighs its rows as the full one would and has its solution. By
    default a row's own length.
    """

    A: np.ndarray | None = None
    b: np.ndarray | None = None
    C: np.ndarray | None = None
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    name: str = ""
    damping: float = 0.0
    a_norms: np.ndarray | None = None
    c_norms: np.ndarray | None = None

    def __post_init__(self) -> None:
        # float arrays from here on
        for part in ("A", "b", "C", "lower", "upper", "a_norms", "c_norms"):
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
        for part, M in (("a_norms", A), ("c_norms", C)):
            norms = getattr(self, part)
            if norms is None:
                continue
            if M is None or norms.shape != (M.shape[0],):
                rows = "no" if M is None else M.shape[0]
                raise ValueError(
                    f"level {self.name!r}: {part} has shape {norms.shape}, expected one "
                    f"length per row of {part[0].upper()} ({rows} rows)"
                )
            if not np.all(np.isfinite(norms) & (norms > 0)):
                raise ValueError(f"level {self.name!r}: {part} must be positive and finite")


class LevelResidual(NamedTuple):
    """How well a level is met at the solution (a named tuple: one per level a solve).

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
        status: ``"optimal"``, ``"cascade:<solver> skipped level k"`` (with ``" (over the
            budget from level k)"`` when the budget ended it; see ``usable``) or a
            description of the failure.
        solve_time: wall time of the solve, s.
        solver: the back-end used.
        active: per level, the indices of its inequality rows at a bound (within 1e-9).
        skipped: the levels not solved as QPs (a cascade's): those whose QP was reported
            infeasible, and those the budget did not reach (``over_budget``).
        over_budget: the levels the solve's budget did not reach (:class:`coex_ctrl.hqp.Budget`):
            they took only the last level's least-squares step (see ``usable``).
        budget_hit: the budget stopped or refused a QP of this solve (level 0's too: the
            result is then not usable).
        iterations: DAQP iterations the cascade's QPs took (0 for the other back-ends).
    """

    x: np.ndarray
    residuals: list[LevelResidual]
    status: str
    solve_time: float
    solver: str
    active: list[np.ndarray] = field(default_factory=list)
    skipped: tuple[int, ...] = ()
    over_budget: tuple[int, ...] = ()
    budget_hit: bool = False
    iterations: int = 0

    @property
    def ok(self) -> bool:
        return self.status == "optimal"

    @property
    def usable(self) -> bool:
        """Level 0 was solved (and so every level not skipped): ``x`` can be applied.

        A cascade whose QP at some lower level is reported infeasible leaves that level
        out (status ``"cascade:… skipped level k"``, ``skipped``) and goes on below; one
        whose budget runs out leaves out the levels it does not reach (``over_budget``).
        Its solution still meets every level it did not skip as a strict hierarchy would.
        """
        return bool(np.isfinite(self.x).all()) and (self.ok or bool(self.skipped))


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


def _row_norms(levels: list[Level], stacked: tuple) -> tuple[np.ndarray, np.ndarray]:
    """The length each stacked row (:func:`_stacked`) is normalised by: a level's
    ``a_norms`` and ``c_norms`` where given, else the row's own length."""
    A, C = stacked[0], stacked[2]
    na, nc = np.linalg.norm(A, axis=1), np.linalg.norm(C, axis=1)
    a_rows, c_rows = stacked[5], stacked[6]
    for k, level in enumerate(levels):
        if level.a_norms is not None:
            na[a_rows[k] : a_rows[k + 1]] = level.a_norms
        if level.c_norms is not None:
            nc[c_rows[k] : c_rows[k + 1]] = level.c_norms
    return na, nc


@njit(cache=True)
def _unit_rows(stacked: tuple, na: np.ndarray, nc: np.ndarray) -> tuple:
    """The stacked levels' rows (:func:`_stacked`) divided by the lengths ``na``, ``nc``
    (:func:`_row_norms`), rows shorter than ``ROW_TOL`` (times their length if that is
    above 1) dropped as constants, with the new row offsets."""
    A, b, C, lower, upper, a_rows, c_rows = stacked
    own_a, own_c = np.sqrt(np.sum(A * A, axis=1)), np.sqrt(np.sum(C * C, axis=1))
    keep_a = own_a > ROW_TOL * np.maximum(1.0, na)
    keep_c = own_c > ROW_TOL * np.maximum(1.0, nc)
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
