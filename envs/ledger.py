"""Where every part is: in the depot, carried by a deliverer, held by an assembler, placed
in the structure, or lost with a failed robot. Every move is checked, so a world that loses
or duplicates a part fails loudly at the event that did it."""

from __future__ import annotations

import numpy as np

from trussim.errors import InternalError
from trussim.models.truss import Truss

DEPOT, CARRIED, HELD, PLACED, LOST = range(5)
STATUS_NAMES = ("depot", "carried", "held", "placed", "lost")


class ConservationError(InternalError):
    """A part was lost or duplicated by the world (a bug, never bad input)."""


class PartLedger:
    """One part per slot of the structure, interchangeable within its type."""

    def __init__(self, truss: Truss, types: tuple[str, ...]):
        self.types = types
        self.part_type = np.array([types.index(s.part_type) for s in truss.slots])
        self.total = int(self.part_type.size)
        self.status = np.full(self.total, DEPOT, dtype=np.int8)
        self.holder = np.full(self.total, -1, dtype=np.int32)
        self.slot = np.full(self.total, -1, dtype=np.int32)
        self.slot_placed = np.zeros(self.total, dtype=bool)
        self.slot_type = self.part_type.copy()

    def _find(self, status: int, holder: int) -> int | None:
        hit = np.flatnonzero((self.status == status) & (self.holder == holder))
        return int(hit[0]) if hit.size else None

    def stock(self) -> tuple[int, ...]:
        in_depot = self.status == DEPOT
        return tuple(int((in_depot & (self.part_type == k)).sum()) for k in range(len(self.types)))

    def dispense(self, part_type: str, deliverer: int) -> int | None:
        if self._find(CARRIED, deliverer) is not None:
            raise ConservationError(f"deliverer{deliverer} already carries a part")
        k = self.types.index(part_type)
        hit = np.flatnonzero((self.status == DEPOT) & (self.part_type == k))
        if not hit.size:
            return None
        part = int(hit[0])
        self.status[part], self.holder[part] = CARRIED, deliverer
        return part

    def dispense_part(self, part: int, deliverer: int) -> None:
        """This very part leaves the depot on a deliverer (the physics world picks which)."""
        if self.status[part] != DEPOT:
            raise ConservationError(f"part {part} is not in the depot")
        if self._find(CARRIED, deliverer) is not None:
            raise ConservationError(f"deliverer{deliverer} already carries a part")
        self.status[part], self.holder[part] = CARRIED, deliverer

    def restock(self, deliverer: int) -> int:
        part = self._need(CARRIED, deliverer)
        self.status[part], self.holder[part] = DEPOT, -1
        return part

    def hand_over(self, deliverer: int, assembler: int) -> int:
        part = self._need(CARRIED, deliverer)
        if self._find(HELD, assembler) is not None:
            raise ConservationError(f"assembler{assembler} already holds a part")
        self.status[part], self.holder[part] = HELD, assembler
        return part

    def place(self, assembler: int, slot: int) -> int:
        part = self._need(HELD, assembler)
        if self.slot_placed[slot]:
            raise ConservationError(f"slot {slot} is already filled")
        if self.slot_type[slot] != self.part_type[part]:
            raise ConservationError(f"part {part} does not fit slot {slot}")
        self.status[part], self.holder[part], self.slot[part] = PLACED, -1, slot
        self.slot_placed[slot] = True
        return part

    def lose(self, status: int, holder: int) -> int | None:
        """A failed robot takes what it carries or holds with it."""
        part = self._find(status, holder)
        if part is not None:
            self.status[part], self.holder[part] = LOST, -1
        return part

    def carried_type(self, deliverer: int) -> str | None:
        carried = self.status == CARRIED
        if not carried.any():
            return None
        part = self._find(CARRIED, deliverer)
        return None if part is None else self.types[self.part_type[part]]

    def _need(self, status: int, holder: int) -> int:
        part = self._find(status, holder)
        if part is None:
            raise ConservationError(f"no part in state {STATUS_NAMES[status]} for robot "
                                    f"{holder}")
        return part

    def placed_count(self) -> int:
        return int((self.status == PLACED).sum())

    def lost_count(self) -> int:
        return int((self.status == LOST).sum())

    def all_placed(self) -> bool:
        return bool(self.slot_placed.all())

    def counts(self) -> dict[str, int]:
        return {name: int((self.status == k).sum()) for k, name in enumerate(STATUS_NAMES)}

    def check(self) -> None:
        """Conservation: every part in exactly one place, every placed part in its own slot."""
        if sum(self.counts().values()) != self.total:
            raise ConservationError(f"part statuses do not add up: {self.counts()}")
        placed = self.status == PLACED
        if placed.sum() != self.slot_placed.sum():
            raise ConservationError("placed parts and filled slots disagree")
        held_or_carried = (self.status == CARRIED) | (self.status == HELD)
        if (self.holder[held_or_carried] < 0).any():
            raise ConservationError("a carried part has no carrier")
        for status in (CARRIED, HELD):
            holders = self.holder[self.status == status]
            if len(set(holders.tolist())) != holders.size:
                raise ConservationError(f"a robot has two parts ({STATUS_NAMES[status]})")
