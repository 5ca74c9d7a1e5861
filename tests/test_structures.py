"""Target structures: built-ins, the file schema, validation messages and pictures."""

from __future__ import annotations

import copy
import json
import math
import pickle
import re
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.figure import Figure

from trussim.errors import StructureError, TrussimError
from trussim.models import builtins
from trussim.models.truss import (
    CONNECTOR,
    LinkType,
    Truss,
    builtin_names,
    load_structure,
    parse_structure,
    save_structure,
)
from trussim.render.structure_plot import draw_structure

BUILTINS = ("a-bridge", "a-bridge-3d", "a-bridge-corner", "a-bridge-plain", "m-bridge",
            "m-bridge-3d")
PLANAR = ("a-bridge", "m-bridge")
SOLID = ("a-bridge-3d", "m-bridge-3d")


def square() -> dict[str, Any]:
    """A unit square with one diagonal, grounded on its bottom side: the smallest valid truss."""
    return {
        "name": "square",
        "connector": {"weight": 2.0},
        "link_types": {
            "side": {"length": 1.0, "tolerance": 0.005},
            "diagonal": {"length": math.sqrt(2.0), "tolerance": 0.005, "weight": 0.5},
        },
        "nodes": [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
        "grounded": [1, 0],
        "edges": [
            [0, 1, "side"],
            [2, 1, "side"],
            [2, 3, "side"],
            [0, 3, "side"],
            [0, 2, "diagonal"],
        ],
    }


# ---------------------------------------------------------------------------------------------
# built-ins


def test_builtin_names_are_the_generated_ones() -> None:
    assert builtin_names() == BUILTINS
    assert tuple(sorted(builtins.BUILDERS)) == BUILTINS


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_loads_and_is_consistent(name: str) -> None:
    truss = load_structure(name)
    assert truss.name == name
    # (the plain A-bridge, the paper's Sec. III setting, has one link type)
    assert truss.part_types == ((CONNECTOR, "side") if name == "a-bridge-plain" else
                                (CONNECTOR, "diagonal", "side"))
    assert all(u < v for u, v in truss.edges)
    assert len(set(truss.edges)) == len(truss.edges)
    assert truss.degree.min() >= 2
    lengths = truss.edge_lengths
    for length, type_name in zip(lengths, truss.edge_types, strict=True):
        assert length == pytest.approx(truss.link_types[type_name].length, abs=1e-12)
    pitch = truss.link_types["side"].length
    if "diagonal" in truss.link_types:
        assert truss.link_types["diagonal"].length == pytest.approx(pitch * math.sqrt(2.0))
    for link in truss.link_types.values():
        assert link.tolerance == pytest.approx(0.005 * pitch)


@pytest.mark.parametrize("name", PLANAR)
def test_planar_builtins(name: str) -> None:
    truss = load_structure(name)
    assert truss.planar
    assert np.all(truss.nodes[:, 2] == 0.0)
    assert truss.link_types["side"].length == 1.0
    parts = len(truss.nodes) + len(truss.edges)
    assert 150 <= parts <= 250
    # grounded = exactly the nodes on y = 0 (the bottoms of the two feet)
    assert truss.grounded == tuple(np.flatnonzero(truss.nodes[:, 1] == 0.0))
    # roughly 8 cells wide and 6 tall
    assert np.ptp(truss.nodes, axis=0).tolist() == [8.0, 6.0, 0.0]


@pytest.mark.parametrize("name", SOLID)
def test_solid_builtins(name: str) -> None:
    truss = load_structure(name)
    pitch = truss.link_types["side"].length
    assert pitch == 0.5
    assert not truss.planar
    assert 60 <= len(truss.edges) <= 200
    assert truss.nodes[:, 2].min() == 0.0
    assert set(truss.nodes[:, 1]) == {0.0, pitch}
    assert truss.grounded == tuple(np.flatnonzero(truss.nodes[:, 2] == 0.0))
    # both planes hold the same letter, and every node is linked straight across
    front = {tuple(p) for p in truss.nodes[truss.nodes[:, 1] == 0.0][:, [0, 2]]}
    back = {tuple(p) for p in truss.nodes[truss.nodes[:, 1] == pitch][:, [0, 2]]}
    assert front == back
    across = [
        e
        for e, t in zip(truss.edges, truss.edge_types, strict=True)
        if t == "side" and truss.nodes[e[0], 1] != truss.nodes[e[1], 1]
    ]
    assert len(across) == len(front)
    cross_diagonals = [
        e
        for e, t in zip(truss.edges, truss.edge_types, strict=True)
        if t == "diagonal" and truss.nodes[e[0], 1] != truss.nodes[e[1], 1]
    ]
    assert cross_diagonals  # the planes are braced against racking


def _lattice(truss: Truss) -> tuple[set[tuple[int, ...]], float]:
    pitch = truss.link_types["side"].length
    cells = truss.nodes / pitch
    assert np.allclose(cells, np.round(cells), atol=1e-12), "a node is off the lattice"
    return {tuple(int(c) for c in row) for row in np.round(cells)}, pitch


@pytest.mark.parametrize(("a_name", "m_name"), builtins.PAIRS)
def test_a_and_m_share_lattice_and_grounded_nodes(a_name: str, m_name: str) -> None:
    a, m = load_structure(a_name), load_structure(m_name)
    a_points, a_pitch = _lattice(a)
    m_points, m_pitch = _lattice(m)
    assert a_pitch == m_pitch
    assert a.link_types == m.link_types
    # same grid extent: both letters fill the same box
    assert np.array_equal(a.nodes.min(axis=0), m.nodes.min(axis=0))
    assert np.array_equal(a.nodes.max(axis=0), m.nodes.max(axis=0))
    a_ground = {tuple(a.nodes[k]) for k in a.grounded}
    m_ground = {tuple(m.nodes[k]) for k in m.grounded}
    assert a_ground == m_ground
    assert a.grounded == m.grounded
    # the letters differ, but share a good part of the structure
    assert a_points != m_points
    assert len(a_points & m_points) > 0.5 * min(len(a_points), len(m_points))


@pytest.mark.parametrize("name", PLANAR)
def test_planar_cells_have_alternating_diagonals(name: str) -> None:
    truss = load_structure(name)
    cells = []
    for (u, v), t in zip(truss.edges, truss.edge_types, strict=True):
        d = truss.nodes[v] - truss.nodes[u]
        if t == "side":
            assert np.count_nonzero(d) == 1  # sides are axis-aligned
            continue
        lo = np.minimum(truss.nodes[u], truss.nodes[v])
        col, row = int(lo[0]), int(lo[1])
        rising = d[0] * d[1] > 0
        assert rising == ((col + row) % 2 == 0), f"cell {(col, row)} diagonal direction"
        cells.append((col, row))
    assert len(cells) == len(set(cells))
    # every side of every cell is present
    keys = {truss.slots[i].key for i in range(len(truss.nodes), len(truss.slots))}
    index = {(int(x), int(y)): k for k, (x, y, _) in enumerate(truss.nodes)}
    for col, row in cells:
        corners = [(col, row), (col + 1, row), (col + 1, row + 1), (col, row + 1)]
        for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
            u, v = sorted((index[a], index[b]))
            assert f"edge:{u}-{v}" in keys


def test_letters_reject_cells_joined_only_by_corners() -> None:
    letter = builtins.Letter("X", ("#.", ".#"))
    with pytest.raises(ValueError, match="hang by corners"):
        builtins.planar_letter("x", letter)


@pytest.mark.parametrize("name", BUILTINS)
def test_committed_files_equal_the_generator(name: str) -> None:
    committed = (resources.files("trussim.assets") / "structures" / f"{name}.toml").read_text(
        encoding="utf-8"
    )
    assert committed == builtins.generated_toml(name), (
        "run `python -m trussim.models.builtins` to regenerate"
    )
    generated = builtins.generate(name)
    assert load_structure(name).to_dict() == generated.to_dict()


def test_generator_main_writes_every_file(tmp_path: Path) -> None:
    assert builtins.main([str(tmp_path)]) == 0
    for name in BUILTINS:
        text = (tmp_path / f"{name}.toml").read_text(encoding="utf-8")
        assert text == builtins.generated_toml(name)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{n}.toml" for n in BUILTINS)


# ---------------------------------------------------------------------------------------------
# the Truss API


def test_slots_ordering_and_keys() -> None:
    truss = parse_structure(square())
    slots = truss.slots
    assert truss.slots is slots  # cached
    assert [s.key for s in slots] == [
        "node:0",
        "node:1",
        "node:2",
        "node:3",
        "edge:0-1",
        "edge:1-2",
        "edge:2-3",
        "edge:0-3",
        "edge:0-2",
    ]
    assert [s.part_type for s in slots] == [CONNECTOR] * 4 + ["side"] * 4 + ["diagonal"]
    assert slots[1].nodes == (1,)
    assert slots[5].nodes == (1, 2)
    np.testing.assert_array_equal(slots[2].position, [1.0, 1.0, 0.0])
    np.testing.assert_array_equal(slots[8].position, [0.5, 0.5, 0.0])
    for i, slot in enumerate(slots):
        assert truss.slot_index(slot.key) == i
    with pytest.raises(StructureError, match="no slot 'edge:1-0'"):
        truss.slot_index("edge:1-0")
    with pytest.raises(KeyError):
        truss.slot_index("node:9")
    assert slots[0] == slots[0] and hash(slots[0]) == hash(slots[0])


def test_counts_adjacency_and_weights() -> None:
    truss = parse_structure(square())
    assert truss.edges == ((0, 1), (1, 2), (2, 3), (0, 3), (0, 2))  # (2, 1) normalised
    assert truss.grounded == (0, 1)  # sorted
    assert truss.planar
    assert truss.degree.tolist() == [3, 2, 3, 2]
    assert truss.neighbours_of_node(0) == (0, 3, 4)
    assert truss.neighbours_of_node(2) == (1, 2, 4)
    for k in range(4):
        assert len(truss.neighbours_of_node(k)) == truss.degree[k]
    with pytest.raises(StructureError, match="node 4 is out of range"):
        truss.neighbours_of_node(4)
    assert truss.parts_required == {CONNECTOR: 4, "diagonal": 1, "side": 4}
    assert truss.part_types == (CONNECTOR, "diagonal", "side")
    assert truss.connector_weight == 2.0
    assert truss.link_types["diagonal"].weight == 0.5
    assert truss.weight_of("side") == 1.0 and truss.weight_of(CONNECTOR) == 2.0
    np.testing.assert_allclose(truss.edge_lengths, [1, 1, 1, 1, math.sqrt(2)])


def test_declared_but_unused_link_type_counts_zero() -> None:
    data = square()
    data["link_types"]["long"] = {"length": 3.0, "tolerance": 0.01}
    truss = parse_structure(data)
    assert truss.part_types == (CONNECTOR, "diagonal", "long", "side")
    assert truss.parts_required["long"] == 0


def test_truss_is_immutable_and_pickles() -> None:
    truss = load_structure("a-bridge")
    assert not truss.nodes.flags.writeable
    with pytest.raises(ValueError):
        truss.nodes[0, 0] = 5.0
    with pytest.raises(TypeError):
        truss.link_types["side"] = LinkType("side", 2.0, 0.1)  # type: ignore[index]
    with pytest.raises(AttributeError):
        truss.name = "other"  # type: ignore[misc]
    assert not truss.degree.flags.writeable
    assert not truss.slots[0].position.flags.writeable
    for clone in (pickle.loads(pickle.dumps(truss)), copy.deepcopy(truss)):
        assert clone.to_dict() == truss.to_dict()
        assert not clone.nodes.flags.writeable


def test_truss_constructed_directly_is_validated() -> None:
    side = LinkType("side", 1.0, 0.01)
    nodes = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    with pytest.raises(StructureError, match=r"structure 'bad': edge 1 \[1, 2, 'side'\] is 2 m"):
        Truss("bad", nodes, ((0, 1), (1, 2)), ("side", "side"), {"side": side}, (0,))
    ok = Truss("ok", nodes[:2], ((1, 0),), ("side",), {"side": side}, (0,))
    assert ok.edges == ((0, 1),)
    with pytest.raises(StructureError, match="length must be a finite number > 0"):
        LinkType("side", -1.0, 0.1)


# ---------------------------------------------------------------------------------------------
# files


@pytest.mark.parametrize("suffix", [".toml", ".json"])
@pytest.mark.parametrize("name", [*BUILTINS, "square"])
def test_round_trip_through_files(tmp_path: Path, suffix: str, name: str) -> None:
    truss = parse_structure(square()) if name == "square" else load_structure(name)
    path = tmp_path / f"{name}{suffix}"
    save_structure(truss, path)
    again = load_structure(path)
    assert again.to_dict() == truss.to_dict()
    np.testing.assert_array_equal(again.nodes, truss.nodes)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left


def test_round_trip_escapes_names(tmp_path: Path) -> None:
    data = square()
    data["name"] = 'odd "name" \\ with ünïcode\tand tab'
    data["link_types"]["two words"] = data["link_types"].pop("side")
    data["edges"] = [[u, v, "two words" if t == "side" else t] for u, v, t in data["edges"]]
    truss = parse_structure(data)
    path = tmp_path / "odd.toml"
    save_structure(truss, path)
    assert load_structure(path).to_dict() == truss.to_dict()


def test_save_refuses_unknown_suffix(tmp_path: Path) -> None:
    with pytest.raises(StructureError, match=r"unknown suffix '\.yaml'"):
        save_structure(parse_structure(square()), tmp_path / "x.yaml")
    assert not list(tmp_path.iterdir())


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("filename", "text", "match"),
    [
        ("empty.toml", "", "file is empty"),
        ("blank.json", "  \n\n", "file is empty"),
        ("broken.toml", 'name = "x"\nnodes = [[0, 0]]\nedges = = 3\n', r"TOML: .*at line 3"),
        ("broken.json", '{"name": "x",\n "nodes": [,]}', "cannot parse JSON at line 2, column"),
        ("list.json", "[1, 2]", "top level must be a JSON object"),
        ("s.yaml", "name: x", r"unknown suffix '\.yaml'; structure files end in \.toml or \.json"),
        ("nan.toml", None, r"node 2 has a non-finite coordinate"),
        ("inf.json", None, r"node 2 has a non-finite coordinate"),
    ],
)
def test_bad_files(tmp_path: Path, filename: str, text: str | None, match: str) -> None:
    if text is None:  # a valid square with one coordinate made non-finite
        data = square()
        if filename.endswith(".toml"):
            path = tmp_path / filename
            save_structure(parse_structure(data), path)
            path.write_text(path.read_text().replace("[1.0, 1.0, 0.0]", "[nan, 1.0, 0.0]"))
        else:
            data["nodes"][2] = [float("inf"), 1.0]
            path = _write(tmp_path, filename, json.dumps(data))
    else:
        path = _write(tmp_path, filename, text)
    with pytest.raises(StructureError, match=match) as info:
        load_structure(path)
    assert str(path) in str(info.value)


