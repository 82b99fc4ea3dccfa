"""Pushes: the paper's smoothed pulse delivers its impulse, as MuJoCo integrates it."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from coex_ctrl.models import EXO_XML as COEX
from sim.disturbances import PAPER_PUSHES, Push, PushSchedule


def _floating_exo() -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The exo alone, no gravity and no floor: only the push changes its momentum."""
    m = mujoco.MjModel.from_xml_path(str(COEX))
    m.opt.gravity[:] = 0.0
    return m, mujoco.MjData(m)


def test_paper_push_delivers_10_Ns_to_the_pelvis() -> None:
    """200 N x 0.05 s with 10 ms edges: the momentum MuJoCo integrates grows by 10.0 N s ± 2 %,
    and the applied xfrc_applied integrates to the same impulse."""
    m, d = _floating_exo()
    push = Push("pelvis", (200.0, 0.0, 0.0), start=0.02, duration=0.05, edge=0.01)
    schedule = PushSchedule(m, [push])
    pelvis = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    mass = float(np.sum(m.body_mass))
    received = np.zeros(3)
    while d.time < 0.3:
        schedule.apply(d, d.time, d.time + m.opt.timestep)
        received += d.xfrc_applied[pelvis, :3] * m.opt.timestep
        mujoco.mj_step(m, d)
    mujoco.mj_subtreeVel(m, d)
    momentum = mass * d.subtree_linvel[pelvis]
    assert momentum[0] == pytest.approx(10.0, rel=0.02)
    np.testing.assert_allclose(momentum[1:], 0.0, atol=1e-3)  # integrator drift, 1e-4 of it
    # 0.3 s covers 23 edge time constants after the pulse: all but e^-23 of the area.
    np.testing.assert_allclose(received, push.impulse, rtol=1e-9)


def test_push_profile_has_the_area_of_the_pulse() -> None:
    """mean_force held over any partition of time delivers exactly force x duration."""
    push = PAPER_PUSHES[1]
    edges = np.concatenate(([0.0], np.sort(np.random.default_rng(0).uniform(7.0, 9.0, 300)), [20]))
    total = sum(push.mean_force(a, b) * (b - a) for a, b in zip(edges[:-1], edges[1:], strict=True))
    np.testing.assert_allclose(total, push.impulse, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(push.impulse, [0.0, -10.0, 0.0])


def test_paper_schedule_matches_the_protocol() -> None:
    """Four 10 N s pushes on the pelvis: +x 5.61 s, -y 7.41 s, -x 10.61 s, +y 12.41 s."""
    starts = [p.start for p in PAPER_PUSHES]
    directions = [tuple(np.sign(p.force).astype(int)) for p in PAPER_PUSHES]
    assert starts == [5.61, 7.41, 10.61, 12.41]
    assert directions == [(1, 0, 0), (0, -1, 0), (-1, 0, 0), (0, 1, 0)]
    assert all(p.body == "pelvis" and p.edge == 0.01 for p in PAPER_PUSHES)
    assert all(np.linalg.norm(p.impulse) == pytest.approx(10.0) for p in PAPER_PUSHES)


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [({"duration": 0.0}, "duration"), ({"edge": -0.1}, "edge"), ({"start": -1.0}, "start")],
)
def test_bad_push_is_refused(kwargs: dict, word: str) -> None:
    args = {"body": "pelvis", "force": (1.0, 0.0, 0.0), "start": 0.0, "duration": 0.05} | kwargs
    with pytest.raises(ValueError, match=word):
        Push(**args)


def test_push_on_unknown_body_is_refused() -> None:
    m, _ = _floating_exo()
    with pytest.raises(ValueError, match="nope"):
        PushSchedule(m, [Push("nope", (1.0, 0.0, 0.0), 0.0, 0.05)])
