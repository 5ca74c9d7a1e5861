"""Reconfiguration (Sec. IV-C) in the kinematic world: the two structures matched slot by slot,
Eq. 16 per slot, the removal rules, both state machines' new transitions, and whole
reconfigurations that end as the new structure with every part accounted for."""

import json

import numpy as np
import pytest

import trussim
from trussim.cli import main
from trussim.controllers.construction import BuildRules, grounded_parts
from trussim.envs.ledger import PartLedger
from trussim.envs.runfolder import read_events
from trussim.errors import ConfigError
from trussim.models.reconfig import SlotKind, reconfiguration
from trussim.models.truss import LinkType, Truss, load_structure
from trussim.render.runs import open_run


@pytest.fixture(scope="module")
def a_to_m():
    return reconfiguration(load_structure("a-bridge"), load_structure("m-bridge"))


def _rules(rb):
    return BuildRules(rb.union, "auto", start=rb.start, removed=rb.start - rb.goal)


def test_the_bridges_are_matched_slot_by_slot(a_to_m):
    assert a_to_m.counts() == {"kept": 135, "removed": 21, "added": 34}
    rb3 = reconfiguration(load_structure("a-bridge-3d"), load_structure("m-bridge-3d"))
    assert rb3.counts() == {"kept": 213, "removed": 27, "added": 50}
    hubs = np.array([s.is_node for s in rb3.union.slots])
    kept = rb3.mask(SlotKind.KEPT)
    # 26 of the 62 shared hubs change degree (hence weight) and are still no work
    assert (kept & hubs).sum() == 62
    assert (kept & hubs & (rb3.source_weight != rb3.target_weight)).sum() == 26
    density = rb3.difference_density(2, alpha=1.0)
    assert np.all(density.weights[kept] == 0.0)
    assert np.all(density.weights[~kept] > 0.0)


def test_the_difference_density_is_eq_16_slot_by_slot(a_to_m):
    added, removed = a_to_m.mask(SlotKind.ADDED), a_to_m.mask(SlotKind.REMOVED)
    d1 = a_to_m.difference_density(2, alpha=1.0)
    d3 = a_to_m.difference_density(2, alpha=3.0)
    np.testing.assert_array_equal(d1.weights[added], a_to_m.target_weight[added])
    np.testing.assert_array_equal(d1.weights[removed], a_to_m.source_weight[removed])
    np.testing.assert_array_equal(d3.weights[removed], 3.0 * a_to_m.source_weight[removed])
    np.testing.assert_array_equal(d3.weights[added], d1.weights[added])
    # the floor is its own: the target's fraction of this density's Gaussian mass
    assert d1.floor == pytest.approx(0.02 * d1.weights.sum() / d1.site.volume)
    with pytest.raises(ConfigError, match="alpha"):
        a_to_m.difference_density(2, alpha=0.0)


def _shifted(truss: Truss, dx: float, name: str) -> Truss:
    return Truss(name, truss.nodes + np.array([dx, 0.0, 0.0]), truss.edges, truss.edge_types,
                 dict(truss.link_types), truss.grounded)


def test_structures_that_do_not_share_a_site_or_the_ground_are_refused():
    a = load_structure("a-bridge")
    with pytest.raises(ConfigError, match="another site"):
        reconfiguration(a, _shifted(a, 50.0, "far"))
    with pytest.raises(ConfigError, match="no grounded node in common"):
        reconfiguration(a, _shifted(a, 0.5, "beside"))
    other = dict(a.link_types)
    other["side"] = LinkType("side", 1.0, 0.01)
    changed = Truss("other-side", a.nodes, a.edges, a.edge_types, other, a.grounded)
    with pytest.raises(ConfigError, match="link type 'side' differs"):
        reconfiguration(a, changed)


