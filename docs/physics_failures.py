"""The README's physics failure table: a-bridge-3d 4 + 4, one spare of each type, planned and
random failures, each build in a process of its own.

    .venv/bin/python docs/physics_failures.py [--workers 1]

A build is chaotic: the rows hold for the machine that printed them (its line comes first).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from trussim.machine import machine_line

#: (seed, what fails: --fail specs or a number of random assembler failures, the row's name)
CASES: tuple[tuple[int, tuple[str, ...] | int, str], ...] = (
    (0, (), "0, none"),
    (0, ("assembler:1@650",), "0, assembler 1 at 650 s (about a third in)"),
    (0, ("assembler:1@650", "assembler:2@1100"), "0, assemblers 1, 2 at 650, 1100 s"),
    (0, ("assembler:1@650", "assembler:2@1100", "deliverer:0@400"),
     "0, ... and deliverer 0 at 400 s"),
    (0, 1, "0, random"),
    (1, 1, "1, random"),
    (2, 1, "2, random"),
)


def build(case: tuple[int, tuple[str, ...] | int, str], root: Path) -> dict:
    seed, fails, name = case
    out = root / f"case-{CASES.index(case)}"
    flags = ["--fail-random", str(fails)] if isinstance(fails, int) else [
        x for spec in fails for x in ("--fail", spec)]
    done = subprocess.run(
        [sys.executable, "-m", "trussim.cli", "build", "a-bridge-3d", "--world", "physics",
         "--assemblers", "4", "--deliverers", "4", "--seed", str(seed), "--max-time", "9000",
         "--spares", "1", *flags, "--out", str(out), "--json", "--quiet"],
        capture_output=True, text=True, check=False)
    if done.returncode not in (0, 1):
        raise SystemExit(f"{name}: {done.stderr.strip()}")
    return json.loads(done.stdout)


def row(name: str, s: dict) -> str:
    fails = s["failures"]
    if fails and name.endswith("random"):
        f = fails[0]
        robot = re.sub(r"(\d+)$", r" \1", f["robot"])
        name = f"{name} ({robot} at {f['at']:.1f} s)"
    found = ", ".join(f"{f['detected_at'] - f['at']:.2f} s" for f in fails
                      if f["detected_at"] is not None and f["robot"].startswith("assembler"))
    balanced = ", ".join(f"{f['recovery_time']:.2f} s" for f in fails
                         if f.get("recovery_time") is not None)
    if not s["completed"]:
        name = f"{name}: {s['reason']}"
    return (f"| {name} | {s['parts_placed']}/{s['parts_required']} | "
            f"{s['construction_time']:.1f} s | {s['parts_lost']} | {found} | {balanced} | "
            f"{s['max_position_error_mm']:.3f} mm | {s['max_placement_gate_error_mm']:.2f} mm |")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    print(machine_line())
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(args.workers) as pool:
        summaries = list(pool.map(lambda c: build(c, Path(tmp)), CASES))
    print("| seed, failures | completed | construction time | lost | found after "
          "| re-balanced in | worst position error | worst gate |")
    print("|---|---|---|---|---|---|---|---|")
    for (_, _, name), s in zip(CASES, summaries, strict=True):
        print(row(name, s))


if __name__ == "__main__":
    main()
