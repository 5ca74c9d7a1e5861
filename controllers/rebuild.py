"""What robots know of a reconfiguration (Sec. IV-C, Algorithms 4-6): the difference density
and, from the work they know done, where parts are still to come out and to go in.

The robots partition by the difference density (Eq. 16, slot by slot:
`models.reconfig.Reconfiguration.difference_density`). A delivering robot looks for a part
to carry at `t ~ (phi_t1 - phi_t2)_+` and takes it to `t ~ (phi_t2 - phi_t1)_+`
(Algorithm 6): here each of the two restricted to the slots it does not know done (a part
already taken out is no source, a slot already filled no target), and the target to the
slots its part's type fits, since the part is in its hands.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from trussim.models.density import Density


@dataclass(frozen=True, eq=False)
class RebuildPlan:
    """The difference density over the union's slots, and which slots are added (to fill)
    and removed (to empty)."""

    density: Density
    added: np.ndarray  # bool per slot
    removed: np.ndarray  # bool per slot
    type_of: tuple[str, ...]  # part type per slot
    _memo: dict = field(default_factory=dict, repr=False)

    def _left(self, mask: np.ndarray, done: frozenset[int]) -> np.ndarray:
        left = mask.copy()
        left[list(done)] = False
        return left

    def sources(self, done: frozenset[int]) -> np.ndarray:
        """Mask of the slots whose part is still to come out."""
        return self._left(self.removed, done)

    def targets(self, done: frozenset[int], part_type: str | None = None) -> np.ndarray:
        """Mask of the slots still to fill (of one part type, if given)."""
        left = self._left(self.added, done)
        if part_type is not None:
            left &= np.array([t == part_type for t in self.type_of])
        return left

    def sample(self, mask: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
        """t ~ the difference density's Gaussians of the slots in `mask` (None: no slot)."""
        if not mask.any():
            return None
        key = mask.tobytes()
        part = self._memo.get(key)
        if part is None:
            d = self.density
            part = Density(d.centres, np.where(mask, d.weights, 0.0), d.sigma, 0.0, d.site)
            if len(self._memo) > 1024:
                self._memo.clear()
            self._memo[key] = part
        return part.sample(rng)
