"""The step adaptation's QP (Khadiv et al. 2020) against a brute-force solve, its bounds on
random DCM errors, and its answer to the plan's own DCM; the swing path's retarget."""

from __future__ import annotations

import numpy as np
import pytest

from coex_ctrl.gait import swing_trajectory
from coex_ctrl.gait.step_adaptation import StepBounds, StepWeights, adapt_step

OMEGA = float(np.sqrt(9.81 / 0.8))  # rad/s, a CoM 0.8 m above the soles
STANCE = np.array([0.0, -0.088])  # m: right stance sole
FOOTPRINT = np.array([0.193, 0.088])  # m: the plan's left footprint
ZMP = np.array([0.0, -0.048])  # m: the ZMP held on the stance sole, inset
BOUNDS = StepBounds(max_step=0.25, remaining_min=0.05, remaining_max=0.4)
WEIGHTS = StepWeights()


def _plan_offset(xi_ref: np.ndarray, remaining: float) -> np.ndarray:
    """The DCM offset the plan's own DCM leaves at its touchdown."""
    return ZMP + (xi_ref - ZMP) * np.exp(OMEGA * remaining) - FOOTPRINT


def _cost(u_x: float, tau: float, xi: np.ndarray, tau0: float, b0: np.ndarray) -> float:
    """The QP's cost with the pendulum's equality eliminated (b from u and τ)."""
    b = ZMP + (xi - ZMP) * tau - np.array([u_x, FOOTPRINT[1]])
    return (
        WEIGHTS.footprint * (u_x - FOOTPRINT[0]) ** 2
        + WEIGHTS.timing * (tau - tau0) ** 2
        + WEIGHTS.offset * float(np.sum((b - b0) ** 2))
    )


def _brute_force(xi: np.ndarray, tau0: float, b0: np.ndarray) -> tuple[float, float, float]:
    """The minimum over a fine grid of τ, with the best u_x for each τ in closed form (the
    cost is a convex quadratic in u_x, so the bounded minimiser is the clipped one)."""
    lo, hi = np.exp(OMEGA * BOUNDS.remaining_min), np.exp(OMEGA * BOUNDS.remaining_max)
    best = (np.inf, 0.0, 0.0)
    for tau in np.linspace(lo, hi, 20001):
        reach = ZMP[0] + (xi[0] - ZMP[0]) * tau - b0[0]  # u_x that zeroes the x offset error
        w_u, w_b = WEIGHTS.footprint, WEIGHTS.offset
        u = (w_u * FOOTPRINT[0] + w_b * reach) / (w_u + w_b)
        u = float(np.clip(u, STANCE[0] - BOUNDS.max_step, STANCE[0] + BOUNDS.max_step))
        c = _cost(u, tau, xi, tau0, b0)
        if c < best[0]:
            best = (c, u, tau)
    return best


def test_the_plans_own_dcm_gives_the_plan() -> None:
    xi_ref = np.array([0.06, -0.02])
    remaining = 0.2
    answer = adapt_step(
        xi_ref, ZMP, STANCE, FOOTPRINT, remaining, _plan_offset(xi_ref, remaining), OMEGA, BOUNDS
    )
    np.testing.assert_allclose(answer.footprint, FOOTPRINT, atol=1e-9)
    assert answer.remaining == pytest.approx(remaining, abs=1e-9)
    np.testing.assert_allclose(answer.offset, _plan_offset(xi_ref, remaining), atol=1e-9)
    assert answer.cost == pytest.approx(0.0, abs=1e-12)


