"""Robot MJCF models: loading, naming, holding, base tracking, payload, composition."""

from __future__ import annotations

import importlib.resources
import itertools
import math

import mujoco
import numpy as np
import pytest

from trussim.errors import SceneError
from trussim.models.robots import (
    ARM_CONAFFINITY,
    ARM_CONTYPE,
    ASSEMBLER,
    BIT_ROBOT,
    CHASSIS_CONAFFINITY,
    CHASSIS_CONTYPE,
    DELIVERER,
    GROUND_CONAFFINITY,
    GROUND_CONTYPE,
    PART_CONAFFINITY,
    PART_CONTYPE,
    TIMESTEP,
    AssemblerNames,
    DelivererNames,
    assembler_spec,
    deliverer_spec,
    robots_only_model,
)

KINDS = {"assembler": ASSEMBLER, "deliverer": DELIVERER}
NAMED_OBJECTS = {
    "body": ("nbody", mujoco.mjtObj.mjOBJ_BODY),
    "joint": ("njnt", mujoco.mjtObj.mjOBJ_JOINT),
    "geom": ("ngeom", mujoco.mjtObj.mjOBJ_GEOM),
    "site": ("nsite", mujoco.mjtObj.mjOBJ_SITE),
    "actuator": ("nu", mujoco.mjtObj.mjOBJ_ACTUATOR),
    "tendon": ("ntendon", mujoco.mjtObj.mjOBJ_TENDON),
    "equality": ("neq", mujoco.mjtObj.mjOBJ_EQUALITY),
    "light": ("nlight", mujoco.mjtObj.mjOBJ_LIGHT),
    "key": ("nkey", mujoco.mjtObj.mjOBJ_KEY),
}


def scene_model(kind: str) -> mujoco.MjModel:
    """Load ``scene.xml`` from the installed package data, as a user would."""
    resource = importlib.resources.files("trussim.assets") / "robots" / kind / "scene.xml"
    with importlib.resources.as_file(resource) as path:
        return mujoco.MjModel.from_xml_path(str(path))


def warnings(data: mujoco.MjData) -> dict[str, int]:
    # Indexing data.warning by field name crashes mujoco 4.0.1; index by number.
    return {
        mujoco.mjtWarning(i).name: data.warning[i].number
        for i in range(len(data.warning))
        if data.warning[i].number
    }


def names_of(model: mujoco.MjModel, kind: str) -> list[str]:
    count, obj = NAMED_OBJECTS[kind]
    return [mujoco.mj_id2name(model, obj, i) for i in range(getattr(model, count))]


