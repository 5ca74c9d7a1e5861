"""The construction-site scene: composition, naming, collision bits, depot, sleep, save, speed."""

from __future__ import annotations

import copy
import math
import time

import mujoco
import numpy as np
import pytest

from trussim.envs.welds import grasp_gate
from trussim.errors import SceneError
from trussim.models.parts import (
    HUB_RADIUS,
    LINK_RADIUS,
    STRUCTURE_Z_OFFSET,
    Pose,
    depot_layout,
    part_specs,
)
from trussim.models.robots import (
    GROUND_CONAFFINITY,
    GROUND_CONTYPE,
    PART_CONAFFINITY,
    PART_CONTYPE,
    TIMESTEP,
    robots_only_model,
)
from trussim.models.scene import (
    PART_WELD_INVWEIGHT_ROT,
    WELD_SOLIMP,
    WELD_SOLREF,
    Scene,
    SpawnPoses,
    build_scene,
)
from trussim.models.truss import CONNECTOR, load_structure

OBJ = mujoco.mjtObj
NAMED = {
    "body": ("nbody", OBJ.mjOBJ_BODY),
    "joint": ("njnt", OBJ.mjOBJ_JOINT),
    "geom": ("ngeom", OBJ.mjOBJ_GEOM),
    "site": ("nsite", OBJ.mjOBJ_SITE),
    "actuator": ("nu", OBJ.mjOBJ_ACTUATOR),
    "equality": ("neq", OBJ.mjOBJ_EQUALITY),
    "camera": ("ncam", OBJ.mjOBJ_CAMERA),
    "light": ("nlight", OBJ.mjOBJ_LIGHT),
    "tendon": ("ntendon", OBJ.mjOBJ_TENDON),
    "key": ("nkey", OBJ.mjOBJ_KEY),
    "mesh": ("nmesh", OBJ.mjOBJ_MESH),
    "texture": ("ntex", OBJ.mjOBJ_TEXTURE),
    "material": ("nmat", OBJ.mjOBJ_MATERIAL),
}


def warnings(data: mujoco.MjData) -> dict[str, int]:
    # Indexing data.warning by field name crashes mujoco 4.0.1; index by number.
    return {
        mujoco.mjtWarning(i).name: data.warning[i].number
        for i in range(len(data.warning))
        if data.warning[i].number
    }


@pytest.fixture(scope="module")
def truss():
    return load_structure("a-bridge-3d")


@pytest.fixture(scope="module")
def scene(truss) -> Scene:
    return build_scene(truss, 4, 4)


@pytest.fixture(scope="module")
def settled(scene):
    """Data after 2 s at rest from the home keyframe (parts settle in the depot)."""
    data = scene.make_data()
    qpos0 = data.qpos.copy()
    mujoco.mj_step(scene.model, data, nstep=round(2.0 / scene.model.opt.timestep))
    return data, qpos0


def geom_name(model: mujoco.MjModel, g: int) -> str:
    return mujoco.mj_id2name(model, OBJ.mjOBJ_GEOM, g)


def test_scene_compiles_with_one_part_per_slot(scene, truss):
    model = scene.model
    assert len(scene.parts) == len(truss.slots) == 240
    assert [p.slot_key for p in scene.parts.values()] == [s.key for s in truss.slots]
    assert len({p.body_id for p in scene.parts.values()}) == len(truss.slots)
    part_bodies = [
        b for b in range(model.nbody) if model.body(b).name.startswith(("link_", "connector_"))
    ]
    assert len(part_bodies) == len(truss.slots)
    for slot in truss.slots:
        part = scene.parts[slot.key]
        assert part.part_type == slot.part_type
        assert model.body(part.body_id).name == part.name
        assert model.site_bodyid[part.grasp_site_id] == part.body_id
        assert model.jnt_type[part.joint_id] == mujoco.mjtJoint.mjJNT_FREE
        assert model.geom_bodyid[part.geom_id] == part.body_id
        assert scene.depot.dispensers[part.dispenser].slot_key == slot.key
    assert len(scene.assemblers) == len(scene.deliverers) == 4
    for i, robot in enumerate(scene.assemblers):
        assert model.body(robot.base_body_id).name == f"assembler{i}/base"
        assert model.site(robot.holder_site_id).name == f"assembler{i}/grasp_site"
        assert len(robot.joint_ids) == 11 and len(robot.actuator_ids) == 10
    for i, robot in enumerate(scene.deliverers):
        assert model.site(robot.holder_site_id).name == f"deliverer{i}/carry_site"
        assert model.body(robot.holder_body_id).name == f"deliverer{i}/cradle"