def test_cli_refuses_a_reconfiguration_it_cannot_run(tmp_path, capsys):
    out = tmp_path / "r"
    for argv, needle in ((["--from", "a-bridge"], "--from needs --to"),
                         (["--to", "m-bridge"], "--to needs --from"),
                         (["a-bridge", "--from", "a-bridge", "--to", "m-bridge"], "once"),
                         (["--from", "a-bridge", "--to", "a-bridge"], "nothing to reconfigure"),
                         (["a-bridge", "--to", "m-bridge", "--switch-at", "9", "--world",
                           "physics"], "kinematic world only"),
                         (["--from", "a-bridge", "--to", "m-bridge", "--order", "connected"],
                          "order connected"),
                         (["--from", "a-bridge", "--to", "m-bridge", "--alpha", "-1"],
                          "--alpha"),
                         (["--from", str(tmp_path), "--to", "m-bridge"], "not a run folder")):
        assert main(["build", *argv, "--out", str(out), "--quiet"]) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], (argv, err)
        assert not out.exists()


def test_a_common_slot_is_never_removable(a_to_m):
    """'Take everything down and rebuild' is not a reconfiguration: whatever is done, no slot
    both structures hold may come out."""
    rules = _rules(a_to_m)
    kept = np.flatnonzero(a_to_m.mask(SlotKind.KEPT))
    everything = frozenset(np.flatnonzero(a_to_m.mask(SlotKind.REMOVED)).tolist())
    for done in (frozenset(), everything):
        assert not rules.removable_mask(done)[kept].any()
    with pytest.raises(ConfigError, match="must stand"):
        BuildRules(a_to_m.union, "auto", start=frozenset(), removed=frozenset(kept.tolist()))


def _hanging_hub():
    """A triangle on the ground (node 0 grounded) and, in the old structure, hub 2 hanging
    from it by link 1-2."""
    link = LinkType("side", 1.0, 0.01)
    nodes = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0.5, 0.75**0.5, 0]], dtype=float)
    source = Truss("chain", nodes, ((0, 1), (1, 2), (0, 3), (1, 3)), ("side",) * 4,
                   {"side": link}, (0,))
    target = Truss("stub", nodes[[0, 1, 3]], ((0, 1), (0, 2), (1, 2)), ("side",) * 3,
                   {"side": link}, (0,))
    return reconfiguration(source, target)


def test_a_removal_that_would_cut_a_part_off_the_ground_is_refused():
    """A triangle on the ground with a hub hanging from it by one link: the link holds the
    hub."""
    rb = _hanging_hub()
    rules = _rules(rb)
    keys = {s.key: k for k, s in enumerate(rb.union.slots)}
    removable = {rb.union.slots[k].key for k in np.flatnonzero(rules.removable_mask(frozenset()))}
    # hub 2 hangs by link 1-2: the hub may come out (the link holds at node 1), the link not
    assert removable == {"node:2"}
    assert rules.removable_mask(frozenset({keys["node:2"]}))[keys["edge:1-2"]]


def test_a_ledger_takes_parts_out_and_counts_where_they_went(a_to_m):
    rules = _rules(a_to_m)
    ledger = PartLedger(a_to_m.union, rules.types, start=a_to_m.start, goal=a_to_m.goal)
    assert ledger.work_total() == 55 and ledger.work_done() == 0 and not ledger.all_placed()
    out = int(np.flatnonzero(rules.removable_mask(frozenset()))[0])
    ledger.take_out(0, out)
    ledger.pass_to(0, 2)
    ledger.check()
    hole = next(k for k in np.flatnonzero(a_to_m.mask(SlotKind.ADDED))
                if rules.type_of[k] == rules.type_of[out])
    ledger.hand_over(2, 1)
    ledger.place(1, int(hole))
    ledger.check()
    reuse = ledger.reuse()
    assert reuse["moved"] == 1 and reuse["returned"] == 0 and reuse["taken_out"] == 1
    assert reuse["kept"] + reuse["moved"] + reuse["returned"] == len(a_to_m.start) - 0
    assert ledger.work_done() == 2


def _standing_over_time(rb, events):
    """Replay the events: each removal's slot kind, and the parts a removal cut off."""
    rules = _rules(rb)
    index = {s.key: k for k, s in enumerate(rb.union.slots)}
    standing = set(rb.start)
    kinds, cut = [], []
    for e in events:
        if e["event"] == "placed":
            standing.add(index[e["slot"]])
        elif e["event"] == "removed":
            k = index[e["slot"]]
            kinds.append(rb.kinds[k])
            before = grounded_parts(rules, standing) - {k}
            standing.discard(k)
            cut += sorted(before - grounded_parts(rules, standing))
    return standing, kinds, cut


