"""The wearer's body: de Leva (1996) segments of a (mass, height) wearer, lumped onto the exo.

A :class:`Wearer` is a mass, a stature and a shoulder breadth. :func:`segments` scales de
Leva's male Table 4 (``coex_ctrl/models/de_leva_male.toml``) to it; :func:`coupled_spec`
adjusts the exo of ``coex_ctrl/models/coex.xml`` to the wearer's stature and welds the
segments onto the exo links as jointless bodies, so the coupled model keeps one joint per
body and ``coex_ctrl.model.RobotModel`` and Pinocchio read it like the exo alone. The
simulator builds its world from it, and a controller its own model of the wearer it was
told about (:func:`custom_wearer` for one given by mass and height). The twelve study
wearers and the controller's nominal wearer are data (``coex_ctrl/models/wearers.toml``).

Frames and units. SI units (kg, m, kg m^2). Every wearer body is aligned with the exo body
it is welded to; at ``qpos0`` all of them are aligned with the world (x forward, y left,
z up). A segment's principal axes (de Leva's "sagittal", "transverse", "longitudinal") map
onto body axes as follows. In Zatsiorsky's naming, which de Leva keeps, the *sagittal*
axis is the antero-posterior one (it lies in the sagittal plane; rotation about it is
abduction-adduction) and the *transverse* axis is the medio-lateral one (rotation about
it is flexion-extension). The table agrees: the broad upper trunk has its largest radius
about the sagittal axis (0.716 against 0.454), the deep head about the transverse one
(0.376 against 0.362). So for the upright segments (thigh, shank, trunk, head, arms)
sagittal -> x, transverse -> y, longitudinal -> z (along the segment). The foot's
longitudinal axis runs heel to toe (x); its transverse axis is still medio-lateral (y),
and its sagittal axis is the remaining, vertical one (z): its ``r_sag`` 0.257 exceeds
``r_trans`` 0.245 as the foot is wider than it is tall.
"""

from __future__ import annotations

import functools
import tomllib
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from coex_ctrl.models import DE_LEVA_TOML, EXO_XML, WEARERS_TOML

__all__ = [
    "BREADTH_RANGE",
    "EXO_HEIGHT",
    "EXO_MASS",
    "HEIGHT_RANGE",
    "MASS_RANGE",
    "SIDES",
    "UPPER_BODY",
    "Placement",
    "Segment",
    "Wearer",
    "coupled_spec",
    "custom_wearer",
    "nominal_wearer",
    "segments",
    "standing_layout",
    "study_wearer",
    "study_wearers",
    "system_mass",
    "upper_body_mass",
    "write_coupled_mjcf",
]

EXO_MASS = 40.0  # kg, the mass budget of coex.xml (docs/model.md)
EXO_HEIGHT = 1.80  # m, the wearer stature coex.xml is adjusted for (docs/model.md)
MASS_RANGE = (30.0, 200.0)  # kg
HEIGHT_RANGE = (1.2, 2.2)  # m
BREADTH_RANGE = (0.25, 0.80)  # m

SIDES = ("l", "r")
# Segments welded to the pelvis and lumped into the body `upper_body_wearer`; the lower
# trunk has a body of its own, `lower_trunk_wearer`.
UPPER_BODY = (
    "middle_trunk", "upper_trunk", "head",
    "l_upper_arm", "l_forearm", "l_hand", "r_upper_arm", "r_forearm", "r_hand",
)  # fmt: skip
# Visual and collision shapes (assumption): soft tissue of this density, so a segment's
# geom has the segment's volume; trunk cross-sections twice as wide as deep.
TISSUE_DENSITY = 1050.0  # kg/m^3
TRUNK_ASPECT = 2.0  # width / depth
FOOT_HALF_WIDTH = 0.045  # m, a 9 cm wide foot (the foot's geom is visual only)
SKIN_RGBA = (0.88, 0.71, 0.58, 1.0)