def test_every_element_is_named_and_names_are_unique(scene):
    model = scene.model
    for kind, (count, obj) in NAMED.items():
        names = [mujoco.mj_id2name(model, obj, i) for i in range(getattr(model, count))]
        assert all(names), f"unnamed {kind}: {[i for i, n in enumerate(names) if not n][:5]}"
        assert len(set(names)) == len(names), f"duplicate {kind} names"
    assert {model.camera(i).name for i in range(model.ncam)} >= {"overview", "top"}


def test_physics_options_and_sleep_policies(scene):
    model = scene.model
    assert model.opt.timestep == TIMESTEP
    assert model.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP
    never = {
        int(mujoco.mjtSleepPolicy.mjSLEEP_NEVER),
        int(mujoco.mjtSleepPolicy.mjSLEEP_AUTO_NEVER),
    }
    for robot in scene.robot_indices:
        assert int(model.tree_sleep_policy[model.body_treeid[robot.base_body_id]]) in never
    for part in scene.parts.values():
        assert int(model.tree_sleep_policy[model.body_treeid[part.body_id]]) not in never


def test_collision_bits_and_inertia(scene, truss):
    model = scene.model
    assert PART_CONTYPE & PART_CONAFFINITY == 0, "parts must not touch parts"
    specs = {p.name: p for p in part_specs(truss)}
    for part in scene.parts.values():
        g = part.geom_id
        assert (model.geom_contype[g], model.geom_conaffinity[g]) == (
            PART_CONTYPE,
            PART_CONAFFINITY,
        )
        spec = specs[part.name]
        assert model.body_mass[part.body_id] == pytest.approx(spec.mass)
        inertia = np.sort(model.body_inertia[part.body_id])  # principal moments
        if part.is_link:
            assert model.geom_size[g][0] == LINK_RADIUS
            axial, transverse = inertia[0], inertia[1]
            assert transverse == pytest.approx(inertia[2])
            assert transverse == pytest.approx(spec.mass * spec.length**2 / 12, rel=0.05)
            assert axial == pytest.approx(spec.mass * LINK_RADIUS**2 / 2, rel=0.05)
        else:
            assert model.geom_size[g][0] == HUB_RADIUS
            assert inertia == pytest.approx([0.4 * spec.mass * HUB_RADIUS**2] * 3)
    depot_geoms = [
        g for g in range(model.ngeom) if geom_name(model, g).startswith(("dispenser_", "depot_"))
    ]
    assert depot_geoms
    for g in depot_geoms:
        bits = (model.geom_contype[g], model.geom_conaffinity[g])
        assert bits in ((GROUND_CONTYPE, GROUND_CONAFFINITY), (0, 0)), geom_name(model, g)
        assert model.geom_bodyid[g] == 0, "depot geoms belong to the world body"
    floor = model.geom("floor").id
    assert (model.geom_contype[floor], model.geom_conaffinity[floor]) == (
        GROUND_CONTYPE,
        GROUND_CONAFFINITY,
    )


def test_weld_pool_is_declared_inactive_and_stiff(scene, truss):
    model = scene.model
    welds = scene.welds
    assert len(welds.parts) == len(truss.slots)
    assert len(welds.hands) == len(welds.cradles) == 4
    assert len(welds.spares) == len(truss.edges)
    assert len(set(welds.all)) == len(welds.all) == model.neq - 4  # + the 4 finger couplings
    for i in welds.all:
        assert model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD
        assert model.eq_objtype[i] == mujoco.mjtObj.mjOBJ_BODY
        assert not model.eq_active0[i]
        assert model.eq_solref[i] == pytest.approx(WELD_SOLREF)
        assert model.eq_solimp[i] == pytest.approx(WELD_SOLIMP)
    for part in scene.parts.values():
        assert model.equality(part.weld_id).name == f"weld_{part.name}"
    assert model.equality(welds.hands[2]).name == "weld_assembler2_hand"
    assert model.eq_obj1id[welds.hands[2]] == scene.assemblers[2].holder_body_id
    assert model.eq_obj1id[welds.cradles[1]] == scene.deliverers[1].holder_body_id


