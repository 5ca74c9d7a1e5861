"""Target truss structures: connectors at nodes joined by typed links.

A :class:`Truss` is the shape the robots must build. Every node holds one connector (part type
:data:`CONNECTOR`); every edge holds one link whose type fixes its nominal length. Building starts
at the grounded nodes. The part weights are the beta_u of Eq. 1 in Yun & Rus, "Adaptation to Robot
Failures and Shape Change in Decentralized Construction".

File schema
-----------
TOML (``.toml``, read with :mod:`tomllib`) and JSON (``.json``, read with :mod:`json`) share one
schema. In TOML the top-level keys must come before the ``[tables]``, or they would belong to
the last table::

    name = "a-bridge"                             # required, non-empty string
    nodes = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]    # required, x, y, z in metres, z up;
                                                  #   [x, y] rows are allowed (z = 0)
    grounded = [0, 1]                             # required, >= 1 node index; building starts here
    edges = [[0, 1, "side"]]                      # required, [node u, node v, link type name];
                                                  #   u > v is allowed and stored as (v, u)

    [connector]                                   # optional
    weight = 1.0                                  # optional, default 1, > 0

    [link_types.side]                             # required, >= 1 link type
    length = 1.0                                  # required, nominal length, metres, > 0
    tolerance = 0.005                             # required, allowed |length - nominal|, > 0
    weight = 1.0                                  # optional, default 1, > 0

The JSON form is the same data as one object, e.g.
``{"name": "a-bridge", "link_types": {"side": {"length": 1.0, "tolerance": 0.005}}, ...}``.

Every problem raises one :class:`~trussim.errors.StructureError` that names the offending key,
node or edge and, where there is a choice, the valid choices. A structure must also be connected:
every node reachable from a grounded node through edges.

Bounds, checked before any work starts (README "Bad input"): a file is a regular file of at
most ``Limits.file_kb`` KiB, nested at most :data:`MAX_DEPTH` deep; at most ``Limits.nodes``
nodes, ``Limits.edges`` edges and ``Limits.link_types`` link types (raise them with
``--limit``); every coordinate within :data:`COORDINATE_RANGE` metres of the site's origin
(farther out, doubles resolve positions too coarsely for the same structure to give the same
result: at 1e9 m a triangle "completed" with NaN positions); link lengths at most
:data:`MAX_LENGTH`, tolerances below half the length, weights in [1e-6, 1e6]; two nodes at
least a tenth of the shortest link apart; names at most :data:`MAX_NAME` characters, no newline
or other control character but tab.
"""

from __future__ import annotations

import json
import math
import os
import re
import sys
import tempfile
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from trussim.errors import StructureError
from trussim.limits import Limits, make_limits
from trussim.paths import read_regular_file

CONNECTOR = "connector"
"""The part type at every node."""

SUFFIXES = (".toml", ".json")
"""File suffixes :func:`load_structure` and :func:`save_structure` understand."""

_REQUIRED_KEYS = ("name", "link_types", "nodes", "edges", "grounded")
_OPTIONAL_KEYS = ("connector",)
_LINK_KEYS = ("length", "tolerance", "weight")
_CONNECTOR_KEYS = ("weight",)
COORDINATE_RANGE = 1000.0
"""Metres from the site's origin that a node may lie (doubles resolve 1e-13 m there)."""
MAX_LENGTH = 4000.0
"""Longest nominal link length (m): longer than any edge that fits in the coordinate range."""
MIN_WEIGHT, MAX_WEIGHT = 1e-6, 1e6
"""Range of part weights (beta): the density's Gaussians are summed with these as factors."""
MIN_SPACING = 0.1
"""Two nodes must be at least this fraction of the shortest link length apart."""
MAX_DEPTH = 32
"""Deepest nesting of brackets a structure file may have (the schema needs 3)."""
MAX_NAME = 100
"""Longest structure or link type name (characters)."""

_BARE_KEY_CHARS = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-")


class _BadError(Exception):
    """Internal: what is wrong, without saying where the structure came from."""


