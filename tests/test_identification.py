"""The wearer identified from the sensors in the stance before the walk.

The algebra against MuJoCo's own CoM (synthetic stance samples of a known coupled model);
the closed loop on the twelve study wearers and on masses and builds the de Leva
proportions do not give (a process pool, both cores).
"""

from __future__ import annotations

import dataclasses
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import mujoco
import numpy as np
import pytest

from coex_ctrl import kinematics
from coex_ctrl.identification import (
    IdentificationConfig,
    IdentifyingController,
    StanceSamples,
    identify,
    wearer_model,
)
from coex_ctrl.interface import Command, FootSensor, State
from coex_ctrl.wearer import EXO_MASS, coupled_spec, custom_wearer, study_wearers
from sim import experiment
from sim.scenario import ScenarioError, load_scenario, parse_scenario, read_toml
from sim.world import standing_pose

FREE = Path(__file__).resolve().parent.parent / "scenarios" / "paper_free.toml"
WORKERS = min(2, os.cpu_count() or 1)
G = np.array([0.0, 0.0, -9.81])


def _truth(mass: float, height: float, shift: tuple[float, float, float]):
    """A coupled model as MuJoCo compiles it, standing: (q, its total mass, its CoM)."""
    m = coupled_spec(custom_wearer(mass, height), upper_body_shift=shift).compile()
    d = mujoco.MjData(m)
    robot = wearer_model(custom_wearer(mass, height), height, shift)
    q = standing_pose(robot, 0.4)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    return q, float(m.body_subtreemass[0]), d.subtree_com[0].copy()


def _state(t: float, q: np.ndarray, v: np.ndarray, force: float, zmp: np.ndarray) -> State:
    feet = {
        f: FootSensor(np.array([0.0, 0.0, force / 2, 0.0, 0.0, 0.0]), np.zeros(2), True)
        for f in ("l_sole", "r_sole")
    }
    return State(t, q, v, feet, np.array([zmp[0], zmp[1], 0.0]))


@pytest.mark.parametrize(
    ("mass", "height", "shift"),
    [
        (66.0, 1.81, (0.0, 0.0, 0.0)),
        (112.0, 1.75, (0.03, 0.0, 0.0)),
        (56.0, 1.75, (-0.03, 0.01, 0.0)),
    ],
)
def test_identify_recovers_mass_and_upper_body_shift_of_a_static_stance(mass, height, shift):
    """Soles carrying M g with the CoP under MuJoCo's CoM: the mass and the horizontal
    shift come back to round-off, and the identified model's CoM is MuJoCo's."""
    q, M, com = _truth(mass, height, shift)
    samples = StanceSamples()
    probe = wearer_model(custom_wearer(80.0, 1.75), height)  # the model the samples are read on
    for k in range(50):
        v = np.zeros(probe.nv)
        kin = kinematics.compute(probe, q, v, ["l_sole", "r_sole"])
        samples.add(_state(0.001 * k, q, v, M * 9.81, com[:2]), kin)
    estimate, model = identify(samples, height, G)
    assert estimate.samples == 50
    assert estimate.system_mass == pytest.approx(M, rel=1e-12)
    assert estimate.wearer.mass == pytest.approx(M - EXO_MASS, rel=1e-12)
    assert estimate.wearer.height == height
    np.testing.assert_allclose(estimate.upper_body_shift[:2], shift[:2], atol=1e-9)
    assert estimate.upper_body_shift[2] == 0.0  # the static CoP cannot see the height
    com_model = kinematics.compute(model, q, np.zeros(model.nv)).com
    np.testing.assert_allclose(com_model[:2], com[:2], atol=1e-12)


