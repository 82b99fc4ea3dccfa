"""Metrics of a run (``sim.metrics``) on synthetic traces with known answers."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sim.metrics import (
    RunOutcome,
    compute_metrics,
    paper_scores,
    write_metrics,
    zmp_margin,
    zmp_settling,
)
from sim.trace import Trace

NBODY = 2
NU = 8
HALF = np.array([0.125, 0.07])  # sole half length and half width, m
FEET_Y = 0.088  # foot centre lines at y = +-0.088 m (0.176 m apart)
OUTCOME = RunOutcome(
    duration=20.0, t_end=20.0, fell=False, t_fall=None, fall_reason=None, error=None
)


def make_trace(
    t: np.ndarray, rate_hz: float, **arrays: np.ndarray | dict[str, np.ndarray]
) -> Trace:
    """A Trace of ``len(t)`` samples: ``arrays`` override fields, the rest zeros.

    Defaults that are not zeros: flat soles (identity ``sole_rot``) at y = +-0.088 m, both
    in contact, applied torque equal to the commanded one (both zero).
    """
    n = len(t)
    sole_pos = np.zeros((n, 2, 3))
    sole_pos[:, 0, 1], sole_pos[:, 1, 1] = FEET_Y, -FEET_Y
    fields: dict[str, object] = {
        "q": np.zeros((n, 7 + NU)),
        "v": np.zeros((n, 6 + NU)),
        "body_pos": np.zeros((n, NBODY, 3)),
        "body_quat": np.zeros((n, NBODY, 4)),
        "com": np.zeros((n, 3)),
        "com_ref": np.full((n, 3), np.nan),
        "zmp": np.zeros((n, 3)),
        "zmp_ref": np.full((n, 3), np.nan),
        "sole_pos": sole_pos,
        "sole_rot": np.tile(np.eye(3), (n, 2, 1, 1)),
        "foot_force": np.zeros((n, 2, 3)),
        "foot_cop": np.zeros((n, 2, 3)),
        "foot_contact": np.ones((n, 2), dtype=bool),
        "tau_cmd": np.zeros((n, NU)),
        "tau": np.zeros((n, NU)),
        "push_force": np.zeros((n, 3)),
        "push_point": np.zeros((n, 3)),
        "torso_pitch_rate": np.zeros(n),
        "diagnostics": {},
    }
    fields.update(arrays)
    return Trace(
        rate_hz=rate_hz,
        joint_names=[f"j{k}" for k in range(NU)],
        body_names=["world", "pelvis"],
        t=np.asarray(t, dtype=float),
        foot_half_size=HALF,
        **fields,
    )


def times(duration: float, rate_hz: float) -> np.ndarray:
    """Sample times 0, 1/rate, ..., up to (excluding) ``duration``, s."""
    return np.arange(round(duration * rate_hz)) / rate_hz


def signal_trace(x: np.ndarray, y: np.ndarray, pitch: np.ndarray, rate_hz: float) -> Trace:
    """A trace whose scored signals are ``x``, ``y`` (ZMP, m) and ``pitch`` (rad/s)."""
    t = times(len(x) / rate_hz, rate_hz)
    zmp = np.zeros((len(t), 3))
    zmp[:, 0], zmp[:, 1] = x, y
    return make_trace(t, rate_hz, zmp=zmp, torso_pitch_rate=pitch)


def reference_scores(t: np.ndarray, x: np.ndarray) -> tuple[float, int]:
    """Mean windowed peak-to-peak by time masks: windows [4 + 0.6 k, 5.2 + 0.6 k) within data.

    A window counts if its end is at most the time the samples span (last sample plus one
    period of 0.01 s); non-finite samples ignored, all-NaN windows skipped.
    """
    values, n, eps = [], 0, 1e-9
    t_stop = t[-1] + 0.01
    while 4.0 + 0.6 * n + 1.2 <= t_stop + eps:
        t0 = 4.0 + 0.6 * n
        w = x[(t >= t0 - eps) & (t < t0 + 1.2 - eps)]
        w = w[np.isfinite(w)]
        if w.size:
            values.append(w.max() - w.min())
        n += 1
    return (float(np.mean(values)) if values else math.nan), n


def test_sinusoid_peak_to_peak_is_twice_the_amplitude() -> None:
    """Sines of period 1.2 s (any phase) sampled at 100 Hz score 2 A to 1e-3 relative."""
    t = times(20.0, 100.0)
    w = 2 * np.pi / 1.2
    A = {"zmp_x_p2p": 0.04, "zmp_y_p2p": 0.11, "pitch_rate_p2p": 0.3}
    trace = signal_trace(
        A["zmp_x_p2p"] * np.sin(w * t + 0.3),
        A["zmp_y_p2p"] * np.cos(w * t + 1.1) + 0.02,
        A["pitch_rate_p2p"] * np.sin(w * t - 2.0),
        100.0,
    )
    scores = paper_scores(trace)
    for key, a in A.items():
        assert scores[key] == pytest.approx(2 * a, rel=1e-3)


def test_1khz_trace_scores_as_its_100hz_decimation() -> None:
    """Decimating inside paper_scores equals scoring the trace's every 10th sample."""
    rng = np.random.default_rng(0)
    x, y, p = rng.normal(size=(3, 20000))
    fast = signal_trace(x, y, p, 1000.0)
    slow = signal_trace(x[::10], y[::10], p[::10], 100.0)
    assert paper_scores(fast) == paper_scores(slow)
    assert paper_scores(fast)["n_windows"] == 25


