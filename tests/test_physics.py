"""The physics world: a scripted MuJoCo build of a 29-part portal by 2 + 2 robots.

One build (about a minute on 2 cores) feeds every test here: its final pose against the
golden file (never rewritten here: `python tests/update_golden.py` does that), its traces
against the gates and speed limits, its replay files.
"""

import json
import math
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from trussim.envs.ledger import CARRIED, DEPOT, HELD, PLACED
from trussim.envs.physics import GRASP_GATE, PLACE_ANGLE_GATE, PLACE_GATE, TOP_PART_SPEED

sys.path.insert(0, str(Path(__file__).resolve().parent))
from physics_case import GOLDEN, run_case


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    out = tmp_path_factory.mktemp("physics") / "run"
    summary, pose = run_case(out)
    return out, summary, pose


def test_the_portal_is_built_and_stands(build):
    _, s, _ = build
    assert s["completed"], s.get("reason")
    assert s["parts_placed"] == s["parts_required"] == 29 and s["parts_lost"] == 0
    assert s["max_position_error_mm"] <= 5.0
    assert s["max_angle_error_deg"] <= 2.0
    assert s["settle_movement_mm"] is not None and s["settle_movement_mm"] < 1.0
    for key in ("construction_time", "mean_delivery_travel", "initial_demand_deviation",
                "max_demand_deviation"):
        assert key in s
    # every part came from the depot, 4 m in front: the deliverers drove far
    assert s["mean_delivery_travel"] > 29 * 4.0 / 2


def test_final_pose_matches_the_golden_file(build):
    _, _, pose = build
    golden = json.loads(GOLDEN.read_text())
    assert set(pose) == set(golden)
    for key, want in golden.items():
        got = pose[key]
        assert got["placed"] and got["body"] == want["body"], key
        assert np.allclose(got["position"], want["position"], atol=1e-6), key
        assert np.allclose(got["quaternion"], want["quaternion"], atol=1e-5), key
        assert got["position_error_m"] <= PLACE_GATE, key
        assert got["angle_error_deg"] <= 2.0, key
        assert np.allclose(got["designed_position"], want["designed_position"], atol=1e-12)


def test_run_folder_holds_the_replay_files(build):
    out, _, pose = build
    for name in ("summary.json", "timing.json", "run.json", "events.jsonl", "trace.npz",
                 "final_pose.json", "states.npz", "scene.mjb"):
        assert (out / name).is_file(), name
    model = mujoco.MjModel.from_binary_path(str(out / "scene.mjb"))
    data = mujoco.MjData(model)
    states = np.load(out / "states.npz")
    assert states["qpos"].shape[1] == model.nq
    data.qpos[:] = states["qpos"][-1]
    mujoco.mj_kinematics(model, data)
    for key, entry in pose.items():
        body = model.body(entry["body"]).id
        assert np.allclose(data.xpos[body], entry["position"], atol=1e-5), key
    timing = json.loads((out / "timing.json").read_text())
    assert timing["steps_per_s"] > 0


def test_events_respect_the_gates(build):
    out, _, _ = build
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    kinds = [e["event"] for e in events]
    assert kinds.count("placed") == 29
    for e in events:
        if e["event"] in ("pickup", "handover"):
            assert e["gate_mm"] <= 1e3 * GRASP_GATE, e
        if e["event"] == "placed":
            assert e["position_error_mm"] <= 1e3 * PLACE_GATE, e
            assert e["angle_error_deg"] <= PLACE_ANGLE_GATE, e
        if e["event"] == "return":  # let go at its own dispenser, not wherever it was
            assert e["offset_mm"] <= 1e3 * GRASP_GATE, e
    assert sorted(e["slot"] for e in events if e["event"] == "placed") == sorted(
        json.loads((out / "final_pose.json").read_text()))


def test_assembly_starts_where_the_base_faces_its_slot(build):
    """Every placement starts at a place to stand chosen for its slot: the slot lies ahead of
    the base, within arm's reach. (Once an assembler started from where it had waited for
    the part, facing away, when its agent decided in the tick before the world pointed the
    base at the new place.)"""
    out, _, _ = build
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    final = json.loads((out / "final_pose.json").read_text())
    starts = [e for e in events if e["event"] == "assembling"]
    assert len(starts) >= 29
    for e in starts:
        x, y, yaw = e["base"]
        slot = np.array(final[e["slot"]]["designed_position"][:2])
        ahead = slot - (x, y)
        heading = np.array([math.cos(yaw), math.sin(yaw)])
        assert ahead @ heading > 0.5 * np.linalg.norm(ahead), e  # within 60 deg of ahead
        assert np.linalg.norm(ahead) < 1.5, e


