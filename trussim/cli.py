"""The `trussim` command line. Exit codes: 0 completed, 1 ran but did not complete (the
summary's reason says why), 2 bad input only (one error line naming the item and the valid
choices, nothing before it, nothing written), 130 interrupted (Ctrl-C).

Every flag, file and output path is checked before any work starts (see trussim.checks,
trussim.limits, trussim.paths); limits are raised with --limit KEY=VALUE.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import warnings
from collections.abc import Iterator
from contextlib import contextmanager

from trussim.checks import float_from_text, int_from_text
from trussim.errors import ConfigError, InternalError, TrussimError
from trussim.limits import limits_help, parse_limit_flags

EXIT_OK, EXIT_INCOMPLETE, EXIT_BAD_INPUT = 0, 1, 2
#: trussim.controllers.deliverer.POLICIES, spelt out: the CLI starts without loading the
#: controllers (a test holds the two equal)
POLICY_CHOICES = ("local-max", "probabilistic", "local-travel")
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report a command ended by Ctrl-C


class _Parser(argparse.ArgumentParser):
    """argparse that exits with code 2 and one line naming the bad flag and its default."""

    def error(self, message: str):  # type: ignore[override]
        default = self._default_for(message)
        hint = f" (default: {default})" if default is not None else ""
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}{hint}; see --help\n")

    def _default_for(self, message: str):
        for action in self._actions:
            for flag in action.option_strings:
                if f"argument {flag}" in message and action.default not in (
                        None, False, argparse.SUPPRESS):
                    return action.default
        return None


def _int(value: object) -> object:
    """A flag's text as an int where it is one; anything else goes on to the API's checks,
    which refuse it with the message the Python API gives (one source of messages)."""
    return int_from_text(value) if isinstance(value, str) else value


def _float(value: object) -> object:
    return float_from_text(value) if isinstance(value, str) else value


def _add_limit(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--limit", action="append", metavar="KEY=VALUE",
                        default=argparse.SUPPRESS, help=limits_help())


def _limits(args: argparse.Namespace):
    return parse_limit_flags(getattr(args, "limit", None))


def _add_build_parser(sub, fmt) -> None:
    """`trussim build` and its flags."""
    build = sub.add_parser("build", help="build a structure", formatter_class=fmt)
    build.add_argument("structure", metavar="STRUCTURE", nargs="?", default=None,
                       help="built-in name or .toml/.json file (default: a-bridge-3d)")
    build.add_argument("--from", dest="rebuild_from", metavar="STRUCTURE|RUN_DIR",
                       default=None,
                       help="reconfiguration (Sec. IV-C): this structure, or the one a finished "
                            "run folder built, stands at the start and becomes --to (physics: "
                            "a structure is built first, in the same run; a physics run "
                            "folder's parts stand where that run left them)")
    build.add_argument("--to", metavar="STRUCTURE", default=None,
                       help="the structure a reconfiguration builds (with --from, or with "
                            "--switch-at: given during the build of STRUCTURE)")
    build.add_argument("--switch-at", default=None, metavar="SECONDS",
                       help="with --to: build STRUCTURE until this simulated time, then "
                            "reconfigure what stands into --to")
    build.add_argument("--alpha", default=1.0,
                       help="reconfiguration: workload ratio of taking a part out to putting "
                            "one in (Eq. 16)")
    build.add_argument("--world", choices=("kinematic", "physics"), default="kinematic",
                       help="which world carries the robots")
    build.add_argument("--assemblers", default=4,
                       help="assembling robots (at most 50 kinematic, 8 physics: --limit)")
    build.add_argument("--deliverers", default=4, help="delivering robots (limits as above)")
    # kinematic only: no argparse default, so that a physics build can refuse them when given
    build.add_argument("--assembly-time", default=argparse.SUPPRESS,
                       help="T_a: seconds to assemble one part, kinematic world only "
                            "(default: 5.0)")
    build.add_argument("--speed", default=argparse.SUPPRESS,
                       help="top speed of every robot (m/s), kinematic world only "
                            "(default: 1.0)")
    build.add_argument("--comm-range", default=None,
                       help="communication range (m); default 6 (kinematic), 10 (physics)")
    build.add_argument("--policy", choices=POLICY_CHOICES, default="local-max",
                       help="how a deliverer picks its assembler (local-travel: local-max's "
                            "candidates, demand less the leg to them)")
    build.add_argument("--order", choices=("auto", "connected", "grounded", "free"),
                       default="auto",
                       help="build order: connected (construction in order, Sec. IV-B: from "
                            "the grounded nodes, partitioning by the revealed density), "
                            "grounded (from the grounded nodes, the whole density known), free "
                            "(any slot, paper Sec. III), auto (free for a structure lying in "
                            "the robots' plane, grounded for one that stands)")
    build.add_argument("--dim", type=int, choices=(2, 3), default=argparse.SUPPRESS,
                       help="2: ground robots, 3: free-flying robots, kinematic world only "
                            "(default: 2)")
    build.add_argument("--seed", default=0, help="random seed")
    build.add_argument("--max-time", default=None,
                       help="give up after this much simulated time (s); default 100000 "
                            "(kinematic), 3600 (physics)")
    build.add_argument("--out", metavar="DIR",
                       help="run folder, new, empty or an earlier run's (default: "
                            "runs/<structure>-<world>-s<seed>, the name reduced to [A-Za-z0-9._-])")
    build.add_argument("--fail", action="append", default=[], metavar="KIND:INDEX@SECONDS",
                       help="a robot fails at that simulated time, e.g. assembler:1@300 or "
                            "deliverer:0@200 (repeatable; kinematic world)")
    build.add_argument("--fail-random", default=0, metavar="K",
                       help="K assemblers fail at random times, 60-400 s into construction")
    build.add_argument("--spares", default=0, metavar="N",
                       help="N extra parts of each type in the depot")
    build.add_argument("--json", action="store_true", help="print the summary as JSON")
    build.add_argument("--quiet", action="store_true",
                       help="no progress line on stderr (one updating line on a terminal, "
                            "a line a minute otherwise)")
    _add_limit(build)


def make_parser() -> argparse.ArgumentParser:
    fmt = argparse.ArgumentDefaultsHelpFormatter
    parser = _Parser(prog="trussim", description=__doc__.split("\n\n")[0],
                     formatter_class=fmt)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sub.add_parser("structures", help="list the built-in structures", formatter_class=fmt)

    show = sub.add_parser("show", help="draw a structure to a PNG", formatter_class=fmt)
    show.add_argument("structure", metavar="STRUCTURE", help="built-in name or .toml/.json file")
    show.add_argument("--png", required=True, metavar="FILE", help="where to write the picture")
    _add_limit(show)

    part = sub.add_parser("partition", help="equal-mass partitioning alone (Eqs. 2-7)",
                          formatter_class=fmt)
    part.add_argument("structure", metavar="STRUCTURE", help="built-in name or file")
    part.add_argument("--robots", required=True,
                      help="number of assembling robots (at most the robots limit, 50)")
    part.add_argument("--seed", default=0, help="random seed")
    part.add_argument("--comm-range", default=6.0, help="communication range (m)")
    part.add_argument("--dim", type=int, choices=(2, 3), default=2,
                      help="2: ground robots (z projected), 3: free-flying robots")
    part.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    part.add_argument("--plot", metavar="FILE", help="write a picture like the paper's Fig. 1")
    _add_limit(part)

    _add_build_parser(sub, fmt)
    from trussim.render.commands import add_commands

    COMMANDS.update(add_commands(sub, fmt))
    from trussim.reproduce.command import add_command as add_reproduce
    from trussim.sweeps.command import add_command

    COMMANDS.update(add_command(sub, fmt))
    COMMANDS.update(add_reproduce(sub, fmt))

    replay = sub.add_parser("replay", help="re-simulate a physics run folder from its record "
                            "alone", formatter_class=fmt)
    replay.add_argument("run", metavar="RUN", help="a physics run folder")
    replay.add_argument("--check", action="store_true",
                        help="verify every recorded frame bit for bit (exit 1 at the first "
                        "that differs)")
    _add_limit(replay)

    bench = sub.add_parser("bench", help="speed figures with ratios (nothing asserted)",
                           formatter_class=fmt)
    bench.add_argument("--quick", action="store_true", help="fewer robot counts")
    bench.add_argument("--physics", metavar="STRUCTURE", default=None,
                       help="also time a physics build of this structure (built-in or file)")
    bench.add_argument("--physics-robots", type=_bench_int, default=2,
                       help="assemblers and deliverers (each) of the physics bench build")
    bench.add_argument("--physics-time", type=_bench_float, default=300.0,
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
    from trussim.render.commands import check_run_input

    done = replay_run_folder(check_run_input(args.run, _limits(args)), check=args.check)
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
    from trussim.paths import check_output_file
    from trussim.render.structure_plot import draw_structure

    limits = _limits(args)
    png = check_output_file("--png", args.png)
    truss = load_structure(args.structure, limits)
    draw_structure(truss, png)
    out.write(f"wrote {args.png}\n")
    return EXIT_OK


def _partition(args, out) -> int:
    from trussim.api import partition

    result = partition(args.structure, _int(args.robots), seed=_int(args.seed),
                       comm_range=_float(args.comm_range), dim=args.dim, plot=args.plot,
                       limits=_limits(args))
    if args.json:
        keys = ("masses", "relative_spread", "cost_history", "settled", "steps", "positions",
                "reason")
        out.write(json.dumps({k: result[k] for k in keys if k in result}) + "\n")
    else:
        masses = ", ".join(f"{m:.3f}" for m in result["masses"])
        state = "" if result["settled"] else f"; NOT settled ({result['reason']})"
        out.write(f"{result['structure']}: {result['robots']} robots, {result['steps']} steps, "
                  f"relative spread {result['relative_spread']:.4f}{state}\nmasses: {masses}\n")
        if args.plot:
            out.write(f"wrote {args.plot}\n")
    return EXIT_OK if result["settled"] else EXIT_INCOMPLETE


def _build(args, out) -> int:
    from dataclasses import replace

    from trussim.api import plan_build, run_build
    from trussim.envs.runfolder import check_out_dir, default_run_dir
    from trussim.envs.runner import INTERRUPTED
    from trussim.progress import ProgressLine

    structure, switch_to = _structure_to_build(args)
    plan = plan_build(structure, world=args.world, assemblers=_int(args.assemblers),
                      deliverers=_int(args.deliverers),
                      assembly_time=_float(getattr(args, "assembly_time", None)),
                      speed=_float(getattr(args, "speed", None)),
                      comm_range=None if args.comm_range is None else _float(args.comm_range),
                      policy=args.policy,
                      order=args.order, dim=getattr(args, "dim", None), seed=_int(args.seed),
                      max_time=_float(args.max_time), out=args.out, limits=_limits(args),
                      failures=args.fail, fail_random=_int(args.fail_random),
                      spares=_int(args.spares), rebuild_from=args.rebuild_from,
                      alpha=_float(args.alpha), switch_to=switch_to,
                      switch_at=None if args.switch_at is None else _float(args.switch_at))
    run_dir = args.out if args.out is not None else \
        default_run_dir(plan.truss.name, plan.world, plan.seed)
    plan = replace(plan, out=check_out_dir(run_dir))
    line = None if args.quiet else ProgressLine(sys.stderr)
    try:
        with _interrupts() as interrupt:
            summary = run_build(plan, report=line, interrupt=interrupt)
    finally:
        if line is not None:
            line.close()
    if summary.get("reason") == INTERRUPTED:
        sys.stdout.flush()
        sys.stderr.write(f"trussim build: interrupted after {summary['construction_time']:.1f} s "
                         f"of construction, {summary['parts_placed']}/"
                         f"{summary['parts_required']} parts placed; run folder: "
                         f"{one_line(str(run_dir))}\n")
        return EXIT_INTERRUPTED
    if args.json:
        out.write(json.dumps(summary, sort_keys=True) + "\n")
    else:
        state = "completed" if summary["completed"] else f"NOT completed ({summary['reason']})"
        rb = summary.get("reconfiguration")
        done = (f"{summary['parts_placed']}/{summary['parts_required']} parts" if rb is None
                else f"{rb['work_done']}/{rb['work_required']} parts in or out (kept "
                     f"{rb['kept']}, moved {rb['moved']}, returned {rb['returned']}, from the "
                     f"depot {rb['from_depot']})")
        out.write(f"{plan.truss.name}: {state}; {done} in {summary['construction_time']:.1f} s; "
                  f"max demand deviation {summary['max_demand_deviation']:.2f}\n"
                  f"run folder: {run_dir}\n")
    return EXIT_OK if summary["completed"] else EXIT_INCOMPLETE


def _structure_to_build(args) -> tuple[str, str | None]:
    """What to build and the target given during the build: STRUCTURE, --to with --from (a
    reconfiguration), or STRUCTURE --to with --switch-at; one error for a mix-up."""
    if args.switch_at is not None:
        if args.to is None or args.rebuild_from is not None:
            raise ConfigError("--switch-at needs --to and no --from: STRUCTURE --to "
                              "STRUCTURE --switch-at SECONDS gives the new target during the "
                              "build of the first")
        return args.structure or "a-bridge-3d", args.to
    if args.to is not None and args.structure is not None:
        raise ConfigError(f"give the structure to build once: STRUCTURE {args.structure!r} or "
                          f"--to {args.to!r} (with --from), not both")
    if (args.to is None) != (args.rebuild_from is None):
        given, missing = ("--to", "--from") if args.to is not None else ("--from", "--to")
        raise ConfigError(f"{given} needs {missing}: a reconfiguration is --from STRUCTURE|"
                          "RUN_DIR --to STRUCTURE")
    return args.to or args.structure or "a-bridge-3d", None


@contextmanager
def _interrupts() -> Iterator:
    """A first SIGINT asks the run to end at its next step (it writes its folder with reason
    ``interrupted``); a second raises KeyboardInterrupt at once, which leaves --out as it
    was (write_run_folder puts the earlier run back)."""
    from trussim.envs.runner import Interrupt

    interrupt = Interrupt()
    if threading.current_thread() is not threading.main_thread():
        yield interrupt  # signals reach the main thread only: nothing to install
        return

    def handle(signum, frame) -> None:
        if interrupt.requested:
            raise KeyboardInterrupt
        interrupt.requested = True

    previous = signal.signal(signal.SIGINT, handle)
    try:
        yield interrupt
    finally:
        signal.signal(signal.SIGINT, previous)


def _bench_number(convert, what: str):
    def parse(text: str):
        value = convert(text)
        if isinstance(value, str) or not 0 < value <= 1e6 or value != value:
            raise argparse.ArgumentTypeError(f"expected {what} from 1 to 1e6, got {text!r}")
        return value

    return parse


_bench_int = _bench_number(int_from_text, "an integer")
_bench_float = _bench_number(float_from_text, "a number")


COMMANDS = {"structures": _structures, "show": _show, "partition": _partition,
            "build": _build, "bench": _bench, "replay": _replay}


def one_line(message: str) -> str:
    """A message on one line: control characters (a newline in a file or structure name)
    written as escapes, so that the error is exactly one line on stderr."""
    return "".join(c if c >= " " and c != "\x7f" else repr(c)[1:-1] for c in message)


@contextmanager
def _held_messages():
    """Hold Python warnings and MuJoCo's warnings back until the command is over: printed
    after a run (as they would have been, less MuJoCo's MUJOCO_LOG.TXT in the current folder),
    dropped after bad input, so that its error line is the only line on stderr."""
    held: list = []
    restore = _hold_mujoco(held)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            yield held
        finally:
            restore()
            held[:0] = caught


def _hold_mujoco(held: list):
    if "mujoco" not in sys.modules:  # loaded lazily by the commands that use it
        try:
            import mujoco
        except ImportError:
            return lambda: None
    import mujoco

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda text: held.append(f"MuJoCo warning: {text}"))
    return lambda: mujoco.set_mju_user_warning(previous)


_NO_MUJOCO = frozenset({"structures", "show", "partition"})
"""Commands that never load MuJoCo: no need to hold its warnings (it costs 0.5 s to load)."""


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    held: list = []
    try:
        with _held_messages() if args.command not in _NO_MUJOCO else _plain() as held:
            code = COMMANDS[args.command](args, sys.stdout)
    except KeyboardInterrupt:
        sys.stdout.flush()
        # a second SIGINT in a build (the first ends it with a folder), or one before its
        # run started: either way nothing was written
        what = "; nothing written, --out left as it was" if args.command == "build" else ""
        sys.stderr.write(f"trussim {args.command}: aborted by an interrupt{what}\n")
        return EXIT_INTERRUPTED
    except InternalError:
        raise
    except TrussimError as exc:
        sys.stdout.flush()
        sys.stderr.write(f"trussim {args.command}: error: {one_line(str(exc))}\n")
        return EXIT_BAD_INPUT
    _print_held(held)
    return code


@contextmanager
def _plain():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        yield caught


def _print_held(held: list) -> None:
    for item in held:
        if isinstance(item, str):
            sys.stderr.write(item.rstrip("\n") + "\n")
        else:  # as Python would have shown it, on stderr
            sys.stderr.write(warnings.formatwarning(item.message, item.category, item.filename,
                                                    item.lineno))


if __name__ == "__main__":
    sys.exit(main())
