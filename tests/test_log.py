"""Tests of ``sim.log.write_rrd``: the .rrd is complete and holds what the module docstring says.

The trace is synthetic (:func:`synthetic_trace`): body poses from ``mj_forward`` of a
swaying ``qpos`` of ``coex_ctrl/models/scene.xml``, plausible forces, a 0.05 s push. The file is
read back with ``rerun.chunk.RrdReader``; its ``store()`` needs the RRD footer, so a file
that was not closed fails there.
"""

from __future__ import annotations

import dataclasses
from collections import defaultdict
from pathlib import Path

import mujoco
import numpy as np
import pytest
import rerun as rr
import rerun_bindings
from rerun.chunk import RrdReader

import sim.log
from coex_ctrl.models import SCENE_XML
from sim.log import write_rrd
from sim.trace import FOOT_SITES, Trace

RATE_HZ = 100.0
DURATION = 3.0
SWING = (1.0, 1.5)  # s: the right foot is off the ground
PUSH = (2.0, 2.05)  # s: a forward push on the pelvis
MASS = 40.0  # kg, about the exo's

# Rerun's warnings (e.g. an RRD without footer) fail these tests.
pytestmark = pytest.mark.filterwarnings("error")


@pytest.fixture(scope="module")
def mj_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(SCENE_XML))


def synthetic_trace(mj_model: mujoco.MjModel, duration: float = DURATION) -> Trace:
    """A standing sway of ``duration`` s at RATE_HZ with one swing phase and one push.

    Poses, CoM and sole sites from ``mj_forward``; forces split the weight between the
    feet in contact; the ZMP reference is missing (NaN) for the first 0.1 s.
    """
    d = mujoco.MjData(mj_model)
    t = np.arange(int(round(duration * RATE_HZ))) / RATE_HZ
    n, nu = len(t), mj_model.nu
    sites = [mj_model.site(s).id for s in FOOT_SITES]
    pelvis = mj_model.body("pelvis").id
    rows: dict[str, list[np.ndarray]] = defaultdict(list)
    for tk in t:
        sway = 0.05 * np.sin(2 * np.pi * 0.5 * tk)
        d.qpos[:] = mj_model.qpos0
        d.qpos[1] = sway
        d.qpos[3:7] = [np.cos(sway / 2), 0.0, np.sin(sway / 2), 0.0]
        d.qpos[7:] = 0.1 * np.sin(2 * np.pi * 0.5 * tk + np.arange(nu))
        mujoco.mj_forward(mj_model, d)
        rows["q"].append(d.qpos.copy())
        rows["body_pos"].append(d.xpos.copy())
        rows["body_quat"].append(d.xquat.copy())
        rows["com"].append(d.subtree_com[0].copy())
        rows["sole_pos"].append(d.site_xpos[sites].copy())
        rows["sole_rot"].append(d.site_xmat[sites].reshape(2, 3, 3).copy())
        rows["push_point"].append(d.xipos[pelvis].copy())
    a = {key: np.array(value) for key, value in rows.items()}
    contact = np.ones((n, 2), dtype=bool)
    contact[(t >= SWING[0]) & (t < SWING[1]), 1] = False
    share = contact / contact.sum(axis=1, keepdims=True)
    foot_force = np.zeros((n, 2, 3))
    foot_force[..., 2] = MASS * 9.81 * share
    foot_force[..., 0] = 5.0 * share
    foot_cop = np.where(contact[..., None], a["sole_pos"], np.nan)
    zmp = (np.nan_to_num(foot_cop) * share[..., None]).sum(axis=1)
    zmp_ref = zmp + [0.01, 0.0, 0.0]
    zmp_ref[t < 0.1] = np.nan
    push_force = np.zeros((n, 3))
    push_force[(t >= PUSH[0]) & (t < PUSH[1])] = [80.0, 0.0, 0.0]
    tau_cmd = 30.0 * np.sin(2 * np.pi * t[:, None] + np.arange(nu))
    return Trace(
        rate_hz=RATE_HZ,
        joint_names=[mj_model.actuator(i).name for i in range(nu)],
        body_names=[mj_model.body(i).name for i in range(mj_model.nbody)],
        t=t,
        q=a["q"],
        v=np.zeros((n, mj_model.nv)),
        body_pos=a["body_pos"],
        body_quat=a["body_quat"],
        com=a["com"],
        com_ref=a["com"] + [0.005, 0.0, 0.0],
        zmp=zmp,
        zmp_ref=zmp_ref,
        sole_pos=a["sole_pos"],
        sole_rot=a["sole_rot"],
        foot_force=foot_force,
        foot_cop=foot_cop,
        foot_contact=contact,
        tau_cmd=tau_cmd,
        tau=np.clip(tau_cmd, -25.0, 25.0),
        push_force=push_force,
        push_point=a["push_point"],
        torso_pitch_rate=np.gradient(a["q"][:, 1], t),
        diagnostics={
            "solve_time": 1e-4 * (1 + 0.1 * np.sin(t)),
            "task_error": 1e-3 * np.cos(t[:, None] + np.arange(3)),
        },
    )


