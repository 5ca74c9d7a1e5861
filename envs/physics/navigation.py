"""Base navigation as a skill: a path to a pose, driving along it, giving way, and getting
unstuck (a base that has not moved for a while steps aside, farther each time in a row).

Paths go round the structure's footprint, the depot walls and, where they do not box it in,
the assemblers the robot senses near it (they stand still most of the time, often where a
path along the structure would pass). Velocities come from
:func:`trussim.controllers.navigation.drive_command`, which gives way to the robots the base
senses.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from trussim.controllers.navigation import (
    Box,
    DriveParams,
    drive_command,
    plan_path,
    waypoint_passed,
)
from trussim.envs.physics.bodies import Body, DelivererBody, Nav
from trussim.envs.physics.params import PhysicsParams
from trussim.envs.physics.senses import Senses
from trussim.models.robots import ASSEMBLER, BASE_RADIUS, DELIVERER


class Navigator:
    """Drives every base; one Generator breaks the ties of robots that block each other."""

    def __init__(self, params: PhysicsParams, obstacles: list[Box], work_band: Box,
                 senses: Senses, rng: np.random.Generator):
        self.params = params.navigation
        self.docking = params.docking
        self.obstacles = obstacles
        self.work_band = work_band  # assemblers work here: no robot is pushed aside in it
        self.senses = senses
        self.rng = rng
        p = self.params
        self.drive_params = {
            kind: DriveParams(max_speed=p.drive_margin * names.max_base_speed,
                              max_yaw_rate=p.drive_margin * names.max_base_yaw_rate,
                              gain=p.position_gain, yaw_gain=p.yaw_gain)
            for kind, names in (("assembler", ASSEMBLER), ("deliverer", DELIVERER))}
        self.dock_drive = DriveParams(max_speed=self.docking.dock_speed, give_way=0.0,
                                      gain=p.position_gain, yaw_gain=p.yaw_gain)

    def go(self, body: Body, key: tuple, pose: np.ndarray | Callable[[], np.ndarray],
           precise: bool = False, tol: float | None = None,
           yaw_tol: float | None = None) -> None:
        """Point a base at a navigation pose, unless it already serves `key` (a callable
        pose is evaluated only if the key is new)."""
        if body.nav.key == key:
            return
        pose = pose() if callable(pose) else pose
        base = self.senses.bases[body.k]
        # a dock is inside the depot's keep-out margin by design: go straight there
        path = [pose[:2].copy()] if precise else plan_path(base[:2], pose[:2], self.obstacles,
                                                           self.parked(body.k))
        if precise:
            tol = self.docking.dock_tol if tol is None else tol
            yaw_tol = self.docking.dock_yaw_tol if yaw_tol is None else yaw_tol
        else:
            tol = self.params.arrive_tol if tol is None else tol
            yaw_tol = self.params.arrive_yaw_tol if yaw_tol is None else yaw_tol
        body.nav = Nav(key, pose, path, precise, tol, yaw_tol)

    def parked(self, k: int) -> list[Box]:
        """The assemblers robot k senses near it, as boxes its path goes round (one that
        waits does not step aside)."""
        bases = self.senses.bases
        return [Box(bases[o][0], bases[o][0], bases[o][1], bases[o][1]).inflated(
                    2 * BASE_RADIUS + 0.05)
                for o in self.senses.near(k, self.params.parked_range, assemblers_only=True,
                                          strict=True)]

    def watch(self, body: Body, resting: bool, skippable: bool) -> bool:
        """Progress watch of one base. True when it is stuck and `skippable` (its skill
        chooses another goal); a stuck base that is not steps aside and replans. `resting`:
        it is not trying to get anywhere now."""
        n, s = body.nav, body.stuck
        t, base = self.senses.t, self.senses.bases[body.k]
        if n.pose is None or n.done(base) or n.precise or resting:
            s.reset(t, base[:2])
            s.side_steps = 0
            return False
        if np.linalg.norm(base[:2] - s.at) > self.params.stuck_progress:
            s.reset(t, base[:2])
            return False
        if t - s.since <= self.params.stuck_time:
            return False
        s.reset(t, base[:2])
        if skippable:
            return True
        # farther each time in a row: in a knot of robots a short step lands in the knot
        # again (three deliverers and a waiting assembler once stayed jammed behind the
        # bridge until the stall timeout)
        s.side_steps += 1
        reach = self.params.side_step * min(s.side_steps, self.params.side_step_growth)
        angle = float(self.rng.uniform(0.0, 2.0 * math.pi))
        side = base[:2] + reach * np.array([math.cos(angle), math.sin(angle)])
        for box in self.obstacles:
            side = box.push_out(side)
        # (planned round the keep-out boxes: driven straight, a side step once put a base
        # inside the structure)
        n.path = [*plan_path(base[:2], side, self.obstacles),
                  *plan_path(side, n.pose[:2], self.obstacles)]
        return False

    def drive(self, body: Body, working: bool, face: float | None = None) -> np.ndarray:
        """(vx, vy, yaw rate) of one base this tick. `working`: it holds its pose while its
        arm works; `face`: a yaw to turn to instead of the goal's."""
        n = body.nav
        base = self.senses.bases[body.k]
        if n.pose is None or working:
            target = body.hold if n.pose is None else n.pose
            final = True
            waypoint = target[:2]
        else:
            while len(n.path) > 1 and waypoint_passed(base, n.path, self.obstacles,
                                                      self.params.waypoint_reached):
                n.path.pop(0)
            waypoint = n.path[0] if n.path else n.pose[:2]
            final = len(n.path) <= 1
            target = n.pose
        yaw_goal = None if math.isnan(target[2]) else float(target[2])
        if face is not None:
            yaw_goal = face
        if final and yaw_goal is None:
            yaw_goal = float(base[2])
        bases = self.senses.bases
        near = [bases[o][:2] for o in self.senses.near(body.k)]
        params = self.dock_drive if n.precise else self.drive_params[body.robot.kind]
        v = drive_command(base, waypoint, final, yaw_goal, near, params,
                          keep_out=self.work_band)
        if isinstance(body, DelivererBody) and body.procedure is None and n.done(base):
            body.hold = base
        return v