@dataclass(frozen=True)
class Wearer:
    """A wearer of the exo.

    Attributes:
        mass: body mass, kg, in [30, 200].
        height: stature, m, in [1.2, 2.2].
        breadth: maximal shoulder breadth across the arms, m, in [0.25, 0.80].
        id: the study wearer's number (1..12), ``None`` for any other wearer.

    Raises:
        ValueError: a field out of its range, naming the field and the range.
    """

    mass: float
    height: float
    breadth: float
    id: int | None = None

    def __post_init__(self) -> None:
        for name, (low, high), unit in (
            ("mass", MASS_RANGE, "kg"),
            ("height", HEIGHT_RANGE, "m"),
            ("breadth", BREADTH_RANGE, "m"),
        ):
            value = getattr(self, name)
            if not low <= value <= high:
                raise ValueError(f"Wearer {name} must be in [{low}, {high}] {unit}; got {value}")


@dataclass(frozen=True)
class Segment:
    """One de Leva segment scaled to a wearer.

    Attributes:
        mass: kg.
        length: proximal to distal landmark, m.
        com_fraction: CoM distance from the proximal landmark, fraction of ``length``.
        radii: radii of gyration about the sagittal, transverse and longitudinal axes
            through the CoM, fractions of ``length`` (body axes: module docstring).
    """

    mass: float
    length: float
    com_fraction: float
    radii: tuple[float, float, float]

    @property
    def inertia(self) -> np.ndarray:
        """Principal moments (sagittal, transverse, longitudinal) about the CoM, kg m^2."""
        return self.mass * (np.asarray(self.radii) * self.length) ** 2

    @property
    def radius(self) -> float:
        """Radius of the cylinder of ``length`` with the segment's volume, m (for geoms)."""
        return float(np.sqrt(self.mass / (TISSUE_DENSITY * np.pi * self.length)))


@dataclass(frozen=True)
class Placement:
    """A segment placed in a body frame, its proximal-to-distal line straight.

    Attributes:
        segment: the segment.
        proximal, distal: its two landmarks in the body frame, m.
    """

    segment: Segment
    proximal: np.ndarray
    distal: np.ndarray

    @property
    def com(self) -> np.ndarray:
        """CoM in the body frame, m: ``com_fraction`` of the way from the proximal landmark."""
        return self.proximal + self.segment.com_fraction * (self.distal - self.proximal)


# ------------------------------------------------------------------------- data


@functools.cache
def _wearers_table() -> dict:
    with WEARERS_TOML.open("rb") as f:
        return tomllib.load(f)


@functools.cache
def _de_leva_table() -> dict:
    with DE_LEVA_TOML.open("rb") as f:
        return tomllib.load(f)


def study_wearers() -> dict[int, Wearer]:
    """The twelve wearers of the study, by id (``wearers.toml``, PROTOCOL.md)."""
    return {
        int(row["id"]): Wearer(row["mass"], row["height"], row["breadth"], int(row["id"]))
        for row in _wearers_table()["wearer"]
    }


def study_wearer(id: int) -> Wearer:
    """Study wearer number ``id``.

    Raises:
        ValueError: ``id`` is not a study wearer, listing the valid ids.
    """
    wearers = study_wearers()
    if id not in wearers:
        raise ValueError(f"no study wearer {id!r}; valid ids are {sorted(wearers)}")
    return wearers[id]


def nominal_wearer() -> Wearer:
    """The controller's default wearer, ``[nominal]`` of ``wearers.toml`` (no id)."""
    row = _wearers_table()["nominal"]
    return Wearer(row["mass"], row["height"], row["breadth"])


def custom_wearer(mass: float, height: float, breadth: float | None = None) -> Wearer:
    """A wearer given by mass (kg) and stature (m), not one of the study's (no id).

    ``breadth`` (m, the shoulder breadth across the arms) defaults to the nominal wearer's
    scaled by ``height`` over the nominal stature, as de Leva's segment lengths scale
    with stature (:func:`segments`).

    Raises:
        ValueError: a value out of its range, as :class:`Wearer` raises it.
    """
    if breadth is None:
        nominal = nominal_wearer()
        breadth = nominal.breadth * height / nominal.height
    return Wearer(float(mass), float(height), float(breadth))


def system_mass(w: Wearer) -> float:
    """Mass of the exo (40 kg) plus the wearer, kg."""
    return EXO_MASS + w.mass


def segments(w: Wearer) -> dict[str, Segment]:
    """de Leva's male segments scaled to ``w``, keyed as in ``de_leva_male.toml``.

    ``mass = M * fraction``, ``length = L_ref * H / 1.741 m``; arms and legs are listed
    once (one side).
    """
    table = _de_leva_table()
    scale = w.height / (table["reference_stature_mm"] / 1000.0)
    return {
        name: Segment(
            mass=w.mass * row["mass"],
            length=row["length_mm"] / 1000.0 * scale,
            com_fraction=row["com"],
            radii=(row["r_sag"], row["r_trans"], row["r_long"]),
        )
        for name, row in table["segment"].items()
    }


