"""Bad input is refused with an error that says what is wrong.

- State arguments (wrong length or shape, NaN/inf, zero quaternion, unknown frame): a
  ValueError whose message names the argument and, for shapes, the expected and the
  received size (the API contract).
- Models: a missing file is a FileNotFoundError naming the path; an MJCF outside the
  supported class (ball joint, two joints on one body, a second free joint, a hinge tree
  welded to the world) is a ValueError naming the offending body or joint.
"""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest
from reference import Case

from coex_ctrl import dynamics, kinematics
from coex_ctrl.model import RobotModel

INERTIAL = '<inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>'


def _names(message: str, argument: str) -> bool:
    """``argument`` is in ``message`` as a whole identifier (``v`` does not match ``vdot``)."""
    return (
        re.search(rf"(?<![A-Za-z0-9_]){re.escape(argument)}(?![A-Za-z0-9_])", message) is not None
    )


def _calls(case: Case, q, v, vdot, f_ext=None):
    """Every public state function of the API, with the given arguments."""
    model = case.ours
    return {
        "kinematics.compute": lambda: kinematics.compute(model, q, v),
        "mass_matrix": lambda: dynamics.mass_matrix(model, q),
        "mne": lambda: dynamics.mne(model, q, v),
        "inverse_dynamics": lambda: dynamics.inverse_dynamics(model, q, v, vdot, f_ext),
        "centroidal_map": lambda: dynamics.centroidal_map(model, q, v),
    }


def _uses(function: str, argument: str) -> bool:
    if argument == "q":
        return True
    if argument == "v":
        return function != "mass_matrix"
    return function == "inverse_dynamics"


# ------------------------------------------------------------------ state arguments


@pytest.mark.parametrize("argument", ["q", "v", "vdot"])
def test_wrong_length_raises_value_error_naming_argument_and_sizes(
    case: Case, argument: str
) -> None:
    """Too short, too long or 2-D: ValueError naming the argument, expected and received size."""
    q, v, vdot = case.states[0]
    good = {"q": q, "v": v, "vdot": vdot}
    expected = len(good[argument])
    for bad in (good[argument][:-1], np.append(good[argument], 0.0), good[argument][None, :]):
        args = dict(good, **{argument: bad})
        for function, call in _calls(case, **args).items():
            if not _uses(function, argument):
                continue
            with pytest.raises(ValueError) as err:
                call()
            msg = str(err.value)
            where = f"{function} with {argument} of shape {bad.shape}: {msg!r}"
            assert _names(msg, argument), f"message does not name {argument!r}: {where}"
            assert str(expected) in msg, f"message does not give the expected size: {where}"
            received = str(bad.shape[-1]) if bad.ndim == 1 else str(bad.shape)
            assert received in msg or str(bad.shape) in msg, f"no received size: {where}"


@pytest.mark.parametrize("argument", ["q", "v", "vdot"])
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_entry_raises_value_error_naming_argument(
    case: Case, argument: str, value: float
) -> None:
    """A NaN or inf anywhere in q, v or vdot: ValueError naming the argument."""
    q, v, vdot = case.states[0]
    good = {"q": q, "v": v, "vdot": vdot}
    for index in (0, len(good[argument]) - 1):
        bad = good[argument].copy()
        bad[index] = value
        args = dict(good, **{argument: bad})
        for function, call in _calls(case, **args).items():
            if not _uses(function, argument):
                continue
            with pytest.raises(ValueError) as err:
                call()
            assert _names(str(err.value), argument), f"{function}: {str(err.value)!r}"


def test_zero_quaternion_raises_value_error_naming_q(case: Case) -> None:
    """q with a zero base quaternion: ValueError naming q."""
    q, v, vdot = case.states[0]
    q = q.copy()
    q[3:7] = 0.0
    for function, call in _calls(case, q, v, vdot).items():
        with pytest.raises(ValueError) as err:
            call()
        assert _names(str(err.value), "q"), f"{function}: {str(err.value)!r}"


def test_unknown_frame_in_f_ext_raises_value_error_naming_f_ext_and_frame(case: Case) -> None:
    """f_ext with a name that is no frame: ValueError naming f_ext and the bad name."""
    q, v, vdot = case.states[0]
    f_ext = {case.ours.frame_names[0]: np.ones(6), "no_such_frame": np.ones(6)}
    with pytest.raises(ValueError) as err:
        dynamics.inverse_dynamics(case.ours, q, v, vdot, f_ext)
    msg = str(err.value)
    assert _names(msg, "f_ext"), msg
    assert "no_such_frame" in msg, msg


