"""The time series a run records: what metrics are computed from and what the Rerun log shows.

The closed loop (``sim.runner``) appends one sample per recording period (100 Hz by
default) to a :class:`Recorder`; :meth:`Recorder.trace` freezes them into a
:class:`Trace` of numpy arrays with the sample index first. All positions are in world
coordinates (z up, ground at z = 0), SI units. Missing values (no reference published by
the controller, no contact) are NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["FOOT_SITES", "Recorder", "Sample", "Trace", "differences"]

FOOT_SITES = ("l_sole", "r_sole")


@dataclass(frozen=True)
class Sample:
    """One recorded instant (see :class:`Trace` for the meaning of each field)."""

    t: float
    q: np.ndarray
    v: np.ndarray
    body_pos: np.ndarray
    body_quat: np.ndarray
    com: np.ndarray
    com_ref: np.ndarray
    zmp: np.ndarray
    zmp_ref: np.ndarray
    sole_pos: np.ndarray
    sole_rot: np.ndarray
    foot_force: np.ndarray
    foot_cop: np.ndarray
    foot_contact: np.ndarray
    tau_cmd: np.ndarray
    tau: np.ndarray
    push_force: np.ndarray
    push_point: np.ndarray
    torso_pitch_rate: float
    faults: np.ndarray
    diagnostics: dict[str, float | np.ndarray]


@dataclass(frozen=True)
class Trace:
    """A run's recorded time series, N samples.

    Attributes:
        rate_hz: samples per second.
        joint_names: (nu,) joint (and motor) names, the order of ``tau``.
        body_names: (nbody,) MuJoCo body names, the order of ``body_pos``/``body_quat``
            (index 0 is the world body).
        t: (N,) time, s.
        q: (N, nq) MuJoCo qpos. v: (N, nv) the controller's generalized velocity.
        body_pos: (N, nbody, 3) body frame origins, m. body_quat: (N, nbody, 4) w x y z.
        com: (N, 3) true centre of mass of the whole system (exo and wearer), m.
        com_ref: (N, 3) the controller's CoM reference (diagnostic ``"com_ref"``), m.
        zmp: (N, 3) measured ZMP on the ground, m. zmp_ref: (N, 3) reference ZMP, m.
        sole_pos: (N, 2, 3) and sole_rot: (N, 2, 3, 3) sole site poses, feet in
            ``FOOT_SITES`` order.
        foot_force: (N, 2, 3) ground reaction force on each foot, world axes, N.
        foot_cop: (N, 2, 3) each foot's centre of pressure in world, m.
        foot_contact: (N, 2) contact flags.
        tau_cmd: (N, nu) torques the controller asked for; tau: (N, nu) torques the
            motors applied after saturation, N m.
        push_force: (N, 3) external push force, world axes, N; push_point: (N, 3) where
            it acts (the pushed body's CoM; NaN while no push acts), m.
        torso_pitch_rate: (N,) pitch rate of the pelvis/torso, the world y component of
            its angular velocity, rad/s.
        faults: (N, K) 1.0 where a fault of the run acted on the sample's tick, else 0.0
            (:mod:`sim.faults`); fault_names: (K,) their names, ``"<kind> <target>"``.
        diagnostics: name -> (N,) or (N, k) numeric series the controller published.
        foot_half_size: (2,) half length and half width of the sole rectangle, m.
        touchdowns: (K, 5) every touchdown of the run, seen at the control rate
            (:class:`sim.touchdowns.TouchdownLog`; columns ``TOUCHDOWN_COLUMNS``: t s,
            foot index in ``FOOT_SITES``, speed down and along the floor m/s, impact N).
        recontacts: the run's re-contacts (rises of a flag sooner after contact).
    """

    rate_hz: float
    joint_names: list[str]
    body_names: list[str]
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    body_pos: np.ndarray
    body_quat: np.ndarray
    com: np.ndarray
    com_ref: np.ndarray
    zmp: np.ndarray
    zmp_ref: np.ndarray
    sole_pos: np.ndarray
    sole_rot: np.ndarray
    foot_force: np.ndarray
    foot_cop: np.ndarray
    foot_contact: np.ndarray
    tau_cmd: np.ndarray
    tau: np.ndarray
    push_force: np.ndarray
    push_point: np.ndarray
    torso_pitch_rate: np.ndarray
    faults: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    fault_names: list[str] = field(default_factory=list)
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    foot_half_size: np.ndarray = field(default_factory=lambda: np.array([0.125, 0.07]))
    touchdowns: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))
    recontacts: int = 0

    def __len__(self) -> int:
        return len(self.t)


_ARRAY_FIELDS = [name for name in Sample.__dataclass_fields__ if name not in ("diagnostics",)]


class Recorder:
    """Accumulates :class:`Sample` objects and freezes them into a :class:`Trace`."""

    def __init__(
        self,
        rate_hz: float,
        joint_names: list[str],
        body_names: list[str],
        foot_half_size: np.ndarray,
        fault_names: list[str] | None = None,
    ) -> None:
        self.rate_hz = rate_hz
        self.fault_names = list(fault_names or [])
        self.joint_names = list(joint_names)
        self.body_names = list(body_names)
        self.foot_half_size = np.asarray(foot_half_size, dtype=float)
        self._samples: list[Sample] = []

    def append(self, sample: Sample) -> None:
        self._samples.append(sample)

    def __len__(self) -> int:
        return len(self._samples)

    def trace(self, touchdowns: np.ndarray | None = None, recontacts: int = 0) -> Trace:
        """The samples so far as arrays; diagnostics missing in some samples become NaN.
        ``touchdowns`` and ``recontacts``: the run's (:class:`sim.touchdowns.TouchdownLog`)."""
        s = self._samples
        arrays = {name: np.array([getattr(x, name) for x in s]) for name in _ARRAY_FIELDS}
        arrays["faults"] = arrays["faults"].reshape(len(s), len(self.fault_names))
        keys: dict[str, tuple[int, ...]] = {}
        for x in s:
            for key, value in x.diagnostics.items():
                keys.setdefault(key, np.shape(value))
        diagnostics = {}
        for key, shape in keys.items():
            column = np.full((len(s), *shape), np.nan)
            for k, x in enumerate(s):
                if key in x.diagnostics and np.shape(x.diagnostics[key]) == shape:
                    column[k] = x.diagnostics[key]
            diagnostics[key] = column
        return Trace(
            rate_hz=self.rate_hz,
            joint_names=self.joint_names,
            body_names=self.body_names,
            fault_names=self.fault_names,
            diagnostics=diagnostics,
            foot_half_size=self.foot_half_size,
            touchdowns=np.zeros((0, 5)) if touchdowns is None else touchdowns,
            recontacts=recontacts,
            **arrays,
        )


def differences(a: Trace, b: Trace) -> list[str]:
    """The fields in which two traces differ (NaN equal to NaN; a diagnostic named
    ``diagnostics.<key>``), the controller's wall-clock timings (the diagnostics named
    ``*_time``) aside: empty for the same run twice."""
    out = []
    for name in Trace.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if name == "diagnostics":
            keys = sorted(k for k in set(x) | set(y) if not k.endswith("_time"))
            out += [
                f"diagnostics.{k}"
                for k in keys
                if k not in x or k not in y or not _equal(x[k], y[k])
            ]
        elif not _equal(x, y):
            out.append(name)
    return out


def _equal(x: object, y: object) -> bool:
    x, y = np.asarray(x), np.asarray(y)
    if x.shape != y.shape:
        return False
    if np.issubdtype(x.dtype, np.number) and np.issubdtype(y.dtype, np.number):
        return bool(np.array_equal(x, y, equal_nan=True))
    return bool(np.array_equal(x, y))
