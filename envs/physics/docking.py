"""Docking at the depot as a skill: a deliverer drives to a dispenser's staging pose, lines up
squarely in front of it, docks slowly, and there picks its part up (a weld to its cradle,
made only when the carry site is within the pick-up gate of the part's grasp frame) or lets
the part it brings back go; then it backs out.

Kept off its dispenser too often (pushed off the staging pose, or a dock that times out), a
deliverer leaves that part alone for a while and asks the depot for another.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import mujoco
import numpy as np

from trussim.envs.ledger import PartLedger
from trussim.envs.physics.bodies import DelivererBody, Goal, Nav
from trussim.envs.physics.depot import Depot
from trussim.envs.physics.journal import Journal
from trussim.envs.physics.navigation import Navigator
from trussim.envs.physics.params import DockingParams
from trussim.envs.physics.parts import PartBodies
from trussim.envs.states import Switch
from trussim.envs.welds import WeldPool, grasp_gate
from trussim.models.parts import Pose


class Errand(Enum):
    PICKUP = "pickup"
    RETURN = "return"


class DockStage(Enum):
    STAGING = "staging"
    LINE_UP = "line-up"
    DOCK = "dock"
    BACK = "back"


@dataclass
class DepotVisit:
    """A deliverer's visit to one dispenser."""

    errand: Errand
    part: int
    started: float
    stage: DockStage = DockStage.STAGING
    tries: int = 0


class Docking:
    def __init__(self, depot: Depot, navigator: Navigator, parts: PartBodies,
                 ledger: PartLedger, welds: WeldPool, journal: Journal, data: mujoco.MjData,
                 params: DockingParams):
        self.depot = depot
        self.nav = navigator
        self.parts = parts
        self.ledger = ledger
        self.welds = welds
        self.journal = journal
        self.data = data
        self.params = params

    def start_pickup(self, body: DelivererBody, part_type: str, types: tuple[str, ...],
                     t: float) -> None:
        base = self.nav.senses.bases[body.k]
        part = self.depot.hand_out(part_type, types, base[:2], t, body.index)
        if part is not None:
            body.procedure = DepotVisit(Errand.PICKUP, part, t)

    def start_return(self, body: DelivererBody, part: int, t: float) -> None:
        if self.depot.take_back(part, body.index):
            body.procedure = DepotVisit(Errand.RETURN, part, t)

    def _poses(self, visit: DepotVisit) -> tuple[np.ndarray, np.ndarray]:
        """Staging and dock poses; for a pick-up, under the part where it is (a hub can roll
        along its rails)."""
        disp = self.depot.dispenser(visit.part)
        staging = np.array(disp.staging)
        dock = np.array(disp.dock)
        if visit.errand is Errand.PICKUP:
            actual = self.data.xpos[self.parts.body(visit.part)]
            shift = actual[:2] - np.asarray(disp.rest.pos[:2])
            inward = np.asarray(disp.inward)
            shift -= shift.dot(inward) * inward  # along the rails only
            if np.linalg.norm(shift) < self.params.rail_shift:
                dock[:2] += shift
                staging[:2] += shift
        return staging, dock

    def step(self, body: DelivererBody, visit: DepotVisit) -> None:
        p = self.params
        base = self.nav.senses.bases[body.k]
        t = self.nav.senses.t
        staging, dock = self._poses(visit)
        key = (visit.part, visit.errand, visit.tries)
        if visit.stage is DockStage.STAGING:
            self.nav.go(body, (Goal.STAGING, *key), staging, tol=p.staging_pass,
                        yaw_tol=math.pi)
            if body.nav.done(base):
                visit.stage = DockStage.LINE_UP
        if visit.stage is DockStage.LINE_UP:
            self.nav.go(body, (Goal.LINE_UP, *key), staging, precise=True, tol=p.line_up_tol,
                        yaw_tol=p.line_up_yaw_tol)
            if np.linalg.norm(base[:2] - staging[:2]) > p.staging_pass + 0.15:
                visit.tries += 1  # pushed off: go round to the staging pose again
                visit.stage = DockStage.STAGING
                if visit.errand is Errand.PICKUP and visit.tries > p.dock_retries:
                    # kept off its dispenser (two deliverers once stood each on the other's
                    # staging pose, 22 tries each): another part
                    self._give_up(body, visit, t)
            elif body.nav.done(base):
                visit.stage = DockStage.DOCK
                visit.started = t
        elif visit.stage is DockStage.DOCK:
            self._dock(body, visit, dock, base, t)
        elif visit.stage is DockStage.BACK:
            self.nav.go(body, (Goal.BACK, visit.part, visit.errand), staging)
            if np.linalg.norm(base[:2] - dock[:2]) > p.backed_out:
                body.procedure = None
                self.depot.left(body.index)

    def _dock(self, body: DelivererBody, visit: DepotVisit, dock: np.ndarray,
              base: np.ndarray, t: float) -> None:
        self.nav.go(body, (Goal.DOCK, visit.part, visit.errand, visit.tries), dock,
                    precise=True)
        if t - visit.started > self.params.dock_timeout:
            visit.tries += 1  # blocked: back out to staging and come in again
            visit.stage = DockStage.STAGING
            body.nav = Nav()
            if visit.errand is Errand.PICKUP and visit.tries > self.params.dock_retries:
                self._give_up(body, visit, t)  # this dispenser will not let it in
            # nothing more this tick: the cleared navigation would read as "arrived", and a
            # return would let go of its part where it is
            return
        if not body.nav.done(base):
            return
        j = body.index
        if visit.errand is Errand.PICKUP:
            gate = grasp_gate(Pose.of_site(self.data, body.robot.holder_site_id),
                              self.parts.pose(visit.part), self.params.pickup_gate)
            if gate.ok:
                eq = self.welds.attach_at_site(self.data, body.robot.holder_site_id,
                                               self.parts.body(visit.part), eq_id=body.weld)
                self.journal.weld(Switch.CRADLE, eq)
                self.ledger.dispense_part(visit.part, j)
                self.depot.dispensed(visit.part)
                self.journal.event("pickup", robot=body.name, part=visit.part,
                                   type=self.ledger.types[self.ledger.part_type[visit.part]],
                                   gate_mm=round(1e3 * gate.position_error, 3))
                visit.stage = DockStage.BACK
        else:
            self.welds.release(self.data, body.weld)
            self.journal.weld(Switch.RELEASE, body.weld)
            self.ledger.restock(j)
            disp = self.depot.dispenser(visit.part)
            back = np.linalg.norm(self.parts.pose(visit.part).pos[:2]
                                  - np.asarray(disp.rest.pos[:2]))
            self.journal.event("return", robot=body.name, part=visit.part,
                               offset_mm=round(1e3 * float(back), 3))
            visit.stage = DockStage.BACK

    def _give_up(self, body: DelivererBody, visit: DepotVisit, t: float) -> None:
        """The deliverer gives up picking up this part: the part is left alone for a while and
        the deliverer asks the depot for another of the same type."""
        self.depot.shun(visit.part, body.index, t)
        body.procedure = None
