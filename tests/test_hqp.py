"""Accuracy and strictness of the hierarchical QP (:mod:`coex_ctrl.hqp`), every back-end.

The answers come from :mod:`hqp_reference` (independent of the code under test):

* equality-only hierarchies: :func:`hqp_reference.nullspace_reference`;
* hierarchies with inequalities: :func:`hqp_reference.cascade_reference` (a certified
  cascade of QPs in the full space), on the instances the well-posedness filter keeps
  (:func:`hqp_reference.is_well_posed`: the reference's residuals move by less than 1e-7,
  relative, when every right-hand side moves by 1e-9).

Instances (fixed seeds): ``N_EQUALITY`` equality-only and ``N_INEQUALITY`` general random
hierarchies of 3 to 5 levels (6 to 15 variables) and a final ``x = 0`` level; the
strictness test uses the first ``N_STRICT`` general ones; ``N_WBC`` hierarchies shaped like
the whole-body controller's (:func:`hqp_reference.wbc_hierarchy`, 40 variables) are drawn
too. Every back-end runs on every instance (the OSQP cascade too: it is fast enough here).
Residuals are compared per level, equality and inequality, as ``|r - r_ref| / (1 + |r_ref|)``.

The back-ends run in a forked worker with a time limit per solve (``TIMEOUT``), so one that
hangs fails its test instead of stalling the suite; a timed-out solve counts as wrong.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator

import numpy as np
import pytest
import qpsolvers
from hqp_reference import (
    Guarded,
    Instance,
    InstanceSet,
    cascade_reference,
    is_well_posed,
    level_parts,
    level_residuals,
    n_variables,
    random_level,
    relative_difference,
    wbc_hierarchy,
    well_posed_hierarchies,
)

from coex_ctrl import hqp
from coex_ctrl.hqp import Level

SEED = 20240917
N_EQUALITY = 100
N_INEQUALITY = 100
N_STRICT = 50
N_WBC = 8
ACCURACY = 1e-6  # relative residual agreement with the references
STRICTNESS = 1e-8  # relative change of a higher level's residual a lower level may cause
MAX_REJECTED = 0.2  # largest share of random instances the filter may reject
TIMEOUT = 3.0  # s per solve; a well-posed instance here takes well under 0.1 s
BACKENDS = hqp.SOLVERS

# Known shortcomings, measured and kept visible: each combination below fails today, and
# strict xfail makes the suite say so the day it passes.
_FIRST_ORDER = (
    "first-order solver: accurate to about its 1e-9 tolerance plus the 1e-8 margin its "
    "held rows get, so not strict to 1e-8, and it reports some degenerate levels "
    "(held rows active, no freedom left) as failed"
)
KNOWN = {
    ("test_status_is_optimal_on_well_posed_hierarchies", "cascade:osqp"): _FIRST_ORDER,
    ("test_status_is_optimal_on_well_posed_hierarchies", "cascade:proxqp"): _FIRST_ORDER,
    ("test_residuals_match_cascade_reference", "cascade:proxqp"): _FIRST_ORDER,
    ("test_wbc_sized_hierarchies", "cascade:osqp"): _FIRST_ORDER,
    ("test_wbc_sized_hierarchies", "cascade:proxqp"): _FIRST_ORDER,
    ("test_adding_or_removing", "cascade:osqp"): _FIRST_ORDER,
    ("test_adding_or_removing", "cascade:proxqp"): _FIRST_ORDER,
    ("test_lower_level_cannot_push", "cascade:osqp"): _FIRST_ORDER,
    ("test_lower_level_cannot_push", "cascade:proxqp"): _FIRST_ORDER,
    ("test_multiplying_a_row_by_10", "cascade:proxqp"): _FIRST_ORDER,
    ("test_adding_or_removing", "daqp"): (
        "native DAQP: on some machines of the same kind, with the same pinned versions, one "
        "random instance's level-2 inequality violation moves from 1.4e-10 to 3.1e-8 when a "
        "lower level is added (its soft rows are held to about 3e-8 there, not 1e-8)"
    ),
}
# Of those, the ones whose outcome depends on the machine's floating-point path (they pass
# on some machines and fail on others, same versions): xfail, but not strict.
MACHINE_DEPENDENT = {
    ("test_status_is_optimal_on_well_posed_hierarchies", "cascade:osqp"),
    ("test_adding_or_removing", "daqp"),
}


def backends(test: str, extra: tuple[str, ...] = ()) -> list:
    """The back-ends to run ``test`` on, the KNOWN failures marked xfail (strict unless
    MACHINE_DEPENDENT)."""
    params = []
    for backend in (*BACKENDS, *extra):
        known = [key for key in KNOWN if test.startswith(key[0]) and backend == key[1]]
        marks = [
            pytest.mark.xfail(strict=key not in MACHINE_DEPENDENT, reason=KNOWN[key])
            for key in known[:1]
        ]
        params.append(pytest.param(backend, marks=marks, id=backend))
    return params


I2, I3 = np.eye(2), np.eye(3)
INF = np.inf

Outcome = tuple[str, np.ndarray]  # (status, residuals (levels, 2)); NaN residuals on failure


# ------------------------------------------------------------------ fixtures and helpers


@pytest.fixture(scope="module")
def guard() -> Iterator[Guarded]:
    """``hqp.solve`` in a worker process, with ``TIMEOUT``, every back-end warmed up."""
    levels = [Level(C=np.eye(2), lower=[1.0, -INF], upper=[2.0, 0.0]), Level(np.eye(2), [0.0, 3.0])]
    with Guarded(hqp.solve, TIMEOUT, [(levels, backend) for backend in BACKENDS]) as g:
        yield g


@pytest.fixture(scope="module")
def equality_set() -> InstanceSet:
    return well_posed_hierarchies(SEED, N_EQUALITY, equality_only=True)


@pytest.fixture(scope="module")
def inequality_set() -> InstanceSet:
    return well_posed_hierarchies(SEED + 1, N_INEQUALITY)


_OUTCOMES: dict[tuple[int, str], list[Outcome]] = {}


def _outcome(guard: Guarded, levels: list[Level], backend: str) -> Outcome:
    """Status and per-level residuals of one guarded solve."""
    kind, result = guard(levels, backend)
    if kind != "ok":
        return f"{kind}: {result}", np.full((len(levels), 2), np.nan)
    return result.status, np.array([[r.equality, r.inequality] for r in result.residuals])


def _outcomes(guard: Guarded, instances: InstanceSet, backend: str) -> list[Outcome]:
    """Every instance of a set solved by a back-end (cached: the tests share them)."""
    key = (id(instances), backend)
    if key not in _OUTCOMES:
        _OUTCOMES[key] = [_outcome(guard, i.levels, backend) for i in instances.instances]
    return _OUTCOMES[key]


def _worst(instances: list[Instance], outcomes: list[Outcome]) -> tuple[np.ndarray, str]:
    """Per-instance worst relative error, and a description of the five worst."""
    pairs = zip(instances, outcomes, strict=True)
    errors = np.array([relative_difference(res, i.reference).max() for i, (_, res) in pairs])
    lines = []
    for j in np.argsort(errors)[::-1][:5]:
        if errors[j] <= ACCURACY:
            break
        d = relative_difference(outcomes[j][1], instances[j].reference)
        k, kind = np.unravel_index(np.argmax(d), d.shape)
        lines.append(
            f"instance {j} (n={instances[j].n}): {errors[j]:.2e} at level {k} "
            f"{('equality', 'inequality')[kind]}, status {outcomes[j][0]!r}"
        )
    return errors, "\n".join(lines)


def _run(levels: list[Level], backend: str) -> tuple[np.ndarray, np.ndarray, str]:
    """``(x, residuals, status)`` from a back-end, in process, or from the reference."""
    if backend == "reference":
        x = cascade_reference(levels, n_variables(levels))
        return x, level_residuals(levels, x), "optimal"
    result = hqp.solve(levels, backend)
    residuals = np.array([[r.equality, r.inequality] for r in result.residuals])
    return result.x, residuals, result.status


def _with_scaled_row(level: Level, rng: np.random.Generator, factor: float) -> Level:
    """The level with one random row (equality or inequality) multiplied by ``factor``."""
    A = None if level.A is None else np.array(level.A, dtype=float)
    b = None if level.b is None else np.array(level.b, dtype=float)
    C = None if level.C is None else np.array(level.C, dtype=float)
    lower = None if level.lower is None else np.array(level.lower, dtype=float)
    upper = None if level.upper is None else np.array(level.upper, dtype=float)
    if A is not None and (C is None or rng.random() < 0.5):
        i = int(rng.integers(len(b)))
        A[i], b[i] = factor * A[i], factor * b[i]
    elif C is not None:
        i = int(rng.integers(len(C)))
        C[i] *= factor
        if lower is not None:
            lower[i] *= factor
        if upper is not None:
            upper[i] *= factor
    return Level(A, b, C, lower, upper, name=level.name)


# ------------------------------------------------------------------ the references themselves


def test_references_agree_on_equality_only_hierarchies(equality_set: InstanceSet) -> None:
    """The certified full-space cascade reproduces the null-space reference to 1e-9."""
    for inst in equality_set.instances:
        x = cascade_reference(inst.levels, inst.n)
        err = relative_difference(level_residuals(inst.levels, x), inst.reference).max()
        assert err < 1e-9, f"references disagree by {err:.2e}"


def test_well_posedness_filter_rejects_at_most_20_percent(
    equality_set: InstanceSet, inequality_set: InstanceSet, capsys: pytest.CaptureFixture[str]
) -> None:
    """Both random sets are complete and the filter rejected at most 20 % of the draws."""
    with capsys.disabled():
        for name, s in (("equality-only", equality_set), ("with inequalities", inequality_set)):
            print(
                f"\n[hqp] {name}: kept {len(s.instances)} of {s.drawn} random hierarchies, "
                f"rejected {s.rejected} ({100 * s.rejected_rate:.1f} %)"
            )
    assert len(equality_set.instances) == N_EQUALITY
    assert len(inequality_set.instances) == N_INEQUALITY
    assert equality_set.rejected_rate <= MAX_REJECTED
    assert inequality_set.rejected_rate <= MAX_REJECTED


def test_well_posedness_filter_rejects_a_level_hanging_on_nearly_parallel_rows() -> None:
    """Rows at angle 2e-8 on two levels fix x2 = (b0 - b1) / 2e-8: rejected; at angle 1, kept."""
    rng = np.random.default_rng(SEED)

    def hierarchy(eps: float) -> list[Level]:
        return [
            Level(np.array([[1.0, eps]]), [0.0]),
            Level(np.array([[1.0, -eps]]), [0.0]),
            Level(np.array([[0.0, 1.0]]), [0.0]),
            Level(I2, np.zeros(2)),
        ]

    assert not is_well_posed(hierarchy(1e-8), cascade_reference, rng)[0]
    assert is_well_posed(hierarchy(1.0), cascade_reference, rng)[0]


# ------------------------------------------------------------------ accuracy, every back-end


@pytest.mark.parametrize("backend", backends("test_equality_residuals_match_nullspace_reference"))
def test_equality_residuals_match_nullspace_reference(
    backend: str, guard: Guarded, equality_set: InstanceSet
) -> None:
    """On 100 equality-only hierarchies every level's residual is the reference's to 1e-6."""
    outcomes = _outcomes(guard, equality_set, backend)
    errors, worst = _worst(equality_set.instances, outcomes)
    bad = int(np.sum(errors > ACCURACY))
    assert bad == 0, f"{backend}: {bad} of {len(errors)} instances off by > {ACCURACY}:\n{worst}"


@pytest.mark.parametrize("backend", backends("test_status_is_optimal_on_well_posed_hierarchies"))
def test_status_is_optimal_on_well_posed_hierarchies(
    backend: str, guard: Guarded, inequality_set: InstanceSet
) -> None:
    """On 100 well-posed hierarchies with inequalities every solve reports "optimal"."""
    outcomes = _outcomes(guard, inequality_set, backend)
    failed = [(j, status) for j, (status, _) in enumerate(outcomes) if status != "optimal"]
    assert not failed, f"{backend}: {len(failed)} of {len(outcomes)} not optimal: {failed[:5]}"


@pytest.mark.parametrize("backend", backends("test_residuals_match_cascade_reference"))
def test_residuals_match_cascade_reference(
    backend: str, guard: Guarded, inequality_set: InstanceSet
) -> None:
    """On 100 well-posed hierarchies with inequalities every level's equality and inequality
    residual is the certified reference's to 1e-6."""
    outcomes = _outcomes(guard, inequality_set, backend)
    errors, worst = _worst(inequality_set.instances, outcomes)
    bad = int(np.sum(errors > ACCURACY))
    assert bad == 0, f"{backend}: {bad} of {len(errors)} instances off by > {ACCURACY}:\n{worst}"


