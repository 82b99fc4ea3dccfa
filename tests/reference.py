"""Reference quantities from Pinocchio and MuJoCo, converted to coex-ctrl's conventions.

Every conversion the tests rely on lives here, once. Conventions (see the API contract):

- q is MuJoCo's qpos ``[p_base (world), quat_base (w x y z), joints]``; Pinocchio's is
  ``[p_base, quat (x y z w), joints]`` (:func:`q_to_pin`).
- v is Pinocchio's free-flyer velocity ``[v_lin (base), omega (base), joint rates]``;
  MuJoCo's qvel has the base linear velocity in world axes: ``qvel = T(q) v`` with
  ``T = blockdiag(R_base, I3, I)`` (:func:`T_matrix`), and ``d(qvel)/dt = T vdot + Tdot v``
  with ``Tdot v = [R_base (omega x v_lin); 0]`` (:func:`Tdot_v`).
- Generalized forces are dual to v: ``tau_ours = T^T tau_mj``. Hence
  ``M_ours = T^T M_mj T`` and ``h_ours = T^T (qfrc_bias + M_mj Tdot v)``.
- Frame Jacobians are 6 x nv, ``[linear; angular]``, world axes at the frame origin
  (Pinocchio's LOCAL_WORLD_ALIGNED; MuJoCo: ``[jacp; jacr] @ T``). ``Jdot_v`` is the
  frame's classical acceleration for ``vdot = 0`` in the same axes; from MuJoCo it is
  ``Jdot_mj T v + J_mj Tdot v``.
- External wrenches ``w = [f; tau]`` are in world axes with the torque about the frame
  origin; Pinocchio wants them per joint, in the joint's local frame, about its origin.
- A frame name resolves to a site (Pinocchio OP_FRAME) first, else to a body (BODY).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


# ---------------------------------------------------------------- conventions


def q_to_pin(q: np.ndarray) -> np.ndarray:
    """MuJoCo qpos (quaternion w x y z) -> Pinocchio q (quaternion x y z w)."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([q[0:3], q[4:7], q[3:4], q[7:]])


def base_rotation(q: np.ndarray) -> np.ndarray:
    """World <- base rotation of the (normalised) base quaternion ``q[3:7]`` (w x y z)."""
    quat = np.asarray(q[3:7], dtype=float)
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, quat / np.linalg.norm(quat))
    return R.reshape(3, 3)


def T_matrix(q: np.ndarray, nv: int) -> np.ndarray:
    """(nv, nv) map from our v to MuJoCo's qvel: ``qvel = T v``."""
    T = np.eye(nv)
    T[0:3, 0:3] = base_rotation(q)
    return T