def _positive(value: float, what: str, most: float = math.inf) -> float:
    """A finite number in (0, most] (lengths, tolerances, weights), or a _BadError naming
    `what`."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise _BadError(f"{what} must be a number, got {_short(value)}")
    try:
        number = float(value)
    except OverflowError:  # a Python int beyond the doubles
        number = math.inf
    if not math.isfinite(number) or number <= 0.0:
        raise _BadError(f"{what} must be a finite number > 0, got {_short(value)}")
    if number > most:
        raise _BadError(f"{what} must be at most {most:g}, got {_short(value)}")
    return number


def _weight(value: float, what: str) -> float:
    number = _positive(value, what, MAX_WEIGHT)
    if number < MIN_WEIGHT:
        raise _BadError(f"{what} must be at least {MIN_WEIGHT:g}, got {_short(value)}")
    return number


def _short(value: object) -> str:
    """repr of a value for a message, cut to 40 characters (a 4000-digit integer is one)."""
    text = repr(value) if not isinstance(value, int) or abs(value) < 10**30 else \
        f"an integer of {len(str(abs(value)))} digits"
    return text if len(text) <= 40 else text[:37] + "..."


def _check_name(name: object, what: str) -> str:
    if not isinstance(name, str) or not name.strip():
        raise _BadError(f"{what} must be a non-empty string, got {_short(name)}")
    if len(name) > MAX_NAME or any((c < " " and c != "\t") or c == "\x7f" for c in name):
        raise _BadError(f"{what} must be at most {MAX_NAME} characters, none a control "
                        f"character but tab, got {_short(name)}")
    return name


def _check_type_name(name: object) -> str:
    _check_name(name, "link type name")
    if name == CONNECTOR:
        raise _BadError(f"link type name {CONNECTOR!r} is reserved for the part at every node")
    return name


@dataclass(frozen=True)
class LinkType:
    """One kind of link: its nominal length decides which edges it fits."""

    name: str
    length: float
    tolerance: float
    weight: float = 1.0

    def __post_init__(self) -> None:
        try:
            _check_type_name(self.name)
            what = f"link type {self.name!r}"
            length = _positive(self.length, f"{what}: length", MAX_LENGTH)
            tolerance = _positive(self.tolerance, f"{what}: tolerance")
            if tolerance >= 0.5 * length:
                raise _BadError(f"{what}: tolerance must be less than half the length "
                                f"({length:g} m), got {_short(self.tolerance)}")
            object.__setattr__(self, "length", length)
            object.__setattr__(self, "tolerance", tolerance)
            object.__setattr__(self, "weight", _weight(self.weight, f"{what}: weight"))
        except _BadError as exc:
            raise StructureError(str(exc)) from None

    def fits(self, length: float) -> bool:
        """Whether an edge of this length can take this link type."""
        return abs(length - self.length) <= self.tolerance


@dataclass(frozen=True)
class Slot:
    """A place in the structure that takes one part: a node (connector) or an edge (link).

    Equality and hashing ignore `position`, which follows from the nodes.
    """

    key: str
    part_type: str
    nodes: tuple[int, ...]
    position: np.ndarray = field(compare=False)

    @property
    def is_node(self) -> bool:
        return len(self.nodes) == 1


def node_key(k: int) -> str:
    """Slot key of node k."""
    return f"node:{k}"


def edge_key(u: int, v: int) -> str:
    """Slot key of the edge between nodes u and v (either order)."""
    a, b = (u, v) if u < v else (v, u)
    return f"edge:{a}-{b}"


class UnknownSlotError(StructureError, KeyError):
    """A slot key that is not in the truss; a KeyError too, as for any failed lookup."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