def test_identify_corrects_the_cop_for_a_steady_com_acceleration():
    """A CoM accelerating steadily: the CoP leads it by h a / g (the ZMP equation), which
    the estimate takes out, and the soles carry M (g + a_z)."""
    mass, height, shift = 90.0, 1.80, (0.02, 0.0, 0.0)
    q, M, com = _truth(mass, height, shift)
    probe = wearer_model(custom_wearer(mass, height), height)
    a = np.array([0.05, -0.02, 0.03])  # m/s², the base's translation, upright
    samples = StanceSamples()
    for k in range(200):
        t = 0.6 + 0.001 * k
        v = np.zeros(probe.nv)
        v[:3] = a * (t - 0.6)
        kin = kinematics.compute(probe, q, v, ["l_sole", "r_sole"])
        h = kin.com[2] - kin.pos["l_sole"][2]
        zmp = com[:2] - h * a[:2] / (9.81 + a[2])
        samples.add(_state(t, q, v, M * (9.81 + a[2]), zmp), kin)
    estimate, _ = identify(samples, height, G)
    assert estimate.system_mass == pytest.approx(M, rel=1e-9)
    np.testing.assert_allclose(estimate.upper_body_shift[:2], shift[:2], atol=1e-6)


def test_identify_rejects_a_mass_out_of_range():
    q, _, com = _truth(80.0, 1.75, (0.0, 0.0, 0.0))
    probe = wearer_model(custom_wearer(80.0, 1.75), 1.75)
    samples = StanceSamples()
    v = np.zeros(probe.nv)
    samples.add(_state(0.0, q, v, 50.0 * 9.81, com[:2]), kinematics.compute(probe, q, v))
    with pytest.raises(ValueError, match="wearer of -?10.0 kg, outside"):
        identify(samples, 1.75, G)
    with pytest.raises(ValueError, match="no stance sample"):
        identify(StanceSamples(), 1.75, G)


class _Recorder:
    """A stand-in controller: which model it was built on, and zero torques."""

    built: list = []

    def __init__(self, model):
        self.model = model
        _Recorder.built.append(model)

    def step(self, state):
        return Command(np.zeros(self.model.nv - 6), {"inner": 1.0})


def test_identifying_controller_keeps_its_model_without_enough_stance_samples():
    """Fewer samples than asked (a sole lifted through the window): the initial model
    stays, the failure says why, and nothing raises."""
    model = wearer_model(custom_wearer(80.0, 1.75), 1.75)
    _Recorder.built = []
    config = IdentificationConfig(exo_height=1.75, start=0.0, end=0.01, min_samples=5)
    controller = IdentifyingController(model, _Recorder, config)
    q = standing_pose(model, 0.4)
    state = _state(0.0, q, np.zeros(model.nv), 1000.0, np.zeros(2))
    lifted = dataclasses.replace(
        state, feet={**state.feet, "l_sole": FootSensor(np.zeros(6), np.full(2, np.nan), False)}
    )
    for k in range(20):
        command = controller.step(dataclasses.replace(lifted, t=0.001 * k))
    assert controller.estimate is None and "0 stance samples" in controller.failure
    assert len(_Recorder.built) == 1 and controller.model is model
    assert command.diagnostics["inner"] == 1.0
    assert command.diagnostics["model_mass"] == model.total_mass
    assert command.diagnostics["wearer_identified"] == 0


def test_identification_config_checks_its_window():
    with pytest.raises(ValueError, match="start < end"):
        IdentificationConfig(exo_height=1.75, start=1.0, end=0.5)
    with pytest.raises(ValueError, match="min_samples"):
        IdentificationConfig(exo_height=1.75, min_samples=0)


def test_scenario_accepts_estimated_for_the_model_only_and_checks_the_stance():
    data = read_toml(FREE, ScenarioError, "scenario")
    data["controller"]["model_wearer"] = "estimated"
    assert parse_scenario(data).controller.model_wearer == "estimated"
    data["gait"]["t_start"] = 1.5
    with pytest.raises(ScenarioError, match=r"gait.t_start: .*expected t_start >= 2.4 s, got 1.5"):
        parse_scenario(data)
    data["gait"]["t_start"] = 2.75
    data["wearer"] = "estimated"
    with pytest.raises(ScenarioError, match="^wearer: expected"):
        parse_scenario(data)


