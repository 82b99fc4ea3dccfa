"""A randomly shaped floating tree, written as MJCF, for the reference tests.

The Co-Ex model is a symmetric biped whose joint axes are aligned with its body axes and
whose bodies have diagonal inertias: many bugs (a transposed rotation, a missing joint
offset, a dropped product of inertia) cancel out on it. This tree breaks every symmetry
the exo has:

- a free root body with ``n_branches`` branches of different depths (one of depth >= 3);
- ``n_joints`` one-DoF joints mixing hinges and slides (at least 3 slides);
- random body positions and orientations, random joint ``pos`` offsets inside the body
  and random unit axes that are not aligned with any body axis;
- offset centres of mass and full inertia tensors ``R diag(a, b, c) R^T`` whose principal
  moments satisfy the triangle inequality (MuJoCo rejects the others);
- one jointless body with mass in the middle of the deepest branch (welded to its
  parent), carrying a site;
- random joint ``armature``, a ``range`` on every joint (hinges +-1.5 rad, slides
  +-0.2 m), several sites, default gravity.

Every body has an explicit ``<inertial>``, so MuJoCo and Pinocchio read the same
inertias. Names: bodies ``b<i>`` (the root is ``base``, the welded body ``weld``),
joints ``j<i>``, sites ``s_<body>``; one exception on purpose: the leaf of the last branch
carries a second site named like its parent body, so the frame of that name is the site
(the API's rule "a site wins"), on another link than the body of the same name.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HINGE_RANGE = 1.5  # rad
SLIDE_RANGE = 0.2  # m


def _fmt(x: np.ndarray | list[float]) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.ravel(x))


def _random_rotation(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A uniformly random rotation, as (quaternion w x y z, matrix)."""
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    if quat[0] < 0:
        quat = -quat
    w, x, y, z = quat
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    return quat, R


def _random_axis(rng: np.random.Generator) -> np.ndarray:
    """A random unit vector at least ~18 degrees away from every body axis."""
    while True:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        if np.max(np.abs(axis)) < 0.95:
            return axis


