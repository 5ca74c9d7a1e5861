"""The live partition (Algorithm 2): coverage inside every assembler for the whole build, the
demanding mass D_i, the team learnt by messages, and decisions that need no world."""

import copy
from pathlib import Path

import numpy as np
import pytest

from trussim.controllers.assembler import AssemblerAgent
from trussim.controllers.coverage import EqualMassCoverage
from trussim.controllers.deliverer import DelivererAgent
from trussim.controllers.virtual_centre import FAILURE_TIMEOUT, Roster
from trussim.controllers.voronoi import (
    polygon_gaussian_mass,
    polygon_gaussian_masses,
    team_cells,
)
from trussim.envs.coverage_run import initial_deployment, run_coverage
from trussim.envs.kinematic import KinematicConfig, KinematicWorld, depot_position
from trussim.models.density import Density, Site, target_density
from trussim.models.truss import load_structure


@pytest.fixture(scope="module")
def truss():
    return load_structure("a-bridge")


def test_gaussian_masses_of_a_region_against_numerical_integration():
    rng = np.random.default_rng(3)
    site = Site(np.array([0.0, 0.0]), np.array([3.0, 2.0]))
    density = Density(rng.uniform(0.3, 2.7, (9, 2)), rng.uniform(0.5, 2.0, 9), 0.35, 0.05,
                      site)
    positions = np.array([[0.7, 0.6], [2.1, 0.5], [1.4, 1.6]])
    cells = team_cells(density, positions, [np.array([1, 2]), np.array([0, 2]),
                                            np.array([0, 1])])
    poly = cells[0].polygon
    per = cells[0].gaussian_mass
    assert per.sum() == pytest.approx(polygon_gaussian_mass(poly, density.centres,
                                                            density.weights, density.sigma),
                                      rel=1e-12)
    # midpoint rule on a fine grid, Gaussian by Gaussian, inside robot 0's region
    h = 0.004
    x, y = np.meshgrid(np.arange(h / 2, 3.0, h), np.arange(h / 2, 2.0, h))
    q = np.column_stack([x.ravel(), y.ravel()])
    d = ((q[:, None, :] - positions[None]) ** 2).sum(axis=2)
    mine = q[d.argmin(axis=1) == 0]
    r2 = ((mine[:, None, :] - density.centres[None]) ** 2).sum(axis=2)
    numeric = (np.exp(-0.5 * r2 / density.sigma**2) / (2 * np.pi * density.sigma**2)
               ).sum(axis=0) * h * h * density.weights
    assert per == pytest.approx(numeric, rel=2e-3, abs=1e-6)
    # the regions partition Q: per Gaussian, their masses add up to its mass inside Q
    total = sum(c.gaussian_mass for c in cells)
    inside = polygon_gaussian_masses(np.array([[0, 0], [3, 0], [3, 2], [0, 2]], float),
                                     density.centres, density.weights, density.sigma)
    assert total == pytest.approx(inside, rel=1e-9)


class Said:
    def __init__(self, i, position, team=frozenset(), gone=frozenset(), said_at=0.0):
        self.id, self.position, self.centre = i, np.asarray(position, float), None
        self.mass, self.settled, self.said_at = 1.0, True, said_at
        self.team, self.gone = frozenset(team), frozenset(gone)


