"""The bad inputs trussim is tried with: one list for the tests (tests/test_bad_input.py) and
for the README table (docs/bad_inputs.py), with the code that runs a case and judges it.

A case is a command line (or a Python API call) run in a fresh folder that its `setup` fills.
Bad input must give its exit code (2), exactly one line on stderr naming the item (`names`),
nothing on stdout, no new file (no MUJOCO_LOG.TXT either). A case that must succeed (exit 0/1)
names the files it may write (`writes`, glob patterns).

    python tests/bad_input_cases.py all        # every case in this process, one JSON line each
    python tests/bad_input_cases.py api CASE   # one API case in this process (exit 2 on error)
"""

from __future__ import annotations

import io
import json
import os
import re
import resource
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()
MEMORY_CAP_MB = 3072
"""RLIMIT_AS of a case's process (address space: MuJoCo and OpenBLAS map ~1 GB at start)."""
HANG_S = 60
"""A case that runs longer than this hangs."""

TRI_NODES = [[0.0, 0.0], [1.0, 0.0], [0.5, 0.8660254037844386]]
TRI_EDGES = [[0, 1, "side"], [1, 2, "side"], [2, 0, "side"]]


def tri(nodes: list | None = None, name: str = "tri", length: float | str = 1.0,
        tolerance: float | str = 0.005, extra: str = "", edges: list | None = None) -> str:
    """The TOML text of a unit triangle (or of other nodes and edges): the cases' base."""
    nodes = TRI_NODES if nodes is None else nodes
    return (f"name = {json.dumps(name)}\nnodes = {json.dumps(nodes)}\ngrounded = [0, 1]\n"
            f"edges = {json.dumps(TRI_EDGES if edges is None else edges)}\n{extra}\n"
            f"[link_types.side]\nlength = {length}\ntolerance = {tolerance}\n")


def tri_json(**changes) -> str:
    data = {"name": "tri", "nodes": TRI_NODES, "grounded": [0, 1], "edges": TRI_EDGES,
            "link_types": {"side": {"length": 1.0, "tolerance": 0.005}}}
    data.update(changes)
    return json.dumps(data)


def shifted(dx: float) -> list:
    return [[x + dx, y] for x, y in TRI_NODES]


# -- setups: each fills the case's folder ----------------------------------------------------


def write(name: str, text: str | bytes) -> Callable[[Path], None]:
    def setup(folder: Path) -> None:
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)

    return setup


def symlink(name: str, target: str) -> Callable[[Path], None]:
    return lambda folder: (folder / name).symlink_to(target)


def fifo(name: str) -> Callable[[Path], None]:
    return lambda folder: os.mkfifo(folder / name)


def mkdir(*names: str) -> Callable[[Path], None]:
    return lambda folder: [(folder / n).mkdir(parents=True) for n in names]


def both(*setups: Callable[[Path], None]) -> Callable[[Path], None]:
    return lambda folder: [s(folder) for s in setups]


def big_file(folder: Path) -> None:
    """A valid triangle padded with comments to just over the 1 MiB file limit."""
    (folder / "big.toml").write_text(tri() + ("# padding\n" * 104_858))


def many_nodes(folder: Path) -> None:
    """5001 nodes in a chain: small on disk (100 KB), one node over the limit."""
    nodes = [[float(k), 0.0] for k in range(5001)]
    edges = [[k, k + 1, "side"] for k in range(5000)]
    (folder / "many.toml").write_text(tri(nodes=nodes, edges=edges))


def fake_run(folder: Path, name: str = "run", scene: bytes | None = None) -> Path:
    """The smallest folder that reads as a run: a summary, a run.json and a trace."""
    run = folder / name
    run.mkdir()
    (run / "summary.json").write_text("{}\n")
    (run / "run.json").write_text("{}\n")
    if scene is not None:  # a physics run: a scene and states
        (run / "scene.mjb").write_bytes(scene)
        np.savez(run / "states.npz", t=np.zeros(2))
    else:
        np.savez(run / "trace.npz", t=np.zeros(2))
    return run


