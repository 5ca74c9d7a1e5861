"""The ``trussim render`` and ``trussim plot`` subcommands, for trussim/cli.py to mount::

    handlers = add_commands(sub, fmt)   # in make_parser: sub = parser.add_subparsers(...)
    COMMANDS.update(handlers)           # name -> handler(args, out) -> exit code

Every flag is checked by the handler and refused with one :class:`ConfigError` (exit code 2
in the CLI) before anything is written. Heavy modules (mujoco, matplotlib) load only when a
handler runs; MUJOCO_GL defaults to ``egl`` before mujoco can be imported.
"""

from __future__ import annotations

import argparse
import os
import stat
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from trussim.errors import ConfigError
from trussim.limits import Limits, limits_help, parse_limit_flags
from trussim.paths import check_output_file, check_output_folder, text_path

os.environ.setdefault("MUJOCO_GL", "egl")

Handler = Callable[[argparse.Namespace, object], int]
EXIT_OK = 0


def add_commands(subparsers, formatter_class=argparse.HelpFormatter) -> dict[str, Handler]:
    """Add ``render`` and ``plot`` to an argparse subparsers object; name -> handler."""
    render = subparsers.add_parser(
        "render", formatter_class=formatter_class,
        help="a run folder as a video: MuJoCo replay (physics) or top-down (kinematic)",
        description="Render a run folder. Physics runs (scene.mjb + states.npz) are replayed "
                    "in MuJoCo with the algorithm drawn in (Voronoi regions, robot states, "
                    "ghosts of the unbuilt structure, carried parts); kinematic runs are drawn "
                    "top-down like the paper's figures.")
    render.add_argument("run_dir", metavar="RUN_DIR", help="a run folder")
    render.add_argument("--out", metavar="FILE.mp4", help="write the video here (H.264)")
    render.add_argument("--png", metavar="FILE", help="write the final frame as a PNG")
    render.add_argument("--camera", default="overview",
                        help="overview, orbit, top or follow:<robot> (e.g. follow:assembler0);"
                             " physics runs only, except overview/top")
    render.add_argument("--size", default="640x480", metavar="WxH",
                        help="frame size in pixels (odd sides are rounded up to even)")
    render.add_argument("--fps", default="30", help="video frames per second")
    render.add_argument("--timelapse", default="auto", metavar="X",
                        help="sim seconds per video second; auto: the run in about 20 s "
                             "(never slower than real time)")
    render.add_argument("--quality", default="fast",
                        help="fast: no MSAA, shadows or reflections; high: all on (slow on CPU)")
    render.add_argument("--viewer", action="store_true",
                        help="play the run in the interactive MuJoCo viewer (needs a display)")
    render.add_argument("--quiet", action="store_true", help="no progress bar")
    render.add_argument("--limit", action="append", metavar="KEY=VALUE",
                        default=argparse.SUPPRESS, help=limits_help())

    plot = subparsers.add_parser(
        "plot", formatter_class=formatter_class,
        help="time plots of a run: region masses, demand, cost H, parts placed",
        description="Write masses.png, demand.png, cost.png and parts_placed.png (those the "
                    "run folder has data for) into a folder.")
    plot.add_argument("run_dir", metavar="RUN_DIR", help="a run folder")
    plot.add_argument("--out", required=True, metavar="DIR", help="folder for the PNGs")
    plot.add_argument("--limit", action="append", metavar="KEY=VALUE",
                      default=argparse.SUPPRESS, help=limits_help())
    return {"render": render_command, "plot": plot_command}


