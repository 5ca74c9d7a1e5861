"""The `trussim` command line: outputs, exit codes, and bad input refused with nothing written."""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from trussim.cli import main
from trussim.envs.kinematic import KinematicConfig
from trussim.models.truss import builtin_names, load_structure

BUILTINS = ("a-bridge", "a-bridge-3d", "m-bridge", "m-bridge-3d")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SUMMARY_KEYS = {
    "completed",
    "construction_time",
    "parts_required",
    "parts_placed",
    "parts_lost",
    "mean_delivery_travel",
    "initial_demand_deviation",
    "max_demand_deviation",
}
RUN_FILES = {"summary.json", "timing.json", "run.json", "events.jsonl", "trace.npz"}
SMALL_BUILD = ("build", "a-bridge", "--world", "kinematic", "--assemblers", "3",
               "--deliverers", "3")


def run_cli(*argv: object) -> tuple[int, str, str]:
    """main(argv) in-process: (exit code, stdout, stderr). argparse errors raise SystemExit."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()


def listing(folder: Path) -> list[str]:
    """Every path under folder (hidden temp folders included), relative, sorted."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def one_json_object(stdout: str) -> dict:
    lines = stdout.splitlines()
    assert len(lines) == 1, f"expected one line of JSON on stdout, got {stdout!r}"
    obj = json.loads(lines[0])
    assert isinstance(obj, dict)
    return obj


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    # A build without --out would write runs/... into the cwd: keep that inside tmp_path, where
    # the listings below would notice it.
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")


# -- structures / show / partition ----------------------------------------------------------


def test_structures_lists_builtins_with_counts():
    code, out, err = run_cli("structures")
    assert code == 0, err
    rows = {line.split()[0]: line.split() for line in out.splitlines() if line.strip()}
    assert set(rows) == set(builtin_names()) >= set(BUILTINS)
    for name in rows:
        truss = load_structure(name)
        fields = rows[name]
        assert fields[fields.index("nodes") - 1] == str(len(truss.nodes))
        assert fields[fields.index("edges") - 1] == str(len(truss.edges))
        assert fields[fields.index("parts") - 1] == str(len(truss.slots))
        assert fields[1] == ("planar" if truss.planar else "3D")


