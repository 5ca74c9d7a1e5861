"""Runtime welds: carrying, releasing, repointing, structural chains, and the proximity gates."""

from __future__ import annotations

import copy
import itertools
import math

import mujoco
import numpy as np
import pytest

from trussim.envs.welds import (
    WeldPool,
    grasp_gate,
    placement_gate,
    relative_pose,
    rotation_angle_deg,
    weld_error,
)
from trussim.errors import SceneError
from trussim.models.parts import Pose, align_x_axis, axis_quat, quat_mul
from trussim.models.scene import Scene, build_scene
from trussim.models.truss import LinkType, Truss

SIDE = LinkType("side", 0.5, 0.0025)
DIAGONAL = LinkType("diagonal", math.sqrt(0.5), 0.0025)


def chain_truss(end: tuple[float, float, float]) -> Truss:
    """Two nodes and one link: node 0 grounded, node 1 at ``end``."""
    link = SIDE if math.isclose(np.linalg.norm(end), 0.5) else DIAGONAL
    nodes = np.array([(0.0, 0.0, 0.0), end])
    return Truss("chain", nodes, ((0, 1),), (link.name,), {link.name: link}, (0,))


def triangle_truss() -> Truss:
    nodes = np.array([(0.0, 0.0, 0.0), (0.5, 0.0, 0.0), (0.25, 0.0, 0.5 * math.sqrt(0.75))])
    edges = ((0, 1), (0, 2), (1, 2))
    return Truss("triangle", nodes, edges, ("side",) * 3, {"side": SIDE}, (0, 1))


@pytest.fixture(scope="module")
def carry_scene() -> Scene:
    return build_scene(triangle_truss(), 0, 1)


@pytest.fixture(scope="module")
def chain_scene() -> Scene:
    return build_scene(chain_truss((0.5, 0.0, 0.0)), 0, 0)


def fresh(scene: Scene) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """A private model copy (welds edit the model) and data at the home keyframe."""
    model = copy.copy(scene.model)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, scene.home_key)
    mujoco.mj_forward(model, data)
    return model, data


def run(model: mujoco.MjModel, data: mujoco.MjData, seconds: float) -> None:
    mujoco.mj_step(model, data, nstep=round(seconds / model.opt.timestep))


def asleep(model: mujoco.MjModel, data: mujoco.MjData, body: int) -> bool:
    return bool(data.tree_asleep[model.body_treeid[body]] >= 0)


def drive_to(model, data, robot, target, seconds: float, check=None) -> None:
    """Velocity-command the base towards (x, y, yaw), calling check() after every step."""
    target = np.asarray(target, dtype=float)
    x, y, yaw = robot.actuator_ids[:3]
    adr = list(robot.base_qpos_adr)
    for _ in range(round(seconds / model.opt.timestep)):
        error = target - data.qpos[adr]
        error[2] = math.remainder(error[2], 2 * math.pi)
        command = np.clip(4.0 * error, -0.5, 0.5)
        data.ctrl[[x, y, yaw]] = command
        mujoco.mj_step(model, data)
        if check is not None:
            check()
    data.ctrl[[x, y, yaw]] = 0.0


def place_base(data, robot, pose) -> None:
    """Put a robot's base at (x, y, yaw) (world-frame base joints); only used at reset."""
    for adr, value in zip(robot.base_qpos_adr, pose, strict=True):
        data.qpos[adr] = value


