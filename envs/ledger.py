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
    """One part per slot of the structure, interchangeable within its type, and `spares`
    more of each type (parts `total` onwards: they make up for parts lost with a failed
    robot).

    A reconfiguration (`start`: the slots standing at the start; `goal`: those standing at
    the end) begins with the parts of `start` placed in their slots, the others in the depot;
    parts come out of the structure (`take_out`) into an assembler's hands and pass to a
    deliverer (`pass_to`)."""

    def __init__(self, truss: Truss, types: tuple[str, ...], spares: int = 0, *,
                 start: frozenset[int] = frozenset(), goal: frozenset[int] | None = None):
        self.types = types
        self.slot_type = np.array([types.index(s.part_type) for s in truss.slots], dtype=int)
        self.total = int(self.slot_type.size)  # slots to fill
        self.spares = int(spares)
        self.part_type = np.concatenate([self.slot_type,
                                         np.repeat(np.arange(len(types)), self.spares)])
        n_parts = int(self.part_type.size)
        self.status = np.full(n_parts, DEPOT, dtype=np.int8)
        self.holder = np.full(n_parts, -1, dtype=np.int32)
        self.slot = np.full(n_parts, -1, dtype=np.int32)
        self.slot_placed = np.zeros(self.total, dtype=bool)
        # who has what, kept in step with `status`/`holder` (check() compares them): the
        # worlds ask these at every round, a scan of every part each time was their hot spot
        self._by_holder: dict[int, dict[int, int]] = {CARRIED: {}, HELD: {}}
        self._stock = [int((self.part_type == k).sum()) for k in range(len(types))]
        self.goal = np.ones(self.total, dtype=bool)
        if goal is not None:
            self.goal[:] = False
            self.goal[list(goal)] = True
        for slot in sorted(start):  # (part k belongs to slot k: it starts there)
            self._move(slot, PLACED)
            self.slot[slot] = slot
            self.slot_placed[slot] = True
        #: the slot each part stood in at the start (-1: in the depot)
        self.origin = self.slot.copy()
        self.stood = np.zeros(self.total, dtype=bool)  # per slot: it stood at the start
        self.stood[list(start)] = True
        self.rebuilding = bool(start)
        self.taken_out = 0  # parts that came out of the structure so far
        self._out: set[int] = set()  # ... and are not put away yet (in a slot or the depot)

    def _find(self, status: int, holder: int) -> int | None:
        if status in self._by_holder:
            return self._by_holder[status].get(holder)
        hit = np.flatnonzero((self.status == status) & (self.holder == holder))
        return int(hit[0]) if hit.size else None

    def _move(self, part: int, status: int, holder: int = -1) -> None:
        """The one place a part changes status (and the index maps with it)."""
        old, old_holder = int(self.status[part]), int(self.holder[part])
        if old in self._by_holder:
            del self._by_holder[old][old_holder]
        elif old == DEPOT:
            self._stock[self.part_type[part]] -= 1
        if status in self._by_holder:
            self._by_holder[status][holder] = part
        elif status == DEPOT:
            self._stock[self.part_type[part]] += 1
        self.status[part], self.holder[part] = status, holder

    def stock(self) -> tuple[int, ...]:
        return tuple(self._stock)

    def dispense(self, part_type: str, deliverer: int) -> int | None:
        if self._find(CARRIED, deliverer) is not None:
            raise ConservationError(f"deliverer{deliverer} already carries a part")
        k = self.types.index(part_type)
        hit = np.flatnonzero((self.status == DEPOT) & (self.part_type == k))
        if not hit.size:
            return None
        part = int(hit[0])
        self._move(part, CARRIED, deliverer)
        return part

    def dispense_part(self, part: int, deliverer: int) -> None:
        """This very part leaves the depot on a deliverer (the physics world picks which)."""
        if self.status[part] != DEPOT:
            raise ConservationError(f"part {part} is not in the depot")
        if self._find(CARRIED, deliverer) is not None:
            raise ConservationError(f"deliverer{deliverer} already carries a part")
        self._move(part, CARRIED, deliverer)

    def restock(self, deliverer: int) -> int:
        part = self._need(CARRIED, deliverer)
        self._move(part, DEPOT)
        self._out.discard(part)
        return part

    def hand_over(self, deliverer: int, assembler: int) -> int:
        part = self._need(CARRIED, deliverer)
        if self._find(HELD, assembler) is not None:
            raise ConservationError(f"assembler{assembler} already holds a part")
        self._move(part, HELD, assembler)
        return part

    def place(self, assembler: int, slot: int) -> int:
        part = self._need(HELD, assembler)
        if self.slot_placed[slot]:
            raise ConservationError(f"slot {slot} is already filled")
        if self.slot_type[slot] != self.part_type[part]:
            raise ConservationError(f"part {part} does not fit slot {slot}")
        self._move(part, PLACED)
        self.slot[part] = slot
        self.slot_placed[slot] = True
        self._out.discard(part)
        return part

    def retarget(self, goal: frozenset[int]) -> None:
        """A new target during the build: from now on the structure is to become `goal`,
        and what stands now is where a reconfiguration's parts come from."""
        self.goal[:] = False
        self.goal[list(goal)] = True
        self.origin = self.slot.copy()
        self.stood = self.slot_placed.copy()
        self.rebuilding = True
        self.taken_out = 0
        self._out = set()

    def take_out(self, assembler: int, slot: int) -> int:
        """The part in `slot` comes out into assembler's hands."""
        if not self.slot_placed[slot]:
            raise ConservationError(f"slot {slot} holds no part to take out")
        if self._find(HELD, assembler) is not None:
            raise ConservationError(f"assembler{assembler} already holds a part")
        part = int(np.flatnonzero((self.status == PLACED) & (self.slot == slot))[0])
        self._move(part, HELD, assembler)
        self.slot[part] = -1
        self.slot_placed[slot] = False
        self.taken_out += 1
        self._out.add(part)
        return part

    def pass_to(self, assembler: int, deliverer: int) -> int:
        """The part in assembler's hands goes onto deliverer (a hand-over reversed)."""
        part = self._need(HELD, assembler)
        if self._find(CARRIED, deliverer) is not None:
            raise ConservationError(f"deliverer{deliverer} already carries a part")
        self._move(part, CARRIED, deliverer)
        return part

    def reuse(self) -> dict[str, int]:
        """Where the parts of a reconfiguration went: kept in place, moved from one slot to
        another, returned to the depot, taken from the depot (kept + moved + returned is
        what stood, moved + from the depot what was added; lost parts are counted apart)."""
        placed, stood = self.status == PLACED, self.origin >= 0
        same = placed & (self.slot == self.origin)
        return {"kept": int(same.sum()), "moved": int((placed & stood & ~same).sum()),
                "returned": int((stood & (self.status == DEPOT)).sum()),
                "from_depot": int((placed & ~stood).sum()),
                "taken_out": self.taken_out}

    def lose(self, status: int, holder: int) -> int | None:
        """A failed robot takes what it carries or holds with it."""
        part = self._find(status, holder)
        if part is not None:
            self._move(part, LOST)
            self._out.discard(part)
        return part

    def carried_part(self, deliverer: int) -> int | None:
        return self._by_holder[CARRIED].get(deliverer)

    def held_part(self, assembler: int) -> int | None:
        return self._by_holder[HELD].get(assembler)

    def held_type(self, assembler: int) -> str | None:
        part = self._by_holder[HELD].get(assembler)
        return None if part is None else self.types[self.part_type[part]]

    def carried_type(self, deliverer: int) -> str | None:
        part = self._by_holder[CARRIED].get(deliverer)
        return None if part is None else self.types[self.part_type[part]]

    def carried_types(self, deliverers: int) -> list[str | None]:
        """`carried_type` of deliverers 0 .. deliverers - 1, at once."""
        carried, types, part_type = self._by_holder[CARRIED], self.types, self.part_type
        out: list[str | None] = [None] * deliverers
        for j, part in carried.items():
            out[j] = types[part_type[part]]
        return out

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
        """Every slot of the goal filled, and (a reconfiguration) no other, every part that
        came out put away (in a slot or the depot). A part a deliverer took from the depot
        does not count: as in a build from nothing, one fetched as the last slot filled
        leaves the structure finished."""
        # (two bool arrays of one shape: equal bytes, equal arrays; the worlds ask every round)
        return self.slot_placed.tobytes() == self.goal.tobytes() and not self._out

    def work_total(self) -> int:
        """Slots to fill, and (a reconfiguration) to empty."""
        return int((self.goal & ~self.stood).sum() + (~self.goal & self.stood).sum())

    def work_done(self) -> int:
        filled = self.goal & self.slot_placed & ~self.stood
        emptied = ~self.goal & ~self.slot_placed & self.stood
        return int(filled.sum() + emptied.sum())

    def shortfall(self) -> str | None:
        """Why the structure can no longer be finished (a type with fewer parts left in the
        depot and on robots than it has empty slots), or None."""
        alive = (self.status == DEPOT) | (self.status == CARRIED) | (self.status == HELD)
        have = np.bincount(self.part_type[alive], minlength=len(self.types))
        # (a part that still stands in a slot to empty will come out)
        alive |= (self.status == PLACED) & ~self.goal[np.maximum(self.slot, 0)]
        need = np.bincount(self.slot_type[self.goal & ~self.slot_placed],
                           minlength=len(self.types))
        short = [f"{t} ({need[k]} slots, {have[k]} parts)" for k, t in enumerate(self.types)
                 if have[k] < need[k]]
        if not short:
            return None
        return (f"out of parts: {self.lost_count()} lost with failed robots and "
                f"{self.spares} spares of each type; short of {', '.join(short)}")

    def counts(self) -> dict[str, int]:
        return {name: int((self.status == k).sum()) for k, name in enumerate(STATUS_NAMES)}

    def check(self) -> None:
        """Conservation: every part in exactly one place, every placed part in its own slot.
        (Both worlds check at every event: a few whole-array counts, then, only if they do
        not add up, the scan that names what is wrong.)"""
        if not self._consistent():
            self._find_fault()

    def _consistent(self) -> bool:
        """What `_find_fault` checks, at least as strictly: the counts, and each index entry
        (robot -> part) against the part's status and holder. Entries agree with distinct
        parts (their holders differ), so as many entries as parts of that status is all of
        them."""
        status = self.status
        if status.size and (status.min() < 0 or status.max() >= len(STATUS_NAMES)):
            return False
        counts = np.bincount(status, minlength=len(STATUS_NAMES))
        if counts[PLACED] != np.count_nonzero(self.slot_placed):
            return False
        codes, holders = status.tolist(), self.holder.tolist()
        for code in (CARRIED, HELD):
            index = self._by_holder[code]
            if len(index) != counts[code] or not all(
                    robot >= 0 and codes[part] == code and holders[part] == robot
                    for robot, part in index.items()):
                return False
        stock = np.bincount(self.part_type[status == DEPOT], minlength=len(self.types))
        return self._stock == stock.tolist()

    def _find_fault(self) -> None:
        """The first conservation fault, named (`check` found the counts do not add up)."""
        status = self.status
        if status.size and (status.min() < 0 or status.max() >= len(STATUS_NAMES)):
            raise ConservationError(f"part statuses do not add up: {self.counts()}")
        counts = np.bincount(status, minlength=len(STATUS_NAMES))
        if counts[PLACED] != np.count_nonzero(self.slot_placed):
            raise ConservationError("placed parts and filled slots disagree")
        held_or_carried = (status == CARRIED) | (status == HELD)
        if (self.holder[held_or_carried] < 0).any():
            raise ConservationError("a carried part has no carrier")
        for code in (CARRIED, HELD):
            parts = np.flatnonzero(status == code).tolist()
            holders = self.holder[parts].tolist()
            if len(set(holders)) != len(holders):
                raise ConservationError(f"a robot has two parts ({STATUS_NAMES[code]})")
            if dict(zip(holders, parts, strict=True)) != self._by_holder[code]:
                raise ConservationError(f"the {STATUS_NAMES[code]} index disagrees with the "
                                        "part statuses")
        stock = np.bincount(self.part_type[status == DEPOT], minlength=len(self.types))
        if self._stock != stock.tolist():
            raise ConservationError("the depot stock count disagrees with the part statuses")
        raise ConservationError(f"part statuses do not add up: {self.counts()}")