def test_unknown_builtin_or_missing_path(tmp_path: Path) -> None:
    with pytest.raises(StructureError, match="'z-bridge' is not a built-in") as info:
        load_structure("z-bridge")
    message = str(info.value)
    for name in BUILTINS:
        assert name in message
    assert "must exist" in message
    with pytest.raises(StructureError, match="no file exists"):
        load_structure(tmp_path / "nothing.toml")
    with pytest.raises(StructureError, match="is a folder"):
        load_structure(tmp_path)


def test_errors_are_trussim_errors() -> None:
    assert issubclass(StructureError, TrussimError)


def _edit(change: Any) -> dict[str, Any]:
    data = square()
    change(data)
    return data


def _set(key: str, value: Any) -> Any:
    return lambda d: d.__setitem__(key, value)


def _node(k: int, value: Any) -> Any:
    return lambda d: d["nodes"].__setitem__(k, value)


def _add_edge(edge: list[Any]) -> Any:
    return lambda d: d["edges"].append(edge)


def _link(type_name: str, key: str, value: Any) -> Any:
    return lambda d: d["link_types"][type_name].__setitem__(key, value)


BAD_DATA = [
    ("empty", lambda d: d.clear(), "is empty"),
    ("missing key", lambda d: d.pop("edges"), "top level: missing key edges"),
    ("missing keys", lambda d: (d.pop("edges"), d.pop("nodes")), "missing keys nodes, edges"),
    ("unknown key", _set("colour", "red"), r"unknown key 'colour'; valid keys: name, link_types"),
    ("name", _set("name", ""), "name must be a non-empty string"),
    (
        "connector key",
        _set("connector", {"mass": 1}),
        r"connector: unknown key 'mass'; valid.*weight",
    ),
    (
        "connector weight",
        _set("connector", {"weight": 0}),
        "connector weight must be .* > 0, got 0",
    ),
    ("no link types", _set("link_types", {}), "link_types is empty"),
    ("link key", _link("side", "lenght", 1.0), r"link type 'side': unknown key 'lenght'"),
    ("link missing", lambda d: d["link_types"]["side"].pop("tolerance"), "'side': missing key tol"),
    ("negative length", _link("side", "length", -1.0), r"'side': length must be .* > 0, got -1"),
    ("zero tolerance", _link("side", "tolerance", 0), r"'side': tolerance must be .* > 0, got 0"),
    ("negative weight", _link("diagonal", "weight", -2), r"'diagonal': weight must be .*got -2"),
    ("text length", _link("side", "length", "long"), r"'side': length must be a number, got 'lo"),
    ("nan length", _link("side", "length", float("nan")), r"'side': length must be a finite"),
    ("reserved type", lambda d: d["link_types"].__setitem__(CONNECTOR, {}), "is reserved"),
    ("no nodes", _set("nodes", []), "nodes is empty"),
    ("nodes not list", _set("nodes", "abc"), "nodes must be a list"),
    ("node width", _node(1, [1.0, 0.0, 0.0, 0.0]), r"node 1 must be \[x, y\] or \[x, y, z\]"),
    ("node text", _node(1, [1.0, "a"]), r"node 1: coordinate 'a' is not a number"),
    ("node bool", _node(1, [True, 0.0]), r"node 1: coordinate True is not a number"),
    ("node nan", _node(3, [0.0, float("nan")]), r"node 3 has a non-finite coordinate"),
    ("node inf", _node(3, [0.0, 1.0, float("-inf")]), r"node 3 has a non-finite coordinate"),
    ("edge width", _add_edge([1, 3]), r"edge 5 must be \[node u, node v, link type\]"),
    ("edge float", _add_edge([1, 3.0, "diagonal"]), r"edge 5: node 3\.0 is not an integer index"),
    ("edge type text", _add_edge([1, 3, 7]), r"edge 5: link type 7 is not a name; declared: diag"),
    (
        "unknown type",
        _add_edge([1, 3, "strut"]),
        r"edge 5 \[1, 3, 'strut'\]: unknown link type 'strut'; declared: diagonal, side",
    ),
    ("edge range", _add_edge([1, 7, "side"]), r"edge 5 \[1, 7, 'side'\]: node 7 is out of range"),
    ("edge negative", _add_edge([-1, 2, "side"]), r"edge 5 \[-1, 2, 'side'\]: node -1 is out of"),
    ("self edge", _add_edge([2, 2, "side"]), r"edge 5 \[2, 2, 'side'\] joins node 2 to itself"),
    ("duplicate", _add_edge([2, 0, "diagonal"]), r"edge 5 \[2, 0, 'diagonal'\] duplicates edge 4"),
    ("duplicate same", _add_edge([0, 1, "side"]), r"edge 5 \[0, 1, 'side'\] duplicates edge 0"),
    (
        "zero length",
        lambda d: (d["nodes"].append([1.0, 1.0]), d["edges"].append([2, 4, "side"])),
        r"edge 5 \[2, 4, 'side'\] has zero length: nodes 2 and 4 coincide",
    ),
    (
        "coincident nodes",
        lambda d: (d["nodes"].append([1.0, 1.0]), d["edges"].append([3, 4, "side"])),
        "nodes 2 and 4 are at the same position",
    ),
    (
        "too long",
        _node(2, [1.0, 1.1]),
        r"edge 1 \[2, 1, 'side'\] is 1\.1 m long, but 'side' links are 1 m ± 0\.005 m",
    ),
    ("wrong type", _add_edge([1, 3, "side"]), r"edge 5 \[1, 3, 'side'\] is 1\.41421 m long"),
    ("lonely node", lambda d: d["nodes"].append([5.0, 5.0]), "node 4 has no edge"),
    ("no grounded", _set("grounded", []), "grounded is empty; at least one node must be grounded"),
    ("grounded range", _set("grounded", [0, 9]), r"grounded node 9 is out of range \(nodes are 0"),
    ("grounded twice", _set("grounded", [0, 1, 0]), "grounded node 0 is listed twice"),
    ("grounded text", _set("grounded", ["0"]), "grounded node '0' is not an integer index"),
    ("grounded not list", _set("grounded", 0), "grounded must be a list"),
    (
        "disconnected",
        lambda d: (
            d["nodes"].extend([[5.0, 0.0], [6.0, 0.0]]),
            d["edges"].append([4, 5, "side"]),
        ),
        "node 4 is not connected to any grounded node",
    ),
]