@pytest.mark.parametrize(("source", "target"), [("a-bridge", "m-bridge"),
                                                ("m-bridge", "a-bridge")])
def test_a_reconfiguration_ends_as_the_new_structure(tmp_path, source, target):
    out = tmp_path / "run"
    summary = trussim.build(target, rebuild_from=source, assemblers=4, deliverers=4, seed=0,
                            out=out)
    assert summary["completed"], summary.get("reason")
    rb = reconfiguration(load_structure(source), load_structure(target))
    events = read_events(out / "events.jsonl")
    standing, kinds, cut = _standing_over_time(rb, events)
    assert standing == set(rb.goal)
    assert set(kinds) == {SlotKind.REMOVED} and len(kinds) == rb.counts()["removed"]
    assert cut == []
    r = summary["reconfiguration"]
    assert r["kept"] == rb.counts()["kept"]
    assert r["kept"] + r["moved"] + r["returned"] == len(rb.start)  # what stood
    assert r["moved"] + r["from_depot"] == rb.counts()["added"]  # what was added
    assert r["taken_out"] == rb.counts()["removed"]
    assert r["work_done"] == r["work_required"] == 55
    info = json.loads((out / "run.json").read_text())
    assert info["reconfiguration"]["to"]["name"] == target
    if source == "a-bridge":  # (the pictures: Fig. 9's difference density and regions)
        from trussim.render.plots import plot_run
        from trussim.render.topdown import TopDown

        written = {p.name for p in plot_run(out, tmp_path / "plots").written}
        assert {"difference.png", "demand.png"} <= written
        view = TopDown(open_run(out))
        np.testing.assert_array_equal(view.density.weights,
                                      rb.difference_density(2).weights)
        assert view.to_remove.sum() == rb.counts()["removed"]
    # every removal was asked for by a deliverer and its part collected
    counts = {k: sum(e["event"] == k for e in events) for k in ("removed", "collect")}
    assert counts["removed"] == counts["collect"] == rb.counts()["removed"]


def test_a_finished_run_folder_is_a_starting_structure(tmp_path):
    first = tmp_path / "a"
    trussim.build("a-bridge", assemblers=2, deliverers=2, out=first)
    summary = trussim.build("m-bridge", rebuild_from=first, assemblers=2, deliverers=2,
                            seed=1)
    assert summary["completed"] and summary["reconfiguration"]["from"] == "a-bridge"
    unfinished = tmp_path / "b"
    trussim.build("a-bridge", assemblers=2, deliverers=2, max_time=50.0, out=unfinished)
    with pytest.raises(ConfigError, match="did not complete"):
        trussim.build("m-bridge", rebuild_from=unfinished)


def test_a_reconfiguration_survives_an_assembler_failure():
    summary = trussim.build("m-bridge", rebuild_from="a-bridge", assemblers=4, deliverers=4,
                            seed=0, failures=["assembler:1@100"], spares=1)
    assert summary["completed"], summary.get("reason")
    assert summary["failures"][0]["detected_at"] is not None


def test_same_seed_same_reconfiguration():
    a, b = (trussim.build("a-bridge", rebuild_from="m-bridge", seed=3) for _ in range(2))
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def _lone_assembler(rb):
    """One assembler alone on the site (its region: every slot), settled in WAITING."""
    from trussim.controllers.assembler import AssemblerAgent
    from trussim.controllers.coverage import EqualMassCoverage

    density = rb.difference_density(2)
    a = AssemblerAgent(0, rb.union, _rules(rb), EqualMassCoverage(density, 1),
                       np.array([4.0, 3.0]))
    for _ in range(2):
        a.step(_aobs([4.0, 3.0]))
    assert a.state.value == "WAITING"
    return a


def _aobs(pos, goal=None, held=None, inbox=(), removed=None, given=None, t=0.0):
    from trussim.controllers.messages import AssemblerObservation

    pos = np.asarray(pos, float)
    return AssemblerObservation(0, t, pos, goal, True, held, None, None, inbox, (),
                                removed_slot=removed, given_to=given)


