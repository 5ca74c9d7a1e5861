"""One entry point for videos and stills of any run folder: :func:`render_run`.

Physics runs are replayed in MuJoCo (:mod:`trussim.render.replay`), kinematic runs drawn
top-down with matplotlib (:mod:`trussim.render.topdown`); both are frame sources sampled at
sim times ``t0 + k * timelapse / fps`` (:func:`trussim.render.runs.frame_times`). Every option
is checked before the first frame, and the MP4 exists only once it is complete.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from trussim.errors import ConfigError
from trussim.render.runs import auto_timelapse, frame_times, open_run
from trussim.render.video import (
    Mp4Writer,
    check_fps,
    check_out_file,
    check_timelapse,
    even_size,
    save_png,
)

DEFAULT_SIZE = (640, 480)
DEFAULT_FPS = 30.0


class FrameSource(Protocol):
    t0: float
    t1: float
    size: tuple[int, int]

    def prepare(self) -> None: ...

    def frame(self, tau: float, video_time: float = 0.0) -> np.ndarray: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class MovieResult:
    kind: str
    video: Path | None
    png: Path | None
    frames: int
    size: tuple[int, int]
    fps: float
    timelapse: float
    wall_s: float


def _stderr(line: str) -> None:
    sys.stderr.write(line + "\n")


def open_source(run, size: tuple[int, int], camera: str, quality: str) -> FrameSource:
    if run.kind == "physics":
        from trussim.render.replay import PhysicsReplay, parse_camera

        return PhysicsReplay(run, size, parse_camera(camera), quality)
    from trussim.render.topdown import TopDown

    if camera not in ("overview", "top"):
        from trussim.render.replay import parse_camera

        parse_camera(camera)  # a bad name gets the full list of presets
        raise ConfigError(f"--camera {camera}: a kinematic run is drawn top-down; only "
                          "overview and top apply (orbit and follow need a physics run)")
    return TopDown(run, size)


def render_run(run_dir: str | os.PathLike, out: str | os.PathLike | None = None, *,
               png: str | os.PathLike | None = None, size: tuple[int, int] = DEFAULT_SIZE,
               fps: float = DEFAULT_FPS, timelapse: float | None = None,
               camera: str = "overview", quality: str = "fast",
               progress: Callable[[float], None] | None = None,
               notice: Callable[[str], None] | None = _stderr) -> MovieResult:
    """Write the run as an MP4 (``out``) and/or its last frame as a PNG (``png``)."""
    if out is None and png is None:
        raise ConfigError("nothing to write: give --out FILE.mp4 and/or --png FILE.png")
    run = open_run(run_dir)
    out_path = None if out is None else check_out_file(out, (".mp4",), "--out")
    png_path = None if png is None else check_out_file(png, (".png",), "--png")
    fps = check_fps(fps)
    timelapse = check_timelapse(timelapse)
    size = even_size(*size, notice=notice) if out_path is not None else size
    wall0 = time.perf_counter()
    source = open_source(run, size, camera, quality)
    try:
        source.prepare()
        lapse = timelapse or auto_timelapse(source.t1 - source.t0)
        times = frame_times(source.t0, source.t1, fps, lapse)
        last = None
        if out_path is not None:
            with Mp4Writer(out_path, size, fps) as writer:
                for k, tau in enumerate(times):
                    last = source.frame(float(tau), k / fps)
                    writer.write(last)
                    if progress is not None:
                        progress((k + 1) / len(times))
        if png_path is not None:
            if last is None or times[-1] != source.t1:
                last = source.frame(source.t1, (len(times) - 1) / fps)
            save_png(last, png_path)
    finally:
        source.close()
    return MovieResult(kind=run.kind, video=out_path, png=png_path,
                       frames=len(times) if out_path is not None else 0, size=size, fps=fps,
                       timelapse=lapse, wall_s=time.perf_counter() - wall0)
