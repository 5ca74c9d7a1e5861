"""`trussim reproduce FIG`: the CLI of :mod:`trussim.reproduce`."""

from __future__ import annotations

import argparse

from trussim.reproduce import FIGURES


def add_command(subparsers, formatter_class=argparse.HelpFormatter) -> dict:
    rep = subparsers.add_parser(
        "reproduce", formatter_class=formatter_class,
        help="the paper's figures: PNG, data and a REPORT.md of claims and verdicts",
        description=f"Reproduce a figure of Yun & Rus ({', '.join(FIGURES)}) or all of them "
                    "into --out: each figure's PNG and CSV in a folder of its own, and its "
                    "section of REPORT.md; --world physics: the MuJoCo rows of Figs. 1, "
                    "5-6, 7-8, 9 and 10.")
    rep.add_argument("figure", metavar="FIG",
                     help="fig1 ... fig10, travel or team (beyond the paper), or all")
    rep.add_argument("--runs", default=10, help="seeds per configuration")
    rep.add_argument("--world", default="kinematic", help="kinematic or physics")
    rep.add_argument("--out", default="reproduce", metavar="DIR", help="the report's folder")
    rep.add_argument("--workers", default=2, help="processes")
    return {"reproduce": _reproduce}


def _reproduce(args, out) -> int:
    from trussim.checks import int_from_text
    from trussim.reproduce import reproduce

    def say(line: str) -> None:
        out.write(line + "\n")
        out.flush()

    path = reproduce(args.figure, args.out, runs=int_from_text(str(args.runs)),
                     world=args.world, workers=int_from_text(str(args.workers)), say=say)
    say(f"report: {path}")
    return 0
