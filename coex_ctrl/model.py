"""The rigid-body model the controller computes with, read once from an MJCF file.

:class:`RobotModel` holds plain numpy arrays: for every *link* (a body that owns a
joint, plus the floating base) its parent, joint type and axis, the tree transform
``X_T(i)`` of the seed's Table III/IV, and its spatial inertia; and every named frame
(MJCF sites and bodies) as a fixed placement on a link. It is the only place where the
controller reads MJCF, and it never keeps a simulator state.

Link frames. The base link's frame is the free-joint body frame. A jointed body's link
frame has the body's orientation and its origin at the joint anchor (MJCF ``joint/@pos``),
so the joint axis passes through the link origin. Bodies without a joint are welded to
their parent: their mass is merged into the parent link and their sites and own frame stay
available as frames.

Indices. Link 0 is the floating base; links 1..N follow MuJoCo's body order, so a parent
always precedes its children. Link ``i >= 1`` owns generalized velocity ``6 + i - 1`` and
configuration entry ``7 + i - 1``; both match MuJoCo's ``qvel``/``qpos`` layout.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from coex_ctrl.spatial import quat_to_rot, spatial_inertia

__all__ = ["Frame", "RobotModel"]

HINGE = 0
SLIDE = 1
_JOINT_TYPE_NAMES = {
    mujoco.mjtJoint.mjJNT_FREE: "free",
    mujoco.mjtJoint.mjJNT_BALL: "ball",
    mujoco.mjtJoint.mjJNT_SLIDE: "slide",
    mujoco.mjtJoint.mjJNT_HINGE: "hinge",
}


@dataclass(frozen=True)
class Frame:
    """A named frame rigidly attached to a link.

    Attributes:
        link: index of the link it moves with.
        rotation: 3 x 3 rotation link <- frame.
        position: frame origin in link coordinates, m.
    """

    link: int
    rotation: np.ndarray
    position: np.ndarray


@dataclass(frozen=True)
class RobotModel:
    """A floating-base kinematic tree of hinge and slide joints, as numpy arrays.

    Construct with :meth:`from_mjcf` or :meth:`from_mujoco`. Arrays indexed by link have
    ``n_links = N + 1`` rows (row 0 is the floating base, whose joint entries are unused).

    Attributes:
        name: model name from the MJCF.
        link_names: MJCF body name of every link.
        joint_names: name of the joint of links 1..N, in generalized-velocity order.
        parent: parent link index (-1 for the base).
        joint_type: ``HINGE`` or ``SLIDE`` (base entry unused).
        axis: joint axis in link coordinates (unit vector).
        tree_rotation: 3 x 3 rotation parent link <- link at zero joint displacement.
        tree_position: link origin in parent link coordinates, m.
        q_ref: joint position at which the body has its MJCF placement (MJCF ``ref``).
        mass: link mass including welded bodies, kg.
        com: link CoM in link coordinates, m.
        inertia: 6 x 6 spatial inertia about the link origin, link coordinates,
            Featherstone order [angular; linear].
        armature: (nv,) reflected rotor inertia added to the mass-matrix diagonal
            (kg m^2 or kg); zero on the base.
        q_lower, q_upper: (nv - 6,) joint ranges (rad or m), infinite when unlimited.
        tau_limit: (nv - 6,) torque (N m) or force (N) limit of the joint's motor(s),
            infinite when no limited motor drives the joint.
        frames: name -> :class:`Frame` for every site and body of the tree.
        gravity: (3,) gravitational acceleration in world axes, m/s^2.
        qpos0: (nq,) MuJoCo's default configuration.
    """

    name: str
    link_names: list[str]
    joint_names: list[str]
    parent: np.ndarray
    joint_type: np.ndarray
    axis: np.ndarray
    tree_rotation: np.ndarray
    tree_position: np.ndarray
    q_ref: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    armature: np.ndarray
    q_lower: np.ndarray
    q_upper: np.ndarray
    tau_limit: np.ndarray
    frames: dict[str, Frame]
    gravity: np.ndarray
    qpos0: np.ndarray
    total_mass: float = field(init=False)
    _frame_arrays: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "total_mass", float(self.mass.sum()))

    # ----------------------------------------------------------------- sizes
    @property
    def n_links(self) -> int:
        """Number of links, the floating base included."""
        return len(self.link_names)

    @property
    def nq(self) -> int:
        """Configuration size: 7 for the base (position, quaternion w x y z) plus joints."""
        return self.n_links + 6

    @property
    def nv(self) -> int:
        """Velocity size: 6 for the base twist plus one per joint."""
        return self.n_links + 5

    @property
    def frame_names(self) -> list[str]:
        """Names of every frame (bodies and sites of the tree)."""
        return list(self.frames)

    def q_neutral(self) -> np.ndarray:
        """MuJoCo's default configuration ``qpos0`` (a copy)."""
        return self.qpos0.copy()

    # ------------------------------------------------------------ validation
    def check_q(self, q: np.ndarray) -> np.ndarray:
        """Validated configuration as a float array, with its quaternion normalised.

        Raises:
            ValueError: wrong length, non-finite entries, or a zero quaternion.
        """
        q = self.check_vector(q, "q", self.nq)
        norm = np.linalg.norm(q[3:7])
        if norm < 1e-9:
            raise ValueError(
                f"q[3:7] is the base quaternion (w x y z); got a zero quaternion {q[3:7]}"
            )
        if abs(norm - 1.0) > 1e-12:
            q = q.copy()
            q[3:7] /= norm
        return q

    @staticmethod
    def check_vector(x: np.ndarray, name: str, size: int) -> np.ndarray:
        """``x`` as a float vector of length ``size`` with finite entries, else ValueError."""
        arr = np.asarray(x, dtype=float)
        if arr.shape != (size,):
            raise ValueError(f"{name} must have shape ({size},); got shape {arr.shape}")
        if not np.isfinite(arr).all():
            bad = np.flatnonzero(~np.isfinite(arr))
            raise ValueError(f"{name} has non-finite entries at indices {bad.tolist()}")
        return arr

    def frame_arrays(self, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The frames ``names`` as arrays ``(link, rotation, position)``: (k,) link indices,
        (k, 3, 3) rotations link <- frame and (k, 3) origins in link coordinates, m.
        Built once per tuple of names; ValueError on an unknown frame."""
        arrays = self._frame_arrays.get(names)
        if arrays is None:
            frames = [self.frame(name) for name in names]
            arrays = (
                np.array([f.link for f in frames], dtype=np.int64),
                np.array([f.rotation for f in frames], dtype=float).reshape(-1, 3, 3),
                np.array([f.position for f in frames], dtype=float).reshape(-1, 3),
            )
            self._frame_arrays[names] = arrays
        return arrays

    def frame(self, name: str) -> Frame:
        """The frame called ``name``, else ValueError listing the known frames."""
        try:
            return self.frames[name]
        except KeyError:
            raise ValueError(
                f"unknown frame {name!r}; model {self.name!r} has frames {sorted(self.frames)}"
            ) from None

    # ---------------------------------------------------------- construction
    @classmethod
    def from_mjcf(cls, path: str | Path) -> RobotModel:
        """Read an MJCF file (compiled by MuJoCo) into a :class:`RobotModel`.

        Raises:
            FileNotFoundError: the file does not exist.
            ValueError: MuJoCo cannot compile it, or it is not one floating tree of hinge
                and slide joints (see :meth:`from_mujoco`).
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"MJCF file not found: {path}")
        try:
            mj_model = mujoco.MjModel.from_xml_path(str(path))
        except ValueError as err:
            raise ValueError(f"MuJoCo could not load {path}: {err}") from err
        return cls.from_mujoco(mj_model)

    @classmethod
    def from_mujoco(cls, m: mujoco.MjModel) -> RobotModel:
        """Build from a compiled ``mujoco.MjModel``.

        The model must contain exactly one free joint, on a child of the world body, and
        below it a tree of bodies with at most one hinge or slide joint each. Other
        children of the world without joints (scenery) are ignored.

        Raises:
            ValueError: naming the offending body or joint.
        """
        body_name = [
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body#{b}" for b in range(m.nbody)
        ]

        def joint_label(j: int) -> str:
            return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint#{j}"

        # Find the floating root and check the shape of the tree.
        roots = []
        for b in range(1, m.nbody):
            n_jnt = int(m.body_jntnum[b])
            if n_jnt > 1:
                names = [joint_label(m.body_jntadr[b] + k) for k in range(n_jnt)]
                raise ValueError(
                    f"body {body_name[b]!r} has {n_jnt} joints {names}; expected at most one "
                    "joint per body (split it into a chain of bodies)"
                )
            if n_jnt == 0:
                continue
            j = int(m.body_jntadr[b])
            jtype = int(m.jnt_type[j])
            if jtype == mujoco.mjtJoint.mjJNT_FREE:
                if m.body_parentid[b] != 0:
                    raise ValueError(
                        f"free joint {joint_label(j)!r} is on body {body_name[b]!r}, which is "
                        "not a child of the world body; only the root may float"
                    )
                roots.append(b)
            elif jtype == mujoco.mjtJoint.mjJNT_BALL:
                raise ValueError(
                    f"joint {joint_label(j)!r} of body {body_name[b]!r} is a ball joint; "
                    "only hinge and slide joints are supported below the free joint"
                )
            elif m.body_rootid[b] == b or m.body_parentid[b] == 0:
                raise ValueError(
                    f"body {body_name[b]!r} is attached to the world by "
                    f"{_JOINT_TYPE_NAMES[jtype]} joint {joint_label(j)!r}; expected one "
                    "floating tree under a single free joint"
                )
        if len(roots) != 1:
            found = [body_name[b] for b in roots]
            raise ValueError(
                f"expected exactly one free joint (the floating base); found {len(roots)} "
                f"on bodies {found}"
            )
        root = roots[0]
        tree = [b for b in range(1, m.nbody) if m.body_rootid[b] == root]
        for b in range(1, m.nbody):
            if m.body_rootid[b] != root and m.body_jntnum[b] > 0:
                raise ValueError(
                    f"body {body_name[b]!r} has a joint but is not in the floating tree "
                    f"rooted at {body_name[root]!r}"
                )

        # Placement of every tree body in the frame of the link it moves with.
        link_of: dict[int, int] = {}
        body_rot: dict[int, np.ndarray] = {}  # link <- body
        body_pos: dict[int, np.ndarray] = {}  # body origin in link coordinates
        links: list[int] = []
        parent, jtype, axis, E_tree, r_tree, q_ref = [], [], [], [], [], []
        joint_names: list[str] = []
        q_lower, q_upper = [], []
        armature = [0.0] * 6

        for b in tree:
            R_local = quat_to_rot(m.body_quat[b])
            p_local = np.array(m.body_pos[b])
            if b == root:
                link_of[b] = 0
                body_rot[b], body_pos[b] = np.eye(3), np.zeros(3)
                links.append(b)
                parent.append(-1)
                jtype.append(HINGE)
                axis.append(np.zeros(3))
                E_tree.append(np.eye(3))
                r_tree.append(np.zeros(3))
                q_ref.append(0.0)
                continue
            pb = int(m.body_parentid[b])
            Rp, pp = body_rot[pb], body_pos[pb]
            R_in_parent_link = Rp @ R_local
            p_in_parent_link = pp + Rp @ p_local
            if m.body_jntnum[b] == 0:  # welded: moves with the parent's link
                link_of[b] = link_of[pb]
                body_rot[b], body_pos[b] = R_in_parent_link, p_in_parent_link
                continue
            j = int(m.body_jntadr[b])
            anchor = np.array(m.jnt_pos[j])
            i = len(links)
            link_of[b] = i
            links.append(b)
            body_rot[b], body_pos[b] = np.eye(3), -anchor
            parent.append(link_of[pb])
            jtype.append(HINGE if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE else SLIDE)
            axis.append(np.array(m.jnt_axis[j]) / np.linalg.norm(m.jnt_axis[j]))
            E_tree.append(R_in_parent_link)
            r_tree.append(p_in_parent_link + R_in_parent_link @ anchor)
            q_ref.append(float(m.qpos0[m.jnt_qposadr[j]]))
            joint_names.append(joint_label(j))
            limited = bool(m.jnt_limited[j])
            q_lower.append(float(m.jnt_range[j, 0]) if limited else -np.inf)
            q_upper.append(float(m.jnt_range[j, 1]) if limited else np.inf)
            armature.append(float(m.dof_armature[m.jnt_dofadr[j]]))
            expected_q, expected_v = 7 + i - 1, 6 + i - 1
            if m.jnt_qposadr[j] != expected_q or m.jnt_dofadr[j] != expected_v:
                raise ValueError(
                    f"joint {joint_label(j)!r} has qpos address {m.jnt_qposadr[j]} and dof "
                    f"address {m.jnt_dofadr[j]}; expected {expected_q} and {expected_v} "
                    "(the floating tree must be the model's only jointed tree)"
                )

        # Spatial inertia of every link, welded bodies merged (about the link origin).
        n_links = len(links)
        inertia = np.zeros((n_links, 6, 6))
        mass = np.zeros(n_links)
        first_moment = np.zeros((n_links, 3))
        for b in tree:
            i = link_of[b]
            R_bl, p_bl = body_rot[b], body_pos[b]
            R_inertia = R_bl @ quat_to_rot(m.body_iquat[b])
            I_com = R_inertia @ np.diag(m.body_inertia[b]) @ R_inertia.T
            c = p_bl + R_bl @ m.body_ipos[b]
            inertia[i] += spatial_inertia(float(m.body_mass[b]), c, I_com)
            mass[i] += m.body_mass[b]
            first_moment[i] += m.body_mass[b] * c
        com = np.divide(
            first_moment, mass[:, None], out=np.zeros_like(first_moment), where=mass[:, None] > 0
        )

        # Frames: bodies, then sites (a site wins a name clash).
        frames: dict[str, Frame] = {}
        for b in tree:
            frames[body_name[b]] = Frame(link_of[b], body_rot[b], body_pos[b])
        for s in range(m.nsite):
            b = int(m.site_bodyid[s])
            if b not in link_of:
                continue
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, s)
            if not name:
                continue
            R_bl, p_bl = body_rot[b], body_pos[b]
            frames[name] = Frame(
                link_of[b], R_bl @ quat_to_rot(m.site_quat[s]), p_bl + R_bl @ m.site_pos[s]
            )

        # Motor limits per joint (joint-transmission actuators).
        tau_limit = np.full(n_links - 1, np.inf)
        dof_of_joint = {int(m.body_jntadr[b]): link_of[b] - 1 for b in links[1:]}
        for a in range(m.nu):
            if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
                continue
            k = dof_of_joint.get(int(m.actuator_trnid[a, 0]))
            if k is None or not m.actuator_ctrllimited[a]:
                continue
            gear = abs(float(m.actuator_gear[a, 0]))
            limit = gear * float(np.max(np.abs(m.actuator_ctrlrange[a])))
            tau_limit[k] = limit if np.isinf(tau_limit[k]) else tau_limit[k] + limit

        return cls(
            name=bytes(m.names).split(b"\0", 1)[0].decode() or "model",
            link_names=[body_name[b] for b in links],
            joint_names=joint_names,
            parent=np.array(parent, dtype=int),
            joint_type=np.array(jtype, dtype=int),
            axis=np.array(axis),
            tree_rotation=np.array(E_tree),
            tree_position=np.array(r_tree),
            q_ref=np.array(q_ref),
            mass=mass,
            com=com,
            inertia=inertia,
            armature=np.array(armature),
            q_lower=np.array(q_lower),
            q_upper=np.array(q_upper),
            tau_limit=tau_limit,
            frames=frames,
            gravity=np.array(m.opt.gravity),
            qpos0=np.array(m.qpos0),
        )