def _readonly(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False, repr=False)
class Truss:
    """A validated target structure; immutable, compared by identity."""

    name: str
    nodes: np.ndarray
    edges: tuple[tuple[int, int], ...]
    edge_types: tuple[str, ...]
    link_types: Mapping[str, LinkType]
    grounded: tuple[int, ...]
    connector_weight: float = 1.0

    def __post_init__(self) -> None:
        try:
            self._normalise_and_check()
        except _BadError as exc:
            error = StructureError(f"structure {self.name!r}: {exc}")
            error.detail = str(exc)  # type: ignore[attr-defined]
            raise error from None

    def _normalise_and_check(self) -> None:
        """Every field in its canonical form, or one error naming what is wrong."""
        set_ = object.__setattr__
        _check_name(self.name, "name")
        set_(self, "connector_weight", _weight(self.connector_weight, "connector weight"))
        types = self._checked_link_types()
        set_(self, "link_types", MappingProxyType(types))
        nodes = _checked_nodes(self.nodes)
        set_(self, "nodes", _readonly(nodes))
        edge_types = tuple(self.edge_types)
        edges = _checked_edges(tuple(self.edges), edge_types, nodes, types)
        set_(self, "edges", tuple(edges))
        set_(self, "edge_types", tuple(str(t) for t in edge_types))
        n_nodes = len(nodes)
        degree = np.zeros(n_nodes, dtype=np.int64)
        for u, v in edges:
            degree[u] += 1
            degree[v] += 1
        lonely = np.flatnonzero(degree == 0)
        if lonely.size:
            raise _BadError(f"node {lonely[0]} has no edge; every node must hold a link")
        self.__dict__["degree"] = _readonly(degree)  # prime the cached property
        _check_spacing(nodes, min(types[t].length for t in edge_types))
        grounded = _checked_grounded(self.grounded, n_nodes)
        set_(self, "grounded", tuple(sorted(grounded)))
        self._check_grounded_reach(grounded)

    def _checked_link_types(self) -> dict[str, LinkType]:
        types: dict[str, LinkType] = {}
        for key, link in dict(self.link_types).items():
            if not isinstance(link, LinkType):
                raise _BadError(f"link type {key!r} must be a LinkType, got {link!r}")
            if key != link.name:
                raise _BadError(f"link type under key {key!r} is named {link.name!r}")
            types[key] = link
        if not types:
            raise _BadError("link_types is empty; declare at least one link type")
        return types

    def _check_grounded_reach(self, grounded: list[int]) -> None:
        """Every node joined to a grounded node through edges."""
        edges = self.edges
        reached = np.zeros(len(self.nodes), dtype=bool)
        stack = list(grounded)
        reached[stack] = True
        adjacency = self._adjacency
        while stack:
            k = stack.pop()
            for e in adjacency[k]:
                u, v = edges[e]
                other = v if u == k else u
                if not reached[other]:
                    reached[other] = True
                    stack.append(other)
        if not reached.all():
            k = int(np.flatnonzero(~reached)[0])
            raise _BadError(f"node {k} is not connected to any grounded node")

    def __repr__(self) -> str:
        return (
            f"Truss({self.name!r}, {len(self.nodes)} nodes, {len(self.edges)} edges, "
            f"grounded={list(self.grounded)})"
        )

    def __reduce__(self) -> tuple[Any, ...]:
        # MappingProxyType does not pickle; rebuild from plain values (this also re-validates).
        return (
            Truss,
            (
                self.name,
                np.array(self.nodes),
                self.edges,
                self.edge_types,
                dict(self.link_types),
                self.grounded,
                self.connector_weight,
            ),
        )

    @property
    def part_types(self) -> tuple[str, ...]:
        """Connector first, then every declared link type in name order."""
        return (CONNECTOR, *sorted(self.link_types))

    @property
    def planar(self) -> bool:
        """Whether all nodes share one z (the structure lies in an x-y plane)."""
        z = self.nodes[:, 2]
        return bool(np.all(np.abs(z - z[0]) <= 1e-9))

    @cached_property
    def degree(self) -> np.ndarray:
        """Number of edges at each node."""
        degree = np.zeros(len(self.nodes), dtype=np.int64)
        for u, v in self.edges:
            degree[u] += 1
            degree[v] += 1
        return _readonly(degree)

    @cached_property
    def _adjacency(self) -> tuple[tuple[int, ...], ...]:
        touching: list[list[int]] = [[] for _ in range(len(self.nodes))]
        for e, (u, v) in enumerate(self.edges):
            touching[u].append(e)
            touching[v].append(e)
        return tuple(tuple(t) for t in touching)

    def neighbours_of_node(self, k: int) -> tuple[int, ...]:
        """Indices of the edges touching node k, ascending."""
        last = len(self.nodes) - 1
        if not 0 <= k <= last:
            raise StructureError(f"structure {self.name!r}: node {k} is out of range (0..{last})")
        return self._adjacency[k]

    @cached_property
    def edge_lengths(self) -> np.ndarray:
        """Length of every edge, metres, in edge order."""
        edges = np.array(self.edges, dtype=np.int64).reshape(-1, 2)
        lengths = np.linalg.norm(self.nodes[edges[:, 1]] - self.nodes[edges[:, 0]], axis=1)
        return _readonly(lengths)

    @cached_property
    def slots(self) -> tuple[Slot, ...]:
        """Every node slot in node order, then every edge slot in edge order."""
        node_slots = [
            Slot(node_key(k), CONNECTOR, (k,), _readonly(self.nodes[k].copy()))
            for k in range(len(self.nodes))
        ]
        edge_slots = [
            Slot(edge_key(u, v), t, (u, v), _readonly((self.nodes[u] + self.nodes[v]) / 2.0))
            for (u, v), t in zip(self.edges, self.edge_types, strict=True)
        ]
        return (*node_slots, *edge_slots)

    @cached_property
    def _slot_indices(self) -> Mapping[str, int]:
        return MappingProxyType({slot.key: i for i, slot in enumerate(self.slots)})

    def slot_index(self, key: str) -> int:
        """Position of the slot with this key in :attr:`slots`."""
        try:
            return self._slot_indices[key]
        except KeyError:
            raise UnknownSlotError(
                f"structure {self.name!r} has no slot {key!r}; keys look like 'node:K' or "
                f"'edge:U-V' with U < V (nodes are 0..{len(self.nodes) - 1})"
            ) from None

    @property
    def parts_required(self) -> dict[str, int]:
        """How many parts of each type the finished structure holds (0 for unused types)."""
        counts = dict.fromkeys(self.part_types, 0)
        counts[CONNECTOR] = len(self.nodes)
        for t in self.edge_types:
            counts[t] += 1
        return counts

    def weight_of(self, part_type: str) -> float:
        """beta of a part type in Eq. 1."""
        if part_type == CONNECTOR:
            return self.connector_weight
        try:
            return self.link_types[part_type].weight
        except KeyError:
            raise StructureError(
                f"structure {self.name!r}: unknown part type {part_type!r}; "
                f"part types: {', '.join(self.part_types)}"
            ) from None

    def to_dict(self) -> dict[str, Any]:
        """Plain data in the file schema; :func:`parse_structure` reads it back."""
        return {
            "name": self.name,
            "connector": {"weight": self.connector_weight},
            "link_types": {
                name: {"length": lt.length, "tolerance": lt.tolerance, "weight": lt.weight}
                for name, lt in sorted(self.link_types.items())
            },
            "nodes": [[float(x) for x in row] for row in self.nodes],
            "grounded": list(self.grounded),
            "edges": [[u, v, t] for (u, v), t in zip(self.edges, self.edge_types, strict=True)],
        }


