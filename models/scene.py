"""The physics scene of the construction site: ground, depot, parts, robots, weld pool.

:func:`build_scene` composes everything programmatically with ``MjSpec``: a floor, lights, the
cameras ``overview`` (whole site) and ``top`` (straight down), the depot of
:mod:`trussim.models.parts` with every part resting at its dispenser, the robots of
:mod:`trussim.models.robots` (prefixes ``assembler<i>/``, ``deliverer<i>/``), the weld pool
and the ``home`` keyframe. Every element is named. Nothing here runs a controller.

The floor plane is in a static body ``ground``; the depot's geoms belong to the world body.
Physics options: dt 4 ms, Newton solver, implicitfast, body sleeping on. Parts and the depot
may sleep (parts settle asleep in the depot within about a second); robot trees are set to
``sleep="never"`` (they carry actuators and would never sleep anyway).

Collision matrix (bits of :mod:`trussim.models.robots`; part-part and arm-arm are off)::

                    chassis  arm   ground/depot  part
    robot chassis     yes    no*       yes        yes
    robot arm         no*    no        yes        yes
    ground, depot     yes    yes       --         yes
    part              yes    yes       yes        no

``*`` a robot's arm never touches its own chassis (``<exclude>`` pairs) nor another robot's
chassis unless ``BIT_ROBOT`` is OR-ed into the arm's conaffinity at runtime. Parts never touch
each other: welded links and hubs meet at the hub surface and are held by welds, and parts
passing each other in the air do not jam. OR ``BIT_PARTS`` into a part's
``geom_conaffinity`` to let it touch other parts.

Weld scheme (all ``active="false"``, stiff: solref 0.008 1, solimp 0.9999 0.9999; generic:
``eq_obj1id``, ``eq_obj2id`` and ``eq_data`` are repointed at runtime by
:class:`trussim.envs.welds.WeldPool`):

* ``weld_<part>`` (one per part, :attr:`WeldIndex.parts`): holds a placed part in the
  structure; body2 is the part, body1 the world or a neighbour part;
* ``weld_assembler<i>_hand`` (body1 the hand) and ``weld_deliverer<i>_cradle`` (body1 the
  cradle): the part a robot holds, as body2;
* ``weld_spare_<k>`` (as many as there are edges, :attr:`WeldIndex.spares`): free for a second
  weld per link or anything else.

Measured on a-bridge-3d with every part at its designed pose (4 + 4 robots, 2 s): every part
welded to the world holds to 0.001 mm and sleeps (about 6k steps/s); part-to-part welds must
close the loops (each link welded to both hubs, grounded hubs to the world: 360 welds, about
2.3k steps/s asleep, most of it MuJoCo's ``mj_wakeEquality`` walking the sleeping structure's
cycle for every weld). Placed one by one in a real build's order, the half-built bridge leaned
53 mm with the compiler's ``body_invweight0`` and holds to 0.05 mm with
:func:`stiffen_part_welds`.

Compile-time targets (world or a part) are placeholders: read obj ids from the model.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import mujoco
import numpy as np

from trussim.errors import SceneError
from trussim.models.parts import (
    FRONT_GAP,
    STAGING_DISTANCE,
    STRUCTURE_Z_OFFSET,
    DepotLayout,
    Pose,
    add_depot,
    add_hub_mesh,
    add_part,
    depot_layout,
    designed_pose,
    mat_to_quat,
    part_rgba,
    part_specs,
)
from trussim.models.robots import (
    GROUND_CONAFFINITY,
    GROUND_CONTYPE,
    TIMESTEP,
    AssemblerNames,
    DelivererNames,
    RobotsNames,
    add_home_key,
    attach_robots,
)
from trussim.models.truss import Truss

WELD_SOLREF = (0.008, 1.0)  # the stiffest MuJoCo allows at dt 4 ms (2 * timestep)
WELD_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)
"""Impedance 0.9999 throughout: with 0.99 0.999 0.001 a 0.5 m horizontal link cantilevered
from a world-welded hub sags 1.6 mm (3.1 mm at 45 degrees, 2 mm in the loop-welded bridge);
with 0.9999 it is 0.11 mm (0.18 mm, 0.04 mm). The time constant is the 2 * dt minimum."""
PART_WELD_INVWEIGHT_ROT = 10.0
"""Rotational ``body_invweight0`` of every part, 1/(kg m^2): see :func:`stiffen_part_welds`."""
ROBOT_SPACING = 1.0
MIN_ROBOT_SPACING = 0.62
"""Closest the assembler row may stand (m): two base radii (0.3 m) and 2 cm between."""
ASSEMBLER_STANDOFF = 0.7
"""Default assembler row: this far in front (-y) of the structure (m)."""

Pose2D = tuple[float, float, float]


def assembler_spacing(truss: Truss, n: int) -> float:
    """The assembler row's spacing: 1 m, or closer where a 1 m row would stand its end
    robots so far out that no point of Q is nearer to them than to their neighbours (an empty
    region, where Eq. 7 has no gradient to follow). Robot 0's region ends at its bisector with
    robot 1, (n - 2) / 2 spacings from the row's middle, which is Q's; a row that cannot give
    every robot a region with its bases clear of each other is refused."""
    from trussim.models.density import target_density

    site = target_density(truss, 2).site
    width = float(site.upper[0] - site.lower[0])
    if n <= 2 or (n - 2) * ROBOT_SPACING < width:
        return ROBOT_SPACING
    spacing = width / (n - 1)
    if spacing < MIN_ROBOT_SPACING:
        raise SceneError(f"{n} assemblers do not fit in a row beside {truss.name!r}: its site "
                         f"is {width:.2f} m wide and their bases need {MIN_ROBOT_SPACING:g} m "
                         f"each; at most {int(width / MIN_ROBOT_SPACING) + 1} assemblers")
    return spacing


@dataclass(frozen=True)
class SpawnPoses:
    """Base poses (x, y, yaw) of the robots at reset; base joints are world-frame."""

    assemblers: tuple[Pose2D, ...]
    deliverers: tuple[Pose2D, ...]

    @classmethod
    def default(cls, truss: Truss, n_assemblers: int, n_deliverers: int) -> SpawnPoses:
        """Assemblers in a row in front of the structure, facing it; deliverers on the
        staging line of the depot's first face, facing the depot; 1 m apart, centred on the
        structure."""
        cx = float((truss.nodes[:, 0].min() + truss.nodes[:, 0].max()) / 2.0)
        y_min = float(truss.nodes[:, 1].min())
        y_asm = y_min - ASSEMBLER_STANDOFF
        y_dlv = y_min - FRONT_GAP + STAGING_DISTANCE

        def row(n: int, y: float, yaw: float, spacing: float) -> tuple[Pose2D, ...]:
            return tuple((cx + (i - (n - 1) / 2.0) * spacing, y, yaw) for i in range(n))

        return cls(row(n_assemblers, y_asm, math.pi / 2, assembler_spacing(truss, n_assemblers)),
                   row(n_deliverers, y_dlv, -math.pi / 2, ROBOT_SPACING))


@dataclass(frozen=True)
class PartIndex:
    """Ids of one part in the compiled model."""

    name: str
    slot_key: str
    """The slot this part was made for (its dispenser's slot)."""
    part_type: str
    is_link: bool
    body_id: int
    geom_id: int
    grasp_site_id: int
    joint_id: int
    qpos_adr: int
    dof_adr: int
    weld_id: int
    """Its ``weld_<part>`` equality."""
    dispenser: int


@dataclass(frozen=True)
class RobotIndex:
    """Ids of one robot: joints in ``names.joints`` order, actuators in ``names.actuators``."""

    kind: str
    """``"assembler"`` or ``"deliverer"``."""
    index: int
    names: AssemblerNames | DelivererNames
    base_body_id: int
    holder_body_id: int
    """Hand (assembler) or cradle (deliverer): body1 of the robot's weld."""
    holder_site_id: int
    """``grasp_site`` or ``carry_site``."""
    joint_ids: tuple[int, ...]
    qpos_adr: tuple[int, ...]
    dof_adr: tuple[int, ...]
    actuator_ids: tuple[int, ...]
    weld_id: int

    @property
    def base_qpos_adr(self) -> tuple[int, int, int]:
        """qpos addresses of base_x, base_y, base_yaw (world x, y, heading)."""
        return self.qpos_adr[0], self.qpos_adr[1], self.qpos_adr[2]


@dataclass(frozen=True)
class WeldIndex:
    """Equality ids of the weld pool, by role (see the module docstring)."""

    parts: Mapping[str, int]
    """Slot key of the part's own slot -> its ``weld_<part>``."""
    hands: tuple[int, ...]
    cradles: tuple[int, ...]
    spares: tuple[int, ...]

    @property
    def all(self) -> tuple[int, ...]:
        return (*self.parts.values(), *self.hands, *self.cradles, *self.spares)


@dataclass(eq=False)
class Scene:
    """A compiled construction site and the ids controllers and the build loop need."""

    model: mujoco.MjModel
    spec: mujoco.MjSpec
    truss: Truss
    robots: RobotsNames
    parts: Mapping[str, PartIndex]
    """Slot key -> the part made for that slot (then the spares, by their SPARE_KEY)."""
    assemblers: tuple[RobotIndex, ...]
    deliverers: tuple[RobotIndex, ...]
    welds: WeldIndex
    depot: DepotLayout
    spawn: SpawnPoses
    home_key: int
    _designed: dict[str, Pose] = field(default_factory=dict, init=False, repr=False)

    def make_data(self) -> mujoco.MjData:
        """Fresh data reset to the home keyframe (robots at spawn, parts in the depot)."""
        data = mujoco.MjData(self.model)
        self.reset(data)
        return data

    def reset(self, data: mujoco.MjData) -> None:
        mujoco.mj_resetDataKeyframe(self.model, data, self.home_key)
        mujoco.mj_forward(self.model, data)

    def part_by_name(self, name: str) -> PartIndex:
        for part in self.parts.values():
            if part.name == name:
                return part
        raise SceneError(f"no part named {name!r}")

    def designed_pose(self, slot_key: str) -> Pose:
        """World pose a part must take in ``slot_key`` (structure raised by its z offset);
        computed once per slot (poses are immutable)."""
        pose = self._designed.get(slot_key)
        if pose is None:
            pose = designed_pose(self.truss, self.truss.slots[self.truss.slot_index(slot_key)])
            self._designed[slot_key] = pose
        return pose

    def part_pose(self, data: mujoco.MjData, slot_key: str) -> Pose:
        """Current pose of the part made for ``slot_key`` (after mj_forward/mj_kinematics)."""
        return Pose.of_body(data, self.parts[slot_key].body_id)

    @property
    def robot_indices(self) -> tuple[RobotIndex, ...]:
        return (*self.assemblers, *self.deliverers)

    def save(self, path: str | Path) -> Path:
        """Write the model as ``.mjb`` (exact, binary) or ``.xml`` (the spec, readable).

        A replay loads it with ``MjModel.from_binary_path`` / ``from_xml_path``. The ``.mjb``
        holds the model arrays as they are now (runtime weld edits included); save right
        after building and log weld changes separately for a faithful replay.
        """
        path = Path(path)
        if path.suffix == ".mjb":
            mujoco.mj_saveModel(self.model, str(path), None)
        elif path.suffix == ".xml":
            path.write_text(self.spec.to_xml(), encoding="utf-8")
        else:
            raise SceneError(f"{path}: save a scene as .mjb or .xml")
        return path


def _look_at(eye: Sequence[float], target: Sequence[float]) -> list[float]:
    """Quaternion of a camera at ``eye`` looking at ``target`` with world z up."""
    forward = np.asarray(target, dtype=float) - np.asarray(eye, dtype=float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return mat_to_quat(np.column_stack([right, up, -forward])).tolist()


def _site_box(truss: Truss, depot: DepotLayout) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners of everything built or stored (m)."""
    lo = truss.nodes.min(axis=0).copy()
    hi = truss.nodes.max(axis=0).copy()
    hi[2] += STRUCTURE_Z_OFFSET
    for spine in depot.spines:
        lo = np.minimum(lo, [spine.x_min, spine.y - 0.5, 0.0])
        hi = np.maximum(hi, [spine.x_max, spine.y + 0.5, 0.75])
    return lo, hi


def _add_world(spec: mujoco.MjSpec, truss: Truss, depot: DepotLayout) -> None:
    """Options, visuals, floor, lights and cameras."""
    opt = spec.option
    opt.timestep = TIMESTEP
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)

    lo, hi = _site_box(truss, depot)
    centre = (lo + hi) / 2.0
    extent = float(np.linalg.norm(hi - lo)) / 2.0
    spec.stat.center = centre.tolist()
    spec.stat.extent = extent
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.visual.global_.azimuth = 120.0
    spec.visual.global_.elevation = -25.0

    spec.add_texture(
        name="skybox",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.3, 0.5, 0.7],
        rgb2=[0.0, 0.0, 0.0],
        width=512,
        height=3072,
    )
    spec.add_texture(
        name="groundplane",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        mark=mujoco.mjtMark.mjMARK_EDGE,
        rgb1=[0.2, 0.3, 0.4],
        rgb2=[0.1, 0.2, 0.3],
        markrgb=[0.8, 0.8, 0.8],
        width=300,
        height=300,
    )
    material = spec.add_material(name="groundplane", texuniform=True, texrepeat=[5, 5])
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "groundplane"
    world = spec.worldbody
    # The plane lives in a static body of its own: in the world body it would make the world's
    # bounding-volume tree infinite, and every awake robot body would descend it each step
    # (the depot geoms there cost 25 us per step instead of about 1).
    ground = world.add_body(name="ground")
    ground.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 0.05],
        material="groundplane",
        contype=GROUND_CONTYPE,
        conaffinity=GROUND_CONAFFINITY,
    )
    world.add_light(
        name="sun",
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        pos=[centre[0], centre[1], 8.0],
        dir=[0.3, 0.4, -1.0],
        diffuse=[0.6, 0.6, 0.6],
        castshadow=False,
    )
    world.add_light(
        name="fill",
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        pos=[centre[0], centre[1], 8.0],
        dir=[-0.4, -0.2, -1.0],
        diffuse=[0.3, 0.3, 0.3],
        castshadow=False,
    )
    target = [centre[0], centre[1], 0.6]
    eye = [centre[0] + 0.6 * extent, centre[1] - 1.5 * extent, 0.9 * extent]
    world.add_camera(name="overview", pos=eye, quat=_look_at(eye, target), fovy=45.0)
    height = 1.25 * extent + 1.0
    world.add_camera(
        name="top", pos=[centre[0], centre[1], height], quat=[1.0, 0.0, 0.0, 0.0], fovy=60.0
    )


def _add_weld(spec: mujoco.MjSpec, name: str, body1: str, body2: str) -> None:
    spec.add_equality(
        name=name,
        type=mujoco.mjtEq.mjEQ_WELD,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        name1=body1,
        name2=body2,
        active=False,
        solref=list(WELD_SOLREF),
        solimp=list(WELD_SOLIMP),
    )


def build_scene(
    truss: Truss,
    n_assemblers: int,
    n_deliverers: int,
    spawn: SpawnPoses | None = None,
    *,
    n_spare_welds: int | None = None,
    spares: int = 0,
    standing: Mapping[str, Pose] | None = None,
) -> Scene:
    """Compose and compile the site of ``truss`` with the given robot teams.

    ``n_spare_welds`` defaults to the number of edges (one more weld per link); ``spares``
    extra parts of each type rest in the depot after the slots' own. ``standing``: slot key
    -> the pose its part starts at instead of its dispenser (a structure that stands at
    reset, to be reconfigured: its welds are the world's to make before the first step).
    """
    if n_assemblers < 0 or n_deliverers < 0 or spares < 0:
        raise SceneError("robot and spare counts must be >= 0")
    depot = depot_layout(truss, spares=spares)
    if spawn is None:
        spawn = SpawnPoses.default(truss, n_assemblers, n_deliverers)
    if len(spawn.assemblers) != n_assemblers or len(spawn.deliverers) != n_deliverers:
        raise SceneError(
            f"spawn has {len(spawn.assemblers)} assembler and {len(spawn.deliverers)} "
            f"deliverer poses for {n_assemblers} + {n_deliverers} robots"
        )
    spec = mujoco.MjSpec()
    spec.modelname = f"trussim_{truss.name}"
    _add_world(spec, truss, depot)
    add_depot(spec, depot)
    hub_mesh = add_hub_mesh(spec)
    specs = part_specs(truss, spares)
    standing = {} if standing is None else dict(standing)
    unknown = sorted(set(standing) - {s.key for s in truss.slots})
    if unknown:
        raise SceneError(f"standing parts for slots {truss.name!r} does not have: "
                         f"{', '.join(unknown[:5])}")
    for part, dispenser in zip(specs, depot.dispensers, strict=True):
        rest = standing.get(part.slot_key, dispenser.rest)
        add_part(spec.worldbody, part, rest, part_rgba(truss, part.part_type), hub_mesh)

    robots = attach_robots(spec, n_assemblers, n_deliverers, [*spawn.assemblers, *spawn.deliverers])
    for names in robots.all_names:
        spec.body(names.base_body).sleep = mujoco.mjtSleepPolicy.mjSLEEP_NEVER

    for part in specs:
        _add_weld(spec, f"weld_{part.name}", "world", part.name)
    for i, names in enumerate(robots.assemblers):
        _add_weld(spec, f"weld_assembler{i}_hand", names.hand_body, "world")
    for i, names in enumerate(robots.deliverers):
        _add_weld(spec, f"weld_deliverer{i}_cradle", names.cradle_body, "world")
    n_spare = len(truss.edges) if n_spare_welds is None else n_spare_welds
    if n_spare < 0:
        raise SceneError(f"n_spare_welds must be >= 0, got {n_spare}")
    for k in range(n_spare):
        _add_weld(spec, f"weld_spare_{k:03d}", "world", specs[k % len(specs)].name)

    model = add_home_key(spec, robots)
    stiffen_part_welds(model, [model.body(part.name).id for part in specs])
    return _index(model, spec, truss, robots, depot, spawn, n_spare, specs)


def stiffen_part_welds(model: mujoco.MjModel, part_bodies: Sequence[int]) -> None:
    """Give the parts the rotational ``body_invweight0`` of a 0.1 kg m^2 body.

    MuJoCo scales a constraint's softness by the mean inverse inertia of its bodies at qpos0
    (``body_invweight0``): the same solref and solimp make a weld on a 9e-5 kg m^2 hub, or on a
    thin link whose axial inertia is 4e-5 kg m^2, about a thousand times softer in rotation
    than in translation. A half-built a-bridge-3d then leans 5 cm under its own weight, a part
    placed at its designed pose is welded 5 cm from where its neighbours are, and the network
    goes unstable. With this value the same build holds to 0.05 mm. Only the constraint
    regularisation changes; the bodies' masses and inertias, hence the dynamics, do not. The
    compiled ``.mjb`` keeps it (``.xml`` does not: the compiler recomputes it).
    """
    for body in part_bodies:
        model.body_invweight0[body, 1] = PART_WELD_INVWEIGHT_ROT


def _robot_index(
    model: mujoco.MjModel, kind: str, i: int, names: AssemblerNames | DelivererNames
) -> RobotIndex:
    if isinstance(names, AssemblerNames):
        holder, site, weld = names.hand_body, names.grasp_site, f"weld_assembler{i}_hand"
    else:
        holder, site, weld = names.cradle_body, names.carry_site, f"weld_deliverer{i}_cradle"
    joints = tuple(model.joint(n).id for n in names.joints)
    return RobotIndex(
        kind=kind,
        index=i,
        names=names,
        base_body_id=model.body(names.base_body).id,
        holder_body_id=model.body(holder).id,
        holder_site_id=model.site(site).id,
        joint_ids=joints,
        qpos_adr=tuple(int(model.jnt_qposadr[j]) for j in joints),
        dof_adr=tuple(int(model.jnt_dofadr[j]) for j in joints),
        actuator_ids=tuple(model.actuator(n).id for n in names.actuators),
        weld_id=model.equality(weld).id,
    )


def _index(
    model: mujoco.MjModel,
    spec: mujoco.MjSpec,
    truss: Truss,
    robots: RobotsNames,
    depot: DepotLayout,
    spawn: SpawnPoses,
    n_spare: int,
    specs: tuple,
) -> Scene:
    parts: dict[str, PartIndex] = {}
    for part, dispenser in zip(specs, depot.dispensers, strict=True):
        joint = model.joint(f"{part.name}_free").id
        geom = f"{part.name}_tube" if part.is_link else f"{part.name}_ball"
        parts[part.slot_key] = PartIndex(
            name=part.name,
            slot_key=part.slot_key,
            part_type=part.part_type,
            is_link=part.is_link,
            body_id=model.body(part.name).id,
            geom_id=model.geom(geom).id,
            grasp_site_id=model.site(f"{part.name}_grasp").id,
            joint_id=joint,
            qpos_adr=int(model.jnt_qposadr[joint]),
            dof_adr=int(model.jnt_dofadr[joint]),
            weld_id=model.equality(f"weld_{part.name}").id,
            dispenser=dispenser.index,
        )
    assemblers = tuple(
        _robot_index(model, "assembler", i, n) for i, n in enumerate(robots.assemblers)
    )
    deliverers = tuple(
        _robot_index(model, "deliverer", i, n) for i, n in enumerate(robots.deliverers)
    )
    welds = WeldIndex(
        parts=MappingProxyType({k: p.weld_id for k, p in parts.items()}),
        hands=tuple(r.weld_id for r in assemblers),
        cradles=tuple(r.weld_id for r in deliverers),
        spares=tuple(model.equality(f"weld_spare_{k:03d}").id for k in range(n_spare)),
    )
    return Scene(
        model=model,
        spec=spec,
        truss=truss,
        robots=robots,
        parts=MappingProxyType(parts),
        assemblers=assemblers,
        deliverers=deliverers,
        welds=welds,
        depot=depot,
        spawn=spawn,
        home_key=model.key(robots.home_key).id,
    )
