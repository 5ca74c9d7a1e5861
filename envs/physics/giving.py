"""The hand-over reversed, as a skill: an assembler that has taken a part out of the
structure puts it on the cradle of a deliverer beside it (reconfiguration, Sec. IV-C).

The assembler turns to the deliverer, brings the part's centre to the cradle's carry site
with a link's axis along the cradle (how the depot loads one), and the cradle welds it on
with its centre on the carry site (as the depot loads one) once it is within
`RemovalParams.cradle_gate` (reaches are corrected by the measured miss until it is); only
then does the hand let go. The deliverer
holds still until the hand has let go (or the assembler gave up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import mujoco
import numpy as np

from trussim.controllers.navigation import wrap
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


class GiveStage(Enum):
    TURN = "turn"
    REACH = "reach"
    LET_GO = "let-go"
    RETRACT = "retract"


@dataclass
class Give:
    """An assembler putting the part in its hand on a deliverer's cradle."""

    part: int
    deliverer: int
    started: float
    stage: GiveStage = GiveStage.TURN
    tries: int = 0
    target: np.ndarray | None = None  # IK target of the hand's grasp site


@dataclass
class Collect:
    """A deliverer holding still while an assembler puts a part on its cradle."""

    part: int
    assembler: int
    started: float


class Giving:
    def __init__(self, params: PhysicsParams, senses: Senses, parts: PartBodies,
                 ledger: PartLedger, welds: WeldPool, journal: Journal, data: mujoco.MjData):
        self.params = params.removal
        self.yaw_tol = params.navigation.arrive_yaw_tol
        self.senses = senses
        self.parts = parts
        self.ledger = ledger
        self.welds = welds
        self.journal = journal
        self.data = data

    def begin(self, assembler: AssemblerBody, deliverer: DelivererBody, part: int,
              t: float) -> None:
        assembler.procedure = Give(part, deliverer.index, t)
        deliverer.procedure = Collect(part, assembler.index, t)

    @staticmethod
    def collected(deliverer: DelivererBody, assembler: AssemblerBody) -> None:
        """The cradle holds the part (or the assembler gave up): the deliverer may go."""
        p = assembler.procedure
        if p is None or (isinstance(p, Give) and p.stage is GiveStage.RETRACT):
            deliverer.procedure = None

    def step(self, body: AssemblerBody, give: Give, arm: Arm, cradle: DelivererBody) -> bool:
        """One tick of a give; True when the part changed hands this tick."""
        t = self.senses.t
        base = self.senses.bases[body.k]
        site = Pose.of_site(self.data, cradle.robot.holder_site_id)
        link = self.ledger.part_type[give.part] != 0
        if give.stage is GiveStage.TURN:
            to = site.pos[:2] - base[:2]
            body.face = math.atan2(to[1], to[0])
            if abs(wrap(base[2] - body.face)) < self.yaw_tol:
                give.stage = GiveStage.REACH
        if give.stage is GiveStage.REACH:
            self._aim(body, give, arm, site, link, base)
            give.stage = GiveStage.LET_GO
        elif give.stage is GiveStage.LET_GO and arm.ready(t):
            gate = grasp_gate(site, self.parts.pose(give.part), self.params.cradle_gate)
            if gate.ok:
                self._hand(body, give, cradle, gate.position_error)
                arm.home()
                give.stage = GiveStage.RETRACT
                return True
            give.tries += 1
            if give.tries > self.params.give_tries:
                arm.home()  # (it keeps the part: the agent offers it again)
                give.stage = GiveStage.RETRACT
            else:
                self._aim(body, give, arm, site, link, base, correct=gate)
        elif give.stage is GiveStage.RETRACT and arm.ready(t):
            body.face = None
            body.hold_here(base)
            body.procedure = None
        return False

    def _aim(self, body: AssemblerBody, give: Give, arm: Arm, site: Pose, link: bool,
             base: np.ndarray, correct=None) -> None:
        """Point the arm so that the part's centre comes to the carry site (a link along the
        cradle); a retry corrects the target by the part's measured miss."""
        if correct is None or give.target is None:
            give.target = site.pos.copy()
        else:
            give.target = give.target + (site.pos - self.parts.pose(give.part).pos)
        target = give.target
        q9 = np.concatenate([base, arm.q()])
        targets, _ = arm.reach(target, site.axis(0) if link else None, q9,
                               self.parts.body(give.part))
        arm.aim(targets)

    def _hand(self, body: AssemblerBody, give: Give, cradle: DelivererBody,
              gate_error: float) -> None:
        # (its centre onto the carry site, as the depot loads a cradle: a part that rode a
        # few mm low, at the pose the hand left it, pressed into its dispenser's rails when
        # it was returned, and the deliverer never got into the dock; M to A, seed 0)
        eq = self.welds.attach_at_site(self.data, cradle.robot.holder_site_id,
                                       self.parts.body(give.part), eq_id=cradle.weld)
        self.journal.weld(Switch.CRADLE, eq)
        self.welds.release(self.data, body.weld)
        self.journal.weld(Switch.RELEASE, body.weld)
        self.ledger.pass_to(body.index, cradle.index)
        body.given_to = cradle.index
        self.journal.event("collect", robot=cradle.name, source=body.name, part=give.part,
                           type=self.ledger.types[self.ledger.part_type[give.part]],
                           gate_mm=round(1e3 * gate_error, 3), tries=give.tries)
