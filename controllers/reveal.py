"""The revealed target density of construction in order (Sec. IV-B, Algorithm 3).

Only the part of phi_t that the built structure reaches is revealed: with one Gaussian per
slot (`models.density.density_sources`), the Gaussians of the slots that are placed or
placeable now (at the start: the connectors of the grounded nodes). While a part is being
assembled, the slots that its placement will make placeable are brought in at the rate
phi_t / T_a (their weights grow linearly from 0 to w_k over T_a), so the density a robot
partitions by changes smoothly, never by jumps. The uniform floor is a fixed fraction of the
revealed Gaussians' mass (the target's own fraction), so the robots gather where the
structure grows instead of spreading over an empty site; it grows with them.

A robot works out its view from what it knows: the placements it has heard of and the tasks
(slot, start of assembly) its neighbours broadcast. Two robots with the same knowledge hold
bit-for-bit the same density.

The built density rho of Algorithm 3 line 6 is the placed slots' Gaussians: a slot counts as
built from the moment its part is in an assembler's hands (the part is then "reserved" in the
demanding mass), which is where the paper's ramp of rho ends.

A part placed sooner than T_a after its assembly began (in the physics world a placement
takes as long as it takes) does not cut its slots' ramp short: robots remember when the
assemblies they heard of began, for T_a, and the ramp runs its course.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from trussim.controllers.construction import BuildRules
from trussim.errors import ConfigError
from trussim.models.density import Density


@dataclass(frozen=True, eq=False)
class DensityRate:
    """d phi_t / dt at one instant: a Gaussian mixture of rates (w_k / T_a for the slots
    being brought in) plus the floor's rate. `total` is its integral over Q."""

    weights: np.ndarray
    floor: float
    total: float


@dataclass(frozen=True, eq=False)
class RevealView:
    """The revealed density at one instant, its time derivative, and when the derivative
    next changes (a ramp ends; inf when nothing is being revealed)."""

    density: Density
    rate: DensityRate | None  # None: nothing is being revealed now (phi_t is constant)
    fractions: np.ndarray  # per slot, how much of its Gaussian is revealed (0 to 1)
    key: bytes  # the exact inputs of anything computed from it (memo keys)
    ramp_end: float

    @property
    def total_mass(self) -> float:
        return self.density.total_mass


def remember_starts(starts: dict[int, float], time: float, reveal_time: float,
                    tasks: Mapping[int, float], placed: frozenset[int]) -> dict[int, float]:
    """A robot's memory of when the assemblies it heard of began: `tasks` added, and what
    is placed and began T_a ago or more forgotten (its ramp is over)."""
    starts.update(tasks)
    for k in [k for k, s in starts.items() if k in placed and s + reveal_time <= time]:
        del starts[k]
    return starts


class RevealedDensity:
    """phi_t(t) for one structure: a pure function of what is placed and what is being
    assembled since when. `reveal_time` is T_a (in the physics world the nominal duration of
    a placement; see docs/physics-world.md)."""

    def __init__(self, target: Density, rules: BuildRules, reveal_time: float):
        if target.dim != 2:
            raise ConfigError("construction in order (--order connected) needs ground robots "
                              f"(dim 2), got dim {target.dim}")
        if not (np.isfinite(reveal_time) and reveal_time > 0):
            raise ConfigError(f"the reveal time T_a must be a positive number of seconds, got "
                              f"{reveal_time!r} (construction in order needs --assembly-time > 0)")
        self.target = target
        self.rules = rules
        self.reveal_time = float(reveal_time)
        weights = target.weights
        self._floor_per_mass = target.floor / float(weights.sum()) if weights.sum() else 0.0
        self._n = len(weights)
        self._reach: dict[frozenset[int], np.ndarray] = {}
        self._opens: dict[tuple[frozenset[int], int], np.ndarray] = {}
        self._views: dict[tuple, RevealView] = {}
        self._by_key: dict[bytes, RevealView] = {}

    def reachable(self, placed: frozenset[int]) -> np.ndarray:
        """Mask of the slots placed or placeable given `placed` (`BuildRules.placeable`)."""
        known = self._reach.get(placed)
        if known is None:
            if len(self._reach) > 4096:
                self._reach.clear()
                self._opens.clear()
            known = self.rules.placeable_mask(placed).copy()
            known[list(placed)] = True
            self._reach[placed] = known
        return known

    def opened_by(self, placed: frozenset[int], slot: int) -> np.ndarray:
        """Mask of the slots that placing `slot` makes reachable (Algorithm 3, line 1)."""
        key = (placed, slot)
        known = self._opens.get(key)
        if known is None:
            known = self.reachable(placed | {slot}) & ~self.reachable(placed)
            self._opens[key] = known
        return known

    def view(self, time: float, placed: frozenset[int], tasks: Mapping[int, float]
             ) -> RevealView:
        """The density at `time`, given the placed slots and the assemblies begun (slot:
        when), those being assembled and those placed less than T_a after they began (their
        slots go on being brought in: a part placed sooner than T_a opens no jump)."""
        t_a = self.reveal_time
        live = tuple(sorted((k, s) for k, s in tasks.items()
                            if k not in placed or time < s + t_a))
        asked = (time, placed, live)
        view = self._views.get(asked)
        if view is not None:
            return view
        view = self._view(time, placed, live)
        if len(self._views) > 4096:
            self._views.clear()
        self._views[asked] = view
        return view

    def _view(self, time: float, placed: frozenset[int], live: tuple) -> RevealView:
        # (what the placements whose slots are still coming in open is theirs to bring in)
        settled = placed - {k for k, _ in live} if live else placed
        fractions = self.reachable(settled).astype(float)
        ramps = np.zeros(self._n)
        ramping = []  # (what each assembly still brings in, and when it ends)
        t_a = self.reveal_time
        for slot, start in live:
            opened = self.opened_by(settled, slot)
            progress = min(1.0, max(0.0, (time - start) / t_a))
            fractions = np.where(opened, np.maximum(fractions, progress), fractions)
            if progress < 1.0:
                ramps[opened] = 1.0 / t_a
                ramping.append((opened, start + t_a))
        fractions[list(placed)] = 1.0  # (a placed part's own slot is whole, chains or not)
        whole = fractions >= 1.0
        ramps[whole] = 0.0
        # (an assembly whose slots are all whole already brings nothing in: its end is no
        # change of the density, so that a robot asked at that instant finds the view it
        # has and nothing new)
        ramp_end = min((end for opened, end in ramping if (opened & ~whole).any()),
                       default=np.inf)
        key = fractions.tobytes() + ramps.tobytes() + np.float64(ramp_end).tobytes()
        view = self._by_key.get(key)
        if view is not None:  # (the same density: the same object, for identity tests)
            return view
        target = self.target
        weights = fractions * target.weights
        density = target.with_weights(weights, self._floor_per_mass * float(weights.sum()))
        rate = None
        if ramps.any():
            rate_w = ramps * target.weights
            floor_rate = self._floor_per_mass * float(rate_w.sum())
            rate_density = target.with_weights(rate_w, floor_rate)
            rate = DensityRate(rate_w, floor_rate, rate_density.total_mass)
        view = RevealView(density, rate, fractions, key, ramp_end)
        if len(self._by_key) > 4096:
            self._by_key.clear()
        self._by_key[key] = view
        return view
