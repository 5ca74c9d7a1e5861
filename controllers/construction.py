"""What an assembling robot knows about the structure: its region's slots and the build rules.

Pure functions of the truss and of what the robot knows has been placed; no world state.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from trussim.errors import ConfigError
from trussim.models.truss import Truss


def slot_owners(truss: Truss, dim: int, own_id: int, own_centre: np.ndarray,
                others: Sequence[tuple[int, np.ndarray]], points: np.ndarray | None = None
                ) -> np.ndarray:
    """For every slot, the robot (among this one and those it hears) whose centre is nearest
    to its node or link midpoint, projected on Q. Ties go to the lower robot id, so
    neighbours that hear each other agree on every slot. `points`: the slots' positions
    projected on Q, if the caller keeps them."""
    pts = np.array([s.position[:dim] for s in truss.slots]) if points is None else points
    ids = np.array([own_id] + [j for j, _ in others])
    centres = np.array([own_centre[:dim]] + [c[:dim] for _, c in others])
    order = np.argsort(ids, kind="stable")
    d2 = ((pts[:, None, :] - centres[order][None, :, :]) ** 2).sum(axis=2)
    return ids[order][d2.argmin(axis=1)]  # (argmin takes the first: the lowest id)


#: "grounded": the placement rules below (a structure grows from its grounded nodes), with
#: the whole target density from the start;
#: "connected": the same rules, and the robots partition by the revealed density of Sec. IV-B
#: (only what the structure reaches; `controllers.reveal`): construction in order;
#: "free": any unplaced slot, the paper's Sec. III assumption of independent components;
#: "auto": "free" for a structure lying in the robots' plane (the paper's 2D simulations:
#: every node rests on the floor, nothing hangs from anything), "grounded" for one that
#: stands up (gravity: "a 3D structure should be built from the ground up", Sec. IV-B).
BUILD_ORDERS = ("auto", "connected", "grounded", "free")


def resolve_order(truss: Truss, order: str, rebuilding: bool = False) -> str:
    """The build order a run uses: `order` itself, or what "auto" means for this truss (a
    reconfiguration, `rebuilding`, changes a standing structure: what is added joins it, so
    "grounded" there)."""
    if order not in BUILD_ORDERS:
        raise ConfigError(f"unknown build order {order!r}; choose one of "
                          f"{', '.join(BUILD_ORDERS)}")
    if order == "auto":
        return "free" if truss.planar and not rebuilding else "grounded"
    return order


class BuildRules:
    """The placement rules: a connector goes on a grounded node or on a node that a placed
    link touches; a link goes on an edge with at least one end connector placed.

    What robots know of the build is the set of slots whose work is `done`. In a build from
    nothing that is what is placed. In a reconfiguration (`start`: the slots standing at the
    start; `added`: those to fill, the rest of the slots not in `start`; `removed`: those to
    take out) a slot is worked on once at most (an added slot is placed, a removed one taken
    out), so what stands is `start ^ done`, and every robot's knowledge is a set that only
    grows. The removal rules are `removable_mask`'s."""

    def __init__(self, truss: Truss, order: str = "grounded", *,
                 start: frozenset[int] = frozenset(), removed: frozenset[int] = frozenset(),
                 goal: frozenset[int] | None = None):
        """`goal`: the slots to stand at the end, if not every slot of `truss` (its union
        with another structure)."""
        self.partial = goal is not None
        self.order = resolve_order(truss, order, rebuilding=bool(start) or self.partial)
        self.start = frozenset(start)
        self.to_remove = frozenset(removed)
        if not self.to_remove <= self.start:
            raise ConfigError("a slot to remove must stand at the start")
        #: construction in order: the density is revealed as the structure grows
        self.reveals = self.order == "connected"
        self.truss = truss
        slots = truss.slots
        self.n_nodes = len(truss.nodes)
        self.types = truss.part_types
        self.type_of = tuple(s.part_type for s in slots)
        self.grounded = frozenset(truss.grounded)
        # slot index of each node's connector and of each edge's link
        self.node_slot = {s.nodes[0]: k for k, s in enumerate(slots) if len(s.nodes) == 1}
        self.edge_ends = {k: s.nodes for k, s in enumerate(slots) if len(s.nodes) == 2}
        self.node_links: dict[int, list[int]] = {n: [] for n in range(self.n_nodes)}
        for k, (u, v) in self.edge_ends.items():
            self.node_links[u].append(k)
            self.node_links[v].append(k)

        # the same rules as arrays, for a mask of every slot at once
        n = len(slots)
        self._is_link = np.zeros(n, dtype=bool)
        self._ground = np.zeros(n, dtype=bool)
        self._ends = np.zeros((n, 2), dtype=int)
        for k, (u, v) in self.edge_ends.items():
            self._is_link[k] = True
            self._ends[k] = (self.node_slot[u], self.node_slot[v])
        self._links_at = np.zeros((n, n), dtype=bool)  # [connector slot, link slot]
        for node, k in self.node_slot.items():
            self._ground[k] = node in self.grounded
            self._links_at[k, self.node_links[node]] = True
        self._masks: dict[frozenset[int], np.ndarray] = {}
        self._start = np.zeros(n, dtype=bool)
        self._start[list(self.start)] = True
        self._removable = np.zeros(n, dtype=bool)  # slots whose part must come out
        self._removable[list(self.to_remove)] = True
        self._addable = ~self._start  # slots to fill
        if goal is not None:
            self._addable[[k for k in range(n) if k not in goal]] = False
        self.addable = self._addable.copy()
        self.addable.flags.writeable = False
        self.removal = self._removable.copy()
        self.removal.flags.writeable = False
        self._removals: dict[frozenset[int], np.ndarray] = {}

    @property
    def rebuilding(self) -> bool:
        """Not a build of every slot from nothing: a reconfiguration, or one phase of it."""
        return bool(self.start) or self.partial

    def standing(self, done: frozenset[int]) -> np.ndarray:
        """Mask of the slots whose part stands, given the work done."""
        mask = self._start.copy()
        mask[list(done)] ^= True
        return mask

    def work(self) -> frozenset[int]:
        """Every slot that has to be worked on: the build is over once all are done."""
        return frozenset(np.flatnonzero(self._addable | self._removable).tolist())

    def placeable_mask(self, placed: frozenset[int]) -> np.ndarray:
        """`placeable` for every slot at once (read-only; remembered by the placed set)."""
        known = self._masks.get(placed)
        if known is not None:
            return known
        if len(self._masks) > 4096:
            self._masks.clear()
        done = self.standing(placed)
        if self.order == "free":
            known = ~done
        else:
            link_ok = self._is_link & (done[self._ends[:, 0]] | done[self._ends[:, 1]])
            node_ok = ~self._is_link & (self._ground | (self._links_at & done).any(axis=1))
            known = (link_ok | node_ok) & ~done
        if self.start or self.partial:
            known &= self._addable
        known.flags.writeable = False
        self._masks[placed] = known
        return known

    def removable_mask(self, done: frozenset[int]) -> np.ndarray:
        """The slots whose part may come out now (read-only; remembered by `done`): a slot
        to remove that stands, only if every part that stays and reaches the ground through
        standing parts still does. A connector may come out with links on it that hold at
        their other ends (each is then a cantilever, as links are while a structure grows):
        waiting until no link is on it would deadlock a connector that hangs from the
        structure by its one link, which may not come out first (it holds the connector)."""
        known = self._removals.get(done)
        if known is not None:
            return known
        if len(self._removals) > 4096:
            self._removals.clear()
        standing = self.standing(done)
        known = self._removable & standing
        now = frozenset(np.flatnonzero(standing).tolist())
        reach = grounded_parts(self, now)
        for k in np.flatnonzero(known).tolist():
            if not (reach - {k}) <= grounded_parts(self, now - {k}):
                known[k] = False
        known.flags.writeable = False
        self._removals[done] = known
        return known

    def placeable(self, slot: int, placed: set[int] | frozenset[int]) -> bool:
        if self.rebuilding:
            return bool(self.placeable_mask(frozenset(placed))[slot])
        if slot in placed:
            return False
        if self.order == "free":
            return True
        if slot in self.edge_ends:
            u, v = self.edge_ends[slot]
            return self.node_slot[u] in placed or self.node_slot[v] in placed
        node = self.truss.slots[slot].nodes[0]
        if node in self.grounded:
            return True
        return any(link in placed for link in self.node_links[node])

    def placeable_slots(self, slots: Iterable[int], placed: set[int] | frozenset[int]
                        ) -> list[int]:
        return [k for k in slots if self.placeable(k, placed)]


