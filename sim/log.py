"""The Rerun log of a run: one ``.rrd`` file that ``rerun run.rrd`` opens.

:func:`write_rrd` turns a :class:`~sim.trace.Trace` and the simulated ``MjModel`` into a
recording with its own blueprint (layout). It never spawns or connects to a viewer: it
writes through a private ``rr.RecordingStream`` saved to a file, and every time-varying
entity goes out in one ``send_columns`` call (no per-sample logging).

Timeline ``time``: a duration, s, from ``trace.t``. World coordinates: z up, x forward,
ground at z = 0. Units: m, N, N m, rad/s, s. Missing values (NaN in the trace, foot not in
contact, no push) are logged as empty batches, so the point, arrow or plot sample is
absent at that time instead of drawn at NaN.

Entity tree::

    world                            ViewCoordinates RIGHT_HAND_Z_UP (static)
    world/bodies/<body>              Transform3D: body frame in world, per sample (every
                                     body but MuJoCo's world body, which is the identity)
    world/bodies/<body>/<geom>       static shape in the body frame, geoms of group <= 2:
                                     box -> Boxes3D, capsule -> Capsules3D,
                                     cylinder -> Cylinders3D, sphere/ellipsoid ->
                                     Ellipsoids3D (planes, meshes, height fields skipped)
    world/feet/<site>                LineStrips3D: sole rectangle (green in contact)
    world/support_polygon            LineStrips3D: convex hull of the soles in contact, z = 0
    world/com                        Points3D: centre of mass
    world/com_ground                 Points3D: CoM projected on z = 0
    world/com_ref                    Points3D: the controller's CoM reference
    world/zmp, world/zmp_ref         Points3D on z = 0: measured and reference ZMP
    world/forces/<site>              Arrows3D: ground reaction force at the foot's CoP,
                                     FORCE_SCALE m/N, only in contact
    world/push                       Arrows3D: push force from push_point, FORCE_SCALE m/N
    plots/zmp/{x,y,x_ref,y_ref}      Scalars, m
    plots/com/{x,y,z,x_ref,y_ref,z_ref}
                                     Scalars, m
    plots/torso/pitch_rate           Scalars, rad/s
    plots/tau/<joint>/{tau,tau_cmd}  Scalars: applied and commanded torque, N m
    plots/foot_force/<site>          Scalars: normal (world z) force on the foot, N
    plots/faults/<k>_<name>/acting   Scalars: 1 where fault k of the run acted, else 0
    plots/faults/<k>_<name>/flagged  Scalars: 1 where the controller flagged its target
                                     (sim.faults.flagged_by_controller)
    plots/faults/stopping            Scalars: 1 from the controller's stop on
    plots/diagnostics/<name>         Scalars, for an (N,) diagnostic
    plots/diagnostics/<name>/<j>     Scalars, column j of an (N, k) diagnostic (trailing
                                     dimensions flattened in C order)

``<site>`` is a name of :data:`sim.trace.FOOT_SITES`; body, geom and diagnostic names are
escaped with ``rr.escape_entity_path_part`` (unnamed bodies and geoms become ``body<i>``
and ``geom<i>``). Colours and radii are static, logged once per entity; so is each plot's
``SeriesLines`` (legend name, colour: references and commands are the lighter shade).

Every recording has the application id :data:`APPLICATION_ID`, so the viewer applies the
same blueprint to all runs; ``recording_name`` tells them apart. A failed write leaves no
file behind (see :func:`write_rrd`).
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from rerun.error_utils import catch_and_log_exceptions

from sim.faults import flagged_by_controller
from sim.trace import FOOT_SITES, Trace

__all__ = ["APPLICATION_ID", "FORCE_SCALE", "write_rrd"]

APPLICATION_ID = "coex-sim"
"""Rerun application id of every recording: they share one blueprint in the viewer."""

FORCE_SCALE = 1e-3
"""Length of the force arrows per newton, m/N (1 mm/N)."""

_GEOM_MAX_GROUP = 2  # geoms of groups 0..2 are shown (3+ are hidden by convention)
_HULL_EPS = 1e-9  # m^2: cross products above -eps count as "left of the edge"
_POINT_RADIUS = 0.02  # m
_ARROW_RADIUS = 0.008  # m
_LINE_RADIUS = 0.004  # m

_RED, _GREEN, _BLUE = (220, 50, 47), (60, 160, 60), (38, 110, 210)
_AXIS_COLORS = {"x": _RED, "y": _GREEN, "z": _BLUE}
_COM_COLOR = (250, 170, 20)
_REF_COLOR = (160, 80, 200)
_ZMP_COLOR = (0, 190, 190)
_CONTACT_COLOR = np.array([60, 200, 60, 255], dtype=np.uint8)
_SWING_COLOR = np.array([140, 140, 140, 255], dtype=np.uint8)
_SUPPORT_COLOR = (255, 220, 0)
_FORCE_COLOR = (230, 60, 60)
_PUSH_COLOR = (255, 0, 255)


def write_rrd(
    path: Path,
    trace: Trace,
    mj_model: mujoco.MjModel,
    *,
    rate_hz: float | None = None,
    recording_name: str = "coex-sim",
) -> Path:
    """Write ``trace`` as one complete Rerun recording (with its blueprint) to ``path``.

    The data goes to ``<path>.partial`` first; the stream is flushed and closed (which
    writes the RRD footer) and the file is then renamed to ``path``. If anything fails
    midway, the partial file is removed and the exception propagates: ``path`` is either
    a complete recording or left as it was (an older file there is not clobbered).
    Rerun's own usage errors raise here too (strict mode for this thread, for the call).

    Args:
        path: the ``.rrd`` file to write; its directory must exist.
        trace: the run; positions in world coordinates, m (see :class:`Trace`).
        mj_model: the simulated model the trace comes from (same bodies, same order).
        rate_hz: log at most this many samples per second, Hz (the first sample of each
            1/rate_hz interval is kept); default and any rate >= ``trace.rate_hz``: all.
        recording_name: the name the viewer shows for this recording.

    Returns:
        ``path``.

    Raises:
        ValueError: empty trace, ``rate_hz <= 0``, bodies differing from ``mj_model``'s,
            a diagnostic whose first dimension is not the trace length.
        RuntimeError: Rerun is disabled (``RERUN=off``), so nothing would be written.
    """
    path = Path(path)
    names = [mj_model.body(i).name for i in range(mj_model.nbody)]
    if list(trace.body_names) != names:
        raise ValueError("trace.body_names differ from mj_model's bodies")
    if len(trace) == 0:
        raise ValueError("the trace has no samples")
    idx = _sample_indices(trace.t, trace.rate_hz, rate_hz)
    diagnostics = _diagnostics(trace)
    partial = path.with_name(path.name + ".partial")
    rec = rr.RecordingStream(APPLICATION_ID)
    if not rec.is_enabled():
        raise RuntimeError("Rerun is disabled (RERUN=off): no recording would be written")
    try:
        with catch_and_log_exceptions(strict=True):
            rec.save(partial)
            rec.send_recording_name(recording_name)
            rec.send_blueprint(_blueprint(trace))
            _log_static(rec, mj_model)
            _log_series(rec, trace, diagnostics, idx)
            rec.flush()
        rec.disconnect()
        os.replace(partial, path)
    except BaseException:
        rec.disconnect()
        partial.unlink(missing_ok=True)
        raise
    return path


def _sample_indices(t: np.ndarray, trace_rate: float, rate_hz: float | None) -> np.ndarray:
    """Indices of the samples kept at ``rate_hz`` (Hz): the first of each 1/rate_hz bin."""
    if rate_hz is None or rate_hz >= trace_rate:
        return np.arange(len(t))
    if rate_hz <= 0:
        raise ValueError(f"rate_hz must be positive, got {rate_hz}")
    bins = np.floor((t - t[0]) * rate_hz + 1e-6).astype(np.int64)
    return np.flatnonzero(np.diff(bins, prepend=bins[0] - 1) != 0)


def _diagnostics(trace: Trace) -> dict[str, np.ndarray]:
    """The diagnostics as float arrays, (N,) or (N, k) (trailing dimensions flattened)."""
    out = {}
    for name, values in trace.diagnostics.items():
        data = np.asarray(values, dtype=float)
        if data.ndim == 0 or data.shape[0] != len(trace):
            raise ValueError(f"diagnostic {name!r} has shape {data.shape}, not ({len(trace)}, ...)")
        out[name] = data if data.ndim == 1 else data.reshape(len(trace), -1)
    return out


def _entity_name(name: str, fallback: str) -> str:
    return rr.escape_entity_path_part(name) if name else fallback


def _log_static(rec: rr.RecordingStream, mj_model: mujoco.MjModel) -> None:
    """The world axes, the geoms (in their body frames, m) and the styles of the entities."""
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for g in range(mj_model.ngeom):
        shape = _geom_shape(mj_model, g) if mj_model.geom_group[g] <= _GEOM_MAX_GROUP else None
        if shape is None:
            continue
        b = int(mj_model.geom_bodyid[g])
        body = _entity_name(mj_model.body(b).name, f"body{b}")
        geom = _entity_name(mj_model.geom(g).name, f"geom{g}")
        rec.log(f"world/bodies/{body}/{geom}", shape, static=True)

    def points(entity: str, color: tuple[int, int, int]) -> None:
        rec.log(entity, rr.Points3D.from_fields(colors=color, radii=_POINT_RADIUS), static=True)

    points("world/com", _COM_COLOR)
    points("world/com_ground", _COM_COLOR)
    points("world/com_ref", _REF_COLOR)
    points("world/zmp", _ZMP_COLOR)
    points("world/zmp_ref", _REF_COLOR)
    rec.log(
        "world/support_polygon",
        rr.LineStrips3D.from_fields(colors=_SUPPORT_COLOR, radii=_LINE_RADIUS),
        static=True,
    )
    for site in FOOT_SITES:
        rec.log(f"world/feet/{site}", rr.LineStrips3D.from_fields(radii=_LINE_RADIUS), static=True)
    for entity, color in [(f"world/forces/{s}", _FORCE_COLOR) for s in FOOT_SITES] + [
        ("world/push", _PUSH_COLOR)
    ]:
        rec.log(entity, rr.Arrows3D.from_fields(colors=color, radii=_ARROW_RADIUS), static=True)


def _geom_shape(mj_model: mujoco.MjModel, g: int) -> rr.AsComponents | None:
    """Geom ``g`` as a Rerun shape in its body frame (m), or None for unsupported types."""
    kind = mj_model.geom_type[g]
    size = mj_model.geom_size[g]
    pos = mj_model.geom_pos[g]
    w, x, y, z = mj_model.geom_quat[g]
    quat = rr.Quaternion(xyzw=[x, y, z, w])
    color = mj_model.geom_rgba[g]
    solid = rr.components.FillMode.Solid
    geom = mujoco.mjtGeom
    if kind == geom.mjGEOM_BOX:
        return rr.Boxes3D(
            half_sizes=[size], centers=[pos], quaternions=[quat], colors=[color], fill_mode=solid
        )
    if kind == geom.mjGEOM_CAPSULE:
        # Rerun's capsule starts at its translation and runs along its local +z.
        axis = np.empty(9)
        mujoco.mju_quat2Mat(axis, mj_model.geom_quat[g])
        start = pos - size[1] * axis.reshape(3, 3)[:, 2]
        return rr.Capsules3D(
            lengths=[2 * size[1]],
            radii=[size[0]],
            translations=[start],
            quaternions=[quat],
            colors=[color],
            fill_mode=solid,
        )
    if kind == geom.mjGEOM_CYLINDER:
        return rr.Cylinders3D(
            lengths=[2 * size[1]],
            radii=[size[0]],
            centers=[pos],
            quaternions=[quat],
            colors=[color],
            fill_mode=solid,
        )
    if kind in (geom.mjGEOM_SPHERE, geom.mjGEOM_ELLIPSOID):
        half = np.full(3, size[0]) if kind == geom.mjGEOM_SPHERE else size
        return rr.Ellipsoids3D(
            half_sizes=[half], centers=[pos], quaternions=[quat], colors=[color], fill_mode=solid
        )
    return None


def _log_series(
    rec: rr.RecordingStream, trace: Trace, diagnostics: dict[str, np.ndarray], idx: np.ndarray
) -> None:
    """Everything time-varying, for the samples ``idx``, one ``send_columns`` per entity.

    ``diagnostics`` are the trace's, checked and converted by :func:`_diagnostics`.
    """
    time = rr.TimeColumn("time", duration=np.asarray(trace.t, dtype=float)[idx])

    def send(entity: str, columns: rr.ComponentColumnList) -> None:
        rec.send_columns(entity, indexes=[time], columns=columns)

    def points(entity: str, positions: np.ndarray) -> None:
        ok = np.isfinite(positions).all(axis=1)
        send(entity, rr.Points3D.columns(positions=positions[ok]).partition(ok.astype(int)))

    def arrows(entity: str, origins: np.ndarray, vectors: np.ndarray, show: np.ndarray) -> None:
        ok = show & np.isfinite(origins).all(axis=1) & np.isfinite(vectors).all(axis=1)
        columns = rr.Arrows3D.columns(origins=origins[ok], vectors=vectors[ok])
        send(entity, columns.partition(ok.astype(int)))

    def series(entity: str, values: np.ndarray, name: str, color: tuple[int, int, int]) -> None:
        rec.log(entity, rr.SeriesLines(names=name, colors=color), static=True)
        ok = np.isfinite(values)
        send(entity, rr.Scalars.columns(scalars=values[ok]).partition(ok.astype(int)))

    # Bodies: world frame poses (the world body, 0, is the identity: not logged); the
    # trace's quaternions are w x y z, Rerun's x y z w.
    for b, name in enumerate(trace.body_names[1:], start=1):
        send(
            f"world/bodies/{_entity_name(name, f'body{b}')}",
            rr.Transform3D.columns(
                translation=trace.body_pos[idx, b],
                quaternion=trace.body_quat[idx, b][:, [1, 2, 3, 0]],
            ),
        )

    # Feet and support polygon.
    contact = np.asarray(trace.foot_contact, dtype=bool)[idx]
    corners = _sole_corners(trace.sole_pos[idx], trace.sole_rot[idx], trace.foot_half_size)
    for f, site in enumerate(FOOT_SITES):
        outline = np.concatenate([corners[:, f], corners[:, f, :1]], axis=1)
        colors = np.where(contact[:, f, None], _CONTACT_COLOR, _SWING_COLOR)
        send(f"world/feet/{site}", rr.LineStrips3D.columns(strips=outline, colors=colors))
    strips, has_polygon = _support_polygons(corners, contact)
    send(
        "world/support_polygon",
        rr.LineStrips3D.columns(strips=strips).partition(has_polygon.astype(int)),
    )

    # Points: CoM (and its ground projection), references, ZMPs on the ground.
    com, com_ref = trace.com[idx], trace.com_ref[idx]
    points("world/com", com)
    points("world/com_ground", _on_ground(com))
    points("world/com_ref", com_ref)
    points("world/zmp", _on_ground(trace.zmp[idx]))
    points("world/zmp_ref", _on_ground(trace.zmp_ref[idx]))

    # Arrows: ground reaction forces at the CoPs, push.
    force = trace.foot_force[idx]
    for f, site in enumerate(FOOT_SITES):
        arrows(
            f"world/forces/{site}",
            trace.foot_cop[idx, f],
            FORCE_SCALE * force[:, f],
            contact[:, f],
        )
    push = trace.push_force[idx]
    arrows(
        "world/push", trace.push_point[idx], FORCE_SCALE * push, np.linalg.norm(push, axis=1) > 0
    )

    # Plots.
    zmp, zmp_ref = trace.zmp[idx], trace.zmp_ref[idx]
    for k, axis in enumerate("xy"):
        series(f"plots/zmp/{axis}", zmp[:, k], f"ZMP {axis}", _AXIS_COLORS[axis])
        series(
            f"plots/zmp/{axis}_ref", zmp_ref[:, k], f"ZMP {axis} ref", _light(_AXIS_COLORS[axis])
        )
    for k, axis in enumerate("xyz"):
        series(f"plots/com/{axis}", com[:, k], f"CoM {axis}", _AXIS_COLORS[axis])
        series(
            f"plots/com/{axis}_ref", com_ref[:, k], f"CoM {axis} ref", _light(_AXIS_COLORS[axis])
        )
    series(
        "plots/torso/pitch_rate", trace.torso_pitch_rate[idx], "torso pitch rate", _AXIS_COLORS["y"]
    )
    colors = _palette(len(trace.joint_names))
    for j, joint in enumerate(trace.joint_names):
        entity = f"plots/tau/{_entity_name(joint, f'joint{j}')}"
        series(f"{entity}/tau", trace.tau[idx, j], joint, colors[j])
        series(f"{entity}/tau_cmd", trace.tau_cmd[idx, j], f"{joint} cmd", _light(colors[j]))
    for f, site in enumerate(FOOT_SITES):
        series(f"plots/foot_force/{site}", force[:, f, 2], f"{site} normal", _palette(2)[f])
    palette = _palette(len(trace.fault_names))
    for k, name in enumerate(trace.fault_names):
        entity = f"plots/faults/{k}_{_entity_name(name, 'fault')}"
        series(f"{entity}/acting", trace.faults[idx, k], name, palette[k])
        flagged = flagged_by_controller(*name.split(" ", 1), trace).astype(float)
        series(f"{entity}/flagged", flagged[idx], f"{name} flagged", _light(palette[k]))
    if trace.fault_names and "stopping" in trace.diagnostics:
        series("plots/faults/stopping", trace.diagnostics["stopping"][idx], "stopping", _BLUE)
    for name, data in diagnostics.items():
        entity = f"plots/diagnostics/{_entity_name(name, 'unnamed')}"
        if data.ndim == 1:
            series(entity, data[idx], name, _BLUE)
            continue
        palette = _palette(data.shape[1])
        for j in range(data.shape[1]):
            series(f"{entity}/{j}", data[idx, j], f"{name}[{j}]", palette[j])


def _on_ground(points: np.ndarray) -> np.ndarray:
    """(N, 3) points, m, projected on the ground z = 0."""
    ground = points.copy()
    ground[:, 2] = 0.0
    return ground


def _light(color: tuple[int, int, int]) -> tuple[int, int, int]:
    """``color`` halfway to white: the colour of a reference or command series."""
    r, g, b = ((c + 255) // 2 for c in color)
    return r, g, b


def _palette(n: int) -> list[tuple[int, int, int]]:
    """``n`` distinct colours (a fixed cycle of ten)."""
    cycle = [
        (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
        (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
    ]  # fmt: skip
    return [cycle[i % len(cycle)] for i in range(n)]


def _sole_corners(sole_pos: np.ndarray, sole_rot: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Sole rectangle corners in world, m: (N, 2, 4, 3), counter-clockwise seen from the sole's +z.

    ``sole_pos`` (N, 2, 3) and ``sole_rot`` (N, 2, 3, 3) (columns: sole axes in world);
    ``half`` (2,) half length (sole x) and half width (sole y), m.
    """
    signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float) * half  # (4, 2)
    offsets = np.einsum("nfij,cj->nfci", sole_rot[..., :2], signs)
    return sole_pos[:, :, None, :] + offsets


