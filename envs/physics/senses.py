"""What each robot senses of the others this tick: the poses of the robot bodies near it.

The one way a skill learns where other robots are. A skill planning for robot k asks for the
bodies within a radius of k (its sensing radius, or less); nothing here tells where another
robot is going.
"""

from __future__ import annotations

import numpy as np


class Senses:
    """Base poses of every robot at the start of the tick, as each sees the others."""

    def __init__(self, assemblers: int, deliverers: int, radius: float):
        self.assemblers = assemblers
        self.count = assemblers + deliverers
        self.radius = radius
        self.t = 0.0
        self.bases: list[np.ndarray] = []

    def update(self, t: float, bases: np.ndarray) -> None:
        self.t = t
        self.bases = list(bases)

    def near(self, k: int, radius: float | None = None, *, assemblers_only: bool = False,
             strict: bool = False) -> list[int]:
        """The robots other than k whose bases are within `radius` (default: the sensing
        radius, never more) of robot k's, in robot order."""
        r = self.radius if radius is None else min(radius, self.radius)
        here = self.bases[k][:2]
        last = self.assemblers if assemblers_only else self.count
        out = []
        for o in range(last):
            if o == k:
                continue
            dist = np.linalg.norm(self.bases[o][:2] - here)
            if dist < r if strict else dist <= r:
                out.append(o)
        return out
