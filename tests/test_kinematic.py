"""The kinematic world: complete builds, the paper's balance result, determinism, faults."""

import copy
import json

import numpy as np
import pytest

import trussim
from trussim.controllers.construction import BuildRules, resolve_order
from trussim.envs import kinematic
from trussim.envs.failures import parse_failure
from trussim.envs.kinematic import KinematicConfig, KinematicWorld
from trussim.envs.ledger import PLACED
from trussim.errors import ConfigError
from trussim.models.reconfig import reconfiguration
from trussim.models.truss import load_structure, parse_structure


def world(structure="a-bridge", seed=0, **kw) -> KinematicWorld:
    truss = load_structure(structure) if isinstance(structure, str) else structure
    return KinematicWorld(truss, KinematicConfig(**kw), np.random.default_rng(seed))


def run(structure="a-bridge", seed=0, **kw):
    return world(structure, seed, **kw).run()


def same_summary(a: dict, b: dict) -> bool:
    """Equal summaries, a NaN equal to a NaN (a cost not measured in either)."""
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def test_ten_and_ten_build_the_a_bridge():
    r = run(assemblers=10, deliverers=10, policy="local-max")
    s = r.summary
    assert s["completed"] and "reason" not in s
    assert s["parts_placed"] == s["parts_required"] == 156 and s["parts_lost"] == 0
    assert s["deliveries"] == 156
    placed = [e for e in r.events if e["event"] == "placed"]
    assert sorted(e["slot"] for e in placed) == sorted(sl.key for sl in
                                                       load_structure("a-bridge").slots)
    assert (r.trace["part_status"][-1] == PLACED).all()


def test_build_order_is_respected():
    """Grounded order: every part goes on a slot touching what is already built."""
    truss = load_structure("a-bridge")
    r = run(assemblers=4, deliverers=4, order="grounded")
    placed_nodes, placed_edges = set(), set()
    key_to_slot = {s.key: s for s in truss.slots}
    for e in (e for e in r.events if e["event"] == "placed"):
        slot = key_to_slot[e["slot"]]
        if len(slot.nodes) == 1:
            n = slot.nodes[0]
            assert n in truss.grounded or any(n in ed for ed in placed_edges), e
            placed_nodes.add(n)
        else:
            assert placed_nodes & set(slot.nodes), e
            placed_edges.add(slot.nodes)


def test_a_bridge_3d_and_single_robots_build():
    s = run("a-bridge-3d", assemblers=4, deliverers=4).summary
    assert s["completed"] and s["parts_placed"] == 240
    s = run("a-bridge", assemblers=1, deliverers=1, assembly_time=20.0).summary
    assert s["completed"] and s["construction_time"] > 156 * 20.0


def test_free_flying_robots_build_in_3d():
    # a small standing truss: a tetrahedron-like frame on three grounded nodes
    side = 1.0
    data = {
        "name": "frame",
        "link_types": {"side": {"length": side, "tolerance": 1e-3}},
        "nodes": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1], [1, 0, 1]],
        "grounded": [0, 1, 2, 3],
        "edges": [[0, 1, "side"], [0, 2, "side"], [1, 3, "side"], [2, 3, "side"],
                  [0, 4, "side"], [1, 5, "side"], [4, 5, "side"]],
    }
    truss = parse_structure(data)
    s = run(truss, assemblers=2, deliverers=2, dim=3).summary
    assert s["completed"] and s["parts_placed"] == len(truss.slots)


def test_same_seed_same_result_and_seeds_differ():
    a, b, c = (run(assemblers=3, deliverers=3, seed=s) for s in (5, 5, 6))
    assert a.summary == b.summary
    for k in a.trace:
        assert np.array_equal(a.trace[k], b.trace[k]), k
    assert a.events == b.events
    assert a.events != c.events


