"""What a run is scored on: the paper's robustness scores and the project's own metrics.

:func:`paper_scores` reproduces the scores of the paper (docs/PROTOCOL.md, "How the paper
scored robustness"); :func:`compute_metrics` adds how the run ended, the ZMP stability
margin, tracking errors, torques and the controller's diagnostics into one JSON-ready
dict, and :func:`write_metrics` stores it atomically.

Windowing convention of :func:`paper_scores`. The trace is decimated to ``rate_hz``
(100 Hz) and cut at the first sample with ``t >= t_start``; from there on the samples are
numbered ``i = 0, 1, ...`` (sample ``i`` at ``t_start + i / rate_hz`` when ``t_start`` is
on the sampling grid). Window ``k`` holds samples ``[k S, k S + W)`` with ``W = window *
rate_hz`` (120) and ``S = stride * rate_hz`` (60): it starts at ``t_start + k stride`` and
covers the half-open interval ``[t_start + k stride, t_start + k stride + window)``. A
window counts only if all its ``W`` samples exist, so with ``M`` samples from ``t_start``
on there are ``floor((M - W) / S) + 1`` windows (0 if ``M < W``), that is
``floor((T - window) / stride) + 1`` with ``T = M / rate_hz`` the time the samples span,
each standing for one sampling period. A 20 s run sampled at 100 Hz (samples at
0, 0.01, ..., 19.99 s, or up to 20.00 s) has ``T = 16`` (or 16.01) s from 4 s on, hence
``floor(14.8 / 0.6) + 1 = 25`` windows, the last one covering [18.4, 19.6) s.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from sim.touchdowns import touchdown_summary
from sim.trace import Trace

__all__ = [
    "RunOutcome",
    "compute_metrics",
    "identification_metrics",
    "paper_scores",
    "write_metrics",
    "zmp_margin",
    "zmp_settling",
]

_SATURATION_TOL = 1e-9  # N m: |tau_cmd| above |tau| by more than this means the motor saturated
_GRID_TOL = 1e-6  # tolerance on "is a whole number" (decimation factor, window in samples)
_CORNER_SIGNS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0]])


@dataclass(frozen=True)
class RunOutcome:
    """How a run ended, as the closed loop reports it.

    Attributes:
        duration: requested run length, s.
        t_end: simulated time reached, s.
        fell: whether the fall detector stopped the run.
        t_fall: time of the fall, s; None if it did not fall.
        fall_reason: what triggered the fall detector, e.g. ``"pelvis below 0.5 m"`` or
            ``"geom 'l_shank' touched the floor"``; None if it did not fall.
        error: the controller's exception text if the run ended on one, else None.
    """

    duration: float
    t_end: float
    fell: bool
    t_fall: float | None
    fall_reason: str | None
    error: str | None


def _whole(x: float, what: str) -> int:
    """``x`` as an int if it is a positive whole number (to ``_GRID_TOL``), else ValueError."""
    n = round(x)
    if n < 1 or abs(x - n) > _GRID_TOL * max(1.0, abs(x)):
        raise ValueError(f"{what} must be a positive whole number, got {x:g}")
    return n


def paper_scores(
    trace: Trace,
    t_start: float = 4.0,
    window: float = 1.2,
    stride: float = 0.6,
    rate_hz: float = 100.0,
) -> dict[str, float]:
    """The paper's robustness scores: mean windowed peak-to-peak of x/y ZMP and pitch rate.

    The signals ``trace.zmp[:, 0]``, ``trace.zmp[:, 1]`` (m) and ``trace.torso_pitch_rate``
    (rad/s) are decimated to ``rate_hz`` (the trace's rate must be a whole multiple of it),
    taken from the first sample at ``t >= t_start`` (to a thousandth of the trace's
    sampling period), cut into the windows of the module docstring, and each window's
    ``max - min`` is averaged over the windows. Non-finite samples (NaN ZMP when no foot
    touches the ground) are ignored inside a window; a window without a finite sample is
    left out of that signal's mean (a signal with no such window scores NaN).

    Args:
        trace: the recorded run.
        t_start: first time scored, s.
        window: window length, s (a whole number of samples at ``rate_hz``).
        stride: shift between consecutive window starts, s (a whole number of samples).
        rate_hz: sampling rate the scores are computed at, Hz.

    Returns:
        ``"zmp_x_p2p"`` (m), ``"zmp_y_p2p"`` (m), ``"pitch_rate_p2p"`` (rad/s) and
        ``"n_windows"``, the number of complete windows in the data (0, with NaN scores,
        when the data from ``t_start`` on is shorter than one window).

    Raises:
        ValueError: if ``trace.rate_hz`` is not a whole multiple of ``rate_hz``, or
            ``window`` or ``stride`` is not a whole number of samples.
    """
    signals = {
        "zmp_x_p2p": trace.zmp[:, 0],
        "zmp_y_p2p": trace.zmp[:, 1],
        "pitch_rate_p2p": trace.torso_pitch_rate,
    }
    return _windowed_p2p(trace, signals, t_start, window, stride, rate_hz)


def _windowed_p2p(
    trace: Trace,
    signals: Mapping[str, np.ndarray],
    t_start: float,
    window: float,
    stride: float,
    rate_hz: float,
) -> dict[str, float]:
    """:func:`paper_scores` of the (N,) ``signals`` sampled as ``trace``."""
    factor = _whole(trace.rate_hz / rate_hz, f"trace rate / scoring rate ({trace.rate_hz:g} Hz)")
    W = _whole(window * rate_hz, "window * rate_hz")
    S = _whole(stride * rate_hz, "stride * rate_hz")
    i0 = int(np.searchsorted(trace.t, t_start - 1e-3 / trace.rate_hz, side="left"))
    M = len(trace.t[i0::factor])
    n_windows = (M - W) // S + 1 if M >= W else 0
    scores: dict[str, float] = {"n_windows": n_windows}
    index = S * np.arange(n_windows)[:, None] + np.arange(W)[None, :]
    for key, x in signals.items():
        xw = np.asarray(x, dtype=float)[i0::factor][index]
        finite = np.isfinite(xw)
        valid = finite.any(axis=1)
        if not valid.any():
            scores[key] = math.nan
            continue
        hi = np.where(finite, xw, -np.inf).max(axis=1)
        lo = np.where(finite, xw, np.inf).min(axis=1)
        scores[key] = float(np.mean((hi - lo)[valid]))
    return scores


def zmp_settling(trace: Trace, settle: float = 0.05, t_start: float = 4.0) -> dict[str, float]:
    """How closely the measured x ZMP follows its reference once each touchdown is over.

    Over the samples from ``t_start`` on (s) with both ZMPs finite, leaving out those
    within ``settle`` after a touchdown (s; ``trace.touchdowns``, as the sensors saw it):

    Returns:
        ``"x_error_max"`` and ``"x_error_p99"``: the largest and the 99th percentile of
        ``|zmp_x - zmp_ref_x|``, m (NaN without such a sample); ``"x_error_max_unpushed"``:
        the largest over those samples outside the steps a push disturbs, the step (from a
        touchdown to the next) that holds a sample of ``trace.push_force`` and the step
        after it, m (the walk's own landings, which the pushes' windows hide; NaN if every
        step was pushed); ``"x_p2p_ratio"``: the paper's windowed peak-to-peak of
        ``zmp_x`` (:func:`paper_scores`, all samples) over that of ``zmp_ref_x`` in the
        same windows.
    """
    t = np.asarray(trace.t, dtype=float)
    error = np.abs(np.asarray(trace.zmp[:, 0] - trace.zmp_ref[:, 0], dtype=float))
    keep = np.isfinite(error) & (t >= t_start - 1e-9)
    t_down = np.asarray(trace.touchdowns, dtype=float).reshape(-1, 5)[:, 0]
    for t_k in t_down:
        keep &= ~((t >= t_k - 1e-9) & (t < t_k + settle - 1e-9))
    unpushed = keep & ~_pushed_steps(t, np.asarray(trace.push_force, dtype=float), t_down)
    p2p = _windowed_p2p(
        trace,
        {"zmp": trace.zmp[:, 0], "ref": trace.zmp_ref[:, 0]},
        t_start,
        window=1.2,
        stride=0.6,
        rate_hz=100.0,
    )
    return {
        "x_error_max": float(error[keep].max()) if keep.any() else math.nan,
        "x_error_p99": float(np.percentile(error[keep], 99)) if keep.any() else math.nan,
        "x_error_max_unpushed": float(error[unpushed].max()) if unpushed.any() else math.nan,
        "x_p2p_ratio": p2p["zmp"] / p2p["ref"] if p2p["ref"] > 0.0 else math.nan,
    }


def _pushed_steps(t: np.ndarray, push_force: np.ndarray, t_down: np.ndarray) -> np.ndarray:
    """Per sample, whether it lies in a step holding a push sample or in the step after.

    The steps are the intervals between consecutive touchdowns ``t_down`` (s), the first
    one open towards the start and the last towards the end of the trace.
    """
    edges = np.sort(t_down)
    step = np.searchsorted(edges, t + 1e-9, side="right")  # 0 before the first touchdown
    pushed = np.unique(step[np.linalg.norm(push_force, axis=1) > 0.0])
    return np.isin(step, pushed) | np.isin(step, pushed + 1)


def _polygon_signed_distance(p: np.ndarray, points: np.ndarray) -> float:
    """Signed distance from ``p`` (2,) to the boundary of the convex hull of ``points``.

    Positive inside: the hull is the intersection of the half-planes ``n . x + b <= 0`` of
    ``ConvexHull.equations`` (unit normals ``n``), and the distance from an interior point to
    the boundary of a convex polygon is exactly ``min(-(n . p + b))`` over the edges. Outside
    it is minus the Euclidean distance to the nearest edge segment (to a vertex or the
    interior of an edge), not the half-plane bound, which underestimates it near a corner.
    NaN if the points span no area (no polygon).
    """
    try:
        hull = ConvexHull(points)
    except QhullError:
        return math.nan
    offsets = hull.equations[:, :2] @ p + hull.equations[:, 2]
    if offsets.max() <= 0.0:
        return float(-offsets.max())
    a = points[hull.vertices]  # counter-clockwise
    ab = np.roll(a, -1, axis=0) - a
    s = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    return float(-np.min(np.linalg.norm(a + s[:, None] * ab - p, axis=1)))


def zmp_margin(trace: Trace) -> np.ndarray:
    """Per sample, the signed distance from the measured ZMP to the support polygon edge, m.

    The support polygon is the convex hull, on the ground plane, of the corners of the feet
    in contact (``trace.foot_contact``): ``sole_pos +- hx * x_sole +- hy * y_sole`` with
    ``(hx, hy) = trace.foot_half_size`` and ``x_sole``, ``y_sole`` the first two columns of
    ``sole_rot``, projected by dropping z. The ZMP is ``trace.zmp[:, :2]``. Positive inside
    (exact distance to the nearest edge), negative outside (exact Euclidean distance to the
    polygon, negated), 0 on the boundary. NaN where no foot is in contact, the ZMP is not
    finite, or the projected corners span no area (a sole seen exactly edge-on).

    Returns:
        (N,) margin, m.
    """
    hx, hy = np.asarray(trace.foot_half_size, dtype=float)
    axes = trace.sole_rot[..., :, :2]  # (N, 2, 3, 2): sole x and y axes in world
    offsets = axes @ (_CORNER_SIGNS * [hx, hy]).T  # (N, 2, 3, 4)
    corners = (trace.sole_pos[..., :, None] + offsets)[:, :, :2, :].transpose(0, 1, 3, 2)
    contact = np.asarray(trace.foot_contact, dtype=bool)
    margin = np.full(len(trace), np.nan)
    for i in range(len(trace)):
        p = trace.zmp[i, :2]
        if contact[i].any() and np.isfinite(p).all():
            margin[i] = _polygon_signed_distance(p, corners[i, contact[i]].reshape(-1, 2))
    return margin


def _finite_mean(x: np.ndarray) -> float:
    """Mean of the finite values of ``x``; NaN if there are none."""
    x = x[np.isfinite(x)]
    return float(np.mean(x)) if x.size else math.nan


def _finite_min(x: np.ndarray) -> float:
    """Minimum of the finite values of ``x``; NaN if there are none."""
    x = x[np.isfinite(x)]
    return float(np.min(x)) if x.size else math.nan


def _tracking_rms(actual: np.ndarray, ref: np.ndarray, axes: str) -> dict[str, float | None] | None:
    """RMS per axis and of the norm of ``actual - ref`` over the rows where both are finite.

    None when no row qualifies (the controller published no reference).
    """
    err = actual - ref
    rows = np.isfinite(err).all(axis=1)
    if not rows.any():
        return None
    err = err[rows]
    rms: dict[str, float | None] = {
        a: float(np.sqrt(np.mean(err[:, j] ** 2))) for j, a in enumerate(axes)
    }
    rms["norm"] = float(np.sqrt(np.mean(np.sum(err**2, axis=1))))
    return rms


def _series_stats(x: np.ndarray, scale: float) -> dict[str, float | list[float]]:
    """Mean, 99th percentile (linear interpolation) and max of the finite values of ``x``.

    ``x`` is (N,) or (N, ...): a multi-column series gets one value per column (flattened
    trailing dimensions), as lists. Values are multiplied by ``scale``; NaN if a column
    has no finite value.
    """
    x = np.asarray(x, dtype=float)
    columns = x.reshape(len(x), math.prod(x.shape[1:])).T * scale
    stats: dict[str, list[float]] = {"mean": [], "p99": [], "max": []}
    for column in columns:
        c = column[np.isfinite(column)]
        stats["mean"].append(float(np.mean(c)) if c.size else math.nan)
        stats["p99"].append(float(np.percentile(c, 99)) if c.size else math.nan)
        stats["max"].append(float(np.max(c)) if c.size else math.nan)
    if np.ndim(x) == 1:
        return {key: values[0] for key, values in stats.items()}
    return dict(stats)


# A sole on its edge puts the measured CoP on the polygon's edge, which MuJoCo's contact
# points reproduce to about 1e-5 m: a ZMP that close to the edge counts as inside.
EDGE_TOL = 1e-4  # m


def _inside_fraction(margin: np.ndarray) -> float | None:
    """Fraction of the finite margins >= -EDGE_TOL, or None when none is finite."""
    finite = margin[np.isfinite(margin)]
    return float(np.mean(finite >= -EDGE_TOL)) if finite.size else None


def _diagnostics(diagnostics: Mapping[str, np.ndarray]) -> dict[str, object]:
    """Summaries of the controller's numeric diagnostics series.

    ``"solve_time"`` (s) becomes ``"solve_time_ms"``, stats in ms; ``"qp_status"`` becomes
    ``"qp_status_counts"``, code (formatted ``"%g"``, e.g. ``"0"``) -> number of samples
    with that code (non-finite samples not counted); ``"qp_budget_hit"`` (0 or 1) becomes
    ``"qp_budget_hit_ticks"``, the number of samples (ticks) whose solve hit its budget;
    every other numeric series gets :func:`_series_stats`. Non-numeric series are left out.
    """
    out: dict[str, object] = {}
    for name, series in diagnostics.items():
        x = np.asarray(series)
        if not (np.issubdtype(x.dtype, np.number) or x.dtype == np.bool_):
            continue
        if name == "qp_status":
            codes, counts = np.unique(x[np.isfinite(x)], return_counts=True)
            out["qp_status_counts"] = {f"{c:g}": int(n) for c, n in zip(codes, counts, strict=True)}
        elif name == "qp_budget_hit":
            out["qp_budget_hit_ticks"] = int(np.sum(x[np.isfinite(x)] > 0))
        elif name == "solve_time":
            out["solve_time_ms"] = _series_stats(x, 1e3)
        else:
            out[name] = _series_stats(x, 1.0)
    return out


def _jsonable(value: object) -> object:
    """``value`` as plain JSON types; non-finite floats become None (JSON null).

    Mappings (keys as str), sequences and numpy arrays recurse; numpy scalars become
    Python ones. Raises TypeError on anything else.
    """
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return _json_dict(value)
    if isinstance(value, list | tuple | np.ndarray):
        return [_jsonable(v) for v in value]
    raise TypeError(f"not JSON-serializable: {type(value).__name__}")


def _json_dict(mapping: Mapping) -> dict[str, object]:
    """``mapping`` with str keys and :func:`_jsonable` values."""
    return {str(k): _jsonable(v) for k, v in mapping.items()}


def compute_metrics(
    trace: Trace, outcome: RunOutcome, info: Mapping[str, object] | None = None
) -> dict:
    """All metrics of a run, as a JSON-ready dict (non-finite values as None).

    Keys:
        ``"outcome"``: the fields of ``outcome``.
        ``"scores"``: :func:`paper_scores` with its defaults (m, m, rad/s, count).
        ``"zmp_inside_fraction"``: fraction of the samples with a measured ZMP whose margin
            is >= -``EDGE_TOL`` (the ZMP inside the support polygon or on its edge), or None
            without any.
        ``"zmp_margin_min"``, ``"zmp_margin_mean"``: minimum and mean over the samples of
            :func:`zmp_margin` where it is defined, m.
        ``"com_tracking_rms"``: RMS of ``com - com_ref`` over the samples where
            ``com_ref`` is finite, ``{"x", "y", "z", "norm"}`` (norm: RMS of the 3-D error's
            length), m; None when the controller published no reference.
        ``"zmp_tracking_rms"``: likewise for the ground-plane ``zmp - zmp_ref``,
            ``{"x", "y", "norm"}``, over samples where both are finite, m.
        ``"tau_peak"``: joint name -> max ``|tau|`` (applied torque), N m.
        ``"tau_saturated_fraction"``: joint name -> fraction of samples with
            ``|tau_cmd| > |tau| + 1e-9`` N m (the motor saturated).
        ``"diagnostics"``: the controller's numeric series summarized (see
            :func:`_diagnostics`; ``"solve_time_ms"`` in ms, ``"qp_status_counts"``,
            ``"qp_budget_hit_ticks"``).
        ``"touchdowns"``: the run's touchdowns (:func:`sim.touchdowns.touchdown_summary`:
            count, re-contacts, median and largest sole speed down and along the floor at
            the first sensed contact, m/s, and impact, N).
        ``"zmp_settling"``: :func:`zmp_settling` (m, m, ratio).
        ``"com_height_mean"``: mean height of the CoM over the samples, m.
        ``"foot_half_size"``: half length and half width of the sole rectangle, m.
        ``"samples"``: number of samples; ``"rate_hz"``: their rate, Hz.
        ``"info"``: ``info`` as given (scenario, wearer, controller...).
    """
    margin = zmp_margin(trace)
    tau = np.abs(np.asarray(trace.tau, dtype=float))
    saturated = np.abs(np.asarray(trace.tau_cmd, dtype=float)) > tau + _SATURATION_TOL
    n = len(trace)
    metrics = {
        "outcome": dataclasses.asdict(outcome),
        "scores": paper_scores(trace),
        "zmp_margin_min": _finite_min(margin),
        "zmp_margin_mean": _finite_mean(margin),
        "zmp_inside_fraction": _inside_fraction(margin),
        "com_tracking_rms": _tracking_rms(trace.com, trace.com_ref, "xyz"),
        "zmp_tracking_rms": _tracking_rms(trace.zmp[:, :2], trace.zmp_ref[:, :2], "xy"),
        "tau_peak": {
            name: float(np.max(tau[:, j])) if n else math.nan
            for j, name in enumerate(trace.joint_names)
        },
        "tau_saturated_fraction": {
            name: float(np.mean(saturated[:, j])) if n else math.nan
            for j, name in enumerate(trace.joint_names)
        },
        "diagnostics": _diagnostics(trace.diagnostics),
        "touchdowns": touchdown_summary(trace.touchdowns, trace.recontacts),
        "zmp_settling": zmp_settling(trace),
        "com_height_mean": _finite_mean(np.asarray(trace.com, dtype=float)[:, 2]),
        "foot_half_size": [float(x) for x in trace.foot_half_size],
        "samples": n,
        "rate_hz": float(trace.rate_hz),
        "info": dict(info or {}),
    }
    return _json_dict(metrics)


def identification_metrics(
    trace: Trace, system_mass: float, upper_body_shift: tuple[float, float, float]
) -> dict[str, object]:
    """How well a controller identified the wearer (its diagnostics ``model_mass``,
    ``model_upper_body_shift`` and ``wearer_identified`` of
    :class:`coex_ctrl.identification.IdentifyingController`) against the simulated system.

    Args:
        system_mass: the simulated exo and wearer, kg.
        upper_body_shift: the simulated wearer's upper-body shift, m, pelvis axes.

    Returns:
        ``"identified"`` (bool, at the last sample), ``"system_mass_kg"`` (the model's, at
        the last sample), ``"system_mass_error"`` (relative: estimate / truth - 1),
        ``"upper_body_shift"`` ((3,) m) and ``"upper_body_shift_error"`` ((3,) m,
        estimate - truth).

    Raises:
        ValueError: the trace has no ``model_mass`` diagnostic or no sample.
    """
    d = trace.diagnostics
    if "model_mass" not in d or not len(trace):
        raise ValueError("identification_metrics: the trace has no model_mass diagnostic")
    mass = float(d["model_mass"][-1])
    shift = np.asarray(d["model_upper_body_shift"][-1], dtype=float)
    return {
        "identified": bool(d["wearer_identified"][-1]),
        "system_mass_kg": mass,
        "system_mass_error": mass / system_mass - 1.0,
        "upper_body_shift": shift.tolist(),
        "upper_body_shift_error": (shift - np.asarray(upper_body_shift, dtype=float)).tolist(),
    }


def write_metrics(path: Path, metrics: Mapping) -> Path:
    """Write ``metrics`` as JSON (sorted keys, indent 2) to ``path``, atomically.

    The text goes to a temporary file in the same directory (created if missing), is
    flushed to disk, then ``os.replace``-d onto ``path``: readers see the old file or the
    whole new one, never half a file, and a failure removes the temporary file. Values
    are converted as in :func:`compute_metrics` (NaN and inf written as null). The file
    is made readable by all (mode 0644).

    Returns:
        ``path``.
    """
    path = Path(path)
    text = json.dumps(_json_dict(metrics), sort_keys=True, indent=2, allow_nan=False) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
