"""Independent references and random instances for the tests of :mod:`coex_ctrl.hqp`.

Nothing here calls the code under test: the levels are read through their attributes
(``A, b, C, lower, upper``) only, and every solve below is written from the definition
of a strict hierarchy on unit rows (the semantics of :mod:`coex_ctrl.hqp`):

    level k minimises  Σ ((a_i x - b_i) / ‖a_i‖)² + Σ w_i²,
    w_i = max(0, (lower_i - c_i x) / ‖c_i‖, (c_i x - upper_i) / ‖c_i‖),

over the set where every higher level keeps its optimum. The optimal values of a level's
normalised equality residuals and violations are unique (the cost is strictly convex in
them), so the per-level residuals are well defined even where ``x`` is not.

* :func:`nullspace_reference`: equality-only hierarchies, by classical recursive
  null-space projection, the projector recomputed from the stacked rows at every level.
* :func:`cascade_reference`: any hierarchy, by one QP per level in the full space
  ``(x, w)`` with explicit equality constraints for what the higher levels fixed. Each QP
  is solved by a tight solver, polished on its active set and accepted only with a KKT
  certificate (see :func:`_certified_qp`).
* :func:`random_hierarchy` and :func:`well_posed_hierarchies`: random instances, and the
  well-posedness filter the accuracy tests rely on (:func:`is_well_posed`);
  :func:`random_level` (an extra lowest level) and :func:`wbc_hierarchy` (a whole-body
  control sized hierarchy).
* :class:`Guarded`: runs a function (the solver under test, passed in by the caller) in a
  forked worker with a time limit, so a back-end that hangs fails a test instead of
  stalling the suite.
"""

from __future__ import annotations

import multiprocessing
import os
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import qpsolvers
from scipy.optimize import lsq_linear

from coex_ctrl.hqp import Level  # the input container only; no solver code

Parts = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
Reference = Callable[[Sequence[Any], int], np.ndarray]

ROW_TOL = 1e-12  # rows shorter than this are constants (they cannot move x)
RANK_TOL = 1e-9  # absolute singular-value threshold on unit rows
FIX_TOL = 1e-9  # a row violated by more than this has its value fixed below its level
HOLD_TOL = 1e-10  # relaxation of the satisfied inequality rows held below their level
ACTIVE_GUESS_TOL = 1e-7  # a solver's constraint slack below this: guessed active
ACTIVE_TOL = 1e-10  # relative slack below this: active in the certificate
FEAS_TOL = 1e-10  # relative primal feasibility of a certified point
STAT_TOL = 1e-10  # stationarity residual of a certified point (relative to 1 + ‖q‖)
LOOSE = 100.0  # the second tier: all three tolerances x 100 (see _certified_qp)
PERTURBATION = 1e-9  # right-hand-side perturbation of the well-posedness filter
STABILITY_TOL = 1e-7  # largest relative residual change it accepts

CLARABEL = {
    "tol_gap_abs": 1e-10,
    "tol_gap_rel": 1e-10,
    "tol_feas": 1e-10,
    "tol_ktratio": 1e-8,
    "max_iter": 400,
}
QUADPROG_RIDGE = 1e-9  # quadprog wants a positive definite P; only its active set is used
OSQP = {"eps_abs": 1e-10, "eps_rel": 1e-10, "polish": True, "max_iter": 200000}


class ReferenceError(RuntimeError):
    """No solver produced a certified optimum of one of the reference's QPs."""


# ------------------------------------------------------------------ levels and residuals


def n_variables(levels: Sequence[Any]) -> int:
    """The number of columns of the first matrix of the hierarchy."""
    for level in levels:
        for M in (level.A, level.C):
            if M is not None:
                return int(np.shape(M)[1])
    raise ValueError("no level has a matrix")


def level_parts(level: Any, n: int) -> Parts:
    """``(A, b, C, lower, upper)`` of a level as float arrays (empty when absent)."""
    A = np.zeros((0, n)) if level.A is None else np.asarray(level.A, dtype=float)
    b = np.zeros(0) if level.b is None else np.asarray(level.b, dtype=float).ravel()
    C = np.zeros((0, n)) if level.C is None else np.asarray(level.C, dtype=float)
    m = C.shape[0]
    lower = np.full(m, -np.inf) if level.lower is None else np.asarray(level.lower, float)
    upper = np.full(m, np.inf) if level.upper is None else np.asarray(level.upper, float)
    return A.reshape(-1, n), b, C.reshape(-1, n), lower.ravel(), upper.ravel()


