"""The hand-over as a skill: a deliverer meets an assembler beside it, the assembler turns to
the part, reaches for it and grasps it (a weld to its hand, made only when the grasp site is
within the grasp gate of the part's grasp frame), the cradle lets go, and the arm draws back.

Where the deliverer waits for the assembler is a fan of places on the side away from the
structure, then rings farther out: a queue in which every deliverer has a place of its own
(sharing one, they pushed each other about and none ever arrived).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import mujoco
import numpy as np

from trussim.controllers.navigation import Box, wrap
from trussim.envs.ledger import PartLedger
from trussim.envs.physics.arm import Arm
from trussim.envs.physics.bodies import AssemblerBody, DelivererBody
from trussim.envs.physics.journal import Journal
from trussim.envs.physics.params import PhysicsParams
from trussim.envs.physics.parts import PartBodies
from trussim.envs.physics.senses import Senses
from trussim.envs.states import Switch
from trussim.envs.welds import WeldPool, grasp_gate
from trussim.models.parts import Pose


class GraspStage(Enum):
    TURN = "turn"
    REACH = "reach"
    GRASP = "grasp"
    RETRACT = "retract"


@dataclass
class Grasp:
    """An assembler taking a part from a deliverer's cradle."""

    part: int
    deliverer: int
    started: float
    stage: GraspStage = GraspStage.TURN
    tries: int = 0


@dataclass
class GiveOver:
    """A deliverer holding still while an assembler takes its part."""

    part: int
    assembler: int
    started: float


class Handover:
    def __init__(self, params: PhysicsParams, senses: Senses, obstacles: list[Box],
                 outward, parts: PartBodies, ledger: PartLedger, welds: WeldPool,
                 journal: Journal, data: mujoco.MjData):
        self.params = params.handover
        self.clearance = params.navigation.robot_clearance
        self.yaw_tol = params.navigation.arrive_yaw_tol
        self.senses = senses
        self.obstacles = obstacles
        self.outward = outward  # xy -> unit vector out of the structure's footprint, or None
        self.parts = parts
        self.ledger = ledger
        self.welds = welds
        self.journal = journal
        self.data = data
        self.angles = tuple(math.radians(a) for a in self.params.meet_angles_deg)

    def close(self, k: int, i: int) -> bool:
        """Robot k's base is within hand-over reach of assembler i's."""
        return bool(self.senses.distance[k, i] < self.params.reach)

    def meet_pose(self, a: np.ndarray, taken: list[np.ndarray]) -> np.ndarray:
        """Where a deliverer waits for the assembler standing at `a`: the first place of the
        fan (at arm's reach, then rings farther out) that is clear of `taken`, the places
        other robots stand on or are heading for."""
        out = self.outward(a)
        out = np.array([0, -1.0]) if out is None else out
        for ring in range(self.params.meet_rings):
            for angle in self.angles:
                c, s_ = math.cos(angle), math.sin(angle)
                direction = np.array([c * out[0] - s_ * out[1], s_ * out[0] + c * out[1]])
                p = a + (self.params.offset + ring * self.clearance) * direction
                inside = any(box.contains(p) for box in self.obstacles)
                if not inside and all(np.linalg.norm(p - q) > self.clearance for q in taken):
                    return np.array([p[0], p[1], 0.0])  # cradle (link axis) along x
        p = a + (self.params.offset + self.clearance) * out
        return np.array([p[0], p[1], 0.0])

    def begin(self, assembler: AssemblerBody, deliverer: DelivererBody, part: int,
              t: float) -> None:
        assembler.procedure = Grasp(part, deliverer.index, t)
        deliverer.procedure = GiveOver(part, assembler.index, t)

    @staticmethod
    def given(deliverer: DelivererBody, assembler: AssemblerBody) -> None:
        """The hand holds the part (or gave up): the deliverer may go while the arm draws
        back (a part in a hand touches no robot)."""
        p = assembler.procedure
        if p is None or (isinstance(p, Grasp) and p.stage is GraspStage.RETRACT):
            deliverer.procedure = None

    def step(self, body: AssemblerBody, grasp: Grasp, arm: Arm, cradle: DelivererBody
             ) -> bool:
        """One tick of an assembler's grasp; True when the part changed hands this tick."""
        t = self.senses.t
        if grasp.stage is not GraspStage.RETRACT and \
                self.ledger.carried_part(cradle.index) != grasp.part:
            arm.home()  # (the cradle let go of it: its deliverer failed)
            grasp.stage = GraspStage.RETRACT
        base = self.senses.bases[body.k]
        q9 = np.concatenate([base, arm.q()])
        pose = self.parts.pose(grasp.part)
        axis = pose.axis(0) if self.ledger.part_type[grasp.part] != 0 else None
        if grasp.stage is GraspStage.TURN:
            # face the deliverer first, so the arm reaches forward
            to = pose.pos[:2] - base[:2]
            body.face = math.atan2(to[1], to[0])
            if abs(wrap(base[2] - body.face)) < self.yaw_tol:
                grasp.stage = GraspStage.REACH
        if grasp.stage is GraspStage.REACH:
            arm.aim(arm.ik.solve(pose.pos, axis, q9).q_targets)
            grasp.stage = GraspStage.GRASP
        elif grasp.stage is GraspStage.GRASP:
            gate = grasp_gate(Pose.of_site(self.data, body.robot.holder_site_id), pose,
                              self.params.grasp_gate)
            if gate.ok and arm.ready(t):
                self._take(body, grasp, cradle, gate.position_error)
                arm.home()
                grasp.stage = GraspStage.RETRACT
                return True
            if arm.ready(t):
                grasp.tries += 1  # refine the reach from where the arm is now
                arm.aim(arm.ik.solve(pose.pos, axis, q9).q_targets)
                if grasp.tries > self.params.grasp_tries:
                    arm.home()
                    grasp.stage = GraspStage.RETRACT
        elif grasp.stage is GraspStage.RETRACT and arm.ready(t):
            body.face = None
            body.procedure = None
        return False

    def _take(self, body: AssemblerBody, grasp: Grasp, cradle: DelivererBody,
              gate_error: float) -> None:
        eq = self.welds.attach_current(self.data, body.robot.holder_body_id,
                                       self.parts.body(grasp.part), eq_id=body.weld)
        self.journal.weld(Switch.HAND, eq)
        self.welds.release(self.data, cradle.weld)
        self.journal.weld(Switch.RELEASE, cradle.weld)
        self.ledger.hand_over(cradle.index, body.index)
        body.received_from = cradle.index
        self.journal.event("handover", robot=cradle.name, to=body.name, part=grasp.part,
                           type=self.ledger.types[self.ledger.part_type[grasp.part]],
                           gate_mm=round(1e3 * gate_error, 3))
