"""The skills of every robot, made for one build, and the order they run in within a tick:
commands to skills, deliverers' procedures, assemblers' procedures, then the bases (progress
watch, drive) and the arms are actuated."""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from trussim.envs.ledger import CARRIED, HELD
from trussim.envs.physics.bodies import Goal
from trussim.envs.physics.docking import DepotVisit, Docking
from trussim.envs.physics.giving import Collect, Give, Giving
from trussim.envs.physics.handover import GiveOver, Grasp, Handover
from trussim.envs.physics.journal import Journal
from trussim.envs.physics.navigation import Navigator
from trussim.envs.physics.orders import Orders
from trussim.envs.physics.placement import Placement, Placing
from trussim.envs.physics.removal import Removal, Removing
from trussim.envs.physics.structure import Structure
from trussim.envs.states import StateRecorder, Switch
from trussim.envs.trace import count_deviation, demand_deviation

if TYPE_CHECKING:
    from trussim.envs.physics.world import PhysicsWorld


class Crew:
    """Made when the build begins: the model and state the first step sees are recorded."""

    def __init__(self, world: PhysicsWorld, rng: np.random.Generator):
        self.world = world
        w, params = world, world.params
        self.data = w.data
        self.structure = Structure(w.scene, w.rules, w.ledger, w.parts, w.welds, None,
                                   params.placement)
        if w.start.any():  # a structure standing at reset: its welds before the recording
            self.structure.stand_up(w.data)
            mujoco.mj_forward(w.model, w.data)
        self.recorder = StateRecorder(w.model, w.data, params.control.substeps)
        self.journal = Journal(w.data, w.ledger, self.recorder)
        self.structure.journal = self.journal
        self.navigator = Navigator(params, w.obstacles, w.work_band, w.senses, rng)
        self.removing = Removing(params, w.senses, self.structure, w.rules, w.start, w.parts,
                                 w.ledger, w.welds, self.journal, w.model, w.data)
        self.giving = Giving(params, w.senses, w.parts, w.ledger, w.welds, self.journal, w.data)
        self.docking = Docking(w.depot, self.navigator, w.parts, w.ledger, w.welds,
                               self.journal, w.data, params.docking)
        self.handover = Handover(params, w.senses, w.obstacles, w.outward, w.parts, w.ledger,
                                 w.welds, self.journal, w.data)
        self.placing = Placing(params, self.navigator, self.structure, w.footprint, w.parts,
                               w.ledger, w.welds, self.journal, w.data, w.outside,
                               w.outward_yaw)
        self.orders = Orders(params, w.a_bodies, w.d_bodies, w.arms, self.navigator,
                             self.placing, self.docking, self.handover, w.depot, w.ledger,
                             w.types, w.lane, w.outside, w.config.comm_range,
                             self.removing, self.giving)
        self.last_good = (w.data.qpos.copy(), float(w.data.time))

    def retarget(self, rules) -> None:
        """A new target given during the build: the skills judge by its rules."""
        self.structure.rules = self.removing.rules = rules

    def act(self, a_cmds: list, d_cmds: list) -> None:
        """Commands to skills, then one tick of every procedure in progress (a failed
        robot's skills do nothing)."""
        w = self.world
        failed = w.failed
        for body, c in zip(w.a_bodies, a_cmds, strict=True):
            if body.k not in failed:
                self.orders.assembler(body, c)
        for body, c in zip(w.d_bodies, d_cmds, strict=True):
            if body.k not in failed:
                self.orders.deliverer(body, c, a_cmds)
        for body in w.d_bodies:
            p = body.procedure
            if isinstance(p, DepotVisit):
                self.docking.step(body, p)
            elif isinstance(p, GiveOver):
                self.handover.given(body, w.a_bodies[p.assembler])
            elif isinstance(p, Collect):
                self.giving.collected(body, w.a_bodies[p.assembler])
        for body, arm in zip(w.a_bodies, w.arms, strict=True):
            p = body.procedure
            if isinstance(p, Grasp):
                if self.handover.step(body, p, arm, w.d_bodies[p.deliverer]):
                    w.deviations.append(demand_deviation(w.assembler_agents))
                    w.count_deviations.append(count_deviation(w.assembler_agents))
            elif isinstance(p, Placement):
                self.placing.step(body, p, arm, lambda skip, b=body, s=p.slot:
                                  self.orders.stand(b, s, skip))
            elif isinstance(p, Removal):
                self.removing.step(body, p, arm)
            elif isinstance(p, Give):
                self.giving.step(body, p, arm, w.d_bodies[p.deliverer])

    def actuate(self) -> None:
        """Bases (unstuck, then driven) and arms (a bounded step to their goals): controls."""
        w = self.world
        na = len(w.a_bodies)
        for body in w.bodies:
            if body.k in w.failed:
                continue
            assembler = body.k < na
            restanding = assembler and w.restanding(body)
            n = body.nav
            holding = assembler and (n.key is None or n.goal is Goal.HOLD
                                     or (body.procedure is not None and not restanding))
            skippable = assembler and (restanding or n.goal is Goal.SLOT)
            if self.navigator.watch(body, holding, skippable):
                self.placing.blocked(body)
        ctrl = self.data.ctrl
        for body in w.bodies:
            if body.k in w.failed:  # (its drive is off: it stands where it stopped)
                for a_id in body.robot.actuator_ids[:3]:
                    ctrl[a_id] = 0.0
                continue
            assembler = body.k < na
            working = assembler and body.procedure is not None and not w.restanding(body)
            v = self.navigator.drive(body, working, body.face if assembler else None)
            for a_id, val in zip(body.robot.actuator_ids[:3], v, strict=True):
                ctrl[a_id] = val
        t = float(self.data.time)
        for arm in w.arms:
            if arm.robot.index in w.failed:  # (its joints hold their last command)
                continue
            for a_id, val in zip(arm.robot.actuator_ids[3:9], arm.step(t), strict=True):
                ctrl[a_id] = val
        self.recorder.control(ctrl)

    def let_go(self, body, assembler: bool) -> int | None:
        """A failed robot's hand or cradle lets go: the part falls where it is and is lost
        (None if it held nothing). A deliverer docking leaves its dock in use: the depot
        stops offering that dispenser."""
        w = self.world
        ledger = w.ledger
        part = ledger.held_part(body.index) if assembler else ledger.carried_part(body.index)
        if part is None:
            return None
        w.welds.release(w.data, body.weld)
        self.journal.weld(Switch.RELEASE, body.weld)
        ledger.lose(HELD if assembler else CARRIED, body.index)
        return part