def test_console_script_entry_point(tmp_path):
    script = Path(sys.executable).parent / "trussim"
    assert script.exists(), f"no console script at {script}"
    proc = subprocess.run([str(script), "structures"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stderr
    assert {line.split()[0] for line in proc.stdout.splitlines()} >= set(BUILTINS)
    proc = subprocess.run([str(script), "build", "--assemblers", "0"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "--assemblers" in proc.stderr
    assert listing(tmp_path) == []


def test_show_writes_png(tmp_path):
    png = tmp_path / "a.png"
    code, out, err = run_cli("show", "a-bridge", "--png", png)
    assert code == 0, err
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    assert str(png) in out
    assert listing(tmp_path) == ["a.png"]


def test_show_to_missing_folder_is_bad_input(tmp_path):
    code, out, err = run_cli("show", "a-bridge", "--png", tmp_path / "nope" / "a.png")
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert "nope" in err
    assert out == ""
    assert listing(tmp_path) == []


def test_partition_json():
    code, out, err = run_cli("partition", "a-bridge", "--robots", "4", "--json")
    assert code == 0, err
    result = one_json_object(out)
    assert {"masses", "relative_spread", "cost_history"} <= set(result)
    masses = np.array(result["masses"], dtype=float)
    assert masses.shape == (4,)
    assert np.all(np.isfinite(masses)) and np.all(masses > 0)
    assert masses.mean() == pytest.approx(1.0, abs=1e-6)
    spread = (masses.max() - masses.min()) / masses.mean()
    assert result["relative_spread"] == pytest.approx(spread, rel=1e-9, abs=1e-12)
    assert result["relative_spread"] < 0.2  # it actually equalised the masses
    history = np.array(result["cost_history"], dtype=float)
    assert history.size >= 2
    assert np.all(np.diff(history) <= 1e-9), "cost H went up"
    assert history[-1] == pytest.approx(1.0 - np.prod(masses), abs=1e-9)
    assert history[0] > history[-1]


def test_partition_plot_writes_png(tmp_path):
    png = tmp_path / "p.png"
    code, _, err = run_cli("partition", "a-bridge", "--robots", "4", "--plot", png)
    assert code == 0, err
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    assert listing(tmp_path) == ["p.png"]


def test_partition_plot_to_missing_folder_is_bad_input(tmp_path):
    code, out, err = run_cli("partition", "a-bridge", "--robots", "4", "--json",
                             "--plot", tmp_path / "nope" / "p.png")
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "nope" in err
    assert out == ""
    assert listing(tmp_path) == []


# -- build ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_build(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli-build") / "run"
    code, stdout, stderr = run_cli(*SMALL_BUILD, "--out", out, "--json")
    return code, stdout, stderr, out


def test_build_json_summary(small_build):
    code, stdout, stderr, _ = small_build
    assert code == 0, stderr
    summary = one_json_object(stdout)
    assert set(summary) >= SUMMARY_KEYS
    slots = len(load_structure("a-bridge").slots)
    assert summary["completed"] is True
    assert "reason" not in summary
    assert summary["parts_placed"] == summary["parts_required"] == slots
    assert summary["parts_lost"] == 0
    assert summary["construction_time"] > 0
    assert summary["mean_delivery_travel"] > 0
    assert 0 <= summary["initial_demand_deviation"] <= summary["max_demand_deviation"]
    assert summary["assemblers"] == 3 and summary["deliverers"] == 3


def test_build_run_folder(small_build):
    _, stdout, _, out = small_build
    assert {p.name for p in out.iterdir()} == RUN_FILES
    assert not [p for p in out.parent.iterdir() if p.name != "run"], "temp folder left behind"
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads(stdout)
    assert not [k for k in summary if "wall" in k or "clock" in k or k.endswith("_s")]
    timing = json.loads((out / "timing.json").read_text())
    assert timing["wall_s"] > 0
    assert {"coverage_wall_s", "construction_wall_s"} <= set(timing)
    run = json.loads((out / "run.json").read_text())
    assert run["seed"] == 0 and run["world"] == "kinematic"
    assert run["config"]["assemblers"] == 3 and run["config"]["deliverers"] == 3


def test_build_text_output(tmp_path):
    out = tmp_path / "run"
    code, stdout, _ = run_cli(*SMALL_BUILD, "--out", out, "--quiet")
    assert code == 0
    assert "completed" in stdout and str(out) in stdout
    assert (out / "summary.json").exists()


def test_build_help_shows_every_default(monkeypatch):
    monkeypatch.setenv("COLUMNS", "400")  # argparse would otherwise wrap "local-max" at its dash
    code, out, _ = run_cli("build", "--help")
    assert code == 0
    text = " ".join(out.split())  # undo the help formatter's line wrapping
    assert "default: 4" in text
    assert "local-max" in text
    assert "default 6 (kinematic)" in text
    # every default the CLI shows is the default of the config it fills in
    config = KinematicConfig()
    for flag, value in (("--assemblers", config.assemblers), ("--deliverers", config.deliverers),
                        ("--assembly-time", config.assembly_time), ("--speed", config.speed),
                        ("--policy", config.policy),
                        ("--order", config.order), ("--dim", config.dim)):
        after_flag = text[text.index(f" {flag} "):]
        shown = after_flag[after_flag.index("(default: ") + 10:].split(")")[0]
        assert shown == str(value), f"{flag} shows default {shown!r}, config has {value!r}"
    for flag in ("--world", "--seed", "--out", "--json", "--quiet"):
        assert flag in text
    # --max-time depends on the world: both defaults are spelled out
    after = text[text.index(" --max-time "):]
    assert f"{config.max_time:.0f} (kinematic)" in after.split("--out")[0]
    assert "3600 (physics)" in after.split("--out")[0]
    # so does --comm-range (the physics one is PhysicsConfig's)
    from trussim.envs.physics import PhysicsConfig

    after = text[text.index(" --comm-range "):].split("--policy")[0]
    assert f"default {config.comm_range:g} (kinematic)" in after
    assert f"{PhysicsConfig().comm_range:g} (physics)" in after
    assert text.count("(default: ") >= 14


def test_build_cut_short_by_max_time(tmp_path):
    out = tmp_path / "run"
    code, stdout, stderr = run_cli(*SMALL_BUILD, "--max-time", "5", "--out", out, "--json")
    assert code == 1, stderr
    summary = one_json_object(stdout)
    assert summary["completed"] is False
    assert "max-time" in summary["reason"]
    assert summary["parts_placed"] < summary["parts_required"]
    assert summary["construction_time"] <= 5.0
    assert {p.name for p in out.iterdir()} == RUN_FILES
    assert json.loads((out / "summary.json").read_text()) == summary
    assert listing(tmp_path) == sorted(["run", *(f"run/{f}" for f in RUN_FILES)])


# -- bad input: exit 2, one line on stderr naming the item, nothing written ------------------

TRIANGLE_NODES = "[[0.0, 0.0], [1.0, 0.0], [0.5, 0.8660254037844386]]"
TRIANGLE_EDGES = '[[0, 1, "side"], [1, 2, "side"], [2, 0, "side"]]'


def structure_text(nodes: str = TRIANGLE_NODES, edges: str = TRIANGLE_EDGES,
                   grounded: str = "[0, 1]") -> str:
    return (f'name = "tri"\nnodes = {nodes}\ngrounded = {grounded}\nedges = {edges}\n\n'
            "[link_types.side]\nlength = 1.0\ntolerance = 0.005\n")


BAD_STRUCTURES = {
    "empty": ("", ["empty"]),
    "unparsable": ('name = "tri"\nnodes = [[0.0, 0.0\n', ["TOML"]),
    "unknown-part-type": (
        structure_text(edges='[[0, 1, "side"], [1, 2, "side"], [2, 0, "strut"]]'),
        ["edge 2", "'strut'", "side"]),
    "duplicate-edge": (
        structure_text(edges='[[0, 1, "side"], [1, 2, "side"], [2, 0, "side"], [1, 0, "side"]]'),
        ["edge 3", "duplicates edge 0"]),
    "zero-length-edge": (
        structure_text(nodes="[[0.0, 0.0], [1.0, 0.0], [0.5, 0.8660254037844386], [0.0, 0.0]]",
                       edges='[[0, 1, "side"], [1, 2, "side"], [2, 0, "side"], [0, 3, "side"]]'),
        ["edge 3", "zero length"]),
    "out-of-tolerance": (structure_text(nodes="[[0.0, 0.0], [1.0, 0.0], [0.5, 0.9]]"),
                         ["edge 1", "'side'"]),
    "node-without-edge": (
        structure_text(nodes="[[0.0, 0.0], [1.0, 0.0], [0.5, 0.8660254037844386], [5.0, 5.0]]"),
        ["node 3", "no edge"]),
    "no-grounded-node": (structure_text(grounded="[]"), ["grounded"]),
    "nan-coordinate": (structure_text(nodes="[[0.0, 0.0], [1.0, 0.0], [0.5, nan]]"),
                       ["node 2", "non-finite"]),
}


def assert_refused(code: int, out: str, err: str, names: list[str]) -> None:
    assert code == 2, f"exit {code}, stderr {err!r}"
    lines = err.strip().splitlines()
    assert len(lines) == 1, f"expected one error line, got {err!r}"
    assert "error" in lines[0]
    for name in names:
        assert name in lines[0], f"{name!r} not named in {lines[0]!r}"
    assert "Traceback" not in err
    assert out == ""


def test_valid_structure_file_builds(tmp_path):
    # The files below differ from this one only in the defect they name.
    (tmp_path / "tri.toml").write_text(structure_text())
    code, out, err = run_cli("build", "tri.toml", "--assemblers", "2", "--deliverers", "2",
                             "--out", "run", "--json")
    assert code == 0, err
    summary = one_json_object(out)
    assert summary["completed"] and summary["parts_placed"] == 6


@pytest.mark.parametrize("case", sorted(BAD_STRUCTURES))
def test_bad_structure_file_is_refused(tmp_path, case):
    text, names = BAD_STRUCTURES[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    before = listing(tmp_path)
    code, out, err = run_cli("build", path.name, "--out", "run", "--json")
    assert_refused(code, out, err, [path.name, *names])
    assert not (tmp_path / "run").exists()
    assert listing(tmp_path) == before


def test_unknown_structure_name_lists_builtins(tmp_path):
    code, out, err = run_cli("build", "no-such-bridge", "--out", "run", "--json")
    assert_refused(code, out, err, ["no-such-bridge", *BUILTINS])
    assert listing(tmp_path) == []


BAD_FLAGS = {
    "assemblers-zero": (["--assemblers", "0"], "--assemblers"),
    "assemblers-word": (["--assemblers", "x"], "--assemblers"),
    "speed-negative": (["--speed", "-1"], "--speed"),
    "speed-nan": (["--speed", "nan"], "--speed"),
    "policy": (["--policy", "nope"], "--policy"),
    "world": (["--world", "nope"], "--world"),
    "seed-negative": (["--seed", "-3"], "--seed"),
    "order": (["--order", "upside-down"], "--order"),
}


def test_physics_refuses_free_order(tmp_path):
    """Free order would leave a link with nothing built to weld it to."""
    code, out, err = run_cli("build", "a-bridge-3d", "--world", "physics", "--order", "free",
                             "--out", "run", "--json")
    assert_refused(code, out, err, ["from the ground up only", "'free'",
                                    "auto, grounded or connected"])
    assert listing(tmp_path) == []


@pytest.mark.parametrize("case", sorted(BAD_FLAGS))
def test_bad_flag_exit_2_nothing_written(tmp_path, case):
    flags, name = BAD_FLAGS[case]
    code, out, err = run_cli("build", "a-bridge", *flags, "--out", "run", "--json")
    assert code == 2
    assert name in err and flags[1] in err
    assert "Traceback" not in err
    assert out == ""
    assert listing(tmp_path) == []


@pytest.mark.parametrize("case", sorted(BAD_FLAGS))
def test_bad_flag_one_error_line(tmp_path, case):
    flags, name = BAD_FLAGS[case]
    code, out, err = run_cli("build", "a-bridge", *flags, "--out", "run", "--json")
    assert_refused(code, out, err, [name])


def test_out_is_non_empty_non_run_folder(tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("keep me")
    before = listing(tmp_path)
    code, out, err = run_cli(*SMALL_BUILD, "--out", folder, "--json")
    assert_refused(code, out, err, ["--out", "mine"])
    assert listing(tmp_path) == before
    assert (folder / "notes.txt").read_text() == "keep me"


def test_out_is_a_file(tmp_path):
    (tmp_path / "file").write_text("x")
    code, out, err = run_cli(*SMALL_BUILD, "--out", tmp_path / "file", "--json")
    assert_refused(code, out, err, ["--out"])
    assert (tmp_path / "file").read_text() == "x"
    assert listing(tmp_path) == ["file"]


def test_out_below_a_file(tmp_path):
    (tmp_path / "file").write_text("x")
    code, out, err = run_cli(*SMALL_BUILD, "--out", tmp_path / "file" / "run", "--json")
    assert_refused(code, out, err, ["--out"])


def test_partition_bad_robots(tmp_path):
    code, out, _ = run_cli("partition", "a-bridge", "--robots", "0", "--json")
    assert code == 2 and out == ""
    assert listing(tmp_path) == []


def test_assembly_time_zero_is_allowed(tmp_path):
    # T_a = 0 is documented as valid ("non-negative"); the build then only waits for travel.
    code, out, err = run_cli(*SMALL_BUILD, "--assembly-time", "0", "--out", "run", "--json")
    assert code == 0, err
    assert one_json_object(out)["completed"] is True


@pytest.mark.parametrize("zero", ["0.00", "0e0"])
def test_assembly_time_zero_any_spelling(zero):
    code, _, err = run_cli(*SMALL_BUILD, "--assembly-time", zero, "--out", "run", "--json")
    assert code == 0, err


def test_nan_flag_values_never_reach_the_world():
    for flag in ("--comm-range", "--max-time", "--assembly-time"):
        code, out, err = run_cli(*SMALL_BUILD, flag, "nan", "--out", "run", "--json")
        assert code == 2 and flag in err and out == "", flag


@pytest.mark.parametrize(("flags", "names"), [
    (["--dim", "3"], ["--order connected", "dim 2", "dim 3"]),
    (["--assembly-time", "0"], ["T_a", "--assembly-time > 0"]),
])
def test_construction_in_order_refuses_what_it_cannot_reveal(tmp_path, flags, names):
    code, out, err = run_cli("build", "a-bridge-corner", "--order", "connected", *flags,
                             "--out", "run", "--json")
    assert_refused(code, out, err, names)
    assert listing(tmp_path) == []


def test_the_cli_offers_every_delivery_policy():
    from trussim.cli import POLICY_CHOICES
    from trussim.controllers.deliverer import POLICIES

    assert POLICY_CHOICES == POLICIES
