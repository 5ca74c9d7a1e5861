"""State machines and the decisions of single robots, from hand-built Observations."""

import numpy as np
import pytest
from scipy.special import ndtr

from trussim.controllers.assembler import AssemblerAgent
from trussim.controllers.construction import BuildRules, slot_owners
from trussim.controllers.coverage import EqualMassCoverage
from trussim.controllers.deliverer import DelivererAgent
from trussim.controllers.messages import (
    AssemblerBroadcast,
    AssemblerObservation,
    AssemblerState,
    DelivererObservation,
    DelivererState,
    Promise,
)
from trussim.errors import ConfigError
from trussim.models.density import target_density
from trussim.models.truss import load_structure

TYPES = ("connector", "diagonal", "side")


def bc(i, centre, demand, placeable, neighbours, state=AssemblerState.WAITING, accept=None):
    return AssemblerBroadcast(
        id=i, position=np.asarray(centre, float), centre=np.asarray(centre, float),
        state=state, mass=1.0, demand=demand, placeable=placeable,
        can_accept=TYPES if accept is None else accept, neighbours=neighbours,
        placed=frozenset())


@pytest.fixture(scope="module")
def truss():
    return load_structure("a-bridge")


def test_build_rules(truss):
    rules = BuildRules(truss)
    node_slot = {s.nodes[0]: k for k, s in enumerate(truss.slots) if len(s.nodes) == 1}
    g = truss.grounded[0]
    assert rules.placeable(node_slot[g], set())
    inner = next(n for n in range(len(truss.nodes)) if n not in truss.grounded)
    assert not rules.placeable(node_slot[inner], set())
    edge = next(k for k, s in enumerate(truss.slots) if len(s.nodes) == 2 and g in s.nodes)
    assert not rules.placeable(edge, set())
    assert rules.placeable(edge, {node_slot[g]})
    other = next(n for n in truss.slots[edge].nodes if n != g)
    assert rules.placeable(node_slot[other], {node_slot[g], edge})
    assert not rules.placeable(node_slot[g], {node_slot[g]})  # already placed
    free = BuildRules(truss, "free")
    assert free.placeable(node_slot[inner], set())
    with pytest.raises(ConfigError, match="connected, grounded, free"):
        BuildRules(truss, "sideways")


def test_slot_owners_tie_goes_to_the_lower_id(truss):
    # two centres mirrored about x = 4: slots on x = 4 are equidistant
    owners = slot_owners(truss, 2, 1, np.array([3.0, 3.0]), [(0, np.array([5.0, 3.0]))])
    on_axis = [k for k, s in enumerate(truss.slots) if abs(s.position[0] - 4.0) < 1e-12]
    assert on_axis and all(owners[k] == 0 for k in on_axis)
    left = [k for k, s in enumerate(truss.slots) if s.position[0] < 3.9]
    assert all(owners[k] == 1 for k in left)


def make_deliverer(truss, policy="local-max", seed=0):
    density = target_density(truss)
    return DelivererAgent(0, density, truss.part_types, np.zeros(2), policy,
                          np.random.default_rng(seed))


def test_local_max_chooses_among_owner_and_its_neighbours_only(truss):
    d = make_deliverer(truss)
    heard = {
        0: bc(0, [0, 0], (3, 3, 3), (1, 1, 1), (1,)),
        1: bc(1, [2, 0], (5, 5, 5), (1, 1, 1), (0, 2)),
        2: bc(2, [4, 0], (9, 9, 9), (1, 1, 1), (1, 3)),
        3: bc(3, [6, 0], (20, 20, 20), (1, 1, 1), (2,)),  # the global max: not a candidate
    }
    cands = d.candidates_at(np.array([0.2, 0.1]), heard)  # owner 0, neighbour 1
    assert cands == (0, 1)
    assert d.pick("side", cands, heard) == 1
    cands = d.candidates_at(np.array([2.1, 0.0]), heard)  # owner 1: neighbours 0, 2
    assert d.pick("side", cands, heard) == 2
    # a candidate that cannot place the part is passed over for the next by demand
    heard[2] = bc(2, [4, 0], (9, 9, 9), (1, 1, 0), (1, 3))
    assert d.pick("side", cands, heard) == 1
    assert d.pick("side", cands, heard, exclude=frozenset({1})) == 0