def _far_message(k: int, coords: list[float]) -> str:
    return (f"node {k} at {[float(f'{c:.6g}') for c in coords]} is farther than "
            f"{COORDINATE_RANGE:g} m from the site's origin; give coordinates relative to the "
            "site (doubles resolve far-away positions too coarsely)")


def _check_spacing(nodes: np.ndarray, shortest: float) -> None:
    """No two nodes closer than MIN_SPACING x the shortest link: nodes 1 um apart are the
    same node given twice, not two places to put a connector."""
    from scipy.spatial import cKDTree

    gap = MIN_SPACING * shortest
    pairs = cKDTree(nodes).query_pairs(gap, output_type="ndarray")
    if len(pairs):
        a, b = sorted(int(i) for i in pairs[np.lexsort(pairs.T[::-1])][0])
        d = float(np.linalg.norm(nodes[a] - nodes[b]))
        if d <= 1e-9:
            raise _BadError(f"nodes {a} and {b} are at the same position")
        raise _BadError(f"nodes {a} and {b} are {d:.3g} m apart, closer than {MIN_SPACING:g} x "
                        f"the shortest link ({shortest:g} m); one node given twice?")


def _index(value: object, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise _BadError(f"{what} {_short(value)} is not an integer index")
    return int(value)


def _number(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise _BadError(f"{what} {_short(value)} is not a number")
    try:
        return float(value)
    except OverflowError:
        raise _BadError(f"{what} {_short(value)} is not a finite number") from None


def _check_keys(
    table: object, what: str, required: Sequence[str], optional: Sequence[str]
) -> Mapping:
    if not isinstance(table, Mapping):
        raise _BadError(f"{what} must be a table, got {type(table).__name__}")
    unknown = [k for k in table if k not in required and k not in optional]
    if unknown:
        valid = ", ".join([*required, *optional])
        raise _BadError(f"{what}: unknown key {unknown[0]!r}; valid keys: {valid}")
    missing = [k for k in required if k not in table]
    if missing:
        plural = "s" if len(missing) > 1 else ""
        raise _BadError(f"{what}: missing key{plural} {', '.join(missing)}")
    return table


def _list(value: object, what: str) -> list:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
        raise _BadError(f"{what} must be a list, got {type(value).__name__}")
    return list(value)


def _check_count(items: Sequence | Mapping, what: str, key: str, limits: Limits) -> None:
    limit = getattr(limits, key)
    if len(items) > limit:
        raise _BadError(f"{len(items)} {what}, more than the limit of {limit}; raise it with "
                        f"--limit {key}=N (Python: limits={{'{key}': N}})")


def _parse(data: object, limits: Limits) -> Truss:
    if isinstance(data, Mapping) and not data:
        raise _BadError("is empty")
    top = _check_keys(data, "top level", _REQUIRED_KEYS, _OPTIONAL_KEYS)
    name = _check_name(top["name"], "name")

    connector = _check_keys(top.get("connector", {}), "connector", (), _CONNECTOR_KEYS)
    connector_weight = _weight(connector.get("weight", 1.0), "connector weight")

    tables = top["link_types"]
    if not isinstance(tables, Mapping):
        raise _BadError(f"link_types must be a table, got {type(tables).__name__}")
    if not tables:
        raise _BadError("link_types is empty; declare at least one link type")
    _check_count(tables, "link types", "link_types", limits)
    link_types: dict[str, LinkType] = {}
    for type_name, spec in tables.items():
        _check_type_name(type_name)
        what = f"link type {type_name!r}"
        spec = _check_keys(spec, what, ("length", "tolerance"), ("weight",))
        link_types[type_name] = LinkType(
            type_name,
            _positive(spec["length"], f"{what}: length", MAX_LENGTH),
            _positive(spec["tolerance"], f"{what}: tolerance"),
            _weight(spec.get("weight", 1.0), f"{what}: weight"),
        )

    rows = _list(top["nodes"], "nodes")
    if not rows:
        raise _BadError("nodes is empty")
    _check_count(rows, "nodes", "nodes", limits)
    nodes = np.zeros((len(rows), 3))
    for k, row in enumerate(rows):
        row = _list(row, f"node {k}")
        if len(row) not in (2, 3):
            raise _BadError(f"node {k} must be [x, y] or [x, y, z], got {len(row)} values")
        coords = [_number(x, f"node {k}: coordinate") for x in row]
        if not all(math.isfinite(c) for c in coords):
            raise _BadError(f"node {k} has a non-finite coordinate {coords}")
        if any(abs(c) > COORDINATE_RANGE for c in coords):
            raise _BadError(_far_message(k, coords))
        nodes[k, : len(coords)] = coords

    edges: list[tuple[int, int]] = []
    edge_types: list[str] = []
    edge_rows = _list(top["edges"], "edges")
    _check_count(edge_rows, "edges", "edges", limits)
    for i, row in enumerate(edge_rows):
        row = _list(row, f"edge {i}")
        if len(row) != 3:
            raise _BadError(f"edge {i} must be [node u, node v, link type], got {row!r}")
        u = _index(row[0], f"edge {i}: node")
        v = _index(row[1], f"edge {i}: node")
        if not isinstance(row[2], str):
            raise _BadError(
                f"edge {i}: link type {_short(row[2])} is not a name; declared: "
                f"{', '.join(sorted(link_types))}"
            )
        edges.append((u, v))
        edge_types.append(row[2])

    grounded_rows = _list(top["grounded"], "grounded")
    _check_count(grounded_rows, "grounded nodes", "nodes", limits)
    grounded = [_index(g, "grounded node") for g in grounded_rows]
    return Truss(
        name, nodes, tuple(edges), tuple(edge_types), link_types, tuple(grounded), connector_weight
    )


def check_truss_limits(truss: Truss, limits: Limits | Mapping[str, int] | None = None) -> None:
    """Hold a Truss made in Python to the same count limits as a file."""
    limits = make_limits(limits)
    for key, items in (("nodes", truss.nodes), ("edges", truss.edges),
                       ("link_types", truss.link_types)):
        try:
            _check_count(items, key.replace("_", " "), key, limits)
        except _BadError as exc:
            raise StructureError(f"structure {truss.name!r}: {exc}") from None


def parse_structure(data: Mapping, source: str = "<data>",
                    limits: Limits | Mapping[str, int] | None = None) -> Truss:
    """Validate data in the file schema and build its Truss; `source` prefixes every error."""
    try:
        return _parse(data, make_limits(limits))
    except _BadError as exc:
        raise StructureError(f"{source}: {exc}") from None
    except StructureError as exc:
        raise StructureError(f"{source}: {getattr(exc, 'detail', exc)}") from None


def _structures_dir() -> Any:
    return resources.files("trussim.assets") / "structures"


def builtin_names() -> tuple[str, ...]:
    """Names of the structures shipped in trussim.assets/structures, sorted."""
    folder = _structures_dir()
    if not folder.is_dir():
        return ()
    return tuple(
        sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))
    )