@pytest.mark.parametrize("kw", [
    dict(assemblers=4, deliverers=8, assembly_time=5.0),
    dict(assemblers=10, deliverers=40, assembly_time=20.0),  # (not all hear all at 6 m; some
    # deliverers wait out their patience with a robot that is long at work)
    dict(assemblers=3, deliverers=6, policy="probabilistic", fail_random=1, spares=2),
    # (an assembly longer than a deliverer's patience: waiting ones pass the robot over)
    dict(assemblers=2, deliverers=8, assembly_time=150.0),
])
def test_asking_every_agent_every_round_changes_nothing(monkeypatch, kw):
    """The world reuses a settled agent's command while its inputs stay the same (and a
    deliverer's on its way while whom it hears and their states do): a pure speed-up. A
    build whose agents are all asked at every round is the same build."""
    reused = run(**kw)
    keep = kinematic._Team.keep

    def forget(team, commands):
        keep(team, commands)
        team.memo = [None] * len(team.memo)

    monkeypatch.setattr(kinematic._Team, "keep", forget)
    asked = run(**kw)
    assert same_summary(asked.summary, reused.summary)
    assert asked.events == reused.events
    assert asked.summary["completed"]


def _same_value(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and \
            np.array_equal(a, b)
    if isinstance(a, np.random.Generator):
        return a.bit_generator.state == b.bit_generator.state
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same_value(a[k], b[k]) for k in a)
    return a == b


def _a_to_m(**kw) -> KinematicWorld:
    rb = reconfiguration(load_structure("a-bridge"), load_structure("m-bridge"))
    return KinematicWorld(rb.union, KinematicConfig(**kw), np.random.default_rng(0), rebuild=rb)


@pytest.mark.parametrize("make", [
    lambda: world(assemblers=4, deliverers=16, assembly_time=5.0),
    lambda: world(assemblers=10, deliverers=40, assembly_time=20.0),
    # (assemblies that outlast a deliverer's patience)
    lambda: world(assemblers=2, deliverers=8, assembly_time=150.0),
    # (the worlds whose deliverers read more of what they hear)
    lambda: world(assemblers=2, deliverers=4, order="connected", assembly_time=5.0),
    lambda: world(assemblers=4, deliverers=8, policy="local-travel", assembly_time=5.0),
    lambda: _a_to_m(assemblers=4, deliverers=4),
], ids=["4+16", "10+40", "patience", "ordered", "local-travel", "a-to-m"])
def test_every_reused_deliverer_command_is_the_one_it_would_give(monkeypatch, make):
    """Round by round, a deliverer the world does not ask (its command reused, its heard
    states only noted) is asked on the side, a twin of it with the whole observation: the
    twin gives the reused command and ends in the state the deliverer is left in."""
    observe = KinematicWorld._observe_deliverers
    checked = []

    def audited(world):
        s = world.state
        team = s.d_team
        twins = []
        for agent in s.deliverers:
            twin = copy.copy(agent)
            twin._heard_state, twin._left_alone = dict(agent._heard_state), dict(
                agent._left_alone)
            twin._starts = dict(agent._starts)
            twin.rng = copy.deepcopy(agent.rng)
            twins.append(twin)
        kept = team.memo, list(team.asked), list(team.noted)
        team.memo = [None] * len(kept[0])
        full = observe(world)  # (every deliverer's observation)
        team.memo, team.asked, team.noted = kept
        out = observe(world)
        for j, (obs, whole) in enumerate(zip(out, full, strict=True)):
            if obs is not None or whole is None or team.memo[j] is None:
                continue
            reused, given = team.memo[j][1], twins[j].step(whole)
            assert _same_value(given.goal, reused.goal) and given.action == reused.action \
                and given.target == reused.target and not given.messages, (s.t, j)
            # (but for the time of its last decision, which every decision sets first)
            mine, twin = dict(vars(s.deliverers[j])), dict(vars(twins[j]))
            for k in ("_clock", "_now"):
                del mine[k], twin[k]
            assert mine.keys() == twin.keys()
            assert all(_same_value(mine[k], twin[k]) for k in mine), (
                s.t, j, [k for k in mine if not _same_value(mine[k], twin[k])])
            checked.append(j)
        return out

    monkeypatch.setattr(KinematicWorld, "_observe_deliverers", audited)
    summary = make().run().summary
    assert summary["completed"], summary.get("reason")  # (an assertion above ends the run)
    assert len(checked) > 200  # (the reuse this checks is no rare case)


