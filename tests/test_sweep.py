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