_TOKENS = {
    ".json": re.compile(r'"(?:[^"\\]|\\.)*"|[\[\]{}]'),
    ".toml": re.compile(r'"""[\s\S]*?"""|\'\'\'[\s\S]*?\'\'\'|"(?:[^"\\\n]|\\.)*"|'
                        r"'[^'\n]*'|#[^\n]*|[\[\]{}]"),
}


def _check_depth(text: str, suffix: str, source: str) -> None:
    """Refuse nesting deeper than MAX_DEPTH before parsing: both parsers recurse per level,
    and 100 000 levels end in a RecursionError (strings and comments are skipped)."""
    depth = 0
    for match in _TOKENS[suffix].finditer(text):
        token = match.group()
        if token in "[{":
            depth += 1
            if depth > MAX_DEPTH:
                line = text.count("\n", 0, match.start()) + 1
                raise StructureError(f"{source}: nested more than {MAX_DEPTH} deep at line "
                                     f"{line} (the schema needs 3)")
        elif token in "]}":
            depth -= 1


def _decode(raw: bytes, suffix: str, source: str) -> Mapping:
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise StructureError(f"{source}: not UTF-8 text (byte {exc.start})") from None
    if not text.strip():
        raise StructureError(f"{source}: file is empty")
    _check_depth(text, suffix, source)
    try:
        data = tomllib.loads(text) if suffix == ".toml" else json.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StructureError(f"{source}: cannot parse TOML: {exc}") from None
    except json.JSONDecodeError as exc:
        raise StructureError(
            f"{source}: cannot parse JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}"
        ) from None
    except ValueError as exc:  # an integer of more digits than Python converts
        why = (f"an integer of more than {sys.get_int_max_str_digits()} digits"
               if "digits" in str(exc) else str(exc)[:200])
        raise StructureError(f"{source}: cannot parse {suffix[1:].upper()}: {why}") from None
    except RecursionError:  # the depth check should make this unreachable
        raise StructureError(f"{source}: nested too deeply") from None
    if not isinstance(data, dict):
        raise StructureError(
            f"{source}: top level must be a JSON object, got {type(data).__name__}"
        )
    return data


