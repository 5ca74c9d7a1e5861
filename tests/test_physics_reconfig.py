"""Reconfiguration in MuJoCo (Sec. IV-C): the portal (29 parts) made into portal-b (a corner
hub and its three links and a diagonal out, the other diagonal in) by 2 + 2 robots.

The removal skill welds the part to the hand before any structure weld is released, the
world refuses a removal that would cut a part off the ground, and every removal's effect on
the standing parts is measured on parts that are awake."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from trussim.cli import main
from trussim.controllers.messages import Command
from trussim.envs.ledger import DEPOT, PLACED
from trussim.envs.physics import PhysicsConfig, PhysicsWorld
from trussim.envs.physics.bodies import Goal
from trussim.envs.physics.removal import Removal, RemoveStage
from trussim.envs.states import STATE_SPEC, Switch, model_from_bytes
from trussim.envs.welds import placement_gate
from trussim.envs.world import Team
from trussim.models.parts import Pose
from trussim.models.reconfig import SlotKind, reconfiguration
from trussim.models.truss import load_structure
from trussim.render.replay import PhysicsReplay
from trussim.render.runs import open_run
from trussim.render.style import RELEASED_RGBA, REMOVE_RGBA

DATA = Path(__file__).resolve().parent / "data"
PORTAL, PORTAL_B = DATA / "portal.toml", DATA / "portal-b.toml"


def _world(seed: int = 0, **config) -> PhysicsWorld:
    rb = reconfiguration(load_structure(PORTAL), load_structure(PORTAL_B))
    cfg = PhysicsConfig(assemblers=2, deliverers=2, max_time=900.0, **config)
    return PhysicsWorld(rb.union, cfg, np.random.default_rng(seed), rebuild=rb)


@pytest.fixture(scope="module")
def rebuilt():
    """One whole reconfiguration from the portal standing at its designed pose."""
    world = _world()
    return world, world.run()


def _slot(world: PhysicsWorld, key: str) -> int:
    return world.truss.slot_index(key)


def test_the_structure_stands_welded_at_reset():
    world = _world()
    assert not world.begin().over
    ledger, rb = world.ledger, world.rebuild
    assert set(np.flatnonzero(ledger.slot_placed)) == set(rb.start)
    # each of the portal's links welded to both its hubs, each grounded hub to the world
    links = [k for k in rb.start if len(world.truss.slots[k].nodes) == 2]
    grounded = [k for k in rb.start if len(world.truss.slots[k].nodes) == 1
                and world.truss.slots[k].nodes[0] in world.truss.grounded]
    assert len(world.welds.active_ids(world.data)) == 2 * len(links) + len(grounded)
    # the recorded first state holds those welds: a replay starts from the same structure
    model = model_from_bytes(world.crew.recorder.scene_mjb)
    replay = mujoco.MjData(model)
    mujoco.mj_setState(model, replay, world.crew.recorder.initial_state, STATE_SPEC)
    assert (replay.eq_active == world.data.eq_active).all()
    # the depot holds only the part to add
    stock = dict(zip(world.types, ledger.stock(), strict=True))
    assert stock == {"connector": 0, "side": 0, "diagonal": 1}
    assert (ledger.status[list(rb.start)] == PLACED).all()


def test_removal_refused_where_it_would_cut_a_part_off():
    world = _world()
    world.begin()
    ledger, removing = world.ledger, world.crew.removing
    hub = _slot(world, "node:5")
    # two of the corner hub's three links out (in the ledger): it hangs by the third
    for key in ("edge:4-5", "edge:5-11"):
        ledger.take_out(0, _slot(world, key))
        ledger.pass_to(0, 0)
        ledger.restock(0)
    assert "cut a standing part off" in removing.refusal(_slot(world, "edge:2-5"))
    assert removing.refusal(hub) is None  # (the hub itself may come out)
    assert "stays" in removing.refusal(_slot(world, "edge:0-3"))
    active = world.data.eq_active.copy()
    body = world.a_bodies[0]
    assert not removing.begin(body, _slot(world, "edge:2-5"), 0.0)
    assert body.procedure is None and (world.data.eq_active == active).all()
    assert world.crew.journal.log.events[-1]["event"] == "removal_refused"
    assert removing.tally.refused == 1


def test_the_drift_check_sees_a_part_that_moved():
    """The 1 mm rule can fail: a standing part 2 mm from where it was before the release."""
    world = _world()
    world.begin()
    removing = world.crew.removing
    standing = np.flatnonzero(world.ledger.slot_placed)
    bodies = np.array([world.parts.body(world.crew.structure.part_in(int(k)))
                       for k in standing])
    before = world.data.xpos[bodies].copy()
    before[3, 2] += 0.002
    r = Removal(0, int(standing[0]), 0.0, RemoveStage.SETTLE, released_at=0.0,
                watched=bodies, before=before)
    removing._measure(world.a_bodies[0], r)
    event = world.crew.journal.log.events[-1]
    assert event["event"] == "removal_settled" and not event["within"]
    assert event["drift_mm"] == pytest.approx(2.0, abs=0.01)


def test_an_assembler_giving_a_part_away_stays_where_it_stands():
    """Its place to stand given up (another robot pressed it off) while its agent says
    'give' with a waiting place it does not drive to: it holds where it is, not at an older
    holding pose (driven to straight, that once took a base into the A-bridge)."""
    world = _world()
    world.begin()
    world.observe(Team.ASSEMBLERS)  # (the robots sense where they stand)
    body = world.a_bodies[0]
    here = world.senses.bases[body.k].copy()
    body.hold = here + np.array([-3.0, 0.0, 0.0])  # where it waited long ago
    world.crew.placing.blocked(body)
    world.crew.orders.assembler(body, Command(goal=here[:2] + 2.0, action="give",
                                              target=(0,)))
    assert body.nav.goal is Goal.HOLD
    np.testing.assert_allclose(body.nav.pose, here)


def test_a_reconfiguration_completes_to_the_design(rebuilt):
    world, result = rebuilt
    s, rb = result.summary, world.rebuild
    assert s["completed"], s.get("reason")
    r = s["reconfiguration"]
    assert r["work_done"] == r["work_required"] == 6
    assert r["removals"] == r["taken_out"] == 5 and r["removals_refused"] == 0
    # parts conserved: kept + moved + returned = what stood; moved + from the depot = added
    assert r["kept"] + r["moved"] + r["returned"] == len(rb.start)
    assert r["moved"] + r["from_depot"] == rb.counts()["added"]
    counts = world.ledger.counts()
    assert counts["placed"] == len(rb.goal) and counts["lost"] == 0
    assert counts["placed"] + counts["depot"] == world.ledger.part_type.size
    # every slot of portal-b holds a part of its type within the placement gate of its
    # designed pose (judged against the design, not another build), and no other slot
    for k, slot in enumerate(world.truss.slots):
        hit = np.flatnonzero((world.ledger.slot == k) & (world.ledger.status == PLACED))
        assert bool(hit.size) == (k in rb.goal), slot.key
        if hit.size:
            part = int(hit[0])
            assert world.types[world.ledger.part_type[part]] == slot.part_type
            pose = Pose.of_body(world.data, world.parts.body(part))
            designed = world.scene.designed_pose(slot.key)
            link = len(slot.nodes) == 2
            gate = placement_gate(pose, designed if link else Pose(designed.pos, pose.quat),
                                  link)
            assert gate.ok, (slot.key, gate)
    kept = {world.truss.slots[k].key for k in np.flatnonzero(rb.mask(SlotKind.KEPT))}
    removed = [e["slot"] for e in result.events if e["event"] == "removed"]
    assert sorted(removed) == sorted(world.truss.slots[k].key
                                     for k in np.flatnonzero(rb.mask(SlotKind.REMOVED)))
    assert not kept & set(removed)
    assert all(e["slot"] in kept or world.truss.slot_index(e["slot"]) in rb.goal
               for e in result.events if e["event"] == "placed")


def test_welds_released_only_after_the_hand_holds_the_part(rebuilt):
    world, result = rebuilt
    states = result.states
    kinds, ticks = states["weld_kind"], states["weld_tick"]
    obj1, obj2 = states["weld_obj1"], states["weld_obj2"]
    removed = [e for e in result.events if e["event"] == "removed"]
    assert removed
    for e in removed:
        body = world.parts.body(e["part"])
        at = np.flatnonzero(ticks == round(e["t"] / world.params.control.dt))
        rows = [(str(kinds[i]), int(obj1[i]), int(obj2[i])) for i in at]
        hand = [n for n, (kind, _, b2) in enumerate(rows)
                if kind == Switch.HAND.value and b2 == body]
        released = [n for n, (kind, _, _) in enumerate(rows) if kind == Switch.RELEASE.value]
        assert hand and released and hand[0] < min(released), rows
        assert e["gate_mm"] <= 1e3 * world.params.removal.grasp_gate
        assert e["welds_released"] >= 1


def test_every_removal_is_measured_on_awake_parts_within_1_mm(rebuilt):
    _, result = rebuilt
    settled = [e for e in result.events if e["event"] == "removal_settled"]
    r = result.summary["reconfiguration"]
    assert len(settled) == r["removals"] == 5
    assert all(e["asleep"] == 0 and e["within"] for e in settled)
    assert r["asleep_at_drift_check"] == 0 and r["removals_over_drift_limit"] == 0
    assert 0 < r["max_removal_drift_mm"] <= 1.0
    assert r["max_removal_drift_mm"] == pytest.approx(max(e["drift_mm"] for e in settled))


def test_the_standing_structure_sleeps_so_waking_matters():
    """Before any removal the standing parts fall asleep: a drift measured on them without
    waking them would read 0 whatever happened."""
    world = _world()
    world.begin()
    mujoco.mj_step(world.model, world.data, nstep=750)  # 3 s of physics
    standing = [world.parts.body(world.crew.structure.part_in(int(k)))
                for k in np.flatnonzero(world.ledger.slot_placed)]
    asleep = world.data.tree_asleep[world.model.body_treeid[standing]] >= 0
    assert asleep.mean() > 0.5


def test_physics_reconfiguration_from_a_structure_and_from_a_run(tmp_path, capsys):
    """--from STRUCTURE builds it first in the same run; --from RUN_DIR of a physics run
    starts from where that run left its parts. Both to the design, parts conserved."""
    first = tmp_path / "b"
    assert main(["build", "--from", str(PORTAL), "--to", str(PORTAL_B), "--world",
                 "physics", "--assemblers", "2", "--deliverers", "2", "--out", str(first),
                 "--max-time", "1500", "--quiet"]) == 0
    s = json.loads((first / "summary.json").read_text())
    r = s["reconfiguration"]
    assert r["built_first"] and r["first_build_time"] > 0
    assert r["work_done"] == r["work_required"] == 6
    assert s["max_position_error_mm"] <= 5.0
    info = json.loads((first / "run.json").read_text())
    assert info["reconfiguration"]["built_first"] is True
    _check_removals_drawn(first, r["first_build_time"])
    capsys.readouterr()
    back = tmp_path / "a"
    assert main(["build", "--from", str(first), "--to", str(PORTAL), "--world", "physics",
                 "--assemblers", "2", "--deliverers", "2", "--out", str(back),
                 "--max-time", "900", "--quiet"]) == 0
    s = json.loads((back / "summary.json").read_text())
    r = s["reconfiguration"]
    assert "built_first" not in r and r["removals"] == 1  # (the diagonal 1-3 out)
    assert r["work_done"] == r["work_required"] == 6
    assert r["max_removal_drift_mm"] <= 1.0
    pose = json.loads((back / "final_pose.json").read_text())
    assert len(pose) == 29 and all(e["placed"] for e in pose.values())


def _halos(replay, tau: float) -> tuple[int, int]:
    """How many removal halos and released-weld marks the video draws at tau."""
    i = replay.apply(tau)
    scene = mujoco.MjvScene(replay.model, maxgeom=4000)
    replay.decorate(scene, tau, i)
    colours = [tuple(np.round(scene.geoms[g].rgba, 3)) for g in range(scene.ngeom)]
    return (colours.count(tuple(np.round(np.float32(REMOVE_RGBA), 3))),
            colours.count(tuple(np.round(np.float32(RELEASED_RGBA), 3))))


def _check_removals_drawn(folder: Path, switch_at: float) -> None:
    """The video shows the parts to come out in their colour once the portal stands, the
    welds each removal released for a moment, and nothing of either at the end."""
    run = open_run(folder)
    replay = PhysicsReplay(run, caption=False)
    removed = [e for e in run.events() if e["event"] == "removed"]
    assert _halos(replay, switch_at / 2) == (0, 0)  # (the portal is still being built)
    assert _halos(replay, switch_at + 0.5)[0] == 5
    first = removed[0]
    halos, marks = _halos(replay, first["t"] + 0.5)
    assert halos == 4 and marks == (1 if first["slot"].startswith("node") else 2)
    assert _halos(replay, replay.t1) == (0, 0)


def test_a_physics_reconfiguration_refuses_what_it_cannot_run(tmp_path, capsys):
    kinematic = tmp_path / "k"
    assert main(["build", str(PORTAL), "--out", str(kinematic), "--quiet"]) == 0
    out = tmp_path / "r"
    for argv, needle in (
            (["--from", str(kinematic), "--to", str(PORTAL_B)], "holds no poses of parts"),
            ([str(PORTAL), "--to", str(PORTAL_B), "--switch-at", "50"],
             "kinematic world only")):
        capsys.readouterr()
        assert main(["build", *argv, "--world", "physics", "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], (argv, err)
        assert not out.exists()


def test_the_depot_takes_back_what_came_out(rebuilt):
    world, result = rebuilt
    returned = [e["part"] for e in result.events if e["event"] == "return"]
    r = result.summary["reconfiguration"]
    assert len(returned) == r["returned"]
    assert all(world.ledger.status[p] == DEPOT for p in returned)
