"""The structure's welds: a placed part is welded at its designed pose to every placed
neighbour (links to their placed hubs, hubs to their placed links; loops must close, a weld
tree alone sags), grounded hubs also to the world; then it becomes an obstacle for bases.

Also the placement gate and final_pose.json's entries, both judged against the same design.
"""

from __future__ import annotations

import mujoco
import numpy as np

from trussim.controllers.construction import BuildRules
from trussim.envs.ledger import PartLedger
from trussim.envs.physics.journal import Journal
from trussim.envs.physics.params import PlacementParams
from trussim.envs.physics.parts import PartBodies
from trussim.envs.states import Switch
from trussim.envs.welds import GateResult, WeldPool, placement_gate
from trussim.errors import InternalError
from trussim.models.parts import Pose, align_x_axis
from trussim.models.robots import BIT_GROUND, BIT_ROBOT
from trussim.models.scene import Scene


class Structure:
    """The placed parts and the welds that hold them."""

    def __init__(self, scene: Scene, rules: BuildRules, ledger: PartLedger, parts: PartBodies,
                 welds: WeldPool, journal: Journal | None, params: PlacementParams):
        self.scene = scene
        self.model = scene.model
        self.truss = scene.truss
        self.rules = rules
        self.ledger = ledger
        self.parts = parts
        self.welds = welds
        self.journal = journal
        self.params = params
        self.spare = list(scene.welds.spares)
        self._spare_ids = frozenset(scene.welds.spares)
        #: the welds that may hold a part in the structure (never a hand's or a cradle's)
        self._structural = self._spare_ids | frozenset(parts.own_welds)
        self._welded: dict[int, Pose] = {}

    def designed(self, slot: int) -> tuple[Pose, bool]:
        """A slot's designed pose, and whether a link goes there."""
        s = self.truss.slots[slot]
        return self.scene.designed_pose(s.key), len(s.nodes) == 2

    def target(self, slot: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Where the grasp frame goes for a slot, and the axis a link must take there."""
        pose, is_link = self.designed(slot)
        return pose.pos.copy(), (pose.axis(0) if is_link else None)

    def gate(self, pose: Pose, designed: Pose, is_link: bool) -> GateResult:
        """The placement gate. A hub is a sphere: only its position counts (its designed
        orientation is not defined), so its angle error is reported as 0."""
        return placement_gate(pose, designed if is_link else Pose(designed.pos, pose.quat),
                              is_link, self.params.gate, self.params.angle_gate_deg)

    def welded_pose(self, slot: int) -> Pose:
        """Where the structure holds a placed part: its designed position; a hub keeps the
        orientation it had when it was welded, a link the designed axis with its own roll."""
        return self._welded[slot]

    def weld_in(self, part: int, slot: int, data: mujoco.MjData,
                placed: np.ndarray | None = None, record: bool = True) -> None:
        """Weld the part at its designed pose to each placed neighbour (and the world if it
        is a grounded hub), its own pool weld first, spares for the rest; then bases collide
        with it. `placed` (per slot) stands for the ledger's placed slots while a standing
        structure is welded up at reset (`stand_up`)."""
        truss = self.truss
        s = truss.slots[slot]
        placed = self.ledger.slot_placed if placed is None else placed
        key = s.key
        designed = self.scene.designed_pose(key)
        body = self.parts.body(part)
        now_quat = self.parts.pose(part).quat
        if len(s.nodes) == 1:  # a hub is a sphere: it keeps its orientation
            designed = Pose(designed.pos, now_quat)
        else:  # a round link keeps its roll and its ends (see align_x_axis)
            designed = Pose(designed.pos, align_x_axis(now_quat, designed.axis(0)))
        self._welded[slot] = designed
        partners: list[tuple[int, Pose]] = []
        if len(s.nodes) == 1:
            if s.nodes[0] in truss.grounded:
                partners.append((0, Pose(np.zeros(3))))
            for e in self.rules.node_links[s.nodes[0]]:
                if placed[e]:
                    partners.append((self._occupant(e), self._welded[e]))
        else:
            for n in s.nodes:
                hub = self.rules.node_slot[n]
                if placed[hub]:
                    partners.append((self._occupant(hub), self._welded[hub]))
        for k, (other, other_pose) in enumerate(partners):
            rel = designed.relative_to(other_pose)
            if k > 0 and not self.spare:
                raise InternalError(f"no spare weld left to weld {key} to its neighbour "
                                    f"{k} of {len(partners)} (the scene was built with too "
                                    "few spare welds)")
            eq = self.parts.own_welds[part] if k == 0 else self.spare.pop()
            self.welds.attach_designed(data, other, body, rel.pos, rel.quat, eq_id=eq)
            if record:
                self.journal.weld(Switch.STRUCTURE, eq)

    def stand_up(self, data: mujoco.MjData) -> None:
        """The structure standing at reset (a reconfiguration's start), welded as if its
        parts had been placed slot by slot, and solid for bases: before the first step,
        so the run's recorded model and initial state hold it (nothing is journaled)."""
        so_far = np.zeros_like(self.ledger.slot_placed)
        for slot in np.flatnonzero(self.ledger.slot_placed):
            part = self.part_in(int(slot))
            self.weld_in(part, int(slot), data, placed=so_far, record=False)
            so_far[slot] = True
            self.solidify(part, record=False)

    def release(self, part: int, slot: int, data: mujoco.MjData) -> list[int]:
        """Every structure weld that holds `part` (its own, spares, its neighbours' welds to
        it) switched off, spares back in the pool; it stops being an obstacle for bases.
        Only the hand's weld may hold it after this: the caller has made that one first."""
        body = self.parts.body(part)
        released = [eq for eq in self.welds.welds_of(data, body) if eq in self._structural]
        for eq in released:
            self.welds.release(data, eq)
            self.journal.weld(Switch.RELEASE, eq)
            if eq in self._spare_ids:
                self.spare.append(eq)
        del self._welded[slot]
        geom = self.parts.geoms[part]
        self.model.geom_conaffinity[geom] = BIT_GROUND  # (a part in transit: see contacts)
        self.journal.solidify(geom)
        return released

    def solidify(self, part: int, record: bool = True) -> None:
        """A placed part becomes an obstacle for robot bases."""
        geom = self.parts.geoms[part]
        self.model.geom_conaffinity[geom] = BIT_GROUND | BIT_ROBOT
        if record:
            self.journal.solidify(geom)

    def part_in(self, slot: int) -> int:
        """The part standing in `slot`."""
        return int(np.flatnonzero(self.ledger.slot == slot)[0])

    def _occupant(self, slot: int) -> int:
        return self.parts.body(self.part_in(slot))

    def final_pose(self, data: mujoco.MjData) -> tuple[dict, float, float]:
        """final_pose.json's entries from `data`, and the largest position (m) and angle
        (deg) errors."""
        out = {}
        max_pos = max_ang = 0.0
        for k, s in enumerate(self.truss.slots):
            if not self.ledger.goal[k]:  # (a reconfiguration: a slot of the old structure)
                continue
            designed = self.scene.designed_pose(s.key)
            entry = {"designed_position": designed.pos.tolist(),
                     "designed_quaternion": designed.quat.tolist(), "placed": False,
                     "type": s.part_type}
            hit = np.flatnonzero(self.ledger.slot == k)
            if hit.size:
                part = int(hit[0])
                actual = Pose.of_body(data, self.parts.body(part))
                gate = self.gate(actual, designed, len(s.nodes) == 2)
                entry.update({"placed": True,
                              "body": self.model.body(self.parts.body(part)).name,
                              "position": actual.pos.tolist(),
                              "quaternion": actual.quat.tolist(),
                              "position_error_m": gate.position_error,
                              "angle_error_deg": gate.angle_error})
                max_pos = max(max_pos, gate.position_error)
                max_ang = max(max_ang, gate.angle_error)
            out[s.key] = entry
        return out, max_pos, max_ang
