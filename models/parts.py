"""Part bodies (links and connector hubs) and the depot that dispenses them.

Parts
-----
One free body per slot of a :class:`~trussim.models.truss.Truss`: a round aluminium tube
(capsule) per edge slot, a hub (collision sphere, faceted icosphere mesh for looks) per node
slot. A part is named for itself (``connector_007``, ``link_side_012``: numbered per type in slot
order), not for the slot: any part of the right type may fill any slot of that type. The body
origin is the part's centre and its grasp frame (site ``<name>_grasp``); a link's x axis is its
axis. A link runs from hub surface to hub surface (nominal length minus two hub radii), so
welded links and hubs meet without overlap. Parts are in the collision scheme of
:mod:`trussim.models.robots` (``PART_CONTYPE``/``PART_CONAFFINITY``): they touch the ground,
the depot and robots, never each other.

The structure stands on the ground: a designed pose is the node/edge position raised by
:data:`STRUCTURE_Z_OFFSET` (a grounded hub then clears the floor by 2 mm; it is held by its
weld, not by the floor).

Depot
-----
Straight spines (static walls along x, 0.75 m high) in front of the structure (-y), each with
two faces: ``north`` (+y side, towards the structure) and ``south``. Every part rests apart from
the others at its own dispenser on its face, centred 2 mm below the deliverer's carry height:

* a link on four sphere pegs (two V pairs) with its axis along ``inward`` (the horizontal unit
  vector from the robot's side towards the wall); the deliverer docks heading along ``inward``
  and drives straight in (the link passes between its fork posts, the tray under the pegs);
* a hub on two rails along ``inward``; the deliverer docks sideways (its left, +y, towards the
  wall) because its fork posts, 5 cm apart, are narrower than the hub.

A dispenser gives the part's rest pose, the deliverer ``dock`` pose (base x, y, yaw: carry_site
2 mm above the part's centre) and a ``staging`` pose with the same yaw,
:data:`STAGING_DISTANCE` back along ``-inward``, clear of the depot: drive from staging to dock
in a straight line, weld the part onto the carry_site, drive back out.

Spacing keeps a docked deliverer (tray 0.44 x 0.14 m at 0.62-0.64 m, fork posts at 0.64-0.70 m)
off every neighbouring part: 0.10 m between links, 0.13 m between hubs (the posts of a sideways
deliverer fall between the hubs at 0.13 and 0.26 m), 0.30 m where a face changes part type.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np
import trimesh

from trussim.errors import SceneError
from trussim.models.robots import (
    DELIVERER,
    GROUND_CONAFFINITY,
    GROUND_CONTYPE,
    PART_CONAFFINITY,
    PART_CONTYPE,
)
from trussim.models.truss import CONNECTOR, Slot, Truss

LINK_RADIUS = 0.0125
"""Outer radius of a link tube (m)."""
LINK_MASS_PER_M = 1.2
"""Aluminium tube, 25 mm x 2 mm wall, with end fittings (kg/m)."""
HUB_RADIUS = 0.03
HUB_MASS = 0.25
STRUCTURE_Z_OFFSET = HUB_RADIUS + 0.002
"""Height of the structure's z = 0 above the floor (m)."""

HUB_RGBA = (0.30, 0.32, 0.36, 1.0)
LINK_PALETTE = ((0.72, 0.76, 0.82, 1.0), (0.85, 0.70, 0.35, 1.0), (0.50, 0.75, 0.60, 1.0))
HUB_MESH = "hub_icosphere"

