"""The physics world: a scripted MuJoCo build of a 29-part portal by 2 + 2 robots.

One build (about a minute on 2 cores) feeds every test here: its final pose against the
golden file (never rewritten here: `python tests/update_golden.py` does that), its traces
against the gates and speed limits, its replay files.
"""

import copy
import hashlib
import json
import math
import shutil
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from trussim.envs.final_pose import PoseTolerance, compare_final_poses, link_axis
from trussim.envs.ledger import CARRIED, DEPOT, HELD, PLACED
from trussim.envs.physics import PhysicsParams, top_part_speed
from trussim.envs.replay_run import replay_run_folder
from trussim.envs.states import WeldState, from_planes, read_states, write_states
from trussim.models.parts import quat_mul
from trussim.models.robots import BIT_GROUND

sys.path.insert(0, str(Path(__file__).resolve().parent))
from physics_case import BRIDGE, GOLDEN, STRUCTURE, run_case

PARAMS = PhysicsParams()
GRASP_GATE = PARAMS.handover.grasp_gate
PICKUP_GATE = PARAMS.docking.pickup_gate
PLACE_GATE = PARAMS.placement.gate
PLACE_ANGLE_GATE = PARAMS.placement.angle_gate_deg
TOP_PART_SPEED = top_part_speed(PARAMS)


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


#: What builds of the portal on different machines may disagree by. Measured across four
#: OpenBLAS kernels (Haswell, Prescott, Sandybridge, Nehalem; 2-core AMD EPYC:
#: `python docs/golden_spread.py`): 0.0013 mm of position and 0.00023 deg of link axis, while
#: those builds took 221-241 s and put other bodies on up to 18 of 29 slots. The tolerances
#: are 15 and 40 times that, and far below a fault a user would care about (a weld 0.5 mm
#: off).
GOLDEN_TOL = PoseTolerance(position_m=2e-5, axis_deg=0.01)


def test_final_pose_matches_the_golden_file(build):
    """The structure physically (per slot: part type, position, unsigned link axis), not
    which body fills a slot nor a link's roll: those differ between machines."""
    _, _, pose = build
    golden = json.loads(GOLDEN.read_text())
    assert compare_final_poses(pose, golden, GOLDEN_TOL) == []
    for key, got in pose.items():
        assert got["position_error_m"] <= PLACE_GATE, key
        assert got["angle_error_deg"] <= 2.0, key
        assert np.allclose(got["designed_position"], golden[key]["designed_position"],
                           atol=1e-12)


def _turned(quat, axis, degrees: float) -> list[float]:
    """quat turned by `degrees` about the world `axis`."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    half = math.radians(degrees) / 2
    return quat_mul(np.r_[math.cos(half), math.sin(half) * axis], np.asarray(quat)).tolist()


def _links(pose: dict) -> list[str]:
    return sorted(k for k in pose if k.startswith("edge:"))


def test_the_golden_comparison_sees_a_wrong_build(build):
    """Sharp where the structure differs: a weld 0.5 mm off, a link tilted 1 degree, a part
    on another slot's place, a part of the wrong type."""
    _, _, pose = build
    golden = json.loads(GOLDEN.read_text())
    a, b = _links(golden)[:2]
    wrong = copy.deepcopy(pose)
    wrong[a]["position"] = np.add(pose[a]["position"], [0.0, 5e-4, 0.0]).tolist()
    found = compare_final_poses(wrong, golden, GOLDEN_TOL)
    assert len(found) == 1 and found[0].startswith(f"{a}: 0.5")
    wrong = copy.deepcopy(pose)
    across = np.cross(link_axis(pose[a]["quaternion"]), [0.0, 0.2, 1.0])
    wrong[a]["quaternion"] = _turned(pose[a]["quaternion"], across, 1.0)
    assert len(compare_final_poses(wrong, golden, GOLDEN_TOL)) == 1
    wrong = copy.deepcopy(pose)
    wrong[a], wrong[b] = copy.deepcopy(pose[b]), copy.deepcopy(pose[a])
    assert len(compare_final_poses(wrong, golden, GOLDEN_TOL)) >= 2
    wrong = copy.deepcopy(pose)
    wrong[a]["type"] = "hub" if wrong[a]["type"] != "hub" else "side"
    assert len(compare_final_poses(wrong, golden, GOLDEN_TOL)) == 1