@pytest.fixture(scope="module")
def trace(mj_model: mujoco.MjModel) -> Trace:
    return synthetic_trace(mj_model)


class Content:
    """What an .rrd holds, per entity path: temporal row counts, static rows, components."""

    def __init__(self, path: Path) -> None:
        reader = RrdReader(path)
        self.blueprints = reader.blueprints()
        self.rows: dict[str, int] = defaultdict(int)
        self.static_rows: dict[str, int] = defaultdict(int)
        self.components: dict[str, set[str]] = defaultdict(set)
        self.times: dict[str, list[np.ndarray]] = defaultdict(list)
        for chunk in reader.store().stream():  # store(): raises without the RRD footer
            entity = chunk.entity_path
            batch = chunk.to_record_batch()
            self.components[entity].update(batch.schema.names)
            if chunk.is_static:
                self.static_rows[entity] += chunk.num_rows
            else:
                self.rows[entity] += chunk.num_rows
                self.times[entity].append(batch.column("time").cast("int64").to_numpy())

    def sample_times(self, entity: str) -> np.ndarray:
        """The ``time`` values of ``entity``, s, sorted."""
        return np.sort(np.concatenate(self.times[entity])) * 1e-9


@pytest.fixture(scope="module")
def written(
    tmp_path_factory: pytest.TempPathFactory, trace: Trace, mj_model: mujoco.MjModel
) -> Path:
    return write_rrd(tmp_path_factory.mktemp("rrd") / "run.rrd", trace, mj_model)


def test_file_is_complete(written: Path) -> None:
    assert written.is_file() and written.stat().st_size > 0
    assert not list(written.parent.glob("*.partial"))
    content = Content(written)  # would raise on a file without footer
    assert content.blueprints, "the blueprint is sent with the recording"


def test_expected_entities(written: Path, trace: Trace) -> None:
    content = Content(written)
    entities = set(content.rows) | set(content.static_rows)
    expected = {
        "/world/bodies/pelvis",
        "/world/bodies/l_foot",
        "/world/bodies/l_foot/l_foot",
        "/world/bodies/l_thigh/l_thigh",
        "/world/bodies/l_sea_knee/l_sea_knee",
        "/world/com",
        "/world/com_ground",
        "/world/com_ref",
        "/world/zmp",
        "/world/zmp_ref",
        "/world/support_polygon",
        "/world/push",
        "/plots/zmp/x",
        "/plots/zmp/y_ref",
        "/plots/com/z",
        "/plots/torso/pitch_rate",
        "/plots/diagnostics/solve_time",
        "/plots/diagnostics/task_error/0",
        "/plots/diagnostics/task_error/2",
    }
    for site in FOOT_SITES:
        expected |= {f"/world/feet/{site}", f"/world/forces/{site}", f"/plots/foot_force/{site}"}
    for joint in trace.joint_names:
        expected |= {f"/plots/tau/{joint}/tau", f"/plots/tau/{joint}/tau_cmd"}
    assert expected <= entities, sorted(expected - entities)
    assert "Transform3D:quaternion" in content.components["/world/bodies/pelvis"]
    assert "Boxes3D:half_sizes" in content.components["/world/bodies/l_foot/l_foot"]
    assert "Capsules3D:radii" in content.components["/world/bodies/l_thigh/l_thigh"]
    assert "Cylinders3D:lengths" in content.components["/world/bodies/l_sea_knee/l_sea_knee"]
    assert not any("floor" in e for e in entities), "planes are not logged"