CARRY_HEIGHT = DELIVERER.carry_height
REST_DROP = 0.002
"""A dispensed part's centre rests this far below the docked carry_site (m), so a part welded
onto the site (:meth:`trussim.envs.welds.WeldPool.attach_at_site`) lifts clear of its
supports instead of staying pressed into them."""
REST_HEIGHT = CARRY_HEIGHT - REST_DROP
WALL_OFFSET = 0.38
"""Distance from a dispensed part's centre to the spine's mid-plane (m): a docked chassis
(radius 0.3) clears the wall face by 5.5 cm."""
WALL_THICKNESS = 0.04
WALL_HEIGHT = 0.75
WALL_MARGIN = 0.3
"""How far a wall runs past its first and last dispenser (m)."""
STAGING_DISTANCE = 0.7
LINK_SPACING = 0.10
HUB_SPACING = 0.13
TYPE_GAP = 0.30
SPINE_PITCH = 4.0
"""Distance between spine mid-planes (m): 3.24 m between the dock lines of facing faces, so
two deliverers staged in front of facing faces leave a 1.2 m lane between them (at 2.4 m
they blocked each other and anyone passing, and the depot jammed)."""
FRONT_GAP = 4.0
"""Distance from the structure's smallest y to the first face's dock line (m)."""
MAX_FACE_LENGTH = 8.0

LINK_PEG_RADIUS = 0.005
LINK_PEG_U = (-0.10, 0.10)
LINK_PEG_W = 0.008
HUB_RAIL_RADIUS = 0.004
HUB_RAIL_W = 0.015
HUB_RAIL_START = -0.04
TONGUE_START = {True: -0.12, False: HUB_RAIL_START}
"""Where a dispenser's (visual) tongue starts along ``inward``, by ``is_link``."""

VISUAL_GROUP = 2
HIDDEN_GROUP = 3
SITE_GROUP = 4


# ---------------------------------------------------------------------------------------------
# Poses


def _unit_quat(quat: Sequence[float]) -> np.ndarray:
    q = np.asarray(quat, dtype=float).reshape(4)
    norm = np.linalg.norm(q)
    if not math.isfinite(norm) or norm == 0.0:
        raise ValueError(f"not a quaternion: {quat!r}")
    return q / norm


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(q, dtype=float))
    return mat.reshape(3, 3)


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.asarray(mat, dtype=float).reshape(9))
    return quat


def yaw_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def axis_quat(x_axis: Sequence[float]) -> np.ndarray:
    """A frame whose x is ``x_axis``, with a canonical roll (y horizontal where possible)."""
    x = np.asarray(x_axis, dtype=float)
    x = x / np.linalg.norm(x)
    ref = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
    y = np.cross(ref, x)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    return mat_to_quat(np.column_stack([x, y, z]))


def align_x_axis(quat: Sequence[float], axis: Sequence[float]) -> np.ndarray:
    """The orientation nearest ``quat`` whose x axis lies along ``axis`` (either way).

    A round link is the same part rolled about its axis or turned end for end, so the
    structure holds it at the designed axis with its own roll and ends: welding it at the
    designed roll instead would spin it (up to 180 degrees) in a few milliseconds.
    """
    rot = quat_to_mat(_unit_quat(quat))
    x = rot[:, 0]
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    if x @ a < 0.0:
        a = -a
    v = np.cross(x, a)
    s, c = float(np.linalg.norm(v)), float(x @ a)
    if s < 1e-12:
        return mat_to_quat(rot)
    k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]) / s
    turn = np.eye(3) + s * k + (1.0 - c) * (k @ k)  # Rodrigues: x onto a, about x cross a
    return mat_to_quat(turn @ rot)


@dataclass(frozen=True, eq=False)
class Pose:
    """A rigid frame: position (m) and unit quaternion (w, x, y, z), both in the world."""

    pos: np.ndarray
    quat: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))

    def __post_init__(self) -> None:
        pos = np.array(self.pos, dtype=float).reshape(3)
        quat = _unit_quat(self.quat)
        pos.flags.writeable = False
        quat.flags.writeable = False
        object.__setattr__(self, "pos", pos)
        object.__setattr__(self, "quat", quat)

    @property
    def mat(self) -> np.ndarray:
        return quat_to_mat(self.quat)

    def axis(self, i: int) -> np.ndarray:
        """Unit vector of the frame's axis i (0: x, 1: y, 2: z) in the world."""
        return self.mat[:, i]

    def inverse(self) -> Pose:
        qc = quat_conj(self.quat)
        return Pose(-quat_to_mat(qc) @ self.pos, qc)

    def __mul__(self, other: Pose) -> Pose:
        """Compose: ``other`` expressed in this frame, as a world pose."""
        return Pose(self.pos + self.mat @ other.pos, quat_mul(self.quat, other.quat))

    def relative_to(self, frame: Pose) -> Pose:
        """This pose expressed in ``frame``."""
        return frame.inverse() * self

    @classmethod
    def of_body(cls, data: mujoco.MjData, body_id: int) -> Pose:
        return cls(data.xpos[body_id].copy(), data.xquat[body_id].copy())

    @classmethod
    def of_site(cls, data: mujoco.MjData, site_id: int) -> Pose:
        return cls(data.site_xpos[site_id].copy(), mat_to_quat(data.site_xmat[site_id]))


