"""ZMP preview control of the cart-table model (Kajita et al. 2003).

Reference: S. Kajita, F. Kanehiro, K. Kaneko, K. Fujiwara, K. Harada, K. Yokoi and
H. Hirukawa, "Biped walking pattern generation by using preview control of zero-moment
point", IEEE ICRA 2003, pp. 1620-1626 (the optimal preview servo of Katayama et al. 1985).

Frames and units: world frame (z up, x forward, y left); the x and y axes are independent and
share the same gains. Positions in m, times in s.

Cart-table model, per horizontal axis, sampled at ``dt`` with the jerk ``u`` as input and
the state ``x = [c, ċ, c̈]`` (CoM position m, velocity m/s, acceleration m/s^2)::

    x[k+1] = A x[k] + B u[k],  A = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]],
                               B = [dt^3/6, dt^2/2, dt]
    p[k]   = C x[k],           C = [1, 0, -z_com/g]          (the model ZMP, m)

The servo minimises ``sum q_e e[k]^2 + r Δu[k]^2`` with ``e = p - p_ref``. With the augmented
(integral) system ``X[k] = [e[k], Δx[k]]``::

    Ã = [[1, C A], [0, A]],  B̃ = [C B, B],  Q̃ = diag(q_e, 0, 0, 0),

``P`` solves the discrete algebraic Riccati equation of ``(Ã, B̃, Q̃, r)`` and the control is

    u[k] = -K_i sum_{i<=k} e[i] - K_x x[k] - sum_{j=1}^{N_L} G_p(j) p_ref[k+j]

with ``[K_i, K_x] = (r + B̃ᵀ P B̃)^-1 B̃ᵀ P Ã``, ``G_p(1) = -K_i`` and, for ``j >= 2``,
``G_p(j) = (r + B̃ᵀ P B̃)^-1 B̃ᵀ X_(j-1)``, ``X_1 = -A_cᵀ P I``, ``X_j = A_cᵀ X_(j-1)``,
``A_c = Ã - B̃ [K_i, K_x]``, ``I = [1, 0, 0, 0]``; ``N_L = preview_time / dt``.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.linalg import solve_discrete_are

__all__ = ["PreviewController"]


class PreviewController:
    """Kajita 2003 preview controller of the cart-table model.

    Args:
        z_com: constant CoM height above the ground, m (> 0).
        dt: sampling period, s (> 0).
        preview_time: preview horizon, s (>= dt).
        q_e: weight of the ZMP tracking error (> 0).
        r: weight of the jerk increment (> 0).
        g: gravity, m/s^2 (> 0).

    Attributes:
        A, B, C: the discrete cart-table model (3, 3), (3,), (3,).
        K_i: integral gain on the summed ZMP error, 1/s^3.
        K_x: (3,) state feedback gain.
        G_p: (N_L,) preview gains on p_ref[k+1] .. p_ref[k+N_L].
    """

    def __init__(
        self,
        z_com: float,
        dt: float,
        preview_time: float = 1.6,
        q_e: float = 1.0,
        r: float = 1e-6,
        g: float = 9.81,
    ) -> None:
        for name, value in (("z_com", z_com), ("dt", dt), ("q_e", q_e), ("r", r), ("g", g)):
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not (np.isfinite(preview_time) and preview_time >= dt):
            raise ValueError(f"preview_time must be >= dt = {dt} s, got {preview_time}")
        self.dt = dt
        self.A = np.array([[1.0, dt, 0.5 * dt**2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        self.B = np.array([dt**3 / 6.0, 0.5 * dt**2, dt])
        self.C = np.array([1.0, 0.0, -z_com / g])
        a_aug = np.zeros((4, 4))
        a_aug[0, 0] = 1.0
        a_aug[0, 1:] = self.C @ self.A
        a_aug[1:, 1:] = self.A
        b_aug = np.concatenate([[self.C @ self.B], self.B])
        q_aug = np.diag([q_e, 0.0, 0.0, 0.0])
        p = solve_discrete_are(a_aug, b_aug[:, None], q_aug, np.array([[r]]))
        inv = 1.0 / (r + b_aug @ p @ b_aug)
        gain = inv * (b_aug @ p @ a_aug)
        self.K_i = float(gain[0])
        self.K_x = gain[1:]
        a_closed = a_aug - np.outer(b_aug, gain)
        n_preview = round(preview_time / dt)
        self.G_p = np.empty(n_preview)
        self.G_p[0] = -self.K_i
        x_aux = -a_closed.T @ p[:, 0]
        for j in range(1, n_preview):
            self.G_p[j] = inv * (b_aug @ x_aux)
            x_aux = a_closed.T @ x_aux

    def com_trajectory(
        self, zmp_ref: np.ndarray, c0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Run the servo over a whole ZMP reference sampled at ``dt``.

        The reference is padded at its end with its last value for the preview. The CoM
        starts at rest at ``c0``.

        Args:
            zmp_ref: (N, 2) world (x, y) ZMP reference, m.
            c0: (2,) initial world (x, y) CoM position, m.

        Returns:
            com (N, 2) m, com_vel (N, 2) m/s, com_acc (N, 2) m/s^2 and the model ZMP
            ``C x`` (N, 2) m, at the same samples as the reference.
        """
        zmp_ref = np.asarray(zmp_ref, dtype=float)
        c0 = np.asarray(c0, dtype=float)
        if zmp_ref.ndim != 2 or zmp_ref.shape[1] != 2 or zmp_ref.shape[0] < 1:
            raise ValueError(f"zmp_ref must be (N, 2) with N >= 1, got {zmp_ref.shape}")
        if c0.shape != (2,):
            raise ValueError(f"c0 must be (2,), got {c0.shape}")
        padded = np.vstack([zmp_ref, np.repeat(zmp_ref[-1:], self.G_p.size, axis=0)])
        states = _servo(self.A, self.B, self.C, self.K_i, self.K_x, self.G_p, padded, c0)
        return states[:, 0], states[:, 1], states[:, 2], np.einsum("j,kjd->kd", self.C, states)


@njit(cache=True)
def _servo(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    K_i: float,
    K_x: np.ndarray,
    G_p: np.ndarray,
    padded: np.ndarray,
    c0: np.ndarray,
) -> np.ndarray:
    """:meth:`PreviewController.com_trajectory`'s loop compiled: (N, 3, 2) the states
    over the reference ``padded`` (its last ``len(G_p)`` samples the preview's padding),
    from rest at ``c0``."""
    n_preview = len(G_p)
    n = len(padded) - n_preview
    state = np.zeros((3, 2))
    state[0] = c0
    error_sum = np.zeros(2)
    states = np.empty((n, 3, 2))
    for k in range(n):
        states[k] = state
        error_sum += C @ state - padded[k]
        jerk = -K_i * error_sum - K_x @ state - G_p @ padded[k + 1 : k + 1 + n_preview]
        state = A @ state + np.outer(B, jerk)
    return states