def Tdot_v(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(nv,) ``dT/dt v = [R_base (omega_base x v_lin_base); 0]`` (qacc at vdot = 0)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros_like(v)
    out[0:3] = base_rotation(q) @ np.cross(v[3:6], v[0:3])
    return out


def random_state(
    mj_model: mujoco.MjModel, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random (q, v, vdot) of a free-base tree of hinges and slides.

    q: base position uniform in [-1, 1]^3 m, uniformly random unit quaternion, joints
    uniform inside their ranges (or in [-pi, pi] / [-0.2, 0.2] m when unlimited);
    v and vdot: standard normal in every component (base twist included).
    """
    q = np.zeros(mj_model.nq)
    q[0:3] = rng.uniform(-1.0, 1.0, 3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    for j in range(mj_model.njnt):
        jtype = mj_model.jnt_type[j]
        if jtype == mujoco.mjtJoint.mjJNT_FREE:
            continue
        adr = mj_model.jnt_qposadr[j]
        if mj_model.jnt_limited[j]:
            lo, hi = mj_model.jnt_range[j]
        elif jtype == mujoco.mjtJoint.mjJNT_HINGE:
            lo, hi = -np.pi, np.pi
        else:
            lo, hi = -0.2, 0.2
        q[adr] = rng.uniform(lo, hi)
    v = rng.normal(size=mj_model.nv)
    vdot = rng.normal(size=mj_model.nv)
    return q, v, vdot


def integrate(mj_model: mujoco.MjModel, q: np.ndarray, v: np.ndarray, t: float) -> np.ndarray:
    """q(t) on a curve through q with tangent v (ours) at t = 0: ``mj_integratePos(q, T v, t)``."""
    out = np.array(q, dtype=float)
    mujoco.mj_integratePos(mj_model, out, T_matrix(q, mj_model.nv) @ v, t)
    return out


def random_wrenches(
    frame_names: list[str], rng: np.random.Generator, count: int = 3
) -> dict[str, np.ndarray]:
    """``count`` distinct frames, each with a standard-normal wrench [force (N); torque (N m)]."""
    chosen = rng.choice(len(frame_names), size=min(count, len(frame_names)), replace=False)
    return {frame_names[i]: rng.normal(size=6) for i in chosen}


# ---------------------------------------------------------------- Pinocchio


class PinRef:
    """Pinocchio reference quantities in our conventions, for one MJCF file."""

    def __init__(self, path: str | Path) -> None:
        self.model = pin.buildModelFromMJCF(str(path))
        # A MuJoCo free joint's qpos IS the body's world pose (the body's pos/quat only set
        # qpos0). Pinocchio 4.1's MJCF reader instead gives the free flyer a placement
        # (translation p - R p for a root body at pos p, quat R), which would shift every
        # position by a constant: reset it.
        assert self.model.joints[1].shortname() == "JointModelFreeFlyer"
        self.model.jointPlacements[1] = pin.SE3.Identity()
        self._fix_site_placements(mujoco.MjModel.from_xml_path(str(path)))
        self.data = self.model.createData()
        self.nv = self.model.nv

    def _fix_site_placements(self, mj_model: mujoco.MjModel) -> None:
        """Place every site frame at (its body's frame) * (the site's pose in that body).

        Pinocchio 4.1's MJCF reader misplaces the sites of a jointless (welded) body whose
        parent's joint has a ``pos`` offset: it drops that offset (the bug fixed upstream by
        stack-of-tasks/pinocchio PR #2934). Only the frames' constant placements are
        rewritten, from the MJCF data; Pinocchio's algorithms are untouched.
        """
        for s in range(mj_model.nsite):
            name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_SITE, s)
            if not self.model.existFrame(name, pin.FrameType.OP_FRAME):
                continue
            body = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_BODY, mj_model.site_bodyid[s])
            if not self.model.existFrame(body, pin.FrameType.BODY):
                continue  # a site of a world-welded static body
            parent = self.model.frames[self.model.getFrameId(body, pin.FrameType.BODY)]
            R = np.empty(9)
            mujoco.mju_quat2Mat(R, mj_model.site_quat[s])
            fid = self.model.getFrameId(name, pin.FrameType.OP_FRAME)
            frame = self.model.frames[fid]
            frame.placement = parent.placement * pin.SE3(R.reshape(3, 3), mj_model.site_pos[s])
            frame.parentJoint = parent.parentJoint
            self.model.frames[fid] = frame

    # -- names
    def frame_id(self, name: str) -> int:
        """Pinocchio frame id of our frame ``name``: the site (OP_FRAME) first, else the body."""
        for ftype in (pin.FrameType.OP_FRAME, pin.FrameType.BODY):
            if self.model.existFrame(name, ftype):
                return self.model.getFrameId(name, ftype)
        raise KeyError(name)

    @property
    def joint_names(self) -> list[str]:
        """Names of the one-DoF joints, in v order (after the free flyer)."""
        return [self.model.names[i] for i in range(2, self.model.njoints)]

    # -- dynamics
    def M(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia (armature included), both triangles filled."""
        M = pin.crba(self.model, self.data, q_to_pin(q)).copy()
        return np.triu(M) + np.triu(M, 1).T

    def rnea(
        self,
        q: np.ndarray,
        v: np.ndarray,
        vdot: np.ndarray,
        f_ext: Mapping[str, np.ndarray] | None = None,
    ) -> np.ndarray:
        """M vdot + C v + G - sum_k J_k^T w_k, wrenches as in our API (world axes, frame origin)."""
        qp = q_to_pin(q)
        if not f_ext:
            return pin.rnea(self.model, self.data, qp, v, vdot).copy()
        pin.framesForwardKinematics(self.model, self.data, qp)
        fext = pin.StdVec_Force()
        for _ in range(self.model.njoints):
            fext.append(pin.Force.Zero())
        for name, w in f_ext.items():
            fid = self.frame_id(name)
            jid = self.model.frames[fid].parentJoint
            p = self.data.oMf[fid].translation
            f, tau = np.asarray(w[0:3], float), np.asarray(w[3:6], float)
            world = pin.Force(f, tau + np.cross(p, f))  # world axes, about the world origin
            fext[jid] = fext[jid] + self.data.oMi[jid].actInv(world)
        return pin.rnea(self.model, self.data, qp, v, vdot, fext).copy()

    def nle(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C v + G = rnea(q, v, 0)."""
        return self.rnea(q, v, np.zeros(self.nv))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) = rnea(q, 0, 0)."""
        return pin.computeGeneralizedGravity(self.model, self.data, q_to_pin(q)).copy()

    def coriolis_matrix(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Pinocchio's C(q, v) (the factorisation with Mdot - 2C skew)."""
        return pin.computeCoriolisMatrix(self.model, self.data, q_to_pin(q), v).copy()

    # -- kinematics
    def placement(self, q: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(world position, world <- frame rotation) of a frame."""
        fid = self.frame_id(name)
        pin.framesForwardKinematics(self.model, self.data, q_to_pin(q))
        oMf = self.data.oMf[fid]
        return oMf.translation.copy(), oMf.rotation.copy()

    def frame_J(self, q: np.ndarray, name: str) -> np.ndarray:
        """6 x nv frame Jacobian, LOCAL_WORLD_ALIGNED, [linear; angular]."""
        fid = self.frame_id(name)
        return pin.computeFrameJacobian(self.model, self.data, q_to_pin(q), fid, LWA).copy()

    def frame_Jdot_v(self, q: np.ndarray, v: np.ndarray, name: str) -> np.ndarray:
        """(6,) classical acceleration of the frame at vdot = 0, world axes, [linear; angular]."""
        fid = self.frame_id(name)
        pin.forwardKinematics(self.model, self.data, q_to_pin(q), v, np.zeros(self.nv))
        pin.updateFramePlacements(self.model, self.data)
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, fid, LWA)
        return np.concatenate([acc.linear, acc.angular])

    def com(self, q: np.ndarray) -> np.ndarray:
        """(3,) world centre of mass."""
        return pin.centerOfMass(self.model, self.data, q_to_pin(q)).copy()

    def J_com(self, q: np.ndarray) -> np.ndarray:
        """(3, nv) CoM Jacobian."""
        return pin.jacobianCenterOfMass(self.model, self.data, q_to_pin(q)).copy()

    def Jdot_v_com(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(3,) CoM acceleration at vdot = 0."""
        pin.centerOfMass(self.model, self.data, q_to_pin(q), v, np.zeros(self.nv))
        return self.data.acom[0].copy()

    def Ag(self, q: np.ndarray) -> np.ndarray:
        """(6, nv) centroidal momentum matrix, [linear; angular] about the CoM, world axes."""
        return pin.computeCentroidalMap(self.model, self.data, q_to_pin(q)).copy()

    def dAg_v(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(6,) dAg/dt @ v.

        On a fresh Data: in Pinocchio 4.1, computeCentroidalMapTimeVariation reads a stale
        ``data.vcom`` left by an earlier centerOfMass(q', v') (or
        computeCentroidalMomentumTimeVariation) at another state, and returns a wrong dAg.
        """
        data = self.model.createData()
        pin.computeCentroidalMapTimeVariation(self.model, data, q_to_pin(q), v)
        return data.dAg @ v

    def total_mass(self) -> float:
        return float(pin.computeTotalMass(self.model))


# ---------------------------------------------------------------- MuJoCo


class MjRef:
    """MuJoCo reference quantities in our conventions, for one compiled model."""

    def __init__(self, mj_model: mujoco.MjModel) -> None:
        self.model = mj_model
        self.data = mujoco.MjData(mj_model)
        self.nv = mj_model.nv

    def _set(self, q: np.ndarray, v: np.ndarray | None = None) -> np.ndarray:
        """Set the state, run mj_forward, return T(q)."""
        T = T_matrix(q, self.nv)
        self.data.qpos[:] = q
        self.data.qvel[:] = 0.0 if v is None else T @ v
        mujoco.mj_forward(self.model, self.data)
        return T

    def _M_mj(self) -> np.ndarray:
        M = np.zeros((self.nv, self.nv))
        mujoco.mj_fullM(self.model, self.data, M)
        return M

    def M(self, q: np.ndarray) -> np.ndarray:
        """T^T M_mj T (mj_fullM, armature included)."""
        T = self._set(q)
        return T.T @ self._M_mj() @ T

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C v + G in our coordinates: T^T (qfrc_bias + M_mj Tdot v)."""
        T = self._set(q, v)
        return T.T @ (self.data.qfrc_bias + self._M_mj() @ Tdot_v(q, v))

    def _target(self, name: str) -> tuple[str, int]:
        sid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, name)
        if sid >= 0:
            return "site", sid
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid >= 0:
            return "body", bid
        raise KeyError(name)

    def placement(self, q: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(world position, world <- frame rotation) of a site or body frame."""
        self._set(q)
        kind, i = self._target(name)
        if kind == "site":
            return self.data.site_xpos[i].copy(), self.data.site_xmat[i].reshape(3, 3).copy()
        return self.data.xpos[i].copy(), self.data.xmat[i].reshape(3, 3).copy()

    def _jac_mj(self, name: str) -> tuple[np.ndarray, np.ndarray, int]:
        """[jacp; jacr] (MuJoCo qvel coordinates), frame point, body id; state already set."""
        kind, i = self._target(name)
        jacp, jacr = np.zeros((3, self.nv)), np.zeros((3, self.nv))
        if kind == "site":
            mujoco.mj_jacSite(self.model, self.data, jacp, jacr, i)
            return np.vstack([jacp, jacr]), self.data.site_xpos[i].copy(), self.model.site_bodyid[i]
        mujoco.mj_jacBody(self.model, self.data, jacp, jacr, i)
        return np.vstack([jacp, jacr]), self.data.xpos[i].copy(), i

    def frame_J(self, q: np.ndarray, name: str) -> np.ndarray:
        """6 x nv frame Jacobian in our coordinates: [jacp; jacr] T."""
        T = self._set(q)
        J, _, _ = self._jac_mj(name)
        return J @ T

    def frame_Jdot_v(self, q: np.ndarray, v: np.ndarray, name: str) -> np.ndarray:
        """(6,) classical acceleration at vdot = 0: Jdot_mj T v + J_mj Tdot v (mj_jacDot)."""
        T = self._set(q, v)
        J, point, body = self._jac_mj(name)
        jdp, jdr = np.zeros((3, self.nv)), np.zeros((3, self.nv))
        mujoco.mj_jacDot(self.model, self.data, jdp, jdr, point, body)
        return np.vstack([jdp, jdr]) @ (T @ v) + J @ Tdot_v(q, v)

    def inverse_dynamics(
        self,
        q: np.ndarray,
        v: np.ndarray,
        vdot: np.ndarray,
        f_ext: Mapping[str, np.ndarray] | None = None,
    ) -> np.ndarray:
        """T^T (M_mj qacc + qfrc_bias - qfrc_ext); qacc = T vdot + Tdot v; mj_applyFT wrenches."""
        T = self._set(q, v)
        qacc = T @ vdot + Tdot_v(q, v)
        qfrc = np.zeros(self.nv)
        for name, w in (f_ext or {}).items():
            kind, i = self._target(name)
            point = self.data.site_xpos[i] if kind == "site" else self.data.xpos[i]
            body = self.model.site_bodyid[i] if kind == "site" else i
            w = np.asarray(w, dtype=float)
            mujoco.mj_applyFT(self.model, self.data, w[0:3], w[3:6], point, body, qfrc)
        return T.T @ (self._M_mj() @ qacc + self.data.qfrc_bias - qfrc)

    @property
    def root_body(self) -> int:
        """Body id of the free-joint body."""
        return next(b for b in range(1, self.model.nbody) if self.model.body_jntnum[b] > 0)

    def com(self, q: np.ndarray) -> np.ndarray:
        """World CoM of the floating tree (subtree of the free body)."""
        self._set(q)
        return self.data.subtree_com[self.root_body].copy()

    def J_com(self, q: np.ndarray) -> np.ndarray:
        """(3, nv) CoM Jacobian in our coordinates (mj_jacSubtreeCom of the free body, @ T)."""
        T = self._set(q)
        jacp = np.zeros((3, self.nv))
        mujoco.mj_jacSubtreeCom(self.model, self.data, jacp, self.root_body)
        return jacp @ T

    def total_mass(self) -> float:
        """Mass of the floating tree."""
        return float(self.model.body_subtreemass[self.root_body])


def mj_frame_names(mj_model: mujoco.MjModel) -> set[str]:
    """Every site and every body of the floating tree (world-welded static bodies excluded)."""
    names = set()
    for b in range(1, mj_model.nbody):
        root = mj_model.body_rootid[b]
        if mj_model.body_jntnum[root] > 0:  # in a floating tree
            names.add(mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_BODY, b))
    for s in range(mj_model.nsite):
        if mj_model.body_jntnum[mj_model.body_rootid[mj_model.site_bodyid[s]]] > 0:
            names.add(mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_SITE, s))
    return names


# ---------------------------------------------------------------- comparisons


def assert_close(ours: Any, ref: Any, rtol: float = 1e-9, what: str = "") -> float:
    """Assert ``||ours - ref|| / max(||ref||, 1) <= rtol`` and return that relative error.

    Norms are Frobenius (2-norm of vectors), so one number covers a whole matrix; the
    ``max(., 1)`` floor makes it an absolute error for quantities smaller than one (a
    Jacobian column of a joint that barely moves the frame, a near-zero bias). Shapes must
    match exactly. ``what`` labels the quantity, model and state in the failure message.
    """
    ours = np.asarray(ours, dtype=float)
    ref = np.asarray(ref, dtype=float)
    assert ours.shape == ref.shape, f"{what}: shape {ours.shape}, expected {ref.shape}"
    err = rel_err(ours, ref)
    assert err <= rtol, f"{what}: relative error {err:.3e} > {rtol:.1e}"
    return err


def rel_err(ours: Any, ref: Any) -> float:
    """``||ours - ref|| / max(||ref||, 1)`` (Frobenius), the measure of :func:`assert_close`."""
    ours = np.asarray(ours, dtype=float)
    ref = np.asarray(ref, dtype=float)
    return float(np.linalg.norm(ours - ref) / max(np.linalg.norm(ref), 1.0))


class Worst:
    """Tracks the worst relative error over a loop and asserts it once, at the end.

    A failure message names the quantity, the model, the state index (``case.states[i]``
    reproduces it) and any extra label (a frame name), with the worst error found.
    """

    def __init__(self, what: str, rtol: float = 1e-9) -> None:
        self.what, self.rtol = what, rtol
        self.err, self.where = 0.0, ""
        self.n = 0

    def add(self, ours: Any, ref: Any, where: str) -> None:
        ours = np.asarray(ours, dtype=float)
        ref = np.asarray(ref, dtype=float)
        assert ours.shape == ref.shape, f"{self.what} {where}: shape {ours.shape} != {ref.shape}"
        err = rel_err(ours, ref)
        self.n += 1
        if not err <= self.err:  # also catches NaN
            self.err, self.where = err, where
            if not np.isfinite(err):
                self.check()

    def check(self) -> None:
        assert self.err <= self.rtol, (
            f"{self.what}: max relative error {self.err:.3e} > {self.rtol:.1e} "
            f"at {self.where} ({self.n} comparisons)"
        )


@dataclass
class Case:
    """One model, its references, and the random states the loop tests share."""

    name: str
    path: Path
    mj: mujoco.MjModel
    pin: PinRef
    mjref: MjRef
    states: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
    _ours: Any = field(default=None, repr=False)
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def ours(self) -> Any:
        """Our ``RobotModel``, built from the same file on first use."""
        if self._ours is None:
            from coex_ctrl.model import RobotModel

            self._ours = RobotModel.from_mjcf(self.path)
        return self._ours

    def kin(self, i: int) -> Any:
        """``kinematics.compute`` at ``states[i]`` (all frames), computed once per session."""
        key = ("kin", i)
        if key not in self._cache:
            from coex_ctrl import kinematics

            q, v, _ = self.states[i]
            self._cache[key] = kinematics.compute(self.ours, q, v)
        return self._cache[key]

    def mne(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """``dynamics.mne`` at ``states[i]``, computed once per session."""
        key = ("mne", i)
        if key not in self._cache:
            from coex_ctrl import dynamics

            q, v, _ = self.states[i]
            self._cache[key] = dynamics.mne(self.ours, q, v)
        return self._cache[key]

    def M(self, i: int) -> np.ndarray:
        """``dynamics.mass_matrix`` at ``states[i]``, computed once per session."""
        key = ("M", i)
        if key not in self._cache:
            from coex_ctrl import dynamics

            self._cache[key] = dynamics.mass_matrix(self.ours, self.states[i][0])
        return self._cache[key]

    def label(self, i: int, extra: str = "") -> str:
        return f"model {self.name}, state {i}" + (f", {extra}" if extra else "")