def test_assembler_takes_a_part_out_on_request_and_hands_it_over(a_to_m):
    """Algorithm 5: WAITING -> MOVING_DISASSEMBLY -> DISASSEMBLING -> (part out) give ->
    WAITING; Eq. 18's demanding mass falls by the part taken out."""
    from trussim.controllers.messages import Request

    a = _lone_assembler(a_to_m)
    told = a.told
    removed = a_to_m.mask(SlotKind.REMOVED)
    # Delta M^d: the Gaussian mass of the parts to come out (all of them lie inside Q)
    assert told.removal_demand == pytest.approx(a_to_m.source_weight[removed].sum(), rel=1e-5)
    n_out = int(a.rules.removable_mask(frozenset()).sum())
    assert told.removable == n_out == 21
    assert told.demand and sum(told.demand) > 0  # Delta M^a: the slots to fill
    c = a.step(_aobs([4.0, 3.0], inbox=(Request(5),)))
    assert a.state.value == "MOVING_DISASSEMBLY" and a.removing
    slot = a.task
    assert a_to_m.kinds[slot] is SlotKind.REMOVED and c.action == "approach"
    assert c.broadcast.serving == (5,) and c.broadcast.removable == 0  # (it has one task)
    goal = c.goal
    c = a.step(_aobs(goal, goal))
    assert a.state.value == "DISASSEMBLING" and c.action == "remove" and c.target == slot
    c = a.step(_aobs(goal, goal, held=a.rules.type_of[slot], removed=slot))
    assert c.action == "give" and c.target == (5,) and slot in a.known_placed
    assert c.broadcast.removal_demand < told.removal_demand
    assert sum(c.broadcast.demand) == pytest.approx(sum(told.demand))  # not a part to place
    c = a.step(_aobs(goal, goal, given=5))
    assert a.state.value == "WAITING" and a.held is None and c.broadcast.serving == ()


def test_assembler_declines_a_request_it_cannot_serve():
    from trussim.controllers.messages import Request

    a = _lone_assembler(_hanging_hub())
    keys = {s.key: k for k, s in enumerate(a.truss.slots)}
    a.known_placed.add(keys["node:2"])  # (the hub is out: its link may come out now)
    a._placed_changed({keys["node:2"]})
    a.rules = BuildRules(a.truss, "free", start=a.rules.start,
                         removed=frozenset({keys["node:2"]}))  # and nothing else may
    c = a.step(_aobs([4.0, 3.0], inbox=(Request(1),)))
    assert a.state.value == "WAITING" and c.broadcast.serving == () and not a.requests


def test_deliverer_fetches_a_part_from_the_structure(a_to_m):
    """Algorithm 6: ToSOURCE at t ~ (phi_t1 - phi_t2)_+, ToPICKUP (the owner or a neighbour
    with Delta M^d > 0 that can give a part), PICKING, then ToTARGET with the part."""
    from trussim.controllers.deliverer import DelivererAgent
    from trussim.controllers.messages import (
        AssemblerBroadcast,
        AssemblerState,
        DelivererObservation,
        Request,
    )
    from trussim.controllers.rebuild import RebuildPlan

    rules = _rules(a_to_m)
    density = a_to_m.difference_density(2)
    plan = RebuildPlan(density, rules.addable, rules.removal, rules.type_of)
    d = DelivererAgent(0, density, rules.types, np.zeros(2), "local-max",
                       np.random.default_rng(0), rebuild=plan)

    def giver(state=AssemblerState.WAITING, serving=(), removable=1, removal=5.0, pos=(4, 5)):
        return AssemblerBroadcast(
            id=3, position=np.asarray(pos, float), centre=np.array([4.0, 5.0]), state=state,
            mass=1.0, demand=(1.0, 1.0, 1.0), placeable=(1, 1, 1), can_accept=(),
            neighbours=(), placed=frozenset(), removal_demand=removal, removable=removable,
            serving=serving)

    def obs(pos, goal, heard, carrying=None):
        return DelivererObservation(0, 0.0, np.asarray(pos, float), goal, True, carrying,
                                    False, None, (heard,))

    c = d.step(obs([0, 0], None, giver()))
    assert d.state.value == "ToSOURCE" and c.goal is not None
    source = c.goal
    removed = np.flatnonzero(a_to_m.mask(SlotKind.REMOVED))
    # the source is drawn near a part still to come out
    gap = np.linalg.norm(density.centres[removed] - source, axis=1).min()
    assert gap < 4 * density.sigma
    c = d.step(obs(source, source, giver()))
    assert d.state.value == "PICKING" and c.messages == ((3, Request(0)),)
    c = d.step(obs(source, source, giver(AssemblerState.MOVING_DISASSEMBLY, serving=(0,))))
    assert d.state.value == "PICKING" and c.action is None
    c = d.step(obs(source, source, giver(AssemblerState.DISASSEMBLING, serving=(0,))))
    assert c.action == "collect" and c.target == 3
    c = d.step(obs([4, 5], [4, 5], giver(), carrying="side"))
    assert d.state.value == "ToTARGET"
    added_sides = [k for k in np.flatnonzero(a_to_m.mask(SlotKind.ADDED))
                   if rules.type_of[k] == "side"]
    assert np.linalg.norm(density.centres[added_sides] - c.goal, axis=1).min() < 4 * density.sigma


