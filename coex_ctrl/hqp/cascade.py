"""The cascade back-ends, ``"cascade:<solver>"``: one QP per level (:func:`_solve_cascade`).

Level k is solved in the null space of the rows the higher levels fixed, ``x = x* + Z z``:
their equality rows and their violated inequality rows (the optimal violations are unique,
so those rows' values are fixed). Their other inequality rows stay as constraints, relaxed
by any violation below ``FIX_TOL``. A level whose least-squares step meets every
inequality solves no QP. A level's QP is posed in the basis of the level's singular
vectors, where the Hessian is diagonal: DAQP's semi-proximal iterations then act on its
zero entries only (the freedom the level leaves), within the one call (one SVD per level:
the pivoted-LQ alternatives were rejected, docs/experiments/013-compiled-floor-lq.md). A
level whose inequalities can all hold on its least-squares set (the physics level, nearly
always) is assumed met and solves no QP: the next level's QP holds its rows, and the
cascade goes back to solve it only if that QP is infeasible
(docs/experiments/012-physics-level-assumed-met.md). The levels' linear algebra (SVDs,
null spaces, the rows held from above; :mod:`coex_ctrl.hqp.levels` and the kernels here)
is compiled by numba (``njit``, cached on disk after the first call); the QPs are the
solvers' own: DAQP called directly, with its settings tried in turn and an outer proximal
loop of our own (:func:`_qp`), or OSQP and ProxQP through ``qpsolvers``, imported only
when one of those two cascades is asked for (the ``solvers`` extra). Only the cascades
support damped levels (:attr:`~coex_ctrl.hqp.levels.Level.damping`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import daqp
import numpy as np
from numba import njit

from coex_ctrl.hqp.budget import DAQP_EXIT_ITER_LIMIT, DAQP_ITER_LIMIT, WORK, _Work
from coex_ctrl.hqp.levels import (
    FIX_TOL,
    HOLD_TOL,
    INF,
    _level_rows,
    _null_space,
    _one_sided,
    _row_space,
    _violation,
)

if TYPE_CHECKING:
    import qpsolvers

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
PROX_RHO = 1e-6  # first proximal weight of the outer loop (relative to unit rows)
PROX_RHO_MIN = 1e-9  # its smallest
PROX_ITERATIONS = 30  # most iterations of the outer loop
PROX_TOL = 1e-12  # relative step at which the outer loop has converged
PROX_FLOOR = 1e-7  # relative step below which a step that no longer halves is QP noise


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


def _found(solution: qpsolvers.Solution) -> bool:
    return bool(solution.found) and solution.x is not None and bool(np.all(np.isfinite(solution.x)))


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
    viol: np.ndarray,
):
    """Fix what a level decided at its solution ``x``, given its inequality rows'
    violations ``viol`` there (:func:`~coex_ctrl.hqp.levels._violation`; zeros for a
    level assumed met, see :func:`_solve_cascade`): its equality rows and its violated
    rows (their optimal violations are unique) leave the null space ``Z`` (``Z N`` when
    none is violated); its satisfied rows join the held rows ``G_held x <= h_held``,
    relaxed by their violation plus HOLD_TOL. (An array rather than a flag: a literal
    flag from the compiled caller and a Python bool would be two compiled signatures, the
    second compiled at the first tick that needs it.)"""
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
    stops at its iteration limit), or if the current solve's budget (``WORK``) stops or
    refuses a call: each call's ``iter_limit`` is its setting's, or what the budget has
    left if that is less."""
    lower, sense = np.full(len(h), -INF), np.zeros(len(h), dtype=np.int32)
    work = WORK.get()
    for k, settings in enumerate(attempts):
        own = settings.get("iter_limit", DAQP_ITER_LIMIT)
        limit = own if work is None else work.limit(own)
        if limit == 0:
            return None  # over the budget: no call
        x, _, exitflag, info = daqp.solve(
            P, q, G, np.minimum(h, INF), lower, sense, **{**settings, "iter_limit": limit}
        )
        if work is not None:
            work.spend(info.get("iterations", 0), limit, own, exitflag == DAQP_EXIT_ITER_LIMIT)
            if work.cut:
                return None
        if exitflag in (1, 2) and np.isfinite(x).all():
            return np.asarray(x, dtype=float)
        if exitflag == DAQP_EXIT_ITER_LIMIT and k > 0:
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
    by :func:`~coex_ctrl.hqp.levels._stacked`) for as long as each level's least-squares
    step meets every inequality, in one compiled call.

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
        viol = _violation(C_k, lower_k, upper_k, x)
        Z, G_held, h_held = _fix_level(A_k, C_k, lower_k, upper_k, Z, N, x, G_held, h_held, viol)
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
    qp: Callable,
) -> np.ndarray | None:
    """A level's QP (:func:`_level_qp`) solved by ``solver`` through ``qp`` (:func:`_qp`'s
    signature): its solution in (y, w), or None if it is reported infeasible with every
    held-row margin."""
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
        y = qp(P, q, G, np.concatenate((h_own, h_hz + margin)), solver)
        if y is not None:
            return W.T @ y
    return None


