"""Each physics skill alone, in a small scene (the portal, one assembler and one deliverer):
what it makes the bodies do, without a whole build."""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

import trussim
from trussim.controllers.assembler import AssemblerAgent
from trussim.controllers.navigation import Box
from trussim.envs.ledger import DEPOT, HELD, PLACED
from trussim.envs.physics import PhysicsConfig, PhysicsParams, PhysicsWorld
from trussim.envs.physics.bodies import Goal
from trussim.envs.physics.docking import DepotVisit
from trussim.envs.physics.handover import Grasp
from trussim.envs.physics.params import ControlParams, DockingParams
from trussim.envs.physics.senses import Senses
from trussim.envs.welds import GateResult, wake_body
from trussim.errors import ConfigError
from trussim.models.truss import load_structure

PORTAL = Path(__file__).resolve().parent / "data" / "portal.toml"
HUB = 0  # the connector's type index


def make_world(assemblers: int = 1, deliverers: int = 1, **params) -> PhysicsWorld:
    config = PhysicsConfig(assemblers=assemblers, deliverers=deliverers,
                           params=PhysicsParams(**params))
    world = PhysicsWorld(load_structure(PORTAL), config, np.random.default_rng(0))
    assert not world.begin().over
    world._sense()
    return world


def tick(world: PhysicsWorld, driven=()) -> None:
    """One control tick of only the given bases' navigation and every arm's command."""
    crew, d = world.crew, world.data
    for body in driven:
        v = crew.navigator.drive(body, working=False, face=getattr(body, "face", None))
        for a_id, val in zip(body.robot.actuator_ids[:3], v, strict=True):
            d.ctrl[a_id] = val
    for arm in world.arms:
        for a_id, val in zip(arm.robot.actuator_ids[3:9], arm.step(float(d.time)), strict=True):
            d.ctrl[a_id] = val
    mujoco.mj_step(world.model, d, nstep=world.params.control.substeps)
    world.tick += 1
    world._sense()


def drive_to(world: PhysicsWorld, body, seconds: float, inside: Box | None = None) -> bool:
    """Drive until the body's navigation is done; False if it ever entered `inside`."""
    for _ in range(round(seconds / world.params.control.dt)):
        base = world.senses.bases[body.k]
        if inside is not None and inside.contains(base[:2]):
            return False
        if body.nav.done(base):
            return True
        tick(world, (body,))
    raise AssertionError(f"{body.name} did not arrive in {seconds} s")