@pytest.mark.parametrize("rate_hz", [50.0, 250.0, 1001.0])
def test_rate_not_a_multiple_of_100_hz_raises(rate_hz: float) -> None:
    trace = signal_trace(np.zeros(3000), np.zeros(3000), np.zeros(3000), rate_hz)
    with pytest.raises(ValueError, match="whole number"):
        paper_scores(trace)


@pytest.mark.parametrize("n_samples", [2000, 2001])
def test_window_count_of_a_20_s_run(n_samples: int) -> None:
    """20 s from t = 4 s: floor((20 - 4 - 1.2) / 0.6) + 1 = 25 windows, the last [18.4, 19.6).

    Holds whether the recording stops at 19.99 s (2000 samples) or 20.00 s (2001).
    """
    assert math.floor((20 - 4 - 1.2) / 0.6) + 1 == 25
    x = np.random.default_rng(1).normal(size=n_samples)
    trace = signal_trace(x, x, x, 100.0)
    scores = paper_scores(trace)
    expected, n = reference_scores(trace.t, x)
    assert scores["n_windows"] == n == 25
    assert scores["zmp_x_p2p"] == pytest.approx(expected, rel=1e-12)


def test_samples_before_t_start_are_ignored() -> None:
    """A spike at 2 s or 3.99 s changes nothing; one at 4.00 s (the first scored) does."""
    x = np.random.default_rng(2).normal(size=2000)
    base = paper_scores(signal_trace(x, x, x, 100.0))
    for k in (200, 399):
        spiked = x.copy()
        spiked[k] = 1e6
        assert paper_scores(signal_trace(spiked, spiked, spiked, 100.0)) == base
    spiked = x.copy()
    spiked[400] = 1e6
    assert paper_scores(signal_trace(spiked, x, x, 100.0))["zmp_x_p2p"] > 1e4


def test_nan_samples_are_ignored_and_empty_windows_skipped() -> None:
    """NaNs inside windows are skipped; a window with no finite sample leaves the mean."""
    rng = np.random.default_rng(3)
    x = rng.normal(size=2000)
    x[rng.choice(2000, 300, replace=False)] = np.nan
    x[400:580] = np.nan  # [4.0, 5.8): windows 0 and 1 have no finite sample
    trace = signal_trace(x, np.full(2000, np.nan), np.zeros(2000), 100.0)
    scores = paper_scores(trace)
    expected, n = reference_scores(trace.t, x)
    assert scores["n_windows"] == n == 25
    assert scores["zmp_x_p2p"] == pytest.approx(expected, rel=1e-12)
    assert math.isnan(scores["zmp_y_p2p"])
    assert scores["pitch_rate_p2p"] == 0.0


@pytest.mark.parametrize("duration", [3.0, 5.19])
def test_no_complete_window_gives_nan(duration: float) -> None:
    """Less than 1.2 s of data from t = 4 s on: NaN scores, 0 windows."""
    n = round(duration * 100)
    scores = paper_scores(signal_trace(np.ones(n), np.ones(n), np.ones(n), 100.0))
    assert scores["n_windows"] == 0
    assert all(math.isnan(scores[k]) for k in ("zmp_x_p2p", "zmp_y_p2p", "pitch_rate_p2p"))