@pytest.fixture(scope="module")
def wbc_set() -> list[Instance]:
    """``N_WBC`` whole-body-control sized hierarchies (40 variables) the filter keeps."""
    rng = np.random.default_rng(SEED + 4)
    kept = []
    for _ in range(N_WBC):
        levels = wbc_hierarchy(rng)
        ok, ref = is_well_posed(levels, cascade_reference, rng)
        if ok and ref is not None:
            kept.append(Instance(levels, n_variables(levels), ref))
    return kept


@pytest.mark.parametrize(
    "backend", backends("test_wbc_sized_hierarchies_are_optimal_and_match_cascade_reference")
)
def test_wbc_sized_hierarchies_are_optimal_and_match_cascade_reference(
    backend: str, guard: Guarded, wbc_set: list[Instance]
) -> None:
    """On whole-body-control sized hierarchies (40 variables, 60 inequality rows at the top,
    feet that may unload: degenerate vertices) every solve is "optimal" and every level's
    residuals are the reference's to 1e-6."""
    assert len(wbc_set) >= N_WBC // 2, f"the filter kept only {len(wbc_set)} of {N_WBC}"
    outcomes = [_outcome(guard, inst.levels, backend) for inst in wbc_set]
    errors, worst = _worst(wbc_set, outcomes)
    failed = [(j, status) for j, (status, _) in enumerate(outcomes) if status != "optimal"]
    bad = int(np.sum(errors > ACCURACY))
    assert bad == 0 and not failed, (
        f"{backend}: {bad} of {len(errors)} off by > {ACCURACY}, not optimal: {failed}\n{worst}"
    )


