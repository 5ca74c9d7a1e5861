"""Replaying a physics run folder with ``mujoco.Renderer``: poses only, never ``mj_step``.

Per video frame at sim time tau: qpos interpolated from ``states.npz``
(:mod:`trussim.render.interp`), welds (``eq_active``, ``eq_obj1id/2id``, ``eq_data``) of the
nearest earlier record, then ``mj_kinematics`` + ``mj_comPos`` + ``mj_camlight`` (all a
picture needs; no dynamics), the scene, the overlays of :mod:`trussim.render.overlays`, and
the caption. Identical inputs give identical frames.

Default quality ``fast``: MSAA, shadows and reflections off and primitives tessellated
16 x 8 instead of 28 x 16 (the CPU rasteriser, llvmpipe, spends its time on triangles and
samples); ``high`` keeps the model's settings and turns shadows and reflections on.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from trussim.envs.states import WeldState, check_model
from trussim.errors import ConfigError
from trussim.models.density import target_density
from trussim.render.caption import Captioner
from trussim.render.figures import voronoi_cells
from trussim.render.interp import QposInterpolator, earlier_index, lerp_rows
from trussim.render.overlays import (
    GeomSink,
    built_slots,
    draw_carried,
    draw_ghosts,
    draw_regions,
    draw_removals,
    draw_robots,
    part_layout,
    robot_marks,
)
from trussim.render.runs import Run
from trussim.render.style import FAILED_CODE, RELEASED_SHOW, legend_entries

QUALITIES = ("fast", "high")
LAYERS = frozenset({"regions", "robots", "ghosts", "carried", "removals"})
CAMERA_PRESETS = ("overview", "orbit", "top", "follow:<robot>")
ORBIT_PERIOD = 24.0
"""Video seconds per turn of the orbit camera."""
FOLLOW_DISTANCE = 4.0


FAST_SLICES, FAST_STACKS = 16, 8
"""Tessellation of spheres, capsules and cylinders in ``fast`` quality (MuJoCo's default
28 x 16): at 640x480 it looks the same and renders about 2.3x faster on llvmpipe."""


def apply_fast_quality(model: mujoco.MjModel) -> None:
    """MSAA off and coarser primitives; call before the Renderer (the GL context) is made.
    Shadows and reflections are scene flags, switched off on the Renderer's scene."""
    q = model.vis.quality
    q.offsamples = 0
    q.numslices = min(int(q.numslices), FAST_SLICES)
    q.numstacks = min(int(q.numstacks), FAST_STACKS)


def gl_error(exc: BaseException) -> ConfigError:
    from trussim.render import GL_BACKEND

    why = f"{type(exc).__name__}: {exc}"
    if GL_BACKEND is None:
        return ConfigError(
            f"cannot open an offscreen OpenGL context ({why}): mujoco was imported before "
            "MUJOCO_GL was set, so it uses GLFW, which needs a display; set MUJOCO_GL=egl in "
            "the environment (or import trussim.render before mujoco)")
    return ConfigError(
        f"cannot open an offscreen OpenGL context (MUJOCO_GL={GL_BACKEND!r}: {why}); install "
        "EGL and Mesa (Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri) or install "
        "OSMesa (libosmesa6) and set MUJOCO_GL=osmesa")


@dataclass(frozen=True)
class CameraSpec:
    name: str
    robot: str | None = None


def parse_camera(text: str) -> CameraSpec:
    """'overview', 'orbit', 'top' or 'follow:<robot>' (syntax only; robots are checked later)."""
    text = str(text).strip()
    if text in ("overview", "orbit", "top"):
        return CameraSpec(text)
    m = re.fullmatch(r"follow:((?:assembler|deliverer)\d+)", text)
    if m:
        return CameraSpec("follow", m.group(1))
    raise ConfigError(f"--camera {text!r}: choose one of {', '.join(CAMERA_PRESETS)} "
                      "(e.g. follow:assembler0)")


def load_model(path: Path) -> mujoco.MjModel:
    try:
        return mujoco.MjModel.from_binary_path(str(path))
    except Exception as exc:  # MuJoCo reports a bad file as ValueError or its own error
        raise ConfigError(f"{path}: not a readable MuJoCo model ({exc})") from None