def put_in(world: PhysicsWorld, part: int, site: int, holder_body: int, eq: int) -> None:
    """Test set-up: the part moved onto a holder site and welded there (as a keyframe
    would hold it), so that a skill starts with a part in hand."""
    d, m = world.data, world.model
    adr = m.jnt_qposadr[m.body_jntadr[world.parts.body(part)]]
    d.qpos[adr:adr + 3] = d.site_xpos[site]
    d.qpos[adr + 3:adr + 7] = [1.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(m, d)
    world.welds.attach_current(d, holder_body, world.parts.body(part), eq_id=eq)


def a_hub(world: PhysicsWorld) -> int:
    return int(np.flatnonzero(world.ledger.part_type == HUB)[0])


# -- parameters ------------------------------------------------------------------------------
def test_bad_parameter_is_named():
    with pytest.raises(ConfigError, match=r"DockingParams\.dock_timeout must be positive"):
        PhysicsParams(docking=DockingParams(dock_timeout=0.0))
    with pytest.raises(ConfigError, match="params must be a PhysicsParams"):
        PhysicsConfig(params={"control": {}})
    with pytest.raises(ConfigError, match="physics_params are the physics world's"):
        trussim.build(PORTAL, world="kinematic", physics_params=PhysicsParams())


def test_a_parameter_set_through_the_api_takes_effect_and_is_recorded(tmp_path, monkeypatch):
    """Agents decide every `decide_every` control ticks: twice the interval, half the
    decisions over the same simulated time."""
    calls = []
    original = AssemblerAgent.step

    def counted(self, obs):
        calls.append(obs.time)
        return original(self, obs)

    monkeypatch.setattr(AssemblerAgent, "step", counted)
    decisions = {}
    for every in (5, 10):
        calls.clear()
        params = PhysicsParams(control=ControlParams(decide_every=every))
        trussim.build(PORTAL, world="physics", assemblers=1, deliverers=1, max_time=10.0,
                      physics_params=params, out=tmp_path / f"every{every}")
        decisions[every] = len(calls)
        run = json.loads((tmp_path / f"every{every}" / "run.json").read_text())
        assert run["config"]["params"]["control"]["decide_every"] == every
        assert run["config"]["params"]["placement"]["gate"] == 0.005
    assert decisions[5] == pytest.approx(2 * decisions[10], abs=1)
    assert decisions[5] == pytest.approx(10.0 / 0.02 / 5, abs=2)


# -- senses ----------------------------------------------------------------------------------
def test_senses_report_only_bodies_within_the_radius():
    senses = Senses(2, 2, radius=3.0)
    senses.update(1.5, np.array([[0, 0, 0], [2.9, 0, 0], [0, 3.5, 0], [1, 1, 0.3]], float))
    assert senses.near(0) == [1, 3]
    assert senses.near(0, radius=2.0) == [3]
    assert senses.near(0, radius=10.0) == [1, 3]  # never beyond the sensing radius
    assert senses.near(3, assemblers_only=True) == [0, 1]
    assert senses.near(2, assemblers_only=True) == []  # 3.5 m and 4.5 m away
    assert senses.near(3, radius=math.hypot(1, 1)) == [0]
    assert senses.near(3, radius=math.hypot(1, 1), strict=True) == []


# -- navigation ------------------------------------------------------------------------------
def test_a_base_drives_round_the_structure_to_its_goal():
    world = make_world()
    body = world.d_bodies[0]
    nav = world.crew.navigator
    start = world.senses.bases[body.k].copy()
    fp = world.footprint
    goal = np.array([(fp.xmin + fp.xmax) / 2, fp.ymax + 1.5, 0.5])  # behind the portal
    nav.go(body, (Goal.POINT, 1), goal)
    assert len(body.nav.path) >= 2, "a straight line would cross the structure"
    footprint = Box(fp.xmin, fp.xmax, fp.ymin, fp.ymax)
    assert drive_to(world, body, 60.0, inside=footprint.inflated(0.1))
    end = world.senses.bases[body.k]
    assert np.linalg.norm(end[:2] - goal[:2]) <= world.params.navigation.arrive_tol
    assert abs(end[2] - goal[2]) <= world.params.navigation.arrive_yaw_tol
    assert np.linalg.norm(start[:2] - end[:2]) > 2.0


def test_a_stuck_base_steps_aside_and_a_skippable_one_says_so():
    world = make_world()
    body = world.d_bodies[0]
    nav, senses = world.crew.navigator, world.senses
    base = senses.bases[body.k].copy()
    nav.go(body, (Goal.POINT, 2), np.array([base[0] + 3.0, base[1], math.nan]))
    first = [p.copy() for p in body.nav.path]
    stuck = world.params.navigation.stuck_time
    senses.t = stuck + 0.01  # the base has not moved at all since t = 0
    assert not nav.watch(body, resting=False, skippable=False)
    assert body.stuck.side_steps == 1
    aside = body.nav.path[0]
    assert not np.allclose(aside, first[0])
    assert 0.3 < np.linalg.norm(aside - base[:2]) <= world.params.navigation.side_step + 1e-9
    senses.t = 2 * stuck + 0.02
    assert nav.watch(body, resting=False, skippable=True)
    assert body.stuck.side_steps == 1  # its skill chooses another goal instead
    senses.t = 3 * stuck
    assert not nav.watch(body, resting=True, skippable=True)
    assert body.stuck.side_steps == 0


# -- the arm ---------------------------------------------------------------------------------
def test_the_arm_moves_at_its_rates_and_is_ready_at_its_goal():
    world = make_world()
    arm = world.arms[0]
    goal = arm.state.home + np.array([0.1, 0.4, -0.3, -0.2, 0.0, 0.5])  # within limits
    arm.aim(goal)
    previous = arm.state.command.copy()
    ready_at = None
    for n in range(400):
        assert not arm.ready(float(world.data.time)) or ready_at is not None
        tick(world)
        step = np.abs(arm.state.command - previous)
        assert np.all(step <= arm.max_step + 1e-12)
        previous = arm.state.command.copy()
        if ready_at is None and arm.ready(float(world.data.time)):
            ready_at = n
    assert ready_at is not None
    assert np.abs(arm.q() - goal).max() < world.params.ik.settle_tol
    slowest = np.max(np.abs(goal - arm.state.home) / arm.max_step)
    assert ready_at >= slowest - 1  # not before its command could have got there


def test_a_reach_in_front_of_the_base_is_within_the_limit():
    world = make_world()
    arm, base = world.arms[0], world.senses.bases[0]
    ahead = np.array([math.cos(base[2]), math.sin(base[2]), 0.0])
    target = np.array([base[0], base[1], 0.45]) + 0.6 * ahead
    q9 = np.concatenate([base, arm.q()])
    targets, err = arm.reach(target, None, q9)
    assert err < world.params.ik.reach_limit and targets.shape == (6,)
    _, err_far = arm.reach(target + 3.0 * ahead, None, q9)
    assert err_far > world.params.ik.reach_limit


# -- the depot -------------------------------------------------------------------------------
def test_the_depot_hands_out_the_nearest_free_part_and_keeps_docks_apart():
    world = make_world()
    depot, types = world.depot, world.types
    near = np.asarray(depot.dispenser(a_hub(world)).staging[:2])
    first = depot.hand_out("connector", types, near, 0.0, deliverer=0)
    assert first == a_hub(world)  # the one whose staging pose it stands on
    second = depot.hand_out("connector", types, near, 0.0, deliverer=1)
    assert second not in (None, first)
    sep = world.params.docking.dock_separation
    for part in (first, second):  # docks in use are kept apart
        assert depot.docking[0 if part == first else 1] == part
    d1, d2 = (np.asarray(depot.dispenser(p).dock[:2]) for p in (first, second))
    assert np.linalg.norm(d1 - d2) > sep
    depot.left(1)
    depot.shun(first, 0, t=10.0)
    assert first not in depot.reserved and 0 not in depot.docking
    again = depot.hand_out("connector", types, near, 20.0, deliverer=0)
    assert again != first  # left alone ...
    depot.left(0)
    depot.reserved.clear()
    later = 10.0 + world.params.docking.shun_time + 1.0
    assert depot.hand_out("connector", types, near, later, deliverer=0) == first  # ... a while


# -- docking ---------------------------------------------------------------------------------
def run_visit(world: PhysicsWorld, body, seconds: float) -> None:
    docking = world.crew.docking
    for _ in range(round(seconds / world.params.control.dt)):
        p = body.procedure
        if not isinstance(p, DepotVisit):
            return
        docking.step(body, p)
        tick(world, (body,))
    raise AssertionError(f"the depot visit did not end in {seconds} s")


def test_a_deliverer_docks_picks_up_and_returns_a_part():
    world = make_world()
    body = world.d_bodies[0]
    world.crew.docking.start_pickup(body, "connector", world.types, 0.0)
    part = body.procedure.part
    run_visit(world, body, 90.0)
    assert world.ledger.carried_part(0) == part
    assert world.welds.is_active(world.data, body.weld)
    events = world.crew.journal.log.events
    pickup = [e for e in events if e["event"] == "pickup"]
    assert len(pickup) == 1 and pickup[0]["part"] == part
    assert pickup[0]["gate_mm"] <= 1e3 * world.params.docking.pickup_gate
    dock = np.asarray(world.depot.dispenser(part).dock[:2])
    assert np.linalg.norm(world.senses.bases[body.k][:2] - dock) > world.params.docking.backed_out
    assert world.depot.docking == {}
    world.crew.docking.start_return(body, part, float(world.data.time))
    run_visit(world, body, 90.0)
    assert world.ledger.status[part] == DEPOT and world.ledger.carried_part(0) is None
    assert not world.welds.is_active(world.data, body.weld)
    back = [e for e in world.crew.journal.log.events if e["event"] == "return"]
    assert len(back) == 1 and back[0]["offset_mm"] <= 1e3 * world.params.docking.pickup_gate


def test_a_hub_let_go_on_its_rails_comes_to_rest_on_them():
    """Portal seed 0 stalled at 20/29: connector 3, let go by a deliverer still docking at
    3 cm/s, rolled on its rails (no rolling friction) to the wall, back out and off their
    open end, while the ledger kept it in the depot. It now stops within the pick-up gate."""
    world = make_world()
    m, d = world.model, world.data
    hub = a_hub(world)
    disp = world.depot.dispenser(hub)
    body = world.parts.body(hub)
    dof = m.jnt_dofadr[m.body_jntadr[body]]
    wake_body(m, d, body)
    d.qvel[dof:dof + 2] = 0.03 * np.asarray(disp.inward)
    for _ in range(round(20.0 / world.params.control.dt)):
        tick(world)
    off = world.parts.pose(hub).pos - np.asarray(disp.rest.pos)
    assert np.linalg.norm(off) < world.params.docking.pickup_gate
    assert np.linalg.norm(d.qvel[dof:dof + 6]) < 1e-3


def test_a_deliverer_passing_a_dispenser_does_not_hook_on_its_pegs():
    """Where deliverer2 of a-bridge-3d seed 5 stood for good (its fork hooked between a
    dispenser's pegs, pinned while commanded at full speed): it now drives out to the
    staging pose it was heading for."""
    world = PhysicsWorld(load_structure("a-bridge-3d"), PhysicsConfig(), np.random.default_rng(5))
    assert not world.begin().over
    body = world.d_bodies[2]
    move_base(world, body.k, (-0.23, -7.71))  # inside the keep-out box of the south wall
    staging = np.array([2.5, -9.46, math.pi / 2])
    world.crew.navigator.go(body, (Goal.STAGING, 217, 0), staging, tol=0.25, yaw_tol=math.pi)
    assert drive_to(world, body, 30.0)
    m = world.model
    for r in world.scene.deliverers:
        fork = m.geom(f"{r.names.prefix}fork_front_left").id
        assert m.geom_contype[fork] == m.geom_conaffinity[fork] == 0


# -- the hand-over ---------------------------------------------------------------------------
def test_an_assembler_takes_a_part_from_a_deliverer_beside_it():
    world = make_world()
    assembler, deliverer = world.a_bodies[0], world.d_bodies[0]
    part = a_hub(world)
    put_in(world, part, deliverer.robot.holder_site_id, deliverer.robot.holder_body_id,
           deliverer.weld)
    world.ledger.dispense_part(part, 0)
    handover, nav = world.crew.handover, world.crew.navigator
    meet = handover.meet_pose(world.senses.bases[0][:2], taken=[])
    offset = np.linalg.norm(meet[:2] - world.senses.bases[0][:2])
    assert offset == pytest.approx(world.params.handover.offset)
    nav.go(deliverer, (Goal.MEET, 0), meet)
    assert drive_to(world, deliverer, 60.0)
    assert handover.close(deliverer.k, 0)
    handover.begin(assembler, deliverer, part, float(world.data.time))
    for _ in range(1500):
        p = assembler.procedure
        if p is None:
            break
        if isinstance(p, Grasp):
            handover.step(assembler, p, world.arms[0], deliverer)
        handover.given(deliverer, assembler)
        tick(world, (assembler,))
    assert assembler.procedure is None and deliverer.procedure is None
    assert world.ledger.held_part(0) == part and world.ledger.status[part] == HELD
    assert world.welds.is_active(world.data, assembler.weld)
    assert not world.welds.is_active(world.data, deliverer.weld)
    ev = [e for e in world.crew.journal.log.events if e["event"] == "handover"]
    assert len(ev) == 1 and ev[0]["gate_mm"] <= 1e3 * world.params.handover.grasp_gate


def test_meeting_places_keep_clear_of_what_is_taken():
    world = make_world()
    handover = world.crew.handover
    a = world.senses.bases[0][:2]
    first = handover.meet_pose(a, taken=[])
    second = handover.meet_pose(a, taken=[first[:2]])
    clearance = world.params.navigation.robot_clearance
    assert np.linalg.norm(second[:2] - first[:2]) > clearance
    assert np.linalg.norm(second[:2] - a) == pytest.approx(world.params.handover.offset)


# -- placement -------------------------------------------------------------------------------
def place_a_grounded_hub(world: PhysicsWorld, ticks: int) -> tuple[int, int]:
    """A hub in assembler 0's hand, driven to its place for node:0 (grounded: placeable
    first), its placement run until it ends; (part, slot)."""
    body, arm = world.a_bodies[0], world.arms[0]
    part = a_hub(world)
    slot = world.truss.slot_index("node:0")
    put_in(world, part, body.robot.holder_site_id, body.robot.holder_body_id, body.weld)
    world.ledger.dispense_part(part, 0)
    world.ledger.hand_over(0, 0)
    placing, nav = world.crew.placing, world.crew.navigator
    stand = placing.stand_pose(arm, slot, 0, taken=[])
    nav.go(body, (Goal.SLOT, slot, 0), stand)
    assert drive_to(world, body, 60.0)
    placing.begin(body, part, slot, float(world.data.time))
    for _ in range(ticks):
        p = body.procedure
        if p is None:
            break
        placing.step(body, p, arm, lambda skip: stand)
        tick(world, (body,))
    assert body.procedure is None, "the placement did not end"
    return part, slot


def test_an_assembler_stands_reaches_and_welds_a_grounded_hub():
    world = make_world()
    body = world.a_bodies[0]
    part, slot = place_a_grounded_hub(world, 3000)
    assert world.ledger.status[part] == PLACED and world.ledger.slot_placed[slot]
    ev = [e for e in world.crew.journal.log.events if e["event"] == "placed"]
    assert len(ev) == 1 and ev[0]["position_error_mm"] <= 1e3 * world.params.placement.gate
    assert not world.welds.is_active(world.data, body.weld)  # the hand let go
    grounded = world.parts.own_welds[part]
    assert world.welds.is_active(world.data, grounded)
    assert world.model.eq_obj1id[grounded] == 0  # welded to the world
    for _ in range(100):  # and it stays where it was designed
        tick(world)
    designed = world.scene.designed_pose("node:0")
    assert np.linalg.norm(world.parts.pose(part).pos - designed.pos) < 5e-4
    assert body.placed_slot == slot


def test_an_assembler_gives_a_slot_up_that_no_place_brings_into_the_gate(monkeypatch):
    """A part that never comes into the gate, from any of `stand_tries` places: the
    placement ends with the part still in hand (no fault, no weld), the assembler stays
    where it stands, and its agent's next observation names the slot."""
    world = make_world()
    body, placing = world.a_bodies[0], world.crew.placing
    monkeypatch.setattr(world.crew.structure, "gate",
                        lambda pose, designed, is_link: GateResult(False, 0.02, 0.0))
    part, slot = place_a_grounded_hub(world, 20000)
    tries = world.params.placement.stand_tries
    assert placing.tally.given_up == 1 and placing.tally.stand_changes == tries - 1
    assert world.ledger.status[part] == HELD and not world.ledger.slot_placed[slot]
    assert world.welds.is_active(world.data, body.weld)  # still in the hand
    ev = [e for e in world.crew.journal.log.events if e["event"] == "placement_given_up"]
    assert len(ev) == 1 and ev[0]["slot"] == "node:0" and ev[0]["places"] == tries
    assert not [e for e in world.crew.journal.log.events if e["event"] == "placed"]
    assert np.allclose(body.hold, world.senses.bases[body.k], atol=1e-3)  # where it stands
    assert body.tried_from == {slot: tries}  # (tried again, from the places after these)
    every = world.params.control.decide_every
    world.tick = every * (world.tick // every + 1)  # (a decision tick)
    seen = world._observe_assemblers()[0]
    assert seen.unplaceable_slot == slot and seen.held == "connector"
    assert world._observe_assemblers()[0].unplaceable_slot is None  # (said once)


def test_a_place_to_stand_keeps_clear_of_what_is_taken():
    world = make_world()
    placing, arm = world.crew.placing, world.arms[0]
    slot = world.truss.slot_index("node:1")
    first = placing.stand_pose(arm, slot, 0, taken=[])
    other = placing.stand_pose(arm, slot, 0, taken=[first[:2]])
    skipped = placing.stand_pose(arm, slot, 1, taken=[])
    clearance = world.params.navigation.robot_clearance
    assert np.linalg.norm(other[:2] - first[:2]) >= clearance
    assert not np.allclose(skipped, first)
    target, _ = world.crew.structure.target(slot)
    for pose in (first, other, skipped):  # each faces the slot
        heading = math.atan2(target[1] - pose[1], target[0] - pose[0])
        assert abs(math.remainder(pose[2] - heading, 2 * math.pi)) < 1e-9



# -- decentralized in fact -----------------------------------------------------------------
def move_base(world: PhysicsWorld, k: int, xy) -> None:
    adr = world.bodies[k].robot.base_qpos_adr
    world.data.qpos[adr[0]], world.data.qpos[adr[1]] = xy
    mujoco.mj_forward(world.model, world.data)
    world._sense()


def test_a_place_to_stand_depends_only_on_what_the_robot_senses_and_hears():
    """Another assembler standing on the best place is avoided when sensed; beyond the
    sensing radius and out of earshot it is not known; its private goal never is."""
    world = make_world(assemblers=2, deliverers=1)
    orders, body = world.crew.orders, world.a_bodies[0]
    other = world.a_bodies[1]
    slot = world.truss.slot_index("node:1")
    here = world.senses.bases[0][:2].copy()
    far = here + np.array([0.0, -30.0])
    move_base(world, 1, far)
    free = orders.stand(body, slot, 0)  # with no one about
    move_base(world, 1, free[:2])  # stands on it, near: sensed
    assert np.linalg.norm(free[:2] - here) < world.params.sensing.radius
    assert not np.allclose(orders.stand(body, slot, 0), free)
    move_base(world, 1, far)  # far away, and going to that place
    orders.nav.go(other, (Goal.SLOT, slot, 0), free)
    orders.comm_range = 5.0  # out of earshot: its announced place is not heard ...
    assert np.allclose(orders.stand(body, slot, 0), free)
    orders.comm_range = 40.0  # ... in earshot, it is
    assert not np.allclose(orders.stand(body, slot, 0), free)
    other.nav = type(other.nav)()  # a robot that announces nothing takes nothing
    assert np.allclose(orders.stand(body, slot, 0), free)
