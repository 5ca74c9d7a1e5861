"""Construction in order in both worlds: every placement joined to the ground when it is
made, the partition following the revealed density, and a failure survived."""

import dataclasses

import numpy as np
import pytest
from physics_case import STRUCTURE as PORTAL

import trussim
from trussim.controllers.construction import BuildRules, grounded_parts
from trussim.envs.failures import parse_failure
from trussim.envs.kinematic import KinematicConfig, KinematicWorld
from trussim.envs.runfolder import read_events
from trussim.envs.trace import read_trace
from trussim.models.truss import load_structure
from trussim.render.figures import density_grid
from trussim.render.runs import open_run
from trussim.render.topdown import TopDown

#: the two masses of a 2 + 2 ordered build, once the first coverage has settled: the issue's
#: limit (Fig. 8 "almost identical"); measured at most 0.041 (T_a = 5 s, seed 0)
MASS_SPREAD_LIMIT = 0.10
#: H over the build; measured at most 4.3e-4
COST_LIMIT = 0.01


def _connected_placements(truss, events) -> list[str]:
    """Placements not joined to the ground through parts placed before them."""
    rules = BuildRules(truss, "connected")
    index = {s.key: k for k, s in enumerate(truss.slots)}
    placed: set[int] = set()
    bad = []
    for e in (e for e in events if e["event"] == "placed"):
        placed.add(index[e["slot"]])
        if index[e["slot"]] not in grounded_parts(rules, placed):
            bad.append(e["slot"])
    return bad


def _ordered(seed=0, failures=(), spares=0):
    truss = load_structure("a-bridge-corner")
    cfg = KinematicConfig(assemblers=2, deliverers=2, order="connected", failures=failures,
                          spares=spares)
    return truss, KinematicWorld(truss, cfg, np.random.default_rng(seed)).run()


@pytest.fixture(scope="module")
def ordered(tmp_path_factory):
    """A run folder of the default ordered build (2 + 2, T_a = 5 s, seed 0)."""
    out = tmp_path_factory.mktemp("ordered") / "run"
    summary = trussim.build("a-bridge-corner", assemblers=2, deliverers=2, order="connected",
                            out=out)
    return load_structure("a-bridge-corner"), summary, out


def test_an_ordered_build_grows_from_its_one_grounded_node(ordered):
    truss, summary, out = ordered
    assert summary["completed"] and summary["order"] == "connected"
    events = read_events(out / "events.jsonl")
    assert _connected_placements(truss, events) == []
    first = next(e for e in events if e["event"] == "placed")
    assert first["slot"] == truss.slots[BuildRules(truss).node_slot[truss.grounded[0]]].key


def test_the_partition_follows_the_revealed_density(ordered):
    _, summary, out = ordered
    trace = read_trace(out / "trace.npz")
    t, masses, H = trace["t"], trace["masses"], trace["H"]
    after = t > summary["coverage_time"] + 1e-9
    spread = np.abs(masses[after, 0] - masses[after, 1]) / masses[after].mean(axis=1)
    assert spread.max() < MASS_SPREAD_LIMIT
    assert H[after].max() < COST_LIMIT


def test_the_top_down_picture_shows_the_density_as_revealed(ordered):
    truss, _, out = ordered
    view = TopDown(open_run(out))
    view.draw(0.0)
    start = np.asarray(view.image.get_array()).copy()
    view.draw(view.t1)
    end = np.asarray(view.image.get_array())
    # at the start only the corner's Gaussian shows; at the end the whole target does
    full = density_grid(view.density, 120)[2]
    assert np.allclose(end, full)
    corner = truss.nodes[truss.grounded[0], :2]
    xs, ys, _ = density_grid(view.density, 120)
    far = np.hypot(*np.meshgrid(xs - corner[0], ys - corner[1])) > 2.0
    assert start[far].max() < 0.05 * full[far].max()


def test_the_grounded_placement_rule_alone_keeps_placements_connected_too():
    truss = load_structure("a-bridge-3d")
    r = KinematicWorld(truss, KinematicConfig(assemblers=3, deliverers=3),
                       np.random.default_rng(1)).run()
    assert r.summary["order"] == "grounded" and r.summary["completed"]
    assert _connected_placements(truss, r.events) == []


def test_an_ordered_build_survives_an_assembler_failing():
    truss, r = _ordered(failures=(parse_failure("assembler:1@200"),), spares=1)
    assert r.summary["completed"], r.summary["reason"]
    (failure,) = r.summary["failures"]
    assert failure["detected_at"] is not None
    assert _connected_placements(truss, r.events) == []


@pytest.mark.slow
def test_an_ordered_physics_build_welds_every_part_to_what_stands(tmp_path):
    summary = trussim.build(PORTAL, world="physics", assemblers=2, deliverers=2, seed=0,
                            order="connected", max_time=1500.0, out=tmp_path / "run")
    assert summary["completed"] and summary["order"] == "connected"
    events = read_events(tmp_path / "run" / "events.jsonl")
    assert _connected_placements(load_structure(PORTAL), events) == []


def test_feed_forward_false_reaches_either_world_s_controller():
    """`feed_forward=False` (the ablation of Figs. 7-8, a sweep parameter) turns F_i off in the
    kinematic coverage parameters and in the physics control parameters, and nothing else."""
    from trussim.api import plan_build

    kin = plan_build("a-bridge-corner", order="connected", feed_forward=False)
    assert kin.config.feed_forward is False
    world = KinematicWorld(kin.truss, kin.config, np.random.default_rng(0))
    assert world.coverage.params.feed_forward is False
    phys = plan_build("a-bridge-3d", world="physics", order="connected", feed_forward=False)
    assert phys.config.params.control.feed_forward is False
    on = plan_build("a-bridge-3d", world="physics", order="connected")
    assert phys.config.params == dataclasses.replace(
        on.config.params, control=dataclasses.replace(on.config.params.control,
                                                      feed_forward=False))