def margin_trace(points: list[tuple[float, float]], contact: tuple[bool, bool]) -> Trace:
    """One sample per ZMP point, the feet flat at y = +-0.088 m with the given contacts."""
    n = len(points)
    zmp = np.zeros((n, 3))
    zmp[:, :2] = points
    return make_trace(times(n / 100, 100.0), 100.0, zmp=zmp, foot_contact=np.tile(contact, (n, 1)))


def test_zmp_margin_single_support() -> None:
    """Left foot alone (centre (0, 0.088)): inside, outside an edge, outside a corner."""
    points = [
        (0.0, FEET_Y),  # centre: the half width
        (0.1, FEET_Y + 0.05),  # 0.02 from the outer side edge, 0.025 from the toe
        (0.135, FEET_Y),  # 0.01 beyond the toe edge
        (0.125 + 0.03, FEET_Y + 0.07 + 0.04),  # beyond the toe-outer corner by (0.03, 0.04)
        (0.0, 0.0),  # between the feet: 0.018 beyond the inner edge
    ]
    margin = zmp_margin(margin_trace(points, (True, False)))
    np.testing.assert_allclose(margin, [0.07, 0.02, -0.01, -0.05, -0.018], atol=1e-12)


def test_zmp_margin_double_support_and_no_contact() -> None:
    """Both feet: a 0.25 x 0.316 m rectangle; no contact or no ZMP gives NaN."""
    points = [(0.0, 0.0), (0.0, 0.15), (-0.13, 0.0)]
    margin = zmp_margin(margin_trace(points, (True, True)))
    np.testing.assert_allclose(margin, [0.125, 0.008, -0.005], atol=1e-12)
    assert np.isnan(zmp_margin(margin_trace(points, (False, False)))).all()
    trace = margin_trace([(np.nan, np.nan)], (True, True))
    assert np.isnan(zmp_margin(trace)).all()


def test_zmp_margin_uses_the_sole_orientation() -> None:
    """A left foot yawed 90 degrees spans x in [-0.07, 0.07]: (0.1, 0.088) is 0.03 outside.

    A foot pitched by 60 degrees projects to half its length (x in [-0.0625, 0.0625]).
    """
    trace = margin_trace([(0.1, FEET_Y), (0.0, FEET_Y)], (True, False))
    yaw = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    trace.sole_rot[:, 0] = yaw
    np.testing.assert_allclose(zmp_margin(trace), [-0.03, 0.07], atol=1e-12)
    c, s = math.cos(math.pi / 3), math.sin(math.pi / 3)
    trace.sole_rot[:, 0] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    trace.zmp[:, 0] = [0.1, 0.05]
    np.testing.assert_allclose(zmp_margin(trace), [-0.0375, 0.0125], atol=1e-12)