@pytest.mark.parametrize("slot_key", ["node:2", "edge:0-2"])
@pytest.mark.parametrize("method", ["attach_current", "attach_at_site"])
def test_deliverer_picks_up_carries_and_drops_a_part(carry_scene, slot_key, method):
    scene = carry_scene
    model, data = fresh(scene)
    robot = scene.deliverers[0]
    part = scene.parts[slot_key]
    dispenser = scene.depot.dispensers[part.dispenser]
    place_base(data, robot, dispenser.staging)
    mujoco.mj_forward(model, data)
    rest = data.qpos[part.qpos_adr : part.qpos_adr + 7].copy()

    def untouched() -> None:
        moved = np.abs(data.qpos[part.qpos_adr : part.qpos_adr + 7] - rest).max()
        assert moved < 1e-3, "the approach pushed the part"

    drive_to(model, data, robot, dispenser.dock, 2.5, untouched)
    assert asleep(model, data, part.body_id), "the part sleeps in its dispenser"
    site = Pose.of_site(data, robot.holder_site_id)
    gate = grasp_gate(site, Pose.of_site(data, part.grasp_site_id))
    assert gate.ok, gate

    pool = WeldPool(model, scene.welds.all)
    if method == "attach_current":
        eq = pool.attach_current(data, robot.holder_body_id, part.body_id, scene.welds.cradles[0])
    else:
        eq = pool.attach_at_site(data, robot.holder_site_id, part.body_id, scene.welds.cradles[0])
    assert eq == scene.welds.cradles[0] and pool.is_active(data, eq)
    run(model, data, 0.1)  # attach_at_site lifts the part 2 mm onto the site
    mujoco.mj_kinematics(model, data)
    held = relative_pose(data, robot.holder_body_id, part.body_id)
    worst = [0.0]

    def follows() -> None:
        mujoco.mj_kinematics(model, data)
        now = relative_pose(data, robot.holder_body_id, part.body_id)
        worst[0] = max(worst[0], float(np.linalg.norm(now.pos - held.pos)))

    away = np.array(dispenser.staging) - 0.5 * np.array([*dispenser.inward, 0.0])
    drive_to(model, data, robot, away, 3.0, follows)
    assert np.linalg.norm(data.qpos[list(robot.base_qpos_adr)][:2] - away[:2]) < 0.01
    assert worst[0] < 1e-3, f"the part slipped {worst[0] * 1e3:.3f} mm in the cradle"
    if method == "attach_at_site":
        assert np.linalg.norm(data.xpos[part.body_id] - data.site_xpos[robot.holder_site_id]) < 1e-4

    z_held = data.xpos[part.body_id][2]
    pool.release(data, eq)
    assert not pool.is_active(data, eq)
    run(model, data, 1.0)
    drop = z_held - data.xpos[part.body_id][2]
    assert drop > 0.005, "a released part falls (onto the cradle's tray)"
    radius = model.geom_size[part.geom_id][0]
    tray_top = model.geom("deliverer0/tray").id
    tray_z = data.geom_xpos[tray_top][2] + model.geom_size[tray_top][2]
    assert data.xpos[part.body_id][2] - radius == pytest.approx(tray_z, abs=1e-3)


def test_attach_current_at_speed_does_not_jump(carry_scene):
    """A weld made while the part moves (after mj_step) keeps the pose it has then."""
    scene = carry_scene
    model, data = fresh(scene)
    robot = scene.deliverers[0]
    part = scene.parts["edge:0-1"]
    dispenser = scene.depot.dispensers[part.dispenser]
    place_base(data, robot, dispenser.dock)
    mujoco.mj_forward(model, data)
    pool = WeldPool(model, scene.welds.all)
    eq = pool.attach_at_site(data, robot.holder_site_id, part.body_id)
    data.ctrl[robot.actuator_ids[0]] = -0.8 * dispenser.inward[0]
    data.ctrl[robot.actuator_ids[1]] = -0.8 * dispenser.inward[1]
    run(model, data, 1.0)
    assert np.linalg.norm(data.qvel[list(robot.dof_adr)][:2]) > 0.7
    pool.release(data, eq)
    eq = pool.attach_current(data, robot.holder_body_id, part.body_id)
    held = relative_pose(data, robot.holder_body_id, part.body_id)
    assert weld_error(model, data, eq)[0] < 1e-9
    run(model, data, 0.2)
    mujoco.mj_kinematics(model, data)
    now = relative_pose(data, robot.holder_body_id, part.body_id)
    assert np.linalg.norm(now.pos - held.pos) < 1e-4


