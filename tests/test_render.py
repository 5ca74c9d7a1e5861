"""Videos and pictures of runs: physics replays (MuJoCo, EGL), kinematic top-down views, CLI.

The physics fixture is a square truss with 2 + 2 robots driven by base velocities for 1.5 s
(recorded at 10 Hz): two hubs already welded in place, deliverer0 carrying a link on its
cradle. Videos are small (160x120) to keep the suite fast.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import imageio.v2 as imageio
import mujoco
import numpy as np
import pytest

import trussim
from trussim.controllers.messages import (
    ASSEMBLER_CODES,
    DELIVERER_CODES,
    AssemblerState,
    DelivererState,
)
from trussim.envs.states import (
    StateRecorder,
    Switch,
    WeldState,
    from_planes,
    read_states,
    write_states,
)
from trussim.envs.trace import write_trace
from trussim.envs.welds import WeldPool
from trussim.errors import ConfigError
from trussim.models.parts import mat_to_quat
from trussim.models.scene import build_scene
from trussim.models.truss import parse_structure
from trussim.render.commands import add_commands
from trussim.render.interp import QposInterpolator, bracket, slerp
from trussim.render.movie import render_run
from trussim.render.replay import PhysicsReplay, parse_camera
from trussim.render.runs import frame_times, open_run
from trussim.render.topdown import snapshot
from trussim.render.video import even_size, parse_size

SMALL = (160, 120)
SECONDS, HZ = 1.5, 10.0
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def square() -> dict:
    return {
        "name": "square",
        "link_types": {"side": {"length": 1.0, "tolerance": 0.005},
                       "diagonal": {"length": math.sqrt(2.0), "tolerance": 0.005}},
        "nodes": [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
        "grounded": [0, 1],
        "edges": [[0, 1, "side"], [1, 2, "side"], [2, 3, "side"], [0, 3, "side"],
                  [0, 2, "diagonal"]],
    }


def make_physics_run(folder: Path, seconds: float = SECONDS, hz: float = HZ) -> Path:
    """A physics run folder in the documented format, from real MuJoCo steps."""
    truss = parse_structure(square())
    scene = build_scene(truss, 2, 2)
    folder.mkdir(parents=True, exist_ok=True)
    m, d = scene.model, scene.make_data()
    pool = WeldPool(m, scene.welds.all)
    status = np.zeros(len(truss.slots), dtype=np.int8)
    for key in ("node:0", "node:1"):
        part, pose = scene.parts[key], scene.designed_pose(key)
        d.qpos[part.qpos_adr:part.qpos_adr + 3] = pose.pos
        d.qpos[part.qpos_adr + 3:part.qpos_adr + 7] = pose.quat
        mujoco.mj_forward(m, d)
        pool.attach_current(d, 0, part.body_id)
        status[truss.slot_index(key)] = 3
    carrier, link = scene.deliverers[0], scene.parts["edge:0-1"]
    mujoco.mj_forward(m, d)
    d.qpos[link.qpos_adr:link.qpos_adr + 3] = d.site_xpos[carrier.holder_site_id]
    d.qpos[link.qpos_adr + 3:link.qpos_adr + 7] = mat_to_quat(d.site_xmat[carrier.holder_site_id])
    mujoco.mj_forward(m, d)
    pool.attach_current(d, carrier.holder_body_id, link.body_id)
    status[truss.slot_index("edge:0-1")] = 1
    speeds = {scene.assemblers[0]: (0.5, 0.0, 0.0), scene.assemblers[1]: (0.0, 0.4, 0.0),
              scene.deliverers[0]: (-0.5, 0.3, 0.0), scene.deliverers[1]: (0.0, 0.0, 1.0)}
    for robot, v in speeds.items():
        for a, value in zip(robot.actuator_ids[:3], v, strict=True):
            d.ctrl[a] = value
    centres0 = np.array([[0.2, 0.5], [0.8, 0.5]])
    rows = []
    every = round(1.0 / (hz * m.opt.timestep))
    # recorded from here: the welds above are in the model and state the record starts from
    recorder = StateRecorder(m, d, substeps=1)
    (folder / "scene.mjb").write_bytes(recorder.scene_mjb)
    steps = round(seconds / m.opt.timestep) + 1
    for step in range(steps):
        if step % every == 0:
            late = d.time >= seconds / 2
            codes = [ASSEMBLER_CODES[AssemblerState.ASSEMBLING if late else AssemblerState.IDLE],
                     ASSEMBLER_CODES[AssemblerState.MOVING_ASSEMBLY],
                     DELIVERER_CODES[DelivererState.TO_ASSEMBLY],
                     DELIVERER_CODES[DelivererState.TO_SOURCE]]
            recorder.frame(step, d)
            rows.append({
                "t": d.time, "states": np.array(codes),
                "positions": np.array([d.qpos[list(r.base_qpos_adr[:2])]
                                       for r in scene.robot_indices]),
                "centres": centres0 + np.array([[0.0, 0.1], [0.0, -0.1]]) * d.time,
                "part_status": status.copy(), "slot_placed": status == 3})
        recorder.control(d.ctrl)
        mujoco.mj_step(m, d)
    write_states(recorder.arrays(), folder / "states.npz")
    write_trace({k: np.array([r[k] for r in rows]) for k in rows[0]}, folder / "trace.npz")
    (folder / "summary.json").write_text(json.dumps(
        {"structure": "square", "world": "physics", "completed": False,
         "parts_required": len(truss.slots), "parts_placed": 2}))
    (folder / "run.json").write_text(json.dumps(
        {"structure": truss.to_dict(), "structure_name": "square", "world": "physics",
         "config": {"dim": 2, "assemblers": 2, "deliverers": 2}}))
    (folder / "events.jsonl").write_text("")
    return folder


@pytest.fixture(scope="module")
def physics_run(tmp_path_factory) -> Path:
    return make_physics_run(tmp_path_factory.mktemp("physics") / "run")


@pytest.fixture(scope="module")
def kinematic_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("kinematic") / "run"
    trussim.build(parse_structure(square()), assemblers=2, deliverers=2, assembly_time=2.0,
                  out=out)
    return out


def read_video(path: Path) -> list[np.ndarray]:
    with imageio.get_reader(path, format="ffmpeg") as reader:
        return [np.asarray(f) for f in reader]


def digest(frames: list[np.ndarray]) -> str:
    h = hashlib.sha256()
    for f in frames:
        h.update(f.tobytes())
    return h.hexdigest()


def files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# -- physics replay -----------------------------------------------------------------------


def test_replay_writes_expected_frames_and_size(physics_run, tmp_path):
    out = tmp_path / "replay.mp4"
    result = render_run(physics_run, out, size=SMALL, fps=10, timelapse=1.0)
    expected = len(frame_times(0.0, SECONDS, 10.0, 1.0))
    assert expected == 16 and result.frames == expected
    frames = read_video(out)
    assert len(frames) == expected
    assert all(f.shape == (SMALL[1], SMALL[0], 3) for f in frames)
    assert files(tmp_path) == ["replay.mp4"]  # no temporary file left behind
    mask = os.umask(0)
    os.umask(mask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~mask  # not mkstemp's 0600


def test_timelapse_and_fps_set_the_frame_count(physics_run, tmp_path):
    result = render_run(physics_run, tmp_path / "fast.mp4", size=SMALL, fps=4, timelapse=0.5)
    assert result.frames == len(frame_times(0.0, SECONDS, 4.0, 0.5)) == 13
    assert len(read_video(tmp_path / "fast.mp4")) == 13


def test_frames_not_blank_and_robots_move(physics_run, tmp_path):
    out = tmp_path / "v.mp4"
    render_run(physics_run, out, size=SMALL, fps=10, timelapse=1.0)
    frames = read_video(out)
    body = slice(20, 90)  # rows between the caption band and the legend band at 160x120
    for f in frames:
        assert f[body].std() > 10.0, "a blank frame"
    assert np.abs(frames[-1][body].astype(int) - frames[0][body].astype(int)).mean() > 2.0
    # robots alone (no overlays, no caption): the picture changes because they drive
    rp = PhysicsReplay(open_run(physics_run), SMALL, parse_camera("overview"),
                       layers=frozenset(), caption=False)
    try:
        a, b = rp.frame(0.0), rp.frame(SECONDS)
        assert np.abs(a.astype(int) - b.astype(int)).mean() > 1.0
        assert np.array_equal(rp.frame(0.0), a)
    finally:
        rp.close()


def test_interpolated_frames_lie_between_records(physics_run):
    rp = PhysicsReplay(open_run(physics_run), SMALL, layers=frozenset(), caption=False)
    try:
        base = rp.marks[0].body_id  # assembler0 drives +x at 0.5 m/s
        xs = []
        for tau in (0.5, 0.55, 0.6):
            rp.apply(tau)
            xs.append(float(rp.data.xpos[base][0]))
        assert xs[0] < xs[1] < xs[2]
        assert xs[1] == pytest.approx((xs[0] + xs[2]) / 2, abs=1e-3)
    finally:
        rp.close()


def test_region_colours_differ_between_robots(physics_run):
    run = open_run(physics_run)
    views = {}
    for name, layers in (("plain", frozenset({"robots"})),
                         ("regions", frozenset({"robots", "regions"}))):
        rp = PhysicsReplay(run, (320, 240), parse_camera("top"), layers=layers, caption=False)
        try:
            views[name] = rp.frame(0.0).astype(int)
            if name == "regions":  # one fill colour per robot, from the shared palette
                scn = rp.renderer.scene
                tris = {tuple(np.round(scn.geoms[k].rgba[:3], 3)) for k in range(scn.ngeom)
                        if scn.geoms[k].type == mujoco.mjtGeom.mjGEOM_TRIANGLE}
                assert len(tris) == 2
        finally:
            rp.close()
    # the top camera looks down with world x to the right: centres at x 0.2 and 0.8 split
    # the square at x ~ 0.5, robot 0 (blue) on the left, robot 1 (orange) on the right
    diff = np.abs(views["regions"] - views["plain"]).sum(axis=2) > 12
    tinted = views["regions"]
    w = tinted.shape[1]
    left = tinted[:, : w // 2][diff[:, : w // 2]]
    right = tinted[:, w // 2:][diff[:, w // 2:]]
    assert len(left) > 200 and len(right) > 200
    lb, rb = left.mean(axis=0), right.mean(axis=0)
    assert rb[0] - rb[2] > lb[0] - lb[2] + 20, (lb, rb)  # right redder, left bluer


def test_replay_is_deterministic(physics_run, tmp_path):
    a, b = tmp_path / "a.mp4", tmp_path / "b.mp4"
    for out in (a, b):
        render_run(physics_run, out, size=SMALL, fps=10, timelapse=1.0, camera="orbit")
    assert digest(read_video(a)) == digest(read_video(b))


def test_cameras_follow_and_png_of_the_last_frame(physics_run, tmp_path):
    png = tmp_path / "last.png"
    render_run(physics_run, None, png=png, size=(200, 150), camera="follow:deliverer0")
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    img = imageio.imread(png)
    assert img.shape == (150, 200, 3) and img.std() > 10


def test_size_beyond_the_offscreen_buffer(physics_run, tmp_path):
    model = mujoco.MjModel.from_binary_path(str(physics_run / "scene.mjb"))
    w, h = model.vis.global_.offwidth + 64, model.vis.global_.offheight + 32
    png = tmp_path / "big.png"
    render_run(physics_run, None, png=png, size=(w, h))
    assert imageio.imread(png).shape == (h, w, 3)


def test_odd_sizes_are_rounded_up_with_a_notice(physics_run, tmp_path):
    notes: list[str] = []
    assert even_size(161, 120, notes.append) == (162, 120) and "161x120" in notes[0]
    result = render_run(physics_run, tmp_path / "odd.mp4", size=(161, 121), fps=5,
                        timelapse=1.0, notice=notes.append)
    assert result.size == (162, 122)
    assert read_video(tmp_path / "odd.mp4")[0].shape == (122, 162, 3)


def test_interpolation_lerps_and_slerps():
    q0 = np.array([[1.0, 0.0, 0.0, 0.0]])
    q1 = np.array([[math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]])  # 90 deg about z
    mid = slerp(q0, q1, 0.5)[0]
    assert mid == pytest.approx([math.cos(math.pi / 8), 0, 0, math.sin(math.pi / 8)], abs=1e-9)
    assert slerp(q0, -q1, 0.5)[0] == pytest.approx(mid, abs=1e-9)  # shortest arc
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='.1'/></body>"
        "<body><joint type='hinge'/><geom size='.1'/></body></worldbody></mujoco>")
    rec = np.array([[0, 0, 0, 1, 0, 0, 0, 0.0], [2, 0, 0, *q1[0], 1.0]])
    q = QposInterpolator(model, np.array([0.0, 1.0]), rec).at(0.5)
    assert q[:3] == pytest.approx([1, 0, 0]) and q[7] == pytest.approx(0.5)
    assert q[3:7] == pytest.approx(mid, abs=1e-9)
    assert bracket(np.array([0.0, 1.0]), -1.0) == (0, 0, 0.0)
    assert bracket(np.array([0.0, 1.0]), 5.0) == (1, 1, 0.0)


def test_the_switch_log_gives_the_welds_of_each_frame(physics_run, tmp_path):
    """Welds at a frame follow from the model the record starts from and the switch log: a
    weld made at tick 5 is there from the frame of tick 5 on, and going back to an earlier
    frame replays the log from the start."""
    rec = read_states(physics_run / "states.npz")
    model = mujoco.MjModel.from_binary_path(str(physics_run / "scene.mjb"))
    recorder = StateRecorder(model, mujoco.MjData(model), substeps=1)
    arrays = dict(np.load(physics_run / "states.npz"))
    arrays["ctrl"], arrays["qpos"] = rec.ctrl, rec.qpos
    free = int(np.flatnonzero(WeldState(model, rec).at(0)[0] == 0)[0])
    row = np.full(model.eq_data.shape[1], 7.0)
    model.eq_obj1id[free], model.eq_obj2id[free], model.eq_data[free] = 0, 1, row
    tick = int(rec.tick[5])
    recorder.weld(tick, Switch.STRUCTURE, free)
    recorder.weld(int(rec.tick[8]), Switch.RELEASE, free)
    log = recorder.arrays()
    arrays.update({k: log[k] for k in log if k.startswith("weld_")})
    folder = tmp_path / "run"
    folder.mkdir()
    for name in ("scene.mjb", "summary.json", "run.json", "trace.npz"):
        (folder / name).write_bytes((physics_run / name).read_bytes())
    write_states(arrays, folder / "states.npz")
    rp = PhysicsReplay(open_run(folder), SMALL, layers=frozenset(), caption=False)
    try:
        t = np.load(folder / "trace.npz")["t"]
        rp.apply(float(t[4]))
        assert not rp.data.eq_active[free] and not np.any(rp.model.eq_data[free] == 7.0)
        rp.apply(float(t[5]))
        assert rp.data.eq_active[free] and np.all(rp.model.eq_data[free] == 7.0)
        rp.apply(float(t[8]))
        assert not rp.data.eq_active[free]
        rp.apply(float(t[0]))  # going back replays the log from the start
        assert not np.any(rp.model.eq_data[free] == 7.0)
    finally:
        rp.close()


def test_real_physics_run_folder(tmp_path):
    """A run folder written by the physics world itself (a short, unfinished build)."""
    run = tmp_path / "run"
    trussim.build(parse_structure(square()), world="physics", assemblers=2, deliverers=2,
                  max_time=30.0, out=run)
    out = tmp_path / "real.mp4"
    result = render_run(run, out, size=SMALL, fps=5, timelapse=6.0)
    frames = read_video(out)
    assert len(frames) == result.frames >= 5
    assert all(f[20:90].std() > 10 for f in frames)
    assert np.abs(frames[-1][20:90].astype(int) - frames[0][20:90].astype(int)).mean() > 1.0


# -- refusals -----------------------------------------------------------------------------


def cli(*argv: str):
    """The render/plot subcommands on a bare parser, as trussim/cli.py mounts them."""
    parser = argparse.ArgumentParser(prog="trussim")
    handlers = add_commands(parser.add_subparsers(dest="command", required=True),
                            argparse.ArgumentDefaultsHelpFormatter)
    args = parser.parse_args(list(argv))
    lines: list[str] = []

    class Out:
        def write(self, s: str) -> None:
            lines.append(s)

    return handlers[args.command](args, Out()), "".join(lines)


@pytest.mark.parametrize(("flags", "needle"), [
    (["--size", "0x10"], "0x10"),
    (["--size", "abc"], "abc"),
    (["--fps", "0"], "--fps"),
    (["--fps", "abc"], "abc"),
    (["--timelapse", "-1"], "--timelapse"),
    (["--camera", "sideways"], "sideways"),
    (["--camera", "follow:assembler9"], "assembler9"),
    (["--quality", "ultra"], "ultra"),
])
def test_bad_flags_give_one_clear_error_and_no_file(physics_run, tmp_path, flags, needle):
    with pytest.raises(ConfigError) as err:
        cli("render", str(physics_run), "--out", str(tmp_path / "v.mp4"), "--quiet", *flags)
    message = str(err.value)
    assert needle in message and "\n" not in message
    assert files(tmp_path) == []


def test_bad_output_paths(physics_run, tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        cli("render", str(physics_run), "--out", str(tmp_path / "no" / "v.mp4"))
    with pytest.raises(ConfigError, match=r"\.mp4"):
        cli("render", str(physics_run), "--out", str(tmp_path / "v.avi"))
    with pytest.raises(ConfigError, match="--out"):
        cli("render", str(physics_run))
    assert files(tmp_path) == []


def test_unknown_camera_lists_the_presets(physics_run, tmp_path):
    with pytest.raises(ConfigError, match="overview, orbit, top, follow"):
        render_run(physics_run, tmp_path / "v.mp4", camera="sideways")
    with pytest.raises(ConfigError, match="assembler0, assembler1, deliverer0, deliverer1"):
        render_run(physics_run, tmp_path / "v.mp4", camera="follow:deliverer7")
    assert files(tmp_path) == []


def test_missing_folder_and_corrupt_states(physics_run, tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        cli("render", str(tmp_path / "nope"), "--out", str(tmp_path / "v.mp4"))
    broken = tmp_path / "broken"
    broken.mkdir()
    for name in ("scene.mjb", "summary.json", "run.json", "trace.npz"):
        (broken / name).write_bytes((physics_run / name).read_bytes())
    good = (physics_run / "states.npz").read_bytes()
    for label, data in (("garbage", b"not a zip file at all"), ("truncated", good[:300])):
        (broken / "states.npz").write_bytes(data)
        with pytest.raises(ConfigError, match=r"states\.npz") as err:
            cli("render", str(broken), "--out", str(tmp_path / "v.mp4"))
        assert "\n" not in str(err.value), label
    arrays = dict(np.load(physics_run / "states.npz"))
    arrays["ctrl"] = from_planes(arrays["ctrl"], np.float64)
    arrays["qpos"] = from_planes(arrays["qpos"], np.float32)[:, :-3]
    write_states(arrays, broken / "states.npz")
    with pytest.raises(ConfigError, match="nq"):
        render_run(broken, tmp_path / "v.mp4")
    assert files(tmp_path) == ["broken"]


def test_failure_mid_video_leaves_no_partial_file(physics_run, tmp_path, monkeypatch):
    calls = {"n": 0}
    real = PhysicsReplay.frame

    def flaky(self, tau, video_time=0.0):
        calls["n"] += 1
        if calls["n"] > 3:
            raise RuntimeError("disk on fire")
        return real(self, tau, video_time)

    monkeypatch.setattr(PhysicsReplay, "frame", flaky)
    with pytest.raises(RuntimeError, match="disk on fire"):
        render_run(physics_run, tmp_path / "v.mp4", size=SMALL, fps=10, timelapse=1.0)
    assert files(tmp_path) == []


def test_no_display_for_the_viewer(physics_run, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ConfigError, match="no display available"):
        cli("render", str(physics_run), "--viewer")


def test_viewer_loop_draws_overlays_into_the_user_scene(physics_run, monkeypatch):
    """With a display, --viewer plays the run in mujoco.viewer (faked here: no display)."""
    import contextlib

    import mujoco.viewer

    seen = {}

    class FakeHandle:
        def __init__(self, model, data):
            self.user_scn = mujoco.MjvScene(model, maxgeom=2000)
            self.cam = mujoco.MjvCamera()
            self.syncs = 0

        def is_running(self) -> bool:
            return self.syncs < 3

        def lock(self):
            return contextlib.nullcontext()

        def sync(self) -> None:
            self.syncs += 1
            seen["ngeom"] = self.user_scn.ngeom
            seen["lookat"] = self.cam.lookat.copy()

        def __enter__(self):
            return self

        def __exit__(self, *exc) -> None:
            return None

    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(mujoco.viewer, "launch_passive", FakeHandle)
    code, _ = cli("render", str(physics_run), "--viewer", "--camera", "follow:assembler0",
                  "--timelapse", "100")
    assert code == 0
    assert seen["ngeom"] > 20  # regions, robot markers, ghosts, the carried link
    assert np.linalg.norm(seen["lookat"]) > 0


def test_missing_egl_gives_one_install_hint(physics_run, tmp_path):
    script = ("import sys\nfrom trussim.errors import ConfigError\n"
              "from trussim.render.movie import render_run\n"
              "try:\n    render_run(sys.argv[1], sys.argv[2], size=(160, 120))\n"
              "except ConfigError as e:\n    print(e)\n    sys.exit(2)\n")
    env = dict(os.environ, MUJOCO_GL="egl", __EGL_VENDOR_LIBRARY_FILENAMES="/nonexistent.json")
    proc = subprocess.run([sys.executable, "-c", script, str(physics_run),
                           str(tmp_path / "v.mp4")], env=env, capture_output=True, text=True,
                          timeout=120)
    if proc.returncode == 0:
        pytest.skip("EGL still works without a vendor library on this machine")
    assert proc.returncode == 2, proc.stderr
    message = proc.stdout.strip()
    assert len(message.splitlines()) == 1
    assert "libegl1" in message and "MUJOCO_GL=osmesa" in message
    assert files(tmp_path) == []


def test_size_parsing():
    assert parse_size("640x480") == (640, 480)
    assert parse_size(" 1280 X 720 ") == (1280, 720)
    for bad in ("0x10", "abc", "640", "640x0", "-5x5", "99999x10"):
        with pytest.raises(ConfigError):
            parse_size(bad)


# -- kinematic runs -----------------------------------------------------------------------


def test_kinematic_topdown_video_and_png(kinematic_run, tmp_path):
    out, png = tmp_path / "k.mp4", tmp_path / "k.png"
    code, text = cli("render", str(kinematic_run), "--out", str(out), "--png", str(png),
                     "--size", "200x150", "--fps", "5", "--quiet")
    assert code == 0 and f"wrote {out}" in text and f"wrote {png}" in text
    frames = read_video(out)
    summary = json.loads((kinematic_run / "summary.json").read_text())
    end = summary["coverage_time"] + summary["construction_time"]
    from trussim.render.runs import auto_timelapse
    assert len(frames) == len(frame_times(0.0, end, 5.0, auto_timelapse(end)))
    assert frames[0].shape == (150, 200, 3)
    assert frames[len(frames) // 2].std() > 10
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 1.0
    img = imageio.imread(png)
    assert img.shape == (150, 200, 3)


def test_kinematic_snapshot_like_the_paper(kinematic_run, tmp_path):
    path = snapshot(kinematic_run, tmp_path / "snap.png", size=(660, 480))
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    img = imageio.imread(path)
    assert img.shape[:2] == (480, 660) and img[..., :3].std() > 20


def test_kinematic_runs_refuse_3d_cameras(kinematic_run, tmp_path):
    with pytest.raises(ConfigError, match="top-down"):
        render_run(kinematic_run, tmp_path / "k.mp4", camera="orbit")
    assert files(tmp_path) == []


def test_cli_mounted_in_trussim(tmp_path):
    from trussim import cli as trussim_cli

    code = trussim_cli.main(["render", str(tmp_path / "nope"), "--out", str(tmp_path / "v.mp4")])
    assert code == 2  # a missing run folder is bad input, answered by the mounted command
    assert "render" in trussim_cli.COMMANDS
    assert files(tmp_path) == []
