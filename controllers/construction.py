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


#: "connected": the placement rules below (a structure grows from its grounded nodes);
#: "free": any unplaced slot, the paper's Sec. III assumption of independent components;
#: "auto": "free" for a structure lying in the robots' plane (the paper's 2D simulations:
#: every node rests on the floor, nothing hangs from anything), "connected" for one that
#: stands up (gravity: "a 3D structure should be built from the ground up", Sec. IV-B).
BUILD_ORDERS = ("auto", "connected", "free")


def resolve_order(truss: Truss, order: str) -> str:
    """The build order a run uses: `order` itself, or what "auto" means for this truss."""
    if order not in BUILD_ORDERS:
        raise ConfigError(f"unknown build order {order!r}; choose one of "
                          f"{', '.join(BUILD_ORDERS)}")
    if order == "auto":
        return "free" if truss.planar else "connected"
    return order


class BuildRules:
    """The placement rules: a connector goes on a grounded node or on a node that a placed
    link touches; a link goes on an edge with at least one end connector placed."""

    def __init__(self, truss: Truss, order: str = "connected"):
        self.order = resolve_order(truss, order)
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

    def placeable(self, slot: int, placed: set[int] | frozenset[int]) -> bool:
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