def test_released_part_falls_instead_of_sleeping_in_the_air(chain_scene):
    scene = chain_scene
    model, data = fresh(scene)
    part = scene.parts["node:1"]
    rest = scene.depot.dispensers[part.dispenser].rest
    pool = WeldPool(model, scene.welds.all)
    lifted = rest.pos + np.array([0.0, 0.0, 0.3])
    eq = pool.attach_designed(data, 0, part.body_id, lifted, rest.quat, eq_id=part.weld_id)
    run(model, data, 1.5)
    assert np.linalg.norm(data.xpos[part.body_id] - lifted) < 1e-3
    assert asleep(model, data, part.body_id), "held still by the world, it may sleep"
    pool.release(data, eq)
    run(model, data, 1.0)
    assert np.linalg.norm(data.xpos[part.body_id] - rest.pos) < 3e-3, "back on its rails"


def test_repointing_a_pool_weld_takes_effect_without_recompiling(chain_scene):
    scene = chain_scene
    model, data = fresh(scene)
    pool = WeldPool(model, scene.welds.spares)
    eq = scene.welds.spares[0]
    a, b = scene.parts["node:0"], scene.parts["edge:0-1"]
    rest_a = scene.depot.dispensers[a.dispenser].rest
    rest_b = scene.depot.dispensers[b.dispenser].rest
    up = np.array([0.0, 0.0, 0.05])
    assert pool.attach_designed(data, 0, a.body_id, rest_a.pos + up, rest_a.quat, eq) == eq
    assert (model.eq_obj1id[eq], model.eq_obj2id[eq]) == (0, a.body_id)
    run(model, data, 0.5)
    assert data.xpos[a.body_id][2] == pytest.approx(rest_a.pos[2] + 0.05, abs=1e-3)

    pool.release(data, eq)
    pool.attach_designed(data, "world", b.body_id, rest_b.pos + up, rest_b.quat, eq)
    trace = pool.trace(data)
    row = list(trace.ids).index(eq)
    assert trace.active[row] and trace.obj2[row] == b.body_id
    np.testing.assert_allclose(trace.data[row][3:6], rest_b.pos + up)
    run(model, data, 1.0)
    assert data.xpos[b.body_id][2] == pytest.approx(rest_b.pos[2] + 0.05, abs=1e-3)
    assert data.xpos[a.body_id][2] == pytest.approx(rest_a.pos[2], abs=2e-3), "a fell back"
    assert pool.active_ids(data) == (eq,)
    assert pool.welds_of(data, b.body_id) == (eq,)


@pytest.mark.parametrize(
    "end", [(0.5, 0.0, 0.0), (0.5, 0.0, 0.5), (0.0, 0.0, 0.5)], ids=["flat", "45deg", "upright"]
)
def test_structural_chain_holds_within_a_millimetre(end):
    """world - hub - link - hub, welded at designed poses (parts put there at reset)."""
    scene = build_scene(chain_truss(end), 0, 0)
    model = scene.model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, scene.home_key)
    keys = ("node:0", "edge:0-1", "node:1")
    for key in keys:
        part, pose = scene.parts[key], scene.designed_pose(key)
        data.qpos[part.qpos_adr : part.qpos_adr + 7] = [*pose.pos, *pose.quat]
    mujoco.mj_forward(model, data)
    pool = WeldPool(model, scene.welds.all)
    hub0, link, hub1 = (scene.parts[k] for k in keys)
    pool.attach_designed(data, 0, hub0.body_id, *_pose(scene.designed_pose(keys[0])))
    for (k1, p1), (k2, p2) in (
        ((keys[0], hub0), (keys[1], link)),
        ((keys[1], link), (keys[2], hub1)),
    ):
        rel = scene.designed_pose(k2).relative_to(scene.designed_pose(k1))
        pool.attach_designed(data, p1.body_id, p2.body_id, rel.pos, rel.quat)
    worst = 0.0
    for _ in range(50):
        run(model, data, 0.1)
        for key in keys:
            body = scene.parts[key].body_id
            error = np.linalg.norm(data.xpos[body] - scene.designed_pose(key).pos)
            worst = max(worst, float(error))
    assert worst < 1e-3, f"the chain moved {worst * 1e3:.3f} mm"