@pytest.mark.parametrize("kw, every", [
    (dict(assemblers=6, deliverers=6, assembly_time=5.0), 1),
    (dict(assemblers=10, deliverers=10, assembly_time=20.0), 4),
    (dict(assemblers=3, deliverers=6, policy="probabilistic", fail_random=1, spares=2), 1),
    (dict(structure="a-bridge-corner", assemblers=2, deliverers=2, order="connected",
          assembly_time=5.0, max_time=450.0), 1),  # (both faults show before 450 s)
], ids=["6+6", "10+10", "failure", "ordered"])
def test_every_reused_assembler_command_is_the_one_it_would_give(monkeypatch, kw, every):
    """Round by round, an assembler the world does not ask (one in `every`) is asked on the
    side, a twin of it with the whole observation: the twin gives the reused command, and
    broadcasts what the reused one says. In construction in order it fails when an assembly
    whose slots are all revealed already changes the density's key as it ends, or when the
    world does not ask again a robot whose partition's tick waits a round."""
    from trussim.controllers.messages import AssemblerObservation

    observe = KinematicWorld._observe_assemblers
    checked = []

    def audited(world):
        s = world.state
        out = observe(world)
        for i, obs in enumerate(out):
            if obs is not None or i in s.quiet or s.a_team.memo[i] is None:
                continue
            checked.append(i)
            if len(checked) % every:
                continue
            m = s.bodies[i].mover
            # (the revealed density is a pure function of what it is asked: shared, as the
            # structure is, with the view the robot holds, not copied with its caches)
            view = s.assemblers[i].cover.view
            twin = copy.deepcopy(s.assemblers[i], {**world._shared(), id(world.reveal):
                                                   world.reveal, id(view): view})
            heard = [b for j, b in enumerate(s.broadcasts) if j != i and s.hears_a[i, j]]
            given = twin.step(AssemblerObservation(
                id=i, time=s.t, position=m.position.copy(),
                goal=None if m.goal is None else m.goal.copy(), arrived=m.arrived(),
                held=s.bodies[i].held, received_from=None, placed_slot=None, inbox=(),
                heard=tuple(heard)))
            reused = s.a_team.memo[i][1]
            assert _same_value(given.goal, reused.goal) and given.action == reused.action \
                and given.target == reused.target, (s.t, i)
            said, was = vars(given.broadcast), vars(reused.broadcast)
            assert all(_same_value(said[k], was[k]) for k in was), (
                s.t, i, [k for k in was if not _same_value(said[k], was[k])])
        return out

    monkeypatch.setattr(KinematicWorld, "_observe_assemblers", audited)
    summary = run(**kw).summary
    # (an assertion above ends the run)
    assert summary["completed"] or summary["reason"].startswith("max-time"), summary["reason"]
    assert len(checked) > 500


def test_a_build_without_trace_frames_is_the_same_build():
    """A sweep's build whose run folder is not written records no trace frames (unless
    failures need them): its summary and events are those of the build that does."""
    truss = load_structure("a-bridge")
    for kw in (dict(assemblers=4, deliverers=8, assembly_time=5.0),
               dict(assemblers=4, deliverers=4, spares=2,
                    failures=(parse_failure("assembler:1@150"),))):
        cfg = KinematicConfig(**kw)
        full = KinematicWorld(truss, cfg, np.random.default_rng(3)).run()
        lean = KinematicWorld(truss, cfg, np.random.default_rng(3), trace=False).run()
        assert same_summary(lean.summary, full.summary) and lean.events == full.events
        frames = len(lean.trace.get("t", ()))
        assert frames == (len(full.trace["t"]) if kw.get("failures") else 0)
    assert full.summary["failures"][0]["recovery_time"] is not None


def test_max_time_ends_the_run_with_a_reason():
    s = run(assemblers=2, deliverers=2, max_time=30.0).summary
    assert not s["completed"] and s["reason"].startswith("max-time")
    assert s["parts_placed"] < s["parts_required"]


