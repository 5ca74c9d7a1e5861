"""The `trussim` command line. Exit codes: 0 completed, 1 ran but did not complete,
2 bad input (and then nothing is written)."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from trussim.errors import InternalError, TrussimError

EXIT_OK, EXIT_INCOMPLETE, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """argparse that exits with code 2 and one line naming the bad flag and its default."""

    def error(self, message: str):  # type: ignore[override]
        default = self._default_for(message)
        hint = f" (default: {default})" if default is not None else ""
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}{hint}; see --help\n")

    def _default_for(self, message: str):
        for action in self._actions:
            for flag in action.option_strings:
                if f"argument {flag}" in message and action.default not in (None, False):
                    return action.default
        return None


def _number(convert, lowest: float, strict: bool, what: str):
    """An argparse type: `convert(text)`, finite, and above `lowest` (or at least it)."""

    def parse(text: str):
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        ok = value > lowest if strict else value >= lowest
        if not ok or value != value or value == float("inf"):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text}")
        return abs(value) if value == 0 else value

    return parse


_positive_int = _number(int, 0, True, "a positive integer")
_seed = _number(int, 0, False, "a non-negative integer")
_positive_float = _number(float, 0.0, True, "a positive finite number")
_non_negative_float = _number(float, 0.0, False, "a finite number >= 0")


def make_parser() -> argparse.ArgumentParser:
    fmt = argparse.ArgumentDefaultsHelpFormatter
    parser = _Parser(prog="trussim", description=__doc__.splitlines()[0], formatter_class=fmt)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sub.add_parser("structures", help="list the built-in structures", formatter_class=fmt)

    show = sub.add_parser("show", help="draw a structure to a PNG", formatter_class=fmt)
    show.add_argument("structure", metavar="STRUCTURE", help="built-in name or .toml/.json file")
    show.add_argument("--png", required=True, metavar="FILE", help="where to write the picture")

    part = sub.add_parser("partition", help="equal-mass partitioning alone (Eqs. 2-7)",
                          formatter_class=fmt)
    part.add_argument("structure", metavar="STRUCTURE", help="built-in name or file")
    part.add_argument("--robots", type=_positive_int, required=True,
                      help="number of assembling robots")
    part.add_argument("--seed", type=_seed, default=0, help="random seed")
    part.add_argument("--comm-range", type=_positive_float, default=10.0,
                      help="communication range (m)")
    part.add_argument("--dim", type=int, choices=(2, 3), default=2,
                      help="2: ground robots (z projected), 3: free-flying robots")
    part.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    part.add_argument("--plot", metavar="FILE", help="write a picture like the paper's Fig. 1")

    build = sub.add_parser("build", help="build a structure", formatter_class=fmt)
    build.add_argument("structure", metavar="STRUCTURE", nargs="?", default="a-bridge-3d",
                       help="built-in name or .toml/.json file")
    build.add_argument("--world", choices=("kinematic", "physics"), default="kinematic",
                       help="which world carries the robots")
    build.add_argument("--assemblers", type=_positive_int, default=4,
                       help="assembling robots")
    build.add_argument("--deliverers", type=_positive_int, default=4,
                       help="delivering robots")
    build.add_argument("--assembly-time", type=_non_negative_float, default=5.0,
                       help="T_a: seconds to assemble one part")
    build.add_argument("--speed", type=_positive_float, default=1.0,
                       help="top speed of every robot (m/s)")
    build.add_argument("--comm-range", type=_positive_float, default=10.0,
                       help="communication range (m)")
    build.add_argument("--policy", choices=("local-max", "probabilistic"),
                       default="local-max", help="how a deliverer picks its assembler")
    build.add_argument("--order", choices=("auto", "connected", "free"), default="auto",
                       help="build order: connected (from the grounded nodes), free (any slot, "
                            "paper Sec. III), auto (free for a structure lying in the robots' "
                            "plane, connected for one that stands; physics: connected)")
    build.add_argument("--dim", type=int, choices=(2, 3), default=2,
                       help="2: ground robots, 3: free-flying robots (kinematic only)")
    build.add_argument("--seed", type=_seed, default=0, help="random seed")
    build.add_argument("--max-time", type=_positive_float, default=None,
                       help="give up after this much simulated time (s); default 100000 "
                            "(kinematic), 3600 (physics)")
    build.add_argument("--out", metavar="DIR",
                       help="run folder (default: runs/<structure>-<world>-s<seed>)")
    build.add_argument("--json", action="store_true", help="print the summary as JSON")
    build.add_argument("--quiet", action="store_true", help="no progress bar")
    from trussim.render.commands import add_commands

    COMMANDS.update(add_commands(sub, fmt))

    replay = sub.add_parser("replay", help="re-simulate a physics run folder from its record "
                            "alone", formatter_class=fmt)
    replay.add_argument("run", metavar="RUN", help="a physics run folder")
    replay.add_argument("--check", action="store_true",
                        help="verify every recorded frame bit for bit (exit 1 at the first "
                        "that differs)")

    bench = sub.add_parser("bench", help="speed figures with ratios (nothing asserted)",
                           formatter_class=fmt)
    bench.add_argument("--quick", action="store_true", help="fewer robot counts")
    bench.add_argument("--physics", metavar="STRUCTURE", default=None,
                       help="also time a physics build of this structure (built-in or file)")
    bench.add_argument("--physics-robots", type=_positive_int, default=2,
                       help="assemblers and deliverers (each) of the physics bench build")
    bench.add_argument("--physics-time", type=_positive_float, default=300.0,
                       help="simulated seconds of the physics bench build at most")
    bench.add_argument("--render", action="store_true",
                       help="also time the video pipeline against the bare renderer")
    return parser


def _bench(args, out) -> int:
    from trussim.bench import run

    def say(line: str) -> None:
        out.write(line + "\n")
        out.flush()

    run(quick=args.quick, out=say)
    if args.physics:
        from trussim.physics_bench import run as physics_run

        physics_run(args.physics, args.physics_robots, args.physics_robots,
                    args.physics_time, out=say)
    if args.render:
        from trussim.render.bench import run as render_run

        render_run(out=say, quick=args.quick)
    return EXIT_OK


def _replay(args, out) -> int:
    from trussim.envs.replay_run import replay_run_folder

    done = replay_run_folder(args.run, check=args.check)
    r = done.result
    speed = f"{done.simulated_s:.1f} s simulated in {done.wall_s:.1f} s"
    if r.first_mismatch is not None:
        out.write(f"{args.run}: replay differs from the record at tick {r.first_mismatch} "
                  f"({r.what}) after {r.frames_checked} equal frames\n")
        return EXIT_INCOMPLETE
    what = f"all {r.frames_checked} recorded frames bit for bit" if args.check else "done"
    out.write(f"{args.run}: replayed {r.ticks} control ticks ({speed}); {what}\n")
    return EXIT_OK


def _structures(args, out) -> int:
    from trussim.models.truss import builtin_names, load_structure

    for name in builtin_names():
        t = load_structure(name)
        kind = "planar" if t.planar else "3D"
        out.write(f"{name:14s} {kind:6s} {len(t.nodes):4d} nodes {len(t.edges):4d} edges "
                  f"{len(t.slots):4d} parts\n")
    return EXIT_OK


def _show(args, out) -> int:
    from trussim.models.truss import load_structure
    from trussim.render.structure_plot import draw_structure

    truss = load_structure(args.structure)
    png = Path(args.png)
    if not png.parent.exists():
        raise _bad(f"--png {png}: folder {png.parent} does not exist")
    draw_structure(truss, png)
    out.write(f"wrote {png}\n")
    return EXIT_OK


def _partition(args, out) -> int:
    from trussim.api import partition

    result = partition(args.structure, args.robots, seed=args.seed,
                       comm_range=args.comm_range, dim=args.dim, plot=args.plot)
    if args.json:
        keys = ("masses", "relative_spread", "cost_history", "settled", "steps", "positions")
        out.write(json.dumps({k: result[k] for k in keys}) + "\n")
    else:
        masses = ", ".join(f"{m:.3f}" for m in result["masses"])
        out.write(f"{result['structure']}: {args.robots} robots, {result['steps']} steps, "
                  f"relative spread {result['relative_spread']:.4f}\nmasses: {masses}\n")
        if args.plot:
            out.write(f"wrote {args.plot}\n")
    return EXIT_OK


def _build(args, out) -> int:
    from trussim.api import build
    from trussim.models.truss import load_structure

    truss = load_structure(args.structure)
    run_dir = args.out or os.path.join("runs", f"{truss.name}-{args.world}-s{args.seed}")
    show_bar = not args.quiet and not args.json and sys.stderr.isatty()
    summary = build(truss, world=args.world, assemblers=args.assemblers,
                    deliverers=args.deliverers, assembly_time=args.assembly_time,
                    speed=args.speed, comm_range=args.comm_range, policy=args.policy,
                    order=args.order, dim=args.dim, seed=args.seed, max_time=args.max_time,
                    out=run_dir, progress=_progress_bar if show_bar else None)
    if args.json:
        out.write(json.dumps(summary, sort_keys=True) + "\n")
    else:
        state = "completed" if summary["completed"] else f"NOT completed ({summary['reason']})"
        out.write(f"{truss.name}: {state}; {summary['parts_placed']}/"
                  f"{summary['parts_required']} parts in {summary['construction_time']:.1f} s; "
                  f"max demand deviation {summary['max_demand_deviation']:.2f}\n"
                  f"run folder: {run_dir}\n")
    return EXIT_OK if summary["completed"] else EXIT_INCOMPLETE


def _progress_bar(fraction: float) -> None:
    width = 30
    filled = round(width * fraction)
    sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {100 * fraction:5.1f}%")
    if fraction >= 1.0:
        sys.stderr.write("\n")
    sys.stderr.flush()


class _BadInputError(TrussimError):
    pass


def _bad(message: str) -> _BadInputError:
    return _BadInputError(message)


COMMANDS = {"structures": _structures, "show": _show, "partition": _partition,
            "build": _build, "bench": _bench, "replay": _replay}


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args, sys.stdout)
    except InternalError:
        raise
    except TrussimError as exc:
        sys.stderr.write(f"trussim {args.command}: error: {exc}\n")
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