# ---------------------------------------------------------------------------------------------
# Parts


@dataclass(frozen=True)
class PartSpec:
    """One part body: what it is and how big; ``slot_key`` is the slot it was made for."""

    name: str
    slot_key: str
    part_type: str
    length: float
    """End-to-end length (m); a hub's diameter."""
    radius: float
    mass: float

    @property
    def is_link(self) -> bool:
        return self.part_type != CONNECTOR


def link_length(nominal: float) -> float:
    """Body length of a link of this nominal (node-to-node) length: hub surface to surface."""
    length = nominal - 2.0 * HUB_RADIUS
    if length <= 2.0 * LINK_RADIUS:
        raise SceneError(f"a {nominal} m link is too short for hubs of radius {HUB_RADIUS} m")
    return length


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]", "_", name)


#: The slot key of spare `n` of a type: a part made for no slot (it stands in for a lost one).
SPARE_KEY = "spare:{type}:{n}"


def spare_keys(truss: Truss, spares: int) -> list[str]:
    """The spares' keys, in the order the ledger numbers them (by type, then n)."""
    return [SPARE_KEY.format(type=t, n=n) for t in truss.part_types for n in range(spares)]


def part_specs(truss: Truss, spares: int = 0) -> tuple[PartSpec, ...]:
    """One part per slot, in slot order, then `spares` of each type (the ledger's order);
    parts are numbered per type (spares apart: ``spare_<type>_<n>``)."""
    safe = {t: _safe(t) for t in truss.link_types}
    if len(set(safe.values())) != len(safe):
        raise SceneError(f"link type names {sorted(safe)} collide once made MJCF-safe")
    counters: dict[str, int] = {}
    specs = []
    for slot in truss.slots:
        k = counters.get(slot.part_type, 0)
        counters[slot.part_type] = k + 1
        if slot.part_type == CONNECTOR:
            specs.append(
                PartSpec(
                    f"connector_{k:03d}", slot.key, CONNECTOR, 2 * HUB_RADIUS, HUB_RADIUS, HUB_MASS
                )
            )
        else:
            length = link_length(truss.link_types[slot.part_type].length)
            specs.append(
                PartSpec(
                    f"link_{safe[slot.part_type]}_{k:03d}",
                    slot.key,
                    slot.part_type,
                    length,
                    LINK_RADIUS,
                    LINK_MASS_PER_M * length,
                )
            )
    like = {}
    for spec in specs:
        like.setdefault(spec.part_type, spec)
    for key in spare_keys(truss, spares):
        _, part_type, n = key.split(":")
        model = like[part_type]
        name = f"spare_{_safe(part_type)}_{int(n):03d}"
        specs.append(PartSpec(name, key, part_type, model.length, model.radius, model.mass))
    return tuple(specs)


def designed_pose(truss: Truss, slot: Slot) -> Pose:
    """World pose a part must take in ``slot``: hubs unrotated, a link's x along u -> v."""
    offset = np.array([0.0, 0.0, STRUCTURE_Z_OFFSET])
    if slot.is_node:
        return Pose(slot.position + offset)
    u, v = slot.nodes
    return Pose(slot.position + offset, axis_quat(truss.nodes[v] - truss.nodes[u]))


