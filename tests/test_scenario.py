"""Scenario files: every shipped file loads; bad files exit with status 2, one line, no output."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import pytest

from sim.cli import main
from sim.scenario import (
    ScenarioError,
    WearerSection,
    load_scenario,
    parse_scenario,
    parse_wearer,
    wearer_label,
)

SCENARIOS = sorted(
    p
    for p in (Path(__file__).resolve().parent.parent / "scenarios").glob("*.toml")
    if not p.name.startswith("campaign_")  # campaign specs: tests/test_campaign.py
)


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_shipped_scenarios_are_valid(path: Path) -> None:
    scenario = load_scenario(path)
    assert scenario.name
    assert scenario.duration > 0


def test_defaults_and_paper_push_schedule() -> None:
    s = parse_scenario({"duration": 20.0, "wearer": 12, "push_schedule": "paper"}, "x")
    assert s.name == "x" and s.wearer == 12 and s.duration == 20.0
    assert [p.start for p in s.all_pushes()] == [5.61, 7.41, 10.61, 12.41]
    extra = parse_scenario({"pushes": [{"force": [0, 50, 0], "start": 3.0}]})
    (push,) = extra.all_pushes()
    assert push.force == (0.0, 50.0, 0.0) and push.body == "pelvis" and push.duration == 0.05


BAD = {
    "unknown key": ("durration = 3.0\n", "durration"),
    "unknown nested key": ("[log]\nrrd = true\nrate = 5\n", "log.rate"),
    "wrong type": ('duration = "ten"\n', "duration"),
    "negative duration": ("duration = -1.0\n", "duration"),
    "unknown wearer": ("wearer = 99\n", "wearer"),
    "wearer word": ('wearer = "tall"\n', "wearer"),
    "negative wearer mass": ("wearer = { mass = -5.0, height = 1.95 }\n", "wearer.mass"),
    "wearer without height": ("wearer = { mass = 80.0 }\n", "wearer"),
    "unknown wearer key": ("wearer = { mass = 80.0, height = 1.8, age = 30 }\n", "wearer.age"),
    "model wearer too tall": (
        "[controller]\nmodel_wearer = { mass = 80.0, height = 2.5 }\n",
        "controller.model_wearer.height",
    ),
    "bool for a number": ("[world]\nfloor_friction = true\n", "world.floor_friction"),
    "unknown controller": ('[controller]\nname = "magic"\n', "controller.name"),
    "push force length": ("[[pushes]]\nforce = [1, 2]\n", "pushes[0].force"),
    "not toml": ("duration = = 3\n", "TOML"),
    "control period not whole steps": ("[control]\nrate_hz = 300.0\n", "control.rate_hz"),
    "mass scale out of range": ("[uncertainty]\nmass_scale = 3.0\n", "uncertainty.mass_scale"),
    "upper body moved too far": (
        "[uncertainty]\nupper_body_shift = [0.0, 0.3, 0.0]\n",
        "uncertainty.upper_body_shift",
    ),
    "gain out of range": ("[gains]\nkp_com = -1.0\n", "gains.kp_com"),
    "gain under its old key": ("[controller]\nkp_com = 90.0\n", "now gains.kp_com"),
    "swing bounds crossed": ("[gait]\nswing_min = 0.4\nswing_max = 0.3\n", "gait.swing_max"),
    "removed step adjustment": (
        "[gait]\nstep_adjustment_limit = 0.05\n",
        "gait.step_adjustment_limit was removed: the DCM step adjustment gave way",
    ),
    "removed swing option": ("[gait]\nswing_ramp = 0.05\n", "gait.swing_ramp was removed"),
    "removed touchdown depth": (
        "[gait]\ntouchdown_depth = 0.005\n",
        "gait.touchdown_depth was removed: the swing ends in a straight descent",
    ),
    "landing longer than the swing": (
        "[gait]\nstep_period = 0.3\nlanding_time = 0.19\n",
        "gait.landing_time: expected less than the swing's 0.165 s",
    ),
    "landing lead past the landing": (
        "[gait]\nlanding_time = 0.02\nlanding_lead = 0.03\n",
        "gait.landing_lead: expected at most gait.landing_time (0.02 s)",
    ),
    "push on an unknown body": (
        '[[pushes]]\nbody = "nosuchbody"\nforce = [10.0, 0.0, 0.0]\n',
        "pushes[0].body: unknown body 'nosuchbody'",
    ),
    "log rate not dividing": (
        "[control]\nrate_hz = 500.0\n[log]\nrate_hz = 300.0\n",
        "log.rate_hz",
    ),
}


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_bad_scenario_exits_2_with_one_line_naming_file_and_key(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text, key = BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=re.escape(key)):
        load_scenario(path)
    out = tmp_path / "out" / "run"
    status = main(["run", str(path), "--log", str(out), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert len(err.splitlines()) == 1, err
    assert str(path) in err and key in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        (b"\xcc\xcdname = 'x'\n", "not a UTF-8 text file (a scenario file is TOML, UTF-8"),
        (b"name = 'caf\xe9'\n", "byte 0xe9 at position 11"),
        (None, "cannot read the scenario file"),  # a folder
    ],
    ids=["latin-1 start", "latin-1 inside", "a folder"],
)
def test_unreadable_scenario_exits_2_naming_the_file_and_what_was_expected(
    content: bytes | None, expected: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.toml"
    if content is None:
        path.mkdir()
    else:
        path.write_bytes(content)
    status = main(["run", str(path), "--log", str(tmp_path / "out" / "run"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert len(err.splitlines()) == 1, err
    assert f"{path}: " in err and expected in err, err
    assert not (tmp_path / "out").exists()


def test_check_validates_every_shipped_file_and_names_each_bad_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """coex-sim check: one line per file; status 0 when all are valid, 2 when any is not,
    and nothing written."""
    shipped = sorted((Path(__file__).resolve().parent.parent / "scenarios").glob("*.toml"))
    assert main(["check", *map(str, shipped)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == len(shipped)
    for path, line in zip(shipped, out, strict=True):
        kind = "campaign" if path.name.startswith("campaign_") else "scenario"
        assert line.startswith(f"{path}: a valid {kind}"), line
    assert "72 runs" in next(line for line in out if "campaign_paper" in line)
    bad = tmp_path / "bad.toml"
    bad.write_text('[[pushes]]\nbody = "nosuchbody"\n')
    assert main(["check", str(shipped[0]), str(bad)]) == 2
    captured = capsys.readouterr()
    assert len(captured.out.splitlines()) == 1
    (line,) = captured.err.splitlines()
    assert line.startswith(f"coex-sim check: {bad}: pushes[0].body: unknown body")
    assert list(tmp_path.iterdir()) == [bad]


def test_bad_command_line_override_exits_2(tmp_path: Path) -> None:
    """--wearer with an unknown id or a word is refused before anything runs."""
    for wearer in ("13", "tall"):
        assert (
            main(["run", str(SCENARIOS[0]), "--wearer", wearer, "--log", str(tmp_path / "o")]) == 2
        )
    assert list(tmp_path.iterdir()) == []


def test_custom_wearer_parses_for_the_simulated_and_the_models_wearer() -> None:
    from sim.experiment import resolve_wearer

    s = parse_scenario(
        {
            "wearer": {"mass": 110, "height": 1.95},
            "controller": {"model_wearer": {"mass": 90.0, "height": 1.8, "breadth": 0.5}},
        }
    )
    assert s.wearer == WearerSection(mass=110.0, height=1.95)
    assert isinstance(s.wearer.mass, float) and s.wearer.breadth is None
    assert s.controller.model_wearer == WearerSection(90.0, 1.8, 0.5)
    assert wearer_label(s.wearer) == "110kg_1.95m"
    assert wearer_label(s.controller.model_wearer) == "90kg_1.8m_0.5m"
    w = resolve_wearer(s.wearer)
    assert (w.mass, w.height, w.id) == (110.0, 1.95, None)
    assert w.breadth == pytest.approx(0.49 * 1.95 / 1.75)  # the nominal's, scaled by height
    assert s.replace(duration=1.0).wearer == s.wearer  # survives a round trip


def test_negative_wearer_mass_names_file_and_key(tmp_path: Path) -> None:
    path = tmp_path / "x.toml"
    path.write_text("wearer = { mass = -5.0, height = 1.95 }\n")
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert str(err.value) == f"{path}: wearer.mass: expected a value in [30, 200] kg, got -5.0"


def test_wearer_option_parses_like_the_scenario_table() -> None:
    assert parse_wearer("mass=110,height=1.95") == WearerSection(110.0, 1.95)
    assert parse_wearer(" mass=110, height=1.95, breadth=0.5 ") == WearerSection(110.0, 1.95, 0.5)
    assert parse_wearer("12") == 12 and parse_wearer("nominal") == "nominal"
    for text, key in (
        ("mass=-5,height=1.95", "wearer.mass"),
        ("mass=110,height=tall", "wearer.height"),
        ("mass=110,height=1.95,age=30", "wearer.age"),
        ("mass=110,1.95", "wearer"),
        ("mass=110", "wearer"),
    ):
        with pytest.raises(ScenarioError, match=re.escape(key)):
            parse_wearer(text)


def test_bad_custom_wearer_option_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = str(tmp_path / "o")
    assert main(["run", str(SCENARIOS[0]), "--wearer", "mass=-5,height=1.95", "--log", log]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "wearer.mass" in err, err
    assert list(tmp_path.iterdir()) == []


def test_replace_accepts_sections_and_revalidates() -> None:
    """Scenario.replace takes a changed section (as the CLI's --controller does) and checks it."""
    s = load_scenario(SCENARIOS[0])
    changed = s.replace(controller=replace(s.controller, name="balance"), duration=1.0)
    assert changed.controller.name == "balance" and changed.duration == 1.0
    with pytest.raises(ScenarioError, match="controller.name"):
        s.replace(controller=replace(s.controller, name="magic"))


def test_missing_scenario_file_exits_2(tmp_path: Path) -> None:
    assert main(["run", str(tmp_path / "none.toml")]) == 2


def test_uncertainty_changes_the_simulated_wearer_not_the_controllers_model() -> None:
    import mujoco
    import numpy as np

    from sim.experiment import controller_model, make_world, resolve_wearer

    base = parse_scenario({"wearer": 5, "controller": {"model_wearer": "simulated"}})
    shift = np.array([0.03, -0.02, 0.01])
    changed = base.replace(uncertainty={"mass_scale": 1.3, "upper_body_shift": list(shift)})
    w0, w1 = make_world(base), make_world(changed)
    wearer = resolve_wearer(5)
    assert w1.robot.total_mass - w0.robot.total_mass == pytest.approx(0.3 * wearer.mass)
    # the upper body alone moves: the system CoM by its mass share of the shift
    w2 = make_world(base.replace(uncertainty={"upper_body_shift": list(shift)}))
    w2.data.qpos[:] = w0.data.qpos  # the same pose (the standing pose re-centres the CoM)
    for w in (w0, w2):
        mujoco.mj_forward(w.model, w.data)
    ub = mujoco.mj_name2id(w2.model, mujoco.mjtObj.mjOBJ_BODY, "upper_body_wearer")
    share = w2.model.body_mass[ub] / w2.robot.total_mass
    R = w2.data.xmat[w2.pelvis_body].reshape(3, 3)  # pelvis axes to world
    moved = w2.data.subtree_com[0] - w0.data.subtree_com[0]
    np.testing.assert_allclose(moved, share * (R @ shift), atol=1e-12)
    # the controller's model knows the wearer as listed, whatever the uncertainty
    m0, m1 = controller_model(base, wearer), controller_model(changed, wearer)
    assert m1.total_mass == m0.total_mass == pytest.approx(w0.robot.total_mass)
