"""Placement as a skill: where an assembler stands to work on a slot, and bringing the held
part into the placement gate there (5 mm, 3 degrees of its designed pose; the error, measured
before the weld, goes in the `placed` event), then welding it into the structure.

A reach is corrected by the part's measured miss, from the joint targets that gave it (a warm
start a few mm away: a few IK iterations, and the arm's sag under the load stays the same
offset, so corrections converge). A part the arm cannot bring into the gate from one place is
tried from the next; after `stand_tries` places the assembler gives the slot up, the part
still in its hand, and its agent is told (it takes the part to another slot, or tries this one
again later, from the places after those it has tried): the build goes on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import mujoco
import numpy as np

from trussim.controllers.ik import Footprint
from trussim.envs.ledger import PartLedger
from trussim.envs.physics.arm import Arm
from trussim.envs.physics.bodies import AssemblerBody, Goal, Nav
from trussim.envs.physics.journal import Journal
from trussim.envs.physics.navigation import Navigator
from trussim.envs.physics.params import PhysicsParams
from trussim.envs.physics.parts import PartBodies
from trussim.envs.physics.structure import Structure
from trussim.envs.states import Switch
from trussim.envs.welds import WeldPool
from trussim.models.robots import BASE_RADIUS


class PlaceStage(Enum):
    REACH = "reach"
    ALIGN = "align"
    RESTAND = "restand"
    RETRACT = "retract"


@dataclass
class Placement:
    """An assembler bringing its part into a slot."""

    part: int
    slot: int
    started: float
    stage: PlaceStage = PlaceStage.REACH
    target: np.ndarray | None = None  # IK target of the grasp site
    tries: int = 0
    stands: int = 0  # places it has already worked from, for this placement
    blocked: int = 0  # ... of which it could not get to (another robot stood there)


@dataclass
class PlacementTally:
    """How placements went, for the summary."""

    reach_corrections: int = 0
    stand_changes: int = 0
    given_up: int = 0  # placements given up from every place to stand
    errors: list | None = None  # (position m, angle deg) of each placement, at its gate

    def __post_init__(self) -> None:
        self.errors = [] if self.errors is None else self.errors


class Placing:
    def __init__(self, params: PhysicsParams, navigator: Navigator, structure: Structure,
                 footprint: Footprint, parts: PartBodies, ledger: PartLedger, welds: WeldPool,
                 journal: Journal, data: mujoco.MjData, outside, outward_yaw):
        self.params = params.placement
        self.ik_params = params.ik
        self.clearance = params.navigation.robot_clearance
        self.structure_clearance = params.navigation.structure_clearance
        self.nav = navigator
        self.structure = structure
        self.footprint = footprint
        self.parts = parts
        self.ledger = ledger
        self.welds = welds
        self.journal = journal
        self.data = data
        self.outside = outside  # xy -> nearest xy outside every keep-out box
        self.outward_yaw = outward_yaw  # xy -> heading out of the structure's footprint
        self.tally = PlacementTally()

    # -- where to stand ------------------------------------------------------------------
    def stand_candidates(self, target: np.ndarray) -> list[np.ndarray]:
        """Base positions to try for a target: on the footprint's margin in front of or
        behind it (nearest side first), shifted along the structure, then at its ends."""
        fp = self.footprint
        out = BASE_RADIUS + self.structure_clearance
        front, back = fp.ymin - out, fp.ymax + out
        sides = sorted((front, back), key=lambda y: abs(y - target[1]))
        cands = [np.array([target[0] + dx, y]) for y in sides for dx in self.params.stand_shifts]
        cands += [np.array([fp.xmin - out, target[1]]), np.array([fp.xmax + out, target[1]])]
        return cands

    def stand_pose(self, arm: Arm, slot: int, skip: int, taken: list[np.ndarray]
                   ) -> np.ndarray:
        """Where an assembler stands to work on a slot: a base pose outside the footprint
        from which the IK reaches it, clear of `taken` (where other robots stand or go), the
        `skip` first such places excluded (they did not work)."""
        target, axis = self.structure.target(slot)
        for xy in self.stand_candidates(target):
            if any(np.linalg.norm(xy - q) < self.clearance for q in taken):
                continue
            yaw = math.atan2(target[1] - xy[1], target[0] - xy[0])
            q9 = np.concatenate([[xy[0], xy[1], yaw], arm.state.home])
            if arm.ik.solve(target, axis, q9, self.ik_params.screen_iters).converged:
                if skip:
                    skip -= 1
                    continue
                return np.array([xy[0], xy[1], yaw])
        ap = arm.ik.approach_base_pose(target, axis, self.footprint,
                                       clearance=self.structure_clearance)
        return np.array(ap.base_pose)

    # -- the placement -------------------------------------------------------------------
    def begin(self, body: AssemblerBody, part: int, slot: int, t: float) -> None:
        body.procedure = Placement(part, slot, t)
        self.journal.event("assembling", robot=body.name, part=part,
                           slot=self.parts.slot_keys[slot],
                           base=[round(float(v), 4) for v in self.nav.senses.bases[body.k]])

    def step(self, body: AssemblerBody, p: Placement, arm: Arm, stand) -> None:
        """One tick of a placement.
        `stand(skip)` is the pose to work from, skipping the first `skip` places."""
        t = self.nav.senses.t
        base = self.nav.senses.bases[body.k]
        q9 = np.concatenate([base, arm.q()])
        designed, is_link = self.structure.designed(p.slot)
        if p.stage is PlaceStage.REACH:
            p.target = designed.pos.copy()
            p.stage = PlaceStage.ALIGN
            self._aim(body, p, arm, designed, is_link, q9)
            return
        if p.stage is PlaceStage.ALIGN and arm.ready(t):
            self._judge(body, p, arm, designed, is_link, q9)
            return
        if p.stage is PlaceStage.RESTAND:
            if arm.ready(t):
                skip = p.stands % self.params.stand_tries + body.tried_from.get(p.slot, 0)
                self.nav.go(body, (Goal.RESTAND, p.slot, skip), lambda: stand(skip))
                if body.nav.done(base):
                    p.stage = PlaceStage.REACH
        elif p.stage is PlaceStage.RETRACT and arm.ready(t):
            # wait facing away from the structure, where deliverers come from
            hold = base.copy()
            hold[:2] = self.outside(hold[:2])  # (a base pushed in goes out)
            hold[2] = self.outward_yaw(hold[:2])
            body.hold = hold
            body.hold_rev += 1
            body.procedure = None

    def _judge(self, body: AssemblerBody, p: Placement, arm: Arm, designed, is_link: bool,
               q9: np.ndarray) -> None:
        """The arm has done its reach: weld the part in if it is in the gate, else correct
        the reach, or work from another place."""
        now_pose = self.parts.pose(p.part)
        gate = self.structure.gate(now_pose, designed, is_link)
        if gate.ok:
            self._weld(body, p, gate)
            arm.home()
            p.stage = PlaceStage.RETRACT
            return
        p.tries += 1
        miss = float(np.linalg.norm(designed.pos - now_pose.pos))
        if (miss > self.params.miss_limit
                or p.tries > self.params.place_tries * (1 + p.stands - p.blocked)):
            self._other_stand(body, p, arm, gate.position_error, gate.angle_error)
            return
        corrected = p.target + (designed.pos - now_pose.pos)
        offset = corrected - designed.pos
        norm = float(np.linalg.norm(offset))
        if norm > self.params.correction_max:
            offset *= self.params.correction_max / norm
        p.target = designed.pos + offset
        self.tally.reach_corrections += 1
        warm = np.concatenate([self.nav.senses.bases[body.k], arm.state.goal])
        self._aim(body, p, arm, designed, is_link, q9, warm)

    def _weld(self, body: AssemblerBody, p: Placement, gate) -> None:
        self.structure.weld_in(p.part, p.slot, self.data)
        self.welds.release(self.data, body.weld)
        self.journal.weld(Switch.RELEASE, body.weld)
        self.ledger.place(body.index, p.slot)
        self.structure.solidify(p.part)
        self.tally.errors.append((gate.position_error, gate.angle_error))
        self.journal.event("placed", robot=body.name, part=p.part,
                           slot=self.parts.slot_keys[p.slot],
                           type=self.ledger.types[self.ledger.part_type[p.part]],
                           position_error_mm=round(1e3 * gate.position_error, 4),
                           angle_error_deg=round(gate.angle_error, 4))
        body.placed_slot = p.slot
        body.approach_skip = 0

    def _aim(self, body: AssemblerBody, p: Placement, arm: Arm, designed, is_link: bool,
             q9: np.ndarray, warm: np.ndarray | None = None) -> None:
        """Point the arm at p.target; an IK that cannot get there sends the assembler to its
        next place (see _other_stand)."""
        targets, ik_err = arm.reach(p.target, designed.axis(0) if is_link else None, q9,
                                    self.parts.body(p.part), warm)
        arm.aim(targets)
        if ik_err > self.ik_params.reach_limit:
            self._other_stand(body, p, arm, ik_err, None)

    def _other_stand(self, body: AssemblerBody, p: Placement, arm: Arm, miss: float,
                     angle: float | None) -> None:
        """The part cannot be brought into the gate from here: lift the arm clear and work
        from the next place (the floor or the structure may be in the way); after
        `stand_tries` places, give the slot up."""
        arm.home()
        if p.stands - p.blocked + 1 >= self.params.stand_tries:
            self._give_up(body, p, miss, angle)
            return
        p.stands += 1
        self.tally.stand_changes += 1
        p.stage = PlaceStage.RESTAND

    def _give_up(self, body: AssemblerBody, p: Placement, miss: float,
                 angle: float | None) -> None:
        """No place to stand brought the part into the gate: the assembler stays where it
        is with the part in its hand, and its agent hears of the slot (`unplaceable_slot`)."""
        self.tally.given_up += 1
        self.journal.event("placement_given_up", robot=body.name, part=p.part,
                           slot=self.parts.slot_keys[p.slot], places=self.params.stand_tries,
                           miss_mm=round(1e3 * miss, 4),
                           angle_deg=None if angle is None else round(angle, 4))
        body.procedure = None
        body.gave_up_slot = p.slot
        body.tried_from[p.slot] = body.tried_from.get(p.slot, 0) + self.params.stand_tries
        body.approach_skip = 0
        body.hold_here(self.nav.senses.bases[body.k])
        body.nav = Nav()

    def blocked(self, body: AssemblerBody) -> None:
        """The assembler could not get to its place (another robot stands there): it works
        from the next one."""
        p = body.procedure
        if isinstance(p, Placement) and p.stage is PlaceStage.RESTAND:
            # round the places again if need be: robots in the way move on, and a placement
            # that never gets done ends as a stall
            p.stands += 1
            p.blocked += 1
        else:
            body.approach_skip += 1
            body.hold_here(self.nav.senses.bases[body.k])
            body.nav = Nav()