def _regularised(
    stacked: tuple,
    dampings: np.ndarray,
    x: np.ndarray,
    Z: np.ndarray,
    G_held: np.ndarray,
    h_held: np.ndarray,
) -> tuple[np.ndarray, bool]:
    """``x`` moved by the last (regularisation) level's least-squares step in the freedom
    ``Z`` left, if that step meets the held rows (else ``x`` as it is), and whether the
    last level is met (its step met its own rows too)."""
    last = len(dampings) - 1
    k, x_met, _, _, _, z, *_ = _levels_until_qp(stacked, dampings, last, x, Z, G_held, h_held)
    if k > last:
        return x_met, True
    x_step = x + Z @ z
    return (x_step if (G_held @ x_step <= h_held + HOLD_TOL).all() else x), False


def _solve_cascade(
    stacked: tuple, dampings: list[float], n: int, solver: str, qp: Callable, work: _Work
) -> tuple[np.ndarray, str, tuple[int, ...], tuple[int, ...]]:
    """One QP per level in the null space of the rows fixed above (module docstring).

    ``stacked``: the levels' unit rows (:func:`~coex_ctrl.hqp.levels._unit_rows`),
    ``dampings`` their λ, ``n`` the number of variables, ``solver`` ``"daqp"``, ``"osqp"``
    or ``"proxqp"``; ``qp`` solves each level's QP (:func:`_qp`, as
    :func:`coex_ctrl.hqp.solve` looks it up in :mod:`coex_ctrl.hqp`'s namespace, where a
    test may replace it); ``work`` counts the DAQP iterations against the solve's
    :class:`~coex_ctrl.hqp.budget.Budget`.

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
    inequality rows, which is what :func:`_fix_level` does with zero violations, from the
    least-squares step, without a QP. The next QP of the cascade holds those rows: if it
    is solved, or the cascade ends at a point that meets them, the assumption held; if
    not, the cascade goes back to the level and solves its QP. The physics level, whose
    inequalities (torque and joint limits, friction) can nearly always all hold, then
    costs no QP of its own: its QP has all the variables plus one violation per row,
    and a Hessian zero on its whole freedom, where DAQP's proximal iterations are slow
    (docs/experiments/012-physics-level-assumed-met.md).

    The budget: the first task level (k >= 1) whose QP the budget stops or refuses is
    over budget, and so is every level below it but the last: none of them is solved as
    a QP. The last (regularisation) level then takes its least-squares step in the
    freedom the levels above k left, kept only if it meets their held rows (else the
    point reached is the solution, and the last level is over budget too). If a level
    above was assumed met and that point does not meet its rows, the cascade goes back
    to solve that level's QP, as it does when a QP is infeasible; level 0's QP has its
    own bound (``physics_iterations``), and a level 0 not solved within it ends the
    cascade (a failure, as an infeasible level 0 is). Levels above k keep exactly the
    solution they have with no budget. Nothing raises.

    Returns ``(x, status, skipped, over_budget)``: ``status`` ``"optimal"``,
    ``"cascade:<solver> skipped level k, ..."`` (with ``" (over the budget from level
    k)"`` when the budget ended the cascade) or ``"cascade:<solver> failed at level 0"``
    (with ``" (over its budget)"`` when its bound did; with the x reached so far);
    ``skipped`` every level not solved (an infeasible QP or over budget), ``over_budget``
    those of them the budget did not reach.
    """
    token = WORK.set(work)
    try:
        return _cascade(stacked, np.asarray(dampings, dtype=float), n, solver, qp, work)
    finally:
        WORK.reset(token)


