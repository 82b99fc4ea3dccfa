"""The walk's online references: the ZMP of the plan, the CoM of the preview servo, the
CoM height, and the DCM step adjustment.

- **ZMP.** The footstep plan's ZMP reference (:func:`coex_ctrl.gait.zmp_reference`), its
  sideways part pulled ``zmp_inset`` inside the sole centre lines, double-support
  transfers scaled alike: the CoM then sways towards each stance sole's inner edge, where
  the CoP can start to hold it, with the pelvis roll within about ±10°
  (docs/experiments/002-zmp-inset.md).
- **CoM.** The Kajita 2003 preview servo (:class:`coex_ctrl.gait.PreviewController`),
  stepped online, both horizontal axes, on the cart-table ZMP that puts the whole body's
  on the reference: the plan's ZMP plus the shift of the planned walk's angular momentum
  (``momentum_offset``; :mod:`coex_ctrl.walking.planned_momentum`), at a height that comes down
  by ``com_dip`` in each double support (:func:`coex_ctrl.gait.com_height`), which keeps
  both knees bent through long steps (docs/experiments/003-bent-knees-com-dip.md).
- **Moved footprints.** When the step adaptation moves a footprint along x
  (:mod:`coex_ctrl.gait.step_adaptation`), the footprints after it move with it, keeping
  the step length, and at its touchdown the ZMP reference follows them and the servo's
  CoM is moved by as much: the reference walk goes on from the new footprint as it would
  have from the old one.

Frames: world (z up, x forward); positions m, times s (plan time).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from coex_ctrl.gait import FootstepPlan, PreviewController, com_height, zmp_reference
from coex_ctrl.kinematics import Kinematics

__all__ = ["GaitReferences", "ReferenceConfig"]

FILL = 500  # rows of the ZMP tables filled at once after the footprints moved


class ReferenceConfig(Protocol):
    """What the references read of the walking configuration (m, s)."""

    zmp_inset: float
    com_dip: float
    preview_time: float
    dt: float


class GaitReferences:
    """The ZMP and CoM references of a walk, started from the measured stance's soles
    and CoM.

    Args:
        plan: the footstep plan, from the initial soles.
        kin: the kinematics at the first tick (soles and CoM).
        gravity: (3,) gravity of the model, m/s².
        config: the walking configuration (:class:`ReferenceConfig`'s fields).
        momentum_offset: ``(plan, times) -> (len(times), 2)``, the planned momentum's ZMP shift
            (m) the servo's cart-table ZMP adds to the reference, or None for none
            (:meth:`coex_ctrl.walking.planned_momentum.PlannedMomentum.zmp_offset`).
        height: the CoM's height above the floor the walk is planned at, m, or None for
            the measured CoM's. The walk starts from the measured CoM horizontally and at
            this height, so that a stance that sagged or rose before the walk (a model
            whose weight was wrong until it was identified) does not change the legs'
            bend the plan and its momentum were made for
            (docs/experiments/034-planned-height-and-hip-torque.md).

    Attributes:
        zmp_table: (N, 2) ZMP reference sampled every tick from plan time 0 to the preview
            horizon past the plan's end, m.
        cart_table: (N, 2) what the servo tracks: ``zmp_table`` plus the momentum offset, m.
        servo: (3, 2) the servo's CoM position, velocity and acceleration (x, y).
        omega: natural frequency of the linear inverted pendulum, rad/s.
        ground: height of the floor under the initial soles, m.
        plan_offset: how far the step adaptation moved the footprints along x, m.
    """

    def __init__(
        self,
        plan: FootstepPlan,
        kin: Kinematics,
        gravity: np.ndarray,
        config: ReferenceConfig,
        momentum_offset: Callable[[FootstepPlan, np.ndarray], np.ndarray] | None = None,
        height: float | None = None,
    ) -> None:
        self.config = cfg = config
        self.momentum_offset = momentum_offset
        left, right = kin.pos["l_sole"], kin.pos["r_sole"]
        self.y_mid = 0.5 * (left[1] + right[1])
        self.half_width = 0.5 * abs(float(left[1] - right[1]))
        self.ground = 0.5 * (left[2] + right[2])
        self.com_height = float(kin.com[2]) if height is None else self.ground + height
        self.omega = float(np.sqrt(-gravity[2] / (self.com_height - self.ground)))
        self.preview = PreviewController(
            self.com_height - self.ground, cfg.dt, preview_time=cfg.preview_time
        )
        self.zmp_table = self._zmp_reference(plan)
        self.height = com_height(plan, self.com_height, cfg.com_dip)
        self.servo = np.zeros((3, 2))
        self.servo[0] = kin.com[:2]
        self.servo_error = np.zeros(2)
        self.plan_offset = 0.0
        self._k = 0  # the table row of the last advance

    def _zmp_reference(self, plan: FootstepPlan) -> np.ndarray:
        """(N, 2) ZMP reference of ``plan``, m, its sideways part pulled ``zmp_inset``
        inside the sole lines (the straight plan's lines are y_mid ± half_width); sets
        :attr:`cart_table` with it."""
        cfg = self.config
        n = round((plan.duration + cfg.preview_time) / cfg.dt) + 2
        self.zmp_table, self.cart_table = np.empty((n, 2)), np.empty((n, 2))
        self._fill(plan, 0, n)
        return self.zmp_table

    def _fill(self, plan: FootstepPlan, start: int, stop: int) -> None:
        """Rows ``start`` to ``stop`` of :attr:`zmp_table` and :attr:`cart_table` from
        ``plan``; the rows after ``stop`` are to be filled from it later
        (:meth:`advance`)."""
        cfg = self.config
        times = np.arange(start, stop) * cfg.dt
        table = zmp_reference(plan, times)
        inset = 1.0 - cfg.zmp_inset / self.half_width
        table[:, 1] = self.y_mid + inset * (table[:, 1] - self.y_mid)
        self.zmp_table[start:stop] = table
        if self.momentum_offset is not None:
            table = table + self.momentum_offset(plan, times)
        self.cart_table[start:stop] = table
        self._plan, self._filled = plan, stop

    def advance(self, tau: float) -> np.ndarray:
        """One step of the preview servo at plan time ``tau``; returns the (2,) ZMP
        reference now, m."""
        k = min(round(tau / self.config.dt), len(self.zmp_table) - 1)
        p = self.preview
        n = p.G_p.size
        if k + 1 + n > self._filled < len(self.zmp_table):
            self._fill(self._plan, self._filled, min(self._filled + FILL, len(self.zmp_table)))
        self._k = k
        window = self.cart_table[k + 1 : k + 1 + n]
        if len(window) < n:
            window = np.vstack([window, np.repeat(self.cart_table[-1:], n - len(window), 0)])
        zmp_now = self.zmp_table[k]
        self.servo_error += p.C @ self.servo - self.cart_table[k]
        jerk = -p.K_i * self.servo_error - p.K_x @ self.servo - p.G_p @ window
        self.servo = p.A @ self.servo + np.outer(p.B, jerk)
        return zmp_now

    def com_plan(self) -> Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The CoM reference :meth:`advance` and :meth:`com` give over the whole plan when
        plan time starts at 0 and follows the ticks: a function of plan time (s), the (3,)
        world CoM, its velocity and acceleration, m, m/s, m/s² (the end values after the
        plan)."""
        xy, dxy, ddxy, _ = self.preview.com_trajectory(self.cart_table, self.servo[0])

        def at(tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            k = min(max(round(tau / self.config.dt), 0), len(xy) - 1)
            z, dz, ddz = self.height(tau)
            return np.array([*xy[k], z]), np.array([*dxy[k], dz]), np.array([*ddxy[k], ddz])

        return at

    def com(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The (3,) CoM reference, its velocity and acceleration at plan time ``tau``
        (m, m/s, m/s²): the servo's x and y, the height path's z."""
        z, dz, ddz = self.height(tau)
        return (
            np.array([*self.servo[0], z]),
            np.array([*self.servo[1], dz]),
            np.array([*self.servo[2], ddz]),
        )

    def xi(self) -> np.ndarray:
        """(2,) the servo's DCM, ``c + ċ / ω`` (x, y), m."""
        return self.servo[0] + self.servo[1] / self.omega

    def cart_zmp(self, tau: float) -> np.ndarray:
        """(2,) what the servo tracks at plan time ``tau``: the ZMP reference plus the
        planned momentum's shift, m (the CMP of the planned walk)."""
        return self.cart_table[min(round(tau / self.config.dt), len(self.cart_table) - 1)]

    def move_footprints(self, plan: FootstepPlan, dx: float) -> None:
        """Follow ``plan``, whose footprints from the one just landed on were moved by
        ``dx`` along x (m): the ZMP reference made from it, the servo's CoM moved by
        ``dx`` (module docstring). The tables are filled from the tick on as far as the
        servo previews, the rest as it comes into view, so that a tick does not fill them
        all."""
        k = self._k
        self._fill(plan, k, min(k + 1 + self.preview.G_p.size + FILL, len(self.zmp_table)))
        self.servo[0, 0] += dx
        self.plan_offset += dx