def test_depot_layout_is_deterministic_apart_and_in_front(scene, truss):
    layout = depot_layout(truss)
    again = depot_layout(truss)
    for a, b in zip(layout.dispensers, again.dispensers, strict=True):
        assert (a.slot_key, a.dock, a.staging) == (b.slot_key, b.dock, b.staging)
        np.testing.assert_array_equal(a.rest.pos, b.rest.pos)
    assert [d.slot_key for d in layout.dispensers] == [s.key for s in truss.slots]
    rest = np.array([d.rest.pos for d in layout.dispensers])
    gaps = np.linalg.norm(rest[:, None, :2] - rest[None, :, :2], axis=2)
    np.fill_diagonal(gaps, np.inf)
    assert gaps.min() >= 0.1 - 1e-9
    assert rest[:, 1].max() <= truss.nodes[:, 1].min() - 2.0, "depot is in front (-y)"
    x_mid = (truss.nodes[:, 0].min() + truss.nodes[:, 0].max()) / 2
    assert abs(layout.position[0] - x_mid) < 1e-9
    for spine in layout.spines:
        assert (spine.x_min + spine.x_max) / 2 == pytest.approx(x_mid)
    for d in layout.dispensers:
        # a hub docks sideways (its left towards the wall), a link heading towards the wall
        heading = np.array([math.cos(d.dock[2]), math.sin(d.dock[2])])
        left = np.array([-heading[1], heading[0]])
        np.testing.assert_allclose(heading if d.is_link else left, d.inward, atol=1e-12)
        if d.is_link:
            np.testing.assert_allclose(d.rest.axis(0)[:2], d.inward, atol=1e-12)
    assert scene.depot.dispensers[0].rest.pos.tolist() == layout.dispensers[0].rest.pos.tolist()


def test_designed_poses_stand_on_the_ground(scene, truss):
    for slot in truss.slots:
        pose = scene.designed_pose(slot.key)
        np.testing.assert_allclose(
            pose.pos, slot.position + np.array([0.0, 0.0, STRUCTURE_Z_OFFSET])
        )
        if slot.part_type != CONNECTOR:
            u, v = slot.nodes
            axis = truss.nodes[v] - truss.nodes[u]
            np.testing.assert_allclose(pose.axis(0), axis / np.linalg.norm(axis), atol=1e-12)
    low = min(scene.designed_pose(f"node:{g}").pos[2] for g in truss.grounded)
    assert low - HUB_RADIUS > 0.0


def test_parts_rest_still_and_asleep_without_warnings(scene, settled):
    data, qpos0 = settled
    model = scene.model
    assert warnings(data) == {}
    for part in scene.parts.values():
        a = part.qpos_adr
        moved = np.linalg.norm(data.qpos[a : a + 3] - qpos0[a : a + 3])
        assert moved < 1e-3, f"{part.name} moved {moved * 1e3:.2f} mm"
        assert data.tree_asleep[model.body_treeid[part.body_id]] >= 0, f"{part.name} awake"
        rest = scene.depot.dispensers[part.dispenser].rest
        assert np.linalg.norm(data.xpos[part.body_id] - rest.pos) < 1e-3
    assert data.ntree_awake == len(scene.robot_indices)
    robot_trees = {model.body_treeid[r.base_body_id] for r in scene.robot_indices}
    assert all(data.tree_asleep[t] < 0 for t in robot_trees)


def _deliverer_touches(model, data, robot_bodies, depot_or_part) -> list[tuple[str, str]]:
    hits = []
    for i in range(data.ncon):
        c = data.contact[i]
        b1, b2 = model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]
        if (b1 in robot_bodies and depot_or_part(c.geom2)) or (
            b2 in robot_bodies and depot_or_part(c.geom1)
        ):
            hits.append((geom_name(model, c.geom1), geom_name(model, c.geom2)))
    return hits