def test_deliverer_passes_over_assemblers_with_nothing_to_give(a_to_m):
    from trussim.controllers.deliverer import DelivererAgent
    from trussim.controllers.messages import AssemblerBroadcast, DelivererObservation
    from trussim.controllers.rebuild import RebuildPlan

    rules = _rules(a_to_m)
    density = a_to_m.difference_density(2)
    plan = RebuildPlan(density, rules.addable, rules.removal, rules.type_of)
    d = DelivererAgent(0, density, rules.types, np.zeros(2), "local-max",
                       np.random.default_rng(1), rebuild=plan, max_retries=2)
    none = AssemblerBroadcast(id=3, position=np.zeros(2), centre=np.array([4.0, 5.0]),
                              state=trussim.controllers.messages.AssemblerState.WAITING,
                              mass=1.0, demand=(1.0, 1.0, 1.0), placeable=(1, 1, 1),
                              can_accept=(), neighbours=(), placed=frozenset(),
                              removal_demand=5.0, removable=0)
    goal = None
    for k in range(4):  # the first source, then each in turn: no giver, a new source
        c = d.step(DelivererObservation(0, 0.0, np.zeros(2) if goal is None else goal, goal,
                                        True, None, False, None, (none,)))
        assert d.state.value == "ToSOURCE" and not c.messages
        assert d._depot_trip == (k == 3)
        goal = c.goal
    assert np.array_equal(c.goal, d.depot)  # after max_retries sources: the depot


def test_a_target_given_during_the_build_is_reached_from_what_stands(tmp_path):
    """--switch-at: a-bridge from nothing until 300 s, then m-bridge from what stands: only
    parts standing then and not in m-bridge come out, and the structure ends as m-bridge."""
    out = tmp_path / "switch"
    summary = trussim.build("a-bridge", switch_to="m-bridge", switch_at=300.0, seed=0,
                            out=out)
    assert summary["completed"], summary.get("reason")
    r = summary["reconfiguration"]
    assert r["switch_at"] == 300.0 and 0 < r["standing_at_switch"] < 156
    events = read_events(out / "events.jsonl")
    switch = [e for e in events if e["event"] == "new_target"]
    assert len(switch) == 1 and switch[0]["t"] == 300.0
    assert all(e["t"] >= 300.0 for e in events if e["event"] == "removed")
    a_to_m = reconfiguration(load_structure("a-bridge"), load_structure("m-bridge"))
    index = {s.key: k for k, s in enumerate(a_to_m.union.slots)}
    standing = set()
    for e in events:
        if e["event"] == "placed":
            k = index[e["slot"]]
            assert k in (a_to_m.source_slots if e["t"] < 300.0 else a_to_m.goal)
            standing.add(k)
        elif e["event"] == "removed":
            k = index[e["slot"]]
            assert k in standing and k not in a_to_m.goal
            standing.discard(k)
    assert standing == set(a_to_m.goal)
    assert r["kept"] + r["moved"] + r["returned"] == r["standing_at_switch"]
    assert r["kept"] + r["moved"] + r["from_depot"] == len(a_to_m.goal)


def test_a_switch_needs_its_time_its_target_and_no_from():
    with pytest.raises(ConfigError, match="--switch-at"):
        trussim.build("a-bridge", switch_to="m-bridge")
    with pytest.raises(ConfigError, match="--switch-at"):
        trussim.build("a-bridge", switch_at=10.0)
    with pytest.raises(ConfigError, match="without --from"):
        trussim.build("a-bridge", switch_to="m-bridge", switch_at=10.0, rebuild_from="m-bridge")
    with pytest.raises(ConfigError, match="must be a finite number"):
        trussim.build("a-bridge", switch_to="m-bridge", switch_at=float("nan"))


