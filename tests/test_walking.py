"""The walking controller: phase machine, swing, lateral sway, on the closed loop.

The first steps with the simulated wearer's own model, the paper's pushed walk for 8 s
with the nominal wearer's model on a light and a heavy wearer, quiet stance.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from coex_ctrl.gait import GaitParameters
from coex_ctrl.model import RobotModel
from coex_ctrl.walking import PHASES, WalkingConfig, WalkingController
from coex_ctrl.wearer import coupled_spec, study_wearer
from sim.disturbances import Push
from sim.log import write_rrd
from sim.metrics import EDGE_TOL, zmp_margin
from sim.runner import RunConfig, run
from sim.world import WorldConfig, build_world, standing_pose

GAIT = GaitParameters(step_length=0.08, n_steps=10, first_swing="left")
KNEE = 0.4  # rad, the walking scenarios' [stance] knee
PUSH = Push("pelvis", (40.0, 0.0, 0.0), 3.5, 0.05, 0.01)  # 2 N s forward, in left support


@pytest.fixture(scope="module")
def first_steps() -> tuple[WalkingController, object, object]:
    """Wearer 2 takes its first three steps, pushed once, the controller with wearer 2's
    own model; returns the controller, the run and the world."""
    wearer = study_wearer(2)
    world = build_world(wearer, WorldConfig())
    world.reset(standing_pose(world.robot, KNEE))
    model = RobotModel.from_mujoco(coupled_spec(wearer).compile())
    controller = WalkingController(
        model, standing_pose(model, KNEE)[7:], WalkingConfig(gait=GAIT, feedback="zif")
    )
    result = run(world, controller, RunConfig(duration=4.6), [PUSH])
    return controller, result, world


def test_first_steps_do_not_fall(first_steps) -> None:
    controller, result, _ = first_steps
    assert not result.outcome.fell, result.outcome.fall_reason
    assert result.outcome.error is None
    assert controller.phases.step_index >= 3


def test_swing_feet_land_within_a_centimetre_of_the_plan(first_steps) -> None:
    controller, _, _ = first_steps
    for k in (0, 1):
        landed, planned = controller.phases.landed[k][:2], controller.plan.steps[k].position
        assert np.linalg.norm(landed - planned) < 0.01, (k, landed, planned)


def test_phases_follow_the_plan(first_steps) -> None:
    """Double stance, right support (the left foot swings first), double, left support."""
    _, result, _ = first_steps
    phase = result.trace.diagnostics["phase"].astype(int)
    sequence = [int(p) for k, p in enumerate(phase) if k == 0 or p != phase[k - 1]]
    assert sequence[:4] == [PHASES["double"], PHASES["right"], PHASES["double"], PHASES["left"]]


def _pelvis_roll(q: np.ndarray) -> np.ndarray:
    """(N,) roll of the floating base, rad, from the (N, nq) configurations."""
    w, x, y, z = q[:, 3:7].T
    return np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))


def test_lateral_sway_uses_double_support_and_spares_the_hip_limits(first_steps) -> None:
    """The CoM moves sideways in double support too (the soles' spacing slack), by at
    least 5 mm in some double support after the first step; the pelvis roll that carries
    the sway stays within 0.2 rad and the hip A/A joints 0.1 rad inside their limits."""
    controller, result, world = first_steps
    trace = result.trace
    phase = trace.diagnostics["phase"].astype(int)
    y = trace.com[:, 1]
    travel, start = [], None
    for k in range(1, len(phase)):
        if phase[k] == PHASES["double"] and phase[k - 1] != PHASES["double"]:
            start = k
        elif phase[k] != PHASES["double"] and phase[k - 1] == PHASES["double"] and start:
            travel.append(abs(y[k] - y[start]))
    assert travel and max(travel) > 0.005, travel
    assert np.abs(_pelvis_roll(trace.q)).max() < 0.2
    hip_aa = trace.q[:, [7, 11]]
    limit = controller.model.q_upper[[0, 4]]
    assert np.all(np.abs(hip_aa) < limit - 0.1)


def test_zmp_stays_in_the_support_polygon(first_steps) -> None:
    """On 99 % of the samples (within the contact points' EDGE_TOL)."""
    _, result, _ = first_steps
    margin = zmp_margin(result.trace)
    assert np.mean(margin[np.isfinite(margin)] >= -EDGE_TOL) >= 0.99


def test_rerun_log_shows_push_zmp_and_phase(first_steps, tmp_path) -> None:
    """The .rrd of the pushed walk holds the push arrow while it acts, the ZMP and the
    support polygon, and the phase as a time series with one row per sample."""
    from test_log import Content

    _, result, world = first_steps
    trace = result.trace
    content = Content(write_rrd(tmp_path / "walk.rrd", trace, world.model))
    for entity in ("/world/push", "/world/zmp", "/world/support_polygon"):
        assert content.rows[entity] == len(trace), entity
    phase_times = content.sample_times("/plots/diagnostics/phase")
    np.testing.assert_allclose(phase_times, trace.t, atol=1e-9)
    pushed = trace.t[np.linalg.norm(trace.push_force, axis=1) > 1.0]
    assert pushed.size and PUSH.start <= pushed.min() and pushed.max() < PUSH.start + 0.1


def test_moved_footprints_move_the_zmp_reference_and_the_servo() -> None:
    """A footprint moved by dx along x, and those after it: the ZMP reference from its
    touchdown on follows them (dx in single support on it, y unchanged; filled as the
    servo comes to preview it), before it nothing changes; the servo's CoM moves by dx;
    plan_offset adds the moves up."""
    from coex_ctrl import kinematics
    from coex_ctrl.gait import shift_steps

    model = RobotModel.from_mujoco(coupled_spec(study_wearer(2)).compile())
    q = standing_pose(model, KNEE)
    config = WalkingConfig(gait=GAIT)
    controller = WalkingController(model, q[7:], config)
    kin = kinematics.compute(model, q, np.zeros(model.nv), list(controller.wbc.frames))
    controller._start(kin)
    references = controller.references
    before, table, servo = controller.plan, references.zmp_table.copy(), references.servo.copy()
    moved = shift_steps(before, 2, np.array([0.03, 0.0]))
    references.move_footprints(moved, 0.03)
    references.move_footprints(moved, 0.0)
    assert references.plan_offset == pytest.approx(0.03)
    assert references.servo[0] == pytest.approx(servo[0] + [0.03, 0.0])
    i = round(before.steps[3].t_liftoff / config.dt)  # single support on footprint 2
    for k in range(i + 1):
        references.advance(k * config.dt)
    assert references.zmp_table[i] == pytest.approx(table[i] + [0.03, 0.0])
    n = references.preview.G_p.size
    assert references.cart_table[i + n] == pytest.approx(
        references.zmp_table[i + n]
        + controller.momentum.zmp_offset(moved, [(i + n) * config.dt])[0]
    )
    touchdown = round(before.steps[2].t_touchdown / config.dt)
    assert np.array_equal(references.zmp_table[:touchdown], table[:touchdown])


@pytest.mark.parametrize(
    ("when", "offset", "lands"),
    [
        ("mid", 0.05, True),  # early touchdown near the footprint: the swing ends
        ("mid", 0.07, False),  # a scuff further than touchdown_radius: the swing goes on
        ("quarter", 0.0, False),  # before half the swing no contact counts
        ("late", 0.15, True),  # after the planned touchdown a contact counts anywhere
    ],
)
def test_touchdown_needs_the_sole_near_its_footprint(when: str, offset: float, lands: bool):
    """A sensed contact in the swing's second half ends the swing only within
    ``touchdown_radius`` (0.06 m) of the footprint; after the planned touchdown, anywhere."""
    from coex_ctrl import kinematics
    from coex_ctrl.interface import FootSensor

    model = RobotModel.from_mujoco(coupled_spec(study_wearer(2)).compile())
    q = standing_pose(model, KNEE)
    controller = WalkingController(model, q[7:], WalkingConfig(gait=GAIT))
    kin = kinematics.compute(model, q, np.zeros(model.nv), list(controller.wbc.frames))
    controller._start(kin)
    step = controller.plan.steps[0]
    sole = {"left": "l_sole", "right": "r_sole"}[step.side]
    controller.contacts[sole].ramp_to(0.0)
    controller.contacts[sole].weight = 0.0
    controller.phases.swinging = step.side
    fraction = {"quarter": 0.25, "mid": 0.6, "late": 1.05}[when]
    t = step.t_liftoff + fraction * (step.t_touchdown - step.t_liftoff)
    kin.pos[sole][:2] = step.position + [-offset, 0.0]  # the sole moved, its height kept
    touching = FootSensor(np.zeros(6), np.zeros(2), True)
    state = SimpleNamespace(feet={"l_sole": touching, "r_sole": touching})
    controller.phases.update(t, state, kin)
    assert (controller.phases.swinging is None) == lands
    assert controller.phases.step_index == (1 if lands else 0)
    assert controller.contacts[sole].target == (1.0 if lands else 0.0)


def test_a_sole_released_for_its_liftoff_is_held_until_it_swings() -> None:
    """Tick by tick through the first liftoff's ramp, both soles sensed on the ground
    and loaded: the sole being released is held (damped where it is) on every tick,
    including the one where its ramp has reached zero before the swing starts, and is
    never taken for a sole its sensor lost (brought down); then it swings."""
    from coex_ctrl import kinematics
    from coex_ctrl.interface import FootSensor

    model = RobotModel.from_mujoco(coupled_spec(study_wearer(2)).compile())
    q = standing_pose(model, KNEE)
    config = WalkingConfig(gait=GAIT)
    controller = WalkingController(model, q[7:], config)
    kin = kinematics.compute(model, q, np.zeros(model.nv), list(controller.wbc.frames))
    controller._start(kin)
    step = controller.plan.steps[0]
    sole = {"left": "l_sole", "right": "r_sole"}[step.side]
    loaded = FootSensor(np.array([0.0, 0.0, 400.0, 0.0, 0.0, 0.0]), np.zeros(2), True)
    state = SimpleNamespace(feet={"l_sole": loaded, "r_sole": loaded})
    t = step.t_liftoff - config.ramp_time - 2 * config.dt
    held_at_zero = 0
    while True:
        support = controller._support(controller.phases.update(t, state, kin))
        if support.swinging is not None:
            break
        if controller.contacts[sole].target == 0.0:
            assert support.released == {sole: True}, t
            held_at_zero += controller.contacts[sole].weight == 0.0
        t += config.dt
        assert t < step.t_liftoff + 0.1
    assert held_at_zero >= 1
    assert support.swinging == sole


def test_walking_refuses_native_daqp() -> None:
    model = RobotModel.from_mujoco(coupled_spec(study_wearer(2)).compile())
    with pytest.raises(ValueError, match="damped"):
        WalkingController(model, standing_pose(model)[7:], WalkingConfig(solver="daqp"))


@pytest.mark.parametrize("name", ["zif", "bac", "cmc"])
def test_scenarios_build_the_walking_controller(name: str) -> None:
    """walk.toml, paper_free.toml and paper_push.toml load; the controller name picks the
    feedback and the [gait] section reaches the footstep plan."""
    from dataclasses import replace
    from pathlib import Path

    from coex_ctrl.feedback import FEEDBACKS
    from sim import experiment
    from sim.scenario import load_scenario

    scenarios = Path(__file__).resolve().parent.parent / "scenarios"
    free, push = (load_scenario(scenarios / f) for f in ("paper_free.toml", "paper_push.toml"))
    assert free.duration == push.duration == 20.0
    assert free.gait.step_length == 0.193 and push.gait.step_length == 0.128
    assert free.gait.step_period == push.gait.step_period == 0.6
    assert push.push_schedule == "paper" and free.push_schedule == "none"
    walk = load_scenario(scenarios / "walk.toml")
    assert walk.gait.n_steps == 10
    walk = walk.replace(controller=replace(walk.controller, name=name))
    # not the controller's defaults, so that the wiring is what is tested
    walk = walk.replace(
        gait=replace(
            walk.gait, landing_time=0.04, landing_speed=0.05, landing_lead=0.01, com_dip=0.01
        )
    )
    walk = walk.replace(gains=replace(walk.gains, kp_com=90.0, torso_damping=0.04))
    world = experiment.make_world(walk)
    controller = experiment.build_controller(walk, experiment.controller_model(walk, world.wearer))
    assert isinstance(controller, WalkingController)
    assert isinstance(controller.feedback, FEEDBACKS[name])
    assert controller.config.gait.step_length == walk.gait.step_length
    assert controller.config.clearance == walk.gait.clearance
    assert controller.config.step_adaptation is walk.gait.step_adaptation is False
    assert controller.config.com_dip == walk.gait.com_dip == 0.01
    assert controller.config.gains.kp_com == walk.gains.kp_com == 90.0
    assert controller.config.gains.torso_damping == walk.gains.torso_damping == 0.04
    cfg = controller.config
    assert (cfg.landing_time, cfg.landing_speed, cfg.landing_lead) == (0.04, 0.05, 0.01)


def test_paper_run_writes_its_metrics(tmp_path) -> None:
    """benchmarks/paper_runs.py on one walk, one wearer, one controller: its metrics JSON
    written (through the campaign's cache) and the row's values read from it."""
    import importlib.util
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "benchmarks" / "paper_runs.py"
    spec = importlib.util.spec_from_file_location("paper_runs", path)
    paper_runs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(paper_runs)
    (row,) = paper_runs.run(["push"], [2], ["cmc"], 3.0, 1, tmp_path)
    (path,) = (tmp_path / "runs").glob("*.metrics.json")
    metrics = json.loads(path.read_text())
    assert metrics["info"]["controller"] == "cmc" and metrics["info"]["wearer"] == 2
    assert row["walk"] == "push" and row["controller"] == "cmc" and row["wearer"] == 2
    assert row["fell"] is None and row["qp_failed"] == 0  # 3 s: stance and the first step
    assert row["inside"] == metrics["zmp_inside_fraction"]


@pytest.mark.parametrize("wearer", [2, 12], ids=["light", "heavy"])
@pytest.mark.parametrize("controller", ["zif", "bac", "cmc"])
def test_pushed_paper_walk_stands_8_s(controller: str, wearer: int, tmp_path) -> None:
    """scenarios/paper_push.toml for 8 s (the pushes at 5.61 s, +x, and 7.41 s, -y), the
    controller's model the nominal wearer's: no fall, and the CoM's forward progress over
    the last step period within 10 % of the plan's (the ZMP reference over the same
    window, both averaged over the period, before the step adjustments moved it)."""
    from dataclasses import replace
    from pathlib import Path

    from sim.experiment import run_scenario
    from sim.scenario import load_scenario

    scenario = load_scenario(Path(__file__).resolve().parent.parent / "scenarios/paper_push.toml")
    scenario = scenario.replace(
        wearer=wearer, duration=8.0, controller=replace(scenario.controller, name=controller)
    )
    result, _, _ = run_scenario(scenario, tmp_path / "walk", rrd=False)
    assert not result.outcome.fell, result.outcome.fall_reason
    trace = result.trace
    window = trace.t > trace.t[-1] - scenario.gait.step_period
    progress = trace.com[window, 0].mean() - trace.com[0, 0]
    moved = trace.diagnostics["plan_offset"][window].mean()  # by the step adjustments
    planned = trace.zmp_ref[window, 0].mean() - moved - trace.zmp_ref[0, 0]
    assert planned > 0.5
    assert abs(progress - planned) <= 0.1 * planned, (progress, planned)


def test_free_paper_walk_lands_within_a_centimetre(tmp_path) -> None:
    """scenarios/paper_free.toml for 8 s (0.193 m steps), ZIF, wearer 8, the nominal
    wearer's model: no fall, and every touchdown within 1 cm of its footprint (0.2 to
    0.3 mm: the horizontal travel is over before the slow landing starts)."""
    from dataclasses import replace
    from pathlib import Path

    from sim.experiment import run_scenario
    from sim.scenario import load_scenario

    scenario = load_scenario(Path(__file__).resolve().parent.parent / "scenarios/paper_free.toml")
    scenario = scenario.replace(
        wearer=8, duration=8.0, controller=replace(scenario.controller, name="zif")
    )
    result, _, _ = run_scenario(scenario, tmp_path / "walk", rrd=False)
    assert not result.outcome.fell, result.outcome.fall_reason
    d = result.trace.diagnostics
    touchdowns = np.flatnonzero(np.diff(d["steps_done"]) > 0) + 1
    assert len(touchdowns) >= 8
    errors = d["landing_error"][touchdowns]
    assert np.all(errors <= 0.01), errors


@pytest.mark.parametrize("wearer", [2, 12], ids=["light", "heavy"])
@pytest.mark.parametrize("controller", ["zif", "bac", "cmc"])
def test_quiet_stance_keeps_the_zmp_off_the_sole_edges(controller: str, wearer: int) -> None:
    """The first 1.5 s of scenarios/paper_push.toml (quiet double stance, the nominal
    wearer's model on a lighter and a heavier wearer): after 0.3 s the measured ZMP stays
    within 3 cm of its reference in x, far from the heel and toe edges (12.5 cm). BAC
    held it on an edge while its admittance rate fed the CoM velocity reference."""
    from dataclasses import replace
    from pathlib import Path

    from sim.experiment import build_controller, controller_model, make_world, run_config
    from sim.scenario import load_scenario

    scenario = load_scenario(Path(__file__).resolve().parent.parent / "scenarios/paper_push.toml")
    scenario = scenario.replace(
        wearer=wearer, duration=1.5, controller=replace(scenario.controller, name=controller)
    )
    world = make_world(scenario)
    controller_ = build_controller(scenario, controller_model(scenario, world.wearer))
    trace = run(world, controller_, run_config(scenario)).trace
    settled = trace.t >= 0.3
    error = trace.zmp[settled, 0] - trace.zmp_ref[settled, 0]
    assert np.all(np.isfinite(error))
    assert np.max(np.abs(error)) < 0.03, f"ZMP x error up to {np.max(np.abs(error)):.3f} m"


def _phase_machine(config: WalkingConfig):
    """A phase machine on a two-step plan, its soles' contacts, and a sensor state and
    kinematics whose soles stay where the plan started them."""
    from coex_ctrl.contacts import FlatFootContact
    from coex_ctrl.gait import plan_footsteps
    from coex_ctrl.walking.phases import SOLE, PhaseMachine

    gait = GaitParameters(step_length=0.1, n_steps=2, t_start=0.5, first_swing="left")
    plan = plan_footsteps(gait, np.array([0.0, 0.088]), np.array([0.0, -0.088]))
    contacts = {f: FlatFootContact(f, mu=0.7, f_max=3000.0, ramp_time=0.05) for f in SOLE.values()}
    machine = PhaseMachine(plan, contacts, 0.0, config)
    feet = {
        f: SimpleNamespace(contact=True, wrench=np.array([0.0, 0.0, 500.0, 0.0, 0.0, 0.0]))
        for f in SOLE.values()
    }
    kin = SimpleNamespace(pos={"l_sole": np.array([0.0, 0.088, 0.0]), "r_sole": np.zeros(3)})
    return machine, plan, SimpleNamespace(feet=feet), kin


def test_a_late_touchdown_is_forced_after_max_delay() -> None:
    """The swing sole never reports contact: the plan waits for it from the planned
    touchdown, and after max_delay of clock the touchdown is forced."""
    config = WalkingConfig(max_delay=0.1)
    machine, plan, state, kin = _phase_machine(config)
    t = 0.0
    while machine.swinging is None:
        t += config.dt
        machine.update(t, state, kin)
    state.feet["l_sole"].contact = False
    while machine.swinging is not None:
        t += config.dt
        machine.update(t, state, kin)
        assert t < plan.steps[0].t_touchdown + 0.2, "the plan waited past max_delay"
    assert t == pytest.approx(plan.steps[0].t_touchdown + config.max_delay, abs=3 * config.dt)
    assert machine.delay == pytest.approx(config.max_delay, abs=3 * config.dt)


def test_the_plan_rate_runs_plan_time_faster_and_scales_the_swing_targets() -> None:
    config = WalkingConfig()
    machine, plan, state, kin = _phase_machine(config)
    t = 0.0
    while machine.swinging is None:
        t += config.dt
        tau = machine.update(t, state, kin)
    state.feet["l_sole"].contact = False
    machine.rate = 1.5
    for _ in range(100):
        t += config.dt
        last, tau = tau, machine.update(t, state, kin)
        assert tau - last == pytest.approx(1.5 * config.dt)
    pos, vel, acc = machine.swing_target(tau)
    p, v, a = machine.swing_path(tau)
    np.testing.assert_array_equal(pos, p)
    np.testing.assert_allclose(vel, 1.5 * v)
    np.testing.assert_allclose(acc, 2.25 * a)


def _walk_wearer_2(config: WalkingConfig, duration: float, pushes: list[Push]):
    """Wearer 2 walks GAIT on its own model; returns the controller and the run."""
    wearer = study_wearer(2)
    world = build_world(wearer, WorldConfig())
    world.reset(standing_pose(world.robot, KNEE))
    model = RobotModel.from_mujoco(coupled_spec(wearer).compile())
    controller = WalkingController(model, standing_pose(model, KNEE)[7:], config)
    return controller, run(world, controller, RunConfig(duration=duration), pushes)


def test_the_step_adaptation_leaves_an_undisturbed_walk_on_its_footsteps() -> None:
    """Undisturbed, the DCM error stays inside the dead band: the same footprints (within
    1 mm) and touchdown times as without the adaptation, the plan's rate 1 throughout."""
    runs = {
        on: _walk_wearer_2(WalkingConfig(gait=GAIT, step_adaptation=on), 4.6, [])
        for on in (False, True)
    }
    (off, off_run), (adapted, on_run) = runs[False], runs[True]
    assert not on_run.outcome.fell and adapted.phases.step_index >= 3
    assert adapted.phases.landed.keys() == off.phases.landed.keys()
    for k, landed in adapted.phases.landed.items():
        assert np.linalg.norm(landed[:2] - off.phases.landed[k][:2]) < 1e-3, k
    np.testing.assert_allclose(on_run.trace.touchdowns[:, 0], off_run.trace.touchdowns[:, 0])
    assert np.all(on_run.trace.diagnostics["plan_rate"] == 1.0)
    assert adapted.references.plan_offset == 0.0


def test_after_a_forward_push_in_single_support_the_next_foot_lands_further_and_walks_on() -> None:
    """A 40 N s forward push early in the first left support (the right foot swinging),
    beyond what the feedback law absorbs within the swing: with the adaptation that
    footprint, and the plan after it, move forward (the swing retimed too), the foot lands
    on the moved footprint, not the plan's, and the walk goes on."""
    from coex_ctrl.gait import plan_footsteps

    step = plan_footsteps(GAIT, np.zeros(2), np.zeros(2)).steps[1]
    assert step.side == "right"
    swing = step.t_liftoff + 0.05
    push = Push("pelvis", (800.0, 0.0, 0.0), swing, 0.05, 0.01)
    controller, result = _walk_wearer_2(
        WalkingConfig(gait=GAIT, step_adaptation=True), swing + 1.5, [push]
    )
    assert not result.outcome.fell, result.outcome.fall_reason
    assert controller.phases.step_index >= 4
    assert controller.references.plan_offset > 0.04
    assert np.any(result.trace.diagnostics["plan_rate"] != 1.0)
    moved, landed = controller.plan.steps[1].position, controller.phases.landed[1][:2]
    assert moved[0] > step.position[0] + 0.04  # the world's soles start at x = 0, as here
    assert np.linalg.norm(landed - moved) < 0.015
