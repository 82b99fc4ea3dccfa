"""The controlled stop found in a trace (sim.stops): held where both soles are flat and
loaded, the pelvis up and the CoM still, counted when held for 1 s to the run's end and the
controller said it stopped; each condition alone undoes it."""

from __future__ import annotations

import numpy as np
import pytest
from test_metrics import make_trace, times

from sim.stops import COM_SPEED, HOLD, controlled_stop, held, recoveries

RATE = 100.0


def _standing(duration: float = 3.0, stop_at: float | None = 1.0, **changes):
    """A trace standing still from 0 s: soles flat at z = 0 carrying 400 N each, the
    pelvis at 0.9 m; ``stopping`` set from ``stop_at``; ``changes`` edit the arrays."""
    t = times(duration, RATE)
    n = len(t)
    q = np.zeros((n, 15))
    q[:, 2] = 0.9
    force = np.zeros((n, 2, 3))
    force[:, :, 2] = 400.0
    arrays = {"q": q, "foot_force": force, "com": np.tile([0.0, 0.0, 0.8], (n, 1))}
    if stop_at is not None:
        arrays["diagnostics"] = {"stopping": (t >= stop_at).astype(float)}
    for key, edit in changes.items():
        edit(t, arrays.setdefault(key, make_trace(t, RATE).__dict__[key].copy()))
    return make_trace(t, RATE, **arrays)


def test_a_still_double_stance_after_the_stop_is_a_controlled_stop() -> None:
    stop = controlled_stop(_standing(), fell=False)
    assert stop == {"stopping_at": 1.0, "held_from": 0.0, "held_for": pytest.approx(3.0),
                    "stopped": True}  # fmt: skip
    assert not controlled_stop(_standing(), fell=True)["stopped"]
    assert not controlled_stop(_standing(stop_at=None), fell=False)["stopped"]  # never said


def _from(t0: float, value, column=None):
    def edit(t, x):
        rows = t >= t0
        if column is None:
            x[rows] = value
        else:
            x[(rows, *column)] = value

    return edit


@pytest.mark.parametrize(
    "name, changes",
    [
        ("a sole unloaded", {"foot_force": _from(2.5, 5.0, (1, 2))}),
        ("a sole lifted", {"sole_pos": _from(2.5, 0.01, (0, 2))}),
        ("the pelvis low", {"q": _from(2.5, 0.45, (2,))}),
    ],
)
def test_each_condition_undoes_the_hold(name: str, changes: dict) -> None:
    trace = _standing(**changes)
    assert not held(trace)[trace.t >= 2.5].any()
    assert not controlled_stop(trace, fell=False)["stopped"]


def test_a_sole_tilted_or_the_com_moving() -> None:
    def tilt(t, rot):
        a = 2 * 0.05  # rad, twice the tilt allowed
        rot[t >= 2.5, 1] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]

    assert not controlled_stop(_standing(sole_rot=tilt), fell=False)["stopped"]

    def drift(t, com):
        com[:, 0] = 2 * COM_SPEED * np.maximum(t - 2.5, 0.0)

    stop = controlled_stop(_standing(com=drift), fell=False)
    assert not stop["stopped"] and stop["held_from"] is None


def test_the_hold_counts_from_the_last_still_stretch() -> None:
    def wobble(t, com):  # moving until 1.6 s, still after: held for 1.4 s
        com[t < 1.6, 0] = 2 * COM_SPEED * t[t < 1.6]

    stop = controlled_stop(_standing(com=wobble), fell=False)
    assert stop["held_from"] == pytest.approx(1.61)  # the central difference at 1.60 moves
    assert stop["stopped"] and stop["held_for"] >= HOLD
    short = controlled_stop(_standing(duration=2.5, com=wobble), fell=False)
    assert not short["stopped"] and short["held_for"] < HOLD


def test_recoveries_count_the_steps_and_whether_the_stance_came_back() -> None:
    def counting(t, x):
        x["recoveries"] = np.where(t >= 1.2, 1.0, 0.0) + np.where(t >= 1.8, 1.0, 0.0)

    trace = _standing(stop_at=None)
    counting(trace.t, trace.diagnostics)
    assert recoveries(trace, fell=False) == {
        "recoveries": 2, "first_at": pytest.approx(1.2), "standing_again": True
    }  # fmt: skip
    assert not recoveries(trace, fell=True)["standing_again"]
    moving = _standing(stop_at=None, com=_from(2.5, [0.1, 0.0, 0.8]))
    assert not recoveries(moving, fell=False)["standing_again"]  # a jump in its last second
    quiet = _standing(stop_at=None)
    assert recoveries(quiet, fell=False) == {
        "recoveries": 0, "first_at": None, "standing_again": True
    }  # fmt: skip
