"""One-call Python entry points; the CLI is a thin layer over these."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from trussim.controllers.coverage import EqualMassCoverage, relative_spread
from trussim.envs.coverage_run import initial_deployment, run_coverage
from trussim.envs.final_pose import write_final_pose
from trussim.envs.kinematic import KinematicConfig, KinematicWorld, depot_position
from trussim.envs.runfolder import (
    check_out_dir,
    dump_json,
    versions,
    write_events,
    write_run_folder,
)
from trussim.envs.states import write_states
from trussim.envs.trace import write_trace
from trussim.errors import ConfigError
from trussim.machine import machine
from trussim.models.density import target_density
from trussim.models.truss import Truss, load_structure

WORLDS = ("kinematic", "physics")
DEFAULT_STRUCTURE = "a-bridge-3d"


def _truss(structure: str | os.PathLike | Truss) -> Truss:
    return structure if isinstance(structure, Truss) else load_structure(structure)


def _seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def partition(structure: str | os.PathLike | Truss, robots: int, *, seed: int = 0,
              comm_range: float = 10.0, dim: int = 2, max_steps: int = 3000,
              plot: str | os.PathLike | None = None) -> dict:
    """Equal-mass partitioning alone: robots deployed beside the depot, Eq. 7 until settled."""
    truss = _truss(structure)
    if isinstance(robots, bool) or not isinstance(robots, (int, np.integer)) or robots < 1:
        raise ConfigError(f"robots must be a positive integer, got {robots!r}")
    if comm_range <= 0:
        raise ConfigError(f"comm_range must be positive, got {comm_range}")
    if plot is not None and not Path(plot).parent.exists():
        raise ConfigError(f"--plot {plot}: folder {Path(plot).parent} does not exist")
    density = target_density(truss, dim)
    controller = EqualMassCoverage(density, int(robots))
    rng = np.random.default_rng(_seed(seed))
    start = initial_deployment(density.site, depot_position(density), int(robots), rng)
    run = run_coverage(controller, start, comm_range=comm_range, max_steps=max_steps)
    result = {
        "structure": truss.name,
        "robots": int(robots),
        "seed": int(seed),
        "settled": bool(run.settled),
        "steps": run.steps,
        "masses": [float(m) for m in run.final_masses],
        "relative_spread": relative_spread(run.final_masses),
        "cost_history": [float(c) for c in run.cost],
        "positions": run.final_positions.tolist(),
    }
    if plot is not None:
        from trussim.render.figures import plot_partition

        plot_partition(density, run.final_positions, run.final_masses, plot,
                       title=f"{truss.name}: {robots} robots, seed {seed}, spread "
                             f"{result['relative_spread']:.3f}",
                       trajectory=run.positions)
    return result


def build(structure: str | os.PathLike | Truss = DEFAULT_STRUCTURE, *,
          world: str = "kinematic", assemblers: int = 4, deliverers: int = 4,
          assembly_time: float = 5.0, speed: float = 1.0, comm_range: float = 10.0,
          policy: str = "local-max", order: str = "auto", dim: int = 2, seed: int = 0,
          max_time: float | None = None, out: str | os.PathLike | None = None,
          progress: Callable[[float], None] | None = None) -> dict:
    """Build a structure and return its summary; with `out`, also write the run folder.

    `max_time` defaults to 100000 s in the kinematic world and 3600 s in the physics world.
    """
    truss = _truss(structure)
    if world not in WORLDS:
        raise ConfigError(f"unknown world {world!r}; choose one of {', '.join(WORLDS)}")
    seed = _seed(seed)
    for name, value in (("assemblers", assemblers), ("deliverers", deliverers)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ConfigError(f"{name} must be an integer, got {value!r}")
    if world == "physics":
        return _build_physics(truss, assemblers=int(assemblers), deliverers=int(deliverers),
                              comm_range=float(comm_range), policy=policy,
                              order=order,
                              seed=seed, max_time=3600.0 if max_time is None else max_time,
                              out=out, progress=progress)
    if max_time is None:
        max_time = 100_000.0
    config = KinematicConfig(assemblers=int(assemblers), deliverers=int(deliverers),
                             assembly_time=float(assembly_time), speed=float(speed),
                             comm_range=float(comm_range), policy=policy, dim=int(dim),
                             max_time=float(max_time), order=order)
    if out is not None:
        check_out_dir(out)
    result = KinematicWorld(truss, config, np.random.default_rng(seed)).run()
    summary = dict(result.summary, seed=seed)
    if out is not None:
        _write_run(out, truss, "kinematic", seed, config, summary, result)
    if progress is not None:
        progress(1.0)
    return summary


def _write_run(out, truss: Truss, world: str, seed: int, config, summary: dict, result,
               extra: dict | None = None, more=None) -> None:
    """The files every run folder holds; `more(folder)` adds a world's own."""
    run_info = {"structure": truss.to_dict(), "structure_name": truss.name, "world": world,
                "seed": seed, "config": config.__dict__, "versions": versions(),
                "machine": machine(),
                **(extra or {})}

    def fill(folder: Path) -> None:
        dump_json(summary, folder / "summary.json")
        dump_json(result.timing, folder / "timing.json")
        dump_json(run_info, folder / "run.json")
        write_events(result.events, folder / "events.jsonl")
        write_trace(result.trace, folder / "trace.npz")
        if more is not None:
            more(folder)

    write_run_folder(out, fill)


def _build_physics(truss: Truss, *, assemblers: int, deliverers: int, comm_range: float,
                   policy: str, order: str, seed: int, max_time: float,
                   out: str | os.PathLike | None, progress) -> dict:
    from trussim.envs.physics import CONTROL_DT, PhysicsConfig, PhysicsWorld
    from trussim.models.robots import TIMESTEP

    config = PhysicsConfig(assemblers=assemblers, deliverers=deliverers, policy=policy,
                           order=order, comm_range=comm_range, max_time=float(max_time))
    if out is not None:
        check_out_dir(out)
    world = PhysicsWorld(truss, config, np.random.default_rng(seed), progress=progress)
    result = world.run()
    summary = dict(result.summary, seed=seed)
    if out is not None:

        def physics_files(folder: Path) -> None:
            write_final_pose(result.final_pose, folder / "final_pose.json")
            write_states(result.states, folder / "states.npz")
            (folder / "scene.mjb").write_bytes(result.scene_mjb)

        _write_run(out, truss, "physics", seed, config, summary, result,
                   extra={"states_rate_hz": config.record_rate, "control_rate_hz": 1.0 / CONTROL_DT,
                          "physics_dt": TIMESTEP}, more=physics_files)
    if progress is not None:
        progress(1.0)
    return summary