def test_bad_configuration_is_refused():
    with pytest.raises(ConfigError, match="policy"):
        KinematicConfig(policy="fastest")
    with pytest.raises(ConfigError, match="assemblers"):
        KinematicConfig(assemblers=0)
    with pytest.raises(ConfigError, match="speed"):
        KinematicConfig(speed=-1.0)
    with pytest.raises(ConfigError, match="seed"):
        trussim.build("a-bridge", seed=-1)
    with pytest.raises(ConfigError, match="world"):
        trussim.build("a-bridge", world="quantum")


#: The largest max_i |D_i - mean D| at a hand-over over seeds 0-9, 10 + 10 robots, the CLI's
#: defaults (6 m hearing), measured with the OpenBLAS Haswell kernel of a 2-core AMD EPYC
#: (`python docs/kinematic_figures.py`), in parts (D_i in mass units over the mean part
#: weight, 2.04): local-max mean 4.57, 0.8 quantile 5.25 (single seeds 3.0-6.3);
#: probabilistic mean 5.94, 0.8 quantile 6.35. In parts counted: local-max mean 4.93,
#: probabilistic 7.07. Limits: the measured figure plus 25 % of the mean.
BALANCE_MEAN_LIMIT = 4.57 * 1.25
BALANCE_Q80_LIMIT = 5.25 + 0.25 * 4.57
COUNTED_MEAN_LIMIT = 4.93 * 1.25


@pytest.mark.slow
def test_local_max_keeps_the_demand_balanced():
    """Figs. 2-3 with the CLI's defaults (the planar a-bridge in the paper's Sec. III
    setting: order 'auto' means 'free' for a truss lying in the robots' plane), tested as a
    distribution over ten seeds: local-max keeps the largest demand deviation low in mean
    and in its 0.8 quantile, below the probabilistic policy, in mass and in parts counted."""
    n = 10
    local, prob, local_n, prob_n = [], [], [], []
    for seed in range(10):
        a = trussim.build("a-bridge", assemblers=n, deliverers=n, policy="local-max", seed=seed)
        b = trussim.build("a-bridge", assemblers=n, deliverers=n, policy="probabilistic",
                          seed=seed)
        assert a["completed"] and b["completed"] and a["order"] == b["order"] == "free"
        assert a["parts_placed"] == a["parts_required"]
        local.append(a["max_demand_deviation_parts"])
        prob.append(b["max_demand_deviation_parts"])
        local_n.append(a["max_demand_deviation_part_counts"])
        prob_n.append(b["max_demand_deviation_part_counts"])
    assert np.mean(local) <= BALANCE_MEAN_LIMIT, local
    assert np.quantile(local, 0.8) <= BALANCE_Q80_LIMIT, local
    assert np.mean(local) <= 0.9 * np.mean(prob), (local, prob)  # measured: 0.77
    assert np.mean(local_n) <= COUNTED_MEAN_LIMIT, local_n
    assert np.mean(local_n) <= 0.85 * np.mean(prob_n), (local_n, prob_n)  # measured: 0.70


def test_auto_order_is_free_lying_down_and_grounded_standing_up():
    for name, order in (("a-bridge", "free"), ("m-bridge", "free"),
                        ("a-bridge-3d", "grounded"), ("m-bridge-3d", "grounded")):
        assert resolve_order(load_structure(name), "auto") == order
        assert BuildRules(load_structure(name)).order == "grounded"  # the rules' own default
    truss = load_structure("a-bridge")
    assert resolve_order(truss, "connected") == "connected"
    assert BuildRules(truss, "connected").reveals and not BuildRules(truss, "grounded").reveals
    with pytest.raises(ConfigError,
                       match=r"build order 'upside-down'.*auto, connected, grounded, free"):
        resolve_order(truss, "upside-down")
    # the build reports the order it used
    assert run(assemblers=2, deliverers=2).summary["order"] == "free"
    assert run(assemblers=2, deliverers=2, order="grounded").summary["order"] == "grounded"
    assert run("a-bridge-3d", assemblers=2, deliverers=2).summary["order"] == "grounded"
