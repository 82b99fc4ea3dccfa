"""Shared fixtures of the reference tests.

``case`` is parametrised over the two models every comparison runs on:

- ``coex``: ``coex_ctrl/models/coex.xml`` (the exo: free base + 8 hinges), skipped while absent;
- ``random_tree``: :func:`random_tree.random_tree_mjcf` with a fixed seed (hinges and
  slides, offset joints, full inertias, a welded body), written to a temporary file
  because Pinocchio's MJCF reader needs a path.

A :class:`reference.Case` carries the MuJoCo model, the Pinocchio and MuJoCo references, a fixed
list of random states (same for every test: ``SEED``) and, lazily, our ``RobotModel``,
so the reference-agreement tests run even before the implementation imports.

``settled`` is the simulated world standing, its feet loaded (the sensor and fault tests).
"""

from __future__ import annotations

import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from random_tree import write_random_tree  # noqa: E402
from reference import Case, MjRef, PinRef, random_state  # noqa: E402

from coex_ctrl.models import EXO_XML as COEX_XML  # noqa: E402

SEED = 20240917  # every random draw of these tests derives from it
TREE_SEED = 7  # the shape of the random tree
N_STATES = 200  # random states per model in every loop test


def _make_case(name: str, path: Path) -> Case:
    mj = mujoco.MjModel.from_xml_path(str(path))
    rng = np.random.default_rng(SEED)
    states = [random_state(mj, rng) for _ in range(N_STATES)]
    return Case(name, path, mj, PinRef(path), MjRef(mj), states)


@pytest.fixture(scope="session")
def random_tree_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The random tree's MJCF, written to a temporary file."""
    return write_random_tree(tmp_path_factory.mktemp("random_tree"), TREE_SEED)


@pytest.fixture(scope="session", params=["coex", "random_tree"])
def case(request: pytest.FixtureRequest, random_tree_path: Path) -> Case:
    """Each comparison test runs once on the Co-Ex model and once on the random tree."""
    if request.param == "coex":
        if not COEX_XML.exists():
            pytest.skip(f"{COEX_XML} not written yet")
        return _make_case("coex", COEX_XML)
    return _make_case("random_tree", random_tree_path)


@pytest.fixture
def rng() -> np.random.Generator:
    """A generator with the fixed seed: every test draws the same numbers on every run."""
    return np.random.default_rng(SEED)


@pytest.fixture(scope="module")
def settled():
    """Wearer 2 standing in the simulated world, joints held by a stiff PD for 0.5 s so
    the feet are loaded (the sensor and fault tests)."""
    from coex_ctrl.wearer import study_wearer
    from sim.world import build_world, standing_pose

    world = build_world(study_wearer(2))
    q0 = standing_pose(world.robot)
    world.reset(q0)
    m, d = world.model, world.data
    for _ in range(500):
        d.ctrl[:] = 3000.0 * (q0[7:] - d.qpos[7:]) - 100.0 * d.qvel[6:] + d.qfrc_bias[6:]
        mujoco.mj_step(m, d)
    return world