def load_structure(spec: str | os.PathLike[str],
                   limits: Limits | Mapping[str, int] | None = None) -> Truss:
    """Load a built-in structure by name, or a .toml/.json structure file by path, within
    `limits` (file size, nodes, edges, link types; see :class:`trussim.limits.Limits`)."""
    limits = make_limits(limits)
    if isinstance(spec, bytes) or not isinstance(spec, (str, os.PathLike)):
        raise StructureError(f"structure must be a built-in name, a path to a .toml or .json "
                             f"file, or a Truss, got {type(spec).__name__} {_short(spec)}")
    names = builtin_names()
    if isinstance(spec, str) and spec in names:
        raw = (_structures_dir() / f"{spec}.toml").read_bytes()
        return parse_structure(_decode(raw, ".toml", f"built-in {spec!r}"),
                               f"built-in {spec!r}", limits)
    text = os.fspath(spec)
    if not isinstance(text, str) or not text.strip() or "\x00" in text:
        raise StructureError(f"structure {_short(text)}: not a built-in name or a file path "
                             f"(built-ins: {', '.join(names) or 'none'})")
    path = Path(text)
    source = str(path)
    if not os.path.exists(path):
        raise StructureError(
            f"{str(spec)!r} is not a built-in structure (built-ins: {', '.join(names) or 'none'}) "
            f"and no file exists at that path; a path to a .toml or .json file must exist"
        )
    if path.is_dir():
        raise StructureError(f"{source}: is a folder, not a .toml or .json structure file")
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise StructureError(
            f"{source}: unknown suffix {path.suffix!r}; structure files end in .toml or .json"
        )
    raw = read_regular_file(path, limits.file_kb * 1024, source, StructureError,
                            f"; raise it with --limit file_kb=N (now {limits.file_kb})")
    return parse_structure(_decode(raw, suffix, source), source, limits)