def test_probabilistic_asks_the_owner_only(truss):
    d = make_deliverer(truss, "probabilistic")
    heard = {0: bc(0, [0, 0], (1, 1, 1), (1, 1, 1), (1,)),
             1: bc(1, [2, 0], (9, 9, 9), (1, 1, 1), (0,))}
    assert d.candidates_at(np.array([0.1, 0.0]), heard) == (0,)
    assert d.pick("side", (0,), heard) == 0
    with pytest.raises(ConfigError, match="local-max, probabilistic"):
        make_deliverer(truss, "greedy")


def test_deliverer_cycle_depot_target_handover(truss):
    d = make_deliverer(truss)
    heard = (bc(0, [1.0, 1.0], (2, 2, 2), (1, 1, 1), ()),)
    depot = np.zeros(2)

    def obs(pos, goal, carrying, at_depot):
        return DelivererObservation(0, 0.0, np.asarray(pos, float), goal, True, carrying,
                                    at_depot, (5, 5, 5) if at_depot else None, heard)

    c = d.step(obs(depot, None, None, True))
    assert d.state is DelivererState.TO_SOURCE and np.array_equal(c.goal, depot)
    c = d.step(obs(depot, depot, None, True))
    assert c.action == "pickup" and c.target in TYPES
    c = d.step(obs(depot, depot, c.target, True))
    assert d.state is DelivererState.TO_TARGET
    target = c.goal
    c = d.step(obs(target, target, "side", False))
    assert d.state is DelivererState.TO_ASSEMBLY
    assert c.messages == ((0, Promise(0, "side")),)
    c = d.step(obs(target, target, "side", False))
    assert np.array_equal(c.goal, [1.0, 1.0]) and (c.action, c.target) == ("approach", 0)
    c = d.step(obs([1.0, 1.0], np.array([1.0, 1.0]), "side", False))
    assert c.action == "handover" and c.target == 0
    c = d.step(obs([1.0, 1.0], np.array([1.0, 1.0]), None, False))
    assert d.state is DelivererState.TO_SOURCE and np.array_equal(c.goal, depot)


