"""The assembling robot's state machine: IDLE, WAITING, MOVING_ASSEMBLY, ASSEMBLING.

An assembler owns the slots of the structure in its Voronoi region (around its virtual
centre). It tells everyone in range what its region still needs (demanding mass, per part
type and in total, less what deliverers have promised it) and how many parts of each type it
could place now; it takes a part in a hand-over only when it can place it, and puts it at
the most demanding placeable slot of its region.
"""

from __future__ import annotations

import numpy as np

from trussim.controllers.construction import BuildRules, slot_demand, slot_owners
from trussim.controllers.coverage import CoverageObservation, EqualMassCoverage, Heard
from trussim.controllers.messages import (
    AssemblerBroadcast,
    AssemblerObservation,
    AssemblerState,
    Command,
    reached,
)
from trussim.models.truss import Truss

#: The kernel that ranks slots spans this many shortest links: wide enough that a robot
#: grows its part of the structure toward the unbuilt regions of its neighbours, which can
#: only start once the structure reaches them.
DEMAND_SCALE_PER_LINK = 1.5


class AssemblerAgent:
    """One assembling robot's brain. Its memory is its own; its inputs are Observations."""

    def __init__(self, robot_id: int, truss: Truss, rules: BuildRules,
                 coverage: EqualMassCoverage, centre: np.ndarray):
        self.id = robot_id
        self.truss = truss
        self.rules = rules
        self.coverage = coverage
        self.dim = coverage.density.dim
        self.types = truss.part_types
        self.centre = np.array(centre, dtype=float)
        self.state = AssemblerState.IDLE
        self.region: tuple[int, ...] = ()
        self.nearby: tuple[int, ...] = ()  # slots of its own and its neighbours' regions
        self.neighbours: tuple[int, ...] = ()
        self.mass = 0.0
        self.own_placed: set[int] = set()
        self._own_frozen: frozenset[int] = frozenset()
        self._sources: tuple[frozenset[int], ...] = ()
        self._broadcast_key: tuple | None = None
        self._broadcast: AssemblerBroadcast | None = None
        self.known_placed: set[int] = set()
        self.promised: dict[int, str] = {}  # deliverer id -> part type on its way
        self.held: str | None = None
        self.task: int | None = None  # slot being assembled
        #: width of the kernel that scores how much unbuilt structure surrounds a slot
        self.demand_scale = DEMAND_SCALE_PER_LINK * min(lt.length
                                                        for lt in truss.link_types.values())

    # -- what it knows -------------------------------------------------------------------
    def _reserved(self) -> dict[str, int]:
        out = dict.fromkeys(self.types, 0)
        for part_type in self.promised.values():
            out[part_type] += 1
        if self.held is not None:
            out[self.held] += 1
        return out

    def unplaced(self) -> list[int]:
        return [k for k in self.region if k not in self.known_placed]

    def demand(self) -> tuple[int, ...]:
        """D_i per part type: parts of the region not yet placed and not yet promised."""
        reserved = self._reserved()
        counts = dict.fromkeys(self.types, 0)
        for k in self.unplaced():
            counts[self.rules.type_of[k]] += 1
        return tuple(max(0, counts[u] - reserved[u]) for u in self.types)

    def placeable_counts(self) -> dict[str, int]:
        counts = dict.fromkeys(self.types, 0)
        for k in self.rules.placeable_slots(self.region, self.known_placed):
            counts[self.rules.type_of[k]] += 1
        return counts

    def _learn_placed(self, heard: tuple[AssemblerBroadcast, ...]) -> None:
        """Own placements plus what the Voronoi neighbours say they placed."""
        sources = tuple(b.placed for b in heard if b.id in self.neighbours)
        if len(sources) == len(self._sources) and all(
                a is b for a, b in zip(sources, self._sources, strict=True)):
            return  # nothing new from the neighbours (they resend the same sets)
        self._sources = sources
        known = set(self.own_placed)
        for placed in sources:
            known |= placed
        self.known_placed = known

    def broadcast(self, position: np.ndarray) -> AssemblerBroadcast:
        """What it tells the others; rebuilt only when something in it changed."""
        key = (self.state, self.held, tuple(sorted(self.promised.items())),
               len(self.known_placed), tuple(np.asarray(position, dtype=float).tolist()))
        if key == self._broadcast_key:
            return self._broadcast
        self._broadcast_key = key
        self._broadcast = self._make_broadcast(position)
        return self._broadcast

    def _make_broadcast(self, position: np.ndarray) -> AssemblerBroadcast:
        raw = self.placeable_counts()
        reserved = self._reserved()
        waiting = self.state is AssemblerState.WAITING and self.held is None
        return AssemblerBroadcast(
            id=self.id, position=np.array(position, dtype=float), centre=self.centre,
            state=self.state, mass=self.mass, demand=self.demand(),
            placeable=tuple(max(0, raw[u] - reserved[u]) for u in self.types),
            can_accept=tuple(u for u in self.types if waiting and raw[u] > 0),
            neighbours=self.neighbours, placed=self._own_frozen)

    # -- the state machine ---------------------------------------------------------------
    def start(self, heard: tuple[AssemblerBroadcast, ...]) -> None:
        """IDLE -> WAITING: take the region around the virtual centre (Algorithm 5, line 1)."""
        others = [(b.id, b.centre) for b in heard]
        owners = slot_owners(self.truss, self.dim, self.id, self.centre, others)
        obs = CoverageObservation(self.id, self.centre,
                                  tuple(Heard(j, c, 0.0) for j, c in others))
        cell = self.coverage.region(obs)
        self.neighbours = cell.neighbours
        self.mass = self.coverage.mass(cell)
        self.region = tuple(int(k) for k in np.flatnonzero(owners == self.id))
        local = np.isin(owners, (self.id, *self.neighbours))
        self.nearby = tuple(int(k) for k in np.flatnonzero(local))
        self.state = AssemblerState.WAITING

    def choose_slot(self, part_type: str) -> int:
        """The most demanding placeable slot of this type in the region (ties: lowest index)."""
        options = [k for k in self.rules.placeable_slots(self.region, self.known_placed)
                   if self.rules.type_of[k] == part_type]
        if not options:
            raise RuntimeError(f"assembler{self.id} holds a {part_type} it cannot place")
        unbuilt = [k for k in self.nearby if k not in self.known_placed]
        scores = slot_demand(self.truss, options, unbuilt, self.demand_scale)
        return options[int(np.argmax(scores))]

    def work_position(self, slot: int) -> np.ndarray:
        return self.truss.slots[slot].position[: self.dim].copy()

    def step(self, obs: AssemblerObservation) -> Command:
        for msg in obs.inbox:
            if msg.cancel:
                self.promised.pop(msg.sender, None)
            else:
                self.promised[msg.sender] = msg.part_type
        self._learn_placed(obs.heard)
        if obs.received_from is not None:
            self.promised.pop(obs.received_from, None)
        if obs.placed_slot is not None:
            self.own_placed.add(obs.placed_slot)
            self.known_placed.add(obs.placed_slot)
            self._own_frozen = frozenset(self.own_placed)
            self.held = None
            self.task = None
            self.state = AssemblerState.WAITING

        if self.state is AssemblerState.IDLE:
            self.start(obs.heard)

        goal = None
        action = None
        target = None
        if self.state is AssemblerState.WAITING:
            if obs.held is not None and self.held is None:
                self.held = obs.held
                self.task = self.choose_slot(obs.held)
                self.state = AssemblerState.MOVING_ASSEMBLY
            else:
                action = "accept"
        if self.state is AssemblerState.MOVING_ASSEMBLY:
            # 'approach': where it is going and for which slot (a world with bodies works out
            # where to stand to reach it; a point robot just goes there)
            goal, action, target = self.work_position(self.task), "approach", self.task
            if reached(obs, goal):
                self.state = AssemblerState.ASSEMBLING
        if self.state is AssemblerState.ASSEMBLING:
            action, target = "place", self.task
        bc = self.broadcast(obs.position)
        if action == "accept":
            target = bc.can_accept
        return Command(goal=goal, action=action, target=target, broadcast=bc)
