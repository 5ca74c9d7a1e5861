"""The paper's Fig. 4 sweep (Sec. III-B): construction time and delivery travel over N_a,
N_d and T_a, as :class:`SweepPoint` values.

It runs through :mod:`trussim.sweeps` (no table written): builds that differ only in the
deliverers and the assembly time share their coverage brain (one per (assemblers, seed)
group), whose memo returns what the computation would, bit for bit: each build is exactly
the build `trussim build` would make.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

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
    from trussim.sweeps import SweepSpec
    from trussim.sweeps import run_sweep as run

    spec = SweepSpec({"structure": truss}, (), (
        ("assemblers", tuple(int(na) for na, _, _ in grid)),
        ("deliverers", tuple(int(nd) for _, nd, _ in grid)),
        ("assembly_time", tuple(float(ta) for _, _, ta in grid))), tuple(seeds))
    points = []
    for row in run(spec, None, workers=workers):
        p, s = row.point, row.summary
        points.append(SweepPoint(p.params["assemblers"], p.params["deliverers"],
                                 p.params["assembly_time"], p.seed, s["completed"],
                                 s["construction_time"], s["mean_delivery_travel"]))
    return points
