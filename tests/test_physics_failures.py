"""Robots that fail in the physics world (Sec. IV-A): the same agents detect it themselves,
the failed robot stays a body that no longer moves, and whatever it held is let go and lost:
mid-hand-over and mid-placement leave no half-made state, and a deliverer that fails in a
dock leaves that dispenser blocked."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from trussim.controllers.virtual_centre import FAILURE_TIMEOUT
from trussim.envs import runner
from trussim.envs.failures import parse_failure
from trussim.envs.ledger import CARRIED, HELD, LOST
from trussim.envs.physics.docking import DepotVisit
from trussim.envs.physics.handover import GiveOver, Grasp
from trussim.envs.physics.placement import Placement
from trussim.models.truss import load_structure

PORTAL = Path(__file__).resolve().parent / "data" / "portal.toml"

pytestmark = pytest.mark.slow


def _world(assemblers=3, deliverers=2, failures=(), max_time=1500.0):
    from trussim.envs.physics import PhysicsConfig, PhysicsWorld

    config = PhysicsConfig(assemblers=assemblers, deliverers=deliverers, max_time=max_time,
                           failures=tuple(parse_failure(f) for f in failures))
    return PhysicsWorld(load_structure(PORTAL), config, np.random.default_rng(0))


def _until(world, moment, limit=200_000):
    """Rounds of the build until `moment(world)` holds (the world is then between rounds)."""
    step = world.begin()
    for _ in range(limit):
        if step.over:
            raise AssertionError(f"the build ended first: {step.reason}")
        if moment(world):
            return
        step = runner._round(world)
    raise AssertionError("the moment never came")


def _finish(world, rounds=200_000):
    """The rest of the build: rounds to its end, and its result."""
    step = runner._round(world)
    for _ in range(rounds):
        if step.over:
            break
        step = runner._round(world)
    return world.finish(step.reason)


def test_a_failed_assembler_is_detected_by_its_neighbours_and_stays_put():
    world = _world(failures=("assembler:0@100",))
    result = world.run()
    s = result.summary
    assert s["completed"], s.get("reason")
    (f,) = s["failures"]
    assert f["detected_at"] == pytest.approx(100.0 + FAILURE_TIMEOUT, abs=0.11)
    assert all(world.assembler_agents[i].roster.gone == {0} for i in (1, 2))
    t, H = result.trace["t"], result.trace["H"]
    assert H[(t >= 100.0) & (t < 101.0)].max() > 0.3
    assert f["recovery_time"] is not None and f["recovery_time"] < 30.0
    # it stopped where it failed, a body the others drove round
    positions = result.trace["positions"][:, 0]
    moved = np.linalg.norm(positions[t > 101.0] - positions[np.argmax(t >= 101.0)], axis=1)
    assert moved.max() < 0.05


def test_a_deliverer_failing_mid_handover_loses_the_part_and_the_assembler_lets_it_be():
    world = _world()
    _until(world, lambda w: any(isinstance(b.procedure, GiveOver) for b in w.d_bodies))
    body = next(b for b in world.d_bodies if isinstance(b.procedure, GiveOver))
    part, partner = body.procedure.part, world.a_bodies[body.procedure.assembler]
    world.fail_robot(body.name, float(world.data.time))
    steps = [runner._round(world) for _ in range(25)]  # half a second
    assert world.ledger.status[part] == LOST
    assert not world.data.eq_active[body.weld]  # the cradle let go
    # the assembler sees the part gone from the cradle and draws its arm back
    assert partner.procedure is None or partner.procedure.stage.value == "retract"
    assert world.ledger.held_part(partner.index) is None
    world.ledger.check()
    # (no spares in the physics world yet: the lost part ends the build)
    assert steps[0].over and steps[0].reason.startswith("out of parts")
    assert world.finish(steps[0].reason).summary["parts_lost"] == 1


def test_an_assembler_failing_mid_placement_drops_its_part_which_is_lost():
    world = _world()
    _until(world, lambda w: any(isinstance(b.procedure, Placement) for b in w.a_bodies))
    body = next(b for b in world.a_bodies if isinstance(b.procedure, Placement))
    part = world.ledger.held_part(body.index)
    assert part is not None
    world.fail_robot(body.name, float(world.data.time))
    z0 = float(world.parts.pose(part).pos[2])
    result = _finish(world)
    assert world.ledger.status[part] == LOST and world.ledger.slot[part] == -1
    assert not world.data.eq_active[body.weld]  # the hand let go
    assert float(world.parts.pose(part).pos[2]) < z0  # and the part fell
    assert result.summary["failures"][0]["lost_part"] == part
    world.ledger.check()


def test_an_assembler_failing_mid_grasp_leaves_the_part_on_the_cradle():
    world = _world()
    _until(world, lambda w: any(isinstance(b.procedure, Grasp) and
                                w.ledger.carried_part(b.procedure.deliverer) is not None
                                for b in w.a_bodies))
    body = next(b for b in world.a_bodies if isinstance(b.procedure, Grasp))
    j = body.procedure.deliverer
    part = world.ledger.carried_part(j)
    world.fail_robot(body.name, float(world.data.time))
    for _ in range(50):  # a second of the build
        runner._round(world)
    # the deliverer still carries it (its cradle weld holds), the failed hand holds nothing
    assert world.ledger.status[part] in (CARRIED, HELD)
    assert world.ledger.status[part] == CARRIED or world.ledger.holder[part] != body.index
    assert world.ledger.held_part(body.index) is None
    world.ledger.check()


def test_a_deliverer_failing_in_a_dock_blocks_that_dispenser():
    world = _world()
    _until(world, lambda w: any(isinstance(b.procedure, DepotVisit) and b.index in
                                w.depot.docking for b in w.d_bodies))
    body = next(b for b in world.d_bodies if isinstance(b.procedure, DepotVisit)
                and b.index in world.depot.docking)
    dock = world.depot.docking[body.index]
    world.fail_robot(body.name, float(world.data.time))
    for _ in range(50):
        runner._round(world)
    # the depot no longer offers that dispenser (nor any too close to its dock)
    assert world.depot.docking.get(body.index) == dock
    assert not world.depot.dock_clear(dock)
    assert body.k in world.failed


def test_a_spare_replaces_a_part_lost_with_a_failed_deliverer():
    from trussim.envs.physics import PhysicsConfig, PhysicsWorld

    config = PhysicsConfig(assemblers=3, deliverers=2, max_time=1500.0, spares=1,
                           failures=(parse_failure("deliverer:0@120"),
                                     parse_failure("assembler:1@160")))
    world = PhysicsWorld(load_structure(PORTAL), config, np.random.default_rng(0))
    s = world.run().summary
    assert s["completed"], s.get("reason")
    assert s["parts_lost"] == 1 and s["spares"] == 1
    by_robot = {f["robot"]: f for f in s["failures"]}
    assert by_robot["deliverer0"]["lost_part"] is not None
    assert by_robot["assembler1"]["detected_at"] == pytest.approx(160.0 + FAILURE_TIMEOUT,
                                                                  abs=0.11)
    assert s["max_position_error_mm"] < 0.1
    world.ledger.check()
    # every slot holds a part of its type: a spare made up for the lost one
    placed = world.ledger.status == 3
    assert placed.sum() == world.ledger.total and world.ledger.all_placed()
    lost_type = world.ledger.part_type[by_robot["deliverer0"]["lost_part"]]
    of_type = world.ledger.part_type == lost_type
    assert placed[of_type].sum() == (world.ledger.slot_type == lost_type).sum()


def test_a_placement_just_before_a_failure_is_heard_by_the_neighbours():
    """Assembler 0 decides on a placement it has just finished and fails 0.01 s later, before
    the others' next decision: what it said then is still heard, so the neighbours know the
    slot is filled (cut off at once, such a slot was later placed again by the robot that
    took the region over: a ConservationError in a-bridge-3d 4 + 4, seed 1, --fail
    assembler:1@900)."""
    world = _world(max_time=1500.0)
    _until(world, lambda w: w.a_bodies[0].placed_slot is not None)
    slot = world.a_bodies[0].placed_slot
    while world.a_bodies[0].placed_slot is not None:  # (until its agent has decided on it)
        runner._round(world)
    world.fail_robot("assembler0", at=world.senses.t + 0.01)
    for _ in range(50):  # (a few decisions: agents at 10 Hz, rounds at 50 Hz)
        runner._round(world)
    assert 0 in world.quiet
    assert all(slot in a.known_placed for a in world.assembler_agents[1:])
