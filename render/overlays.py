"""The algorithm drawn into a MuJoCo scene: regions, robot states, ghosts, carried parts.

Everything here appends decorative geoms to an ``mjvScene`` after ``mjv_updateScene`` (the
``Renderer.scene`` or a viewer's ``user_scn``), so the physics model is never changed.

* Voronoi regions of the assemblers' virtual centres: translucent cells on the ground in each
  robot's colour (the palette of :func:`trussim.render.figures.robot_colour`) with dark
  boundary lines, and a small disc at each virtual centre;
* robot states: a sphere (assembler) or cube (deliverer) above each robot in its state's colour
  (:mod:`trussim.render.style`), and a disc under each assembler in its region colour;
* the structure not yet built: translucent ghosts at the designed poses, links as lines and
  hubs as spheres (a slot counts as built once a part of its type sits there, within 2 cm
  and 8 degrees);
* parts on a cradle (ledger status 1) or in a hand (2): a translucent halo.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import mujoco
import numpy as np

from trussim.models.parts import HUB_RADIUS, LINK_RADIUS, designed_pose, part_specs
from trussim.models.truss import Truss
from trussim.render.style import (
    CARRIED_RGBA,
    FAILED_CODE,
    GHOST_LINE_RGBA,
    GHOST_RGBA,
    HELD_RGBA,
    RELEASED_RGBA,
    REMOVE_RGBA,
    region_rgba,
    rgba,
    state_colour,
)

G = mujoco.mjtGeom
EYE = np.eye(3).reshape(9)
BUILT_DISTANCE = 0.02
BUILT_COS = float(np.cos(np.radians(8.0)))
REGION_Z, LINE_Z = 0.004, 0.008
RING_Z, RING_STEP = 0.012, 0.005
ROBOT_BASE = re.compile(r"^(assembler|deliverer)(\d+)/base$")


class GeomSink:
    """Appends geoms to a scene; silently stops at the scene's capacity."""

    def __init__(self, scene: mujoco.MjvScene):
        self.scene = scene

    def add(self, kind: int, size, pos, mat, colour) -> mujoco.MjvGeom | None:
        scn = self.scene
        if scn.ngeom >= scn.maxgeom:
            return None
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(g, int(kind), np.asarray(size, dtype=float),
                            np.asarray(pos, dtype=float),
                            np.asarray(mat, dtype=float).reshape(9),
                            np.asarray(colour, dtype=np.float32))
        g.category = int(mujoco.mjtCatBit.mjCAT_DECOR)
        scn.ngeom += 1
        return g

    def connector(self, kind: int, width: float, a, b, colour) -> None:
        g = self.add(kind, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], EYE, colour)
        if g is not None:
            mujoco.mjv_connector(g, int(kind), float(width), np.asarray(a, dtype=float),
                                 np.asarray(b, dtype=float))

    def triangle(self, p0, p1, p2, colour) -> None:
        """A filled triangle: MuJoCo's triangle spans the geom's (sheared) x and y columns."""
        p0 = np.asarray(p0, dtype=float)
        mat = np.column_stack([np.asarray(p1) - p0, np.asarray(p2) - p0, [0.0, 0.0, 1.0]])
        self.add(G.mjGEOM_TRIANGLE, [1.0, 1.0, 1.0], p0, mat, colour)


@dataclass(frozen=True)
class RobotMark:
    kind: str
    index: int
    column: int
    """Column in robot_states (assemblers first)."""
    body_id: int
    height: float
    """Marker height above the ground (m): just over the robot's tallest geom at the start."""


def robot_marks(model: mujoco.MjModel, data: mujoco.MjData) -> list[RobotMark]:
    """Every robot of a composed scene, found by body name (``assembler<i>/base`` ...)."""
    found: dict[str, list[tuple[int, int]]] = {"assembler": [], "deliverer": []}
    for b in range(model.nbody):
        m = ROBOT_BASE.match(model.body(b).name)
        if m:
            found[m.group(1)].append((int(m.group(2)), b))
    marks = []
    n_a = len(found["assembler"])
    for kind in ("assembler", "deliverer"):
        for k, (i, b) in enumerate(sorted(found[kind])):
            sub = [g for g in range(model.ngeom) if _under(model, int(model.geom_bodyid[g]), b)]
            top = max((data.geom_xpos[g][2] + model.geom_rbound[g] for g in sub), default=1.0)
            column = k if kind == "assembler" else n_a + k
            marks.append(RobotMark(kind, i, column, b, float(top) + 0.12))
    return marks