def test_deliverer_docks_at_every_dispenser_without_touching(scene):
    """Dock geometry: carry_site within 1 cm of each part, and the straight approach from the
    staging pose touches neither the depot nor any part."""
    model = scene.model
    data = scene.make_data()
    robot = scene.deliverers[0]
    robot_bodies = {robot.base_body_id, robot.holder_body_id}
    static = {g for g in range(model.ngeom) if model.geom_bodyid[g] == 0}
    parts = {p.geom_id for p in scene.parts.values()}

    def depot_or_part(g: int) -> bool:
        return g in static or g in parts

    for part in scene.parts.values():
        d = scene.depot.dispensers[part.dispenser]
        start, dock = np.array(d.staging), np.array(d.dock)
        for s in np.linspace(0.0, 1.0, 8):
            for adr, value in zip(robot.base_qpos_adr, start + s * (dock - start), strict=True):
                data.qpos[adr] = value
            mujoco.mj_kinematics(model, data)
            mujoco.mj_collision(model, data)
            hits = _deliverer_touches(model, data, robot_bodies, depot_or_part)
            assert not hits, f"{part.name} at {s:.2f} of the approach: {hits}"
        gate = grasp_gate(
            Pose.of_site(data, robot.holder_site_id), Pose.of_site(data, part.grasp_site_id)
        )
        assert gate.ok and gate.position_error < 0.003, (part.name, gate)
        assert gate.angle_error < 1e-6 or not part.is_link


def test_robots_spawn_clear(scene):
    model = scene.model
    data = scene.make_data()
    robot_bodies = set()
    for robot in scene.robot_indices:
        root = robot.base_body_id
        robot_bodies |= {b for b in range(model.nbody) if model.body_rootid[b] == root}
    static = {g for g in range(model.ngeom) if model.geom_bodyid[g] == 0}
    parts = {p.geom_id for p in scene.parts.values()}
    hits = _deliverer_touches(model, data, robot_bodies, lambda g: g in static or g in parts)
    assert not hits
    assert len(scene.spawn.assemblers) == 4


def test_parts_carry_the_weld_stiffening_and_robots_do_not(scene):
    """Every part's rotational invweight0 is the stiffening value; the compiler's own value
    (what a robot keeps) is orders of magnitude larger for hubs and links."""
    model = scene.model
    compiled = copy.copy(model)
    mujoco.mj_setConst(compiled, mujoco.MjData(compiled))
    part_bodies = {p.body_id for p in scene.parts.values()}
    for body in part_bodies:
        assert model.body_invweight0[body, 1] == PART_WELD_INVWEIGHT_ROT
        assert compiled.body_invweight0[body, 1] > 100 * PART_WELD_INVWEIGHT_ROT
        assert model.body_invweight0[body, 0] == compiled.body_invweight0[body, 0]
    others = [b for b in range(model.nbody) if b not in part_bodies]
    np.testing.assert_array_equal(model.body_invweight0[others], compiled.body_invweight0[others])


def test_spawn_poses_must_match_the_teams(truss):
    spawn = SpawnPoses(((0.0, -1.0, 0.0),), ())
    with pytest.raises(SceneError, match="spawn"):
        build_scene(truss, 2, 0, spawn)
    with pytest.raises(SceneError):
        build_scene(truss, -1, 0)


def test_save_reloads_the_model(scene, tmp_path):
    model = scene.model
    mjb = mujoco.MjModel.from_binary_path(str(scene.save(tmp_path / "scene.mjb")))
    for field in ("body_mass", "geom_size", "eq_data", "key_qpos", "geom_contype", "qpos0",
                  "body_invweight0"):
        np.testing.assert_array_equal(getattr(mjb, field), getattr(model, field), field)
    xml = mujoco.MjModel.from_xml_path(str(scene.save(tmp_path / "scene.xml")))
    for count in ("nbody", "njnt", "ngeom", "nsite", "nu", "neq", "nkey", "ncam", "nlight"):
        assert getattr(xml, count) == getattr(model, count), count
    assert [xml.body(i).name for i in range(xml.nbody)] == [
        model.body(i).name for i in range(model.nbody)
    ]
    with pytest.raises(SceneError):
        scene.save(tmp_path / "scene.txt")