def _cascade(
    stacked: tuple, dampings: np.ndarray, n: int, solver: str, qp: Callable, work: _Work
) -> tuple[np.ndarray, str, tuple[int, ...], tuple[int, ...]]:
    """:func:`_solve_cascade`'s levels, with ``work`` as the current solve's count."""
    n_levels = len(dampings)
    x, Z = np.zeros(n), np.eye(n)
    G_held, h_held = np.zeros((0, n)), np.zeros(0)
    skipped: list[int] = []
    over: tuple[int, ...] = ()
    assumed = None  # (k, x, Z, G_held, h_held) before the level assumed met
    doubted: set[int] = set()  # levels whose assumption failed
    k = 0
    while True:
        k, x, Z, G_held, h_held, z, N, V, hessian, q, G, h_own, h_hz = _levels_until_qp(
            stacked, dampings, k, x, Z, G_held, h_held
        )
        r = Z.shape[1]
        if assumed is not None and (G_held @ x <= h_held + HOLD_TOL).all():
            assumed = None  # x meets the assumed level's rows: the assumption held
        if (
            k < n_levels
            and assumed is None
            and k not in doubted
            and dampings[k] == 0.0
            and len(h_own)
            and (G[len(h_own) :, :r] @ (V.T @ z) <= h_hz + HOLD_TOL).all()
        ):
            assumed = (k, x, Z, G_held, h_held)
            A, _, C, lower, upper = _level_rows(stacked, k)
            x = x + Z @ z
            met = np.zeros(len(lower))
            Z, G_held, h_held = _fix_level(A, C, lower, upper, Z, N, x, G_held, h_held, met)
            k += 1
            continue
        # The least-squares step breaks an inequality and the level has something to
        # choose: solve its QP (none when the levels are done).
        y = None
        if k < n_levels:
            work.begin(k)
            y = _level_solution(hessian, q, G, V, h_own, h_hz, solver, qp)
        if y is None and 0 < k < n_levels and work.cut:
            # Over budget from level k: only the last level's least-squares step below.
            x_end, last_met = _regularised(stacked, dampings, x, Z, G_held, h_held)
            if assumed is None or (G_held @ x_end <= h_held + HOLD_TOL).all():
                over = tuple(range(k, n_levels - 1 if last_met else n_levels))
                x, assumed = x_end, None
                skipped += over
                break
            y = None  # the assumed level's rows do not hold: go back to it, as below
        if y is None and assumed is not None:
            # The assumed level's rows cannot all hold (this QP is infeasible, or the
            # cascade ended without meeting them): go back and solve its QP.
            k, x, Z, G_held, h_held = assumed
            doubted.add(k)
            assumed = None
            continue
        if k == n_levels:
            break
        if y is None:
            if k == 0:
                cut = " (over its budget)" if work.cut else ""
                return x, f"cascade:{solver} failed at level 0{cut}", (), ()
            # This level's QP is reported infeasible although the levels above are
            # met (a degenerate vertex): leave the level out, keep what the levels
            # above decided, and let the levels below use the same freedom.
            skipped.append(k)
        else:
            A, _, C, lower, upper = _level_rows(stacked, k)
            x = x + Z @ (V @ y[:r])
            assumed = None  # this QP held the assumed level's rows: the assumption held
            viol = _violation(C, lower, upper, x)
            Z, G_held, h_held = _fix_level(A, C, lower, upper, Z, N, x, G_held, h_held, viol)
        k += 1
    if not skipped:
        return x, "optimal", (), ()
    status = f"cascade:{solver} skipped level {', '.join(map(str, skipped))}"
    if over:
        status += f" (over the budget from level {over[0]})"
    return x, status, tuple(skipped), over