# ------------------------------------------------------------------ strictness


@pytest.mark.parametrize(
    "backend", backends("test_adding_or_removing_the_lowest_level_never_changes_a_higher_level")
)
def test_adding_or_removing_the_lowest_level_never_changes_a_higher_level(
    backend: str, guard: Guarded, inequality_set: InstanceSet
) -> None:
    """On 50 hierarchies H (the random levels, without the final x = 0): H + [x = 0] vs H,
    H + [random] vs H, H + [x = 0, random] vs H + [x = 0], and H vs H minus its lowest
    level agree on every level they share to 1e-8 (relative)."""
    rng = np.random.default_rng(SEED + 2)
    worst: list[tuple[float, str]] = []
    for j, inst in enumerate(inequality_set.instances[:N_STRICT]):
        H, regularisation = inst.levels[:-1], inst.levels[-1]
        extra = random_level(rng, inst.n)
        pairs = {
            "H + [x = 0] vs H": (H + [regularisation], H),
            "H + [random] vs H": (H + [extra], H),
            "H + [x = 0, random] vs H + [x = 0]": (H + [regularisation, extra], inst.levels),
            "H vs H minus its lowest level": (H, H[:-1]),
        }
        for name, (longer, shorter) in pairs.items():
            status_long, long = _outcome(guard, longer, backend)
            status_short, short = _outcome(guard, shorter, backend)
            change = relative_difference(long[: len(shorter)], short).max()
            if change > STRICTNESS:
                d = relative_difference(long[: len(shorter)], short)
                k, kind = np.unravel_index(np.argmax(d), d.shape)
                worst.append(
                    (
                        change,
                        f"instance {j}, {name}: level {k} {('equality', 'inequality')[kind]} "
                        f"{short[k, kind]:.12g} -> {long[k, kind]:.12g} ({change:.1e}; "
                        f"status {status_short!r} / {status_long!r})",
                    )
                )
    worst.sort(reverse=True)
    listing = "\n".join(text for _, text in worst[:8])
    assert not worst, f"{backend}: {len(worst)} level changes > {STRICTNESS}:\n{listing}"


