"""Run folders: deterministic, complete, self-consistent, and written all at once or not at all."""

from __future__ import annotations

import dataclasses
import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

import trussim
from trussim.api import build
from trussim.envs.kinematic import KinematicConfig
from trussim.envs.ledger import CARRIED, DEPOT, HELD, LOST, PLACED
from trussim.envs.runfolder import write_run_folder
from trussim.errors import ConfigError
from trussim.models.truss import load_structure, parse_structure

STRUCTURE = "a-bridge"
NA, ND = 3, 3
ASSEMBLY_TIME = 5.0
RUN_FILES = {"summary.json", "timing.json", "run.json", "events.jsonl", "trace.npz"}
BYTE_IDENTICAL = ("summary.json", "events.jsonl", "trace.npz", "run.json")
TRACE_KEYS = {"t", "positions", "states", "masses", "demand", "demand_by_type", "H", "centres",
              "part_status"}


def small_build(out: Path, seed: int = 0) -> dict:
    return build(STRUCTURE, assemblers=NA, deliverers=ND, assembly_time=ASSEMBLY_TIME,
                 seed=seed, out=out)


def everything_under(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Seed 0 twice (different parents and names), seed 1 once."""
    root = tmp_path_factory.mktemp("runs")
    folders = {"a": root / "one" / "first", "b": root / "two" / "second", "c": root / "seed1"}
    (root / "one").mkdir()
    (root / "two").mkdir()
    summaries = {k: small_build(p, seed=1 if k == "c" else 0) for k, p in folders.items()}
    return folders, summaries


@pytest.fixture(scope="module")
def run_a(runs):
    folders, summaries = runs
    folder = folders["a"]
    trace = dict(np.load(folder / "trace.npz"))
    events = [json.loads(line) for line in (folder / "events.jsonl").read_text().splitlines()]
    return folder, summaries["a"], trace, events


@pytest.fixture(scope="module")
def truss():
    return load_structure(STRUCTURE)


# -- determinism ------------------------------------------------------------------------------


def test_same_seed_gives_identical_bytes(runs):
    folders, summaries = runs
    assert summaries["a"] == summaries["b"]
    for name in BYTE_IDENTICAL:
        a, b = (folders["a"] / name).read_bytes(), (folders["b"] / name).read_bytes()
        assert a == b, f"{name} differs between two seed-0 builds"
    assert {p.name for p in folders["a"].iterdir()} == RUN_FILES


def test_different_seed_gives_different_trace(runs):
    folders, summaries = runs
    assert summaries["c"]["seed"] == 1 and summaries["a"]["seed"] == 0
    a = np.load(folders["a"] / "trace.npz")
    c = np.load(folders["c"] / "trace.npz")
    assert (folders["a"] / "trace.npz").read_bytes() != (folders["c"] / "trace.npz").read_bytes()
    first = a["coverage_positions"][0]
    assert first.shape == c["coverage_positions"][0].shape
    assert not np.allclose(first, c["coverage_positions"][0]), "seed does not move the robots"
    assert (folders["a"] / "events.jsonl").read_bytes() != \
        (folders["c"] / "events.jsonl").read_bytes()


# -- contents ---------------------------------------------------------------------------------


def test_run_json(run_a, truss):
    folder, _, _, _ = run_a
    run = json.loads((folder / "run.json").read_text())
    assert run["seed"] == 0
    assert run["world"] == "kinematic"
    assert run["structure_name"] == STRUCTURE
    expected = dataclasses.asdict(KinematicConfig(assemblers=NA, deliverers=ND,
                                                  assembly_time=ASSEMBLY_TIME))
    assert run["config"] == json.loads(json.dumps(expected))  # (tuples are JSON lists)
    assert run["config"]["failures"] == [] and run["config"]["spares"] == 0
    versions = run["versions"]
    assert versions["trussim"] == trussim.__version__
    assert versions["numpy"] == np.__version__
    assert {"scipy", "python"} <= set(versions)
    again = parse_structure(run["structure"])
    assert np.array_equal(again.nodes, truss.nodes)
    assert again.edges == truss.edges and again.edge_types == truss.edge_types


def test_summary_and_timing_files(run_a):
    folder, summary, _, _ = run_a
    on_disk = json.loads((folder / "summary.json").read_text())
    assert on_disk == summary
    assert not [k for k in on_disk if "wall" in k or "clock" in k]
    timing = json.loads((folder / "timing.json").read_text())
    assert timing["wall_s"] > 0 and timing["coverage_wall_s"] >= 0
    assert timing["wall_s"] == pytest.approx(timing["coverage_wall_s"]
                                             + timing["construction_wall_s"])


def test_trace_keys_and_shapes(run_a, truss):
    _, summary, trace, _ = run_a
    assert set(trace) >= TRACE_KEYS
    T = trace["t"].shape[0]
    assert trace["t"].shape == (T,) and T >= 2
    nslots = len(truss.slots)
    ntypes = len(truss.part_types)
    assert trace["positions"].shape == (T, NA + ND, 2)
    assert trace["states"].shape == (T, NA + ND)
    assert trace["masses"].shape == (T, NA)
    assert trace["demand"].shape == (T, NA)
    assert trace["demand_by_type"].shape == (T, NA, ntypes)
    assert np.array_equal(trace["demand_by_type"].sum(axis=2), trace["demand"])
    assert trace["H"].shape == (T,)
    assert trace["centres"].shape == (T, NA, 2)
    assert trace["part_status"].shape == (T, nslots)
    assert np.all(np.diff(trace["t"]) >= 0)
    # the first frame is the deployment; construction starts when the first coverage ends
    assert trace["t"][0] == 0.0
    assert trace["t"][-1] == pytest.approx(summary["coverage_time"]
                                           + summary["construction_time"])
    for key in TRACE_KEYS:
        assert np.all(np.isfinite(trace[key])), key


def test_trace_conserves_parts(run_a):
    _, summary, trace, _ = run_a
    status = trace["part_status"]
    assert set(np.unique(status).tolist()) <= {DEPOT, CARRIED, HELD, PLACED, LOST}
    counts = np.stack([(status == s).sum(axis=1) for s in (DEPOT, CARRIED, HELD, PLACED, LOST)],
                      axis=1)
    assert np.all(counts.sum(axis=1) == summary["parts_required"])
    placed = counts[:, 3]
    assert np.all(np.diff(placed) >= 0), "a placed part came out of the structure"
    assert placed[0] == 0 and placed[-1] == summary["parts_required"]
    assert np.all(counts[:, 1] <= ND) and np.all(counts[:, 2] <= NA)
    assert np.all(counts[:, 4] == 0)
    if "slot_placed" in trace:
        assert np.array_equal(trace["slot_placed"].sum(axis=1), placed)


def test_events_every_part_picked_handed_placed(run_a, truss):
    _, summary, _, events = run_a
    times = [e["t"] for e in events]
    assert times == sorted(times), "event times go backwards"
    where: dict[int, str] = {}  # part -> "carried by deliverer j" / "held by assembler i" / ...
    part_type: dict[int, str] = {}
    assembling: dict[str, tuple[str, float]] = {}  # assembler -> (slot, start time)
    placed_parts: list[int] = []
    placed_slots: list[str] = []
    for e in events:
        kind, robot = e["event"], e["robot"]
        if kind == "pickup":
            assert where.get(e["part"], "depot") == "depot", e
            assert robot.startswith("deliverer")
            where[e["part"]] = robot
            part_type.setdefault(e["part"], e["type"])
            assert part_type[e["part"]] == e["type"]
        elif kind == "return":
            assert where.get(e["part"]) == robot, e
            where[e["part"]] = "depot"
        elif kind == "handover":
            assert where.get(e["part"]) == robot, e
            assert e["to"].startswith("assembler") and part_type[e["part"]] == e["type"]
            where[e["part"]] = e["to"]
        elif kind == "assembling":
            assert robot not in assembling, e
            assembling[robot] = (e["slot"], e["t"])
        elif kind == "placed":
            assert where.get(e["part"]) == robot, e
            slot, start = assembling.pop(robot)
            assert e["slot"] == slot
            assert e["t"] - start == pytest.approx(ASSEMBLY_TIME, abs=1e-6)
            assert truss.slots[truss.slot_index(slot)].part_type == e["type"] == \
                part_type[e["part"]]
            where[e["part"]] = "placed"
            placed_parts.append(e["part"])
            placed_slots.append(slot)
        else:
            pytest.fail(f"unknown event {e}")
    assert not assembling
    assert len(placed_parts) == summary["parts_required"] == len(truss.slots)
    assert sorted(placed_parts) == list(range(len(truss.slots))), "a part placed twice or never"
    assert Counter(placed_slots) == Counter(s.key for s in truss.slots)
    assert set(where.values()) == {"placed"}
    handovers = sum(e["event"] == "handover" for e in events)
    assert handovers == summary["deliveries"] == len(truss.slots)


# -- all at once or not at all -----------------------------------------------------------------


def half_writer(folder: Path) -> None:
    (folder / "summary.json").write_text("{}\n")
    raise RuntimeError("writer failed halfway")


def test_failing_writer_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError, match="halfway"):
        write_run_folder(tmp_path / "run", half_writer)
    assert everything_under(tmp_path) == []


def test_failing_writer_keeps_the_old_run(tmp_path):
    out = tmp_path / "run"
    write_run_folder(out, lambda f: (f / "summary.json").write_text('{"old": 1}\n'))
    with pytest.raises(RuntimeError):
        write_run_folder(out, half_writer)
    assert everything_under(tmp_path) == ["run", "run/summary.json"]
    assert json.loads((out / "summary.json").read_text()) == {"old": 1}


def test_failing_writer_leaves_no_parent_folders(tmp_path):
    with pytest.raises(RuntimeError):
        write_run_folder(tmp_path / "a" / "b" / "run", half_writer)
    assert everything_under(tmp_path) == []


def test_rewrite_replaces_folder(tmp_path):
    out = tmp_path / "run"

    def first(folder: Path) -> None:
        (folder / "summary.json").write_text('{"n": 1}\n')
        (folder / "timing.json").write_text("{}\n")  # a run's own file the second lacks

    write_run_folder(out, first)
    write_run_folder(out, lambda f: (f / "summary.json").write_text('{"n": 2}\n'))
    assert everything_under(tmp_path) == ["run", "run/summary.json"]
    assert json.loads((out / "summary.json").read_text()) == {"n": 2}


def test_rebuild_into_existing_run_folder(tmp_path):
    out = tmp_path / "run"
    small_build(out, seed=0)
    first = (out / "trace.npz").read_bytes()
    summary = small_build(out, seed=1)
    assert {p.name for p in tmp_path.iterdir()} == {"run"}, "temp folders left beside the run"
    assert {p.name for p in out.iterdir()} == RUN_FILES
    assert json.loads((out / "summary.json").read_text()) == summary
    assert json.loads((out / "run.json").read_text())["seed"] == 1
    assert (out / "trace.npz").read_bytes() != first


def test_into_empty_existing_folder(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    write_run_folder(out, lambda f: (f / "summary.json").write_text("{}\n"))
    assert everything_under(tmp_path) == ["run", "run/summary.json"]


def test_refuses_foreign_folder_before_running(tmp_path, monkeypatch):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep")
    ran = []
    monkeypatch.setattr("trussim.api.KinematicWorld.run", lambda self: ran.append(1))
    with pytest.raises(ConfigError, match="not a run folder"):
        small_build(out)
    assert not ran, "the build ran before the output folder was checked"
    with pytest.raises(ConfigError):
        write_run_folder(out, lambda f: (f / "summary.json").write_text("{}\n"))
    assert everything_under(tmp_path) == ["mine", "mine/notes.txt"]