class PhysicsReplay:
    """Frames of one physics run at any sim time (a frame source for the movie writer)."""

    def __init__(self, run: Run, size: tuple[int, int] = (640, 480),
                 camera: CameraSpec | None = None, quality: str = "fast",
                 layers: frozenset[str] = LAYERS, caption: bool = True):
        if quality not in QUALITIES:
            raise ConfigError(f"--quality {quality!r}: choose one of {', '.join(QUALITIES)}")
        self.run = run
        self.size = size
        self.quality = quality
        unknown = set(layers) - LAYERS
        if unknown:
            raise ConfigError(f"unknown overlay layers {sorted(unknown)}; layers: "
                              f"{', '.join(sorted(LAYERS))}")
        self.layers = frozenset(layers)
        self.camera_spec = camera or CameraSpec("overview")
        model = load_model(run.scene_path)
        states = run.states()
        where = run.path / "states.npz"
        check_model(states.recorded, model, where)
        self.welds = WeldState(model, states.recorded)
        model.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        self.model, self.states = model, states
        self.data = mujoco.MjData(model)
        self.interp = QposInterpolator(model, states.t, states.qpos)
        self.t0, self.t1 = float(states.t[0]), float(states.t[-1])
        self.apply(self.t0)
        self.marks = robot_marks(model, self.data)
        self.n_assemblers = sum(mk.kind == "assembler" for mk in self.marks)
        self._check_shapes(where)
        self.layout = None
        truss = run.truss
        if truss is not None:
            self.layout = part_layout(model, truss)
            ps = states.part_status
            if self.layout is not None and ps is not None and \
                    ps.shape[1] != len(self.layout.body):
                raise ConfigError(f"{where}: part_status has {ps.shape[1]} columns, the "
                                  f"scene has {len(self.layout.body)} parts")
        self.total = int(run.summary.get("parts_required")
                         or (len(truss.slots) if truss is not None else 0)
                         or (0 if states.part_status is None else states.part_status.shape[1]))
        self.bounds = self._region_bounds(truss)
        self._reconfiguration(run)
        #: robot state column -> when it failed (the run's summary)
        columns = {f"{mk.kind}{mk.index}": mk.column for mk in self.marks}
        self.failed_at = {columns[f["robot"]]: float(f["at"])
                          for f in run.summary.get("failures") or () if f["robot"] in columns}
        self._check_camera()
        self.captioner = Captioner(*size, self._legend()) if caption else None
        self._renderer: mujoco.Renderer | None = None
        self._top: tuple[np.ndarray, float] | None = None
        self._cells_key: bytes | None = None
        self._cells: list[np.ndarray] = []

    def _reconfiguration(self, run: Run) -> None:
        """A reconfiguration run: the slots of the structure to build (the only ghosts),
        those to empty, and when each was emptied (events.jsonl's removals)."""
        rb = run.reconfiguration if self.layout is not None else None
        self.goal = self.to_remove = None
        self.removals: list[tuple[float, int]] = []
        if rb is None or len(rb.union.slots) != len(self.layout.slot_pos):
            return
        self.goal = np.zeros(len(rb.union.slots), dtype=bool)
        self.goal[list(rb.goal)] = True
        self.to_remove = self.goal.copy()
        self.to_remove[:] = False
        self.to_remove[list(rb.start - rb.goal)] = True
        index = {s.key: k for k, s in enumerate(rb.union.slots)}
        self.removals = [(float(e["t"]), index[e["slot"]]) for e in run.events()
                         if e.get("event") == "removed" and e.get("slot") in index]
        #: a source built first in the run: its parts are to come out only once it stands
        self.removing_from = float((run.summary.get("reconfiguration") or {}).get(
            "first_build_time") or 0.0)

    # -- checks ------------------------------------------------------------------------

    def _check_shapes(self, where: Path) -> None:
        st = self.states
        n_robots = len(self.marks)
        if st.robot_states is not None and st.robot_states.shape[1] != n_robots:
            raise ConfigError(f"{where}: robot_states has {st.robot_states.shape[1]} columns, "
                              f"the model has {n_robots} robots")
        if st.centres is not None and (st.centres.shape[1] != self.n_assemblers
                                       or st.centres.shape[2] < 2):
            raise ConfigError(f"{where}: centres has shape {st.centres.shape[1:]} per frame; "
                              f"expected ({self.n_assemblers}, 2)")

    def robot_names(self) -> list[str]:
        return [f"{mk.kind}{mk.index}" for mk in self.marks]

    def _check_camera(self) -> None:
        spec = self.camera_spec
        if spec.name == "follow":
            names = self.robot_names()
            if spec.robot not in names:
                raise ConfigError(f"--camera follow:{spec.robot}: no such robot in this run; "
                                  f"robots: {', '.join(names) or 'none'}")
            self._follow = next(mk for mk in self.marks if f"{mk.kind}{mk.index}" == spec.robot)

    def _region_bounds(self, truss) -> tuple[np.ndarray, np.ndarray] | None:
        if truss is not None:
            site = target_density(truss, 2).site
            return site.lower[:2], site.upper[:2]
        if self.states.centres is None:
            return None
        c = self.states.centres.reshape(-1, self.states.centres.shape[2])[:, :2]
        return c.min(axis=0) - 2.0, c.max(axis=0) + 2.0

    def _legend(self) -> list:
        rs = self.states.robot_states
        if rs is None:
            return []
        na = self.n_assemblers
        failed = [FAILED_CODE] if self.failed_at else []
        return [("assemblers", legend_entries("assembler", [*rs[:, :na].ravel(), *failed]),
                 "o"),
                ("deliverers", legend_entries("deliverer", rs[:, na:].ravel()), "s")]

    def _codes(self, codes: np.ndarray, t: float) -> np.ndarray:
        """The recorded state codes, a failed robot's shown as failed from its failure on."""
        if not self.failed_at:
            return codes
        codes = codes.copy()
        for column, at in self.failed_at.items():
            if t >= at:
                codes[column] = FAILED_CODE
        return codes

    # -- state ---------------------------------------------------------------------------

    def apply(self, tau: float) -> int:
        """Put the recorded state at sim time tau into data (and the weld targets into the
        model); returns the index of the nearest earlier record."""
        st, m, d = self.states, self.model, self.data
        d.qpos[:] = self.interp.at(tau)
        i = earlier_index(st.t, tau)
        d.eq_active[:], m.eq_obj1id[:], m.eq_obj2id[:], m.eq_data[:] = self.welds.at(i)
        d.time = tau
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_camlight(m, d)
        return i

    def decorate(self, scene: mujoco.MjvScene, tau: float, i: int) -> None:
        """Append the overlays for sim time tau (record i) to ``scene``."""
        st, on = self.states, self.layers
        sink = GeomSink(scene)
        if "regions" in on and st.centres is not None and self.bounds is not None:
            centres = lerp_rows(st.centres, st.t, tau)[:, :2]
            # (the regions of the live assemblers: a failed one's is absorbed, Fig. 5)
            live = [i for i in range(len(centres)) if self.failed_at.get(i, np.inf) > tau]
            key = np.round(centres[live], 4).tobytes()
            if key != self._cells_key:
                cells = dict(zip(live, voronoi_cells(*self.bounds, centres[live]),
                                 strict=True))
                self._cells = [cells.get(i, np.zeros((0, 2))) for i in range(len(centres))]
                self._cells_key = key
            draw_regions(sink, self._cells, centres)
        if "robots" in on:
            codes = None if st.robot_states is None else self._codes(st.robot_states[i],
                                                                      float(st.t[i]))
            draw_robots(sink, self.data, self.marks, codes)
        built = None if self.layout is None else built_slots(self.layout, self.data)
        if self.layout is not None and "ghosts" in on:
            # (a reconfiguration's ghosts are the structure it builds, not the old one)
            draw_ghosts(sink, self.layout, built if self.goal is None else built | ~self.goal,
                        line_width=max(1.0, self.size[1] / 320))
        if self.to_remove is not None and "removals" in on and tau >= self.removing_from:
            left = self.to_remove.copy()  # (a part in a hand still near its slot is out)
            left[[k for t, k in self.removals if t <= tau]] = False
            draw_removals(sink, self.layout, self.data, left, built,
                          [k for t, k in self.removals if t <= tau < t + RELEASED_SHOW])
        if self.layout is not None and "carried" in on:
            draw_carried(sink, self.layout, self.data,
                         None if st.part_status is None else st.part_status[i])

    # -- pictures ------------------------------------------------------------------------

    def prepare(self) -> None:
        """Open the GL context now, so a missing EGL fails before any file is opened."""
        _ = self.renderer

    @property
    def renderer(self) -> mujoco.Renderer:
        if self._renderer is None:
            w, h = self.size
            vis = self.model.vis
            vis.global_.offwidth = max(int(vis.global_.offwidth), w)
            vis.global_.offheight = max(int(vis.global_.offheight), h)
            if self.quality == "fast":
                apply_fast_quality(self.model)
            try:
                r = mujoco.Renderer(self.model, h, w)
            except Exception as exc:  # no EGL/OSMesa/display: one clear message
                raise gl_error(exc) from None
            on = self.quality == "high"
            r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = on
            r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = on
            self._renderer = r
            # the first render with a camera differs by 1 in a few pixels from the next ones
            # (measured on llvmpipe): spend it here, so frame 0 is what a re-render gives
            r.update_scene(self.data, self.camera(0.0))
            r.render()
        return self._renderer

    def camera(self, video_time: float) -> mujoco.MjvCamera:
        m = self.model
        cam = mujoco.MjvCamera()
        spec = self.camera_spec
        if spec.name == "overview":
            cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "overview")
            if cid >= 0:
                cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
                cam.fixedcamid = cid
                return cam
        mujoco.mjv_defaultFreeCamera(m, cam)
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        if spec.name == "top":  # a map: orthographic, straight down, +y up the picture
            centre, height = self._top_view()
            m.vis.global_.fovy = height  # an orthographic free camera's view height (m)
            cam.orthographic = 1
            cam.lookat[:] = [centre[0], centre[1], 0.0]
            cam.distance = 2.0 * m.stat.extent + 5.0
            cam.elevation = -90.0
            cam.azimuth = 90.0
        elif spec.name == "orbit":
            cam.lookat[:] = m.stat.center
            cam.distance = 1.9 * m.stat.extent
            cam.elevation = -28.0
            cam.azimuth = 90.0 + 360.0 * video_time / ORBIT_PERIOD
        elif spec.name == "follow":
            cam.lookat[:] = self.data.xpos[self._follow.body_id] + [0.0, 0.0, 0.6]
            cam.distance = FOLLOW_DISTANCE
            cam.elevation = -30.0
            cam.azimuth = 120.0
        return cam

    def _top_view(self) -> tuple[np.ndarray, float]:
        """Centre and view height (m) of the map camera: the site (the model's statistics
        box: structure and depot) and the regions' box, clear of the caption bands."""
        if self._top is None:
            m = self.model
            half = m.stat.extent / np.sqrt(2.0)
            lo, hi = m.stat.center[:2] - half, m.stat.center[:2] + half
            if self.bounds is not None:
                lo, hi = np.minimum(lo, self.bounds[0]), np.maximum(hi, self.bounds[1])
            w, h = self.size
            top, bottom = ((self.captioner.top_height, self.captioner.bottom_height)
                           if self.captioner is not None else (0, 0))
            free = max(0.3, 1.0 - (top + bottom) / h)
            height = 1.04 * max((hi[1] - lo[1]) / free, (hi[0] - lo[0]) * h / w)
            centre = (lo + hi) / 2 + [0.0, (top - bottom) / 2 * height / h]
            self._top = (centre, float(height))
        return self._top

    def caption_text(self, tau: float, i: int) -> str:
        placed = int(self.states.parts_placed[i])
        if self.to_remove is not None:  # (a reconfiguration: what stands, what came out)
            out = sum(t <= tau for t, _ in self.removals)
            return (f"{self.run.name}   t = {tau:.1f} s   standing {placed}, "
                    f"taken out {out}/{int(self.to_remove.sum())}")
        return f"{self.run.name}   t = {tau:.1f} s   parts placed {placed}/{self.total}"

    def frame(self, tau: float, video_time: float = 0.0) -> np.ndarray:
        r = self.renderer
        i = self.apply(tau)
        r.update_scene(self.data, self.camera(video_time))
        self.decorate(r.scene, tau, i)
        img = r.render()
        if self.captioner is not None:
            img = self.captioner.apply(img, self.caption_text(tau, i))
        return img

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def view(replay: PhysicsReplay, timelapse: float) -> None:
    """Play the run in ``mujoco.viewer`` (passive) at ``timelapse`` sim seconds per second,
    with the overlays in the viewer's user scene; returns when the window is closed."""
    import time

    if not has_display():
        raise ConfigError("--viewer: no display available (DISPLAY and WAYLAND_DISPLAY are "
                          "unset); write a video with --out FILE.mp4 instead")
    import mujoco.viewer

    try:
        handle = mujoco.viewer.launch_passive(replay.model, replay.data)
    except Exception as exc:
        raise ConfigError(f"--viewer: cannot open the MuJoCo viewer ({exc})") from None
    moving = replay.camera_spec.name in ("orbit", "follow")
    with handle as v:
        start = time.perf_counter()
        first = True
        while v.is_running():
            wall = time.perf_counter() - start
            tau = min(replay.t0 + wall * timelapse, replay.t1)
            with v.lock():
                i = replay.apply(tau)
                if first or moving:  # fixed presets once: the mouse may take over after
                    _copy_camera(replay.camera(wall), v.cam)
                    first = False
                v.user_scn.ngeom = 0
                replay.decorate(v.user_scn, tau, i)
            v.sync()
            time.sleep(1.0 / 60.0)


def _copy_camera(src: mujoco.MjvCamera, dst: mujoco.MjvCamera) -> None:
    dst.type, dst.fixedcamid = src.type, src.fixedcamid
    dst.lookat[:] = src.lookat
    dst.distance, dst.azimuth, dst.elevation = src.distance, src.azimuth, src.elevation