def _deliverer(rb, seed=0):
    from trussim.controllers.deliverer import DelivererAgent
    from trussim.controllers.rebuild import RebuildPlan

    rules = _rules(rb)
    density = rb.difference_density(2)
    plan = RebuildPlan(density, rules.addable, rules.removal, rules.type_of)
    return DelivererAgent(0, density, rules.types, np.zeros(2), "local-max",
                          np.random.default_rng(seed), rebuild=plan)


def _giver(state, serving=(), placed=frozenset()):
    from trussim.controllers.messages import AssemblerBroadcast

    return AssemblerBroadcast(
        id=3, position=np.array([4.0, 5.0]), centre=np.array([4.0, 5.0]), state=state,
        mass=1.0, demand=(1.0, 1.0, 1.0), placeable=(1, 1, 1), can_accept=(), neighbours=(),
        placed=placed, removal_demand=5.0, removable=1, serving=serving)


def _dobs(pos, goal, heard, carrying=None):
    from trussim.controllers.messages import DelivererObservation

    return DelivererObservation(0, 0.0, np.asarray(pos, float), goal, True, carrying, False,
                                None, (heard,))


def test_deliverer_cancels_a_request_the_assembler_turned_down(a_to_m):
    from trussim.controllers.messages import AssemblerState, Request

    d = _deliverer(a_to_m)
    source = d.step(_dobs([0, 0], None, _giver(AssemblerState.WAITING))).goal
    d.step(_dobs(source, source, _giver(AssemblerState.WAITING)))
    assert d.state.value == "PICKING"
    # the assembler heard the request and did not take it (nothing it may take out now)
    c = d.step(_dobs(source, source, _giver(AssemblerState.WAITING, serving=())))
    assert (3, Request(0, cancel=True)) in c.messages and d.state.value != "PICKING"


def test_deliverer_waits_on_a_giver_no_longer_than_its_patience_however_often_asked(a_to_m):
    """PICKING: a robot that stays in one state with the requested part for over `patience`
    is given up, whether the deliverer is asked every few seconds or only at the end (its
    patience counted from when it began waiting on that state, not from its last
    decision: it carries nothing yet, but its trip goes on)."""
    from trussim.controllers.messages import AssemblerState, Request

    for every in (5.0, None):
        d = _deliverer(a_to_m)
        source = d.step(_dobs([0, 0], None, _giver(AssemblerState.WAITING))).goal
        d.step(_dobs(source, source, _giver(AssemblerState.WAITING)))
        busy = _giver(AssemblerState.MOVING_DISASSEMBLY, serving=(0,))
        d.step(_dobs(source, source, busy))
        assert d.state.value == "PICKING" and d.wake_at() == pytest.approx(d.patience)
        times = np.arange(every, d.patience, every) if every else []
        for t in times:  # (within its patience: it waits)
            c = d.step(_dobs(source, source, busy)._replace(time=float(t)))
            assert d.state.value == "PICKING" and not c.messages
        c = d.step(_dobs(source, source, busy)._replace(time=d.patience + 1.0))
        assert (3, Request(0, cancel=True)) in c.messages and d.state.value != "PICKING"


def test_deliverer_returns_a_part_the_new_structure_has_no_slot_for(a_to_m):
    from trussim.controllers.messages import AssemblerState

    d = _deliverer(a_to_m)
    source = d.step(_dobs([0, 0], None, _giver(AssemblerState.WAITING))).goal
    d.step(_dobs(source, source, _giver(AssemblerState.WAITING)))
    # it has heard every added connector placed: a connector taken out is not wanted
    rules = _rules(a_to_m)
    connectors = frozenset(k for k in np.flatnonzero(rules.addable)
                           if rules.type_of[k] == "connector")
    c = d.step(_dobs(source, source, _giver(AssemblerState.DISASSEMBLING, serving=(0,),
                                            placed=connectors), carrying="connector"))
    assert d.returning and d.state.value == "ToSOURCE" and np.array_equal(c.goal, d.depot)