# ------------------------------------------------------------------ hand-made known answers


@pytest.mark.parametrize(
    "backend", backends("test_conflicting_equality_levels_keep_the_higher_one", ("reference",))
)
def test_conflicting_equality_levels_keep_the_higher_one(backend: str) -> None:
    """x1 = 1 above x1 = 3, x2 = 2: x = (1, 2); the lower level's residual is 2."""
    levels = [Level(I2[:1], [1.0]), Level(I2, [3.0, 2.0])]
    x, res, status = _run(levels, backend)
    assert status == "optimal"
    np.testing.assert_allclose(x, [1.0, 2.0], atol=1e-7)
    np.testing.assert_allclose(res, [[0.0, 0.0], [2.0, 0.0]], atol=1e-7)


@pytest.mark.parametrize(
    "backend",
    backends(
        "test_infeasible_inequality_pair_is_violated_least_squares_and_held_below", ("reference",)
    ),
)
def test_infeasible_inequality_pair_is_violated_least_squares_and_held_below(
    backend: str,
) -> None:
    """x1 <= 0 with 2 x1 >= 4 (distance 2 apart): x1 = 1, each row violated by distance 1
    (2 in the second row's units); x1 = 5 below cannot move it, x2 = 7 is met."""
    levels = [
        Level(C=np.array([[1.0, 0.0], [2.0, 0.0]]), lower=[-INF, 4.0], upper=[0.0, INF]),
        Level(I2[:1], [5.0]),
        Level(I2[1:], [7.0]),
    ]
    x, res, status = _run(levels, backend)
    assert status == "optimal"
    np.testing.assert_allclose(x, [1.0, 7.0], atol=1e-7)
    np.testing.assert_allclose(res, [[0.0, 2.0], [4.0, 0.0], [0.0, 0.0]], atol=1e-7)