def reset_home(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    return data


def step(model: mujoco.MjModel, data: mujoco.MjData, seconds: float) -> None:
    mujoco.mj_step(model, data, nstep=round(seconds / model.opt.timestep))


@pytest.mark.parametrize("kind", KINDS)
def test_scene_loads_alone_and_steps_without_warnings(kind: str) -> None:
    model = scene_model(kind)
    assert model.opt.timestep == TIMESTEP
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    data = reset_home(model)
    step(model, data, 1.0)
    assert warnings(data) == {}
    assert np.all(np.isfinite(data.qpos))


@pytest.mark.parametrize("kind", KINDS)
def test_every_element_is_named(kind: str) -> None:
    model = scene_model(kind)
    for obj in NAMED_OBJECTS:
        names = names_of(model, obj)
        if obj == "body":
            names = names[1:]  # the world body
        assert all(names), f"unnamed {obj} in {kind}: {names}"
        assert len(set(names)) == len(names), f"duplicate {obj} names in {kind}"


@pytest.mark.parametrize("kind", KINDS)
def test_names_dataclass_matches_model(kind: str) -> None:
    model = scene_model(kind)
    names = KINDS[kind]
    for joint in names.joints:
        model.joint(joint)
    for actuator in names.actuators:
        model.actuator(actuator)
    for body in names.bodies:
        model.body(body)
    assert set(names.joints) == set(names_of(model, "joint"))
    assert set(names.actuators) == set(names_of(model, "actuator"))
    model.key(names.home_key)


def test_specs_compile_from_package_assets() -> None:
    assert assembler_spec().compile().nu == len(ASSEMBLER.actuators)
    assert deliverer_spec().compile().nu == len(DELIVERER.actuators)


def test_home_keyframe_matches_dataclass() -> None:
    model = scene_model("assembler")
    key = model.key(ASSEMBLER.home_key)
    for joint, value in zip(ASSEMBLER.arm_joints, ASSEMBLER.home_arm_qpos, strict=True):
        assert key.qpos[model.joint(joint).qposadr[0]] == pytest.approx(value)
    for actuator, value in zip(ASSEMBLER.arm_actuators, ASSEMBLER.home_arm_qpos, strict=True):
        assert key.ctrl[model.actuator(actuator).id] == pytest.approx(value)


@pytest.mark.parametrize("kind", KINDS)
def test_robot_holds_home_for_two_seconds(kind: str) -> None:
    model = scene_model(kind)
    data = reset_home(model)
    home = data.qpos.copy()
    step(model, data, 2.0)
    error = np.abs(data.qpos - home).max()
    assert error < 1e-3, f"{kind} left home by {error}"
    assert warnings(data) == {}


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("dof", [0, 1, 2])
def test_base_velocity_actuators_track(kind: str, dof: int) -> None:
    model = scene_model(kind)
    names: AssemblerNames | DelivererNames = KINDS[kind]
    data = reset_home(model)
    command = 1.0 if dof == 2 else 0.6
    actuator = model.actuator(names.base_actuators[dof]).id
    data.ctrl[actuator] = command
    dof_adr = model.joint(names.base_joints[dof]).dofadr[0]
    reached = None
    for i in range(round(1.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        if reached is None and data.qvel[dof_adr] >= 0.9 * command:
            reached = (i + 1) * model.opt.timestep
    print(f"{kind} {names.base_joints[dof]}: 90 % of {command} after {reached} s")
    assert reached is not None and reached <= 1.0
    assert data.qvel[dof_adr] == pytest.approx(command, rel=0.05)


def test_base_joints_are_world_frame_in_a_composed_model() -> None:
    model, names = robots_only_model(1, 1, [(1.0, -2.0, 0.7), (-1.0, -2.0, -2.0)])
    data = reset_home(model)
    for robot, (x, y, yaw) in zip(names.all_names, names.spawn_poses, strict=True):
        base = data.body(robot.base_body)
        np.testing.assert_allclose(base.xpos, [x, y, 0.0], atol=1e-12)
        assert math.atan2(base.xmat[3], base.xmat[0]) == pytest.approx(yaw)
    robot = names.assemblers[0]
    qadr = [model.joint(j).qposadr[0] for j in robot.base_joints]
    data.qpos[qadr] = [3.0, 1.0, 1.5]
    mujoco.mj_kinematics(model, data)
    np.testing.assert_allclose(data.body(robot.base_body).xpos, [3.0, 1.0, 0.0], atol=1e-12)
    heading = data.body(robot.base_body).xmat.reshape(3, 3)[:, 0]
    np.testing.assert_allclose(heading, [math.cos(1.5), math.sin(1.5), 0.0], atol=1e-12)


def test_grasp_and_carry_site_frames() -> None:
    model = scene_model("assembler")
    data = mujoco.MjData(model)  # qpos = 0: arm forward, horizontal
    mujoco.mj_forward(model, data)
    frame = data.site(ASSEMBLER.grasp_site).xmat.reshape(3, 3)
    np.testing.assert_allclose(frame[:, 2], [1, 0, 0], atol=1e-12)  # approach = forward
    np.testing.assert_allclose(frame[:, 0], [0, 0, 1], atol=1e-12)  # link axis
    pos = data.site(ASSEMBLER.grasp_site).xpos
    shoulder = np.array(ASSEMBLER.shoulder_offset)
    assert np.linalg.norm(pos - shoulder) == pytest.approx(ASSEMBLER.reach)
    # Opening the fingers moves them apart along the site y axis, around the site.
    left = data.body("finger_left").xpos - pos
    right = data.body("finger_right").xpos - pos
    assert abs(left @ frame[:, 0]) < 1e-9 and abs(right @ frame[:, 0]) < 1e-9

    model = scene_model("deliverer")
    data = reset_home(model)
    site = data.site(DELIVERER.carry_site)
    assert site.xpos[2] == pytest.approx(DELIVERER.carry_height)
    np.testing.assert_allclose(site.xmat.reshape(3, 3), np.eye(3), atol=1e-12)


def test_arm_holds_payload_at_full_reach() -> None:
    """A 1.5 kg part at the grasp site, arm stretched horizontally at mid lift."""
    resource = importlib.resources.files("trussim.assets") / "robots" / "assembler" / "scene.xml"
    with importlib.resources.as_file(resource) as path:
        spec = mujoco.MjSpec.from_file(str(path))
    part = spec.body(ASSEMBLER.hand_body).add_body(name="payload", pos=[0.09, 0, 0])
    part.add_geom(
        name="payload",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        size=[0.02, 0.25, 0],
        mass=1.5,
        contype=0,
        conaffinity=0,
    )
    model = spec.compile()
    data = reset_home(model)
    arm = [0.6, 0.0, 0.0, 0.0, 0.0, 0.0]
    for actuator, value in zip(ASSEMBLER.arm_actuators, arm, strict=True):
        data.ctrl[model.actuator(actuator).id] = value
    ideal = mujoco.MjData(model)
    ideal.qpos[[model.joint(j).qposadr[0] for j in ASSEMBLER.arm_joints]] = arm
    mujoco.mj_kinematics(model, ideal)
    target = ideal.site(ASSEMBLER.grasp_site).xpos.copy()
    step(model, data, 2.0)
    sag = np.linalg.norm(data.site(ASSEMBLER.grasp_site).xpos - target)
    print(f"grasp site sag with 1.5 kg at full reach: {1000 * sag:.2f} mm")
    assert sag < 0.005
    for actuator in ASSEMBLER.arm_actuators:
        act = model.actuator(actuator)
        assert abs(data.actuator_force[act.id]) < 0.9 * act.forcerange[1], actuator
    assert warnings(data) == {}


def _collide(ct_a: int, ca_a: int, ct_b: int, ca_b: int) -> bool:
    return bool(ct_a & ca_b or ct_b & ca_a)


@pytest.mark.parametrize("arm_touches_robots", [False, True])
def test_collision_bits(arm_touches_robots: bool) -> None:
    model, names = robots_only_model(2, 1)
    if arm_touches_robots:
        arm = model.geom_contype == ARM_CONTYPE
        model.geom_conaffinity[arm] |= BIT_ROBOT
    excluded = {int(sig) for sig in model.exclude_signature}
    geoms = range(model.ngeom)
    prefix_of = {}
    for g in geoms:
        name = model.geom(g).name
        prefix_of[g] = name.split("/")[0] if "/" in name else None
    ground = model.geom("floor").id
    assert (model.geom_contype[ground], model.geom_conaffinity[ground]) == (
        GROUND_CONTYPE,
        GROUND_CONAFFINITY,
    )
    for a, b in itertools.combinations(geoms, 2):
        ca = model.geom_contype[a], model.geom_conaffinity[a]
        cb = model.geom_contype[b], model.geom_conaffinity[b]
        if not prefix_of[a] or prefix_of[a] != prefix_of[b]:
            continue
        body_a, body_b = model.geom_bodyid[a], model.geom_bodyid[b]
        related = body_a == body_b or model.body_parentid[body_a] == body_b
        related = related or model.body_parentid[body_b] == body_a  # MuJoCo filters these
        low, high = sorted((int(body_a), int(body_b)))
        related = related or (low << 16) + high in excluded
        assert related or not _collide(*ca, *cb), (model.geom(a).name, model.geom(b).name)
    # Every robot geom with contact is chassis or arm category, and touches the ground.
    for g in geoms:
        if g == ground or model.geom_contype[g] == 0:
            continue
        pair = (model.geom_contype[g], model.geom_conaffinity[g])
        arm_pair = (ARM_CONTYPE, ARM_CONAFFINITY | (BIT_ROBOT if arm_touches_robots else 0))
        assert pair in {(CHASSIS_CONTYPE, CHASSIS_CONAFFINITY), arm_pair}
        assert _collide(*pair, GROUND_CONTYPE, GROUND_CONAFFINITY)
        assert _collide(*pair, PART_CONTYPE, PART_CONAFFINITY)
    assert not _collide(PART_CONTYPE, PART_CONAFFINITY, PART_CONTYPE, PART_CONAFFINITY)
    a0 = model.geom(names.assemblers[0].prefix + "chassis").id
    d0 = model.geom(names.deliverers[0].prefix + "chassis").id
    assert _collide(
        model.geom_contype[a0],
        model.geom_conaffinity[a0],
        model.geom_contype[d0],
        model.geom_conaffinity[d0],
    )


def test_robots_only_model_composes_with_unique_prefixed_names() -> None:
    model, names = robots_only_model(4, 4)
    assert [r.prefix for r in names.assemblers] == [f"assembler{i}/" for i in range(4)]
    assert [r.prefix for r in names.deliverers] == [f"deliverer{i}/" for i in range(4)]
    for obj in ("body", "joint", "geom", "site", "actuator", "tendon", "equality"):
        all_names = names_of(model, obj)
        if obj == "body":
            all_names = all_names[1:]
        assert all(all_names) and len(set(all_names)) == len(all_names), obj
        robots = [n for n in all_names if n not in ("floor",)]
        assert all(n.startswith(("assembler", "deliverer")) for n in robots), obj
    for robot in names.all_names:
        for joint in robot.joints:
            assert joint.startswith(robot.prefix)
            model.joint(joint)
        for actuator in robot.actuators:
            model.actuator(actuator)
    for robot in names.assemblers:
        model.site(robot.grasp_site)
        model.body(robot.hand_body)
    for robot in names.deliverers:
        model.site(robot.carry_site)
        model.body(robot.cradle_body)
    assert model.nkey == 1 and model.nu == 4 * 10 + 4 * 3
    data = reset_home(model)
    home = data.qpos.copy()
    step(model, data, 1.0)
    assert np.abs(data.qpos - home).max() < 1e-3
    assert warnings(data) == {}


def test_bad_compositions_raise_scene_error() -> None:
    with pytest.raises(SceneError):
        robots_only_model(2, 0, [(0.0, 0.0, 0.0)])
    with pytest.raises(SceneError):
        robots_only_model(2, 0, [(0.0, 0.0, 0.0), (0.3, 0.0, 0.0)])
    with pytest.raises(SceneError):
        robots_only_model(-1, 0)
    with pytest.raises(SceneError):
        ASSEMBLER.with_prefix("a/").with_prefix("b/")
