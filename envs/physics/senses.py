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
        xy = bases[:, :2]
        # every pair once a tick (skills ask many times; a norm per pair per ask cost a sixth
        # of a build's time); a robot never senses itself
        self.distance = np.linalg.norm(xy[:, None] - xy[None], axis=2)
        np.fill_diagonal(self.distance, np.inf)
        self._sensed = [np.flatnonzero(row <= self.radius).tolist() for row in self.distance]

    def near(self, k: int, radius: float | None = None, *, assemblers_only: bool = False,
             strict: bool = False) -> list[int]:
        """The robots other than k whose bases are within `radius` (default: the sensing
        radius, never more) of robot k's, in robot order."""
        if radius is None and not assemblers_only and not strict:
            return self._sensed[k]
        r = self.radius if radius is None else min(radius, self.radius)
        row = self.distance[k, :self.assemblers] if assemblers_only else self.distance[k]
        return (np.flatnonzero(row < r) if strict else np.flatnonzero(row <= r)).tolist()
