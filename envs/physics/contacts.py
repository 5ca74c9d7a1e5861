"""The build's collision matrix, set once on the compiled model before the first step.

Arms touch only the ground (the IK plans no path around the structure); a part in the depot
or in transit touches only the ground and the depot, so a docking fork cannot push its
neighbours along their rails; a placed part also touches robot chassis
(:meth:`Structure.solidify`), so bases collide with the structure and with each other. A
deliverer's cradle forks touch nothing: a part rides its cradle on a weld, and a fork that
got in among the pegs of a dispenser it was passing hooked on them and pinned its base for
good (a-bridge-3d seed 5). A hub rolls against rolling friction (condim 6): on the
frictionless-rolling default (condim 3) a hub let go on its rails kept the speed its
deliverer still docked at and never stopped (portal seed 0: connector 3, returned at 3 cm/s,
rolled to the wall, back out at 2 mm/s and off the rails' open end 180 s later; the ledger
still had it in the depot, the last connector, and the build stalled at 20/29).
"""

from __future__ import annotations

import mujoco

from trussim.models.robots import BIT_GROUND, BIT_PARTS, BIT_ROBOT
from trussim.models.scene import Scene

#: m, a hub's rolling friction (MuJoCo's default coefficient, which condim 3 ignores): a hub
#: let go on its rails at 3 cm/s stops 5 mm on, at 6 cm/s 10 mm (the pick-up gate); a base
#: lets go in its dock, on the last mm of its position loop (connector 3 left at 3.2 cm/s)
HUB_ROLLING = 1e-4


def filter_contacts(model: mujoco.MjModel, scene: Scene) -> None:
    part_geoms = {p.geom_id for p in scene.parts.values()}
    hubs = {p.geom_id for p in scene.parts.values() if not p.is_link}
    forks = {model.geom(f"{r.names.prefix}{name}").id for r in scene.deliverers
             for name in ("fork_front_left", "fork_front_right", "fork_rear_left",
                          "fork_rear_right")}
    arm_bodies = set()
    for r in scene.assemblers:
        for name in r.names.bodies:
            if not name.endswith("/base"):
                arm_bodies.add(model.body(name).id)
    for g in range(model.ngeom):
        body = int(model.geom_bodyid[g])
        if body in arm_bodies and model.geom_contype[g]:
            model.geom_conaffinity[g] = BIT_GROUND
        elif model.geom_contype[g] & BIT_ROBOT:
            model.geom_conaffinity[g] &= ~BIT_PARTS
        if g in part_geoms:
            model.geom_conaffinity[g] = BIT_GROUND
        if g in hubs:
            model.geom_condim[g] = 6
            model.geom_friction[g][2] = HUB_ROLLING
        if g in forks:
            model.geom_contype[g] = model.geom_conaffinity[g] = 0