def grounded_parts(rules: BuildRules, placed: Iterable[int]) -> set[int]:
    """The placed slots joined to the ground through placed parts: connectors on grounded
    nodes, and whatever a chain of placed links and connectors reaches from them."""
    placed = set(placed)
    links_of = rules.node_links
    reached = {k for k, s in enumerate(rules.truss.slots)
               if k in placed and len(s.nodes) == 1 and s.nodes[0] in rules.grounded}
    todo = list(reached)
    while todo:
        k = todo.pop()
        nodes = rules.truss.slots[k].nodes
        if len(nodes) == 1:  # a connector: its placed links
            nxt = [e for e in links_of[nodes[0]] if e in placed]
        else:  # a link: its placed end connectors
            nxt = [rules.node_slot[n] for n in nodes if rules.node_slot[n] in placed]
        for e in nxt:
            if e not in reached:
                reached.add(e)
                todo.append(e)
    return reached


def slot_demand(truss: Truss, candidates: Sequence[int], unplaced: Sequence[int],
                scale: float) -> np.ndarray:
    """How much unbuilt structure surrounds each candidate slot (a Gaussian of width `scale`).

    The most demanding placeable slot is where a received part goes: it grows the region's
    structure where most remains to be built.
    """
    if not candidates:
        return np.zeros(0)
    pos = np.array([truss.slots[k].position for k in candidates])
    rest = np.array([truss.slots[k].position for k in unplaced]) if unplaced else np.zeros((0, 3))
    d2 = ((pos[:, None, :] - rest[None, :, :]) ** 2).sum(axis=2)
    return np.exp(-0.5 * d2 / scale**2).sum(axis=1)
