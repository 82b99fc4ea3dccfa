"""Gait generation: footstep plan, ZMP reference, preview control, swing trajectories."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import Delaunay

from coex_ctrl.gait import (
    GaitParameters,
    PreviewController,
    com_height,
    plan_footsteps,
    shift_steps,
    swing_trajectory,
    zmp_reference,
)

LEFT0 = np.array([0.0, 0.088])
RIGHT0 = np.array([0.0, -0.088])
HALF_SOLE = np.array([0.125, 0.07])  # half sizes of the 0.25 x 0.14 m sole rectangle, m
DT = 0.005


@pytest.fixture(scope="module")
def plan():
    return plan_footsteps(GaitParameters(), LEFT0, RIGHT0)


@pytest.fixture(scope="module")
def walk(plan):
    t = np.arange(0.0, plan.duration, DT)
    ref = zmp_reference(plan, t)
    com, vel, acc, zmp = PreviewController(0.99, DT).com_trajectory(ref, 0.5 * (LEFT0 + RIGHT0))
    return t, ref, com, vel, acc, zmp


def test_plan_steps_and_timings(plan):
    p = plan.params
    assert len(plan.steps) == p.n_steps
    sides = [step.side for step in plan.steps]
    assert sides == ["right", "left"] * (p.n_steps // 2)
    for k, step in enumerate(plan.steps):
        t_k = p.t_start + k * p.step_period
        assert step.t_liftoff == pytest.approx(t_k + 0.27)
        assert step.t_touchdown == pytest.approx(t_k + 0.6)
        lateral = 0.088 if step.side == "left" else -0.088
        assert step.position[1] == pytest.approx(lateral)
    xs = [step.position[0] for step in plan.steps]
    assert np.allclose(np.diff(xs)[:-1], p.step_length)
    assert xs[0] == pytest.approx(p.step_length)  # half step: the foot travels one length
    assert xs[-1] == pytest.approx(xs[-2])  # the last step lands beside the other foot
    # Each step starts where the same foot last landed.
    assert np.allclose(plan.steps[0].start, RIGHT0)
    assert np.allclose(plan.steps[1].start, LEFT0)
    for prev, step in zip(plan.steps, plan.steps[2:], strict=False):
        assert np.allclose(step.start, prev.position)


def test_plan_phases(plan):
    p = plan.params
    phases = plan.phases
    assert phases[0].kind == "double" and phases[0].t_begin == 0.0
    assert phases[0].t_end == pytest.approx(p.t_start)
    assert phases[-1].kind == "double"
    assert len(phases) == 2 + 2 * p.n_steps
    for a, b in zip(phases, phases[1:], strict=False):
        assert b.t_begin == pytest.approx(a.t_end)
    assert plan.duration == pytest.approx(p.t_start + (p.n_steps + 1) * p.step_period)
    final = plan.support_feet_at(plan.duration - 0.01)
    assert set(final) == {"left", "right"}
    assert final["left"][0] == pytest.approx(final["right"][0])
    midpoint_travel = 0.5 * (final["left"] + final["right"])[0]
    assert midpoint_travel == pytest.approx((p.n_steps - 1) * p.step_length)
    # Single supports: the stance foot is the one not swinging.
    for step in plan.steps:
        t_mid = 0.5 * (step.t_liftoff + step.t_touchdown)
        stance = "left" if step.side == "right" else "right"
        assert plan.phase_at(t_mid).kind == stance
        assert set(plan.support_feet_at(t_mid)) == {stance}
        assert plan.phase_at(step.t_liftoff - 0.01).kind == "double"
    assert plan.phase_at(-1.0) is phases[0]
    assert plan.phase_at(plan.duration + 1.0) is phases[-1]


def test_shift_steps_moves_the_footprints_from_one_on(plan):
    """Footprints 3 and after move by the offset, the earlier ones stay; every step still
    starts where its foot last landed; timing, sides and the phases' support feet follow;
    the ZMP reference steps through the moved feet; with a count, only that many move."""
    offset = np.array([-0.05, 0.0])
    moved = shift_steps(plan, 3, offset)
    for k, (old, new) in enumerate(zip(plan.steps, moved.steps, strict=True)):
        assert new.side == old.side and new.t_liftoff == old.t_liftoff
        assert new.t_touchdown == old.t_touchdown
        assert np.allclose(new.position, old.position + (offset if k >= 3 else 0.0))
    assert np.allclose(moved.steps[0].start, RIGHT0) and np.allclose(moved.steps[1].start, LEFT0)
    for prev, step in zip(moved.steps, moved.steps[2:], strict=False):
        assert np.allclose(step.start, prev.position)
    assert [(p.t_begin, p.kind) for p in moved.phases] == [(p.t_begin, p.kind) for p in plan.phases]
    step = moved.steps[3]
    t_mid = 0.5 * (step.t_liftoff + step.t_touchdown)
    later = moved.steps[4].t_liftoff + 0.01  # single support on footprint 3
    assert np.allclose(moved.support_feet_at(later)[step.side], step.position)
    stance = moved.steps[2]  # the other foot, on the unmoved footprint 2
    assert np.allclose(moved.support_feet_at(t_mid)[stance.side], stance.position)
    t = np.arange(0.0, moved.duration, DT)
    for ti, z in zip(t[::8], zmp_reference(moved, t)[::8], strict=True):
        assert _inside_support(z, moved.support_feet_at(ti)), ti
    one = shift_steps(plan, 3, offset, count=1)  # footprint 3 only: step 5 starts there
    assert np.allclose(one.steps[3].position, plan.steps[3].position + offset)
    assert np.allclose(one.steps[4].position, plan.steps[4].position)
    assert np.allclose(one.steps[5].position, plan.steps[5].position)
    assert np.allclose(one.steps[5].start, one.steps[3].position)
    with pytest.raises(ValueError, match="count must be >= 1 or None, got 0"):
        shift_steps(plan, 3, offset, count=0)
    with pytest.raises(ValueError, match=r"first must be a step index in \[0, 10\), got 10"):
        shift_steps(plan, 10, offset)
    with pytest.raises(ValueError, match="offset must be a finite"):
        shift_steps(plan, 0, np.array([np.nan, 0.0]))


def _inside_support(point: np.ndarray, feet: dict[str, np.ndarray]) -> bool:
    """Whether ``point`` is in the convex hull of the axis-aligned sole rectangles."""
    corners = np.array(
        [
            pos + np.array([sx, sy]) * HALF_SOLE
            for pos in feet.values()
            for sx in (-1, 1)
            for sy in (-1, 1)
        ]
    )
    return bool(Delaunay(corners).find_simplex(point, tol=1e-9) >= 0)


def test_zmp_reference_inside_support_and_continuous(plan, walk):
    t, ref = walk[0], walk[1]
    for ti, z in zip(t[::4], ref[::4], strict=True):
        assert _inside_support(z, plan.support_feet_at(ti)), ti
    # C1: smoothstep over 0.27 s between feet at most 0.27 m apart: the speed stays below
    # 1.5 * 0.27 / 0.27 m/s and changes by at most 6 * 0.27 / 0.27^2 m/s^2 * dt per sample.
    speed = np.diff(ref, axis=0) / DT
    assert np.linalg.norm(speed, axis=1).max() < 1.5
    assert np.linalg.norm(np.diff(speed, axis=0), axis=1).max() < 6.0 / 0.27 * DT
    # Quiet stance and final stance at the feet midpoint, single supports at the stance foot.
    assert np.allclose(ref[t < 2.75], 0.5 * (LEFT0 + RIGHT0))
    assert np.allclose(ref[-1], plan.steps[-1].position - [0.0, 0.088])
    step = plan.steps[3]
    i = np.searchsorted(t, 0.5 * (step.t_liftoff + step.t_touchdown))
    assert np.allclose(ref[i], plan.support_feet_at(t[i])["right"])


def test_preview_tracks_the_reference(walk):
    _, ref, com, vel, acc, zmp = walk
    rms = np.sqrt(np.mean(np.sum((zmp - ref) ** 2, axis=1)))
    assert rms < 0.005
    assert np.all(np.abs(com[:, 1]) < 0.088)  # between the foot centre lines
    assert np.allclose(zmp, com - 0.99 / 9.81 * acc)
    assert np.allclose(np.diff(com, axis=0) / DT, vel[:-1], atol=0.02)
    assert np.abs(com[-1, 0] - ref[-1, 0]) < 0.01


def test_preview_gains_are_stable():
    pc = PreviewController(0.99, DT)
    assert pc.G_p.size == round(1.6 / DT)
    assert abs(pc.G_p[-1]) < 1e-2 * abs(pc.G_p).max()  # the preview gains decay


def test_swing_trajectory():
    """Without a landing phase: the quintic rest to rest, the clearance at mid-swing,
    analytic derivatives against finite differences."""
    p0, p1 = np.array([0.0, -0.088, 0.0]), np.array([0.386, -0.088, 0.0])
    swing = swing_trajectory(p0, p1, 1.0, 1.33, clearance=0.05)
    for t, p in ((1.0, p0), (1.33, p1), (0.5, p0), (2.0, p1)):
        pos, vel, acc = swing(t)
        assert np.allclose(pos, p) and not vel.any() and not acc.any()
    assert swing(1.165)[0][2] == pytest.approx(0.05)
    assert swing(1.165)[0][0] == pytest.approx(0.193)
    heights = [swing(t)[0][2] for t in np.linspace(1.0, 1.33, 331)]
    assert max(heights) == pytest.approx(0.05)
    h = 1e-5
    for t in (1.0 + h, 1.33 - h):  # near the ends: derivatives by central differences ~ 0
        pos_p, pos_m = swing(t + h)[0], swing(t - h)[0]
        assert np.allclose((pos_p - pos_m) / (2 * h), 0.0, atol=1e-4)
    for t in np.linspace(1.01, 1.32, 7):  # analytic derivatives match finite differences
        pos, vel, acc = swing(t)
        assert np.allclose((swing(t + h)[0] - swing(t - h)[0]) / (2 * h), vel, atol=1e-6)
        assert np.allclose((swing(t + h)[1] - swing(t - h)[1]) / (2 * h), acc, atol=1e-4)
    for t in (1.0 + 1e-4, 1.33 - 1e-4):
        pos, vel, acc = swing(t)
        assert np.allclose(vel, 0.0, atol=1e-4) and np.allclose(acc, 0.0, atol=0.5)
    step_up = swing_trajectory(p0, p1 + [0.0, 0.0, 0.1], 0.0, 1.0, clearance=0.0)
    assert step_up(0.5)[0][2] == pytest.approx(0.05)


def test_swing_lands_slowly_over_its_footprint():
    """With a landing of T_d = 30 ms at 40 mm/s passing the ground 15 ms early: the
    horizontal travel is over (at rest on the footprint, to round-off) 30 ms before the
    planned touchdown; from there the sole comes straight down at 40 mm/s with zero
    acceleration, 0.6 mm above the ground, through it at t1 - 15 ms and on below it; the
    path is twice differentiable across the switch (position, velocity and acceleration
    continuous) and its derivatives match finite differences."""
    p0, p1 = np.array([0.0, -0.088, 0.004]), np.array([0.386, -0.088, 0.0])
    t0, t1, T_d, v, lead = 1.0, 1.33, 0.03, 0.04, 0.015
    swing = swing_trajectory(p0, p1, t0, t1, 0.025, T_d, v, lead)
    t_a = t1 - T_d
    for t in (t_a, t_a + 0.01, t1, t1 + 0.05):
        pos, vel, acc = swing(t)
        assert pos[:2] == pytest.approx(p1[:2], abs=1e-12)
        assert pos[2] == pytest.approx(p1[2] + v * (T_d - lead) - v * (t - t_a), abs=1e-12)
        assert vel == pytest.approx([0.0, 0.0, -v], abs=1e-12) and not acc.any()
    assert swing(t1 - lead)[0][2] == pytest.approx(p1[2], abs=1e-12)
    before = swing(t_a - 1e-9)
    for k in range(3):
        assert before[k] == pytest.approx(swing(t_a)[k], abs=1e-6)
    assert np.allclose(swing(t0 - 0.1)[0], p0) and np.allclose(swing(t0 + 1e-9)[1], 0.0, atol=1e-12)
    h = 1e-6
    for t in np.linspace(t0 + 0.01, t_a - 0.01, 9):
        pos, vel, acc = swing(t)
        assert np.allclose((swing(t + h)[0] - swing(t - h)[0]) / (2 * h), vel, atol=1e-6)
        assert np.allclose((swing(t + h)[1] - swing(t - h)[1]) / (2 * h), acc, atol=1e-4)
    heights = np.array([swing(t)[0][2] for t in np.linspace(t0, t1, 661)])
    assert heights.max() == pytest.approx(0.025 + 0.5 * (p0[2] + p1[2]), abs=3e-3)
    assert heights.min() >= p1[2] - v * lead - 1e-12  # never below the ground before it


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("step_length", -0.1),
        ("step_width", 0.0),
        ("step_period", 0.0),
        ("double_support_ratio", 1.0),
        ("n_steps", -1),
        ("n_steps", 2.5),
        ("t_start", -1.0),
        ("first_swing", "middle"),
    ],
)
def test_gait_parameters_validation(field, value):
    with pytest.raises(ValueError, match=field):
        GaitParameters(**{field: value})


def test_a_plan_of_no_steps_is_a_quiet_stance():
    p = GaitParameters(n_steps=0, t_start=0.0)
    plan = plan_footsteps(p, LEFT0, RIGHT0)
    assert plan.steps == ()
    phases = [(ph.kind, ph.t_begin, ph.t_end) for ph in plan.phases]
    assert phases == [("double", 0.0, p.step_period)]
    np.testing.assert_array_equal(plan.support_feet_at(10.0)["left"], LEFT0)


def test_other_validation_errors():
    with pytest.raises(ValueError, match="left0"):
        plan_footsteps(GaitParameters(), np.zeros(3), RIGHT0)
    with pytest.raises(ValueError, match="z_com"):
        PreviewController(0.0, DT)
    with pytest.raises(ValueError, match="preview_time"):
        PreviewController(0.99, DT, preview_time=0.0)
    with pytest.raises(ValueError, match="zmp_ref"):
        PreviewController(0.99, DT).com_trajectory(np.zeros((10, 3)), np.zeros(2))
    with pytest.raises(ValueError, match="t1"):
        swing_trajectory(np.zeros(3), np.ones(3), 1.0, 1.0)
    with pytest.raises(ValueError, match="clearance"):
        swing_trajectory(np.zeros(3), np.ones(3), 0.0, 1.0, clearance=-0.01)
    with pytest.raises(ValueError, match="p1"):
        swing_trajectory(np.zeros(3), np.ones(2), 0.0, 1.0)
    with pytest.raises(ValueError, match="landing_time must be shorter than the swing's 1 s"):
        swing_trajectory(np.zeros(3), np.ones(3), 0.0, 1.0, landing_time=1.0)
    with pytest.raises(ValueError, match="landing_speed"):
        swing_trajectory(np.zeros(3), np.ones(3), 0.0, 1.0, landing_speed=np.nan)
    with pytest.raises(ValueError, match=r"landing_lead must be in \[0, landing_time = 0.03\]"):
        swing_trajectory(np.zeros(3), np.ones(3), 0.0, 1.0, landing_time=0.03, landing_lead=0.05)
    with pytest.raises(ValueError, match=r"dip must be a finite height >= 0 m, got -0.01"):
        com_height(plan_footsteps(GaitParameters(), LEFT0, RIGHT0), 0.9, -0.01)


def test_left_first_and_single_step():
    plan = plan_footsteps(GaitParameters(first_swing="left", n_steps=1, t_start=0.0), LEFT0, RIGHT0)
    assert [s.side for s in plan.steps] == ["left"]
    assert np.allclose(plan.steps[0].position, LEFT0)
    assert plan.phases[0].t_begin == 0.0 and len(plan.phases) == 3
    ref = zmp_reference(plan, np.array([0.0, 0.3, plan.duration]))
    assert np.allclose(ref[1], RIGHT0) and np.allclose(ref[2], 0.0)


def test_com_height_dips_in_double_support_and_stands_at_z0(plan):
    """z0 while standing and at every single support's middle, z0 - dip at every double
    support's middle between two steps and nowhere lower; the velocity and acceleration
    are the height's derivatives (central differences), continuous."""
    z0, dip = 0.9, 0.02
    height = com_height(plan, z0, dip)
    steps = plan.steps
    for step in steps:
        assert height(0.5 * (step.t_liftoff + step.t_touchdown))[0] == pytest.approx(z0)
    for before, after in zip(steps[:-1], steps[1:], strict=True):
        assert height(0.5 * (before.t_touchdown + after.t_liftoff))[0] == pytest.approx(z0 - dip)
    first = 0.5 * (steps[0].t_liftoff + steps[0].t_touchdown)
    last = 0.5 * (steps[-1].t_liftoff + steps[-1].t_touchdown)
    for t in (0.0, first - 1e-9, last + 1e-9, plan.duration):
        assert height(t) == (z0, 0.0, 0.0)
    h, dt = 1e-6, 1e-3
    t = np.arange(0.0, plan.duration, dt)
    z, dz, ddz = np.array([height(tk) for tk in t]).T
    assert z.min() == pytest.approx(z0 - dip) and z.max() == pytest.approx(z0)
    fd = np.array([(height(tk + h)[0] - height(tk - h)[0]) / (2 * h) for tk in t])
    np.testing.assert_allclose(dz, fd, atol=1e-6)
    fdd = np.array([(height(tk + h)[1] - height(tk - h)[1]) / (2 * h) for tk in t])
    np.testing.assert_allclose(ddz, fdd, atol=1e-4)
    # The acceleration is continuous: between samples it moves by at most the quintic's
    # peak jerk, 60 dip / T³ over a half step T, times the sample time.
    T = 0.5 * (steps[1].t_liftoff - steps[0].t_liftoff)
    assert np.max(np.abs(np.diff(ddz))) <= 1.01 * 60.0 * dip / T**3 * dt


def test_com_height_without_a_dip_is_constant(plan):
    height = com_height(plan, 0.9, 0.0)
    assert all(height(t) == (0.9, 0.0, 0.0) for t in np.linspace(0.0, plan.duration, 50))
