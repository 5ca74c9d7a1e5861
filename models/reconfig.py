"""Reconfiguration (Sec. IV-C): one structure becomes another.

The two structures are matched slot by slot on the ground (a node by its position, a link by
its two end nodes), and both are laid over one *union* truss whose slots are those of either.
Each union slot is then one of four kinds: kept (it stands and the new structure has it: never
touched), removed (it stands and the new structure has no such slot: its part is taken out),
added (the new structure's, not standing) or unused (neither standing nor wanted). A hub both
structures share is kept even where its degree, hence its weight in phi_t, differs: it is no
work. What stands is the whole old structure (`--from`), or, when the target changes during a
build (`--switch-at`), what has been placed by then (`Reconfiguration.at`).

The density the robots partition by is Eq. 16 per slot,
`phi = sum_k (w2_k - w1_k)_+ N_k + alpha sum_k (w1_k - w2_k)_+ N_k` with the kept slots'
difference set to zero (the positive part of a difference of mixtures is not a mixture; slot
by slot it is), plus a floor of its own, the target's 2 % of the Gaussians' mean density.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import Enum

import numpy as np
from scipy.spatial import cKDTree

from trussim.errors import ConfigError
from trussim.models.density import (
    FLOOR_FRACTION,
    MARGIN_PER_LINK,
    SIGMA_PER_LINK,
    Density,
    density_sources,
    site_for,
)
from trussim.models.truss import Truss

#: m: two nodes closer than this are the same node of the site
NODE_MATCH = 1e-6


class SlotKind(Enum):
    """What a reconfiguration does with one slot of the union truss."""

    KEPT = "kept"
    REMOVED = "removed"
    ADDED = "added"
    UNUSED = "unused"  # a slot of the old structure never built, not in the new one


@dataclass(frozen=True, eq=False)
class Reconfiguration:
    """What stands of `source` becomes `target` over `union`; per union slot its kind, and
    its weight in each structure's phi_t (0 where the structure has no such slot)."""

    source: Truss
    target: Truss
    union: Truss
    kinds: tuple[SlotKind, ...]
    source_weight: np.ndarray
    target_weight: np.ndarray

    def mask(self, kind: SlotKind) -> np.ndarray:
        return np.array([k is kind for k in self.kinds], dtype=bool)

    @property
    def start(self) -> frozenset[int]:
        """The union slots that stand at the start."""
        return frozenset(k for k, s in enumerate(self.kinds)
                         if s in (SlotKind.KEPT, SlotKind.REMOVED))

    @property
    def goal(self) -> frozenset[int]:
        """The union slots that stand at the end: the target structure's."""
        return frozenset(k for k, s in enumerate(self.kinds)
                         if s in (SlotKind.KEPT, SlotKind.ADDED))

    @property
    def source_slots(self) -> frozenset[int]:
        """The union slots of the old structure (standing or not)."""
        return frozenset(np.flatnonzero(self.source_weight > 0).tolist())

    def counts(self) -> dict[str, int]:
        return {kind.value: sum(k is kind for k in self.kinds) for kind in SlotKind
                if kind is not SlotKind.UNUSED or SlotKind.UNUSED in self.kinds}

    def at(self, standing: frozenset[int]) -> Reconfiguration:
        """The same two structures with only `standing` built (the target given during a
        build: the robots carry on from what stands)."""
        return replace(self, kinds=_kinds(len(self.kinds), frozenset(standing),
                                          self.goal_slots))

    @property
    def goal_slots(self) -> frozenset[int]:
        return frozenset(np.flatnonzero(self.target_weight > 0).tolist())

    def source_density(self, dim: int = 2) -> Density:
        """The old structure's phi_t (Eq. 1) over the union's slots and site: what a build
        that will be given a new target partitions by until then."""
        return self._density(dim, self.source_weight)

    def difference_density(self, dim: int = 2, alpha: float = 1.0) -> Density:
        """Eq. 16 slot by slot over the union's site (see the module docstring)."""
        if not (np.isfinite(alpha) and alpha > 0):
            raise ConfigError(f"--alpha must be a positive workload ratio, got {alpha!r}")
        added = self.mask(SlotKind.ADDED)
        removed = self.mask(SlotKind.REMOVED)
        weights = np.where(added, self.target_weight, 0.0) + alpha * np.where(
            removed, self.source_weight, 0.0)
        return self._density(dim, weights)

    def _density(self, dim: int, weights: np.ndarray) -> Density:
        union = self.union
        centres, _ = density_sources(union, dim)
        lengths = [lt.length for lt in union.link_types.values()]
        site = site_for(union.nodes[:, :dim], MARGIN_PER_LINK * max(lengths))
        floor = FLOOR_FRACTION * weights.sum() / site.volume
        return Density(centres, weights, SIGMA_PER_LINK * min(lengths), float(floor), site)