def test_deliverer_gives_up_on_a_robot_stuck_in_one_state(truss):
    """A deliverer waiting for its chosen robot, heard in the same state for longer than its
    patience (an assembly that never ends, or a hand-over that never comes), cancels the
    promise and offers the part to the next candidate; the robot it left is not offered the
    part again on this trip, and a robot whose state changes meanwhile is waited for."""
    d = make_deliverer(truss)
    busy = AssemblerState.ASSEMBLING
    heard = {0: bc(0, [0.0, 0.0], (9, 9, 9), (1, 1, 1), (1,), state=busy, accept=()),
             1: bc(1, [2.0, 0.0], (5, 5, 5), (1, 1, 1), (0,))}

    def obs(t, pos, goal):
        return DelivererObservation(0, t, np.asarray(pos, float), goal, True, "side", False,
                                    None, tuple(heard.values()))

    d.state, d.target = DelivererState.TO_TARGET, np.array([0.1, 0.0])
    c = d.step(obs(0.0, d.target, d.target))
    assert d.state is DelivererState.TO_ASSEMBLY and d.chosen == 0
    here = d.target
    for t in (10.0, 60.0, d.patience):  # busy, but not for longer than its patience
        c = d.step(obs(t, here, here))
        assert d.chosen == 0 and c.messages == () and np.array_equal(c.goal, here)
    c = d.step(obs(d.patience + 1.0, here, here))
    assert d.chosen == 1
    assert c.messages == ((0, Promise(0, "side", cancel=True)), (1, Promise(0, "side")))
    assert c.action == "approach" and c.target == 1
    # robot 1 waits for a hand-over that does not come: given up on too; no one is left,
    # so the deliverer samples a new target, where robot 0 is not asked again
    d.step(obs(d.patience + 2.0, here, here))
    c = d.step(obs(2.0 * d.patience + 3.0, here, here))
    assert d.chosen is None and d.state is DelivererState.TO_TARGET and d.retries == 1
    assert c.messages == ((1, Promise(0, "side", cancel=True)),)
    assert d.pick("side", (0, 1), heard, exclude=d._passed) is None
    # robot 0, heard ASSEMBLING since t = 0, is offered nothing on later trips either
    d.step(DelivererObservation(0, 3.0 * d.patience, np.zeros(2), None, True, None, True,
                                (5, 5, 5), tuple(heard.values())))
    assert d._passed == frozenset() and d.pick("side", (0, 1), heard) == 1
    # a chosen robot heard changing state is waited for afresh
    d2 = make_deliverer(truss)
    d2.state, d2.target = DelivererState.TO_TARGET, np.array([0.1, 0.0])
    d2.step(obs(0.0, d2.target, d2.target))
    heard[0] = bc(0, [0.0, 0.0], (9, 9, 9), (1, 1, 1), (1,),
                  state=AssemblerState.MOVING_ASSEMBLY, accept=())
    d2.step(obs(0.9 * d2.patience, here, here))
    heard[0] = bc(0, [0.0, 0.0], (9, 9, 9), (1, 1, 1), (1,), state=busy, accept=())
    d2.step(obs(1.5 * d2.patience, here, here))
    assert d2.chosen == 0


def test_assembler_cycle_and_demand(truss):
    density = target_density(truss)
    rules = BuildRules(truss)
    cov = EqualMassCoverage(density, 1)
    a = AssemblerAgent(0, truss, rules, cov, np.array([4.0, 3.0]))

    def obs(pos, goal=None, held=None, frm=None, placed=None, inbox=()):
        return AssemblerObservation(0, 0.0, np.asarray(pos, float), goal, True, held, frm,
                                    placed, inbox, ())

    c = a.step(obs([4.0, 3.0]))
    # its first round: it has its region's mass, but has not decided yet (nothing heard
    # before to compare with): still covering, following its centre
    assert a.state is AssemblerState.IDLE and c.action == "follow" and c.broadcast.covering
    c = a.step(obs([4.0, 3.0]))
    assert a.state is AssemblerState.WAITING and c.action == "accept"  # alone: settled
    assert not c.broadcast.covering and a.roster.size == 1
    assert len(a.region) == len(truss.slots)  # alone: the whole structure is its region
    assert c.broadcast.can_accept == ("connector",)  # only grounded connectors go first
    # D_i: every slot's Gaussian mass inside Q (all of Q is its region), the floor left out
    inside = np.prod([ndtr((density.site.upper[d] - density.centres[:, d]) / density.sigma)
                      - ndtr((density.site.lower[d] - density.centres[:, d]) / density.sigma)
                      for d in range(2)], axis=0)
    assert sum(c.broadcast.demand) == pytest.approx(float(density.weights @ inside), rel=1e-9)
    assert sum(c.broadcast.demand_parts) == len(truss.slots)
    before = c.broadcast.demand
    c = a.step(obs([4.0, 3.0], inbox=(Promise(7, "connector"),)))
    # a promised connector leaves D_i with the connectors' mean weight (their mean degree)
    degrees = [truss.degree[sl.nodes[0]] for sl in truss.slots if len(sl.nodes) == 1]
    assert before[0] - c.broadcast.demand[0] == pytest.approx(np.mean(degrees), rel=1e-12)
    assert c.broadcast.demand[1:] == before[1:]
    assert sum(c.broadcast.demand_parts) == len(truss.slots) - 1
    c = a.step(obs([4.0, 3.0], held="connector", frm=7))
    assert a.state is AssemblerState.MOVING_ASSEMBLY
    slot = a.task
    assert truss.slots[slot].nodes[0] in truss.grounded
    goal = c.goal
    c = a.step(obs(goal, goal, held="connector"))
    assert a.state is AssemblerState.ASSEMBLING and c.action == "place" and c.target == slot
    c = a.step(obs(goal, goal, placed=slot))
    assert a.state is AssemblerState.WAITING and slot in a.own_placed
    assert sum(c.broadcast.demand_parts) == len(truss.slots) - 1
    # the placed slot's mass has left D_i (nothing is promised or held any more)
    assert before[0] - c.broadcast.demand[0] == pytest.approx(
        density.weights[slot] * inside[slot], rel=1e-9)
    assert "side" in c.broadcast.can_accept or "diagonal" in c.broadcast.can_accept