@pytest.mark.parametrize(
    "backend", backends("test_lower_level_cannot_push_through_a_higher_inequality", ("reference",))
)
def test_lower_level_cannot_push_through_a_higher_inequality(backend: str) -> None:
    """x1 + x2 <= 1 above x = (2, 2): x = (0.5, 0.5); the inequality holds to 1e-8."""
    levels = [Level(C=np.array([[1.0, 1.0]]), upper=[1.0]), Level(I2, [2.0, 2.0])]
    x, res, status = _run(levels, backend)
    assert status == "optimal"
    np.testing.assert_allclose(x, [0.5, 0.5], atol=1e-7)
    assert res[0, 1] <= STRICTNESS, f"higher inequality violated by {res[0, 1]:.2e}"
    np.testing.assert_allclose(res[1, 0], 1.5 * np.sqrt(2.0), atol=1e-7)


@pytest.mark.parametrize(
    "backend",
    backends(
        "test_an_inequality_fixed_by_higher_rows_leaves_the_lower_levels_their_freedom",
        ("reference",),
    ),
)
def test_an_inequality_fixed_by_higher_rows_leaves_the_lower_levels_their_freedom(
    backend: str,
) -> None:
    """c x >= 2 with c the row of the level above (so c x = 0 is fixed): violated by
    2 / ‖c‖, constant; x2 - x1 - 2 x3 = -2 beside it and x1 = 0 below are both met:
    x = (0, -1, 0.5). (DAQP's hierarchy counts the violated row as a used-up degree of
    freedom and stops before x1 = 0.)"""
    c = np.array([[-1.0, 1.0, 2.0]])
    levels = [
        Level(c, [0.0]),
        Level(np.array([[-1.0, 1.0, -2.0]]), [-2.0], C=c, lower=[2.0], upper=[INF]),
        Level(I3[:1], [0.0]),
    ]
    x, res, status = _run(levels, backend)
    assert status == "optimal"
    np.testing.assert_allclose(x, [0.0, -1.0, 0.5], atol=1e-7)
    np.testing.assert_allclose(res, [[0.0, 0.0], [0.0, 2.0], [0.0, 0.0]], atol=1e-7)


@pytest.mark.parametrize(
    "backend",
    backends("test_rows_at_one_level_are_weighted_by_distance_not_by_scale", ("reference",)),
)
def test_rows_at_one_level_are_weighted_by_distance_not_by_scale(backend: str) -> None:
    """10 x1 = 10 and x1 = 0 at one level: unit rows, so x1 = 0.5 (not 100/101)."""
    levels = [Level(np.array([[10.0, 0.0], [1.0, 0.0]]), [10.0, 0.0]), Level(I2, [0.0, 0.0])]
    x, res, _ = _run(levels, backend)
    np.testing.assert_allclose(x, [0.5, 0.0], atol=1e-7)
    np.testing.assert_allclose(res[0, 0], np.hypot(5.0, 0.5), atol=1e-7)


@pytest.mark.parametrize("backend", backends("test_multiplying_a_row_by_10_changes_nothing"))
def test_multiplying_a_row_by_10_changes_nothing(
    backend: str, guard: Guarded, inequality_set: InstanceSet
) -> None:
    """On 20 well-posed hierarchies, one row of every level times 10 leaves x unchanged."""
    rng = np.random.default_rng(SEED + 3)
    for j, inst in enumerate(inequality_set.instances[:20]):
        scaled = [_with_scaled_row(level, rng, 10.0) for level in inst.levels]
        kind, plain = guard(inst.levels, backend)
        kind_scaled, with_scaled = guard(scaled, backend)
        assert kind == kind_scaled == "ok", f"instance {j}: {plain} / {with_scaled}"
        np.testing.assert_allclose(
            with_scaled.x, plain.x, rtol=1e-6, atol=1e-6, err_msg=f"instance {j}"
        )


@pytest.mark.parametrize("backend", backends("test_levels_with_zero_rows_change_nothing"))
def test_levels_with_zero_rows_change_nothing(backend: str) -> None:
    """Empty levels (nothing, 0 x n A, 0 x n C) between others: same x, zero residuals."""
    levels = [Level(I3[:1], [1.0]), Level(C=I3[1:2], upper=[-1.0]), Level(I3, [3.0, 3.0, 3.0])]
    empty = [Level(), Level(A=np.zeros((0, 3)), b=np.zeros(0)), Level(C=np.zeros((0, 3)))]
    plain = hqp.solve(levels, backend)
    padded = hqp.solve([levels[0], *empty, *levels[1:], empty[0]], backend)
    assert plain.ok and padded.ok
    np.testing.assert_allclose(padded.x, plain.x, atol=1e-9)
    np.testing.assert_allclose(plain.x, [1.0, -1.0, 3.0], atol=1e-7)
    for k in (1, 2, 3, 6):
        assert padded.residuals[k] == hqp.LevelResidual(0.0, 0.0)