@pytest.mark.parametrize(
    ("change", "match"), [c[1:] for c in BAD_DATA], ids=[c[0] for c in BAD_DATA]
)
def test_bad_data_names_the_problem(change: Any, match: str) -> None:
    with pytest.raises(StructureError, match=match) as info:
        parse_structure(_edit(change), source="test-source")
    assert str(info.value).startswith("test-source: ")


def test_bad_data_in_a_file_names_the_file(tmp_path: Path) -> None:
    data = square()
    data["edges"].append([3, 1, "strut"])
    path = _write(tmp_path, "bad.json", json.dumps(data))
    with pytest.raises(StructureError) as info:
        load_structure(path)
    assert re.fullmatch(
        re.escape(f"{path}: edge 5 [3, 1, 'strut']: unknown link type 'strut'; ")
        + "declared: diagonal, side",
        str(info.value),
    )


def test_edges_given_backwards_are_normalised(tmp_path: Path) -> None:
    data = square()
    data["edges"] = [[v, u, t] for u, v, t in data["edges"]]
    truss = parse_structure(data)
    assert all(u < v for u, v in truss.edges)
    assert truss.to_dict()["edges"][0] == [0, 1, "side"]


# ---------------------------------------------------------------------------------------------
# pictures


@pytest.mark.parametrize("name", ["a-bridge", "m-bridge-3d"])
def test_draw_structure_writes_png(tmp_path: Path, name: str) -> None:
    path = tmp_path / f"{name}.png"
    draw_structure(load_structure(name), path, title="a title")
    data = path.read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) > 10_000
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


def test_draw_structure_into_missing_folder_leaves_nothing(tmp_path: Path) -> None:
    target = tmp_path / "missing" / "x.png"
    with pytest.raises(FileNotFoundError, match="does not exist"):
        draw_structure(parse_structure(square()), target)
    assert not list(tmp_path.iterdir())


def test_draw_structure_failure_keeps_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "x.png"
    path.write_bytes(b"old")

    def broken(self: Figure, *args: Any, **kwargs: Any) -> None:
        Path(args[0]).write_bytes(b"partial")
        raise RuntimeError("disk full")

    monkeypatch.setattr(Figure, "savefig", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        draw_structure(parse_structure(square()), path)
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["x.png"]


def test_docs_pictures_exist() -> None:
    docs = Path(__file__).resolve().parent.parent / "docs" / "structures"
    assert docs.is_dir(), "the README's structure pictures are in docs/structures"
    for name in BUILTINS:
        assert (docs / f"{name}.png").stat().st_size > 10_000