def test_the_golden_comparison_ignores_the_symmetries_of_a_part(build):
    """A link rolled about its own axis or turned end for end, and another body of the same
    type on a slot, are the same structure."""
    _, _, pose = build
    golden = json.loads(GOLDEN.read_text())
    a, b = _links(golden)[:2]
    same = copy.deepcopy(pose)
    axis = link_axis(pose[a]["quaternion"])
    same[a]["quaternion"] = _turned(pose[a]["quaternion"], axis, 71.0)
    same[a]["body"] = pose[b]["body"]
    across = np.cross(link_axis(pose[b]["quaternion"]), [0.0, 0.2, 1.0])
    same[b]["quaternion"] = _turned(pose[b]["quaternion"], across, 180.0)
    assert compare_final_poses(same, golden, GOLDEN_TOL) == []


def test_run_folder_holds_the_replay_files(build):
    out, _, pose = build
    for name in ("summary.json", "timing.json", "run.json", "events.jsonl", "trace.npz",
                 "final_pose.json", "states.npz", "scene.mjb"):
        assert (out / name).is_file(), name
    model = mujoco.MjModel.from_binary_path(str(out / "scene.mjb"))
    data = mujoco.MjData(model)
    states = read_states(out / "states.npz")
    assert states.qpos.shape[1] == model.nq
    data.qpos[:] = states.qpos[-1]
    mujoco.mj_kinematics(model, data)
    for key, entry in pose.items():
        body = model.body(entry["body"]).id
        assert np.allclose(data.xpos[body], entry["position"], atol=1e-5), key
    timing = json.loads((out / "timing.json").read_text())
    assert timing["steps_per_s"] > 0
    info = json.loads((out / "run.json").read_text())
    assert info["machine"]["cpu"] and info["machine"]["blas"][0]["core_type"]


def test_scene_mjb_is_the_model_the_first_step_saw(build):
    """Saved before the run changed it: no part is solid for robot bases yet (placing a part
    makes it so), and every weld row is as the scene was built."""
    out, _, pose = build
    model = mujoco.MjModel.from_binary_path(str(out / "scene.mjb"))
    parts = [model.body(e["body"]).id for e in pose.values()]
    geoms = [g for g in range(model.ngeom)
             if model.geom_bodyid[g] in parts and model.geom_contype[g]]
    assert geoms and all(model.geom_conaffinity[g] == BIT_GROUND for g in geoms)
    from trussim.models.scene import build_scene
    from trussim.models.truss import load_structure

    fresh = build_scene(load_structure(STRUCTURE), 2, 2).model
    assert np.array_equal(model.eq_data, fresh.eq_data)
    assert np.array_equal(model.eq_obj1id, fresh.eq_obj1id)


def test_the_run_replays_bit_for_bit_from_its_folder(build):
    out, _, _ = build
    done = replay_run_folder(out, check=True)
    assert done.result.first_mismatch is None, done.result
    assert done.result.frames_checked == len(read_states(out / "states.npz"))
    assert done.simulated_s > 200


def test_replay_check_finds_a_changed_control(build, tmp_path):
    """The check is sharp: one control of one tick changed in the record is found, at the
    first recorded frame after it."""
    out, _, _ = build
    copy_dir = tmp_path / "run"
    shutil.copytree(out, copy_dir)
    arrays = dict(np.load(out / "states.npz"))
    ctrl = from_planes(arrays["ctrl"], np.float64)
    tick = 1203
    ctrl[tick, 0] += 1e-3
    arrays["ctrl"] = ctrl
    arrays["qpos"] = from_planes(arrays["qpos"], np.float32)
    write_states(arrays, copy_dir / "states.npz")
    done = replay_run_folder(copy_dir, check=True)
    assert done.result.first_mismatch == 1205  # the next 10 Hz frame (every 5 ticks)


def test_no_array_is_stored_twice(build):
    out, _, _ = build
    seen: dict[bytes, str] = {}
    for name in ("states.npz", "trace.npz"):
        with np.load(out / name) as z:
            for key in z.files:
                a = z[key]
                if a.size <= 1:
                    continue
                raw = hashlib.sha256(a.tobytes()).digest()
                assert raw not in seen, (f"{name}:{key}", seen.get(raw))
                seen[raw] = f"{name}:{key}"