@pytest.mark.parametrize("backend", backends("test_a_zero_row_counts_as_a_constant_residual"))
def test_a_zero_row_counts_as_a_constant_residual(backend: str) -> None:
    """0 x = 1 (equality) and 1 <= 0 x <= 2 leave x alone and report residual 1."""
    levels = [
        Level(np.zeros((1, 2)), [1.0], C=np.zeros((1, 2)), lower=[1.0], upper=[2.0]),
        Level(I2, [3.0, 3.0]),
    ]
    result = hqp.solve(levels, backend)
    assert result.ok
    np.testing.assert_allclose(result.x, [3.0, 3.0], atol=1e-7)
    assert result.residuals[0] == hqp.LevelResidual(1.0, 1.0)


BAD_INPUTS = {
    "A rows != b entries": lambda: [Level(np.ones((2, 2)), np.ones(3))],
    "A without b": lambda: [Level(A=np.ones((1, 2)))],
    "A not a matrix": lambda: [Level(np.ones(2), np.ones(2))],
    "C not a matrix": lambda: [Level(C=np.ones(2), upper=np.ones(2))],
    "C rows != lower entries": lambda: [Level(C=np.ones((2, 2)), lower=np.ones(3))],
    "C rows != upper entries": lambda: [Level(C=np.ones((2, 2)), upper=np.ones(1))],
    "bounds without C": lambda: [Level(lower=np.ones(2))],
    "columns differ between levels": lambda: [Level(I2, np.ones(2)), Level(I3, np.ones(3))],
    "columns differ within a level": lambda: [
        Level(I2, np.ones(2), C=np.ones((1, 3)), upper=[1.0])
    ],
    "no levels": lambda: [],
    "no matrix at all": lambda: [Level(), Level()],
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_malformed_input_raises_value_error(case: str) -> None:
    """Mismatched shapes and hierarchies without variables raise ValueError, every back-end."""
    for backend in BACKENDS:
        with pytest.raises(ValueError):
            hqp.solve(BAD_INPUTS[case](), backend)


def test_unknown_solver_raises_value_error() -> None:
    """A back-end name outside SOLVERS raises ValueError."""
    with pytest.raises(ValueError, match="unknown solver"):
        hqp.solve([Level(I2, np.ones(2))], "cascade:gurobi")


def _stack(levels: list[Level]) -> tuple[tuple, tuple, np.ndarray]:
    """``levels`` as :func:`hqp.solve_stacked` takes them, written out independently of
    the solver's own stacking: rows, their lengths, dampings."""
    n = n_variables(levels)
    parts = [level_parts(level, n) for level in levels]
    A, b, C, lower, upper = (np.concatenate([p[i] for p in parts]) for i in range(5))
    A, C = A.reshape(-1, n), C.reshape(-1, n)
    a_rows = np.cumsum([0] + [len(p[1]) for p in parts])
    c_rows = np.cumsum([0] + [len(p[3]) for p in parts])
    norms = (np.linalg.norm(A, axis=1), np.linalg.norm(C, axis=1))
    dampings = np.array([level.damping for level in levels])
    return (A, b, C, lower, upper, a_rows, c_rows), norms, dampings


@pytest.mark.parametrize("backend", ["cascade:daqp", "daqp"])
def test_stacked_rows_solve_as_the_levels_do(inequality_set: InstanceSet, backend: str) -> None:
    """:func:`hqp.solve_stacked` on the levels' rows stacked by hand gives :func:`hqp.solve`'s
    solution, status and residuals bit for bit, on every random hierarchy."""
    for instance in inequality_set.instances:
        expected = hqp.solve(instance.levels, backend)
        result = hqp.solve_stacked(*_stack(instance.levels), backend)
        np.testing.assert_array_equal(result.x, expected.x)
        assert result.status == expected.status
        assert result.residuals == expected.residuals


STACK_ERRORS = {
    "offsets past the rows": (lambda s: (s[0], s[1], s[2], s[3], s[4], s[5] + 1, s[6]), "offsets"),
    "a bound missing": (lambda s: (s[0], s[1], s[2], s[3], s[4][:-1], s[5], s[6]), "one per row"),
    "columns differ": (lambda s: (s[0][:, :-1], *s[1:]), "same columns"),
    "levels disagree": (lambda s: (*s[:5], s[5], s[6][:-1]), r"levels \+ 1"),
    "a NaN row": (lambda s: (s[0] * np.nan, *s[1:]), "level 0: A, b and C must be finite"),
}


@pytest.mark.parametrize("case", sorted(STACK_ERRORS))
def test_malformed_stacked_rows_raise_value_error(case: str) -> None:
    """Stacked rows whose offsets, bounds, columns or values do not fit raise ValueError
    saying what was expected."""
    levels = [Level(I2, [1.0, 2.0], C=np.ones((1, 2)), upper=[1.0]), Level(I2, [0.0, 0.0])]
    stacked, norms, dampings = _stack(levels)
    change, message = STACK_ERRORS[case]
    with pytest.raises(ValueError, match=message):
        hqp.solve_stacked(change(stacked), norms, dampings)


# A hierarchy the cascade cannot solve by least squares alone (the step breaks x1 + x2 <= 1).
PUSHED = [Level(C=np.array([[1.0, 1.0]]), upper=[1.0]), Level(I2, [2.0, 2.0])]


@pytest.mark.parametrize(
    "backend", backends("test_failed_solve_returns_a_status_instead_of_raising")
)
@pytest.mark.parametrize("failure", ["not found", "SolverError"])
def test_failed_solve_returns_a_status_instead_of_raising(
    backend: str, failure: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A solver that finds nothing, or raises SolverError: status != "optimal", no raise."""

    def no_solution(problem: qpsolvers.Problem, *args: object, **kwargs: object):
        if failure == "SolverError":
            raise qpsolvers.SolverError("injected failure")
        solution = qpsolvers.Solution(problem)
        solution.found = False
        return solution

    def daqp_fails(*args: object, **kwargs: object):
        if failure == "SolverError":
            raise qpsolvers.SolverError("injected failure")
        return np.zeros(2), 0.0, -1, {}

    monkeypatch.setattr(qpsolvers, "solve_problem", no_solution)
    monkeypatch.setattr(hqp.daqp, "solve", daqp_fails)
    result = hqp.solve(PUSHED, backend)
    assert result.status != "optimal"
    assert not result.ok
    assert len(result.residuals) == len(PUSHED)


@pytest.mark.parametrize("backend", backends("test_non_finite_input_is_never_reported_optimal"))
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_input_is_never_reported_optimal(backend: str, bad: float) -> None:
    """b = NaN or inf: ValueError, or a status other than "optimal" (never a NaN "optimum")."""
    levels = [Level(I2[:1], [bad]), Level(I2, [1.0, 1.0])]
    try:
        result = hqp.solve(levels, backend)
    except ValueError:
        return
    assert result.status != "optimal" or np.all(np.isfinite(result.x)), (
        f"{backend}: status 'optimal' with x = {result.x}"
    )


def test_cascade_skips_a_level_its_qp_calls_infeasible(monkeypatch: pytest.MonkeyPatch) -> None:
    """A lower level's QP reported infeasible is left out; the levels above and below
    are still met, and the result is flagged usable but not optimal."""
    levels = [
        Level(C=np.array([[1.0, 0.0, 0.0]]), upper=[1.0]),  # x0 <= 1
        Level(np.array([[1.0, 0.0, 0.0]]), [2.0]),  # x0 = 2: QP (breaks level 0)
        Level(np.array([[0.0, 1.0, 0.0]]), [3.0]),  # x1 = 3: least squares
    ]
    monkeypatch.setattr(hqp, "_qp", lambda *args, **kwargs: None)
    result = hqp.solve(levels, "cascade:daqp")
    assert result.status == "cascade:daqp skipped level 1"
    assert result.usable and not result.ok
    np.testing.assert_allclose(result.x, [0.0, 3.0, 0.0], atol=1e-12)
    native = [Level(C=np.array([[1.0, 0.0, 0.0]]), lower=[1.0], upper=[2.0])] * 2
    assert hqp.solve(native, "daqp").ok  # native DAQP, untouched by the patch


def test_cascade_meets_a_feasible_single_support_physics_level() -> None:
    """Level 0 of a walking tick (wearer 2, left single support, the stance sole's inner
    edge loaded; tests/data/single_support_physics.npz): an LP (HiGHS) finds it feasible,
    so the cascade must meet its equalities exactly. With four proximal iterations it
    left a residual of 5e-6 and the levels below failed."""
    from pathlib import Path

    from scipy.optimize import linprog

    data = np.load(Path(__file__).parent / "data" / "single_support_physics.npz")
    A, b, C, lower, upper = (data[k] for k in ("A", "b", "C", "lower", "upper"))
    hi, lo = np.isfinite(upper), np.isfinite(lower)
    lp = linprog(
        np.zeros(A.shape[1]),
        A_ub=np.vstack((C[hi], -C[lo])),
        b_ub=np.concatenate((upper[hi], -lower[lo])),
        A_eq=A,
        b_eq=b,
        bounds=[(None, None)] * A.shape[1],
        method="highs",
    )
    assert lp.status == 0
    result = hqp.solve([Level(A, b, C, lower, upper)], "cascade:daqp")
    assert result.ok
    assert result.residuals[0].equality < 1e-9
    assert result.residuals[0].inequality < 1e-8


def _counting_qps(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Patch the cascade's QP call to record each QP's number of variables."""
    sizes: list[int] = []
    solve_qp = hqp._qp

    def counted(P, q, G, h, solver):
        sizes.append(len(q))
        return solve_qp(P, q, G, h, solver)

    monkeypatch.setattr(hqp, "_qp", counted)
    return sizes


def test_a_level_whose_inequalities_can_hold_costs_no_qp_of_its_own(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """x0 + x1 = 1 with x0 <= 0.2 above x = (1, 1, 1): the least-squares step (0.5, 0.5)
    breaks x0 <= 0.2, but the row can hold on x0 + x1 = 1, so level 0 is assumed met and
    the only QP is level 1's, in the 2 variables level 0 leaves (no violation variable):
    x = (0.2, 0.8, 1)."""
    sizes = _counting_qps(monkeypatch)
    levels = [
        Level(np.array([[1.0, 1.0, 0.0]]), [1.0], C=np.array([[1.0, 0.0, 0.0]]), upper=[0.2]),
        Level(np.eye(3), [1.0, 1.0, 1.0]),
    ]
    result = hqp.solve(levels, "cascade:daqp")
    assert result.ok
    np.testing.assert_allclose(result.x, [0.2, 0.8, 1.0], atol=1e-7)
    assert sizes == [2]


def test_a_level_assumed_met_whose_rows_cannot_hold_is_solved_after_all(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """x0 = 1 with x0 >= 2 (1 apart): assumed met, level 1's QP holding x0 >= 2 on x0 = 1
    is infeasible, and the cascade goes back to solve level 0's QP, which splits the
    distance (x0 = 1.5, the equality's residual and the violation both 0.5); x1 = 3
    below."""
    sizes = _counting_qps(monkeypatch)
    levels = [
        Level(np.array([[1.0, 0.0]]), [1.0], C=np.array([[1.0, 0.0]]), lower=[2.0]),
        Level(np.array([[1.0, 1.0]]), [10.0]),
    ]
    result = hqp.solve(levels, "cascade:daqp")
    assert result.ok
    np.testing.assert_allclose(result.x, [1.5, 8.5], atol=1e-7)
    np.testing.assert_allclose(result.residuals[0].equality, 0.5, atol=1e-7)
    np.testing.assert_allclose(result.residuals[0].inequality, 0.5, atol=1e-7)
    # Level 1's QP in x1 (infeasible, and with both retry margins), then level 0's in
    # (x0, x1, its row's violation); level 1's least-squares step then holds.
    assert sizes == [1, 1, 1, 3]


_ONE_SIGNATURE = """
import numpy as np
from coex_ctrl import hqp
from coex_ctrl.hqp import Level, cascade
levels = [
    Level(A=[[1.0, 0.0, 0.0, 0.0]], b=[1.0]),  # no inequality: fixed in the compiled run
    Level(A=np.eye(4), b=np.zeros(4), C=[[0.0, 1.0, 0.0, 0.0]], lower=[1.0]),  # its own QP
    Level(A=[[0.0, 0.0, 1.0, 1.0]], b=[5.0]),
]
assert hqp.solve(levels, "cascade:daqp").ok
print(len(cascade._fix_level.signatures), [str(s) for s in cascade._fix_level.signatures])
"""


def test_the_cascade_and_its_compiled_levels_share_one_fix_level_signature(tmp_path) -> None:
    """The compiled run of levels and the Python cascade around it call ``_fix_level``
    with the same argument types, so a run compiles it once, not a second time at the
    first tick that takes the other path (a stall of seconds in a 1 kHz loop). Compiled
    afresh in a subprocess (an empty numba cache): a cached caller does not show which
    signatures it would compile."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    run = subprocess.run(
        [sys.executable, "-c", _ONE_SIGNATURE], env=env, capture_output=True, text=True, check=True
    )
    assert run.stdout.split()[0] == "1", run.stdout