def _under(model: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = int(model.body_parentid[body])
    return False


def draw_regions(sink: GeomSink, cells: list[np.ndarray], centres: np.ndarray,
                 alpha: float = 0.22) -> None:
    for i, poly in enumerate(cells):
        if len(poly) < 3:
            continue
        pts = np.column_stack([poly, np.full(len(poly), REGION_Z)])
        c = pts.mean(axis=0)
        colour = region_rgba(i, alpha)
        for k in range(len(pts)):
            sink.triangle(c, pts[k], pts[(k + 1) % len(pts)], colour)
        line = (0.12, 0.12, 0.12, 0.9)
        for k in range(len(pts)):
            a, b = pts[k].copy(), pts[(k + 1) % len(pts)].copy()
            a[2] = b[2] = LINE_Z
            sink.connector(G.mjGEOM_LINE, 2.0, a, b, line)
    for i, p in enumerate(np.asarray(centres)[:, :2]):
        if len(cells[i]) < 3:  # (no region: a failed robot's centre is no one's)
            continue
        sink.add(G.mjGEOM_CYLINDER, [0.08, 0.004, 0.0], [p[0], p[1], 0.01], EYE,
                 region_rgba(i, 0.95))


def draw_robots(sink: GeomSink, data: mujoco.MjData, marks: list[RobotMark],
                codes: np.ndarray | None) -> None:
    """State colour as a ring on the ground around each robot (visible from any camera
    above the ground) and as a small marker over it; assemblers also get an inner ring in
    their region's colour. Assemblers round, deliverers square, as in the 2D pictures."""
    for mk in marks:
        x, y = data.xpos[mk.body_id][:2]
        code = -1 if codes is None else int(codes[mk.column])
        colour = rgba(state_colour(mk.kind, code)) if code >= 0 or code == FAILED_CODE \
            else (0.6, 0.6, 0.6, 1.0)
        top = [x, y, mk.height]
        z = RING_Z + RING_STEP * mk.column  # robots' rings overlap without z-fighting
        if mk.kind == "assembler":
            sink.add(G.mjGEOM_CYLINDER, [0.52, 0.001, 0.0], [x, y, z], EYE, colour)
            sink.add(G.mjGEOM_CYLINDER, [0.41, 0.001, 0.0], [x, y, z + 0.002], EYE,
                     region_rgba(mk.index, 1.0))
            sink.add(G.mjGEOM_SPHERE, [0.09, 0.0, 0.0], top, EYE, colour)
        else:
            sink.add(G.mjGEOM_BOX, [0.42, 0.42, 0.001], [x, y, z], EYE, colour)
            sink.add(G.mjGEOM_BOX, [0.08, 0.08, 0.08], top, EYE, colour)


@dataclass(frozen=True, eq=False)
class PartLayout:
    """Part bodies of the model in ledger order (part k = the part made for slot k)."""

    body: np.ndarray
    geom: np.ndarray
    is_link: np.ndarray
    type_id: np.ndarray
    half: np.ndarray
    """Half length of part k's link cylinder (m), 0 for hubs (part k < slots: slot k's)."""
    slot_pos: np.ndarray
    slot_axis: np.ndarray
    """Designed centre and axis (unit x of the designed frame) of slot k."""
    slot_type: np.ndarray
    """Slot k's part type, as `type_id` numbers them (part k for k < slots is slot k's)."""


def spares_in(model: mujoco.MjModel, truss: Truss) -> int:
    """How many spares of each type the scene's depot holds (bodies ``spare_<type>_<n>``)."""
    first = part_specs(truss, 1)[-len(truss.part_types)].name  # spare 0 of the first type
    n = 0
    while mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, first[:-3] + f"{n:03d}") >= 0:
        n += 1
    return n