def test_parts_move_only_as_fast_as_robots_carry_them(build):
    out, _, _ = build
    states = np.load(out / "states.npz")
    model = mujoco.MjModel.from_binary_path(str(out / "scene.mjb"))
    data = mujoco.MjData(model)
    pose = json.loads((out / "final_pose.json").read_text())
    bodies = [model.body(entry["body"]).id for entry in pose.values()]
    positions = []
    for q in states["qpos"]:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        positions.append(data.xpos[bodies].copy())
    positions = np.array(positions)
    dt = np.diff(states["t"])
    step = np.linalg.norm(np.diff(positions, axis=0), axis=2).max(axis=1)
    assert np.all(step <= TOP_PART_SPEED * dt + 0.01)
    assert step.max() > 0.01  # parts did travel


def test_every_part_is_somewhere_at_every_frame(build):
    out, _, _ = build
    status = np.load(out / "states.npz")["part_status"]
    assert np.isin(status, (DEPOT, CARRIED, HELD, PLACED)).all()
    placed = (status == PLACED).sum(axis=1)
    assert (np.diff(placed) >= 0).all() and placed[0] == 0 and placed[-1] == 29
    assert ((status == CARRIED).sum(axis=1) <= 2).all()  # two deliverers
    assert ((status == HELD).sum(axis=1) <= 2).all()  # two assemblers


def test_weld_log_replays_the_weld_state(build):
    out, _, _ = build
    s = np.load(out / "states.npz")
    assert len(s["weld_tick"]) >= 29 * 2
    assert (np.diff(s["weld_tick"]) >= 0).all()
    kinds = set(s["weld_kind"].tolist())
    assert {"cradle", "hand", "structure", "release"} <= kinds
    # at the end every part is held by at least one active weld
    active = s["eq_active"][-1]
    obj2 = s["eq_obj2id"][-1]
    model = mujoco.MjModel.from_binary_path(str(out / "scene.mjb"))
    pose = json.loads((out / "final_pose.json").read_text())
    for entry in pose.values():
        body = model.body(entry["body"]).id
        assert active[obj2 == body].any(), entry["body"]


def test_max_time_ends_the_run_with_a_complete_folder(tmp_path):
    from physics_case import STRUCTURE

    import trussim

    out = tmp_path / "short"
    s = trussim.build(STRUCTURE, world="physics", assemblers=2, deliverers=2, max_time=15.0,
                      out=out)
    assert not s["completed"] and s["reason"].startswith("max-time")
    assert (out / "states.npz").is_file() and (out / "final_pose.json").is_file()
    assert math.isfinite(s["simulated_time"])


@pytest.mark.slow
def test_a_bridge_3d_keeps_its_shape_while_it_grows(tmp_path):
    """The first 500 s of the 4 + 4 a-bridge-3d build (about 25 of 240 parts, a minute and a
    half): no fault and no stall, and the half-built truss stands where it was designed to
    the hundredth of a millimetre (with the compiler's weld softness it leaned centimetres and
    then blew up)."""
    import trussim

    s = trussim.build("a-bridge-3d", world="physics", assemblers=4, deliverers=4, seed=0,
                      max_time=500.0, out=tmp_path / "run")
    assert s["reason"].startswith("max-time"), s["reason"]
    assert s["parts_placed"] >= 20 and s["parts_lost"] == 0
    assert s["max_position_error_mm"] <= 0.1 and s["max_angle_error_deg"] <= 0.1
    assert s["max_placement_gate_error_mm"] <= 5.0
    events = [json.loads(x) for x in (tmp_path / "run" / "events.jsonl").read_text().splitlines()]
    assert all(e["offset_mm"] <= 1e3 * GRASP_GATE for e in events if e["event"] == "return")


@pytest.mark.slow
def test_the_whole_a_bridge_3d_is_built_and_stands(tmp_path):
    """`make demo`'s build, end to end (about 4 minutes): every one of the 240 parts placed
    within the gates, none lost, the finished bridge where it was designed to half a
    millimetre (0.03-0.1 mm measured), still 10 s later, and every slot of final_pose.json
    filled by its body."""
    import trussim

    s = trussim.build("a-bridge-3d", world="physics", assemblers=4, deliverers=4, seed=0,
                      max_time=9000.0, out=tmp_path / "run")
    assert s["completed"], s.get("reason")
    assert s["parts_placed"] == s["parts_required"] == 240 and s["parts_lost"] == 0
    assert s["max_placement_gate_error_mm"] <= 5.0
    assert s["max_position_error_mm"] <= 0.5 and s["max_angle_error_deg"] <= 0.1
    assert s["settle_movement_mm"] is not None and s["settle_movement_mm"] <= 0.1
    pose = json.loads((tmp_path / "run" / "final_pose.json").read_text())
    assert len(pose) == 240 and all(entry["placed"] for entry in pose.values())
    assert max(entry["position_error_m"] for entry in pose.values()) <= 5e-4