def _toml_string(text: str) -> str:
    out = ['"']
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _toml_key(key: str) -> str:
    return key if key and set(key) <= _BARE_KEY_CHARS else _toml_string(key)


def _toml_float(x: float) -> str:
    text = repr(float(x))
    return text if any(c in text for c in ".en") else text + ".0"


def structure_toml(truss: Truss, comment: str | None = None) -> str:
    """The TOML text of a structure (written by hand: tomllib only reads)."""
    data = truss.to_dict()
    lines = [f"# {line}".rstrip() for line in comment.splitlines()] if comment else []
    lines.append(f"name = {_toml_string(data['name'])}")
    lines.append("nodes = [")
    lines.extend(f"    [{', '.join(_toml_float(x) for x in row)}]," for row in data["nodes"])
    lines.append("]")
    lines.append(f"grounded = [{', '.join(str(g) for g in data['grounded'])}]")
    lines.append("edges = [")
    lines.extend(f"    [{u}, {v}, {_toml_string(t)}]," for u, v, t in data["edges"])
    lines.append("]")
    lines.append("")
    lines.append("[connector]")
    lines.append(f"weight = {_toml_float(data['connector']['weight'])}")
    for name, spec in data["link_types"].items():
        lines.append("")
        lines.append(f"[link_types.{_toml_key(name)}]")
        lines.extend(f"{key} = {_toml_float(spec[key])}" for key in _LINK_KEYS)
    return "\n".join(lines) + "\n"


