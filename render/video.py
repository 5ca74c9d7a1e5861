"""MP4 writing (libx264, yuv420p via imageio-ffmpeg) and the checks on video options.

H.264 in yuv420p needs even frame sizes. An odd width or height is rounded up to the next even
number, with a notice (never silently resized by the encoder): the frames are rendered at the
rounded size, so nothing is scaled. Frames are written to a temporary file beside the target
and moved into place at the end, so a failed render leaves no partial video.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from trussim.errors import ConfigError
from trussim.render.files import publish

MIN_SIDE, MAX_SIDE = 16, 8192
MAX_FPS = 240.0
SIZE_RE = re.compile(r"^\s*(\d+)\s*[xX×]\s*(\d+)\s*$")


def parse_size(text: str) -> tuple[int, int]:
    """'WxH' -> (W, H); ConfigError naming the value and the valid range otherwise."""
    m = SIZE_RE.match(str(text))
    if not m:
        raise ConfigError(f"--size {text!r}: expected WIDTHxHEIGHT in pixels, e.g. 640x480")
    w, h = int(m.group(1)), int(m.group(2))
    for what, v in (("width", w), ("height", h)):
        if not MIN_SIDE <= v <= MAX_SIDE:
            raise ConfigError(f"--size {text!r}: {what} {v} is outside {MIN_SIDE}..{MAX_SIDE}")
    return w, h


def even_size(w: int, h: int, notice: Callable[[str], None] | None = None) -> tuple[int, int]:
    """Round odd sides up to even (yuv420p), telling ``notice`` when anything changed."""
    ew, eh = w + (w % 2), h + (h % 2)
    if (ew, eh) != (w, h) and notice is not None:
        notice(f"note: --size {w}x{h} rounded to {ew}x{eh} (H.264 yuv420p needs even sides)")
    return ew, eh


def check_fps(fps: float) -> float:
    fps = float(fps)
    if not (math.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise ConfigError(f"--fps {fps:g}: must be a number in (0, {MAX_FPS:g}]")
    return fps


def check_timelapse(x: float | None) -> float | None:
    if x is None:
        return None
    x = float(x)
    if not (math.isfinite(x) and x > 0):
        raise ConfigError(f"--timelapse {x:g}: must be a positive number of sim seconds per "
                          "video second")
    return x


def check_out_file(path: str | os.PathLike, suffixes: tuple[str, ...], flag: str) -> Path:
    """An output file whose folder exists and whose name ends in one of ``suffixes``."""
    path = Path(path)
    if path.suffix.lower() not in suffixes:
        raise ConfigError(f"{flag} {path}: the file name must end in {' or '.join(suffixes)}")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ConfigError(f"{flag} {path}: folder {parent} does not exist")
    if path.is_dir():
        raise ConfigError(f"{flag} {path}: is a folder, not a file")
    return path


class Mp4Writer:
    """Frames in, an MP4 at ``path`` out; a temporary file until :meth:`close` succeeds."""

    def __init__(self, path: str | os.PathLike, size: tuple[int, int], fps: float,
                 preset: str = "veryfast", crf: int = 20):
        import imageio_ffmpeg

        self.path = Path(path)
        self.size = size
        if size[0] % 2 or size[1] % 2:
            raise ConfigError(f"frame size {size[0]}x{size[1]} is odd; use even_size first")
        fd, tmp = tempfile.mkstemp(suffix=".mp4", prefix=f".{self.path.stem}.",
                                   dir=self.path.parent if str(self.path.parent) else ".")
        os.close(fd)
        self.tmp = Path(tmp)
        self.frames = 0
        self._gen = imageio_ffmpeg.write_frames(
            str(self.tmp), size, fps=fps, codec="libx264", pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p", quality=None, macro_block_size=2, ffmpeg_log_level="error",
            output_params=["-preset", preset, "-crf", str(crf), "-threads", "1"])
        self._gen.send(None)

    def write(self, frame: np.ndarray) -> None:
        w, h = self.size
        if frame.shape != (h, w, 3) or frame.dtype != np.uint8:
            raise ValueError(f"frame {frame.shape} {frame.dtype}, expected ({h}, {w}, 3) uint8")
        self._gen.send(np.ascontiguousarray(frame))
        self.frames += 1

    def close(self) -> Path:
        try:
            self._gen.close()
            publish(self.tmp, self.path)
        except BaseException:
            self.tmp.unlink(missing_ok=True)
            raise
        return self.path

    def abort(self) -> None:
        with contextlib.suppress(Exception):  # the encoder may be dead: we only clean up
            self._gen.close()
        self.tmp.unlink(missing_ok=True)

    def __enter__(self) -> Mp4Writer:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def save_png(frame: np.ndarray, path: str | os.PathLike) -> Path:
    """Write an RGB frame as PNG via a temporary file in the same folder."""
    from PIL import Image

    path = Path(path)
    fd, tmp = tempfile.mkstemp(suffix=".png", prefix=f".{path.stem}.",
                               dir=path.parent if str(path.parent) else ".")
    os.close(fd)
    try:
        Image.fromarray(frame).save(tmp, format="PNG")
        publish(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
