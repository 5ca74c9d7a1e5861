"""Physics speed, measured in one run: the full build loop (physics + agents + skills + IK),
the same run replayed from its recorded controls and weld switches (bare physics), and the
robots alone; printed with their ratios."""

from __future__ import annotations

import time

import mujoco
import numpy as np

from trussim.envs.physics import PhysicsConfig, PhysicsWorld
from trussim.envs.states import model_from_bytes, parse_states
from trussim.envs.states import replay as replay_states
from trussim.models.robots import TIMESTEP, add_home_key, robots_only_spec
from trussim.models.truss import load_structure


def replay(result) -> tuple[float, int, str]:
    """Re-run a finished build from its record alone, checking every recorded frame bit for
    bit; (wall s, physics steps, what the check found)."""
    recorded = parse_states(result.states, "the bench run")
    model = model_from_bytes(result.scene_mjb)
    t0 = time.perf_counter()
    outcome = replay_states(model, recorded, check=True)
    wall = time.perf_counter() - t0
    found = ("bit for bit" if outcome.first_mismatch is None else
             f"differs at tick {outcome.first_mismatch} ({outcome.what})")
    return wall, outcome.ticks * recorded.substeps, found


def robots_alone(na: int, nd: int, steps: int) -> float:
    spec, names = robots_only_spec(na, nd, [(2.0 * i, 0.0, 0.0) for i in range(na + nd)])
    model = add_home_key(spec, names)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return steps / (time.perf_counter() - t0)


def run(structure: str, assemblers: int, deliverers: int, max_time: float, out=print) -> None:
    truss = load_structure(structure)
    world = PhysicsWorld(truss, PhysicsConfig(assemblers=assemblers, deliverers=deliverers,
                                              max_time=max_time), np.random.default_rng(0))
    t0 = time.perf_counter()
    result = world.run()
    full_wall = time.perf_counter() - t0
    steps = result.summary["physics_steps"]
    full = steps / full_wall
    bare_wall, bare_steps, diff = replay(result)
    bare = bare_steps / bare_wall
    alone = robots_alone(assemblers, deliverers, 20_000)
    out(f"physics build of {truss.name}, {assemblers}+{deliverers} robots, "
        f"{result.summary['simulated_time']:.0f} s simulated, "
        f"{result.summary['parts_placed']}/{result.summary['parts_required']} parts placed")
    out(f"  full loop (physics + agents + IK)   {full:9.0f} steps/s  "
        f"({full * TIMESTEP:.1f}x real time)")
    out(f"  bare physics (replayed from logs)   {bare:9.0f} steps/s  full/bare = "
        f"{full / bare:.2f}   (replay: {diff})")
    out(f"  robots alone                        {alone:9.0f} steps/s  bare/alone = "
        f"{bare / alone:.2f}")
