"""Parameter sweeps of kinematic builds, such as the paper's Fig. 4 (Sec. III-B).

Builds that differ only in the deliverers and the assembly time share their coverage brain
(one per (assemblers, seed) group): its memo of regions and commands, whose inputs repeat
from build to build while the same assemblers start from the same deployment and settle the
same way; the groups run in parallel worker processes. A memo returns what the computation
would, bit for bit: each build is exactly the build `trussim build` would make.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from trussim.envs.kinematic import KinematicConfig, KinematicWorld
from trussim.errors import ConfigError
from trussim.models.truss import Truss, load_structure

#: The paper's Fig. 4 grid: N_a, N_d / N_a and T_a (s).
FIG4_ASSEMBLERS = (1, 2, 4, 10)
FIG4_RATIOS = (1, 2, 4)
FIG4_ASSEMBLY_TIMES = (1.0, 5.0, 20.0)


@dataclass(frozen=True)
class SweepPoint:
    """One build of a sweep: its parameters and the figures Fig. 4 plots."""

    assemblers: int
    deliverers: int
    assembly_time: float
    seed: int
    completed: bool
    construction_time: float
    mean_delivery_travel: float


def fig4_grid() -> list[tuple[int, int, float]]:
    """(N_a, N_d, T_a) for the 36 configurations of Fig. 4."""
    return [(na, na * r, ta) for na in FIG4_ASSEMBLERS for r in FIG4_RATIOS
            for ta in FIG4_ASSEMBLY_TIMES]


def _group(job: tuple[Truss, int, int, tuple[tuple[int, float], ...]]) -> list[SweepPoint]:
    """Every build of one (assemblers, seed) group, with one coverage brain."""
    truss, assemblers, seed, rest = job
    coverage = None
    out = []
    for deliverers, assembly_time in rest:
        config = KinematicConfig(assemblers=assemblers, deliverers=deliverers,
                                 assembly_time=assembly_time)
        world = KinematicWorld(truss, config, np.random.default_rng(seed), coverage=coverage)
        coverage = world.coverage
        s = world.run().summary
        out.append(SweepPoint(assemblers, deliverers, assembly_time, seed, s["completed"],
                              s["construction_time"], s["mean_delivery_travel"]))
    return out


def run_sweep(structure: str | Truss = "a-bridge", seeds: Iterable[int] = range(10),
              grid: Sequence[tuple[int, int, float]] | None = None, workers: int = 2
              ) -> list[SweepPoint]:
    """Every (N_a, N_d, T_a) of `grid` (default: Fig. 4's) for every seed, in grid order then
    seed order; `workers` processes (1: in this one)."""
    truss = structure if isinstance(structure, Truss) else load_structure(structure)
    grid = fig4_grid() if grid is None else list(grid)
    seeds = [int(s) for s in seeds]
    if workers < 1:
        raise ConfigError(f"a sweep needs at least one worker, got {workers}")
    if not grid or not seeds:
        raise ConfigError("a sweep needs at least one configuration and one seed")
    groups: dict[int, list[tuple[int, float]]] = {}
    for na, nd, ta in grid:
        groups.setdefault(int(na), []).append((int(nd), float(ta)))
    # the biggest teams first, so that no long group starts last
    jobs = [(truss, na, seed, tuple(rest)) for na, rest in
            sorted(groups.items(), key=lambda g: -g[0]) for seed in seeds]
    if workers == 1:
        results = [_group(job) for job in jobs]
    else:
        # fork where there is one: it needs no `if __name__ == "__main__"` guard in the
        # caller's script and starts at once (the workers run numpy only, no threads of ours)
        method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
        with multiprocessing.get_context(method).Pool(workers) as pool:
            results = pool.map(_group, jobs, chunksize=1)
    points = {(p.assemblers, p.deliverers, p.assembly_time, p.seed): p
              for group in results for p in group}
    return [points[(int(na), int(nd), float(ta), s)] for na, nd, ta in grid for s in seeds]
