"""Check the controller's kinematics and dynamics against MuJoCo on random states.

``coex-sim validate`` (and ``make run``): it loads the Co-Ex model, compares the
controller's M, C v + G and frame Jacobians (the paper's Tables I and IV) with MuJoCo's
own (``mj_fullM``, ``qfrc_bias``, ``mj_jacSite``) after the velocity-convention change
(:mod:`sim.convention`), and times one full evaluation, in microseconds. Pinocchio
comparisons live in the test suite.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from coex_ctrl import dynamics, kinematics
from coex_ctrl.model import RobotModel
from sim.convention import base_rotation, force_to_ours, qvel_from_v

__all__ = ["ValidationReport", "mujoco_reference", "random_state", "validate"]


@dataclass
class ValidationReport:
    """Largest relative error of each quantity over the states, and timings (us)."""

    n_states: int
    errors: dict[str, float]
    timings_us: dict[str, float]

    def ok(self, tol: float = 1e-9) -> bool:
        return all(e <= tol for e in self.errors.values())

    def table(self) -> str:
        lines = [f"{'quantity':28s} {'max rel. error':>15s}"]
        lines += [f"{k:28s} {e:15.2e}" for k, e in self.errors.items()]
        lines.append("")
        lines.append(f"{'timing (median of the states)':28s} {'us':>15s}")
        lines += [f"{k:28s} {t:15.1f}" for k, t in self.timings_us.items()]
        return "\n".join(lines)


def random_state(
    model: RobotModel, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random (q, v, vdot): base pose anywhere, joints inside their ranges (±1 if unlimited)."""
    q = model.q_neutral()
    q[:3] = rng.normal(size=3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    lo = np.where(np.isfinite(model.q_lower), model.q_lower, -1.0)
    hi = np.where(np.isfinite(model.q_upper), model.q_upper, 1.0)
    q[7:] = rng.uniform(lo, hi)
    return q, rng.normal(size=model.nv), rng.normal(size=model.nv)


def mujoco_reference(
    m: mujoco.MjModel, d: mujoco.MjData, q: np.ndarray, v: np.ndarray, sites: list[str]
) -> dict[str, np.ndarray]:
    """MuJoCo's M, bias forces and site Jacobians, in the controller's convention.

    With ``qvel = T v``: ``M = Tᵀ M_mj T``, ``h = Tᵀ (qfrc_bias + M_mj Ṫ v)`` where
    ``Ṫ v = [R (ω × v_lin); 0]`` (base frame ω and v_lin), and ``J = [jacp; jacr] T``.
    """
    d.qpos[:] = q
    d.qvel[:] = qvel_from_v(q, v)
    mujoco.mj_forward(m, d)
    M_mj = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M_mj)
    T = np.eye(m.nv)
    T[:3, :3] = base_rotation(q)
    Tdot_v = np.zeros(m.nv)
    Tdot_v[:3] = T[:3, :3] @ np.cross(v[3:6], v[0:3])
    ref = {
        "M": T.T @ M_mj @ T,
        "C v + G": force_to_ours(q, d.qfrc_bias + M_mj @ Tdot_v),
    }
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for name in sites:
        mujoco.mj_jacSite(m, d, jacp, jacr, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name))
        ref[f"J {name}"] = np.vstack((jacp, jacr)) @ T
    return ref


def _relative_error(ours: np.ndarray, ref: np.ndarray) -> float:
    return float(np.linalg.norm(ours - ref) / max(np.linalg.norm(ref), 1.0))


def validate(path: str | Path, n_states: int = 200, seed: int = 0) -> ValidationReport:
    """Compare M, C v + G and every site Jacobian with MuJoCo on ``n_states`` random states."""
    model = RobotModel.from_mjcf(path)
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    sites = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in range(m.nsite)]
    sites = [s for s in sites if s and s in model.frames]
    rng = np.random.default_rng(seed)
    errors: dict[str, float] = {}
    times: dict[str, list[float]] = {"kinematics (all sites)": [], "M": [], "C, G (MNE)": []}
    for _ in range(n_states):
        q, v, _ = random_state(model, rng)
        ref = mujoco_reference(m, d, q, v, sites)
        t0 = time.perf_counter()
        kin = kinematics.compute(model, q, v, sites)
        t1 = time.perf_counter()
        M = dynamics.mass_matrix(model, q)
        t2 = time.perf_counter()
        C, G = dynamics.mne(model, q, v)
        t3 = time.perf_counter()
        ours = {"M": M, "C v + G": C @ v + G} | {f"J {s}": kin.J[s] for s in sites}
        for key, value in ours.items():
            errors[key] = max(errors.get(key, 0.0), _relative_error(value, ref[key]))
        for key, dt in zip(times, (t1 - t0, t2 - t1, t3 - t2), strict=True):
            times[key].append(dt * 1e6)
    return ValidationReport(n_states, errors, {k: float(np.median(t)) for k, t in times.items()})
