"""Taking a placed part out of the structure as a skill (reconfiguration, Sec. IV-C).

The assembler stands where it would to place the slot, reaches for the part where it is (its
measured grasp frame, not its designed pose), and welds it to its hand at the pose it
measures, behind the grasp gate: no snap. Only then are the part's structure welds released
(its own, the spares, its neighbours' welds to it). The hand holds still while the structure
takes the load, with every standing part kept awake (sleep would freeze a part that sags),
and then every standing part's movement since just before the release is measured against
`RemovalParams.drift_limit`. The world refuses a removal that would cut a standing part off
the ground (`BuildRules.removable_mask`, the agents' own rule) before the arm moves.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import mujoco
import numpy as np

from trussim.controllers.construction import BuildRules
from trussim.envs.ledger import PartLedger
from trussim.envs.physics.arm import Arm
from trussim.envs.physics.bodies import AssemblerBody
from trussim.envs.physics.journal import Journal
from trussim.envs.physics.params import PhysicsParams
from trussim.envs.physics.parts import PartBodies
from trussim.envs.physics.senses import Senses
from trussim.envs.physics.structure import Structure
from trussim.envs.states import Switch
from trussim.envs.welds import WeldPool, grasp_gate, wake_body
from trussim.models.parts import Pose


class RemoveStage(Enum):
    REACH = "reach"
    GRASP = "grasp"
    SETTLE = "settle"
    RETRACT = "retract"


@dataclass
class Removal:
    """An assembler taking a placed part out of its slot."""

    part: int
    slot: int
    started: float
    stage: RemoveStage = RemoveStage.REACH
    tries: int = 0
    released_at: float | None = None
    watched: np.ndarray | None = None  # bodies of the parts that stay standing ...
    before: np.ndarray | None = None  # ... and where they were just before the release


@dataclass
class RemovalTally:
    """How removals went, for the summary."""

    drifts: list | None = None  # per removal: the largest movement of a standing part, m
    asleep: int = 0  # standing parts found asleep when a removal's movement was measured
    refused: int = 0  # removals the world refused (they would have cut a part off)

    def __post_init__(self) -> None:
        self.drifts = [] if self.drifts is None else self.drifts


class Removing:
    def __init__(self, params: PhysicsParams, senses: Senses, structure: Structure,
                 rules: BuildRules, start: np.ndarray, parts: PartBodies, ledger: PartLedger,
                 welds: WeldPool, journal: Journal, model: mujoco.MjModel, data: mujoco.MjData):
        self.params = params.removal
        self.senses = senses
        self.structure = structure
        self.rules = rules
        self.start = start  # per slot: it stood at the start of the reconfiguration
        self.parts = parts
        self.ledger = ledger
        self.welds = welds
        self.journal = journal
        self.model = model
        self.data = data
        self.tally = RemovalTally()

    def done(self) -> frozenset[int]:
        """The slots whose work is done, as the world knows it (start XOR standing)."""
        return frozenset(np.flatnonzero(self.start ^ self.ledger.slot_placed).tolist())

    def refusal(self, slot: int) -> str | None:
        """Why the part in `slot` may not come out now, or None."""
        key = self.parts.slot_keys[slot]
        if not self.ledger.slot_placed[slot]:
            return f"{key} holds no part"
        if not self.rules.removal[slot]:
            return f"{key} is in the structure to build: it stays"
        if not self.rules.removable_mask(self.done())[slot]:
            return f"taking {key} out would cut a standing part off the ground"
        return None

    def begin(self, body: AssemblerBody, slot: int, t: float) -> bool:
        """Start taking the part out of `slot`; False (and an event) if the world refuses."""
        why = self.refusal(slot)
        if why is not None:
            self.tally.refused += 1
            self.journal.event("removal_refused", robot=body.name,
                               slot=self.parts.slot_keys[slot], reason=why)
            return False
        part = int(np.flatnonzero(self.ledger.slot == slot)[0])
        body.procedure = Removal(part, slot, t)
        self.journal.event("disassembling", robot=body.name, part=part,
                           slot=self.parts.slot_keys[slot],
                           base=[round(float(v), 4) for v in self.senses.bases[body.k]])
        return True

    def step(self, body: AssemblerBody, r: Removal, arm: Arm) -> None:
        """One tick of a removal."""
        t = self.senses.t
        pose = self.parts.pose(r.part)
        axis = pose.axis(0) if self.ledger.part_type[r.part] != 0 else None
        q9 = np.concatenate([self.senses.bases[body.k], arm.q()])
        if r.stage is RemoveStage.REACH:
            arm.aim(arm.ik.solve(pose.pos, axis, q9).q_targets)
            r.stage = RemoveStage.GRASP
        elif r.stage is RemoveStage.GRASP and arm.ready(t):
            gate = grasp_gate(Pose.of_site(self.data, body.robot.holder_site_id), pose,
                              self.params.grasp_gate)
            if gate.ok:
                self._take(body, r, gate.position_error)
                r.stage = RemoveStage.SETTLE
            else:
                r.tries += 1  # refine the reach from where the arm is now
                arm.aim(arm.ik.solve(pose.pos, axis, q9).q_targets)
                if r.tries > self.params.grasp_tries:
                    self.journal.event("removal_missed", robot=body.name,
                                       slot=self.parts.slot_keys[r.slot],
                                       gate_mm=round(1e3 * gate.position_error, 3))
                    arm.home()
                    r.stage = RemoveStage.RETRACT
        elif r.stage is RemoveStage.SETTLE:
            for b in r.watched:
                wake_body(self.model, self.data, int(b))
            if t - r.released_at >= self.params.settle_time:
                self._measure(body, r)
                arm.home()
                r.stage = RemoveStage.RETRACT
        elif r.stage is RemoveStage.RETRACT and arm.ready(t):
            body.hold_here(self.senses.bases[body.k])
            body.procedure = None

    def _take(self, body: AssemblerBody, r: Removal, gate_error: float) -> None:
        """The hand holds the part where it is; then the structure lets it go."""
        part_body = self.parts.body(r.part)
        eq = self.welds.attach_current(self.data, body.robot.holder_body_id, part_body,
                                       eq_id=body.weld)
        self.journal.weld(Switch.HAND, eq)
        stay = np.flatnonzero(self.ledger.slot_placed)
        stay = stay[stay != r.slot]
        r.watched = np.array([self.parts.body(self.structure.part_in(int(k))) for k in stay],
                             dtype=int)
        r.before = self.data.xpos[r.watched].copy()
        released = self.structure.release(r.part, r.slot, self.data)
        for b in r.watched:
            wake_body(self.model, self.data, int(b))
        self.ledger.take_out(body.index, r.slot)
        r.released_at = self.senses.t
        body.removed_slot = r.slot
        self.journal.event("removed", robot=body.name, part=r.part,
                           slot=self.parts.slot_keys[r.slot],
                           type=self.ledger.types[self.ledger.part_type[r.part]],
                           gate_mm=round(1e3 * gate_error, 3), welds_released=len(released))

    def _measure(self, body: AssemblerBody, r: Removal) -> None:
        """How far the standing parts moved since just before the release."""
        # (a part another robot took out meanwhile is in its hand, not standing)
        still = np.isin(r.watched, self.parts.bodies[self.ledger.slot >= 0])
        r.watched, r.before = r.watched[still], r.before[still]
        asleep = int(np.sum(self.data.tree_asleep[self.model.body_treeid[r.watched]] >= 0))
        moved = (np.linalg.norm(self.data.xpos[r.watched] - r.before, axis=1)
                 if r.watched.size else np.zeros(1))
        worst = int(np.argmax(moved))
        drift = float(moved[worst])
        self.tally.drifts.append(drift)
        self.tally.asleep += asleep
        name = self.model.body(int(r.watched[worst])).name if r.watched.size else None
        self.journal.event("removal_settled", robot=body.name,
                           slot=self.parts.slot_keys[r.slot], drift_mm=round(1e3 * drift, 4),
                           worst=name, asleep=asleep,
                           within=bool(drift <= self.params.drift_limit))