def _identified(
    wearer, controller: str, scale: float = 1.0, shift: float = 0.0, noise: float = 0.0
) -> dict:
    """The paper's free walk to just after the stance window, the model "estimated";
    ``noise``: the foot sensors' force noise SD, N (seed 1)."""
    scenario = load_scenario(FREE)
    scenario = scenario.replace(
        sensors=dataclasses.replace(scenario.sensors, noise_force=noise, seed=1),
        wearer=wearer,
        duration=IdentificationConfig.end + 0.05,
        controller=dataclasses.replace(
            scenario.controller, name=controller, model_wearer="estimated"
        ),
        uncertainty=dataclasses.replace(
            scenario.uncertainty, mass_scale=scale, upper_body_shift=[shift, 0.0, 0.0]
        ),
    )
    result, metrics, _ = experiment.simulate_scenario(scenario)
    return {"fell": result.outcome.fell, **metrics["identification"]}


CASES = [(w, "zif", 1.0, 0.0, 0.0) for w in sorted(study_wearers())] + [
    ("nominal", c, s, x, 0.0)
    for c, s, x in [
        ("bac", 0.7, 0.03),
        ("cmc", 0.7, -0.03),
        ("zif", 1.4, -0.03),
        ("bac", 1.4, 0.03),
    ]
]
NOISY = (2, "cmc", 1.0, 0.03, 10.0)


@pytest.fixture(scope="module")
def identified() -> dict:
    with ProcessPoolExecutor(WORKERS) as pool:
        cases = [*CASES, NOISY]
        return dict(zip(cases, pool.map(_identified, *zip(*cases, strict=True)), strict=True))


@pytest.mark.parametrize("wearer", sorted(study_wearers()))
def test_every_study_wearer_is_identified_in_the_stance(identified, wearer):
    """The study wearers (de Leva bodies of 66 to 102 kg): the system mass within 3 % (the
    walking-quality target) and no upper-body shift, within 3 mm."""
    r = identified[(wearer, "zif", 1.0, 0.0, 0.0)]
    assert r["identified"] and not r["fell"]
    assert abs(r["system_mass_error"]) <= 0.03
    assert np.max(np.abs(r["upper_body_shift_error"])) <= 0.003


@pytest.mark.parametrize("case", CASES[-4:], ids=lambda c: f"{c[1]}-x{c[2]}-shift{c[3]}")
def test_masses_and_upper_body_shifts_the_proportions_miss_are_identified(identified, case):
    """0.7 and 1.4 times the nominal mass, the upper body 3 cm forward or back (a body
    that is not de Leva's): the mass within 5 % and the shift within 3 mm."""
    r = identified[case]
    assert r["identified"] and not r["fell"]
    assert abs(r["system_mass_error"]) <= 0.05
    assert np.max(np.abs(r["upper_body_shift_error"])) <= 0.003


def test_noisy_force_sensors_still_identify_the_wearer(identified):
    """10 N of force noise on each axis of each sole's sensor (1 N m on the moments), 800
    samples: the mass within 1 % and the shift within 3 mm."""
    r = identified[NOISY]
    assert r["identified"] and not r["fell"]
    assert abs(r["system_mass_error"]) <= 0.01
    assert np.max(np.abs(r["upper_body_shift_error"])) <= 0.003


def test_a_walk_goes_on_on_the_identified_model():
    """The controller rebuilt on the identified wearer at the window's end plans from the
    soles it measures then and walks on: steps taken, no QP failure."""
    scenario = load_scenario(FREE)
    scenario = scenario.replace(
        wearer=3,
        duration=5.5,
        controller=dataclasses.replace(scenario.controller, name="bac", model_wearer="estimated"),
    )
    result, metrics, _ = experiment.simulate_scenario(scenario)
    assert not result.outcome.fell and result.outcome.error is None
    assert metrics["identification"]["identified"]
    assert metrics["diagnostics"]["steps_done"]["max"] >= 4
    assert metrics["diagnostics"]["qp_failed"]["max"] == 0
