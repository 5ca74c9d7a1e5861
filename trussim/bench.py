"""`trussim bench`: speed figures measured in one run, printed with ratios to a baseline
measured in the same run (never asserted in tests)."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from trussim.controllers.coverage import EqualMassCoverage
from trussim.envs.coverage_run import coverage_round
from trussim.envs.kinematic import KinematicConfig, KinematicWorld
from trussim.envs.sweep import fig4_grid, run_sweep
from trussim.machine import machine
from trussim.models.density import target_density
from trussim.models.truss import load_structure

SWEEP_AIM_S = 120.0  # the Fig. 4 sweep, 10 seeds, on 2 cores (issue 2)
SWEEP_WORKERS = 2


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
    m = machine()
    out(f"machine: {m['cpu']}, {m['cores']} cores, BLAS "
        f"{', '.join(str(b['core_type']) for b in m['blas'])}")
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
    seeds = 1 if quick else 10
    t = time.perf_counter()
    points = run_sweep("a-bridge", seeds=range(seeds), workers=SWEEP_WORKERS)
    t_sweep = time.perf_counter() - t
    done = sum(p.completed for p in points)
    whole = t_sweep * 10 / seeds
    out(f"paper Fig. 4 sweep (36 configurations, {seeds} seed{'s' * (seeds > 1)}, "
        f"{SWEEP_WORKERS} workers): {t_sweep:.1f} s, {done}/{len(points)} completed")
    out(f"  10 seeds: {whole:.0f} s{' (estimated)' if quick else ''}  "
        f"x{whole / SWEEP_AIM_S:.2f} the {SWEEP_AIM_S:.0f} s aim")
    # the same builds one by one, each with its own coverage brain: what sharing its memo of
    # regions and commands saves
    t = time.perf_counter()
    for na, nd, ta in fig4_grid():
        if na == 10:
            build_time(na, nd, ta)
    t_alone = time.perf_counter() - t
    t = time.perf_counter()
    run_sweep("a-bridge", seeds=(0,), grid=[g for g in fig4_grid() if g[0] == 10], workers=1)
    t_shared = time.perf_counter() - t
    out(f"  N_a = 10, one seed, one core: {t_alone:.1f} s build by build, {t_shared:.1f} s "
        f"sharing the coverage brain  x{t_alone / t_shared:.2f}")