def add_hub_mesh(spec: mujoco.MjSpec) -> str:
    """Add the faceted hub shell (a trimesh icosphere, built in memory) as a mesh asset."""
    sphere = trimesh.creation.icosphere(subdivisions=1, radius=HUB_RADIUS)
    mesh = spec.add_mesh(name=HUB_MESH)
    mesh.uservert = np.asarray(sphere.vertices, dtype=float).reshape(-1).tolist()
    mesh.userface = np.asarray(sphere.faces, dtype=int).reshape(-1).tolist()
    return HUB_MESH


def part_rgba(truss: Truss, part_type: str) -> tuple[float, ...]:
    """Hubs dark grey; each link type its own colour, so a picture shows the types."""
    if part_type == CONNECTOR:
        return HUB_RGBA
    return LINK_PALETTE[sorted(truss.link_types).index(part_type) % len(LINK_PALETTE)]


def add_part(
    parent: mujoco.MjsBody,
    part: PartSpec,
    pose: Pose,
    rgba: Sequence[float],
    hub_mesh: str | None = None,
) -> mujoco.MjsBody:
    """Add a part body with a free joint, its collision geom and its grasp site at ``pose``.

    Inertia comes from the geom (solid shape, the part's mass): close enough to a tube's.
    """
    body = parent.add_body(name=part.name, pos=pose.pos.tolist(), quat=pose.quat.tolist())
    body.add_freejoint(name=f"{part.name}_free")
    common = {
        "contype": PART_CONTYPE,
        "conaffinity": PART_CONAFFINITY,
        "mass": part.mass,
        "rgba": list(rgba),
        "condim": 3,
    }
    if part.is_link:
        half = part.length / 2.0 - part.radius
        body.add_geom(
            name=f"{part.name}_tube",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[-half, 0.0, 0.0, half, 0.0, 0.0],
            size=[part.radius, 0.0, 0.0],
            **common,
        )
    else:
        body.add_geom(
            name=f"{part.name}_ball",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[part.radius, 0.0, 0.0],
            group=HIDDEN_GROUP if hub_mesh else 0,
            **common,
        )
        if hub_mesh:
            body.add_geom(
                name=f"{part.name}_shell",
                type=mujoco.mjtGeom.mjGEOM_MESH,
                meshname=hub_mesh,
                contype=0,
                conaffinity=0,
                density=0.0,
                mass=0.0,
                rgba=list(rgba),
            )
    body.add_site(
        name=f"{part.name}_grasp",
        size=[0.008, 0.0, 0.0],
        group=SITE_GROUP,
        rgba=[1.0, 0.8, 0.0, 1.0],
    )
    return body


# ---------------------------------------------------------------------------------------------
# Depot


@dataclass(frozen=True, eq=False)
class Dispenser:
    """Where one part rests in the depot and how a deliverer docks to take it."""

    index: int
    slot_key: str
    """The slot whose part rests here at reset."""
    part_name: str
    is_link: bool
    spine: int
    face: str
    """``"north"`` (+y side of the spine) or ``"south"``."""
    rest: Pose
    """Part body pose (= its grasp frame) at rest."""
    inward: tuple[float, float]
    """Horizontal unit vector towards the wall; the deliverer docks moving along it."""
    dock: tuple[float, float, float]
    """Deliverer base (x, y, yaw) with carry_site REST_DROP above the part's centre."""
    staging: tuple[float, float, float]
    """Same yaw, STAGING_DISTANCE back along -inward: clear of the depot."""

    @property
    def name(self) -> str:
        return f"dispenser_{self.index:03d}"


@dataclass(frozen=True)
class Spine:
    """One wall: its mid-plane at ``y``, running along x over [x_min, x_max]."""

    index: int
    y: float
    x_min: float
    x_max: float

    @property
    def name(self) -> str:
        return f"depot_spine{self.index}"


@dataclass(frozen=True, eq=False)
class DepotLayout:
    """The depot: spines and one dispenser per part (dispenser order = slot order)."""

    dispensers: tuple[Dispenser, ...]
    spines: tuple[Spine, ...]
    position: tuple[float, float]
    """Centre of the station (x, y) on the ground."""

    def for_slot(self, slot_key: str) -> Dispenser:
        for dispenser in self.dispensers:
            if dispenser.slot_key == slot_key:
                return dispenser
        raise SceneError(f"no dispenser holds the part of slot {slot_key!r}")