def cantilever_truss() -> Truss:
    """A post and a 1.5 m arm at 0.5 m: nothing braces it but the welds' own stiffness."""
    nodes = np.array([(0, 0, 0), (0, 0, 0.5), (0.5, 0, 0.5), (1.0, 0, 0.5), (1.5, 0, 0.5)],
                     dtype=float)
    edges = ((0, 1), (1, 2), (2, 3), (3, 4))
    return Truss("cantilever", nodes, edges, ("side",) * 4, {"side": SIDE}, (0,))


def _cantilever_tip_sag(recompute_invweight: bool) -> float:
    scene = build_scene(cantilever_truss(), 0, 0)
    model = scene.model
    if recompute_invweight:  # what the compiler gives: light hubs, thin links
        mujoco.mj_setConst(model, mujoco.MjData(model))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, scene.home_key)
    chain = ["node:0"]
    for u, v in scene.truss.edges:
        chain += [f"edge:{u}-{v}", f"node:{v}"]
    for key in chain:
        part, pose = scene.parts[key], scene.designed_pose(key)
        data.qpos[part.qpos_adr : part.qpos_adr + 7] = [*pose.pos, *pose.quat]
    mujoco.mj_forward(model, data)
    pool = WeldPool(model, scene.welds.all)
    pool.attach_designed(data, 0, scene.parts["node:0"].body_id,
                         *_pose(scene.designed_pose("node:0")))
    for a, b in itertools.pairwise(chain):
        rel = scene.designed_pose(b).relative_to(scene.designed_pose(a))
        pool.attach_designed(data, scene.parts[a].body_id, scene.parts[b].body_id, rel.pos,
                             rel.quat)
    run(model, data, 2.0)
    tip = scene.parts["node:4"].body_id
    return float(np.linalg.norm(data.xpos[tip] - scene.designed_pose("node:4").pos))


def test_stiffened_welds_hold_a_long_cantilever():
    """With the parts' invweight0 stiffening the 1.5 m arm sags hundredths of a millimetre;
    with the compiler's values the same welds let it sag centimetres' worth (> 5 mm)."""
    assert _cantilever_tip_sag(False) < 1e-4
    assert _cantilever_tip_sag(True) > 5e-3


def _pose(pose: Pose) -> tuple[np.ndarray, np.ndarray]:
    return pose.pos, pose.quat


def _turned(pose: Pose, axis: tuple[float, float, float], degrees: float) -> Pose:
    half = math.radians(degrees) / 2
    q = np.array([math.cos(half), *(math.sin(half) * np.asarray(axis, dtype=float))])
    return Pose(pose.pos, quat_mul(pose.quat, q))


def test_placement_gate_thresholds_and_link_symmetries():
    designed = Pose([1.0, 0.2, 0.5], axis_quat([1.0, 1.0, 0.0]))
    shift = designed.axis(1)
    ok, position, angle = placement_gate(
        _turned(Pose(designed.pos + 0.004 * shift, designed.quat), (0, 0, 1), 2.0),
        designed,
        True,
    )
    assert ok and position == pytest.approx(0.004) and angle == pytest.approx(2.0)
    assert not placement_gate(Pose(designed.pos + 0.006 * shift, designed.quat), designed, True).ok
    tilted = placement_gate(_turned(designed, (0, 1, 0), 4.0), designed, True)
    assert not tilted.ok and tilted.angle_error == pytest.approx(4.0)
    for roll in (37.0, 180.0):
        rolled = placement_gate(_turned(designed, (1, 0, 0), roll), designed, True)
        assert rolled.ok and rolled.angle_error == pytest.approx(0.0, abs=1e-6)
    flip = _turned(_turned(designed, (0, 0, 1), 180.0), (0, 1, 0), 1.0)
    flipped = placement_gate(flip, designed, True)
    assert flipped.ok and flipped.angle_error == pytest.approx(1.0)
    hub = Pose([0.0, 0.0, 0.5])
    assert placement_gate(_turned(hub, (0, 0, 1), 2.0), hub, False).ok
    rolled_hub = placement_gate(_turned(hub, (1, 0, 0), 37.0), hub, False)
    assert not rolled_hub.ok and rolled_hub.angle_error == pytest.approx(37.0)


