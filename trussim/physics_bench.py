"""Physics speed, measured in one run: the full build loop (physics + agents + skills + IK),
the same run replayed from its recorded controls and weld switches (bare physics), and the
robots alone; printed with their ratios."""

from __future__ import annotations

import time

import mujoco
import numpy as np

from trussim.envs.physics import PHYSICS_SUBSTEPS, PhysicsConfig, PhysicsWorld
from trussim.models.robots import (
    BIT_GROUND,
    BIT_ROBOT,
    TIMESTEP,
    add_home_key,
    robots_only_spec,
)
from trussim.models.truss import load_structure


def replay(world: PhysicsWorld, states: dict) -> tuple[float, int, float]:
    """Re-run a finished build from its logs alone; (wall s, steps, max qpos difference)."""
    fresh = PhysicsWorld(world.truss, world.config, np.random.default_rng(0))
    m, d = fresh.model, fresh.data
    pool = fresh.welds
    ctrl = states["ctrl"]
    log = list(zip(states["weld_tick"], states["weld_kind"], states["weld_id"],
                   states["weld_obj1"], states["weld_obj2"], states["weld_data"], strict=True))
    k = 0
    t0 = time.perf_counter()
    for tick in range(len(ctrl)):
        while k < len(log) and log[k][0] == tick:
            _, kind, eq, b1, b2, row = log[k]
            if kind == "release":
                pool.release(d, int(eq))
            elif kind == "solidify":
                m.geom_conaffinity[int(eq)] = BIT_GROUND | BIT_ROBOT
            else:
                pool.restore(d, int(eq), int(b1), int(b2), row)
            k += 1
        d.ctrl[:] = ctrl[tick]
        mujoco.mj_step(m, d, nstep=PHYSICS_SUBSTEPS)
    wall = time.perf_counter() - t0
    diff = float(np.abs(d.qpos - world.data.qpos).max())
    return wall, len(ctrl) * PHYSICS_SUBSTEPS, diff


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
    bare_wall, bare_steps, diff = replay(world, result.states)
    bare = bare_steps / bare_wall
    alone = robots_alone(assemblers, deliverers, 20_000)
    out(f"physics build of {truss.name}, {assemblers}+{deliverers} robots, "
        f"{result.summary['simulated_time']:.0f} s simulated, "
        f"{result.summary['parts_placed']}/{result.summary['parts_required']} parts placed")
    out(f"  full loop (physics + agents + IK)   {full:9.0f} steps/s  "
        f"({full * TIMESTEP:.1f}x real time)")
    out(f"  bare physics (replayed from logs)   {bare:9.0f} steps/s  full/bare = "
        f"{full / bare:.2f}   (replay max |qpos| difference {diff:.2e})")
    out(f"  robots alone                        {alone:9.0f} steps/s  bare/alone = "
        f"{bare / alone:.2f}")