def upper_body_mass(w: Wearer) -> float:
    """Mass of the segments lumped in ``upper_body_wearer`` (:data:`UPPER_BODY`), kg."""
    seg = segments(w)
    return sum(seg[name.removeprefix("l_").removeprefix("r_")].mass for name in UPPER_BODY)


# ------------------------------------------------------------- standing layout


def standing_layout(w: Wearer, hip_height: float) -> dict[str, Placement]:
    """The segments welded to the pelvis, in the pelvis frame, for an upright stance.

    The pelvis origin is the mid-hip point (midpoint of the hip joint centres). Above it,
    along z: the lower trunk (mid hip to omphalion), the middle trunk (omphalion to
    xiphion), the upper trunk (xiphion to suprasternale), stacked end to end; the head
    (vertex to mid gonion) with its vertex at the stature, ``height - hip_height`` above
    the mid-hip point (the neck, not a de Leva segment, is the gap that closes the
    stature: 4 to 6 cm here). The arms hang straight down from shoulder joint centres at
    the suprasternale's height, at ``y = ±(breadth / 2 - r)`` with ``r`` the upper arm's
    volume-equivalent radius (:attr:`Segment.radius`), so the arms' outer surface is at
    the wearer's breadth. Everything lies in the plane x = 0 (assumption: the wearer
    stands upright in the exo, the trunk over the hips). Keys: ``lower_trunk`` and
    :data:`UPPER_BODY`.

    Args:
        w: the wearer.
        hip_height: height of the hip joint centres above the soles, m.
    """
    seg = segments(w)

    def vertical(name: str, top: float, y: float = 0.0) -> Placement:
        s = seg[name]
        return Placement(s, np.array([0.0, y, top]), np.array([0.0, y, top - s.length]))

    omphalion = seg["lower_trunk"].length
    xiphion = omphalion + seg["middle_trunk"].length
    suprasternale = xiphion + seg["upper_trunk"].length
    layout = {
        "lower_trunk": vertical("lower_trunk", omphalion),
        "middle_trunk": vertical("middle_trunk", xiphion),
        "upper_trunk": vertical("upper_trunk", suprasternale),
        "head": vertical("head", w.height - hip_height),
    }
    arm_y = w.breadth / 2 - seg["upper_arm"].radius
    for side, sign in zip(SIDES, (1.0, -1.0), strict=True):
        top = suprasternale
        for name in ("upper_arm", "forearm", "hand"):
            layout[f"{side}_{name}"] = vertical(name, top, sign * arm_y)
            top -= seg[name].length
    return layout


