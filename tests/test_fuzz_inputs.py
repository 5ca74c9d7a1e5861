"""Property-based: random and mutated structure files and flag sets get either one of
trussim's own input errors or a successful run; never a traceback, an internal error, a hang
(60 s guard) or a NaN in any output. Derandomized (the same examples every run, no database
folder written), sized to run in well under a minute on two cores."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from bad_input_cases import TRI_EDGES, TRI_NODES, tri, tri_json
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from trussim.cli import main
from trussim.errors import InternalError, TrussimError
from trussim.models.truss import Truss, load_structure

HANG_S = 60
FUZZ = settings(derandomize=True, database=None, deadline=None, print_blob=False,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


@contextlib.contextmanager
def hang_guard(seconds: int = HANG_S):
    """Fail (TimeoutError) instead of hanging: SIGALRM interrupts even a blocking read."""

    def fire(signum, frame):
        raise TimeoutError(f"hung for more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, fire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


# -- strategies -------------------------------------------------------------------------------

NASTY = ["1e300", "-1e300", "nan", "inf", "-0", "0", "1e-300", "9" * 40, "-1", "[", "]", "{",
         "}", '"', "'", "\n", "=", ",", "#", "true", "[[[[[[[[", '"side"', "\\u0000", "null",
         "1.000001", "0.5", "[0, 1]"]


@st.composite
def mutated_text(draw, base: str) -> str:
    """`base` with a few random edits: spans deleted, duplicated, nasty tokens inserted."""
    text = base
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(text)))
        j = draw(st.integers(i, min(len(text), i + 20)))
        edit = draw(st.sampled_from(["delete", "duplicate", "insert", "replace"]))
        token = draw(st.sampled_from(NASTY) | st.text(max_size=6))
        if edit == "delete":
            text = text[:i] + text[j:]
        elif edit == "duplicate":
            text = text[:j] + text[i:j] + text[j:]
        elif edit == "insert":
            text = text[:i] + token + text[i:]
        else:
            text = text[:i] + token + text[j:]
    return text


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**40), 10**40) | st.text(max_size=8)
    | st.floats(allow_nan=True, allow_infinity=True),
    lambda children: st.lists(children, max_size=4)
    | st.dictionaries(st.text(max_size=6), children, max_size=4),
    max_leaves=12)


@st.composite
def replaced_json(draw) -> str:
    """The triangle as JSON with one value anywhere replaced by a random JSON value."""
    data = json.loads(tri_json())
    paths = [("name",), ("grounded",), ("grounded", 0), ("nodes",), ("nodes", 1),
             ("nodes", 2, 0), ("edges",), ("edges", 0), ("edges", 2, 2), ("link_types",),
             ("link_types", "side"), ("link_types", "side", "length"),
             ("link_types", "side", "tolerance")]
    path = draw(st.sampled_from(paths))
    target = data
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = draw(json_values)
    return json.dumps(data, allow_nan=True)


structure_files = st.one_of(
    st.tuples(st.just(".toml"), mutated_text(tri())),
    st.tuples(st.just(".json"), mutated_text(tri_json())),
    st.tuples(st.just(".json"), replaced_json()),
    st.tuples(st.sampled_from([".toml", ".json"]), st.binary(max_size=200)),
)


def no_nan(value, where: str = "output") -> None:
    if isinstance(value, float):
        assert math.isfinite(value) or value in (math.inf, -math.inf), f"NaN in {where}"
        assert not math.isnan(value), f"NaN in {where}"
    elif isinstance(value, dict):
        for k, v in value.items():
            no_nan(v, f"{where}.{k}")
    elif isinstance(value, list):
        for v in value:
            no_nan(v, where)


def run_folder_has_no_nan(folder: Path) -> None:
    for path in folder.iterdir():
        if path.suffix == ".npz":
            with np.load(path) as z:
                for key in z.files:
                    a = z[key]
                    if a.dtype.kind == "f":
                        assert not np.isnan(a).any(), f"NaN in {path.name}:{key}"
        elif path.suffix == ".json":
            no_nan(json.loads(path.read_text()), path.name)


# -- the loader -------------------------------------------------------------------------------


@settings(FUZZ, max_examples=300)
@given(structure_files)
def test_loader_gives_a_truss_or_a_structure_error(tmp_path, case):
    suffix, content = case
    path = tmp_path / f"s{suffix}"
    (path.write_bytes if isinstance(content, bytes) else path.write_text)(content)
    with hang_guard():
        try:
            truss = load_structure(path)
        except InternalError:
            raise
        except TrussimError as exc:
            message = str(exc)
            event("refused")
            assert message.startswith(str(path)), message
            assert len(message) < 2000
            return
    event("loaded")
    assert isinstance(truss, Truss)
    assert np.isfinite(truss.nodes).all() and np.abs(truss.nodes).max() <= 1000.0


# -- the CLI, in this process -----------------------------------------------------------------


def cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), hang_guard():
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse
            code = exc.code
    return code, out.getvalue(), err.getvalue()


def judge(code: int, out: str, err: str, folder: Path) -> None:
    """Exit 2: one line, nothing on stdout, nothing written; 0/1: a summary without NaN."""
    assert "Traceback" not in err, err
    event(f"exit {code}")
    if code == 2:
        assert out == "" and len(err.splitlines()) == 1, (out, err)
        assert not (folder / "run").exists() and not (folder / "runs").exists()
        return
    assert code in (0, 1), (code, err)
    result = json.loads(out)
    no_nan(result)
    if (folder / "run").is_dir():
        run_folder_has_no_nan(folder / "run")


INTS = st.sampled_from(["1", "2", "3", "0", "-1", "51", "100000", "x", "1.5", "9" * 40, ""])
FLOATS = st.sampled_from(["0.5", "1", "5", "0", "-1", "nan", "inf", "1e300", "fast", "1e-300",
                          "30"])
# Builds whose assemblers cannot hear each other (--comm-range below ~1 m on the triangle)
# end at once, incomplete (test_build_with_assemblers_out_of_earshot); the build fuzzer
# draws its ranges from those that reach or are refused.
COMM = st.sampled_from(["10", "2", "1.5", "0", "-1", "nan", "inf", "1e300", "far"])
FLAGS = {"--assemblers": INTS, "--deliverers": INTS, "--seed": INTS, "--speed": FLOATS,
         "--assembly-time": FLOATS, "--comm-range": COMM, "--max-time": FLOATS,
         "--dim": st.sampled_from(["2", "3", "4", "x"]),
         "--policy": st.sampled_from(["local-max", "probabilistic", "best"]),
         "--order": st.sampled_from(["auto", "connected", "free", "up"]),
         "--limit": st.sampled_from(["robots=2", "robots=0", "nodes=2", "file_kb=1",
                                     "colour=1", "edges=x"]),
         "--world": st.sampled_from(["kinematic", "physics", "moon"])}


@st.composite
def build_flags(draw) -> list[str]:
    chosen = draw(st.lists(st.sampled_from(sorted(FLAGS)), max_size=5, unique=True))
    argv = []
    for flag in chosen:
        argv += [flag, draw(FLAGS[flag])]
    if "physics" in argv:  # a physics build takes seconds: fuzz only what refuses it
        argv += ["--speed", "2"]
    return argv


@settings(FUZZ, max_examples=80)
@given(build_flags())
def test_cli_build_flag_sets(tmp_path, monkeypatch, flags):
    folder = Path(tempfile.mkdtemp(dir=tmp_path))
    monkeypatch.chdir(folder)
    (folder / "tri.toml").write_text(tri())
    code, out, err = cli(["build", "tri.toml", *flags, "--out", "run", "--json"])
    judge(code, out, err, folder)


@settings(FUZZ, max_examples=80)
@given(structure_files)
def test_cli_build_mutated_files(tmp_path, monkeypatch, case):
    suffix, content = case
    folder = Path(tempfile.mkdtemp(dir=tmp_path))
    monkeypatch.chdir(folder)
    path = folder / f"s{suffix}"
    (path.write_bytes if isinstance(content, bytes) else path.write_text)(content)
    code, out, err = cli(["build", path.name, "--assemblers", "2", "--deliverers", "2",
                          "--max-time", "500", "--out", "run", "--json"])
    judge(code, out, err, folder)


@settings(FUZZ, max_examples=25)
@given(st.lists(st.sampled_from(["--robots", "--seed", "--comm-range", "--dim", "--limit"]),
                min_size=1, max_size=4, unique=True), st.data())
def test_cli_partition_flag_sets(tmp_path, monkeypatch, chosen, data):
    tmp_path = Path(tempfile.mkdtemp(dir=tmp_path))
    monkeypatch.chdir(tmp_path)
    values = {"--robots": INTS, "--seed": INTS, "--comm-range": FLOATS,
              "--dim": FLAGS["--dim"], "--limit": FLAGS["--limit"]}
    argv = ["partition", "tri.toml", "--json"]
    (tmp_path / "tri.toml").write_text(tri())
    for flag in chosen:
        argv += [flag, data.draw(values[flag])]
    if "--robots" not in chosen:
        argv += ["--robots", "2"]
    code, out, err = cli(argv)
    judge(code, out, err, tmp_path)


# -- a few as a user runs them ----------------------------------------------------------------


@settings(FUZZ, max_examples=4)
@given(build_flags())
def test_cli_subprocess_flag_sets(tmp_path_factory, flags):
    folder = tmp_path_factory.mktemp("sub")
    (folder / "tri.toml").write_text(tri())
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MUJOCO_GL": "egl"}
    proc = subprocess.run([sys.executable, "-m", "trussim.cli", "build", "tri.toml", *flags,
                           "--out", "run", "--json"], cwd=folder, capture_output=True,
                          text=True, timeout=HANG_S, env=env)
    assert not (folder / "MUJOCO_LOG.TXT").exists()
    judge(proc.returncode, proc.stdout, proc.stderr, folder)


def test_build_with_assemblers_out_of_earshot(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tri.toml").write_text(tri())
    code, out, _ = cli(["build", "tri.toml", "--comm-range", "0.5", "--out", "run",
                          "--json"])
    assert code == 1 and "not a partition" in json.loads(out)["reason"]


def test_strategies_reach_both_outcomes(tmp_path):
    """The fuzzers are not all refusals: the unmutated inputs they start from do build."""
    assert isinstance(load_structure(_write(tmp_path, "t.toml", tri())), Truss)
    assert isinstance(load_structure(_write(tmp_path, "t.json", tri_json())), Truss)
    assert TRI_NODES and TRI_EDGES


def _write(folder: Path, name: str, text: str) -> Path:
    (folder / name).write_text(text)
    return folder / name


@pytest.fixture(autouse=True)
def _quiet_env(monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