def _wrap(angle: float) -> float:
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if math.isclose(wrapped, -math.pi) else wrapped


def _pitch(a: bool, b: bool) -> float:
    """Spacing between neighbouring dispensers holding a link (True) or a hub (False)."""
    if a != b:
        return TYPE_GAP
    return LINK_SPACING if a else HUB_SPACING


def _faces(items: Sequence[bool], n_faces: int) -> list[list[tuple[int, float]]]:
    """Split items (is_link flags) into faces: (item index, offset along the face)."""
    total = sum(_pitch(a, b) for a, b in itertools.pairwise(items))
    target = total / n_faces
    faces: list[list[tuple[int, float]]] = [[]]
    for i, is_link in enumerate(items):
        face = faces[-1]
        if not face:
            face.append((i, 0.0))
            continue
        offset = face[-1][1] + _pitch(items[face[-1][0]], is_link)
        if offset > target + 1e-9 and len(faces) < n_faces:
            faces.append([(i, 0.0)])
        else:
            face.append((i, offset))
    return faces


def depot_layout(truss: Truss, *, max_face_length: float = MAX_FACE_LENGTH,
                 spares: int = 0) -> DepotLayout:
    """The deterministic depot of ``truss``: hubs first, then links, face after face.

    Faces fill in the order spine 0 north (facing the structure), spine 0 south, spine 1
    north, ...; all faces are centred on the structure's x and balanced in length.
    """
    specs = part_specs(truss, spares)
    items = [p.is_link for p in specs]
    order = sorted(range(len(specs)), key=lambda i: (items[i], i))
    flags = [items[i] for i in order]
    spans = sum(_pitch(a, b) for a, b in itertools.pairwise(flags))
    n_faces = max(1, math.ceil(spans / max_face_length - 1e-9))
    faces = _faces(flags, n_faces)

    centre_x = float((truss.nodes[:, 0].min() + truss.nodes[:, 0].max()) / 2.0)
    spine0_y = float(truss.nodes[:, 1].min()) - FRONT_GAP - WALL_OFFSET
    dispensers: list[Dispenser | None] = [None] * len(specs)
    spines: list[Spine] = []
    extents: dict[int, list[float]] = {}
    for f, face in enumerate(faces):
        spine, side = divmod(f, 2)
        spine_y = spine0_y - SPINE_PITCH * spine
        sign = 1.0 if side == 0 else -1.0
        inward = (0.0, -sign)
        y = spine_y + sign * WALL_OFFSET
        half = face[-1][1] / 2.0
        for j, offset in face:
            k = order[j]
            part = specs[k]
            x = centre_x + offset - half
            inward_yaw = math.atan2(inward[1], inward[0])
            yaw = _wrap(inward_yaw if part.is_link else inward_yaw - math.pi / 2.0)
            rest_quat = yaw_quat(inward_yaw) if part.is_link else np.array([1.0, 0, 0, 0])
            back = STAGING_DISTANCE
            dispensers[k] = Dispenser(
                index=k,
                slot_key=part.slot_key,
                part_name=part.name,
                is_link=part.is_link,
                spine=spine,
                face="north" if side == 0 else "south",
                rest=Pose([x, y, REST_HEIGHT], rest_quat),
                inward=inward,
                dock=(x, y, yaw),
                staging=(x - back * inward[0], y - back * inward[1], yaw),
            )
        lo, hi = centre_x - half - WALL_MARGIN, centre_x + half + WALL_MARGIN
        span = extents.setdefault(spine, [lo, hi])
        span[0], span[1] = min(span[0], lo), max(span[1], hi)
    for spine, (lo, hi) in sorted(extents.items()):
        spines.append(Spine(spine, spine0_y - SPINE_PITCH * spine, lo, hi))
    centre_y = float(np.mean([s.y for s in spines]))
    done = tuple(d for d in dispensers if d is not None)
    if len(done) != len(specs):
        raise SceneError("internal: a part got no dispenser")
    return DepotLayout(done, tuple(spines), (centre_x, centre_y))