def npz_bomb(folder: Path) -> None:
    """A run whose 5 MB trace.npz expands to 1.1 GiB of zeros (over the 1 GiB run_mb limit)."""
    run = fake_run(folder)
    n = 9 * 2**27 // 8  # 1.125 GiB of float64
    with zipfile.ZipFile(run / "trace.npz", "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z, \
            z.open("t.npy", "w", force_zip64=True) as member:
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(
            header, {"descr": "<f8", "fortran_order": False, "shape": (n,)})
        member.write(header.getvalue())
        chunk = bytes(2**24)
        for _ in range(n * 8 // len(chunk)):
            member.write(chunk)


def npz_declared(folder: Path) -> None:
    """A 1 KB trace.npz whose array header declares 16 GiB."""
    run = fake_run(folder)
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": (2**31,)})
    with zipfile.ZipFile(run / "trace.npz", "w") as z:
        z.writestr("t.npy", header.getvalue() + bytes(64))


def nested(suffix: str, depth: int = 100_000) -> Callable[[Path], None]:
    text = ('{"name": ' + "[" * depth + "]" * depth + "}" if suffix == ".json"
            else "name = " + "[" * depth + "]" * depth + "\n")
    return write(f"deep{suffix}", text)


# -- the cases -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    id: str
    kind: str  # structure, flag, filesystem, api
    what: str  # for the README table
    argv: tuple[str, ...] = ()  # trussim arguments
    api: str | None = None  # or a Python expression (names: trussim, Truss)
    setup: Callable[[Path], None] | None = None
    code: int = 2
    names: tuple[str, ...] = ()  # what the error line (or stdout, for exit 0/1) must hold
    writes: tuple[str, ...] = ()  # glob patterns a successful case may create
    slow: bool = False  # setup takes seconds: the in-process test run skips it


def build(structure: str, *flags: str) -> tuple[str, ...]:
    return ("build", structure, *flags, "--out", "run", "--json")


CASES: tuple[Case, ...] = (
    # structure files
    Case("dev-zero", "structure", "structure file: symlink to /dev/zero", build("z.toml"),
         setup=symlink("z.toml", "/dev/zero"), names=("z.toml", "character device")),
    Case("dev-urandom", "structure", "structure file: /dev/urandom as .json",
         build("u.json"), setup=symlink("u.json", "/dev/urandom"),
         names=("u.json", "character device")),
    Case("fifo", "structure", "structure file: a FIFO", build("f.toml"), setup=fifo("f.toml"),
         names=("f.toml", "FIFO")),
    Case("folder", "structure", "structure file: a folder named .toml", build("d.toml"),
         setup=mkdir("d.toml"), names=("d.toml", "folder")),
    Case("big-file", "structure", "structure file over 1 MiB", build("big.toml"),
         setup=big_file, names=("big.toml", "limit", "file_kb")),
    Case("many-nodes", "structure", "5001 nodes (limit 5000)", build("many.toml"),
         setup=many_nodes, names=("many.toml", "5001 nodes", "--limit nodes")),
    Case("deep-json", "structure", "JSON nested 100 000 deep", build("deep.json"),
         setup=nested(".json"), names=("deep.json", "nested more than 32")),
    Case("deep-toml", "structure", "TOML nested 100 000 deep", build("deep.toml"),
         setup=nested(".toml"), names=("deep.toml", "nested more than 32")),
    Case("int-5001-json", "structure", "JSON integer of 5001 digits", build("n.json"),
         setup=write("n.json", tri_json().replace('"grounded": [0, 1]',
                                                  f'"grounded": [{"9" * 5001}]')),
         names=("n.json", "integer of more than")),
    Case("int-5001-toml", "structure", "TOML integer of 5001 digits", build("n.toml"),
         setup=write("n.toml", tri().replace("grounded = [0, 1]",
                                             f"grounded = [{'9' * 5001}]")),
         names=("n.toml", "integer of more than")),
    Case("length-1e300", "structure", "link length 1e300", build("l.toml"),
         setup=write("l.toml", tri(length="1e300")), names=("l.toml", "'side'", "length")),
    Case("tolerance-1e300", "structure", "link tolerance 1e300", build("t.toml"),
         setup=write("t.toml", tri(tolerance="1e300")), names=("t.toml", "tolerance")),
    Case("node-1e300", "structure", "a node at x = 1e300", build("x.toml"),
         setup=write("x.toml", tri(nodes=[[0.0, 0.0], [1.0, 0.0], [1e300, 0.0]])),
         names=("x.toml", "node 2", "1000 m")),
    Case("triangle-1e9", "structure", "the triangle moved to x = 1e9", build("far.toml"),
         setup=write("far.toml", tri(nodes=shifted(1e9))), names=("far.toml", "node 0", "1000 m")),
    Case("weight-1e308", "structure", "connector weight 1e308", build("w.toml"),
         setup=write("w.toml", tri(extra="[connector]\nweight = 1e308\n")),
         names=("w.toml", "connector weight", "at most")),
    Case("nodes-1um", "structure", "two nodes 1 micrometre apart", build("um.toml"),
         setup=write("um.toml", tri(
             nodes=[*TRI_NODES, [0.5, 0.8660264037844386]],
             edges=[*TRI_EDGES, [3, 0, "side"]])),
         names=("um.toml", "nodes 2 and 3", "apart")),
    Case("name-300", "structure", "a 300-character name", build("long.toml"),
         setup=write("long.toml", tri(name="n" * 300)), names=("long.toml", "name", "100")),
    Case("name-newline", "structure", "a name with a newline", build("nl.toml"),
         setup=write("nl.toml", tri(name="a\nb")), names=("nl.toml", "name", "control")),
    Case("not-utf8", "structure", "a file that is not UTF-8", build("bin.toml"),
         setup=write("bin.toml", b"\xff\xfe" * 100), names=("bin.toml", "UTF-8")),
    Case("link-types-101", "structure", "101 link types (limit 100)", build("lt.toml"),
         setup=write("lt.toml", tri(extra="".join(
             f"[link_types.t{k}]\nlength = 1.0\ntolerance = 0.005\n" for k in range(100)))),
         names=("lt.toml", "101 link types", "--limit link_types")),
    Case("dangling", "structure", "a dangling symlink", build("gone.toml"),
         setup=symlink("gone.toml", "nowhere.toml"), names=("gone.toml", "no file exists")),
    # flags
    Case("assemblers-100000", "flag", "--assemblers 100000",
         build("a-bridge", "--assemblers", "100000"), names=("--assemblers 100000", "1 to 50")),
    Case("assemblers-3000", "flag", "--assemblers 3000 (3.2 GB before)",
         build("a-bridge", "--assemblers", "3000"), names=("--assemblers 3000", "--limit robots")),
    Case("deliverers-100000", "flag", "--deliverers 100000",
         build("a-bridge", "--deliverers", "100000"), names=("--deliverers 100000", "1 to 50")),
    Case("physics-assemblers", "flag", "physics --assemblers 100000",
         build("a-bridge-3d", "--world", "physics", "--assemblers", "100000"),
         names=("--assemblers 100000", "physics", "--limit physics_robots")),
    Case("physics-50-on-6", "flag", "physics, 50 assemblers on a 6-part structure",
         build("tri.toml", "--world", "physics", "--assemblers", "50"),
         setup=write("tri.toml", tri()), names=("--assemblers 50", "1 to 8")),
    Case("physics-7-on-6", "flag", "physics, 7 assemblers on a 6-part structure",
         build("tri.toml", "--world", "physics", "--assemblers", "7"),
         setup=write("tri.toml", tri()), names=("--assemblers 7", "6 parts")),
    Case("physics-row", "flag", "physics, 9 assemblers beside the 4.4 m a-bridge-3d",
         build("a-bridge-3d", "--world", "physics", "--assemblers", "9", "--limit",
               "physics_robots=16"), names=("--assemblers 9", "at most 8 assemblers")),
    Case("partition-robots", "flag", "partition --robots 100000",
         ("partition", "a-bridge", "--robots", "100000", "--json"),
         names=("--robots 100000", "1 to 50")),
    Case("physics-dim", "flag", "physics --dim 3", build("a-bridge-3d", "--world", "physics",
                                                          "--dim", "3"),
         names=("--dim", "kinematic world only")),
    Case("physics-speed", "flag", "physics --speed 2",
         build("a-bridge-3d", "--world", "physics", "--speed", "2"),
         names=("--speed", "kinematic world only")),
    Case("physics-assembly-time", "flag", "physics --assembly-time 1",
         build("a-bridge-3d", "--world", "physics", "--assembly-time", "1"),
         names=("--assembly-time", "kinematic world only")),
    Case("seed-5001", "flag", "--seed of 5001 digits", build("a-bridge", "--seed", "9" * 5001),
         names=("--seed", "0 to 9223372036854775807")),
    Case("max-time-1e300", "flag", "--max-time 1e300", build("a-bridge", "--max-time", "1e300"),
         names=("--max-time 1e+300", "at most 1e+07")),
    Case("comm-range-1e300", "flag", "--comm-range 1e300",
         build("a-bridge", "--comm-range", "1e300"), names=("--comm-range", "at most 1e+06")),
    Case("speed-word", "flag", "--speed fast", build("a-bridge", "--speed", "fast"),
         names=("--speed 'fast'", "finite number")),
    Case("speed-nan", "flag", "--speed nan", build("a-bridge", "--speed", "nan"),
         names=("--speed nan", "finite number")),
    Case("limit-key", "flag", "--limit colour=3", build("a-bridge", "--limit", "colour=3"),
         names=("--limit", "file_kb", "nodes")),
    Case("limit-huge", "flag", "--limit nodes=10^13", build("a-bridge", "--limit",
                                                             "nodes=9999999999999"),
         names=("--limit", "nodes")),
    Case("order-free-physics", "flag", "physics --order free",
         build("a-bridge-3d", "--world", "physics", "--order", "free"),
         names=("'free'", "auto, grounded or connected")),
    Case("from-elsewhere", "flag", "--from a structure on another site",
         ("build", "--from", "tri.toml", "--to", "far.toml"),
         setup=both(write("tri.toml", tri()),
                    write("far.toml", tri(nodes=shifted(50.0), name="far"))),
         names=("'far'", "another site")),
    Case("from-no-common-ground", "flag", "--from / --to sharing no grounded node",
         ("build", "--from", "tri.toml", "--to", "beside.toml"),
         setup=both(write("tri.toml", tri()),
                    write("beside.toml", tri(nodes=shifted(0.5), name="beside"))),
         names=("'beside'", "no grounded node in common")),
    Case("switch-physics", "flag", "physics --switch-at (kinematic only so far)",
         build("a-bridge-3d", "--to", "m-bridge-3d", "--switch-at", "100", "--world",
               "physics"), names=("--switch-at", "kinematic world only")),
    Case("switch-without-to", "flag", "--switch-at without --to",
         build("a-bridge", "--switch-at", "300"), names=("--switch-at", "--to")),
    Case("partition-unheard", "flag", "partition --comm-range 0.01 (robots hear no one)",
         ("partition", "a-bridge", "--robots", "4", "--comm-range", "0.01", "--json"), code=1,
         names=('"settled": false', "not a partition", "add up to 16")),
    Case("sweep-unknown", "flag", "sweep --grid colour=red", ("sweep", "--grid", "colour=red",
                                                                 "--out", "s"),
         names=("'colour'", "choose from structure")),
    Case("sweep-bad-point", "flag", "sweep --grid assemblers=2,zero",
         ("sweep", "--grid", "assemblers=2,zero", "--out", "s"),
         names=("sweep point 1", "--assemblers 'zero'")),
    Case("sweep-seeds", "flag", "sweep --seeds 5-1", ("sweep", "--grid", "assemblers=2",
                                                       "--seeds", "5-1", "--out", "s"),
         names=("--seeds '5-1'", "0-9")),
    Case("sweep-workers", "flag", "sweep --workers 0", ("sweep", "--grid", "assemblers=2",
                                                         "--workers", "0", "--out", "s"),
         names=("--workers 0", "at least 1")),
    Case("sweep-toml", "structure", "sweep file that is not TOML",
         ("sweep", "s.toml", "--out", "s"), setup=write("s.toml", "[grid\nassemblers = 1"),
         names=("s.toml", "not valid TOML")),
    Case("sweep-other", "filesystem", "sweep --out holding another sweep",
         ("sweep", "--grid", "assemblers=2", "--out", "s"), setup=write("s/spec.json", "{}"),
         names=("--out", "another sweep's results")),
    # filesystem
    Case("sweep-out-proc", "filesystem", "sweep --out /proc/x",
         ("sweep", "--grid", "assemblers=2", "--out", "/proc/x"), names=("--out /proc/x",
                                                                          "/proc")),
    Case("out-proc", "filesystem", "--out /proc/x", ("build", "a-bridge", "--out", "/proc/x"),
         names=("--out /proc/x", "/proc")),
    Case("out-empty", "filesystem", "--out ''", ("build", "a-bridge", "--out", ""),
         names=("--out ''", "empty path")),
    Case("out-dotdot", "filesystem", "--out o/nonexist/../x1 (built into o/x1)",
         ("build", "tri.toml", "--assemblers", "2", "--deliverers", "2", "--out",
          "o/nonexist/../x1", "--json"), setup=both(mkdir("o"), write("tri.toml", tri())),
         code=0, names=('"completed": true',), writes=("o/x1", "o/x1/*")),
    Case("out-notes", "filesystem", "--out folder holding notes.txt", build("a-bridge"),
         setup=write("run/notes.txt", "keep me"), names=("--out run", "'notes.txt'")),
    Case("out-file", "filesystem", "--out is a file", build("a-bridge"),
         setup=write("run", "x"), names=("--out run", "not a folder")),
    Case("out-below-file", "filesystem", "--out below a file",
         ("build", "a-bridge", "--out", "f/run"), setup=write("f", "x"),
         names=("--out f/run", "is a file")),
    Case("out-long-name", "filesystem", "--out with a 300-character name",
         ("build", "a-bridge", "--out", "r" * 300), names=("--out", "a name of 300 bytes")),
    Case("name-absolute", "filesystem", "structure name '/elsewhere/abs', no --out",
         ("build", "abs.toml", "--assemblers", "2", "--deliverers", "2", "--json"),
         setup=write("abs.toml", tri(name="/elsewhere/abs")), code=0,
         names=('"completed": true',), writes=("runs", "runs/elsewhere_abs-kinematic-s0",
                                               "runs/elsewhere_abs-kinematic-s0/*")),
    Case("name-dotdot", "filesystem", "structure name '../../x', no --out",
         ("build", "up.toml", "--assemblers", "2", "--deliverers", "2", "--json"),
         setup=write("up.toml", tri(name="../../x")), code=0, names=('"completed": true',),
         writes=("runs", "runs/x-kinematic-s0", "runs/x-kinematic-s0/*")),
    Case("show-png-folder", "filesystem", "show --png given a folder",
         ("show", "a-bridge", "--png", "pics"), setup=mkdir("pics"),
         names=("--png pics", "folder")),
    Case("show-png-proc", "filesystem", "show --png /proc/a.png",
         ("show", "a-bridge", "--png", "/proc/a.png"), names=("--png /proc/a.png", "/proc")),
    Case("plot-out-proc", "filesystem", "plot --out /proc/x", ("plot", "run", "--out", "/proc/x"),
         setup=fake_run, names=("--out /proc/x", "/proc")),
    Case("render-png-proc", "filesystem", "render --png /proc/x.png",
         ("render", "run", "--png", "/proc/x.png"), setup=fake_run,
         names=("--png /proc/x.png", "/proc")),
    Case("plot-npz-bomb", "filesystem", "plot: a 5 MB trace.npz expanding to 1.1 GiB",
         ("plot", "run", "--out", "plots"), setup=npz_bomb, slow=True,
         names=("trace.npz", "expands to", "run_mb")),
    Case("plot-npz-declared", "filesystem", "plot: a 1 KB trace.npz declaring 16 GiB",
         ("plot", "run", "--out", "plots"), setup=npz_declared,
         names=("trace.npz", "expands to", "run_mb")),
    Case("render-fifo-states", "filesystem", "render: states.npz is a FIFO",
         ("render", "run", "--png", "x.png"),
         setup=lambda f: (fake_run(f, scene=b"x"), (f / "run/states.npz").unlink(),
                          os.mkfifo(f / "run/states.npz")),
         names=("states.npz", "not a regular file")),
    Case("render-bad-scene", "filesystem", "render: a corrupt scene.mjb (MuJoCo warns)",
         ("render", "run", "--png", "x.png"), setup=lambda f: fake_run(f, scene=bytes(3000)),
         names=("scene.mjb", "not a readable MuJoCo model")),
    # Python API
    Case("api-structure-none", "api", "trussim.build(structure=None)",
         api="trussim.build(structure=None)", names=("structure must be", "NoneType")),
    Case("api-out-123", "api", "trussim.build('a-bridge', out=123)",
         api="trussim.build('a-bridge', out=123)", names=("--out must be a path", "int")),
    Case("api-speed-word", "api", "trussim.build('a-bridge', speed='fast')",
         api="trussim.build('a-bridge', speed='fast')", names=("--speed 'fast'",)),
    Case("api-physics-dim", "api", "trussim.build(world='physics', dim=3)",
         api="trussim.build('a-bridge-3d', world='physics', dim=3)",
         names=("--dim", "kinematic world only")),
    Case("api-robots-bool", "api", "trussim.build('a-bridge', assemblers=True)",
         api="trussim.build('a-bridge', assemblers=True)", names=("--assemblers True",)),
    Case("api-partition-robots", "api", "trussim.partition('a-bridge', 100000)",
         api="trussim.partition('a-bridge', 100000)", names=("--robots 100000",)),
    Case("api-limits", "api", "trussim.build('a-bridge', limits={'nodes': 10**12})",
         api="trussim.build('a-bridge', limits={'nodes': 10**12})",
         names=("--limit nodes", "1 to 1000000")),
    Case("api-plot-proc", "api", "trussim.partition('a-bridge', 4, plot='/proc/x.png')",
         api="trussim.partition('a-bridge', 4, plot='/proc/x.png')", names=("--plot",)),
    Case("api-progress", "api", "trussim.build('a-bridge', progress=5)",
         api="trussim.build('a-bridge', progress=5)", names=("progress must be a callable",)),
    Case("api-truss-far", "api", "Truss(...) with a node at 1e9",
         api="Truss('t', [[1e9, 0, 0], [1e9 + 1, 0, 0]], ((0, 1),), ('s',), "
             "{'s': LinkType('s', 1.0, 0.005)}, (0,))", names=("node 0", "1000 m")),
    Case("api-tolerance", "api", "LinkType('s', 1.0, 0.9)",
         api="LinkType('s', 1.0, 0.9)", names=("tolerance", "half the length")),
)
"""Every case, by kind; ids are unique."""


# -- running a case --------------------------------------------------------------------------


@dataclass
class Outcome:
    code: int | None
    stdout: str
    stderr: str
    seconds: float
    peak_mb: float | None = None
    new_files: list[str] = field(default_factory=list)


def listing(folder: Path) -> set[str]:
    """Every path under `folder`, hidden ones too, without following links."""
    found = set()
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            found.add(os.path.relpath(os.path.join(root, name), folder))
    return found


def api_call(case: Case) -> int:
    """Run an API case here: 2 and one line on stderr for trussim's errors, as the CLI does."""
    import trussim
    from trussim.errors import InternalError, TrussimError
    from trussim.models.truss import LinkType, Truss

    try:
        result = eval(case.api, {"trussim": trussim, "Truss": Truss, "LinkType": LinkType})
    except InternalError:
        raise
    except TrussimError as exc:
        sys.stderr.write(f"{type(exc).__name__}: {exc}\n")
        return 2
    sys.stdout.write(json.dumps(result, default=str) + "\n")
    return 0


def command(case: Case) -> list[str]:
    if case.api is not None:
        return [sys.executable, str(HERE), "api", case.id]
    return [sys.executable, "-m", "trussim.cli", *case.argv]


def _cap_memory() -> None:
    cap = MEMORY_CAP_MB * 2**20
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))