def _random_inertial(rng: np.random.Generator, indent: str) -> str:
    """An ``<inertial>`` with an offset CoM and a full, physically valid inertia tensor."""
    mass = rng.uniform(0.5, 3.0)
    a, b = rng.uniform(0.01, 0.05, size=2)
    # c inside (|a - b|, a + b) with a margin: strict triangle inequality
    lo, hi = abs(a - b), a + b
    c = rng.uniform(lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo))
    _, R = _random_rotation(rng)
    inertia = R @ np.diag([a, b, c]) @ R.T
    full = [*np.diag(inertia), inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    com = rng.uniform(-0.05, 0.05, size=3)
    return f'{indent}<inertial pos="{_fmt(com)}" mass="{mass:.17g}" fullinertia="{_fmt(full)}"/>\n'


def _branch_lengths(n_branches: int, n_joints: int) -> list[int]:
    """Joints per branch: all branches get >= 1, the first gets the most (>= 3 with the weld)."""
    if n_branches < 1 or n_joints < n_branches + 2:
        raise ValueError("need n_branches >= 1 and n_joints >= n_branches + 2")
    lengths = [1] * n_branches
    for _ in range(n_joints - n_branches):
        lengths[0 if lengths[0] < 3 else int(np.argmin(lengths))] += 1
    return lengths


def random_tree_mjcf(seed: int, n_branches: int = 3, n_joints: int = 10) -> str:
    """MJCF text of a random floating tree (see the module docstring), reproducible by seed."""
    rng = np.random.default_rng(seed)
    lengths = _branch_lengths(n_branches, n_joints)

    n_slides = max(3, n_joints // 3)
    kinds = ["slide"] * n_slides + ["hinge"] * (n_joints - n_slides)
    rng.shuffle(kinds)
    # the first joint of every branch is a hinge, so no branch is a mere prismatic chain
    starts = np.cumsum([0, *lengths[:-1]])
    for s in starts:
        if kinds[s] == "slide":
            swap = next(i for i in range(n_joints) if kinds[i] == "hinge" and i not in starts)
            kinds[s], kinds[swap] = kinds[swap], kinds[s]

    root_quat, _ = _random_rotation(rng)
    root_pos = np.array([0.0, 0.0, 1.0]) + rng.uniform(-0.2, 0.2, size=3)
    out = [
        f'<mujoco model="random_tree_{seed}">\n',
        '  <compiler angle="radian" autolimits="true"/>\n',
        "  <worldbody>\n",
        '    <geom name="floor" type="plane" size="5 5 0.1"/>\n',
        f'    <body name="base" pos="{_fmt(root_pos)}" quat="{_fmt(root_quat)}">\n',
        '      <freejoint name="root"/>\n',
        _random_inertial(rng, "      "),
        f'      <site name="s_base" pos="{_fmt(rng.uniform(-0.1, 0.1, 3))}"/>\n',
    ]

    j = 0
    for branch, length in enumerate(lengths):
        closes = []
        indent = "      "
        for k in range(length):
            if branch == 0 and k == 2:
                # the jointless body in the middle of the deepest branch
                quat, _ = _random_rotation(rng)
                out.append(
                    f'{indent}<body name="weld" pos="{_fmt(rng.uniform(-0.3, 0.3, 3))}" '
                    f'quat="{_fmt(quat)}">\n'
                )
                out.append(_random_inertial(rng, indent + "  "))
                out.append(
                    f'{indent}  <site name="s_weld" pos="{_fmt(rng.uniform(-0.1, 0.1, 3))}" '
                    f'quat="{_fmt(_random_rotation(rng)[0])}"/>\n'
                )
                closes.append(f"{indent}</body>\n")
                indent += "  "
            quat, _ = _random_rotation(rng)
            name = f"b{j}"
            out.append(
                f'{indent}<body name="{name}" pos="{_fmt(rng.uniform(-0.3, 0.3, 3))}" '
                f'quat="{_fmt(quat)}">\n'
            )
            kind = kinds[j]
            rng_lim = HINGE_RANGE if kind == "hinge" else SLIDE_RANGE
            out.append(
                f'{indent}  <joint name="j{j}" type="{kind}" '
                f'pos="{_fmt(rng.uniform(-0.05, 0.05, 3))}" axis="{_fmt(_random_axis(rng))}" '
                f'range="{-rng_lim} {rng_lim}" armature="{rng.uniform(0.01, 0.1):.17g}"/>\n'
            )
            out.append(_random_inertial(rng, indent + "  "))
            if k == length - 1 or k % 2 == 1:
                out.append(
                    f'{indent}  <site name="s_{name}" pos="{_fmt(rng.uniform(-0.1, 0.1, 3))}" '
                    f'quat="{_fmt(_random_rotation(rng)[0])}"/>\n'
                )
            if branch == len(lengths) - 1 and k == length - 1:
                # a site named like the parent body: the site must win the name
                shared = f"b{j - 1}" if k > 0 else "base"
                out.append(
                    f'{indent}  <site name="{shared}" pos="{_fmt(rng.uniform(-0.1, 0.1, 3))}" '
                    f'quat="{_fmt(_random_rotation(rng)[0])}"/>\n'
                )
            closes.append(f"{indent}</body>\n")
            indent += "  "
            j += 1
        out.extend(reversed(closes))
    out += ["    </body>\n", "  </worldbody>\n", "</mujoco>\n"]
    return "".join(out)


def write_random_tree(directory: Path, seed: int, **kwargs: int) -> Path:
    """Write ``random_tree_mjcf(seed, **kwargs)`` to ``directory`` and return the file path."""
    path = Path(directory) / f"random_tree_{seed}.xml"
    path.write_text(random_tree_mjcf(seed, **kwargs))
    return path