def _number(flag: str, text: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        raise ConfigError(f"{flag} {text!r}: expected a number") from None


def _timelapse(text: str) -> float | None:
    if str(text).strip().lower() == "auto":
        return None
    from trussim.render.video import check_timelapse

    return check_timelapse(_number("--timelapse", text))


def progress_bar(stream=None) -> Callable[[float], None]:
    stream = stream or sys.stderr

    def show(fraction: float) -> None:
        width = 30
        filled = round(width * fraction)
        stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {100 * fraction:5.1f}%")
        if fraction >= 1.0:
            stream.write("\n")
        stream.flush()

    return show


def check_run_input(run_dir: object, limits: Limits) -> Path:
    """A run folder to read, checked before any of it is: a folder whose run files are
    regular files (a FIFO would block, /dev/zero never end) within the run_mb limit, .npz
    files counted as they expand (a 2 MB archive can expand to 2 GB)."""
    from trussim.envs.runfolder import OWN_FILES

    path = Path(text_path(run_dir, "RUN_DIR"))
    if not path.is_dir():
        why = "is not a folder" if path.exists() else "does not exist"
        raise ConfigError(f"{run_dir}: {why}; give a run folder written by trussim build")
    most = limits.run_mb * 2**20
    hint = f"more than the limit of {limits.run_mb} MiB; raise it with --limit run_mb=N"
    for name in sorted(OWN_FILES):
        file = path / name
        if not os.path.lexists(file):
            continue
        try:
            mode, size = os.stat(file).st_mode, os.stat(file).st_size
        except OSError as exc:
            raise ConfigError(f"{file}: cannot read ({exc.strerror or exc})") from None
        if not stat.S_ISREG(mode):
            raise ConfigError(f"{file}: not a regular file")
        if size > most:
            raise ConfigError(f"{file}: {size} bytes, {hint}")
        if name.endswith(".npz") and _expanded_size(file) > most:
            raise ConfigError(f"{file}: expands to {_expanded_size(file)} bytes, {hint}")
    return path


def _expanded_size(file: Path) -> int:
    """Bytes an .npz expands to: the larger of what its zip directory and its arrays'
    headers declare (reads only the directory and each header)."""
    try:
        with zipfile.ZipFile(file) as archive:
            total_zip, total_arrays = 0, 0
            for info in archive.infolist():
                total_zip += info.file_size
                with archive.open(info) as member:
                    version = np.lib.format.read_magic(member)
                    read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                            else np.lib.format.read_array_header_2_0)
                    shape, _, dtype = read(member)
                    total_arrays += int(np.prod(shape, dtype=object)) * dtype.itemsize
            return max(total_zip, total_arrays)
    except Exception as exc:  # zip, header and OS errors all mean the same here
        raise ConfigError(f"{file}: not a readable .npz file ({type(exc).__name__}: "
                          f"{str(exc)[:80]})") from None


def render_command(args: argparse.Namespace, out) -> int:
    from trussim.render.video import check_fps, parse_size

    size = parse_size(args.size)
    fps = check_fps(_number("--fps", args.fps))
    timelapse = _timelapse(args.timelapse)
    if args.quality not in ("fast", "high"):
        raise ConfigError(f"--quality {args.quality!r}: choose one of fast, high")
    check_run_input(args.run_dir, parse_limit_flags(getattr(args, "limit", None)))
    if args.viewer:
        return _viewer(args, size, timelapse)
    if args.out is None and args.png is None:
        raise ConfigError("render: give --out FILE.mp4, --png FILE.png or --viewer")
    if args.out is not None:
        check_output_file("--out", args.out)
    if args.png is not None:
        check_output_file("--png", args.png)
    from trussim.render.movie import render_run

    show = not args.quiet and sys.stderr.isatty() and args.out is not None
    result = render_run(args.run_dir, args.out, png=args.png, size=size, fps=fps,
                        timelapse=timelapse, camera=args.camera, quality=args.quality,
                        progress=progress_bar() if show else None)
    w, h = result.size
    if result.video is not None:
        out.write(f"wrote {result.video} ({result.kind} run: {result.frames} frames, {w}x{h}, "
                  f"{result.fps:g} fps, {result.timelapse:.3g} sim s per video s, "
                  f"{result.frames / max(result.wall_s, 1e-9):.1f} frames/s)\n")
    if result.png is not None:
        out.write(f"wrote {result.png}\n")
    return EXIT_OK


def _viewer(args: argparse.Namespace, size: tuple[int, int], timelapse: float | None) -> int:
    from trussim.render.replay import has_display

    if args.out is not None or args.png is not None:
        raise ConfigError("--viewer plays the run on screen; leave out --out and --png")
    if not has_display():
        raise ConfigError("--viewer: no display available (DISPLAY and WAYLAND_DISPLAY are "
                          "unset); write a video with --out FILE.mp4 instead")
    from trussim.render.replay import PhysicsReplay, parse_camera, view
    from trussim.render.runs import auto_timelapse, open_run

    run = open_run(args.run_dir)
    if run.kind != "physics":
        raise ConfigError(f"--viewer replays physics runs; {args.run_dir} is a kinematic run "
                          "(write a video with --out FILE.mp4)")
    replay = PhysicsReplay(run, size, parse_camera(args.camera), args.quality, caption=False)
    view(replay, timelapse or auto_timelapse(replay.t1 - replay.t0))
    return EXIT_OK


def plot_command(args: argparse.Namespace, out) -> int:
    from trussim.render.plots import plot_run

    check_run_input(args.run_dir, parse_limit_flags(getattr(args, "limit", None)))
    check_output_folder("--out", args.out)

    result = plot_run(args.run_dir, args.out)
    for path in result.written:
        out.write(f"wrote {path}\n")
    for name, why in result.skipped.items():
        out.write(f"skipped {name}: {why}\n")
    return EXIT_OK