def test_roster_learns_the_team_by_messages_and_a_silent_neighbour_leaves_it():
    me = np.zeros(2)
    r = Roster(0, comm_range=5.0, max_speed=1.0)
    assert r.size == 1
    r.hear(0.0, me, [Said(1, [1.0, 0.0], {1, 2, 3}), Said(4, [4.85, 0.0], {4})])
    assert r.team == {0, 1, 2, 3, 4}  # 2 and 3 it knows of from robot 1 alone
    # 0.1 s later neither is heard: robot 1, 1 m away, cannot drive 4 m apart by the timeout,
    # so it is missing, and failed once unheard for the timeout; robot 4 may just have left
    r.hear(0.1, me, [])
    assert r.gone == frozenset() and r.deadline == pytest.approx(0.1 + FAILURE_TIMEOUT)
    r.still_hears(0.1 + FAILURE_TIMEOUT, me, [])
    assert r.gone == {1} and r.team == {0, 2, 3, 4} and r.deadline == np.inf
    # a missing robot heard again before the timeout is not missing
    r3 = Roster(0, comm_range=5.0, max_speed=1.0)
    r3.hear(0.0, me, [Said(1, [1.0, 0.0])])
    r3.hear(0.1, me, [])
    r3.hear(0.2, me, [Said(1, [1.0, 0.0], said_at=0.2)])
    r3.still_hears(0.1 + FAILURE_TIMEOUT, me, [Said(1, [1.0, 0.0], said_at=0.2)])
    assert r3.gone == frozenset() and r3.deadline == np.inf
    # nor is a robot missed that said where it was long before it was last heard: it may
    # have driven off since it said so
    r2 = Roster(0, comm_range=5.0, max_speed=1.0)
    r2.hear(10.0, me, [Said(1, [1.0, 0.0], said_at=8.0)])
    r2.hear(10.1, me, [])
    r2.still_hears(10.1 + FAILURE_TIMEOUT, me, [])
    assert r2.gone == frozenset()
    # what a neighbour knows failed spreads the same way
    r.hear(2.0, me, [Said(2, [2.0, 0.0], {2, 3}, gone={3})])
    assert r.team == {0, 2, 4} and r.gone == {1, 3}
    # nor does it take back a member it knows failed, nor itself
    r.hear(2.1, me, [Said(2, [2.0, 0.0], {0, 1, 2, 3}, gone={0})])
    assert r.team == {0, 2, 4} and 0 not in r.gone


def test_first_coverage_of_a_build_is_the_coverage_alone(truss):
    """The assemblers' own coverage inside a build settles exactly where the same robots
    settle running coverage alone: one brain in both."""
    cfg = KinematicConfig(assemblers=6, deliverers=6)
    world = KinematicWorld(truss, cfg, np.random.default_rng(2))
    result = world.run()
    density = target_density(truss)
    start = initial_deployment(density.site, depot_position(density), 6,
                               np.random.default_rng(2))
    alone = run_coverage(EqualMassCoverage(density, 6, world.coverage.params), start,
                         comm_range=cfg.comm_range, max_speed=cfg.speed)
    assert alone.settled
    assert np.array_equal(result.coverage.positions[0], start)
    assert np.array_equal(result.coverage.final_positions, alone.final_positions)
    assert result.summary["coverage_time"] == pytest.approx(alone.duration, abs=0.11)


@pytest.mark.parametrize("seed", [0, 1])
def test_short_hearing_places_every_slot_once(truss, seed):
    """With a 3 m range the regions a robot sees change as robots come and go: what it has
    heard placed it remembers, and no slot is placed twice."""
    cfg = KinematicConfig(assemblers=6, deliverers=6, comm_range=3.0)
    result = KinematicWorld(truss, cfg, np.random.default_rng(seed)).run()
    assert result.summary["completed"], result.summary.get("reason")
    placed = [e["slot"] for e in result.events if e["event"] == "placed"]
    assert len(placed) == len(set(placed)) == len(truss.slots)


def test_partition_rebalances_when_a_robot_falls_silent(truss):
    cfg = KinematicConfig(assemblers=6, deliverers=6, max_time=400.0, spares=1)
    world = KinematicWorld(truss, cfg, np.random.default_rng(0))
    world.silence(2, at=120.0)
    result = world.run()
    tr = result.trace
    t, masses, H = tr["t"], tr["masses"], tr["H"]
    live = [0, 1, 3, 4, 5]
    before = (t > 100.0) & (t < 120.0)
    assert np.abs(masses[before] - 1.0).max() < 0.05 and H[before].max() < 0.01
    # its neighbours take its region at once (H, of the five, jumps: the paper's Fig. 6) ...
    assert H[(t >= 120.0) & (t < 121.0)].max() > 0.05  # (found missing 0.5 s later)
    after = t > 180.0  # ... and within a minute the five share Q equally again
    assert after.any()
    assert np.abs(masses[after][:, live] - 1.0).max() < 0.05 and H[after].max() < 0.01
    agents = world.state.assemblers
    assert all(agents[i].roster.team == set(live) for i in live)
    raw = [agents[i].cover.cell.mass for i in live]
    assert sum(raw) == pytest.approx(world.density.total_mass, rel=1e-6)
    with pytest.raises(Exception, match="no assembler 6"):
        world.silence(6, at=1.0)