def _node_map(source: Truss, target: Truss) -> np.ndarray:
    """For each target node, the source node at the same place, or -1."""
    tree = cKDTree(source.nodes)
    dist, idx = tree.query(target.nodes, distance_upper_bound=NODE_MATCH)
    return np.where(np.isfinite(dist), idx, -1).astype(int)


def _check_sites(source: Truss, target: Truss, node_map: np.ndarray) -> None:
    """Refuse structures that do not stand on one site with a grounded node in common."""
    lo_a, hi_a = source.nodes.min(axis=0), source.nodes.max(axis=0)
    lo_b, hi_b = target.nodes.min(axis=0), target.nodes.max(axis=0)
    if np.any(hi_a[:2] < lo_b[:2]) or np.any(hi_b[:2] < lo_a[:2]):
        raise ConfigError(f"--to {target.name!r} stands on another site than --from "
                          f"{source.name!r} (their footprints do not overlap): a "
                          "reconfiguration rebuilds a structure where it stands")
    grounded_a = set(source.grounded)
    shared = [k for k in target.grounded if node_map[k] in grounded_a]
    if not shared:
        raise ConfigError(f"--to {target.name!r} has no grounded node in common with --from "
                          f"{source.name!r}: the structure would have to leave the ground")


def _union_link_types(source: Truss, target: Truss) -> dict:
    types = dict(source.link_types)
    for name, lt in target.link_types.items():
        if name in types and types[name] != lt:
            raise ConfigError(f"link type {name!r} differs between --from {source.name!r} and "
                              f"--to {target.name!r} ({types[name]} against {lt}): parts of "
                              "one name must be the same parts")
        types[name] = lt
    return types


def reconfiguration(source: Truss, target: Truss) -> Reconfiguration:
    """Match `target` to `source` on the site and lay both over one union truss."""
    node_map = _node_map(source, target)
    _check_sites(source, target, node_map)
    types = _union_link_types(source, target)
    nodes = [row for row in source.nodes]
    t_to_u = np.empty(len(target.nodes), dtype=int)
    for k, m in enumerate(node_map):
        if m >= 0:
            t_to_u[k] = m
        else:
            t_to_u[k] = len(nodes)
            nodes.append(target.nodes[k])
    edges = {tuple(sorted(e)): t for e, t in zip(source.edges, source.edge_types, strict=True)}
    for (u, v), t in zip(target.edges, target.edge_types, strict=True):
        key = tuple(sorted((int(t_to_u[u]), int(t_to_u[v]))))
        if key in edges and edges[key] != t:
            raise ConfigError(f"the edge between nodes {key[0]} and {key[1]} is a {edges[key]} "
                              f"in {source.name!r} and a {t} in {target.name!r}: a slot that "
                              "changes its part type is not supported")
        edges[key] = t
    grounded = sorted(set(source.grounded) | {int(t_to_u[k]) for k in target.grounded})
    union = Truss(f"{source.name}-to-{target.name}"[:100], np.array(nodes), tuple(edges),
                  tuple(edges.values()), types, tuple(grounded), source.connector_weight)
    source_weight = _weights_on(union, source, np.arange(len(source.nodes)))
    target_weight = _weights_on(union, target, t_to_u)
    kinds = _kinds(len(union.slots), frozenset(np.flatnonzero(source_weight > 0).tolist()),
                   frozenset(np.flatnonzero(target_weight > 0).tolist()))
    return Reconfiguration(source, target, union, kinds, source_weight, target_weight)


def _kinds(n: int, standing: frozenset[int], goal: frozenset[int]) -> tuple[SlotKind, ...]:
    return tuple(SlotKind.KEPT if k in standing and k in goal else
                 SlotKind.REMOVED if k in standing else
                 SlotKind.ADDED if k in goal else SlotKind.UNUSED for k in range(n))


def _weights_on(union: Truss, truss: Truss, to_union: np.ndarray) -> np.ndarray:
    """`truss`'s phi_t weights (Eq. 1) laid on the union's slots (0 where it has none)."""
    _, weights = density_sources(truss, 2)
    index = {}
    for k, slot in enumerate(truss.slots):
        index[tuple(sorted(int(to_union[n]) for n in slot.nodes))] = weights[k]
    return np.array([index.get(tuple(sorted(s.nodes)), 0.0) for s in union.slots])
