"""Reconfiguration (Sec. IV-C): one structure becomes another.

The two structures are matched slot by slot on the ground (a node by its position, a link by
its two end nodes), and both are laid over one *union* truss whose slots are those of either.
Each union slot is then one of three kinds: kept (in both: never touched), removed (only in
the structure that stands: its part is taken out) or added (only in the new one). A hub both
structures share is kept even where its degree, hence its weight in phi_t, differs: it is no
work.

The density the robots partition by is Eq. 16 per slot,
`phi = sum_k (w2_k - w1_k)_+ N_k + alpha sum_k (w1_k - w2_k)_+ N_k` with the kept slots'
difference set to zero (the positive part of a difference of mixtures is not a mixture; slot
by slot it is), plus a floor of its own, the target's 2 % of the Gaussians' mean density.
"""

from __future__ import annotations

from dataclasses import dataclass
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


@dataclass(frozen=True, eq=False)
class Reconfiguration:
    """`source` (standing) becomes `target` over `union`; per union slot its kind, and its
    weight in each structure's phi_t (0 where the structure has no such slot)."""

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
        """The union slots that stand at the start: the source structure's."""
        return frozenset(k for k, s in enumerate(self.kinds) if s is not SlotKind.ADDED)

    @property
    def goal(self) -> frozenset[int]:
        """The union slots that stand at the end: the target structure's."""
        return frozenset(k for k, s in enumerate(self.kinds) if s is not SlotKind.REMOVED)

    def counts(self) -> dict[str, int]:
        return {kind.value: sum(k is kind for k in self.kinds) for kind in SlotKind}

    def difference_density(self, dim: int = 2, alpha: float = 1.0) -> Density:
        """Eq. 16 slot by slot over the union's site (see the module docstring)."""
        if not (np.isfinite(alpha) and alpha > 0):
            raise ConfigError(f"--alpha must be a positive workload ratio, got {alpha!r}")
        union = self.union
        centres, _ = density_sources(union, dim)
        added = self.mask(SlotKind.ADDED)
        removed = self.mask(SlotKind.REMOVED)
        weights = np.where(added, self.target_weight, 0.0) + alpha * np.where(
            removed, self.source_weight, 0.0)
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
    source_edges = set(edges)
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
    target_edges = {tuple(sorted((int(t_to_u[u]), int(t_to_u[v])))) for u, v in target.edges}
    target_nodes = set(t_to_u.tolist())
    kinds = []
    for slot in union.slots:
        if slot.is_node:
            here_a = slot.nodes[0] < len(source.nodes)
            here_b = slot.nodes[0] in target_nodes
        else:
            here_a = tuple(sorted(slot.nodes)) in source_edges
            here_b = tuple(sorted(slot.nodes)) in target_edges
        kinds.append(SlotKind.KEPT if here_a and here_b else
                     SlotKind.REMOVED if here_a else SlotKind.ADDED)
    return Reconfiguration(source, target, union, tuple(kinds),
                           _weights_on(union, source, np.arange(len(source.nodes))),
                           _weights_on(union, target, t_to_u))


def _weights_on(union: Truss, truss: Truss, to_union: np.ndarray) -> np.ndarray:
    """`truss`'s phi_t weights (Eq. 1) laid on the union's slots (0 where it has none)."""
    _, weights = density_sources(truss, 2)
    index = {}
    for k, slot in enumerate(truss.slots):
        index[tuple(sorted(int(to_union[n]) for n in slot.nodes))] = weights[k]
    return np.array([index.get(tuple(sorted(s.nodes)), 0.0) for s in union.slots])
