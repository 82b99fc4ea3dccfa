"""Step timing and location adaptation: where and when the swing foot lands, from the DCM.

After Khadiv, Herzog, Moosavian and Righetti, "Walking control based on step timing
adaptation", IEEE T-RO 36(3), 2020 (Sec. III), on the linear inverted pendulum. With the
ZMP held at ``p`` through the rest of the single support, the divergent component of
motion ``ξ = c + ċ / ω`` runs away from it as ``ξ̇ = ω (ξ - p)``, so that ``Δ`` later

    ξ(t + Δ) = p + (ξ(t) - p) τ,        τ = exp(ω Δ).

The swing foot lands at ``u``, leaving the DCM offset ``b = ξ(t + Δ) - u`` for the next
step to start from. One small QP, every tick, chooses ``u_x``, ``τ`` and ``b``:

    min  α_u (u_x - u_x⁰)² + α_τ (τ - τ⁰)² + α_b |b - b⁰|²
    s.t. u + b = p + (ξ - p) τ                  (the pendulum, both axes)
         u_x ∈ [s_x - max_step, s_x + max_step] (the legs' reach from the stance sole s)
         τ ∈ [exp(ω Δ_min), exp(ω Δ_max)]       (the swing's shortest and longest rest)

where ``⁰`` is the plan's (its footprint, its touchdown, the offset its own DCM would
leave). Co-Ex's step width is fixed by the hips' spacing (no hip rotation or ankle roll,
flat soles), so ``u_y = u_y⁰``: sideways only the timing answers, through ``b_y``. On the
plan's own DCM the solution is the plan (zero cost). The QP has four variables and two
equality rows; DAQP solves it (the bounds as simple bounds).

Frames: world (z up, x forward); positions m, times s.
"""

from __future__ import annotations

from dataclasses import dataclass

import daqp
import numpy as np

__all__ = ["StepAdaptation", "StepBounds", "StepWeights", "adapt_step"]


@dataclass(frozen=True)
class StepWeights:
    """The QP's weights (dimensionless, > 0): on the footprint's move (per m²), on the
    timing's (per unit of ``τ`` squared) and on the DCM offset's (per m²)."""

    footprint: float = 1.0
    timing: float = 1.0
    offset: float = 10.0

    def __post_init__(self) -> None:
        for name in ("footprint", "timing", "offset"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"StepWeights.{name} must be finite and > 0, got {value}")


@dataclass(frozen=True)
class StepBounds:
    """Where and when the foot may land.

    Attributes:
        max_step: the farthest the footprint may be from the stance sole along x, forward
            or back, m (> 0).
        remaining_min: the shortest time left until the touchdown, s (>= 0): the swing's
            descent needs it.
        remaining_max: the longest time left until the touchdown, s (>= remaining_min).
    """

    max_step: float
    remaining_min: float
    remaining_max: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.max_step) and self.max_step > 0.0):
            raise ValueError(f"StepBounds.max_step must be finite and > 0 m, got {self.max_step}")
        if not (0.0 <= self.remaining_min <= self.remaining_max < np.inf):
            raise ValueError(
                "StepBounds needs 0 <= remaining_min <= remaining_max < inf s, got "
                f"{self.remaining_min} and {self.remaining_max}"
            )


@dataclass(frozen=True)
class StepAdaptation:
    """The QP's solution.

    Attributes:
        footprint: (2,) where the foot lands, world, m (y the plan's).
        remaining: the time left until the touchdown, s.
        offset: (2,) the DCM offset from the footprint at the touchdown, m.
        cost: the QP's cost at the solution.
    """

    footprint: np.ndarray
    remaining: float
    offset: np.ndarray
    cost: float


def adapt_step(
    xi: np.ndarray,
    zmp: np.ndarray,
    stance: np.ndarray,
    footprint: np.ndarray,
    remaining: float,
    offset: np.ndarray,
    omega: float,
    bounds: StepBounds,
    weights: StepWeights | None = None,
) -> StepAdaptation:
    """The footprint, the touchdown time and the DCM offset that the measured DCM asks for
    (module docstring).

    Args:
        xi: (2,) the DCM now, ``ξ``, m.
        zmp: (2,) the ZMP held through the rest of the single support, ``p``, m.
        stance: (2,) the stance sole, ``s``, m.
        footprint: (2,) the plan's footprint, ``u⁰``, m.
        remaining: the plan's time left until the touchdown, ``Δ⁰``, s; clipped into the
            bounds' range for ``τ⁰``.
        offset: (2,) the plan's DCM offset at the touchdown, ``b⁰``, m.
        omega: the pendulum's natural frequency, rad/s (> 0).
        bounds: reach and timing bounds.
        weights: the QP's weights (:class:`StepWeights`'s defaults if None).

    Raises:
        ValueError: a non-finite input or ``omega <= 0``; RuntimeError: DAQP fails (it
            cannot on this box-bounded, strictly convex problem unless the inputs are
            extreme).
    """
    w = weights or StepWeights()
    xi, p, s, u0, b0 = (np.asarray(a, dtype=float) for a in (xi, zmp, stance, footprint, offset))
    for name, a in (("xi", xi), ("zmp", p), ("stance", s), ("footprint", u0), ("offset", b0)):
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ValueError(f"adapt_step: {name} must be a finite (2,) vector, got {a!r}")
    if not (np.isfinite(omega) and omega > 0.0):
        raise ValueError(f"adapt_step: omega must be finite and > 0 rad/s, got {omega}")
    if not np.isfinite(remaining):
        raise ValueError(f"adapt_step: remaining must be finite, got {remaining}")
    tau_lo, tau_hi = np.exp(omega * bounds.remaining_min), np.exp(omega * bounds.remaining_max)
    tau0 = float(np.clip(np.exp(omega * max(remaining, 0.0)), tau_lo, tau_hi))
    # variables z = (u_x, τ, b_x, b_y); cost ½ zᵀ H z + fᵀ z (the constant dropped)
    H = 2.0 * np.diag([w.footprint, w.timing, w.offset, w.offset])
    f = -2.0 * np.array([w.footprint * u0[0], w.timing * tau0, w.offset * b0[0], w.offset * b0[1]])
    # u + b - (ξ - p) τ = p, with u_y = u_y⁰ moved to the right-hand side
    A = np.array([[1.0, -(xi[0] - p[0]), 1.0, 0.0], [0.0, -(xi[1] - p[1]), 0.0, 1.0]])
    rhs = np.array([p[0], p[1] - u0[1]])
    upper = np.concatenate(([s[0] + bounds.max_step, tau_hi], rhs))
    lower = np.concatenate(([s[0] - bounds.max_step, tau_lo], rhs))
    sense = np.array([0, 0, 5, 5], dtype=np.int32)  # simple bounds on u_x, τ; equalities
    z, _, exitflag, _ = daqp.solve(H, f, A, upper, lower, sense, primal_tol=1e-10)
    if exitflag != 1:
        raise RuntimeError(f"adapt_step: DAQP exit flag {exitflag}")
    u_x, tau, b_x, b_y = (float(v) for v in z)
    cost = (
        w.footprint * (u_x - u0[0]) ** 2
        + w.timing * (tau - tau0) ** 2
        + w.offset * ((b_x - b0[0]) ** 2 + (b_y - b0[1]) ** 2)
    )
    return StepAdaptation(
        footprint=np.array([u_x, u0[1]]),
        remaining=float(np.log(tau) / omega),
        offset=np.array([b_x, b_y]),
        cost=float(cost),
    )
