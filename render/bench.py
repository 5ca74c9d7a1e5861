"""Rendering speed: the full replay pipeline against a bare ``mujoco.Renderer``.

Both render the same scene (a-bridge-3d, 4 + 4 robots, every part in the depot or the
structure) at the same size with the same camera and quality (MSAA, shadows and reflections
off, the ``fast`` tessellation; the bare renderer is also timed with MuJoCo's default
tessellation). The pipeline adds state interpolation, the overlays, the caption and H.264
encoding, and its time includes loading the run and opening the GL context.
Printed with the ratio; nothing is asserted. The run folder is synthetic (poses written
directly, no physics stepped), so the figure does not depend on the physics world.
"""

from __future__ import annotations

import json
import math
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from trussim.controllers.messages import ASSEMBLER_CODES, DELIVERER_CODES


def synthetic_run(folder: Path, structure: str = "a-bridge-3d", assemblers: int = 4,
                  deliverers: int = 4, seconds: float = 6.0, hz: float = 10.0) -> Path:
    """A physics-format run folder whose robots drive circles while the structure appears
    part by part at its designed poses (for benchmarks and looking at overlays)."""

    from trussim.envs.states import StateRecorder, write_states
    from trussim.envs.trace import write_trace
    from trussim.models.scene import build_scene
    from trussim.models.truss import load_structure

    truss = load_structure(structure)
    scene = build_scene(truss, assemblers, deliverers)
    folder.mkdir(parents=True, exist_ok=True)
    scene.save(folder / "scene.mjb")
    m, d = scene.model, scene.make_data()
    recorder = StateRecorder(m, d, substeps=1)
    home = d.qpos.copy()
    keys = [s.key for s in truss.slots]
    n = round(seconds * hz) + 1
    lo, hi = truss.nodes.min(axis=0), truss.nodes.max(axis=0)
    centres = np.column_stack([np.linspace(lo[0], hi[0], assemblers + 2)[1:-1],
                               np.full(assemblers, (lo[1] + hi[1]) / 2)])
    a_codes, d_codes = list(ASSEMBLER_CODES.values()), list(DELIVERER_CODES.values())
    rows = []
    for k in range(n):
        t = k / hz
        q = home.copy()
        for i, robot in enumerate(scene.robot_indices):
            ax, ay, ayaw = robot.base_qpos_adr
            phase = t * 0.6 + i
            q[ax] += 0.4 * math.sin(phase)
            q[ay] += 0.4 * (1.0 - math.cos(phase))
            q[ayaw] += 0.3 * math.sin(phase)
        placed = round(len(keys) * k / (n - 1) * 0.8)
        status = np.zeros(len(keys), dtype=np.int8)
        for j in range(placed):
            part = scene.parts[keys[j]]
            pose = scene.designed_pose(keys[j])
            q[part.qpos_adr:part.qpos_adr + 3] = pose.pos
            q[part.qpos_adr + 3:part.qpos_adr + 7] = pose.quat
            status[j] = 3
        d.qpos[:] = q
        recorder.frame(k, d)
        recorder.control(d.ctrl)
        rows.append({
            "t": t,
            "positions": np.array([[q[r.base_qpos_adr[0]], q[r.base_qpos_adr[1]]]
                                   for r in scene.robot_indices]),
            "states": np.array([a_codes[(k // 10 + i) % 4] for i in range(assemblers)]
                               + [d_codes[(k // 10 + i) % 4] for i in range(deliverers)]),
            "centres": centres + 0.2 * math.sin(t), "part_status": status,
            "slot_placed": status == 3})
    write_states(recorder.arrays(), folder / "states.npz")
    write_trace({key: np.array([r[key] for r in rows]) for key in rows[0]},
                folder / "trace.npz")
    (folder / "summary.json").write_text(json.dumps(
        {"structure": truss.name, "world": "physics", "parts_required": len(keys)}))
    (folder / "run.json").write_text(json.dumps(
        {"structure": truss.to_dict(), "structure_name": truss.name, "world": "physics",
         "config": {"dim": 2, "assemblers": assemblers, "deliverers": deliverers}}))
    return folder


def bare_fps(run_dir: Path, size: tuple[int, int], frames: int, coarse: bool = True) -> float:
    """update_scene + render of the recorded poses, nothing else: MSAA, shadows and
    reflections off, the overview camera; ``coarse``: the pipeline's tessellation too."""
    import mujoco

    from trussim.render.replay import apply_fast_quality
    from trussim.render.runs import open_run

    run = open_run(run_dir)
    model = mujoco.MjModel.from_binary_path(str(run.scene_path))
    states = run.states()
    data = mujoco.MjData(model)
    model.vis.quality.offsamples = 0
    if coarse:
        apply_fast_quality(model)
    w, h = size
    r = mujoco.Renderer(model, h, w)
    r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "overview")
    t = time.perf_counter()
    for k in range(frames):
        data.qpos[:] = states.qpos[k % len(states)]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        r.update_scene(data, cam)
        r.render()
    wall = time.perf_counter() - t
    r.close()
    return frames / wall


def run(out: Callable[[str], object] = print, size: tuple[int, int] = (640, 480),
        seconds: float = 4.0, quick: bool = False) -> dict[str, float]:
    """Print the figures (about 40 s; ``quick``: fewer frames, about 20 s)."""
    from trussim.render.movie import render_run

    if quick:
        seconds = min(seconds, 1.5)

    fps = 30.0
    with tempfile.TemporaryDirectory(prefix="trussim-render-bench-") as tmp:
        folder = synthetic_run(Path(tmp) / "run", seconds=seconds)
        frames = round(seconds * fps) + 1
        bare_fps(folder, size, 5)  # warm up: shader compilation, caches
        bare = bare_fps(folder, size, frames)
        fine = bare_fps(folder, size, frames, coarse=False)
        result = render_run(folder, Path(tmp) / "bench.mp4", size=size, fps=fps,
                            timelapse=1.0, notice=None)
        pipe = result.frames / result.wall_s
        top = topdown_fps(Path(tmp), size)
    w, h = size
    out(f"render a-bridge-3d 4+4 robots at {w}x{h} (MSAA, shadows, reflections off)")
    out(f"  bare mujoco.Renderer, default tessellation    {fine:7.1f} frames/s")
    out(f"  bare mujoco.Renderer, fast tessellation       {bare:7.1f} frames/s  "
        f"x{bare / fine:.2f}")
    out(f"  replay pipeline (overlays, caption, libx264)  {pipe:7.1f} frames/s  "
        f"x{pipe / bare:.2f} the bare renderer ({result.frames} frames)")
    out(f"  kinematic top-down (matplotlib Agg, libx264)  {top:7.1f} frames/s  "
        f"(a-bridge, 4+4 robots)")
    return {"bare_fps": bare, "bare_default_fps": fine, "pipeline_fps": pipe,
            "ratio": pipe / bare, "topdown_fps": top}


def topdown_fps(tmp: Path, size: tuple[int, int], frames: int = 60) -> float:
    """The kinematic top-down video of a small a-bridge build (build time not counted)."""
    from trussim.api import build
    from trussim.render.movie import render_run

    folder = tmp / "kinematic"
    build("a-bridge", assemblers=4, deliverers=4, out=folder)
    summary = json.loads((folder / "summary.json").read_text())
    end = summary["coverage_time"] + summary["construction_time"]
    result = render_run(folder, tmp / "topdown.mp4", size=size, fps=30.0,
                        timelapse=end / (frames - 1) * 30.0, notice=None)
    return result.frames / result.wall_s


if __name__ == "__main__":
    run()