def test_a_faults_window_its_flag_and_the_stop(
    tmp_path: Path, trace: Trace, mj_model: mujoco.MjModel
) -> None:
    """Each fault's acting and flagged series (the controller's flag of its target), and
    the stop, under plots/faults, one row per sample."""
    n, joint = len(trace), trace.joint_names[2]
    acting = ((trace.t >= 0.2) & (trace.t < 0.4)).astype(float)
    failed = np.zeros((n, len(trace.joint_names)))
    failed[trace.t >= 0.25, 2] = 1.0
    faulty = dataclasses.replace(
        trace,
        faults=acting[:, None],
        fault_names=[f"motor_weak {joint}"],
        diagnostics=trace.diagnostics | {"motor_failed": failed, "stopping": failed[:, 2]},
    )
    content = Content(write_rrd(tmp_path / "faults.rrd", faulty, mj_model))
    entity = f"/plots/faults/0_{rr.escape_entity_path_part(f'motor_weak {joint}')}"
    for series in (f"{entity}/acting", f"{entity}/flagged", "/plots/faults/stopping"):
        assert content.rows[series] == n, series


def test_time_series_have_one_row_per_sample(written: Path, trace: Trace) -> None:
    content = Content(written)
    for entity in (
        "/world/bodies/pelvis",
        "/world/zmp_ref",
        "/world/push",
        "/plots/zmp/x",
        "/plots/zmp/x_ref",
        f"/plots/tau/{trace.joint_names[0]}/tau_cmd",
        "/plots/diagnostics/task_error/1",
    ):
        assert content.rows[entity] == len(trace), entity
    np.testing.assert_allclose(content.sample_times("/plots/zmp/x"), trace.t, atol=1e-9)


def test_static_geometry_logged_once(written: Path, mj_model: mujoco.MjModel) -> None:
    content = Content(written)
    shown = [
        g
        for g in range(mj_model.ngeom)
        if mj_model.geom_group[g] <= 2 and mj_model.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE
    ]
    assert shown
    for g in shown:
        body = mj_model.body(mj_model.geom_bodyid[g]).name
        entity = f"/world/bodies/{body}/{mj_model.geom(g).name}"
        assert content.static_rows[entity] == 1, entity
        assert content.rows.get(entity, 0) == 0, entity


def test_rerun_conventions(written: Path, trace: Trace, mj_model: mujoco.MjModel) -> None:
    """Quaternions go out x y z w; a capsule spans MuJoCo's fromto in its body frame."""
    values: dict[str, dict[str, list]] = defaultdict(dict)
    for chunk in RrdReader(written).store().stream():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" in name:  # components, not the row ids and times
                values[chunk.entity_path][name] = batch.column(name).to_pylist()
    pelvis = mj_model.body("pelvis").id
    quat = np.array(values["/world/bodies/pelvis"]["Transform3D:quaternion"])[:, 0]
    np.testing.assert_allclose(quat, trace.body_quat[:, pelvis][:, [1, 2, 3, 0]], atol=1e-7)
    thigh = values["/world/bodies/l_thigh/l_thigh"]
    start = np.array(thigh["Capsules3D:translations"][0][0])
    x, y, z, w = thigh["Capsules3D:quaternions"][0][0]
    axis = np.empty(9)
    mujoco.mju_quat2Mat(axis, np.array([w, x, y, z]))
    end = start + thigh["Capsules3D:lengths"][0][0] * axis.reshape(3, 3)[:, 2]
    ends = sorted([tuple(start), tuple(end)])
    np.testing.assert_allclose(ends, [(0, 0, -0.5262), (0, 0, 0)], atol=1e-6)  # coex.xml


