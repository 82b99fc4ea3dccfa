"""The wearer identified from the sensors in the quiet stance before the walk.

Nobody types in the mass and build of the person who dons the exo, so the controller
measures them. On flat ground, with no change of angular momentum about the CoM, the
soles' forces and the centre of pressure ``p`` give the mass ``M`` and the horizontal CoM
``c_xy``:

* ``M (g + c̈_z) = Σ f_z``, the vertical components (world axes) of the soles' forces;
* ``p = c_xy - h c̈_xy / (g + c̈_z)`` (the ZMP equation; ``h`` the CoM height above the
  soles): at rest the CoP is under the CoM. The stance is not quite at rest while the
  controller settles on a wrong model, so the window's mean CoM acceleration (from the
  model's CoM velocity at its first and last samples) is taken out.

``M`` less the exo's :data:`coex_ctrl.wearer.EXO_MASS` is the wearer's mass. The wearer's
stature is the one the exo is fitted to (its legs are adjusted to it), and de Leva's
proportions (:func:`coex_ctrl.wearer.segments`) give the segments of that mass and
stature; their CoM height cannot be observed by a static CoP and is taken from them. What
the proportions do not predict, a wearer who sits forward or back in the exo, shows as the
horizontal distance ``d = p - c_xy`` between the measured CoP and the CoM of the model
with the measured mass; it is put where the coupling can move mass, the upper body
(trunk, head and arms, :data:`coex_ctrl.wearer.UPPER_BODY`) translated by ``s`` in
pelvis axes: ``(m_u / M) (R_pelvis s)_xy = d``, with ``s_z = 0``.

Only the :class:`~coex_ctrl.interface.State` goes in, never the simulator's model.
:class:`IdentifyingController` runs any controller on an initial model (the nominal
wearer, say), averages the stance samples of its window, and from the window's end runs
a controller of the same kind built on the identified model; the rebuild (a MuJoCo
compile of the coupled model) takes under a second once, in that tick: on hardware it
belongs beside the control loop, while the stance holds
(docs/experiments/029-wearer-identification.md).

Frames and units: world (z up), pelvis axes for the shift; kg, m, s, N.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from coex_ctrl import kinematics
from coex_ctrl.interface import Command, Controller, State
from coex_ctrl.model import RobotModel
from coex_ctrl.wearer import (
    EXO_MASS,
    MASS_RANGE,
    Wearer,
    coupled_spec,
    custom_wearer,
    upper_body_mass,
)

__all__ = [
    "IdentificationConfig",
    "IdentifyingController",
    "StanceMeans",
    "StanceSamples",
    "WearerEstimate",
    "identify",
    "wearer_model",
]

FEET = ("l_sole", "r_sole")


@dataclass(frozen=True)
class IdentificationConfig:
    """When and on what the wearer is identified.

    Attributes:
        exo_height: the stature the exo's legs are fitted to, m: the wearer's.
        start, end: the stance window averaged, s of ``State.t``; the default starts
            once the first contacts have settled and ends before the paper gait's CoM
            starts towards its first step (docs/experiments/029-wearer-identification.md).
        min_samples: fewest stance samples (both soles in contact, the ZMP measured) for
            an estimate; with fewer the initial model is kept.
    """

    exo_height: float
    start: float = 0.6
    end: float = 1.4
    min_samples: int = 100

    def __post_init__(self) -> None:
        if not 0.0 <= self.start < self.end:
            raise ValueError(
                f"IdentificationConfig: expected 0 <= start < end, got {self.start}, {self.end}"
            )
        if self.min_samples < 1:
            raise ValueError(
                f"IdentificationConfig.min_samples must be >= 1, got {self.min_samples}"
            )


@dataclass(frozen=True)
class WearerEstimate:
    """What the stance told of the wearer.

    Attributes:
        system_mass: exo and wearer, kg.
        wearer: the wearer of that mass at the exo's stature (default breadth).
        upper_body_shift: (3,) the upper body's translation in pelvis axes, m (z = 0).
        com_offset: (2,) the measured CoM (the CoP corrected for the mean CoM
            acceleration) minus the CoM of the model of ``wearer`` without the shift,
            world x and y, m.
        samples: stance samples averaged.
    """

    system_mass: float
    wearer: Wearer
    upper_body_shift: np.ndarray
    com_offset: np.ndarray
    samples: int


class StanceMeans(NamedTuple):
    """The stance samples' means (:meth:`StanceSamples.means`).

    Attributes:
        force: total vertical force of the soles, N.
        cop: (2,) CoP, world x and y, m.
        q: (nq,) configuration (its quaternion normalized).
        acceleration: (3,) mean CoM acceleration of the span, from the model's CoM
            velocity at its first and last samples, m/s².
        height: CoM height above the soles, m.
    """

    force: float
    cop: np.ndarray
    q: np.ndarray
    acceleration: np.ndarray
    height: float


class StanceSamples:
    """Running sums of the stance samples: vertical force, CoP, configuration, CoM height,
    and the model's CoM velocity at the first and last sample.

    A sample counts when both soles report contact and the ZMP is finite. The CoM velocity
    is the model's (``J_com v``): the wearer's mass distribution barely changes it, and
    only its change over the span is used.
    """

    def __init__(self) -> None:
        self.count = 0
        self._force = 0.0
        self._height = 0.0
        self._cop = np.zeros(2)
        self._q: np.ndarray | None = None
        self._first: tuple[float, np.ndarray] | None = None
        self._last: tuple[float, np.ndarray] | None = None

    def add(self, state: State, kin: kinematics.Kinematics) -> None:
        """Add ``state``; ``kin``: its kinematics, with the soles among the frames."""
        if not all(state.feet[f].contact for f in FEET) or not np.isfinite(state.zmp).all():
            return
        fz = sum(float(kin.rot[f][2] @ state.feet[f].wrench[:3]) for f in FEET)
        q = np.asarray(state.q, float)
        self._q = q.copy() if self._q is None else self._q + q
        self._force += fz
        self._cop += state.zmp[:2]
        self._height += kin.com[2] - 0.5 * (kin.pos["l_sole"][2] + kin.pos["r_sole"][2])
        self._last = (state.t, kin.J_com @ state.v)
        if self._first is None:
            self._first = self._last
        self.count += 1

    def means(self) -> StanceMeans:
        """The means of the samples so far.

        Raises:
            ValueError: no sample was added.
        """
        if self._q is None:
            raise ValueError("StanceSamples: no stance sample was added")
        n = self.count
        q = self._q / n
        q[3:7] /= np.linalg.norm(q[3:7])
        (t0, v0), (t1, v1) = self._first, self._last
        acceleration = (v1 - v0) / (t1 - t0) if t1 > t0 else np.zeros(3)
        return StanceMeans(self._force / n, self._cop / n, q, acceleration, self._height / n)


def wearer_model(wearer: Wearer, exo_height: float, upper_body_shift=(0.0, 0.0, 0.0)) -> RobotModel:
    """The coupled model of ``wearer`` on the exo fitted to ``exo_height`` (m), the upper
    body moved by ``upper_body_shift`` (m, pelvis axes; :func:`coex_ctrl.wearer.coupled_spec`)."""
    spec = coupled_spec(wearer, exo_height=exo_height, upper_body_shift=tuple(upper_body_shift))
    return RobotModel.from_mujoco(spec.compile())


def identify(
    samples: StanceSamples, exo_height: float, gravity: np.ndarray
) -> tuple[WearerEstimate, RobotModel]:
    """The wearer and its model from the stance samples' means (module docstring).

    Args:
        samples: the stance samples.
        exo_height: the exo's fitted stature, m.
        gravity: (3,) gravity, m/s².

    Returns:
        The estimate and the model of the identified wearer, shift included.

    Raises:
        ValueError: no samples, or a wearer mass outside
            :data:`coex_ctrl.wearer.MASS_RANGE` (the message gives the force it came from).
    """
    means = samples.means()
    g = -gravity[2] + means.acceleration[2]  # the soles carry M (g + c̈_z)
    mass = means.force / g - EXO_MASS
    if not MASS_RANGE[0] <= mass <= MASS_RANGE[1]:
        raise ValueError(
            f"identify: {means.force:.1f} N on the soles gives a wearer of {mass:.1f} kg, "
            f"outside {list(MASS_RANGE)} kg"
        )
    wearer = custom_wearer(mass, exo_height)
    unshifted = wearer_model(wearer, exo_height)
    kin = kinematics.compute(unshifted, means.q, np.zeros(unshifted.nv), ["pelvis"])
    # the CoM over the CoP, less the ZMP equation's c̈ term: c_xy = p + h c̈_xy / (g + c̈_z)
    com = means.cop + means.height * means.acceleration[:2] / g
    offset = com - kin.com[:2]
    # (m_u / M) (R s)_xy = d with s_z = 0: the upper body's move that puts the CoM over the CoP
    R = kin.rot["pelvis"]
    shift = np.zeros(3)
    shift[:2] = np.linalg.solve(R[:2, :2], offset * unshifted.total_mass / upper_body_mass(wearer))
    model = wearer_model(wearer, exo_height, shift)
    return WearerEstimate(model.total_mass, wearer, shift, offset, samples.count), model


class IdentifyingController:
    """A controller whose model's wearer is identified in the stance before the walk.

    Until ``config.end`` it runs ``build(model)``, averaging the stance samples of
    ``[config.start, config.end)``; from the first tick at or after ``config.end`` it
    runs ``build(identified model)``, a controller of the same kind started afresh (a
    walking controller plans from the soles it then measures). With fewer than
    ``config.min_samples`` samples, or a mass out of range, it keeps ``model`` and says
    so in :attr:`failure`. Never raises beyond what the controllers it runs raise.

    Every command's diagnostics gain ``model_mass`` (kg, the model's exo and wearer),
    ``model_upper_body_shift`` ((3,) m, pelvis axes) and ``wearer_identified`` (0 before
    the window's end or when it failed, 1 after).

    Args:
        model: the initial model (the nominal wearer on the fitted exo, say).
        build: makes the controller on a model.
        config: the window and the exo's stature.
    """

    def __init__(
        self,
        model: RobotModel,
        build: Callable[[RobotModel], Controller],
        config: IdentificationConfig,
    ) -> None:
        self.model, self.build, self.config = model, build, config
        self.controller = build(model)
        self.samples = StanceSamples()
        self.estimate: WearerEstimate | None = None
        self.failure: str | None = None
        self._shift = np.zeros(3)
        self._pending = True

    def _identify(self) -> None:
        cfg = self.config
        self._pending = False
        if self.samples.count < cfg.min_samples:
            self.failure = (
                f"{self.samples.count} stance samples in [{cfg.start}, {cfg.end}) s, fewer "
                f"than {cfg.min_samples}"
            )
            return
        try:
            estimate, model = identify(self.samples, cfg.exo_height, self.model.gravity)
        except ValueError as e:
            self.failure = str(e)
            return
        self.estimate, self.model, self._shift = estimate, model, estimate.upper_body_shift
        self.controller = self.build(model)

    def step(self, state: State) -> Command:
        if self._pending:
            if state.t >= self.config.end:
                self._identify()
            elif state.t >= self.config.start:
                kin = kinematics.compute(self.model, state.q, state.v, list(FEET))
                self.samples.add(state, kin)
        command = self.controller.step(state)
        diagnostics = {
            **command.diagnostics,
            "model_mass": self.model.total_mass,
            "model_upper_body_shift": self._shift.copy(),
            "wearer_identified": int(self.estimate is not None),
        }
        return Command(command.tau, diagnostics)