def _static_geom(body: mujoco.MjsBody, **kwargs: object) -> mujoco.MjsGeom:
    return body.add_geom(contype=GROUND_CONTYPE, conaffinity=GROUND_CONAFFINITY, **kwargs)


def _visual_geom(body: mujoco.MjsBody, **kwargs: object) -> mujoco.MjsGeom:
    return body.add_geom(contype=0, conaffinity=0, group=VISUAL_GROUP, density=0.0, **kwargs)


def add_depot(spec: mujoco.MjSpec, layout: DepotLayout) -> None:
    """Add the spines' walls, every dispenser's supports, tongue and site, as world geoms.

    Supports are ground-category geoms (robots and parts touch them); tongues are visual.
    They are geoms of the world body, not of static child bodies: the broad phase boxes each
    world geom on its own, but re-boxes a static body's geoms every step (25 us per 1000).
    """
    world = spec.worldbody
    for spine in layout.spines:
        _static_geom(
            world,
            name=f"{spine.name}_wall",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[(spine.x_max - spine.x_min) / 2.0, WALL_THICKNESS / 2.0, WALL_HEIGHT / 2.0],
            pos=[(spine.x_min + spine.x_max) / 2.0, spine.y, WALL_HEIGHT / 2.0],
            rgba=[0.45, 0.40, 0.35, 1.0],
        )
    link_peg_z = REST_HEIGHT - math.sqrt((LINK_RADIUS + LINK_PEG_RADIUS) ** 2 - LINK_PEG_W**2)
    rail_z = REST_HEIGHT - math.sqrt((HUB_RADIUS + HUB_RAIL_RADIUS) ** 2 - HUB_RAIL_W**2)
    wall_face = WALL_OFFSET - WALL_THICKNESS / 2.0
    for d in layout.dispensers:
        u = np.array([d.inward[0], d.inward[1], 0.0])
        w = np.array([-u[1], u[0], 0.0])
        ground = np.array([d.rest.pos[0], d.rest.pos[1], 0.0])

        def at(a: float, b: float, z: float, o=ground, u=u, w=w) -> np.ndarray:
            """A point in the dispenser frame: a along inward, b to its left, z up."""
            return o + a * u + b * w + np.array([0.0, 0.0, z])

        if d.is_link:
            pegs = itertools.product(LINK_PEG_U, (-LINK_PEG_W, LINK_PEG_W))
            for i, (a, b) in enumerate(pegs):
                _static_geom(
                    world,
                    name=f"{d.name}_peg{i}",
                    type=mujoco.mjtGeom.mjGEOM_SPHERE,
                    size=[LINK_PEG_RADIUS, 0.0, 0.0],
                    pos=at(a, b, link_peg_z).tolist(),
                    rgba=[0.2, 0.2, 0.2, 1.0],
                )
            tongue_z, tongue_half = link_peg_z - LINK_PEG_RADIUS - 0.004, 0.004
        else:
            for i, b in enumerate((-HUB_RAIL_W, HUB_RAIL_W)):
                _static_geom(
                    world,
                    name=f"{d.name}_rail{i}",
                    type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                    size=[HUB_RAIL_RADIUS, 0.0, 0.0],
                    fromto=[*at(HUB_RAIL_START, b, rail_z), *at(wall_face, b, rail_z)],
                    rgba=[0.2, 0.2, 0.2, 1.0],
                )
            tongue_z, tongue_half = rail_z - 0.002, 0.002
        start = TONGUE_START[d.is_link]
        _visual_geom(
            world,
            name=f"{d.name}_tongue",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[(wall_face - start) / 2.0, 0.006, tongue_half],
            pos=at((start + wall_face) / 2.0, 0.0, tongue_z).tolist(),
            quat=yaw_quat(math.atan2(u[1], u[0])).tolist(),
            rgba=[0.55, 0.50, 0.45, 1.0],
        )
        world.add_site(
            name=d.name,
            pos=d.rest.pos.tolist(),
            quat=d.rest.quat.tolist(),
            size=[0.01, 0.0, 0.0],
            group=SITE_GROUP,
        )
