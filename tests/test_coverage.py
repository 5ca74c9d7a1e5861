"""The coverage controller (Eqs. 4-7): local, exact, and it partitions the built-ins."""

import ast
from pathlib import Path

import numpy as np
import pytest

from trussim.controllers.coverage import (
    CoverageObservation,
    EqualMassCoverage,
    Heard,
    cost,
    local_step_limit,
    relative_spread,
)
from trussim.envs.coverage_run import coverage_round, initial_deployment, run_coverage
from trussim.envs.kinematic import depot_position
from trussim.models.density import target_density
from trussim.models.truss import load_structure

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bridge():
    density = target_density(load_structure("a-bridge"))
    return density, EqualMassCoverage(density, 6)


def scattered(density, n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(density.site.lower + 0.5, density.site.upper - 0.5, (n, 2))


def test_hand_built_observation_gives_the_team_command(bridge):
    density, ctrl = bridge
    positions = scattered(density, 6, 0)
    cells, masses, observations = coverage_round(ctrl, positions, comm_range=10.0)
    for i in range(6):
        obs = CoverageObservation(i, positions[i].copy(), tuple(
            Heard(j, positions[j].copy(), float(masses[j])) for j in range(6) if j != i))
        alone = ctrl.command(obs)
        team = ctrl.command(observations[i], cells[i])
        assert np.array_equal(alone.velocity, team.velocity)


def test_command_ignores_robots_outside_the_neighbourhood(bridge):
    """With its own position and its neighbours' broadcasts fixed, moving any other robot
    leaves robot 0's command bit-identical."""
    density, ctrl = bridge
    positions = scattered(density, 6, 1)
    _, _, observations = coverage_round(ctrl, positions, comm_range=10.0)
    obs = observations[0]
    cell = ctrl.region(obs)
    base = ctrl.command(obs)
    others = [h for h in obs.heard if h.id not in cell.neighbours]
    assert others, "the test needs a robot that is heard but is not a Voronoi neighbour"
    rng = np.random.default_rng(2)
    for h in others:
        for _ in range(3):
            moved = tuple(Heard(x.id, x.position + (rng.normal(0, 0.05, 2) if x is h else 0),
                                x.mass * (1.3 if x is h else 1.0)) for x in obs.heard)
            probe = CoverageObservation(0, obs.position, moved)
            if ctrl.region(probe).neighbours != cell.neighbours:
                continue  # moved close enough to become a neighbour: not the case tested
            assert np.array_equal(ctrl.command(probe).velocity, base.velocity)


def test_j_is_the_gradient_of_the_local_product(bridge):
    """Eq. 6 against central differences of prod over {i} u N_i of the masses."""
    density, ctrl = bridge
    positions = scattered(density, 6, 3)
    cells, _, observations = coverage_round(ctrl, positions, comm_range=10.0)
    for i in range(6):
        local = (i, *cells[i].neighbours)
        J = ctrl.command(observations[i], cells[i]).J
        eps = 1e-6
        numeric = np.zeros(2)
        for axis in range(2):
            vals = []
            for sign in (1, -1):
                p = positions.copy()
                p[i, axis] += sign * eps
                _, m, _ = coverage_round(ctrl, p, comm_range=10.0)
                vals.append(np.prod(m[list(local)]))
            numeric[axis] = (vals[0] - vals[1]) / (2 * eps)
        assert np.allclose(J, numeric, rtol=1e-4, atol=1e-8 * np.abs(numeric).max())


def test_command_moves_down_the_cost(bridge):
    """A small step along every robot's command lowers H = 1 - prod M (dH/dt <= 0)."""
    density, ctrl = bridge
    positions = scattered(density, 6, 4)
    cells, masses, observations = coverage_round(ctrl, positions, comm_range=10.0)
    velocity = np.array([ctrl.command(o, c).velocity
                         for o, c in zip(observations, cells, strict=True)])
    _, after, _ = coverage_round(ctrl, positions + 1e-4 * velocity, comm_range=10.0)
    assert cost(after) < cost(masses)


def test_local_step_limit_maximises_the_linearised_product():
    m = np.array([1.3, 0.7, 0.9])
    g = np.array([-1.0, 0.8, 0.1])
    s = local_step_limit(m, g)
    grid = np.linspace(0, 1.29, 20001)
    best = grid[np.argmax(np.prod(m[None] + grid[:, None] * g[None], axis=1))]
    assert s == pytest.approx(best, abs=1e-4)
    assert local_step_limit(m, np.abs(g)) == np.inf


def test_local_step_limit_returns_the_root_itself():
    """Wherever the linearised product has an interior maximum, the step is that root. (The
    loop once judged the old step converged but returned the next one, which may fall back to
    bisection: half the root in 27 % of these cases, so the partition moved with the last bits
    of its inputs, e.g. when the structure was shifted.)"""
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(3000):
        n = int(rng.integers(2, 6))
        m, g = rng.uniform(0.5, 1.5, n), rng.normal(size=n)
        if not (g < 0).any() or np.sum(g / m) <= 0:
            continue
        s = local_step_limit(m, g)
        assert abs(np.sum(g / (m + s * g))) < 1e-9, (m, g, s)
        checked += 1
    assert checked > 1000




@pytest.mark.parametrize("robots", [4, 6, 10])
def test_partition_of_the_a_bridge_balances_the_masses(robots):
    """The issue's check: spread <= 0.05 for 9 of 10 seeds, cost non-increasing."""
    density = target_density(load_structure("a-bridge"))
    ctrl = EqualMassCoverage(density, robots)
    seeds = range(10) if robots < 10 else range(4)  # the 10-seed sweep at 10 robots: slow test
    good = 0
    for seed in seeds:
        start = initial_deployment(density.site, depot_position(density), robots,
                                   np.random.default_rng(seed))
        run = run_coverage(ctrl, start, comm_range=10.0)
        assert np.diff(run.cost).max() <= 1e-9
        assert run.cost[-1] < run.cost[0]
        good += relative_spread(run.final_masses) <= 0.05
    assert good >= len(seeds) - (1 if len(seeds) == 10 else 0)


@pytest.mark.slow
def test_partition_ten_robots_ten_seeds():
    density = target_density(load_structure("a-bridge"))
    ctrl = EqualMassCoverage(density, 10)
    good = 0
    for seed in range(10):
        start = initial_deployment(density.site, depot_position(density), 10,
                                   np.random.default_rng(seed))
        run = run_coverage(ctrl, start, comm_range=10.0)
        assert np.diff(run.cost).max() <= 1e-9
        good += relative_spread(run.final_masses) <= 0.05
    assert good >= 9


def test_deployment_starts_beside_the_depot():
    density = target_density(load_structure("a-bridge"))
    depot = depot_position(density)
    start = initial_deployment(density.site, depot, 10, np.random.default_rng(0))
    assert np.all(np.linalg.norm(start - depot, axis=1) < 3.5)
    assert np.all(start[:, 1] < density.site.lower[1] + 1.0)  # a row at the front of Q


def test_deployment_beside_q_stays_spaced_and_partitions():
    """A depot off Q's x range (the physics site's, 3.4 m west of a-bridge-3d): the row moves
    to Q's nearest end instead of stacking on its boundary, and coverage then balances every
    seed (stacked robots held no mass, reported themselves stuck and stopped after 14 steps
    with a spread of 1.8)."""
    density = target_density(load_structure("a-bridge-3d"))
    depot = np.array([density.site.lower[0] - 2.7, density.site.lower[1]])
    ctrl = EqualMassCoverage(density, 4)
    for seed in range(6):
        start = initial_deployment(density.site, depot, 4, np.random.default_rng(seed))
        gaps = np.linalg.norm(start[:, None] - start[None], axis=2)[np.triu_indices(4, 1)]
        assert gaps.min() > 0.5 - 2 * 0.1 - 1e-9
        assert start[:, 0].min() < density.site.lower[0] + 0.5  # at the depot's end of Q
        run = run_coverage(ctrl, start, comm_range=10.0)
        assert relative_spread(run.final_masses) <= 0.05, seed


def test_controllers_import_neither_envs_nor_mujoco():
    for path in sorted((ROOT / "controllers").glob("*.py")):
        if path.name == "ik.py":  # the mink adapter is the one exception
            continue
        tree = ast.parse(path.read_text())
        names = []
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names += [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names.append(node.module)
        for name in names:
            assert not name.startswith(("trussim.envs", "mujoco", "mink")), (path.name, name)


def test_importing_the_brains_loads_no_world_and_no_mujoco():
    import subprocess
    import sys

    code = ("import sys, trussim.controllers.coverage, trussim.controllers.assembler, "
            "trussim.controllers.deliverer, trussim.controllers.voronoi; "
            "bad = [m for m in sys.modules if m.startswith(('mujoco', 'mink', 'trussim.envs'))];"
            "print(bad); sys.exit(1 if bad else 0)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


def test_a_robot_with_an_empty_region_drives_into_q():
    """Robot 0 stands outside Q behind robot 1, which is nearer to every point of Q: its
    region is empty and Eq. 7 is 0/0. It heads straight for Q at top speed instead."""
    density = target_density(load_structure("a-bridge-3d"), 2)
    ctrl = EqualMassCoverage(density, 2)
    lo = density.site.lower
    inside = np.array([lo[0] + 0.3, lo[1] + 0.2])
    outside = np.array([lo[0] - 2.0, lo[1] + 0.2])
    obs = CoverageObservation(0, outside, (Heard(1, inside, 1.0),))
    assert ctrl.region(obs).mass == 0.0
    v = ctrl.command(obs).velocity
    assert np.all(np.isfinite(v))
    assert np.allclose(v, [ctrl.params.max_speed, 0.0])
    assert not ctrl.command(obs).settled
