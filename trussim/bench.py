"""`trussim bench`: speed figures measured in one run, printed with ratios to a baseline
measured in the same run (never asserted in tests)."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from trussim.controllers.coverage import EqualMassCoverage
from trussim.envs.coverage_run import coverage_round
from trussim.envs.kinematic import KinematicConfig, KinematicWorld
from trussim.models.density import target_density
from trussim.models.truss import load_structure


def _best_of(fn: Callable[[], object], repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def partition_step_times(robot_counts=(4, 10, 25, 50, 100, 200), repeats: int = 3
                         ) -> list[tuple[int, float]]:
    """One coverage tick (every robot's region, mass and command) on the a-bridge."""
    density = target_density(load_structure("a-bridge"))
    rng = np.random.default_rng(0)
    out = []
    for n in robot_counts:
        ctrl = EqualMassCoverage(density, n)
        positions = rng.uniform(density.site.lower, density.site.upper, (n, 2))

        def tick(ctrl=ctrl, positions=positions):
            cells, _, observations = coverage_round(ctrl, positions, comm_range=10.0)
            for obs, cell in zip(observations, cells, strict=True):
                ctrl.command(obs, cell)

        out.append((n, _best_of(tick, repeats)))
    return out


def build_time(assemblers: int, deliverers: int, assembly_time: float, seed: int = 0
               ) -> tuple[float, dict]:
    truss = load_structure("a-bridge")
    cfg = KinematicConfig(assemblers=assemblers, deliverers=deliverers,
                          assembly_time=assembly_time)
    t = time.perf_counter()
    result = KinematicWorld(truss, cfg, np.random.default_rng(seed)).run()
    return time.perf_counter() - t, result.timing


def run(quick: bool = False, out=print) -> None:
    counts = (4, 10, 25, 50) if quick else (4, 10, 25, 50, 100, 200)
    out("partition tick on a-bridge (all robots: region, mass, command)")
    steps = partition_step_times(counts, repeats=2 if quick else 3)
    base = steps[0][1] / steps[0][0]
    for n, t in steps:
        out(f"  {n:4d} robots  {1e3 * t:8.2f} ms/tick  {1e3 * t / n:6.3f} ms/robot  "
            f"x{t / n / base:5.2f} per robot vs 4 robots")
    out("kinematic a-bridge builds (coverage + construction, wall clock)")
    t_small, timing_small = build_time(1, 1, 20.0)
    t_big, timing_big = build_time(10, 10, 20.0)
    out(f"   1+1  T_a=20  {t_small:6.2f} s  (coverage {timing_small['coverage_wall_s']:.2f} s, "
        f"{timing_small['events']} events)")
    out(f"  10+10 T_a=20  {t_big:6.2f} s  (coverage {timing_big['coverage_wall_s']:.2f} s, "
        f"{timing_big['events']} events)  x{t_big / t_small:.2f} the 1+1 build")
    # the paper's Fig. 4 sweep: N_a in {1,2,4,10}, N_d/N_a in {1,2,4}, T_a in {1,5,20}
    per_na = {}
    for na in (1, 2, 4, 10):
        per_na[na] = build_time(na, na, 5.0)[0]
    estimate = 10 * 9 * sum(per_na.values())
    out("paper Fig. 4 sweep estimate (36 configurations x 10 seeds, from one N_d = N_a, "
        f"T_a = 5 build per N_a): {estimate:.0f} s on one core")