def test_deliverer_asks_for_another_type_when_the_depot_gives_none(truss):
    """A deliverer at the depot that asks for one type for longer than `depot_patience`
    without getting a part (the depot cannot hand its last one out) asks for another type in
    stock that an assembler can place, and for the first again once it has left it alone
    that long. (a-bridge-3d, 6 + 6 robots, seed 4: every deliverer asked for the connector
    that two needs tied on, the depot could not give it, and the diagonal that assembler 5
    could place stayed in the depot: stalled at 238 of 240.)"""
    W = 60.0  # the default depot_patience (DEPOT_PATIENCE)
    d = make_deliverer(truss)
    assert d.types == TYPES
    depot = np.zeros(2)
    heard = (bc(4, [2.0, 0.0], (1, 0, 0), (1, 0, 0), (5,), accept=("connector",)),
             bc(5, [3.0, 0.0], (0, 1, 0), (0, 1, 0), (4,), accept=("diagonal",)))

    def obs(t, stock=(1, 1, 0)):
        return DelivererObservation(0, t, depot, depot, True, None, True, stock, heard)

    d.step(obs(0.0))
    asked = [d.step(obs(t)).target for t in (1.0, 30.0, W)]
    assert asked == ["connector"] * 3  # the tie goes to the lower type
    c = d.step(obs(W + 1.0))
    assert (c.action, c.target) == ("pickup", "diagonal")
    # the only type in stock is asked for even while it is left alone
    assert d.step(obs(W + 2.0, (1, 0, 0))).target == "connector"
    d2 = make_deliverer(truss)
    d2.step(obs(0.0))
    d2.step(obs(1.0))
    d2.step(obs(W + 1.0))
    assert d2.step(obs(1.5 * W)).target == "diagonal"
    assert d2.step(obs(2.0 * W + 2.0)).target == "connector"  # left long enough
    # a part handed out ends the wait: the next trip asks afresh
    d3 = make_deliverer(truss)
    d3.step(obs(0.0))
    d3.step(obs(1.0))
    d3.step(DelivererObservation(0, 50.0, depot, depot, True, "connector", True, (0, 1, 0),
                                 heard))
    d3.state = DelivererState.TO_SOURCE
    assert d3.step(obs(W + 1.0)).target == "connector"
    assert d.depot_patience == W


def test_local_travel_weighs_demand_against_the_leg(truss):
    """Robot 1 needs 2 parts' mass more than robot 2 but stands 3 m further from where the
    deliverer stands: with 1 m covered per assembly the leg costs 3 parts (robot 2 wins);
    with 10 m it costs 0.3 parts (robot 1 wins); with T_a = 0 the nearest wins; local-max
    always takes robot 1."""
    density = target_density(truss)
    w = float(density.weights.mean())
    here = np.array([0.0, 0.0])
    heard = {1: bc(1, [4.0, 0.0], (3 * w, 0.0, 0.0), (1, 0, 0), (2,)),
             2: bc(2, [1.0, 0.0], (w, 0.0, 0.0), (1, 0, 0), (1,))}

    def chosen(policy, reach):
        agent = DelivererAgent(0, density, TYPES, np.array([0.0, -1.0]), policy,
                               np.random.default_rng(0), metres_per_assembly=reach)
        return agent.pick("connector", (1, 2), heard, position=here)

    assert chosen("local-travel", 1.0) == 2
    assert chosen("local-travel", 10.0) == 1
    assert chosen("local-travel", 0.0) == 2
    assert chosen("local-max", 1.0) == chosen("local-max", 0.0) == 1