@pytest.mark.parametrize("roll, flip", [(0.0, False), (150.0, False), (37.0, True)])
def test_align_x_axis_keeps_roll_and_ends_and_turns_least(roll, flip):
    """The structure's hold on a link: the designed axis, reached by the smallest turn, so a
    link rolled or flipped in the hand is not spun when it is welded."""
    designed = Pose([0.0, 0.0, 0.0], axis_quat([1.0, 0.3, 0.5]))
    held = _turned(designed, (1, 0, 0), roll)
    if flip:
        held = _turned(held, (0, 0, 1), 180.0)
    held = _turned(held, (0, 1, 0), 2.5)  # 2.5 degrees off the axis, as a gate would pass
    aligned = Pose(held.pos, align_x_axis(held.quat, designed.axis(0)))
    assert abs(aligned.axis(0) @ designed.axis(0)) == pytest.approx(1.0, abs=1e-12)
    assert (aligned.axis(0) @ designed.axis(0) < 0) == flip
    assert rotation_angle_deg(held, aligned) == pytest.approx(2.5, abs=1e-6)
    # a weld at the designed roll would have turned it by the roll (or the flip) as well
    if roll or flip:
        assert rotation_angle_deg(held, designed) > 30.0


def test_grasp_gate_is_a_centimetre():
    site = Pose([0.0, 0.0, 0.68])
    assert grasp_gate(site, Pose([0.009, 0.0, 0.68])).ok
    result = grasp_gate(site, Pose([0.0, 0.011, 0.68]))
    assert not result.ok and result.position_error == pytest.approx(0.011)


def test_pool_refuses_what_it_does_not_own(chain_scene):
    scene = chain_scene
    model, data = fresh(scene)
    pool = WeldPool(model, scene.welds.spares[:1])
    part = scene.parts["node:0"].body_id
    pool.attach_current(data, 0, part)
    with pytest.raises(SceneError, match="exhausted"):
        pool.attach_current(data, 0, part)
    other = scene.parts["node:1"].weld_id
    with pytest.raises(SceneError, match="not in this weld pool"):
        pool.release(data, other)
    with pytest.raises(SceneError, match="itself"):
        WeldPool(model, [other]).attach_current(data, part, part)
    with pytest.raises(SceneError):
        WeldPool(model, [model.neq])
    pool.release_all(data)
    assert pool.free_ids(data) == scene.welds.spares[:1]


def test_restore_remakes_a_logged_weld_bit_for_bit(chain_scene):
    """A replay re-makes welds from the logged eq_data rows exactly, where attach_designed
    would normalise the quaternion again (a last-bit change that a long run amplifies)."""
    model, data = fresh(chain_scene)
    pool = WeldPool(model, chain_scene.welds.all)
    link = chain_scene.parts["edge:0-1"].body_id
    quat = np.array([0.5, 0.5, 0.5, 0.5 + 3e-16])
    eq = pool.attach_designed(data, 0, link, [0.1, 0.2, 0.3], quat)
    row = model.eq_data[eq].copy()
    row[6:10] = quat  # a row as a log might hold it, not normalised by this process
    pool.release(data, eq)
    assert pool.restore(data, eq, 0, link, row) == eq
    assert data.eq_active[eq] and model.eq_obj2id[eq] == link
    np.testing.assert_array_equal(model.eq_data[eq], row)
