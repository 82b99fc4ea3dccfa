"""The closed-form contact wrench cone against its definition: four corner forces in
their friction pyramids, decided by a linear program."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from coex_ctrl.contacts import WRENCH_CONE_ROWS, FlatFootContact, wrench_cone

SOLE = FlatFootContact("sole")  # the controllers' sole: 0.25 m x 0.14 m, mu 0.7


def _corner_map(sole: FlatFootContact) -> np.ndarray:
    """(6, 12) map from the four corner forces (sole axes, stacked) to the wrench about
    the sole centre: ``f = Σ f_k``, ``τ = Σ c_k × f_k``."""
    G = np.zeros((6, 12))
    for k, c in enumerate(sole.corners):
        G[:3, 3 * k : 3 * k + 3] = np.eye(3)
        G[3:, 3 * k : 3 * k + 3] = [[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]]
    return G


def _pyramids(sole: FlatFootContact) -> np.ndarray:
    """(16, 12) rows ``P f <= 0``: each corner's ``|f_t| <= (mu / √2) f_z``."""
    m = sole.mu / np.sqrt(2.0)
    block = np.array([[1, 0, -m], [-1, 0, -m], [0, 1, -m], [0, -1, -m]])
    return np.kron(np.eye(4), block)


def _splits_into_corners(sole: FlatFootContact, w: np.ndarray) -> bool:
    """Whether four corner forces inside their pyramids exert ``w`` (an LP's answer)."""
    res = linprog(
        np.zeros(12),
        A_ub=_pyramids(sole),
        b_ub=np.zeros(16),
        A_eq=_corner_map(sole),
        b_eq=w,
        bounds=[(None, None)] * 12,
        method="highs",
    )
    return res.status == 0


def _random_wrenches(sole: FlatFootContact, rng: np.random.Generator, n: int) -> np.ndarray:
    """Wrenches around the cone's boundary: corner forces in their pyramids (some at its
    edges) mapped to wrenches, scaled about the cone's axis by 0.9 to 1.5."""
    G, m = _corner_map(sole), sole.mu / np.sqrt(2.0)
    out = np.empty((n, 6))
    for i in range(n):
        fz = rng.exponential(1.0, 4) * (rng.random(4) < 0.8)
        fz[rng.integers(4)] += 0.1  # never the apex
        ft = rng.uniform(-1, 1, (4, 2)) * m * fz[:, None]
        f = np.column_stack((ft, fz)).ravel()
        w = G @ f
        axis = np.array([0, 0, w[2], 0, 0, 0])
        out[i] = axis + rng.uniform(0.9, 1.5) * (w - axis)
    return out


def test_cone_holds_exactly_when_the_wrench_splits_into_corner_forces() -> None:
    """On 2000 wrenches near the cone's boundary, ``W w <= 0`` agrees with the corner LP
    (wrenches within 1e-9 of the boundary left out: either answer is right there)."""
    rng = np.random.default_rng(0)
    W = wrench_cone(SOLE.half_length, SOLE.half_width, SOLE.mu)
    inside = outside = 0
    for w in _random_wrenches(SOLE, rng, 2000):
        worst = np.max(W @ w) / np.linalg.norm(w)
        if abs(worst) < 1e-9:
            continue
        assert (worst < 0) == _splits_into_corners(SOLE, w), w
        inside += worst < 0
        outside += worst > 0
    assert inside > 500 and outside > 500  # both sides of the boundary were tried


@pytest.mark.parametrize("row", range(WRENCH_CONE_ROWS))
def test_every_row_of_the_cone_is_needed(row: int) -> None:
    """A wrench that meets the 15 other rows but not this one (the LP's farthest point
    past it, at unit normal force) cannot be split into corner forces: dropping the row
    would accept it."""
    W = wrench_cone(SOLE.half_length, SOLE.half_width, SOLE.mu)
    others = np.delete(W, row, axis=0)
    unit_normal = np.array([[0, 0, 1.0, 0, 0, 0]])
    res = linprog(
        -W[row], A_ub=others, b_ub=np.zeros(15), A_eq=unit_normal, b_eq=[1.0],
        bounds=[(-10, 10)] * 6, method="highs",
    )  # fmt: skip
    assert res.status == 0
    w = res.x
    assert W[row] @ w > 1e-3  # the row is violated, the others are not
    assert np.all(others @ w <= 1e-9)
    assert not _splits_into_corners(SOLE, w)


def test_wrench_constraints_bound_the_normal_force_by_the_ramp() -> None:
    """The 17th row is ``f_min <= f_z <= weight f_max``; the cone rows are ``<= 0``."""
    sole = FlatFootContact("sole", f_min=5.0, f_max=1000.0, weight=0.25)
    C, lower, upper = sole.wrench_constraints()
    assert C.shape == (WRENCH_CONE_ROWS + 1, 6)
    assert np.array_equal(C[-1], [0, 0, 1, 0, 0, 0])
    assert (lower[-1], upper[-1]) == (5.0, 250.0)
    assert np.all(upper[:-1] == 0.0) and np.all(np.isneginf(lower[:-1]))


def test_a_release_bounds_the_normal_force_by_the_ramp_times_its_load() -> None:
    """Removing a sole that carries 400 N bounds it by ``weight * 400`` all the way down
    (the few weights of ``f_max`` would not bind until the ramp's last ticks); adding it
    back lifts that bound; a removal without a load has only ``f_max``'s, and the bound
    never goes below ``f_min``."""
    sole = FlatFootContact("sole", f_min=5.0, f_max=3000.0, ramp_time=0.05)
    sole.ramp_to(0.0, load=400.0)
    for k in range(1, 50):
        sole.advance(0.001)
        sole.ramp_to(0.0, load=10.0)  # the phase machine asks again every tick
        _, lower, upper = sole.wrench_constraints()
        weight = 1.0 - k / 50
        assert sole.releasing and sole.weight == pytest.approx(weight)
        assert lower[-1] == 5.0
        assert upper[-1] == pytest.approx(max(400.0 * weight, 5.0))
    sole.ramp_to(1.0)
    sole.advance(0.001)
    assert not sole.releasing
    assert sole.wrench_constraints()[2][-1] == pytest.approx(3000.0 * sole.weight)
    sole.ramp_to(0.0)
    sole.advance(0.001)
    assert sole.wrench_constraints()[2][-1] == pytest.approx(3000.0 * sole.weight)
