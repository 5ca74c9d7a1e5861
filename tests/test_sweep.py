"""Sweeps: each build is the build `trussim.build` makes, in one process or in several."""

import pytest

import trussim
from trussim.envs.sweep import fig4_grid, run_sweep
from trussim.errors import ConfigError

GRID = [(2, 2, 1.0), (2, 4, 20.0), (1, 2, 5.0)]


def test_fig4_grid_is_the_papers_36_configurations():
    grid = fig4_grid()
    assert len(grid) == len(set(grid)) == 36
    assert {na for na, _, _ in grid} == {1, 2, 4, 10}
    assert {nd // na for na, nd, _ in grid} == {1, 2, 4}
    assert {ta for _, _, ta in grid} == {1.0, 5.0, 20.0}


def test_sweep_builds_are_the_single_builds():
    """A shared coverage phase changes nothing: every figure equals the one-off build's."""
    points = run_sweep("a-bridge", seeds=(0, 3), grid=GRID, workers=1)
    assert [(p.assemblers, p.deliverers, p.assembly_time, p.seed) for p in points] == [
        (na, nd, ta, s) for na, nd, ta in GRID for s in (0, 3)]
    for p in points:
        s = trussim.build("a-bridge", assemblers=p.assemblers, deliverers=p.deliverers,
                          assembly_time=p.assembly_time, seed=p.seed)
        assert p.completed and s["completed"]
        assert p.construction_time == s["construction_time"]
        assert p.mean_delivery_travel == s["mean_delivery_travel"]
    assert run_sweep("a-bridge", seeds=(0, 3), grid=GRID, workers=2) == points


def _same_run(a, b) -> None:
    import numpy as np

    assert a.summary == b.summary and a.events == b.events
    assert a.trace.keys() == b.trace.keys()
    for k in a.trace:
        assert np.array_equal(a.trace[k], b.trace[k]), k


def test_a_first_coverage_is_shared_only_by_builds_that_differ_after_it():
    """Builds that differ only in T_a start construction from one first coverage (a copy of
    the build as it ended); what they build is what each builds alone, bit for bit. Another
    seed, another team or a build with failures runs its own."""
    import numpy as np

    from trussim.envs.failures import parse_failure
    from trussim.envs.kinematic import KinematicConfig, KinematicWorld
    from trussim.models.truss import load_structure

    truss = load_structure("a-bridge")

    def build(brain=None, seed=0, **kw):
        cfg = KinematicConfig(**{"assemblers": 4, "deliverers": 4, **kw})
        world = KinematicWorld(truss, cfg, np.random.default_rng(seed), coverage=brain)
        return world.run(), world.coverage

    first, brain = build(assembly_time=5.0)
    assert not first.timing["coverage_shared"] and len(brain.starts) == 1
    shared, _ = build(brain, assembly_time=20.0)
    assert shared.timing["coverage_shared"]
    _same_run(shared, build(assembly_time=20.0)[0])
    assert shared.summary["construction_time"] != first.summary["construction_time"]
    # (local-travel's deliverers weigh travel by T_a: told the new one, they rank as alone)
    _, travel = build(assembly_time=5.0, policy="local-travel")
    shared, _ = build(travel, assembly_time=20.0, policy="local-travel")
    assert shared.timing["coverage_shared"]
    _same_run(shared, build(assembly_time=20.0, policy="local-travel")[0])
    for seed, kw in ((1, {}), (0, {"deliverers": 8}),
                     (0, {"spares": 1, "failures": (parse_failure("assembler:1@100"),)})):
        own, _ = build(brain, seed, assembly_time=20.0, **kw)
        assert not own.timing["coverage_shared"]
        _same_run(own, build(None, seed, assembly_time=20.0, **kw)[0])


def test_coverage_brain_of_another_build_is_refused():
    import numpy as np

    from trussim.envs.kinematic import KinematicConfig, KinematicWorld
    from trussim.models.truss import load_structure

    truss = load_structure("a-bridge")
    other = KinematicWorld(truss, KinematicConfig(assemblers=3), np.random.default_rng(1))
    with pytest.raises(ConfigError, match="same structure, dimension, team size"):
        KinematicWorld(truss, KinematicConfig(assemblers=2), np.random.default_rng(0),
                       coverage=other.coverage)
    m = KinematicWorld(load_structure("m-bridge"), KinematicConfig(assemblers=3),
                       np.random.default_rng(0))
    with pytest.raises(ConfigError, match="same structure"):
        KinematicWorld(truss, KinematicConfig(assemblers=3), np.random.default_rng(0),
                       coverage=m.coverage)


@pytest.mark.parametrize("kw, match", [({"workers": 0}, "worker"), ({"seeds": ()}, "seed"),
                                       ({"grid": []}, "configuration")])
def test_bad_sweep_is_refused(kw, match):
    with pytest.raises(ConfigError, match=match):
        run_sweep("a-bridge", **{"seeds": (0,), "grid": GRID, **kw})