def test_compute_metrics_margin_tracking_torques_and_diagnostics() -> None:
    n = 400
    t = times(n / 100, 100.0)
    zmp = np.zeros((n, 3))
    zmp[: n // 2, 0] = 0.05  # margin 0.075, then 0.125 (double support, centred)
    tau_cmd = np.zeros((n, NU))
    tau_cmd[:, 0] = 10.0
    tau_cmd[:, 1] = -30.0
    tau = tau_cmd.copy()
    tau[:100, 0] = 8.0  # a quarter of the samples saturated at 8 N m
    tau[:, 1] = -20.0  # always saturated at 20 N m
    tau[:, 2] = tau_cmd[:, 2] = 5.0 + 1e-10  # within 1e-9: not saturated
    tau_cmd[:, 2] += 5e-10
    com_ref = np.full((n, 3), np.nan)
    com_ref[n // 2 :] = [-0.01, 0.02, -0.02]  # error (0.01, -0.02, 0.02): norm 0.03
    zmp_ref = np.zeros((n, 3))
    zmp_ref[:, 1] = 0.04
    qp_status = np.zeros(n)
    qp_status[:7] = 2.0
    qp_status[7] = np.nan  # a tick without a solve is not counted
    solve_time = np.full(n, 1e-3)
    solve_time[-1] = 5e-3
    task_err = np.zeros((n, 2))
    task_err[:, 1] = np.arange(n)
    trace = make_trace(
        t,
        100.0,
        zmp=zmp,
        tau_cmd=tau_cmd,
        tau=tau,
        com_ref=com_ref,
        zmp_ref=zmp_ref,
        diagnostics={"qp_status": qp_status, "solve_time": solve_time, "task_err": task_err},
    )
    info = {"scenario": "free", "wearer": 3, "controller": "ZIF"}
    m = compute_metrics(trace, OUTCOME, info)

    assert m["outcome"] == {
        "duration": 20.0,
        "t_end": 20.0,
        "fell": False,
        "t_fall": None,
        "fall_reason": None,
        "error": None,
    }
    assert m["info"] == info
    assert m["samples"] == n and m["rate_hz"] == 100.0
    assert m["scores"]["n_windows"] == 0 and m["scores"]["zmp_x_p2p"] is None
    assert m["zmp_margin_min"] == pytest.approx(0.075, abs=1e-12)
    assert m["zmp_margin_mean"] == pytest.approx(0.1, abs=1e-12)
    assert m["zmp_inside_fraction"] == 1.0  # every margin is positive
    com = m["com_tracking_rms"]
    assert com["x"] == pytest.approx(0.01) and com["y"] == pytest.approx(0.02)
    assert com["z"] == pytest.approx(0.02) and com["norm"] == pytest.approx(0.03)
    zrms = m["zmp_tracking_rms"]
    assert zrms["x"] == pytest.approx(0.05 / math.sqrt(2))
    assert zrms["y"] == pytest.approx(0.04)
    assert zrms["norm"] == pytest.approx(math.sqrt(0.05**2 / 2 + 0.04**2))
    assert m["tau_peak"]["j0"] == 10.0 and m["tau_peak"]["j1"] == 20.0
    frac = m["tau_saturated_fraction"]
    assert frac["j0"] == 0.25 and frac["j1"] == 1.0 and frac["j2"] == 0.0 and frac["j3"] == 0.0
    d = m["diagnostics"]
    assert d["qp_status_counts"] == {"0": n - 8, "2": 7}
    assert d["solve_time_ms"]["mean"] == pytest.approx(1.0 + 4.0 / n)
    assert d["solve_time_ms"]["max"] == pytest.approx(5.0)
    assert d["solve_time_ms"]["p99"] == pytest.approx(1.0)
    assert d["task_err"]["max"] == [0.0, n - 1.0]
    assert d["task_err"]["p99"] == [0.0, pytest.approx(0.99 * (n - 1))]


def test_no_reference_gives_null_tracking() -> None:
    m = compute_metrics(make_trace(times(1.0, 100.0), 100.0), OUTCOME)
    assert m["com_tracking_rms"] is None and m["zmp_tracking_rms"] is None
    assert m["info"] == {}


def test_write_metrics_valid_json_null_for_nan_no_temp_file(tmp_path: Path) -> None:
    """Sorted, indented, strict JSON (NaN as null); only the target file remains."""
    trace = make_trace(times(1.0, 100.0), 100.0, foot_contact=np.zeros((100, 2), dtype=bool))
    outcome = RunOutcome(20.0, 6.3, True, 6.3, "pelvis below 0.5 m", None)
    m = compute_metrics(trace, outcome, {"wearer": 11})
    path = tmp_path / "runs" / "metrics.json"
    assert write_metrics(path, m) == path
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text

    def reject(token: str) -> None:
        raise AssertionError(f"non-standard JSON token {token}")

    loaded = json.loads(text, parse_constant=reject)
    assert loaded == m
    assert loaded["zmp_inside_fraction"] is None
    assert loaded["zmp_margin_min"] is None and loaded["outcome"]["fall_reason"] == (
        "pelvis below 0.5 m"
    )
    assert text == json.dumps(loaded, sort_keys=True, indent=2) + "\n"
    assert [p.name for p in path.parent.iterdir()] == ["metrics.json"]


def test_write_metrics_failure_keeps_the_old_file(tmp_path: Path) -> None:
    """Raw NaN/inf become null; an unserializable value raises and changes nothing."""
    path = write_metrics(tmp_path / "m.json", {"a": float("nan"), "b": np.float64(np.inf)})
    assert json.loads(path.read_text()) == {"a": None, "b": None}
    with pytest.raises(TypeError):
        write_metrics(path, {"a": object()})
    assert json.loads(path.read_text()) == {"a": None, "b": None}
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]


def test_ticks_that_hit_the_qp_budget_are_counted() -> None:
    """``qp_budget_hit`` (0 or 1 a tick) becomes the number of ticks that hit the budget;
    a tick without a solve (NaN) is not counted. The skipped levels get series stats."""
    n = 50
    hit = np.zeros(n)
    hit[[3, 10, 11]] = 1.0
    hit[20] = np.nan
    skipped = 2.0 * hit
    trace = make_trace(
        times(n / 100, 100.0),
        100.0,
        zmp=np.zeros((n, 3)),
        diagnostics={"qp_budget_hit": hit, "qp_levels_skipped": skipped},
    )
    d = compute_metrics(trace, OUTCOME)["diagnostics"]
    assert d["qp_budget_hit_ticks"] == 3
    assert "qp_budget_hit" not in d
    assert d["qp_levels_skipped"]["max"] == 2.0


def test_zmp_settling_leaves_out_the_50_ms_after_each_touchdown() -> None:
    """A reference stepping 0.2 m every 0.6 s, the ZMP 1 cm ahead of it with a 10 cm kick
    back for 40 ms after each touchdown: the largest error from 50 ms after a touchdown is
    the 1 cm; a touchdown missing from the log leaves its kick in (9 cm); the peak-to-peak
    ratio is the windowed ZMP's over the reference's, by the masks of
    :func:`reference_scores`, above 1 by the kicks."""
    rate = 100.0
    t = times(12.0, rate)
    ref = 0.2 * np.floor(t / 0.6)
    x = ref + 0.01
    touchdowns = np.arange(1.0, 12.0, 0.6)
    for t_k in touchdowns:
        x[(t >= t_k - 1e-9) & (t < t_k + 0.04 - 1e-9)] -= 0.1
    zmp, zmp_ref = np.zeros((len(t), 3)), np.zeros((len(t), 3))
    zmp[:, 0], zmp_ref[:, 0] = x, ref
    events = np.zeros((len(touchdowns), 5))
    events[:, 0] = touchdowns
    trace = make_trace(t, rate, zmp=zmp, zmp_ref=zmp_ref, touchdowns=events)
    settling = zmp_settling(trace)
    assert settling["x_error_max"] == pytest.approx(0.01)
    assert settling["x_error_p99"] == pytest.approx(0.01)
    expected = reference_scores(t, x)[0] / reference_scores(t, ref)[0]
    assert settling["x_p2p_ratio"] == pytest.approx(expected, rel=1e-12)
    assert settling["x_p2p_ratio"] > 1.0
    missing = np.delete(events, np.flatnonzero(np.isclose(touchdowns, 4.6)), axis=0)
    trace = make_trace(t, rate, zmp=zmp, zmp_ref=zmp_ref, touchdowns=missing)
    assert zmp_settling(trace)["x_error_max"] == pytest.approx(0.09)


def test_zmp_settling_unpushed_leaves_out_the_pushed_step_and_the_next() -> None:
    """Touchdowns every 0.6 s from 1 s, the ZMP 1 cm ahead of its reference; a push from
    6.0 to 6.1 s (in the step from 5.8 s) with the ZMP 8 cm off through that step and the
    next (to 7.0 s), and 4 cm off in the step after those (7.0 to 7.6 s): the largest error
    is the push's 8 cm, outside the two pushed steps the 4 cm; without a push both are
    the same."""
    rate = 100.0
    t = times(12.0, rate)
    touchdowns = np.arange(1.0, 12.0, 0.6)
    x = np.full(len(t), 0.01)
    x[(t >= 5.8 + 0.05) & (t < 7.0)] = 0.08
    x[(t >= 7.0 + 0.05) & (t < 7.6)] = 0.04
    zmp, zmp_ref, push = np.zeros((len(t), 3)), np.zeros((len(t), 3)), np.zeros((len(t), 3))
    zmp[:, 0] = x
    push[(t >= 6.0) & (t < 6.1), 0] = 100.0
    events = np.zeros((len(touchdowns), 5))
    events[:, 0] = touchdowns
    trace = make_trace(t, rate, zmp=zmp, zmp_ref=zmp_ref, touchdowns=events, push_force=push)
    settling = zmp_settling(trace)
    assert settling["x_error_max"] == pytest.approx(0.08)
    assert settling["x_error_max_unpushed"] == pytest.approx(0.04)
    unpushed = make_trace(t, rate, zmp=zmp, zmp_ref=zmp_ref, touchdowns=events)
    assert zmp_settling(unpushed)["x_error_max_unpushed"] == pytest.approx(0.08)