def test_local_travel_asks_the_owner_from_afar_only_when_it_must_be_the_owner(truss):
    """Heard centre 1 m from t, t 3 m away: within a 5 m hearing no unheard robot can be
    nearer to t (it would be within 5 m, hence heard); within 3.5 m one could be."""
    density = target_density(truss)
    obs = DelivererObservation(id=0, time=0.0, position=np.array([0.0, 0.0]), goal=None,
                               arrived=True, carrying="connector", at_depot=False,
                               depot_stock=None, heard=())
    heard = {4: bc(4, [3.0, 1.0], (1.0, 0.0, 0.0), (1, 0, 0), ())}

    def known(policy, hearing):
        agent = DelivererAgent(0, density, TYPES, np.zeros(2), policy,
                               np.random.default_rng(0), hearing=hearing)
        agent.target = np.array([3.0, 0.0])
        return agent._owner_known(obs, heard)

    assert known("local-travel", 5.0)
    assert not known("local-travel", 3.5)
    assert not known("local-max", 5.0)
    assert known("local-travel", 4.0)  # (|c - t| + |t - x| = 4 m: just within)


def test_assembler_leaves_a_slot_its_skills_gave_up_on_and_tries_it_again_later(truss):
    """A placement given up from every place to stand (the physics world's skills): the
    part stays in hand and goes to another slot of its type; with none left, the robot
    keeps it, says it can take no such part, and tries the first slot again RETRY_AFTER on."""
    from trussim.controllers.assembler import RETRY_AFTER

    rules = BuildRules(truss)
    a = AssemblerAgent(0, truss, rules, EqualMassCoverage(target_density(truss), 1),
                       np.array([4.0, 3.0]))

    def obs(t, goal=None, held=None, frm=None, gave_up=None):
        position = np.array([4.0, 3.0]) if goal is None else goal
        return AssemblerObservation(0, t, position, goal, True, held, frm, None, (), (),
                                    unplaceable_slot=gave_up)

    a.step(obs(0.0))
    a.step(obs(0.0))
    c = a.step(obs(1.0, held="connector", frm=7))
    grounded = [k for k, s in enumerate(truss.slots)
                if len(s.nodes) == 1 and s.nodes[0] in truss.grounded]
    given_up = []
    for n in range(len(grounded)):
        assert a.state is AssemblerState.MOVING_ASSEMBLY and a.task not in given_up
        c = a.step(obs(2.0 + n, c.goal, held="connector"))
        assert c.action == "place"
        given_up.append(a.task)
        c = a.step(obs(2.5 + n, c.goal, held="connector", gave_up=a.task))
    assert sorted(given_up) == sorted(grounded)
    # every slot its connector fits was given up on: it keeps the part and waits
    assert a.state is AssemblerState.WAITING and a.held == "connector" and a.task is None
    assert c.goal is None and c.action is None
    assert c.broadcast.placeable[TYPES.index("connector")] == 0
    assert a.wake_at() == pytest.approx(2.5 + RETRY_AFTER)
    c = a.step(obs(2.5 + RETRY_AFTER - 1.0, held="connector"))
    assert a.state is AssemblerState.WAITING
    c = a.step(obs(2.5 + RETRY_AFTER, held="connector"))
    assert a.state is AssemblerState.MOVING_ASSEMBLY and a.task == given_up[0]
    assert c.action == "approach" and c.target == given_up[0]