def run_subprocess(case: Case, folder: Path, timeout: float = HANG_S) -> Outcome:
    """The case in its own process under RLIMIT_AS and a timeout; seconds and peak RSS of
    that process alone (os.wait4), setup excluded."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MUJOCO_GL": "egl",
           "PYTHONPATH": os.pathsep.join(p for p in (str(HERE.parent),
                                                      os.environ.get("PYTHONPATH")) if p)}
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        proc = subprocess.Popen(command(case), cwd=folder, stdout=out, stderr=err,
                                stdin=subprocess.DEVNULL, env=env, preexec_fn=_cap_memory)
        timer = _Killer(proc.pid, timeout)
        _, status, usage = os.wait4(proc.pid, 0)
        seconds = time.perf_counter() - start
        timer.cancel()
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        code = None if timer.fired else proc.returncode
        return Outcome(code, out.read().decode(errors="replace"),
                       err.read().decode(errors="replace"), seconds, usage.ru_maxrss / 1024)


class _Killer:
    def __init__(self, pid: int, timeout: float):
        import threading

        self.fired = False
        self._timer = threading.Timer(timeout, self._kill, (pid,))
        self._timer.start()

    def _kill(self, pid: int) -> None:
        self.fired = True
        os.kill(pid, signal.SIGKILL)

    def cancel(self) -> None:
        self._timer.cancel()


class _HangError(Exception):
    pass


def run_in_process(case: Case, folder: Path, timeout: int = HANG_S) -> Outcome:
    """The case in this process (cwd = folder), stdout and stderr captured at the file
    descriptors, so that what C code (MuJoCo) prints is caught too; SIGALRM guards a hang."""
    from trussim.cli import main

    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    cwd = os.getcwd()
    previous = signal.signal(signal.SIGALRM, _on_alarm)
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        os.dup2(out.fileno(), 1)
        os.dup2(err.fileno(), 2)
        start = time.perf_counter()
        try:
            os.chdir(folder)
            signal.alarm(timeout)
            code = _call(case, main)
        except _HangError:
            code = None
        finally:
            signal.alarm(0)
            seconds = time.perf_counter() - start
            sys.stdout.flush()
            sys.stderr.flush()
            os.chdir(cwd)
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            signal.signal(signal.SIGALRM, previous)
        out.seek(0)
        err.seek(0)
        return Outcome(code, out.read().decode(errors="replace"),
                       err.read().decode(errors="replace"), seconds)


def _on_alarm(signum, frame):
    raise _HangError


def _call(case: Case, main) -> int | None:
    import traceback
    import warnings

    warnings.resetwarnings()  # a warning shown by an earlier case would be hidden ("once")
    try:
        return api_call(case) if case.api is not None else main(list(case.argv))
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 1
    except _HangError:
        raise
    except BaseException:
        traceback.print_exc()
        return 1


def run_case(case: Case, runner: Callable[[Case, Path], Outcome] = run_in_process
             ) -> tuple[Outcome, list[str]]:
    """Set the case up in a fresh folder, run it, judge it: (outcome, problems)."""
    with tempfile.TemporaryDirectory(prefix=f"trussim-case-{case.id}-") as tmp:
        folder = Path(tmp)
        if case.setup is not None:
            case.setup(folder)
        before = listing(folder)
        outcome = runner(case, folder)
        outcome.new_files = sorted(listing(folder) - before)
        return outcome, judge(case, outcome)


def judge(case: Case, outcome: Outcome) -> list[str]:
    """What is wrong with an outcome (empty: the case passes)."""
    import fnmatch

    problems = []
    if outcome.code is None:
        return [f"hung (killed after {HANG_S} s)"]
    if outcome.code != case.code:
        problems.append(f"exit {outcome.code}, expected {case.code}")
    text = outcome.stderr if case.code == 2 else outcome.stdout
    lines = outcome.stderr.splitlines()
    if case.code == 2:
        if len(lines) != 1:
            problems.append(f"{len(lines)} lines on stderr, expected 1: {outcome.stderr!r}")
        if outcome.stdout:
            problems.append(f"stdout not empty: {outcome.stdout[:200]!r}")
    elif outcome.stderr:
        problems.append(f"stderr not empty: {outcome.stderr[:300]!r}")
    if "Traceback" in outcome.stderr:
        problems.append("traceback")
    problems += [f"{name!r} not in {text[:300]!r}" for name in case.names if name not in text]
    unexpected = [f for f in outcome.new_files
                  if not any(fnmatch.fnmatch(f, pattern) for pattern in case.writes)]
    if unexpected:
        problems.append(f"wrote {unexpected[:5]}")
    if case.code != 2 and re.search(r"\bnan\b", outcome.stdout, re.IGNORECASE):
        problems.append("NaN in the output")
    return problems


def by_id(case_id: str) -> Case:
    return next(c for c in CASES if c.id == case_id)


def _main(argv: list[str]) -> int:
    if argv[:1] == ["api"]:
        return api_call(by_id(argv[1]))
    if argv[:1] == ["all"]:
        skip_slow = "--quick" in argv
        for case in CASES:
            if skip_slow and case.slow:
                continue
            outcome, problems = run_case(case)
            print(json.dumps({"id": case.id, "code": outcome.code, "problems": problems,
                              "seconds": round(outcome.seconds, 3)}), flush=True)
        return 0
    print(__doc__)
    return 2


assert len({c.id for c in CASES}) == len(CASES), "case ids must be unique"

if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