def _steps_per_second(model: mujoco.MjModel, data: mujoco.MjData, n: int = 2000) -> float:
    mujoco.mj_step(model, data, nstep=200)
    start = time.perf_counter()
    mujoco.mj_step(model, data, nstep=n)
    return n / (time.perf_counter() - start)


def test_speed_at_rest_is_reported(scene, settled, capsys):
    """Measured, not asserted: the 4 + 4 scene at rest (parts asleep) against robots alone."""
    data = mujoco.MjData(scene.model)
    mujoco.mj_copyData(data, scene.model, settled[0])
    scene_rate = _steps_per_second(scene.model, data)
    model, names = robots_only_model(4, 4)
    robots = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, robots, model.key(names.home_key).id)
    robots_rate = _steps_per_second(model, robots)
    with capsys.disabled():
        print(
            f"\n[speed] a-bridge-3d 4+4, {len(scene.parts)} parts asleep: {scene_rate:,.0f} "
            f"steps/s; robots alone: {robots_rate:,.0f} steps/s"
        )
    assert data.ntree_awake == len(scene.robot_indices)


def test_spares_rest_in_the_depot_after_the_slots_parts(truss):
    from trussim.envs.ledger import PartLedger
    from trussim.envs.physics.parts import PartBodies
    from trussim.models.parts import spare_keys
    from trussim.render.overlays import part_layout, spares_in

    spared = build_scene(truss, 1, 1, spares=2)
    keys = list(spared.parts)
    n, types = len(truss.slots), truss.part_types
    assert keys[:n] == [s.key for s in truss.slots]
    assert keys[n:] == spare_keys(truss, 2) and len(keys) == n + 2 * len(types)
    data = spared.make_data()
    bodies = PartBodies(spared, data)
    ledger = PartLedger(truss, types, 2)
    # ledger part k is the body PartBodies gives for k: the same type, its own dispenser
    assert [spared.parts[k].part_type for k in bodies.slot_keys] == [
        types[t] for t in ledger.part_type]
    assert len({spared.parts[k].dispenser for k in keys}) == len(keys)
    assert len({spared.parts[k].weld_id for k in keys}) == len(keys)
    # the spares rest at their dispensers, clear of one another, and settle there
    mujoco.mj_step(spared.model, data, nstep=round(1.0 / spared.model.opt.timestep))
    rest = np.array([spared.depot.dispensers[spared.parts[k].dispenser].rest.pos for k in keys])
    assert np.linalg.norm(data.xpos[bodies.bodies] - rest, axis=1).max() < 0.02
    assert spares_in(spared.model, truss) == 2 and spares_in(build_scene(truss, 1, 1).model,
                                                             truss) == 0
    layout = part_layout(spared.model, truss)
    assert len(layout.body) == len(keys) and len(layout.slot_pos) == n
    with pytest.raises(SceneError, match="spare"):
        build_scene(truss, 1, 1, spares=-1)


def test_the_assembler_row_gives_every_robot_a_region_or_is_refused():
    """1 m apart while that leaves every assembler some of Q (4 and 6 stand as they always
    did); 8 close up to fit a-bridge-3d's 4.4 m site; 9 cannot stand clear of each other."""
    from trussim.controllers.voronoi import team_cells
    from trussim.models.density import target_density
    from trussim.models.scene import MIN_ROBOT_SPACING, SpawnPoses, assembler_spacing

    truss = load_structure("a-bridge-3d")
    density = target_density(truss, 2)
    assert assembler_spacing(truss, 4) == assembler_spacing(truss, 6) == 1.0
    assert MIN_ROBOT_SPACING <= assembler_spacing(truss, 8) < 1.0
    for n in (4, 6, 8):
        xy = np.array([p[:2] for p in SpawnPoses.default(truss, n, 2).assemblers])
        cells = team_cells(density, xy, [np.array([j for j in range(n) if j != i])
                                         for i in range(n)])
        assert min(c.mass for c in cells) > 0.0, n
    with pytest.raises(SceneError, match="at most 8 assemblers"):
        assembler_spacing(truss, 9)
