"""`trussim sweep`: a sweep from a file and/or flags, its table written as builds finish."""

from __future__ import annotations

import argparse
import sys

from trussim.sweeps.engine import default_workers, run_sweep
from trussim.sweeps.spec import PARAMETERS, SweepSpec, from_flags, load_spec

EPILOG = (f"parameters: {', '.join(PARAMETERS)} (the build's, in Python's spelling; "
          "deliverers_per_assembler sets the deliverers to that many per assembler; failures: "
          "robot failures joined by '+', e.g. assembler:1@300+deliverer:0@200, or none)")


def add_command(subparsers, formatter_class=argparse.HelpFormatter) -> dict:
    sweep = subparsers.add_parser(
        "sweep", formatter_class=formatter_class, epilog=EPILOG,
        help="builds over a grid or lists of parameters into one resumable results table",
        description="Run every build of a sweep and write one table (results.csv and "
                    "results.jsonl in --out) with every parameter and every summary key. A "
                    "sweep run again with the same --out resumes: builds already in the "
                    "table are not run again.")
    sweep.add_argument("file", metavar="SWEEP.toml", nargs="?", default=None,
                       help="a sweep file (fixed parameters, [grid], [list], seeds); flags "
                            "add to it or replace its entries")
    sweep.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                       help="a parameter fixed for every build (repeatable)")
    sweep.add_argument("--grid", action="append", default=[], metavar="NAME=V1,V2,...",
                       help="a parameter over these values, every combination with the "
                            "other --grid parameters (repeatable)")
    sweep.add_argument("--list", action="append", default=[], metavar="NAME=V1,V2,...",
                       help="parameters whose lists, of one length, vary together "
                            "(repeatable)")
    sweep.add_argument("--seeds", default=None, help="seeds: 0-9, 0,3,5 or 7 (default 0)")
    sweep.add_argument("--out", required=True, metavar="DIR",
                       help="the sweep's folder: new, empty, or this sweep's (to resume)")
    sweep.add_argument("--workers", default=None,
                       help=f"processes (or Ray CPUs) to use (default: all cores, "
                            f"{default_workers()} here)")
    sweep.add_argument("--engine", default="local", help="local (processes) or ray")
    sweep.add_argument("--address", default=None,
                       help="with --engine ray: a running cluster's address (default: a "
                            "local Ray instance)")
    sweep.add_argument("--keep-runs", action="store_true",
                       help="also write every build's run folder, to DIR/runs/<point> (for "
                            "trussim render, plot, replay); a sweep file says keep_runs = true")
    sweep.add_argument("--quiet", action="store_true", help="no progress line on stderr")
    return {"sweep": _sweep}


def _sweep(args, out) -> int:
    from trussim.checks import int_from_text
    from trussim.progress import SweepLine

    spec = load_spec(args.file) if args.file is not None else SweepSpec()
    spec = from_flags(args.set, args.grid, args.list, args.seeds, base=spec,
                      keep_runs=args.keep_runs)
    workers = None if args.workers is None else int_from_text(args.workers)
    line = None if args.quiet else SweepLine(sys.stderr)
    try:
        rows = run_sweep(spec, args.out, workers=workers, engine=args.engine,
                         address=args.address, on_row=line)
    finally:
        if line is not None:
            line.close()
    done = sum(bool(r.summary.get("completed")) for r in rows)
    out.write(f"sweep: {len(rows)} builds, {done} completed; table: {args.out}/results.csv "
              f"and results.jsonl\n")
    return 0
