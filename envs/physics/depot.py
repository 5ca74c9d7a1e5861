"""The depot as an actor: it knows its stock, its dispensers and which docks are in use, and
hands a deliverer at it the part to dock for.

"The depot" to the deliverers' agents is a point in front of its first wall, where they wait
when no part can be had; but the depot is the whole station: a deliverer anywhere near its
walls is at it (hears its stock, may ask for a part) and drives straight to a dispenser.
"""

from __future__ import annotations

import math

import numpy as np

from trussim.controllers.navigation import Box
from trussim.envs.ledger import DEPOT, PartLedger
from trussim.models.parts import DepotLayout, Dispenser
from trussim.models.robots import BASE_RADIUS

from .params import DockingParams


class Depot:
    """Stock (the ledger's), dispensers (by ledger part id, whose resting place each is),
    parts promised to deliverers on their way to them, and docks in use."""

    def __init__(self, layout: DepotLayout, ledger: PartLedger, slot_keys: list[str],
                 params: DockingParams):
        self.layout = layout
        self.ledger = ledger
        self.params = params
        self.dispensers: list[Dispenser] = [layout.for_slot(key) for key in slot_keys]
        spines = layout.spines
        first = spines[0]
        self.point = np.array([first.x_min - 1.4, first.y + 1.3])
        self.area = Box(min(sp.x_min for sp in spines), max(sp.x_max for sp in spines),
                        min(sp.y for sp in spines) - params.depot_depth,
                        max(sp.y for sp in spines) + params.depot_depth
                        ).inflated(params.depot_reach)
        #: a wall and the parts resting on both its faces, as bases must keep out of it
        self.walls = [Box(sp.x_min, sp.x_max, sp.y - params.depot_depth,
                          sp.y + params.depot_depth).inflated(BASE_RADIUS + 0.05)
                      for sp in spines]
        self.reserved: set[int] = set()  # parts a deliverer is docking for
        self.shunned: dict[int, float] = {}  # part -> until when deliverers leave it be
        self.docking: dict[int, int] = {}  # deliverer -> the part whose dock it uses

    def near(self, xy: np.ndarray) -> bool:
        """A deliverer here is at the depot."""
        return self.area.contains(xy) or bool(
            np.linalg.norm(xy - self.point) < self.params.depot_point_reach)

    def stock(self) -> tuple[int, ...]:
        return self.ledger.stock()

    def is_point(self, goal: np.ndarray) -> bool:
        """Is an agent's goal the depot point?"""
        return abs(goal[0] - self.point[0]) + abs(goal[1] - self.point[1]) < 1e-9

    def waiting_place(self, j: int) -> np.ndarray:
        """Deliverer j's place to wait at: a column west of the first wall, off the staging
        lines, one per deliverer."""
        first = self.layout.spines[0]
        return np.array([first.x_min - 1.0 - 0.8 * (j % 2), first.y + 1.3 - 0.8 * (j // 2),
                         math.nan])

    def dispenser(self, part: int) -> Dispenser:
        return self.dispensers[part]

    def dock_clear(self, part: int) -> bool:
        """Two bases cannot dock at dispensers closer than their diameter."""
        dock = np.asarray(self.dispensers[part].dock[:2])
        return all(np.linalg.norm(dock - np.asarray(self.dispensers[p].dock[:2]))
                   > self.params.dock_separation for p in self.docking.values())

    def hand_out(self, part_type: str, types: tuple[str, ...], near: np.ndarray, t: float,
                 deliverer: int) -> int | None:
        """The part of this type for a deliverer at `near` to dock for: nearest by staging
        pose, not promised, not shunned, its dock clear of deliverers docking now; ties to
        the lower part id. It is promised to that deliverer and its dock is in use."""
        k = types.index(part_type)
        left_alone = {q for q, until in self.shunned.items() if until > t}
        best, best_d = None, math.inf
        for part in np.flatnonzero((self.ledger.status == DEPOT) & (self.ledger.part_type == k)):
            part = int(part)
            if part in self.reserved or part in left_alone or not self.dock_clear(part):
                continue
            staging = self.dispensers[part].staging
            dist = math.hypot(staging[0] - near[0], staging[1] - near[1])
            if dist < best_d - 1e-9:
                best, best_d = part, dist
        if best is not None:
            self.reserved.add(best)
            self.docking[deliverer] = best
        return best

    def take_back(self, part: int, deliverer: int) -> bool:
        """May a deliverer dock to return `part` now? If so, its dock is in use."""
        if not self.dock_clear(part):
            return False
        self.docking[deliverer] = part
        return True

    def dispensed(self, part: int) -> None:
        self.reserved.discard(part)

    def left(self, deliverer: int) -> None:
        """The deliverer has backed out of its dock (or given up)."""
        self.docking.pop(deliverer, None)

    def shun(self, part: int, deliverer: int, t: float) -> None:
        """A deliverer could not dock for `part`: it is left alone for a while."""
        self.reserved.discard(part)
        self.shunned[part] = t + self.params.shun_time
        self.left(deliverer)
