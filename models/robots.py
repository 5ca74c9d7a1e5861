"""MuJoCo robot models: the assembler (mobile manipulator) and the deliverer (part carrier).

The MJCF lives in ``trussim.assets/robots/<kind>/<kind>.xml`` (``scene.xml`` beside it adds a
ground plane and loads alone). This module loads those files as ``MjSpec`` objects, names
the elements the world and the controllers need, and composes several robots into one model
with ``MjSpec.attach`` under the prefixes ``assembler0/``, ``deliverer0/``, ...

Collision bit scheme (``contype`` = the geom's own category, ``conaffinity`` = the categories
it touches; MuJoCo makes contact when ``ct_a & ca_b or ct_b & ca_a``):

====  =====  ==================================  =========  ==============
bit   value  category                            contype    conaffinity
====  =====  ==================================  =========  ==============
0     1      robot chassis (base, mast, cradle)  1          7 (1|2|4)
1     2      ground (and other static world)     2          13 (1|4|8)
2     4      parts (links, connectors)           4          11 (1|2|8)
3     8      robot arm (lift, links, hand)       8          6 (2|4)
====  =====  ==================================  =========  ==============

So a robot never touches itself (no arm-arm and no arm-chassis contact), robots touch each
other chassis against chassis, and everything touches the ground and the parts. The
assembler's arm bodies are also ``<exclude>``-d from its own base, so ``ARM_CONAFFINITY |
BIT_ROBOT`` (settable at runtime in ``model.geom_conaffinity``) adds arm-vs-other-robot-chassis
contact without self-contact; arms of different robots never touch each other. Parts do not
touch parts with the suggested values; OR ``BIT_PARTS`` into a part's conaffinity to allow it.
Decorative robot geoms (wheels, markers) have contype = conaffinity = 0, group 2, no mass.

Base joints are world-frame: in a composed model ``base_x``/``base_y`` qpos is the world x/y
of the base centre and ``base_yaw`` its world heading, whatever the spawn pose (the spawn pose
is the joints' ``ref``, so ``mj_resetData`` puts every robot at its spawn pose).
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TypeVar

import mujoco
import numpy as np

from trussim.errors import SceneError

BIT_ROBOT = 1
BIT_GROUND = 2
BIT_PARTS = 4
BIT_ARM = 8

CHASSIS_CONTYPE, CHASSIS_CONAFFINITY = BIT_ROBOT, BIT_ROBOT | BIT_GROUND | BIT_PARTS
ARM_CONTYPE, ARM_CONAFFINITY = BIT_ARM, BIT_GROUND | BIT_PARTS
GROUND_CONTYPE, GROUND_CONAFFINITY = BIT_GROUND, BIT_ROBOT | BIT_PARTS | BIT_ARM
PART_CONTYPE, PART_CONAFFINITY = BIT_PARTS, BIT_ROBOT | BIT_GROUND | BIT_ARM

TIMESTEP = 0.004
"""Physics step (s): every actuator keeps omega * dt <= 0.55 (armature on every arm joint), so 4 ms
is stable; it halves the cost of a simulated second against 2 ms."""
BASE_RADIUS = 0.3
"""Chassis radius of both robots (m); a base keeps this clearance from obstacles."""

_NAME = {"name": True}
_N = TypeVar("_N", "AssemblerNames", "DelivererNames")


def _name(default: str) -> str:
    return field(default=default, metadata=_NAME)


def _names(*default: str) -> tuple[str, ...]:
    return field(default=tuple(default), metadata=_NAME)


def _with_prefix(obj: _N, prefix: str) -> _N:
    """Copy of a names dataclass with ``prefix`` put in front of every element name."""
    if obj.prefix:
        raise SceneError(f"names already carry the prefix {obj.prefix!r}")
    changes: dict[str, object] = {"prefix": prefix}
    for f in dataclasses.fields(obj):
        if f.metadata.get("name"):
            value = getattr(obj, f.name)
            if isinstance(value, tuple):
                changes[f.name] = tuple(prefix + v for v in value)
            else:
                changes[f.name] = prefix + value
    return dataclasses.replace(obj, **changes)


@dataclass(frozen=True)
class AssemblerNames:
    """Element names and limits of one assembler (unprefixed unless ``prefix`` is set).

    ``grasp_site`` frame (child of body ``hand_body``): z = approach direction (out of the
    palm), x = axis along which a grasped round link lies, y = finger closing axis. A grasped
    part's centre sits at the site. At qpos = 0 the arm points forward (+x of the robot),
    horizontal; positive pitch joints turn it down.
    """

    prefix: str = ""
    base_body: str = _name("base")
    lift_body: str = _name("lift_carriage")
    hand_body: str = _name("hand")
    bodies: tuple[str, ...] = _names(
        "base",
        "lift_carriage",
        "shoulder_link",
        "upper_arm",
        "forearm",
        "wrist",
        "hand",
        "finger_left",
        "finger_right",
    )
    base_joints: tuple[str, ...] = _names("base_x", "base_y", "base_yaw")
    arm_joints: tuple[str, ...] = _names(
        "lift", "shoulder_yaw", "shoulder_pitch", "elbow", "wrist_pitch", "wrist_roll"
    )
    finger_joints: tuple[str, ...] = _names("finger_left", "finger_right")
    base_actuators: tuple[str, ...] = _names("base_x_vel", "base_y_vel", "base_yaw_vel")
    arm_actuators: tuple[str, ...] = _names(
        "lift_pos",
        "shoulder_yaw_pos",
        "shoulder_pitch_pos",
        "elbow_pos",
        "wrist_pitch_pos",
        "wrist_roll_pos",
    )
    gripper_actuator: str = _name("gripper")
    gripper_tendon: str = _name("gripper_split")
    finger_coupling: str = _name("finger_coupling")
    grasp_site: str = _name("grasp_site")
    base_site: str = _name("base_site")
    home_key: str = _name("home")

    home_arm_qpos: tuple[float, ...] = (0.3, 0.0, -1.35, 2.5, 0.42, 0.0)
    """Home of ``arm_joints`` (lift m, then rad): arm folded up, gripper pointing down."""
    home_gripper: float = 0.03
    gripper_open: float = 0.04
    """Gripper ctrl = opening of each finger (m); 0 closed, 0.04 open (8 cm gap)."""
    max_base_speed: float = 1.0
    """Top base speed (m/s) along world x and y (the velocity actuators' ctrl range)."""
    max_base_yaw_rate: float = 1.5
    max_ee_speed: float = 0.5
    """Top grasp-site speed (m/s) relative to the base that controllers may command."""
    max_arm_joint_speed: tuple[float, ...] = (0.3, 1.0, 1.0, 1.2, 2.0, 2.0)
    """Commanded speed limits of ``arm_joints`` (m/s for the lift, rad/s for the rest)."""
    reach: float = 1.10
    """Distance from the shoulder axes to grasp_site with the arm stretched (m)."""
    shoulder_offset: tuple[float, float, float] = (0.295, 0.0, 0.42)
    """Shoulder (yaw/pitch axes crossing) in the base frame at lift = 0 (m)."""
    lift_range: tuple[float, float] = (0.0, 1.4)

    @property
    def joints(self) -> tuple[str, ...]:
        """Base joints, arm joints, then finger joints (qpos order inside the robot)."""
        return self.base_joints + self.arm_joints + self.finger_joints

    @property
    def actuators(self) -> tuple[str, ...]:
        return (*self.base_actuators, *self.arm_actuators, self.gripper_actuator)

    def with_prefix(self, prefix: str) -> AssemblerNames:
        return _with_prefix(self, prefix)


@dataclass(frozen=True)
class DelivererNames:
    """Element names and limits of one deliverer (unprefixed unless ``prefix`` is set).

    ``carry_site`` frame (child of body ``cradle_body``), 0.68 m above the ground on the base
    axis: x = axis a carried link lies along (robot forward), z = up. A carried part's centre
    is held at the site; nothing of the cradle touches a link of radius <= 2.5 cm there.
    """

    prefix: str = ""
    base_body: str = _name("base")
    cradle_body: str = _name("cradle")
    bodies: tuple[str, ...] = _names("base", "cradle")
    base_joints: tuple[str, ...] = _names("base_x", "base_y", "base_yaw")
    base_actuators: tuple[str, ...] = _names("base_x_vel", "base_y_vel", "base_yaw_vel")
    carry_site: str = _name("carry_site")
    base_site: str = _name("base_site")
    home_key: str = _name("home")

    carry_height: float = 0.68
    max_base_speed: float = 2.0  # m/s, as fast warehouse bases drive
    max_base_yaw_rate: float = 2.5

    @property
    def joints(self) -> tuple[str, ...]:
        return self.base_joints

    @property
    def actuators(self) -> tuple[str, ...]:
        return self.base_actuators

    def with_prefix(self, prefix: str) -> DelivererNames:
        return _with_prefix(self, prefix)


ASSEMBLER = AssemblerNames()
DELIVERER = DelivererNames()


@dataclass(frozen=True)
class RobotsNames:
    """Prefixed names of every robot in a composed model, plus the composed keyframe."""

    assemblers: tuple[AssemblerNames, ...]
    deliverers: tuple[DelivererNames, ...]
    spawn_poses: tuple[tuple[float, float, float], ...]
    """(x, y, yaw) per robot, assemblers first, then deliverers."""
    home_key: str = "home"

    @property
    def all_names(self) -> tuple[AssemblerNames | DelivererNames, ...]:
        return (*self.assemblers, *self.deliverers)


def _robot_xml(kind: str, file: str) -> str:
    resource = importlib.resources.files("trussim.assets") / "robots" / kind / file
    return resource.read_text(encoding="utf-8")


def assembler_spec() -> mujoco.MjSpec:
    """A fresh spec of one assembler (no ground, no options), from the package assets."""
    return mujoco.MjSpec.from_string(_robot_xml("assembler", "assembler.xml"))


def deliverer_spec() -> mujoco.MjSpec:
    """A fresh spec of one deliverer (no ground, no options), from the package assets."""
    return mujoco.MjSpec.from_string(_robot_xml("deliverer", "deliverer.xml"))


def default_spawn_poses(
    n_assemblers: int, n_deliverers: int
) -> tuple[tuple[float, float, float], ...]:
    """Robots in two rows south of the build site (y < 0), 1.2 m apart, facing +y."""
    poses = [(1.2 * i, -1.5, math.pi / 2) for i in range(n_assemblers)]
    poses += [(1.2 * i, -3.0, math.pi / 2) for i in range(n_deliverers)]
    return tuple(poses)


def _check_poses(poses: Sequence[tuple[float, float, float]], expected: int) -> None:
    if len(poses) != expected:
        raise SceneError(f"got {len(poses)} spawn poses for {expected} robots")
    if any(len(p) != 3 for p in poses):
        raise SceneError(f"spawn poses are (x, y, yaw) triples, got {poses}")
    xy = np.array([(p[0], p[1]) for p in poses], dtype=float).reshape(-1, 2)
    for i in range(len(xy)):
        for j in range(i + 1, len(xy)):
            if np.linalg.norm(xy[i] - xy[j]) < 2 * BASE_RADIUS:
                raise SceneError(f"spawn poses {i} and {j} overlap: {poses[i]} {poses[j]}")


def _place_base(
    spec: mujoco.MjSpec,
    names: AssemblerNames | DelivererNames,
    pose: tuple[float, float, float],
) -> None:
    """Spawn an attached robot at ``pose`` while keeping its base joints world-frame.

    The base body is put at the pose and each base joint's ``ref`` is set to the pose, so
    qpos == world coordinates; the slide axes are counter-rotated by the spawn yaw because
    MuJoCo applies them in the body frame before the yaw hinge.
    """
    x, y, yaw = (float(v) for v in pose)
    c, s = math.cos(yaw), math.sin(yaw)
    body = spec.body(names.base_body)
    body.pos = [x, y, 0.0]
    body.quat = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    jx, jy, jyaw = (spec.joint(n) for n in names.base_joints)
    jx.ref, jx.axis = x, [c, -s, 0.0]
    jy.ref, jy.axis = y, [s, c, 0.0]
    jyaw.ref = yaw


def attach_robots(
    parent: mujoco.MjSpec,
    n_assemblers: int,
    n_deliverers: int,
    positions: Sequence[tuple[float, float, float]] | None = None,
) -> RobotsNames:
    """Attach robots to ``parent``'s world body under ``assembler<i>/`` and ``deliverer<i>/``.

    ``positions`` are spawn poses (x, y, yaw), assemblers first, then deliverers. The robots'
    own keyframes are dropped (they would be partial in the composed model); call
    :func:`add_home_key` once every element of the world is in the spec.
    """
    if n_assemblers < 0 or n_deliverers < 0:
        raise SceneError("robot counts must be >= 0")
    if positions is None:
        positions = default_spawn_poses(n_assemblers, n_deliverers)
    poses = tuple(tuple(float(v) for v in p) for p in positions)
    _check_poses(poses, n_assemblers + n_deliverers)
    assemblers: list[AssemblerNames] = []
    deliverers: list[DelivererNames] = []
    for i in range(n_assemblers + n_deliverers):
        is_assembler = i < n_assemblers
        child = assembler_spec() if is_assembler else deliverer_spec()
        for key in list(child.keys):
            child.delete(key)
        if is_assembler:
            names = ASSEMBLER.with_prefix(f"assembler{i}/")
        else:
            names = DELIVERER.with_prefix(f"deliverer{i - n_assemblers}/")
        if parent.body(names.base_body) is not None:
            raise SceneError(f"the parent spec already holds a robot named {names.prefix!r}")
        parent.attach(child, prefix=names.prefix, frame=parent.worldbody.add_frame())
        _place_base(parent, names, poses[i])
        if isinstance(names, AssemblerNames):
            assemblers.append(names)
        else:
            deliverers.append(names)
    return RobotsNames(tuple(assemblers), tuple(deliverers), poses)


def home_qpos_ctrl(model: mujoco.MjModel, names: RobotsNames) -> tuple[np.ndarray, np.ndarray]:
    """qpos and ctrl with every robot at its spawn pose and in its home posture.

    Elements that are not robots keep ``model.qpos0`` and zero control.
    """
    qpos = model.qpos0.copy()
    ctrl = np.zeros(model.nu)
    for robot in names.assemblers:
        for joint, value in zip(robot.arm_joints, robot.home_arm_qpos, strict=True):
            qpos[model.jnt_qposadr[model.joint(joint).id]] = value
        for actuator, value in zip(robot.arm_actuators, robot.home_arm_qpos, strict=True):
            ctrl[model.actuator(actuator).id] = value
        for joint in robot.finger_joints:
            qpos[model.jnt_qposadr[model.joint(joint).id]] = robot.home_gripper
        ctrl[model.actuator(robot.gripper_actuator).id] = robot.home_gripper
    return qpos, ctrl


def add_home_key(spec: mujoco.MjSpec, names: RobotsNames) -> mujoco.MjModel:
    """Compile ``spec``, add a keyframe ``names.home_key`` from :func:`home_qpos_ctrl`.

    Returns the model compiled with the key (a key needs full-length qpos, hence the
    compile before adding it).
    """
    model = spec.compile()
    qpos, ctrl = home_qpos_ctrl(model, names)
    spec.add_key(name=names.home_key, qpos=qpos.tolist(), ctrl=ctrl.tolist())
    return spec.compile()


def robots_only_spec(
    n_assemblers: int,
    n_deliverers: int,
    positions: Sequence[tuple[float, float, float]] | None = None,
) -> tuple[mujoco.MjSpec, RobotsNames]:
    """A spec with a ground plane, a light and the robots (no parts), scene options set."""
    spec = mujoco.MjSpec()
    spec.modelname = "robots"
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.worldbody.add_light(
        name="sun", pos=[0, 0, 5], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    )
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0, 0, 0.05],
        contype=GROUND_CONTYPE,
        conaffinity=GROUND_CONAFFINITY,
    )
    names = attach_robots(spec, n_assemblers, n_deliverers, positions)
    return spec, names


def robots_only_model(
    n_assemblers: int,
    n_deliverers: int,
    positions: Sequence[tuple[float, float, float]] | None = None,
) -> tuple[mujoco.MjModel, RobotsNames]:
    """Compile ground + robots with a ``home`` keyframe (used by the IK and by tests)."""
    spec, names = robots_only_spec(n_assemblers, n_deliverers, positions)
    return add_home_key(spec, names), names