@pytest.mark.parametrize("wrench", [np.ones(5), np.ones(7), np.ones((6, 1)), [np.nan] * 6])
def test_bad_wrench_in_f_ext_raises_value_error_naming_f_ext(case: Case, wrench) -> None:
    """A wrench that is not 6 finite numbers: ValueError naming f_ext."""
    q, v, vdot = case.states[0]
    with pytest.raises(ValueError) as err:
        dynamics.inverse_dynamics(case.ours, q, v, vdot, {case.ours.frame_names[0]: wrench})
    assert "f_ext" in str(err.value), str(err.value)


def test_unknown_frame_in_kinematics_frames_raises_value_error_naming_the_frame(
    case: Case,
) -> None:
    """kinematics.compute(frames=[unknown]): ValueError naming the unknown frame."""
    q, v, _ = case.states[0]
    with pytest.raises(ValueError) as err:
        kinematics.compute(case.ours, q, v, frames=["no_such_frame"])
    assert "no_such_frame" in str(err.value), str(err.value)


# ------------------------------------------------------------------ models


def test_from_mjcf_missing_file_raises_file_not_found_naming_path(tmp_path: Path) -> None:
    """from_mjcf on a path that does not exist: FileNotFoundError with the path."""
    path = tmp_path / "missing" / "robot.xml"
    with pytest.raises(FileNotFoundError) as err:
        RobotModel.from_mjcf(path)
    assert str(path) in str(err.value)
    with pytest.raises(FileNotFoundError):
        RobotModel.from_mjcf(str(path))


def test_from_mjcf_unparsable_file_raises_value_error_naming_path(tmp_path: Path) -> None:
    """An MJCF MuJoCo cannot compile: ValueError with the path."""
    path = tmp_path / "broken.xml"
    path.write_text("<mujoco><worldbody><body name='b'><joint type='hinge'/></body>")
    with pytest.raises(ValueError) as err:
        RobotModel.from_mjcf(path)
    assert str(path) in str(err.value)


def _body(name: str, joints: str, children: str = "", pos: str = "0 0 0.1") -> str:
    return f'<body name="{name}" pos="{pos}">{joints}{INERTIAL}{children}</body>'


def _mjcf(worldbody: str) -> str:
    return f'<mujoco model="bad"><worldbody>{worldbody}</worldbody></mujoco>'


FREE = '<freejoint name="root"/>'
BAD_MODELS = {
    # name: (MJCF, names of which at least one must be in the message)
    "ball_joint": (
        _mjcf(_body("base", FREE, _body("arm", '<joint name="shoulder" type="ball"/>'))),
        ["shoulder", "arm"],
    ),
    "two_joints_on_one_body": (
        _mjcf(
            _body(
                "base",
                FREE,
                _body(
                    "arm",
                    '<joint name="ja" type="hinge" axis="0 1 0"/>'
                    '<joint name="jb" type="slide" axis="1 0 0"/>',
                ),
            )
        ),
        ["arm", "ja", "jb"],
    ),
    "second_free_joint": (
        _mjcf(
            _body("base", FREE, _body("arm", '<joint name="elbow" axis="0 1 0"/>'))
            + _body("ball", '<freejoint name="ball_free"/>', pos="1 0 0.1")
        ),
        ["ball", "ball_free"],
    ),
    "hinge_tree_on_the_world_without_free_joint": (
        _mjcf(
            _body(
                "arm",
                '<joint name="shoulder" axis="0 1 0"/>',
                _body("forearm", '<joint name="elbow" axis="0 1 0"/>'),
            )
        ),
        ["arm", "shoulder"],
    ),
    "hinge_tree_on_the_world_beside_the_free_tree": (
        _mjcf(
            _body("base", FREE, _body("leg", '<joint name="hip" axis="0 1 0"/>'))
            + _body("arm", '<joint name="shoulder" axis="0 1 0"/>', pos="1 0 0.1")
        ),
        ["arm", "shoulder"],
    ),
}


@pytest.mark.parametrize("kind", sorted(BAD_MODELS))
def test_unsupported_mjcf_raises_value_error_naming_body_or_joint(
    tmp_path: Path, kind: str
) -> None:
    """from_mjcf and from_mujoco refuse models outside the supported class, naming the
    offending body or joint."""
    xml, culprits = BAD_MODELS[kind]
    path = tmp_path / f"{kind}.xml"
    path.write_text(xml)
    mj_model = mujoco.MjModel.from_xml_path(str(path))  # MuJoCo itself accepts it
    for build in (lambda: RobotModel.from_mjcf(path), lambda: RobotModel.from_mujoco(mj_model)):
        with pytest.raises(ValueError) as err:
            build()
        msg = str(err.value)
        assert any(_names(msg, c) for c in culprits), f"{kind}: {msg!r} names none of {culprits}"