def _support_polygons(
    corners: np.ndarray, contact: np.ndarray
) -> tuple[list[np.ndarray], np.ndarray]:
    """Per sample, the convex hull of the soles in contact, as a closed strip on z = 0.

    Vectorised over samples: a corner is a hull vertex when it starts an edge with every
    other corner on its left (or on the edge); the hull vertices are then ordered by angle
    about their centroid. Collinear boundary points stay in the strip (same outline).

    Args:
        corners: (N, 2, 4, 3) sole corners in world, m (:func:`_sole_corners`).
        contact: (N, 2) contact flags.

    Returns:
        The strips, (k + 1, 3) each (first vertex repeated), for the samples with a
        polygon, in sample order; and the (N,) flags of those samples.
    """
    n = len(corners)
    pts = corners[..., :2].reshape(n, 8, 2)
    valid = np.repeat(contact, 4, axis=1) & np.isfinite(pts).all(axis=2)
    d = pts[:, None, :, :] - pts[:, :, None, :]  # d[n, i, j] = p_j - p_i
    cross = d[:, :, :, None, 0] * d[:, :, None, :, 1] - d[:, :, :, None, 1] * d[:, :, None, :, 0]
    left = ((cross >= -_HULL_EPS) | ~valid[:, None, None, :]).all(axis=3)  # (n, i, j)
    distinct = np.hypot(d[..., 0], d[..., 1]) > np.sqrt(_HULL_EPS)
    edge = left & distinct & valid[:, :, None] & valid[:, None, :]
    on_hull = edge.any(axis=2)
    count = on_hull.sum(axis=1)
    has_polygon = count >= 3

    centroid = np.where(on_hull[..., None], pts, 0.0).sum(axis=1) / np.maximum(count, 1)[:, None]
    rel = pts - centroid[:, None, :]
    angle = np.where(on_hull, np.arctan2(rel[..., 1], rel[..., 0]), np.inf)
    order = np.argsort(angle, axis=1)
    # Strip j of a k-vertex hull visits order[j % k], j = 0..k (closing the loop).
    slot = np.arange(9)[None, :]
    closed = np.take_along_axis(order, slot % np.maximum(count, 1)[:, None], axis=1)
    keep = (slot <= count[:, None]) & has_polygon[:, None]
    xy = np.take_along_axis(pts, closed[..., None], axis=1)[keep]
    flat = np.column_stack([xy, np.zeros(len(xy))])
    if not has_polygon.any():
        return [], has_polygon
    return np.split(flat, np.cumsum(count[has_polygon] + 1)[:-1]), has_polygon