def test_subsampling_to_50_hz_halves_the_samples(
    tmp_path: Path, trace: Trace, mj_model: mujoco.MjModel
) -> None:
    path = write_rrd(tmp_path / "half.rrd", trace, mj_model, rate_hz=50.0)
    content = Content(path)
    for entity in ("/world/bodies/pelvis", "/plots/com/x", "/world/support_polygon"):
        assert content.rows[entity] == len(trace) // 2, entity
    np.testing.assert_allclose(content.sample_times("/plots/com/x"), trace.t[::2], atol=1e-9)


def test_no_viewer_is_spawned(
    tmp_path: Path, trace: Trace, mj_model: mujoco.MjModel, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[str] = []
    for name in ("spawn", "connect_grpc", "serve_grpc", "serve_web_viewer"):
        if hasattr(rerun_bindings, name):
            monkeypatch.setattr(rerun_bindings, name, lambda *a, _n=name, **k: calls.append(_n))
    write_rrd(tmp_path / "quiet.rrd", trace, mj_model)
    assert calls == []


def test_support_polygon_is_the_hull_of_the_soles_in_contact(trace: Trace) -> None:
    from scipy.spatial import ConvexHull

    from sim.log import _sole_corners, _support_polygons

    corners = _sole_corners(trace.sole_pos, trace.sole_rot, trace.foot_half_size)
    contact = np.array(trace.foot_contact, dtype=bool)  # a copy: the fixture stays intact
    contact[5] = False  # a flight sample: no polygon
    strips, has_polygon = _support_polygons(corners, contact)
    assert not has_polygon[5] and has_polygon.sum() == len(trace) - 1
    by_sample = dict(zip(np.flatnonzero(has_polygon), strips, strict=True))
    for k, strip in by_sample.items():
        assert np.all(strip[:, 2] == 0) and np.allclose(strip[0], strip[-1])
        x, y = strip[:-1, 0], strip[:-1, 1]
        area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)  # > 0: counter-clockwise
        expected = ConvexHull(corners[k][contact[k]].reshape(-1, 3)[:, :2]).volume
        assert area == pytest.approx(expected, rel=1e-9), k
    single = np.flatnonzero(contact[:, 0] & ~contact[:, 1])[0]
    assert len(by_sample[single]) == 5  # the left sole alone: a closed rectangle


def test_failure_midway_leaves_no_partial_file(
    tmp_path: Path, trace: Trace, mj_model: mujoco.MjModel, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An exception after the static data went out: no .partial left, older file kept."""

    def fail(*args: object) -> None:
        assert (tmp_path / "run.rrd.partial").is_file()  # the stream is open and writing
        raise RuntimeError("midway")

    monkeypatch.setattr(sim.log, "_log_series", fail)
    path = tmp_path / "run.rrd"
    path.write_bytes(b"previous")
    with pytest.raises(RuntimeError, match="midway"):
        write_rrd(path, trace, mj_model)
    assert path.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]


def test_rejects_bad_input(tmp_path: Path, trace: Trace, mj_model: mujoco.MjModel) -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        write_rrd(tmp_path / "a.rrd", trace, mj_model, rate_hz=0.0)
    bad = dataclasses.replace(trace, diagnostics={"short": np.zeros(3)})
    with pytest.raises(ValueError, match="short"):
        write_rrd(tmp_path / "a.rrd", bad, mj_model)
    other = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    with pytest.raises(ValueError, match="body_names"):
        write_rrd(tmp_path / "a.rrd", trace, other)
    assert not list(tmp_path.iterdir())
