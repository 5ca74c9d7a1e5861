"""Construction in order (Sec. IV-B): the revealed density, its time derivative, and the
controller of Eq. 12 against the mathematics they stand for."""

import numpy as np
import pytest

from trussim.controllers.construction import BuildRules, grounded_parts
from trussim.controllers.coverage import (
    CoverageObservation,
    CoverageParams,
    EqualMassCoverage,
    Heard,
    _inflow,
)
from trussim.controllers.reveal import RevealedDensity, remember_starts
from trussim.controllers.voronoi import voronoi_cell
from trussim.errors import ConfigError
from trussim.models.density import target_density
from trussim.models.truss import load_structure

T_A = 5.0


@pytest.fixture(scope="module")
def corner():
    truss = load_structure("a-bridge-corner")
    rules = BuildRules(truss, "connected")
    density = target_density(truss, 2)
    return truss, rules, density, RevealedDensity(density, rules, T_A)


def _slot(truss, key):
    return next(k for k, s in enumerate(truss.slots) if s.key == key)


def test_the_corner_bridge_stands_on_one_node_and_is_otherwise_the_a_bridge():
    corner, full = load_structure("a-bridge-corner"), load_structure("a-bridge")
    assert len(corner.grounded) == 1 and len(full.grounded) > 1
    assert np.array_equal(corner.nodes[corner.grounded[0]], [0.0, 0.0, 0.0])
    assert corner.edges == full.edges and np.array_equal(corner.nodes, full.nodes)


def test_placeable_mask_is_the_placement_rule_slot_by_slot(corner):
    truss, _, _, _ = corner
    rng = np.random.default_rng(3)
    for order in ("connected", "grounded", "free"):
        rules = BuildRules(truss, order)
        for _ in range(30):
            placed = frozenset(rng.choice(len(truss.slots), rng.integers(0, 60),
                                          replace=False).tolist())
            mask = rules.placeable_mask(placed)
            assert mask.tolist() == [rules.placeable(k, placed) for k in range(len(mask))]


def test_at_the_start_only_the_grounded_connector_is_revealed(corner):
    truss, rules, density, reveal = corner
    view = reveal.view(0.0, frozenset(), {})
    ground = rules.node_slot[truss.grounded[0]]
    assert np.flatnonzero(view.fractions).tolist() == [ground]
    assert view.rate is None and view.ramp_end == np.inf
    # the floor is the target's own fraction of what is revealed
    target_fraction = density.floor / density.weights.sum()
    assert view.density.floor == pytest.approx(target_fraction * view.density.weights.sum())


def test_a_part_being_assembled_reveals_what_it_opens_at_phi_over_t_a(corner):
    truss, rules, density, reveal = corner
    ground = rules.node_slot[truss.grounded[0]]
    links = rules.node_links[truss.grounded[0]]
    view = reveal.view(12.0, frozenset(), {ground: 10.0})
    assert set(np.flatnonzero(view.fractions > 0).tolist()) == {ground, *links}
    assert view.fractions[links] == pytest.approx(2.0 / T_A)
    assert view.ramp_end == 10.0 + T_A
    assert view.rate.weights[links] == pytest.approx(density.weights[links] / T_A)
    assert view.rate.weights[ground] == 0.0
    # over T_a the part's slots are whole; once it is placed they stay so
    assert reveal.view(10.0 + T_A + 1.0, frozenset(), {ground: 10.0}).fractions[links] == \
        pytest.approx(1.0)
    # a part placed sooner than T_a after it was begun does not cut the ramp short
    early = reveal.view(11.0, frozenset({ground}), {ground: 10.0})
    assert early.fractions[links] == pytest.approx(1.0 / T_A)
    assert early.fractions[ground] == 1.0 and early.rate is not None
    done = reveal.view(10.0 + T_A, frozenset({ground}), {ground: 10.0})
    assert done.fractions[links] == pytest.approx(1.0) and done.rate is None
    assert reveal.view(11.0, frozenset({ground}), {}).fractions[links] == pytest.approx(1.0)


def test_robots_forget_an_assembly_once_its_ramp_is_over():
    starts = remember_starts({}, 10.0, T_A, {3: 9.0, 4: 2.0}, frozenset())
    assert starts == {3: 9.0, 4: 2.0}  # (4 is not placed: it is still being assembled)
    assert remember_starts(starts, 12.0, T_A, {}, frozenset({3, 4})) == {3: 9.0}
    assert remember_starts(starts, 14.0, T_A, {}, frozenset({3, 4})) == {}


def test_two_robots_that_know_the_same_hold_the_same_density(corner):
    truss, rules, density, _ = corner
    a = RevealedDensity(density, rules, T_A)
    b = RevealedDensity(density, rules, T_A)
    ground = rules.node_slot[truss.grounded[0]]
    va = a.view(7.5, frozenset({ground}), {rules.node_links[truss.grounded[0]][0]: 6.0})
    vb = b.view(7.5, frozenset([ground]), {rules.node_links[truss.grounded[0]][0]: 6.0})
    assert va.key == vb.key
    assert np.array_equal(va.density.weights, vb.density.weights)