def _blueprint(trace: Trace) -> rrb.Blueprint:
    """The layout: 3D scene over torque/force tabs; ZMP, CoM, torso, diagnostics on the right.

    One diagnostics tab per diagnostic: their scales differ by orders of magnitude.
    """
    plots = [
        rrb.TimeSeriesView(origin="plots/zmp", name="ZMP (m)"),
        rrb.TimeSeriesView(origin="plots/com", name="CoM (m)"),
        rrb.TimeSeriesView(origin="plots/torso", name="Torso pitch rate (rad/s)"),
    ]
    if trace.fault_names:
        plots.append(rrb.TimeSeriesView(origin="plots/faults", name="Faults acting"))
    if trace.diagnostics:
        plots.append(
            rrb.Tabs(
                *[
                    rrb.TimeSeriesView(
                        origin=f"plots/diagnostics/{_entity_name(name, 'unnamed')}", name=name
                    )
                    for name in trace.diagnostics
                ],
                name="Diagnostics",
            )
        )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="world", name="Co-Ex"),
                rrb.Tabs(
                    rrb.TimeSeriesView(origin="plots/tau", name="Joint torques (N m)"),
                    rrb.TimeSeriesView(origin="plots/foot_force", name="Normal forces (N)"),
                ),
                row_shares=[2, 1],
            ),
            rrb.Vertical(*plots),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="time"),
    )