def _lump(parts: list[Placement]) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass (kg), CoM (m) and 3 x 3 inertia about the CoM (kg m^2) of upright segments.

    Exact: each segment's principal inertia (sagittal, transverse, longitudinal = x, y, z)
    moved to the common CoM with the parallel-axis theorem.
    """
    mass = sum(p.segment.mass for p in parts)
    com = sum(p.segment.mass * p.com for p in parts) / mass
    inertia = np.zeros((3, 3))
    for p in parts:
        d = p.com - com
        parallel_axis = p.segment.mass * (d @ d * np.eye(3) - np.outer(d, d))
        inertia += np.diag(p.segment.inertia) + parallel_axis
    return mass, com, inertia


# -------------------------------------------------------------- exo adjustment


def _adjust_exo(spec: mujoco.MjSpec, k: float) -> tuple[float, float, float]:
    """Scale the exo's thigh and shank by ``k``; keep the soles on z = 0 at ``qpos0``.

    Moves the ``{s}_shank`` and ``{s}_foot`` bodies, the thigh and shank CoMs and capsule
    geoms, recomputes their transverse inertias as solid cylinders of the capsule radius
    (``m (3 r^2 + L^2) / 12``; the axial ``m r^2 / 2`` does not change), and sets the pelvis
    height to thigh + shank + ankle height. Everything else (hip offsets, SEA mounts, hip
    width, backpack, foot) keeps its nominal 1.80 m value.

    Returns:
        ``(thigh, shank, hip_height)``: link lengths and pelvis height at ``qpos0``, m.
    """
    lengths = {}
    for side in SIDES:
        for link, child in (("thigh", "shank"), ("shank", "foot")):
            body = spec.body(f"{side}_{link}")
            geom = spec.geom(f"{side}_{link}")
            child_body = spec.body(f"{side}_{child}")
            child_body.pos = k * child_body.pos
            body.ipos = k * body.ipos
            geom.fromto = k * geom.fromto
            length = float(np.linalg.norm(child_body.pos))
            r, m = geom.size[0], body.mass
            transverse = m * (3 * r**2 + length**2) / 12
            body.inertia = [transverse, transverse, body.inertia[2]]
            lengths[link] = length
    ankle_height = -float(spec.site("l_sole").pos[2])
    hip_height = lengths["thigh"] + lengths["shank"] + ankle_height
    pelvis = spec.body("pelvis")
    pelvis.pos = [pelvis.pos[0], pelvis.pos[1], hip_height]
    return lengths["thigh"], lengths["shank"], hip_height


# ---------------------------------------------------------------- coupling


def _add_segment_body(
    parent: mujoco.MjsBody,
    name: str,
    mass: float,
    com: np.ndarray,
    inertia: np.ndarray,
) -> mujoco.MjsBody:
    """A jointless child body at the parent's origin with an explicit inertial.

    ``inertia`` is a principal diagonal (3,) in body axes or a full 3 x 3 tensor, kg m^2.
    """
    body = parent.add_body(name=name)
    body.explicitinertial = True
    body.mass = mass
    body.ipos = com
    if inertia.shape == (3, 3):
        body.fullinertia = [
            inertia[0, 0], inertia[1, 1], inertia[2, 2],
            inertia[0, 1], inertia[0, 2], inertia[1, 2],
        ]  # fmt: skip
    else:
        body.inertia = inertia
    return body


def _add_geom(body: mujoco.MjsBody, name: str, collides: bool, **attributes: object) -> None:
    """A wearer geom: group 1, skin colour; touches the floor only if ``collides``."""
    geom = body.add_geom(name=name, group=1, rgba=SKIN_RGBA, **attributes)
    geom.contype, geom.conaffinity = (2 if collides else 0), 0


def _add_limb(body: mujoco.MjsBody, name: str, p: Placement, shorten: float = 0.0) -> None:
    """Capsule of the segment's radius from its proximal landmark towards the distal one.

    ``shorten`` (m) pulls the distal end back, so the capsule stops short of it.
    """
    axis = (p.distal - p.proximal) / np.linalg.norm(p.distal - p.proximal)
    end = p.distal - shorten * axis
    _add_geom(
        body, name, True, type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        size=[p.segment.radius, 0, 0], fromto=np.concatenate([p.proximal, end]),
    )  # fmt: skip


def _add_trunk(body: mujoco.MjsBody, name: str, p: Placement) -> None:
    """Ellipsoid over the trunk segment, of its volume-equivalent cross-section."""
    depth = p.segment.radius / np.sqrt(TRUNK_ASPECT)
    _add_geom(
        body, name, True, type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
        size=[depth, TRUNK_ASPECT * depth, p.segment.length / 2], pos=(p.proximal + p.distal) / 2,
    )  # fmt: skip


def coupled_spec(
    wearer: Wearer,
    exo: Path = EXO_XML,
    exo_height: float | None = None,
    upper_body_shift: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> mujoco.MjSpec:
    """The exo adjusted to ``wearer`` with the wearer's segments welded onto it.

    Loads ``exo`` (``coex.xml``, or any file that includes it, such as ``scene.xml``;
    :mod:`coex_ctrl.models`) and scales the exo's thigh and shank by ``k = H / 1.80 m``
    (docs/model.md, "Geometry and its scaling"), keeping the soles on z = 0 at
    ``qpos0``. ``H`` is ``exo_height`` when given (m): the exo as it was adjusted for a
    wearer of that height, carrying ``wearer`` (a controller's model of a nominal wearer
    on the exo it really controls). Then adds jointless bodies, each with an explicit
    inertial:

    * ``{s}_thigh_wearer`` in ``{s}_thigh`` and ``{s}_shank_wearer`` in ``{s}_shank``: CoM
      on the exo link axis at the de Leva CoM fraction of the *exo* link length (the
      wearer's hip, knee and ankle centres coincide with the exo's); inertia from the de
      Leva length, axes of the module docstring;
    * ``{s}_foot_wearer`` in ``{s}_foot``: CoM under the ankle, halfway between the ankle
      axis and the top of the foot plate (the wearer's foot in the shoe); longitudinal
      axis along x;
    * ``lower_trunk_wearer`` and ``upper_body_wearer`` (middle and upper trunk, head and
      both arms, lumped exactly) in ``pelvis``, from :func:`standing_layout`; the upper
      body, its geoms with it, translated by ``upper_body_shift`` (m, pelvis axes: a
      wearer who sits in the exo off its design position; zero by default).

    Geoms (group 1, skin colour, volume-equivalent sizes): capsules for the legs and arms,
    ellipsoids for the trunk, a sphere for the head, all with ``contype 2, conaffinity 0``
    (they touch the floor only, like the exo's non-foot geoms); the shank capsule ends at
    the ankle, which stays 0.06 m above a flat sole. The foot is an ellipsoid that touches
    nothing (contype 0, conaffinity 0). The model is named ``coex_wearer_<id>`` (or
    ``coex_wearer``).
    """
    spec = mujoco.MjSpec.from_file(str(exo))
    spec.modelname = "coex_wearer" if wearer.id is None else f"coex_wearer_{wearer.id}"
    height = wearer.height if exo_height is None else exo_height
    thigh, shank, hip_height = _adjust_exo(spec, height / EXO_HEIGHT)
    seg = segments(wearer)

    down = np.array([0.0, 0.0, -1.0])
    for side in SIDES:
        for link, length in (("thigh", thigh), ("shank", shank)):
            s = seg[link]
            p = Placement(s, np.zeros(3), length * down)
            body = _add_segment_body(
                spec.body(f"{side}_{link}"), f"{side}_{link}_wearer", s.mass, p.com, s.inertia
            )
            _add_limb(body, f"{side}_{link}_wearer", p, s.radius if link == "shank" else 0.0)

        foot = seg["foot"]
        plate = spec.geom(f"{side}_foot")
        plate_top = plate.pos[2] + plate.size[2]
        com = np.array([0.0, 0.0, plate_top / 2])
        body = _add_segment_body(
            spec.body(f"{side}_foot"), f"{side}_foot_wearer", foot.mass, com, foot.inertia[::-1]
        )
        _add_geom(
            body, f"{side}_foot_wearer", False, type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
            size=[foot.length / 2, FOOT_HALF_WIDTH, -plate_top / 2], pos=com,
        )  # fmt: skip

    pelvis = spec.body("pelvis")
    layout = standing_layout(wearer, hip_height)
    lower = layout["lower_trunk"]
    body = _add_segment_body(
        pelvis, "lower_trunk_wearer", lower.segment.mass, lower.com, lower.segment.inertia
    )
    _add_trunk(body, "lower_trunk_wearer", lower)

    mass, com, inertia = _lump([layout[name] for name in UPPER_BODY])
    body = _add_segment_body(pelvis, "upper_body_wearer", mass, com, inertia)
    body.pos = np.asarray(upper_body_shift, dtype=float)
    for name in ("middle_trunk", "upper_trunk"):
        _add_trunk(body, f"{name}_wearer", layout[name])
    head = layout["head"]
    head_radius = (3 * head.segment.mass / (4 * np.pi * TISSUE_DENSITY)) ** (1 / 3)
    _add_geom(
        body, "head_wearer", True, type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[head_radius, 0, 0], pos=(head.proximal + head.distal) / 2,
    )  # fmt: skip
    for side in SIDES:
        for name in ("upper_arm", "forearm", "hand"):
            _add_limb(body, f"{side}_{name}_wearer", layout[f"{side}_{name}"])
    return spec


def write_coupled_mjcf(wearer: Wearer, path: Path) -> Path:
    """Write the coupled model of :func:`coupled_spec` as a self-contained MJCF file.

    The file loads in ``mujoco.MjModel.from_xml_path``, ``RobotModel.from_mjcf`` and
    ``pinocchio.buildModelFromMJCF``. Returns ``path``.
    """
    path = Path(path)
    path.write_text(coupled_spec(wearer).to_xml())
    return path