def _commands_equal(a, b) -> bool:
    same = (a.action == b.action and a.target == b.target and a.messages == b.messages
            and (a.goal is None) == (b.goal is None))
    if a.goal is not None and b.goal is not None:
        same = same and np.array_equal(a.goal, b.goal)
    if a.broadcast is not None or b.broadcast is not None:
        x, y = a.broadcast, b.broadcast
        same = same and x.demand == y.demand and x.state is y.state and np.array_equal(
            x.centre, y.centre) and x.mass == y.mass and x.team == y.team
    return same


def record_decisions(world, rounds: int, every: int = 1):
    """(agent before its step, observation, command) of every decision at `rounds` rounds,
    one in `every`, of a real build, from its first round."""
    from trussim.envs import runner

    seen = []
    now = {"round": 0}
    original = {cls: cls.step for cls in (AssemblerAgent, DelivererAgent)}

    def recording(step_of):
        def step(self, obs):
            if now["round"] % every:
                return step_of(self, obs)
            before = copy.deepcopy(self)
            command = step_of(self, obs)
            seen.append((before, copy.deepcopy(obs), copy.deepcopy(command)))
            return command
        return step

    for cls, step_of in original.items():
        cls.step = recording(step_of)
    try:
        step = world.begin()
        while not step.over and now["round"] < rounds * every:
            step = runner._round(world)
            now["round"] += 1
    finally:
        for cls, step_of in original.items():
            cls.step = step_of
    return seen


def replays(seen) -> None:
    kinds = {type(a).__name__ for a, _, _ in seen}
    assert kinds == {"AssemblerAgent", "DelivererAgent"}
    for agent, obs, command in seen:
        again = copy.deepcopy(agent).step(obs)
        assert _commands_equal(again, command), (type(agent).__name__, agent.id, obs.time)


def test_decisions_replay_without_the_world(truss):
    """Observations recorded at 100 rounds of a real build (one in three, from its start
    through the first coverage into construction), replayed into deep copies of the agents
    once the world is gone, give the same commands: nothing else went into them."""
    world = KinematicWorld(truss, KinematicConfig(assemblers=4, deliverers=4, comm_range=6.0),
                           np.random.default_rng(1))
    world.prepare()
    seen = record_decisions(world, rounds=100, every=3)
    assert any(c.action == "handover" for _, _, c in seen)  # construction has begun
    del world
    replays(seen)


# -- the physics world ---------------------------------------------------------------------
PORTAL = Path(__file__).resolve().parent / "data" / "portal.toml"


def physics_world(max_time: float, assemblers: int = 2, deliverers: int = 2):
    from trussim.envs.physics import PhysicsConfig, PhysicsWorld

    config = PhysicsConfig(assemblers=assemblers, deliverers=deliverers, max_time=max_time)
    return PhysicsWorld(load_structure(PORTAL), config, np.random.default_rng(0))


def test_physics_bases_follow_their_centres_and_rebalance_when_one_falls_silent():
    world = physics_world(max_time=90.0, assemblers=3)
    world.silence(0, at=45.0)  # the robot at one end: the other two must move
    result = world.run()
    tr = result.trace
    t, masses, H, centres = tr["t"], tr["masses"], tr["H"], tr["centres"]
    end = result.summary["coverage_time"]
    assert 0.0 < end < 30.0  # the first coverage ran in the robots, in physics time
    # the centres moved from where the robots stood, and the bases went after them
    assert np.linalg.norm(centres[-1] - centres[0], axis=1).max() > 0.1
    before = (t > end) & (t < 45.0)
    assert np.abs(masses[before] - 1.0).max() < 0.05 and H[before].max() < 0.01
    # its neighbours take its region, and then share Q equally between the two of them
    assert H[(t >= 45.0) & (t < 46.0)].max() > 0.05
    after = t > 75.0
    assert after.any() and np.abs(masses[after][:, [1, 2]] - 1.0).max() < 0.05
    assert H[after].max() < 0.01
    assert all(world.assembler_agents[i].roster.team == {1, 2} for i in (1, 2))


def test_physics_decisions_replay_without_the_world():
    world = physics_world(max_time=60.0)
    seen = record_decisions(world, rounds=500)  # 100 decisions of each robot (10 Hz)
    assert len(seen) == 100 * 4
    del world
    replays(seen)