def unit_parts(level: Any, n: int) -> Parts:
    """:func:`level_parts` with every row scaled to unit length, constant rows dropped."""
    A, b, C, lower, upper = level_parts(level, n)
    na, nc = np.linalg.norm(A, axis=1), np.linalg.norm(C, axis=1)
    ka, kc = na > ROW_TOL, nc > ROW_TOL
    return (
        A[ka] / na[ka, None],
        b[ka] / na[ka],
        C[kc] / nc[kc, None],
        lower[kc] / nc[kc],
        upper[kc] / nc[kc],
    )


def violation(C: np.ndarray, lower: np.ndarray, upper: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Per-row violation of ``lower <= C x <= upper`` (0 where the row holds)."""
    y = C @ x
    return np.maximum(0.0, np.maximum(lower - y, y - upper))


def level_residuals(levels: Sequence[Any], x: np.ndarray) -> np.ndarray:
    """Per level ``[‖A x - b‖, max violation]`` in the rows' own units, shape (levels, 2)."""
    n = len(x)
    out = np.zeros((len(levels), 2))
    for k, level in enumerate(levels):
        A, b, C, lower, upper = level_parts(level, n)
        out[k, 0] = np.linalg.norm(A @ x - b) if len(b) else 0.0
        viol = violation(C, lower, upper, x)
        out[k, 1] = viol.max() if len(viol) else 0.0
    return out


def relative_difference(residuals: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``|r - r_ref| / (1 + |r_ref|)`` elementwise (NaN counts as infinitely wrong)."""
    d = np.abs(np.asarray(residuals) - reference) / (1.0 + np.abs(reference))
    return np.where(np.isnan(d), np.inf, d)


# ------------------------------------------------------------------ linear algebra


def _svd_rank(s: np.ndarray, tol: float = RANK_TOL) -> int:
    """Number of singular values above ``tol`` (absolute: the rows are unit vectors)."""
    return int(np.sum(s > tol))


def pinv(M: np.ndarray, tol: float = RANK_TOL) -> np.ndarray:
    """Moore-Penrose pseudo-inverse with an absolute singular-value threshold."""
    if M.size == 0:
        return np.zeros((M.shape[1], M.shape[0]))
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    r = _svd_rank(s, tol)
    return (Vt[:r].T / s[:r]) @ U[:, :r].T


def projector(S: np.ndarray, tol: float = RANK_TOL) -> np.ndarray:
    """Orthogonal projector onto the null space of the stacked rows ``S``.

    Recomputed from ``S`` itself (``I - V_r V_rᵀ`` from its SVD, which equals
    ``I - pinv(S) S``), so it is a projector to round-off whatever ``S`` holds; nothing is
    accumulated from level to level.
    """
    n = S.shape[1]
    if S.shape[0] == 0:
        return np.eye(n)
    _, s, Vt = np.linalg.svd(S, full_matrices=False)
    V = Vt[: _svd_rank(s, tol)]
    return np.eye(n) - V.T @ V


def row_basis(F: np.ndarray, y: np.ndarray, tol: float = RANK_TOL) -> tuple[np.ndarray, np.ndarray]:
    """Independent rows ``(R, z)`` with ``{x : R x = z} = {x : F x = y}`` for a consistent y.

    ``F = U diag(s) Vᵀ``: ``F x = y`` iff ``V_rᵀ x = diag(1/s_r) U_rᵀ y``.
    """
    if len(y) == 0:
        return F, y
    U, s, Vt = np.linalg.svd(F, full_matrices=False)
    r = _svd_rank(s, tol)
    return Vt[:r], (U[:, :r].T @ y) / s[:r]


# ------------------------------------------------------------------ equality-only reference


def nullspace_reference(levels: Sequence[Any], n: int) -> np.ndarray:
    """A solution of an equality-only hierarchy by recursive null-space projection.

    On unit rows: ``x_k = x_{k-1} + (A_k N_{k-1})⁺ (b_k - A_k x_{k-1})`` with ``N_{k-1}``
    the projector onto the null space of the rows of levels ``0..k-1`` (recomputed from
    the stacked rows by :func:`projector`), and ``⁺`` a pseudo-inverse with an absolute
    rank threshold. Raises ValueError on a level with inequality rows.
    """
    x = np.zeros(n)
    stacked = np.zeros((0, n))
    for level in levels:
        A, b, C, _, _ = unit_parts(level, n)
        if len(C):
            raise ValueError("nullspace_reference: equality-only hierarchies")
        if len(b) == 0:
            continue
        N = projector(stacked)
        x = x + N @ (pinv(A @ N) @ (b - A @ x))  # N keeps the step exactly in null(S)
        stacked = np.vstack((stacked, A))
    return x


def projected_spectrum(levels: Sequence[Any], n: int) -> np.ndarray:
    """All singular values of the ``A_k N_{k-1}`` of an equality-only hierarchy.

    The hierarchy is numerically unambiguous when none of them lies near the rank
    threshold: each is either round-off (an exact dependency) or clearly nonzero.
    """
    stacked = np.zeros((0, n))
    out = [np.zeros(0)]
    for level in levels:
        A = unit_parts(level, n)[0]
        if len(A):
            out.append(np.linalg.svd(A @ projector(stacked), compute_uv=False))
            stacked = np.vstack((stacked, A))
    return np.concatenate(out)


# ------------------------------------------------------------------ certified QP


@dataclass
class _QP:
    """``min ½ vᵀ P v + qᵀ v  s.t.  E v = e,  G v <= h``.

    Tolerances are relative to the size of the right-hand side: a constraint counts as
    violated when ``G_i v - h_i > FEAS_TOL (1 + |h_i|)`` and as active when its slack is
    below ``ACTIVE_TOL (1 + |h_i|)``.
    """

    P: np.ndarray
    q: np.ndarray
    G: np.ndarray
    h: np.ndarray
    E: np.ndarray
    e: np.ndarray

    def infeasibility(self, v: np.ndarray) -> float:
        """Largest relative violation of the constraints at ``v``."""
        eq = (np.abs(self.E @ v - self.e) / (1.0 + np.abs(self.e))).max(initial=0.0)
        ineq = ((self.G @ v - self.h) / (1.0 + np.abs(self.h))).max(initial=0.0)
        return max(eq, ineq)

    def certified(self, v: np.ndarray, factor: float = 1.0) -> bool:
        """KKT certificate: feasible, and ``P v + q + Eᵀλ + G_Wᵀμ = 0`` with ``μ >= 0``.

        ``W`` holds the constraints active at ``v``; the multipliers are found by a
        bounded least-squares problem, so degenerate (non-unique) duals are handled.
        ``factor`` scales the three tolerances.
        """
        if not np.all(np.isfinite(v)) or self.infeasibility(v) > factor * FEAS_TOL:
            return False
        grad = self.P @ v + self.q
        active = self.G @ v >= self.h - factor * ACTIVE_TOL * (1.0 + np.abs(self.h))
        J = np.hstack((self.E.T, self.G[active].T))
        tol = factor * STAT_TOL * (1.0 + np.linalg.norm(self.q))
        if J.shape[1] == 0:
            return bool(np.linalg.norm(grad) <= tol)
        lb = np.concatenate((np.full(len(self.e), -np.inf), np.zeros(int(active.sum()))))
        fit = lsq_linear(J, -grad, bounds=(lb, np.inf), method="bvls", tol=1e-14)
        return bool(np.linalg.norm(J @ fit.x + grad) <= tol)

    def independent(self, working: np.ndarray) -> np.ndarray:
        """The rows of ``working`` that are independent of ``E`` and of each other.

        Greedy, in order: a row is kept when its component orthogonal to ``E`` and to the
        rows kept so far is longer than ``RANK_TOL``. At a degenerate vertex the others
        hold by themselves; keeping them would make the KKT matrix singular.
        """
        basis = np.zeros((0, self.G.shape[1]))
        if len(self.e):
            basis = np.linalg.qr(self.E.T)[0].T
        kept = []
        for i in working:
            g = self.G[i] - basis.T @ (basis @ self.G[i])
            g = g - basis.T @ (basis @ g)  # twice is enough (Kahan)
            norm = np.linalg.norm(g)
            if norm > RANK_TOL * max(1.0, np.linalg.norm(self.G[i])):
                basis = np.vstack((basis, g / norm))
                kept.append(i)
        return np.array(kept, dtype=int)

    def equality_qp(self, working: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Minimiser with the constraints ``working`` held as equalities, and their μ.

        One least-squares solve of the KKT system and one step of iterative refinement.
        """
        G_w = self.G[working]
        nv, ne, nw = len(self.q), len(self.e), len(G_w)
        K = np.zeros((nv + ne + nw, nv + ne + nw))
        K[:nv, :nv] = self.P
        K[:nv, nv : nv + ne] = self.E.T
        K[:nv, nv + ne :] = G_w.T
        K[nv : nv + ne, :nv] = self.E
        K[nv + ne :, :nv] = G_w
        rhs = np.concatenate((-self.q, self.e, self.h[working]))
        sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
        sol += np.linalg.lstsq(K, rhs - K @ sol, rcond=None)[0]
        return sol[:nv], sol[nv + ne :]

    def polish(
        self, v0: np.ndarray, z0: np.ndarray | None, loose: list[np.ndarray]
    ) -> np.ndarray | None:
        """Active-set refinement from a solver's point; a certified optimum or None.

        Two starting working sets are tried: the constraints with a clearly positive
        multiplier ``z0`` (when the solver gives them) and the constraints nearly active
        at ``v0``. Each round solves the equality-constrained QP on the independent part
        of the working set, then adds the constraints that point breaks, or drops the one
        with the most negative multiplier; a repeated working set ends the attempt.
        Points that pass the certificate only with the tolerances x ``LOOSE`` (typical of
        a degenerate vertex, where more constraints are active than there is freedom) are
        appended to ``loose``.
        """
        if not np.all(np.isfinite(v0)):
            return None
        if self.certified(v0):
            return v0
        if self.certified(v0, LOOSE):
            loose.append(v0)
        scale = 1.0 + np.abs(self.h)
        starts = [self.h - self.G @ v0 <= ACTIVE_GUESS_TOL * scale]
        if z0 is not None and len(z0) == len(self.h) and np.all(np.isfinite(z0)):
            starts.insert(0, z0 > ACTIVE_GUESS_TOL * (1.0 + np.abs(z0).max(initial=0.0)))
        for working in starts:
            seen: set[bytes] = set()
            while working.tobytes() not in seen:
                seen.add(working.tobytes())
                rows = self.independent(np.flatnonzero(working))
                v, mu = self.equality_qp(rows)
                violated = self.G @ v - self.h > FEAS_TOL * scale
                if np.any(violated & ~working):
                    working = working | violated
                    continue
                if self.certified(v):
                    return v
                if self.certified(v, LOOSE):
                    loose.append(v)
                if len(mu) == 0 or mu.min() >= 0.0:
                    break
                working = working.copy()
                working[rows[np.argmin(mu)]] = False
        return None


def _solver_points(qp: _QP) -> Iterator[tuple[np.ndarray, np.ndarray | None]]:
    """Candidate minimisers and inequality multipliers from clarabel, quadprog and OSQP,
    lazily, in that order."""
    G = qp.G if len(qp.h) else None
    h = qp.h if len(qp.h) else None
    E = qp.E if len(qp.e) else None
    e = qp.e if len(qp.e) else None
    attempts: list[tuple[str, np.ndarray, dict[str, Any]]] = [
        ("clarabel", qp.P, CLARABEL),
        ("quadprog", qp.P + QUADPROG_RIDGE * np.eye(len(qp.q)), {}),
        ("osqp", qp.P, OSQP),
    ]
    for solver, P, options in attempts:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                problem = qpsolvers.Problem(P, qp.q, G, h, E, e)
                sol = qpsolvers.solve_problem(problem, solver=solver, **options)
            except Exception:  # noqa: BLE001 - any failure: try the next solver
                continue
        if sol.x is not None and np.all(np.isfinite(sol.x)):
            z = None if sol.z is None or h is None else np.asarray(sol.z, dtype=float)
            yield np.asarray(sol.x, dtype=float), z


def _certified_qp(qp: _QP) -> np.ndarray:
    """A certified minimiser of ``qp``: each solver's point, polished; raise if none works.

    The solvers only supply a starting point (in effect an active set); the accepted point
    satisfies the KKT conditions, checked by :meth:`_QP.certified` whatever produced it:
    to ``FEAS_TOL`` / ``ACTIVE_TOL`` / ``STAT_TOL`` (1e-10) when some point does, else to
    100 times those (1e-8; the least infeasible such point), else ReferenceError.
    """
    loose: list[np.ndarray] = []
    for v0, z0 in _solver_points(qp):
        v = qp.polish(v0, z0, loose)
        if v is not None:
            return v
    if loose:
        return min(loose, key=qp.infeasibility)
    raise ReferenceError("no solver produced a certified optimum")


# ------------------------------------------------------------------ cascade reference


def cascade_reference(levels: Sequence[Any], n: int) -> np.ndarray:
    """A solution of any hierarchy by a brute-force cascade of QPs in the full space.

    Level k, in the variables ``(x, w)`` (``w``: one violation per inequality row)::

        min ½‖A x - b‖² + ½‖w‖²
        s.t. lower - w <= C x <= upper + w             (its own rows, unit length)
             R x = z                                   (what the higher levels fixed)
             lower_j - v_j - HOLD_TOL <= c_j x <= upper_j + v_j + HOLD_TOL
                                                       (their other inequality rows)

    The fixed rows are the higher levels' equality rows and their inequality rows violated
    by more than ``FIX_TOL`` (values ``a x*``, ``c x*`` at their own level's optimum),
    reduced to an independent basis ``R x = z`` by :func:`row_basis`; ``v_j`` is the
    violation a held row had at its own level. Raises :class:`ReferenceError` when a QP
    cannot be certified.
    """
    x = np.zeros(n)
    fixed, fixed_values = np.zeros((0, n)), np.zeros(0)
    held, held_lower, held_upper = np.zeros((0, n)), np.zeros(0), np.zeros(0)
    for level in levels:
        A, b, C, lower, upper = unit_parts(level, n)
        R, z = row_basis(fixed, fixed_values)
        if len(z) < n and (len(b) or len(lower)):
            m = len(lower)
            P = np.zeros((n + m, n + m))
            P[:n, :n] = A.T @ A
            P[n:, n:] = np.eye(m)
            q = np.concatenate((-A.T @ b, np.zeros(m)))
            I = np.eye(m)
            up, lo = np.isfinite(upper), np.isfinite(lower)
            hu, hl = np.isfinite(held_upper), np.isfinite(held_lower)
            G = np.vstack(
                (
                    np.hstack((C[up], -I[up])),
                    np.hstack((-C[lo], -I[lo])),
                    np.hstack((held[hu], np.zeros((int(hu.sum()), m)))),
                    np.hstack((-held[hl], np.zeros((int(hl.sum()), m)))),
                )
            )
            h = np.concatenate((upper[up], -lower[lo], held_upper[hu], -held_lower[hl]))
            E = np.hstack((R, np.zeros((len(z), m))))
            x = _certified_qp(_QP(P, q, G, h, E, z))[:n]
        viol = violation(C, lower, upper, x)
        hard = viol > FIX_TOL
        fixed = np.vstack((fixed, A, C[hard]))
        fixed_values = np.concatenate((fixed_values, A @ x, C[hard] @ x))
        keep = ~hard
        held = np.vstack((held, C[keep]))
        held_lower = np.concatenate((held_lower, lower[keep] - viol[keep] - HOLD_TOL))
        held_upper = np.concatenate((held_upper, upper[keep] + viol[keep] + HOLD_TOL))
    return x


# ------------------------------------------------------------------ random hierarchies


def _controlled(rng: np.random.Generator, m: int, n: int, rank: int) -> np.ndarray:
    """An m x n matrix of the given rank, nonzero singular values in [0.5, 2]."""
    U = np.linalg.qr(rng.normal(size=(m, m)))[0][:, :rank]
    V = np.linalg.qr(rng.normal(size=(n, n)))[0][:, :rank]
    return U @ np.diag(rng.uniform(0.5, 2.0, rank)) @ V.T


def _row_scales(rng: np.random.Generator, m: int) -> np.ndarray:
    """Row scales in [0.1, 10] (log-uniform): the levels must not depend on them."""
    return 10.0 ** rng.uniform(-1.0, 1.0, m)


def random_hierarchy(rng: np.random.Generator, equality_only: bool = False) -> list[Level]:
    """A random strict hierarchy: 3 to 5 levels, then ``x = 0`` (full rank) as the last.

    ``n`` in [6, 15]. Equality levels have controlled singular values (in [0.5, 2]),
    often fewer than their rows (rank-deficient), and with probability 0.35 one or two
    rows that are combinations of higher levels' equality rows with other targets (they
    contradict a higher level exactly). Inequality levels (probability 0.7 unless
    ``equality_only``): random rows, box widths 1 to 4 (in unit-row distance) around a
    random centre, some one-sided; with probability 0.4 an infeasible pair (``c x >= u + g``
    next to ``c x <= u``, g in [0.5, 2]) and with probability 0.3 a row that clashes with a
    higher level's equality row. Every row is then scaled by a factor in [0.1, 10].
    """
    n = int(rng.integers(6, 16))
    levels: list[Level] = []
    eq_rows: list[np.ndarray] = []  # the higher levels' equality rows
    for k in range(int(rng.integers(3, 6))):
        A = b = C = lower = upper = None
        m_eq = int(rng.integers(0, n // 2 + 2))
        if m_eq:
            A = _controlled(rng, m_eq, n, int(rng.integers(1, min(m_eq, n) + 1)))
            if eq_rows and rng.random() < 0.35:
                above = np.vstack(eq_rows)
                for i in rng.choice(m_eq, size=min(m_eq, int(rng.integers(1, 3))), replace=False):
                    A[i] = rng.normal(size=len(above)) @ above
            b = 2.0 * rng.normal(size=m_eq)
        if not equality_only and rng.random() < 0.7:
            m_in = int(rng.integers(1, n // 2 + 2))
            C = rng.normal(size=(m_in, n))
            C /= np.linalg.norm(C, axis=1, keepdims=True)
            centre = rng.normal(size=m_in)
            width = rng.uniform(0.5, 2.0, m_in)
            lower, upper = centre - width, centre + width
            lower[rng.random(m_in) < 0.3] = -np.inf
            upper[rng.random(m_in) < 0.1] = np.inf
            if m_in >= 2 and rng.random() < 0.4:  # an infeasible pair at this level
                C[1], lower[1], upper[1] = -C[0], -np.inf, -(upper[0] + rng.uniform(0.5, 2.0))
                if not np.isfinite(upper[0]):
                    upper[0] = centre[0] + width[0]
                    upper[1] = -(upper[0] + rng.uniform(0.5, 2.0))
            if eq_rows and rng.random() < 0.3:  # clash with a higher equality row
                row = eq_rows[int(rng.integers(len(eq_rows)))]
                C[-1] = row / np.linalg.norm(row)
                c, half = rng.normal(), rng.uniform(0.5, 2.0)
                lower[-1], upper[-1] = c - half, c + half
            s = _row_scales(rng, m_in)
            C, lower, upper = C * s[:, None], lower * s, upper * s
        if A is None and C is None:
            A, b = rng.normal(size=(1, n)), rng.normal(size=1)
        if A is not None:
            eq_rows += list(A)
            s = _row_scales(rng, len(b))
            A, b = A * s[:, None], b * s
        levels.append(Level(A, b, C, lower, upper, name=f"L{k}"))
    levels.append(Level(np.eye(n), np.zeros(n), name="regularisation"))
    return levels


def perturbed(levels: Sequence[Any], rng: np.random.Generator, size: float) -> list[Level]:
    """The hierarchy with every right-hand side (b, lower, upper) moved by ±size.

    In the rows' own units, with a random sign per entry; infinite bounds stay infinite.
    """
    out = []
    for level in levels:

        def moved(v: Any) -> np.ndarray | None:
            if v is None:
                return None
            v = np.asarray(v, dtype=float).ravel()
            return v + size * rng.choice((-1.0, 1.0), len(v))

        out.append(
            Level(
                level.A,
                moved(level.b),
                level.C,
                moved(level.lower),
                moved(level.upper),
                name=level.name,
            )
        )
    return out


def is_well_posed(
    levels: Sequence[Any], reference: Reference, rng: np.random.Generator
) -> tuple[bool, np.ndarray | None]:
    """The well-posedness filter: is the reference's answer stable?

    Keeps the instance iff the reference solves it and also its :func:`perturbed` copy
    (every right-hand side moved by ``PERTURBATION`` = 1e-9 in its own units), and no
    level's residual (equality or inequality) changes by more than ``STABILITY_TOL`` =
    1e-7 relative (``|Δr| / (1 + |r|)``): a sensitivity below ~100. An ill-posed instance (a lower
    level's optimum hanging on a near-degenerate higher level) fails it, as do the
    instances the reference cannot certify. Returns ``(kept, reference residuals)``.
    """
    n = n_variables(levels)
    try:
        ref = level_residuals(levels, reference(levels, n))
        moved = perturbed(levels, rng, PERTURBATION)
        ref_moved = level_residuals(moved, reference(moved, n))
    except (ReferenceError, np.linalg.LinAlgError):
        return False, None
    stable = bool(np.all(relative_difference(ref_moved, ref) < STABILITY_TOL))
    return stable, ref


@dataclass
class Instance:
    """A kept random hierarchy with its reference residuals."""

    levels: list[Level]
    n: int
    reference: np.ndarray  # (levels, 2): [equality, inequality] residuals, own units


@dataclass
class InstanceSet:
    """The instances kept by the filter, and how many were drawn."""

    instances: list[Instance]
    drawn: int

    @property
    def rejected(self) -> int:
        return self.drawn - len(self.instances)

    @property
    def rejected_rate(self) -> float:
        return self.rejected / max(self.drawn, 1)


def well_posed_hierarchies(seed: int, count: int, equality_only: bool = False) -> InstanceSet:
    """Draw :func:`random_hierarchy` instances until ``count`` pass :func:`is_well_posed`.

    Equality-only instances use :func:`nullspace_reference` and must in addition have no
    :func:`projected_spectrum` value in [1e-10, 1e-3] (no rank decision hangs on the
    threshold); the others use :func:`cascade_reference`. Gives up after ``3 count``
    draws (the returned set is then short, which the tests report).
    """
    rng = np.random.default_rng(seed)
    reference: Reference = nullspace_reference if equality_only else cascade_reference
    kept: list[Instance] = []
    drawn = 0
    while len(kept) < count and drawn < 3 * count:
        levels = random_hierarchy(rng, equality_only)
        drawn += 1
        n = n_variables(levels)
        if equality_only:
            sv = projected_spectrum(levels, n)
            if np.any((sv >= 1e-10) & (sv <= 1e-3)):
                continue
        ok, ref = is_well_posed(levels, reference, rng)
        if ok and ref is not None:
            kept.append(Instance(levels, n, ref))
    return InstanceSet(kept, drawn)


def random_level(rng: np.random.Generator, n: int, name: str = "extra") -> Level:
    """A random level to append below a hierarchy: 1 to n equality rows (random, unscaled
    rows) and, with probability 0.7, 1 to n/2 + 1 inequality rows, some conflicting."""
    m_eq = int(rng.integers(1, n + 1))
    A, b = rng.normal(size=(m_eq, n)), 3.0 * rng.normal(size=m_eq)
    if rng.random() >= 0.7:
        return Level(A, b, name=name)
    m_in = int(rng.integers(1, n // 2 + 2))
    C = rng.normal(size=(m_in, n))
    norms = np.linalg.norm(C, axis=1)
    centre, half = 2.0 * rng.normal(size=m_in), rng.uniform(0.1, 1.0, m_in)
    return Level(A, b, C, (centre - half) * norms, (centre + half) * norms, name=name)


# ------------------------------------------------------------------ a WBC-sized hierarchy

WBC_DOF = 28  # floating base (6) + 22 joints: x = (qdd (28), two foot wrenches (12)) = 40


def _foot_wrench_rows(mu: float = 0.6, half_x: float = 0.1, half_y: float = 0.05) -> np.ndarray:
    """Rows ``K w <= 0`` of a flat foot's wrench ``w = (f, m)`` (contact-frame axes):
    friction pyramid (4), centre of pressure in the sole (4), unilateral normal force (1),
    yaw torque (2): 11 rows."""
    fx, fy, fz, mx, my, mz = np.eye(6)
    return np.array(
        [
            fx - mu * fz,
            -fx - mu * fz,
            fy - mu * fz,
            -fy - mu * fz,
            mx - half_y * fz,
            -mx - half_y * fz,
            my - half_x * fz,
            -my - half_x * fz,
            -fz,
            mz - 0.5 * mu * half_x * fz,
            -mz - 0.5 * mu * half_x * fz,
        ]
    )


def wbc_hierarchy(rng: np.random.Generator) -> list[Level]:
    """A random hierarchy with the shape of a whole-body controller's (40 variables).

    ``x = (qdd, w_left, w_right)``, 28 + 6 + 6. Level 0: the 6 floating-base rows of the
    dynamics ``M_b qdd - J_bᵀ w = -h_b`` and 12 rows of rigid flat-foot contact
    ``J qdd = -J̇ v``, as equalities; 22 contact-wrench rows (:func:`_foot_wrench_rows`),
    22 joint-torque limits ``|M_j qdd + h_j - J_jᵀ w| <= τ_max`` and 16 joint-acceleration
    limits, as inequalities (60 rows). Then: centroidal momentum rate (6 rows), torso
    orientation (3), pelvis height and lateral position (3), posture of 8 joints (8), and
    a regularisation of 12 joint accelerations and the 12 wrench components (24). Task
    targets are large enough that some torque and acceleration limits bind.
    """
    nv, nw = WBC_DOF, 12
    n = nv + nw
    L = rng.normal(size=(nv, nv)) / np.sqrt(nv)
    M = L @ L.T + np.diag(rng.uniform(0.05, 2.0, nv))  # a mass matrix (SPD)
    h = rng.normal(size=nv) * 5.0
    J = np.hstack((np.tile(np.eye(6), (2, 1)), rng.normal(size=(12, nv - 6)) * 0.3))
    M_full = np.hstack((M, -J.T))  # M qdd - Jᵀ w = τ_full - h
    dynamics_base = (M_full[:6], -h[:6])
    contact = (np.hstack((J, np.zeros((12, nw)))), rng.normal(size=12) * 0.5)
    K = _foot_wrench_rows()
    wrench = np.zeros((22, n))
    wrench[:11, nv : nv + 6] = K
    wrench[11:, nv + 6 :] = K
    tau_max = rng.uniform(20.0, 60.0, nv - 6)
    acc = np.zeros((16, n))
    acc[np.arange(16), 6 + rng.choice(nv - 6, 16, replace=False)] = 1.0
    acc_max = rng.uniform(5.0, 20.0, 16)
    level0 = Level(
        np.vstack((dynamics_base[0], contact[0])),
        np.concatenate((dynamics_base[1], contact[1])),
        np.vstack((wrench, M_full[6:], acc)),
        np.concatenate((np.full(22, -np.inf), -tau_max - h[6:], -acc_max)),
        np.concatenate((np.zeros(22), tau_max - h[6:], acc_max)),
        name="physics",
    )

    def task(m: int, scale: float, name: str) -> Level:
        A = np.hstack((rng.normal(size=(m, nv)), np.zeros((m, nw))))
        return Level(A, rng.normal(size=m) * scale, name=name)

    posture = np.zeros((8, n))
    posture[np.arange(8), 6 + rng.choice(nv - 6, 8, replace=False)] = 1.0
    regularisation = np.zeros((24, n))
    regularisation[np.arange(12), 6 + rng.choice(nv - 6, 12, replace=False)] = 1.0
    regularisation[12 + np.arange(12), nv + np.arange(12)] = 1.0
    weight = np.tile([0.0, 0.0, 350.0, 0.0, 0.0, 0.0], 2)  # half the body weight per foot
    return [
        level0,
        task(6, 30.0, "momentum"),
        task(3, 20.0, "torso"),
        task(3, 20.0, "pelvis"),
        Level(posture, rng.normal(size=8) * 10.0, name="posture"),
        Level(
            regularisation,
            np.concatenate((np.zeros(12), weight)),
            name="regularisation",
        ),
    ]


# ------------------------------------------------------------------ guarded runs


def _serve(function: Callable[..., Any], conn: Any) -> None:
    """Worker loop: call ``function(*args)`` for every request until the pipe closes.

    The worker's standard output goes to /dev/null (solver libraries print to it).
    """
    warnings.simplefilter("ignore")
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.close(devnull)
    while True:
        try:
            args = conn.recv()
        except (EOFError, OSError):
            return
        try:
            conn.send(("ok", function(*args)))
        except Exception as err:  # noqa: BLE001 - reported to the caller, not raised here
            conn.send(("error", f"{type(err).__name__}: {err}"))


class Guarded:
    """``function(*args)`` in a forked worker process, abandoned after ``timeout`` s.

    Calling returns ``("ok", value)``, ``("error", message)`` when the function raised, or
    ``("timeout", None)``; a timed-out (or crashed) worker is killed, by its handle, and
    a new one is forked for the next call. Use as a context manager (or :meth:`close`).

    ``warmup`` calls are made in this process first, so that the workers inherit
    whatever the first calls compile (the cascade's numba kernels take longer to compile
    than a solve's time limit) instead of compiling against their time limit.
    """

    def __init__(
        self, function: Callable[..., Any], timeout: float, warmup: Sequence[tuple] = ()
    ) -> None:
        for args in warmup:
            function(*args)
        self.function = function
        self.timeout = timeout
        self._process: Any = None
        self._conn: Any = None

    def _start(self) -> None:
        ctx = multiprocessing.get_context("fork")
        parent, child = ctx.Pipe()
        self._process = ctx.Process(target=_serve, args=(self.function, child), daemon=True)
        self._process.start()
        child.close()
        self._conn = parent

    def _stop(self) -> None:
        if self._process is not None:
            if self._process.is_alive():
                self._process.kill()
            self._process.join()
            self._conn.close()
        self._process = self._conn = None

    def __call__(self, *args: Any) -> tuple[str, Any]:
        if self._process is None or not self._process.is_alive():
            self._stop()
            self._start()
        self._conn.send(args)
        if self._conn.poll(self.timeout):
            try:
                return self._conn.recv()
            except (EOFError, OSError):
                self._stop()
                return "error", "worker died"
        self._stop()
        return "timeout", None

    def close(self) -> None:
        """Stop the worker."""
        self._stop()

    def __enter__(self) -> Guarded:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