def part_layout(model: mujoco.MjModel, truss: Truss) -> PartLayout | None:
    """Parts found by name (``connector_000``, ``link_<type>_000``..., then the spares);
    None if any is missing."""
    specs = part_specs(truss, spares_in(model, truss))
    types = sorted({s.part_type for s in specs})
    body, geom = [], []
    for s in specs:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, s.name)
        suffix = "_tube" if s.is_link else "_ball"
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, s.name + suffix)
        if b < 0 or g < 0:
            return None
        body.append(b)
        geom.append(g)
    poses = [designed_pose(truss, slot) for slot in truss.slots]
    slots = specs[: len(truss.slots)]  # (slot k's own part: its type, its length)
    return PartLayout(
        body=np.array(body), geom=np.array(geom),
        is_link=np.array([s.is_link for s in specs]),
        type_id=np.array([types.index(s.part_type) for s in specs]),
        half=np.array([s.length / 2 - s.radius if s.is_link else 0.0 for s in specs]),
        slot_pos=np.array([p.pos for p in poses]),
        slot_axis=np.array([p.axis(0) for p in poses]),
        slot_type=np.array([types.index(s.part_type) for s in slots]))


def built_slots(layout: PartLayout, data: mujoco.MjData) -> np.ndarray:
    """Which slots hold a part of their type at their designed pose now."""
    pos = data.xpos[layout.body]
    axis = data.xmat[layout.body].reshape(-1, 3, 3)[:, :, 0]
    built = np.zeros(len(layout.slot_pos), dtype=bool)
    for t in np.unique(layout.slot_type):
        idx = np.flatnonzero(layout.type_id == t)  # parts of that type ...
        at = np.flatnonzero(layout.slot_type == t)  # ... and its slots
        d = np.linalg.norm(pos[idx][:, None, :] - layout.slot_pos[at][None, :, :], axis=2)
        ok = d < BUILT_DISTANCE
        if layout.is_link[idx[0]]:
            ok &= np.abs(axis[idx] @ layout.slot_axis[at].T) > BUILT_COS
        built[at] = ok.any(axis=0)
    return built


def draw_ghosts(sink: GeomSink, layout: PartLayout, built: np.ndarray,
                line_width: float = 1.5) -> None:
    """Links as translucent lines, hubs as translucent spheres: translucent capsules looked
    the same but cost about 40 ms per 640x480 frame on llvmpipe for 200 links."""
    for k in np.flatnonzero(~built):
        p = layout.slot_pos[k]
        if layout.is_link[k]:  # (part k is slot k's own, of the slot's type)
            h = layout.half[k] * layout.slot_axis[k]
            sink.connector(G.mjGEOM_LINE, line_width, p - h, p + h, GHOST_LINE_RGBA)
        else:
            sink.add(G.mjGEOM_SPHERE, [1.3 * HUB_RADIUS, 0.0, 0.0], p, EYE, GHOST_RGBA)


def draw_carried(sink: GeomSink, layout: PartLayout, data: mujoco.MjData,
                 status: np.ndarray | None) -> None:
    if status is None:
        return
    for k in np.flatnonzero((status == 1) | (status == 2)):
        colour = CARRIED_RGBA if status[k] == 1 else HELD_RGBA
        g = layout.geom[k]
        p = data.geom_xpos[g]
        if layout.is_link[k]:
            h = layout.half[k] * data.geom_xmat[g].reshape(3, 3)[:, 2]
            sink.connector(G.mjGEOM_CAPSULE, 3.0 * LINK_RADIUS, p - h, p + h, colour)
        else:
            sink.add(G.mjGEOM_SPHERE, [2.0 * HUB_RADIUS, 0.0, 0.0], p, EYE, colour)


def draw_removals(sink: GeomSink, layout: PartLayout, data: mujoco.MjData, to_remove: np.ndarray,
                  built: np.ndarray, released: list[int]) -> None:
    """A reconfiguration: a halo in the removal colour around each part still standing in a
    slot to empty, and a mark at each weld a removal has just released (`released`: slots
    emptied in the last RELEASED_SHOW seconds)."""
    for k in np.flatnonzero(to_remove & built):
        p = layout.slot_pos[k]
        if layout.is_link[k]:
            h = layout.half[k] * layout.slot_axis[k]
            sink.connector(G.mjGEOM_CAPSULE, 3.0 * LINK_RADIUS, p - h, p + h, REMOVE_RGBA)
        else:
            sink.add(G.mjGEOM_SPHERE, [2.0 * HUB_RADIUS, 0.0, 0.0], p, EYE, REMOVE_RGBA)
    for k in released:
        p = layout.slot_pos[k]
        ends = ([p - layout.half[k] * layout.slot_axis[k], p + layout.half[k] * layout.slot_axis[k]]
                if layout.is_link[k] else [p])
        for q in ends:
            sink.add(G.mjGEOM_SPHERE, [0.8 * HUB_RADIUS, 0.0, 0.0], q, EYE, RELEASED_RGBA)