def test_the_rate_is_the_time_derivative_of_the_revealed_density(corner):
    truss, rules, _, reveal = corner
    ground = rules.node_slot[truss.grounded[0]]
    placed = frozenset({ground, *rules.node_links[truss.grounded[0]][:2]})
    nxt = rules.node_links[truss.grounded[0]][2]
    tasks = {nxt: 30.0}
    t, h = 31.7, 1e-3
    view = reveal.view(t, placed, tasks)
    up, down = reveal.view(t + h, placed, tasks), reveal.view(t - h, placed, tasks)
    fd = (up.total_mass - down.total_mass) / (2 * h)
    assert view.rate.total == pytest.approx(fd, rel=1e-6)
    # and region by region (Eq. 11's integral, in closed form), for two robots' regions
    p, q = np.array([1.2, 0.8]), np.array([2.5, 1.9])
    for own, other in ((p, q), (q, p)):
        cell = voronoi_cell(view.density, own, np.array([1]), other[None], per_gaussian=True)
        masses = [voronoi_cell(v.density, own, np.array([1]), other[None]).mass
                  for v in (up, down)]
        assert _inflow(cell, view.density, view.rate) == pytest.approx(
            (masses[0] - masses[1]) / (2 * h), rel=1e-6)


def test_the_inflow_counts_a_gaussian_whose_ramp_begins_now(corner):
    truss, rules, _, reveal = corner
    ground = rules.node_slot[truss.grounded[0]]
    view = reveal.view(10.0, frozenset(), {ground: 10.0})  # fraction 0, rate w / T_a
    later = reveal.view(10.0 + 1e-3, frozenset(), {ground: 10.0})
    own, other = np.array([0.3, 0.2]), np.array([1.5, 1.0])
    cell = voronoi_cell(view.density, own, np.array([1]), other[None], per_gaussian=True)
    m1 = voronoi_cell(later.density, own, np.array([1]), other[None]).mass
    assert _inflow(cell, view.density, view.rate) == pytest.approx(
        (m1 - cell.mass) / 1e-3, rel=1e-6)


def _command(corner, params, heard_rate=0.0):
    truss, rules, density, reveal = corner
    ground = rules.node_slot[truss.grounded[0]]
    view = reveal.view(31.0, frozenset({ground}), {rules.node_links[truss.grounded[0]][0]: 30.0})
    coverage = EqualMassCoverage(density, 2, params)
    own, other = np.array([0.6, 0.4]), np.array([0.1, 0.9])
    obs_other = CoverageObservation(1, other, (Heard(0, own, 1.0),), 2, view.density, view.rate,
                                    view.key)
    mass_other = coverage.mass(coverage.region(obs_other), 2, view.density)
    obs = CoverageObservation(0, own, (Heard(1, other, mass_other, heard_rate),), 2,
                              view.density, view.rate, view.key)
    return coverage.command(obs), obs


def test_eq_12_makes_the_robots_own_term_of_dh_dt_non_positive(corner):
    free = CoverageParams(max_speed=1e9, step_fraction=1e9)
    cmd, _ = _command(corner, free)
    assert cmd.feed_forward != 0.0
    assert cmd.cost_rate <= 0.0
    assert not cmd.settled  # (a density that changes is never settled)
    # Eq. 15: a neighbour's positive term is made up for by a larger gain
    said = 10.0 * abs(cmd.cost_rate)
    worse, _ = _command(corner, free, heard_rate=said)
    assert worse.cost_rate == pytest.approx(-said, rel=1e-9)
    assert np.linalg.norm(worse.velocity) > np.linalg.norm(cmd.velocity)


def test_without_the_feed_forward_the_command_is_eq_7(corner):
    params = CoverageParams(feed_forward=False, max_speed=1e9, step_fraction=1e9)
    cmd, obs = _command(corner, params)
    assert cmd.feed_forward == 0.0
    local = cmd.mass * obs.heard[0].mass
    J = cmd.J
    expected = params.gain * local * J / (J @ J + (params.lam * local) ** 2)
    assert np.allclose(cmd.velocity, expected, rtol=1e-12, atol=0)


def test_construction_in_order_needs_ground_robots_and_an_assembly_time(corner):
    truss, rules, _, _ = corner
    with pytest.raises(ConfigError, match="dim 2"):
        RevealedDensity(target_density(truss, 3), rules, T_A)
    with pytest.raises(ConfigError, match="assembly-time"):
        RevealedDensity(target_density(truss, 2), rules, 0.0)


def test_grounded_parts_follow_placed_chains_only(corner):
    truss, rules, _, _ = corner
    ground = rules.node_slot[truss.grounded[0]]
    link = rules.node_links[truss.grounded[0]][0]
    far = next(n for n in truss.slots[link].nodes if n != truss.grounded[0])
    assert grounded_parts(rules, {ground, link, rules.node_slot[far]}) == {
        ground, link, rules.node_slot[far]}
    assert grounded_parts(rules, {link, rules.node_slot[far]}) == set()