def test_events_respect_the_gates(build):
    out, _, _ = build
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    kinds = [e["event"] for e in events]
    assert kinds.count("placed") == 29
    for e in events:
        if e["event"] == "pickup":
            assert e["gate_mm"] <= 1e3 * PICKUP_GATE, e
        if e["event"] == "handover":
            assert e["gate_mm"] <= 1e3 * GRASP_GATE, e
        if e["event"] == "placed":
            assert e["position_error_mm"] <= 1e3 * PLACE_GATE, e
            assert e["angle_error_deg"] <= PLACE_ANGLE_GATE, e
        if e["event"] == "return":  # let go at its own dispenser, not wherever it was
            assert e["offset_mm"] <= 1e3 * PICKUP_GATE, e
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
    states = read_states(out / "states.npz")
    t = np.load(out / "trace.npz")["t"]
    model = mujoco.MjModel.from_binary_path(str(out / "scene.mjb"))
    data = mujoco.MjData(model)
    pose = json.loads((out / "final_pose.json").read_text())
    bodies = [model.body(entry["body"]).id for entry in pose.values()]
    positions = []
    for q in states.qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        positions.append(data.xpos[bodies].copy())
    positions = np.array(positions)
    dt = np.diff(t)
    step = np.linalg.norm(np.diff(positions, axis=0), axis=2).max(axis=1)
    assert np.all(step <= TOP_PART_SPEED * dt + 0.01)
    assert step.max() > 0.01  # parts did travel


def test_every_part_is_somewhere_at_every_frame(build):
    out, _, _ = build
    status = np.load(out / "trace.npz")["part_status"]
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
    model = mujoco.MjModel.from_binary_path(str(out / "scene.mjb"))
    states = read_states(out / "states.npz")
    active, _, obj2, _ = WeldState(model, states).at(len(states) - 1)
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


@pytest.fixture(scope="module")
def bridge_builds(request):
    """`make demo`'s whole a-bridge-3d build for two seeds (physics_case.BridgeBuilds),
    started by conftest.py when the suite began."""
    builds = request.config.stash.get(BRIDGE, None)
    if builds is None:  # collected some other way: start them now
        from physics_case import BridgeBuilds

        builds = BridgeBuilds(request.getfixturevalue("tmp_path_factory").mktemp("bridge"))
        request.addfinalizer(builds.stop)
    return builds.results()


@pytest.mark.slow
def test_every_a_bridge_3d_build_keeps_its_parts_and_its_shape(bridge_builds):
    """What holds for every seed on every machine, finished or not: no fault, no part lost,
    every placed part within the gates and, once welded, where it was designed to half a
    millimetre (0.03-0.1 mm measured), and final_pose.json agreeing with the summary."""
    for seed, (s, pose, events) in bridge_builds.items():
        assert not s.get("reason", "").startswith("fault"), (seed, s["reason"])
        assert s["parts_lost"] == 0 and s["parts_required"] == 240, seed
        assert s["max_placement_gate_error_mm"] <= 5.0, seed
        assert s["max_position_error_mm"] <= 0.5 and s["max_angle_error_deg"] <= 0.1, seed
        placed = [e for e in pose.values() if e["placed"]]
        assert len(placed) == s["parts_placed"], seed
        assert max(e["position_error_m"] for e in placed) <= 5e-4, seed
        assert sum(e["event"] == "placed" for e in events) == s["parts_placed"], seed
        assert all(e["offset_mm"] <= 1e3 * PICKUP_GATE for e in events
                   if e["event"] == "return")
        if s["completed"]:
            assert s["settle_movement_mm"] is not None and s["settle_movement_mm"] <= 0.1


@pytest.mark.slow
def test_a_bridge_3d_builds_complete_as_a_distribution(bridge_builds):
    """The build is chaotic: one seed may stall on another CPU. Measured here: seeds 0-7
    all completed (session 4) and both of these. Claimed over the two seeds: at least one
    completes, and together they place at least 90 % of the parts."""
    summaries = [s for s, _, _ in bridge_builds.values()]
    assert sum(s["completed"] for s in summaries) >= 1, [s.get("reason") for s in summaries]
    assert np.mean([s["parts_placed"] / s["parts_required"] for s in summaries]) >= 0.9