def test_random_dcm_errors_keep_the_bounds_and_the_pendulum_and_match_a_brute_force() -> None:
    rng = np.random.default_rng(7)
    for _ in range(40):
        remaining = rng.uniform(0.08, 0.3)
        xi_ref = np.array([0.06, -0.02])
        b0 = _plan_offset(xi_ref, remaining)
        xi = xi_ref + rng.uniform(-0.15, 0.15, 2)
        answer = adapt_step(xi, ZMP, STANCE, FOOTPRINT, remaining, b0, OMEGA, BOUNDS)
        assert abs(answer.footprint[0] - STANCE[0]) <= BOUNDS.max_step + 1e-9
        assert answer.footprint[1] == FOOTPRINT[1]
        assert BOUNDS.remaining_min - 1e-9 <= answer.remaining <= BOUNDS.remaining_max + 1e-9
        tau = np.exp(OMEGA * answer.remaining)
        np.testing.assert_allclose(
            answer.footprint + answer.offset, ZMP + (xi - ZMP) * tau, atol=1e-8
        )
        tau0 = np.exp(OMEGA * remaining)
        cost, u_x, tau_b = _brute_force(xi, tau0, b0)
        assert answer.cost <= cost + 1e-9
        assert answer.cost == pytest.approx(cost, rel=1e-4, abs=1e-9)
        assert answer.cost == pytest.approx(_cost(answer.footprint[0], tau, xi, tau0, b0))


def test_a_forward_dcm_error_lands_further_and_a_sideways_one_retimes() -> None:
    """A DCM ahead of the plan's moves the footprint forward; one towards the swing side
    (left, the stance sole on the right) lands the foot earlier, its y the plan's."""
    xi_ref, remaining = np.array([0.06, -0.02]), 0.2
    b0 = _plan_offset(xi_ref, remaining)
    ahead = adapt_step(xi_ref + [0.05, 0.0], ZMP, STANCE, FOOTPRINT, remaining, b0, OMEGA, BOUNDS)
    assert ahead.footprint[0] > FOOTPRINT[0] + 0.02
    left = adapt_step(xi_ref + [0.0, 0.05], ZMP, STANCE, FOOTPRINT, remaining, b0, OMEGA, BOUNDS)
    assert left.remaining < remaining - 0.005
    assert left.footprint[1] == FOOTPRINT[1]


def test_bad_inputs_are_named() -> None:
    b0 = np.zeros(2)
    with pytest.raises(ValueError, match="xi"):
        adapt_step(np.array([np.nan, 0.0]), ZMP, STANCE, FOOTPRINT, 0.2, b0, OMEGA, BOUNDS)
    with pytest.raises(ValueError, match="omega"):
        adapt_step(np.zeros(2), ZMP, STANCE, FOOTPRINT, 0.2, b0, 0.0, BOUNDS)
    with pytest.raises(ValueError, match="remaining_min <= remaining_max"):
        StepBounds(0.25, 0.3, 0.2)
    with pytest.raises(ValueError, match="timing"):
        StepWeights(timing=0.0)


def test_a_retargeted_swing_is_continuous_and_lands_on_the_new_footprint() -> None:
    """Moved mid-swing, the path keeps its position at the move, ends at rest on the new
    footprint at the same time, and keeps its height path; two moves add up."""
    p0, p1 = np.array([0.0, 0.088, 0.0]), np.array([0.386, 0.088, 0.0])
    old = swing_trajectory(p0, p1, 0.0, 0.33, 0.025, 0.03, 0.04, 0.015)
    path = swing_trajectory(p0, p1, 0.0, 0.33, 0.025, 0.03, 0.04, 0.015)
    for t, x in ((0.1, 0.43), (0.2, 0.46)):
        before = path(t)[0]
        path.retarget(t, np.array([x, 0.088]))
        np.testing.assert_allclose(path(t)[0], before, atol=1e-12)
    end = path(0.3)
    np.testing.assert_allclose(end[0][:2], [0.46, 0.088], atol=1e-12)
    np.testing.assert_allclose(end[1][:2], 0.0, atol=1e-12)
    for t in np.linspace(0.0, 0.33, 34):
        assert path(t)[0][2] == pytest.approx(old(t)[0][2])
    with pytest.raises(ValueError, match="horizontal travel is over"):
        path.retarget(0.31, np.array([0.5, 0.088]))