def structure_json(truss: Truss) -> str:
    """The JSON text of a structure."""
    return json.dumps(truss.to_dict(), indent=1) + "\n"


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write via a temporary file in the same folder, so a failure leaves the old file or none."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_structure(truss: Truss, path: str | os.PathLike[str]) -> None:
    """Write a structure as .toml or .json, chosen by the path's suffix."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".toml":
        text = structure_toml(truss)
    elif suffix == ".json":
        text = structure_json(truss)
    else:
        raise StructureError(
            f"{path}: unknown suffix {path.suffix!r}; structure files end in .toml or .json"
        )
    write_text_atomic(path, text)


def _checked_nodes(raw) -> np.ndarray:
    try:
        nodes = np.array(raw, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise _BadError(f"nodes must be numbers ({exc})") from None
    if nodes.ndim != 2 or nodes.shape[1] != 3 or nodes.shape[0] == 0:
        raise _BadError(f"nodes must be a non-empty (K, 3) array, got shape {nodes.shape}")
    bad = np.flatnonzero(~np.isfinite(nodes).all(axis=1))
    if bad.size:
        raise _BadError(f"node {bad[0]} has a non-finite coordinate {nodes[bad[0]].tolist()}")
    far = np.flatnonzero((np.abs(nodes) > COORDINATE_RANGE).any(axis=1))
    if far.size:
        raise _BadError(_far_message(int(far[0]), nodes[far[0]].tolist()))
    return nodes


def _checked_edges(raw_edges: tuple, edge_types: tuple, nodes: np.ndarray,
                   types: dict[str, LinkType]) -> list[tuple[int, int]]:
    """Edges as sorted node pairs, each checked: its nodes, its type, its length."""
    n_nodes = len(nodes)
    if len(edge_types) != len(raw_edges):
        raise _BadError(f"{len(raw_edges)} edges but {len(edge_types)} edge types")
    edges: list[tuple[int, int]] = []
    seen: dict[tuple[int, int], int] = {}
    for i, (edge, type_name) in enumerate(zip(raw_edges, edge_types, strict=True)):
        if len(edge) != 2:
            raise _BadError(f"edge {i} must be a node pair (u, v), got {edge!r}")
        u, v = (_index(x, f"edge {i}: node") for x in edge)
        label = f"edge {i} [{u}, {v}, {type_name!r}]"
        for end in (u, v):
            if not 0 <= end < n_nodes:
                raise _BadError(
                    f"{label}: node {end} is out of range (nodes are 0..{n_nodes - 1})"
                )
        if u == v:
            raise _BadError(f"{label} joins node {u} to itself")
        if type_name not in types:
            declared = ", ".join(sorted(types))
            raise _BadError(f"{label}: unknown link type {type_name!r}; declared: {declared}")
        pair = (u, v) if u < v else (v, u)
        if pair in seen:
            raise _BadError(
                f"{label} duplicates edge {seen[pair]} (nodes {pair[0]} and {pair[1]})"
            )
        seen[pair] = i
        length = float(np.linalg.norm(nodes[u] - nodes[v]))
        if length == 0.0:
            raise _BadError(f"{label} has zero length: nodes {u} and {v} coincide")
        link = types[type_name]
        if not link.fits(length):
            raise _BadError(
                f"{label} is {length:.6g} m long, but {type_name!r} links are "
                f"{link.length:.6g} m ± {link.tolerance:.6g} m"
            )
        edges.append(pair)
    return edges


def _checked_grounded(raw, n_nodes: int) -> list[int]:
    grounded = [_index(g, "grounded node") for g in raw]
    if not grounded:
        raise _BadError("grounded is empty; at least one node must be grounded")
    for g in grounded:
        if not 0 <= g < n_nodes:
            raise _BadError(f"grounded node {g} is out of range (nodes are 0..{n_nodes - 1})")
    if len(set(grounded)) != len(grounded):
        twice = next(g for g in grounded if grounded.count(g) > 1)
        raise _BadError(f"grounded node {twice} is listed twice")
    return grounded
